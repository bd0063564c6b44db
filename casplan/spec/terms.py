"""The term types a spec may name: their parameter models, roles and cost penalties.

This is pure data (pydantic models, no CasADi): :func:`casplan.spec.load_spec` validates every
term's ``params`` against the model declared here, and :mod:`casplan.terms` registers one builder
per declared type (a test checks the two lists agree). Adding a term type: declare its
parameters here, write its builder in a :mod:`casplan.terms` module.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated, ClassVar, Literal

from pydantic import BaseModel, Field

from casplan.errors import SpecError, did_you_mean
from casplan.spec.numbers import (
    MAX_JOINT,
    MAX_MARGIN,
    XYZ,
    Count,
    Distance,
    Float,
    Int,
    Joint,
    JointStep,
    Margin,
    Name,
    NonNegative,
    Position,
    Quaternion,
    TermParams,
    Timestep,
    Values,
)

Role = Literal["cost", "constraint"]
Penalty = Literal["squared", "abs", "hinge"]


@dataclass(frozen=True)
class TermKind:
    """How one spec ``type`` is validated.

    Attributes:
        name: The spec ``type`` string.
        params: Pydantic model of the term's ``params`` (unknown keys rejected).
        roles: The lists the term may appear in.
        cost_penalty: Penalty of its equality-sense residuals when used as a cost.
        summary: One line for ``casplan schema`` and error messages.
    """

    name: str
    params: type[BaseModel]
    roles: frozenset[str]
    cost_penalty: Penalty
    summary: str


_KINDS: dict[str, TermKind] = {}


def declare(kind: TermKind) -> TermKind:
    """Add a term type (a second declaration of a name is an error)."""
    if kind.name in _KINDS:
        raise ValueError(f"term type '{kind.name}' is declared twice")
    _KINDS[kind.name] = kind
    return kind


def term_kinds() -> dict[str, TermKind]:
    """Every declared term type by name (a copy)."""
    return dict(_KINDS)


def lookup_kind(type_name: str, role: Role, path: str) -> TermKind:
    """The term type of a spec entry, checked against the list it appears in.

    Raises:
        SpecError: Unknown type (with the known ones and a did-you-mean), or a type used in a
            role it does not support.
    """
    kind = _KINDS.get(type_name)
    if kind is None:
        known = ", ".join(sorted(_KINDS))
        hint = did_you_mean(type_name, list(_KINDS))
        raise SpecError(f"{path}.type", f"unknown term type '{type_name}'{hint}; known: {known}")
    if role not in kind.roles:
        other = "constraints" if role == "cost" else "costs"
        raise SpecError(
            f"{path}.type",
            f"'{type_name}' is only usable in {other}, but it is listed in "
            f"{'costs' if role == 'cost' else 'constraints'}",
        )
    return kind


# --------------------------------------------------------------------------- joint space

class CoeffsParams(TermParams):
    """``joint_vel`` / ``joint_acc`` / ``joint_jerk``: Σₜ Σⱼ cⱼ (Δᵏ x[t, j])²."""

    expand: ClassVar[dict[str, str]] = {"coeffs": "dof"}
    coeffs: Values[NonNegative] = [1.0]
    """Weight per DOF (1 value expands to every DOF) [cost per rad² per step]."""


class JointPosParams(TermParams):
    """``joint_pos``: Σⱼ cⱼ (x[t, j] − valsⱼ)² at one timestep; as a constraint x[t] = vals
    (a hard linear row, or with ``parameter`` an equality penalized by cⱼ)."""

    expand: ClassVar[dict[str, str]] = {"vals": "dof_exact", "coeffs": "dof"}
    vals: Values[Joint]
    """Target DOF values [rad or m], one per DOF."""
    coeffs: Values[NonNegative]
    """Weight per DOF (1 value expands to every DOF)."""
    timestep: Timestep | None = None
    """Waypoint index; default the last."""
    parameter: str | None = None
    """Name of a term parameter holding the target (default ``vals``): a solve, or an online
    replanner's current state, changes it without rebuilding (``parameters={name: values}``)."""


class JointTargetParams(TermParams):
    """``joint``: x[t, j] = valsⱼ, a hard linear equality (a smooth row with ``parameter``)."""

    expand: ClassVar[dict[str, str]] = {"vals": "dof_exact"}
    vals: Values[Joint] | None = None
    """Target DOF values [rad or m], one per DOF; required without ``parameter``."""
    timestep: Timestep | None = None
    """Waypoint index; default the last."""
    parameter: Name | None = None
    """Name of a term parameter holding the target (n_dof values, default ``vals`` or else the
    robot's current DOF values), so that a solve may change it
    (``casplan.solve(problem, parameters={name: values})``): e.g. a free first waypoint pinned
    to a per-solve start, to chain problems without rebuilding them. The rows then stay smooth
    equality rows (penalized by the SQP, kept by Ipopt) instead of hard linear ones."""


class JointVelLimitsParams(TermParams):
    """``joint_vel_limits``: |x[i+1, j] − x[i, j]| ≤ valsⱼ for first_step ≤ i < last_step."""

    expand: ClassVar[dict[str, str]] = {"vals": "dof"}
    vals: Values[JointStep]
    """Largest change per step of each DOF [rad or m]."""
    first_step: Timestep = 0
    last_step: Timestep | None = None
    """Last waypoint (inclusive); default the last."""


for _name, _summary in (
    ("joint_vel", "joint velocity cost Σ c (x[t+1] − x[t])²"),
    ("joint_acc", "joint acceleration cost Σ c (x[t+1] − 2x[t] + x[t−1])²"),
    ("joint_jerk", "joint jerk cost Σ c (third difference)²"),
):
    declare(TermKind(_name, CoeffsParams, frozenset({"cost"}), "squared", _summary))
declare(TermKind("joint_pos", JointPosParams, frozenset({"cost", "constraint"}), "squared",
                 "joint position Σ c (x[t] − vals)² at one timestep (or x[t] = vals)"))
declare(TermKind("joint", JointTargetParams, frozenset({"constraint"}), "squared",
                 "joint target x[t] = vals (hard linear equality)"))
declare(TermKind("joint_vel_limits", JointVelLimitsParams, frozenset({"constraint"}), "squared",
                 "|x[i+1] − x[i]| ≤ vals per DOF (hard linear)"))


# --------------------------------------------------------------------------- cartesian

class PoseParams(TermParams):
    """``pose``: E = T_target⁻¹·T_link(x[t]); residual [vec(quat(E)) ∘ rot, E.t ∘ pos].

    As a cost the penalty is ℓ1 (Σ cᵢ |errᵢ|); as a constraint err = 0. A zero coefficient drops
    its row, so ``rot_coeffs: [0, 0, 0]`` is a position-only target.
    """

    expand: ClassVar[dict[str, str]] = {"pos_coeffs": "xyz", "rot_coeffs": "xyz"}
    xyz: XYZ
    """Target position in the world frame [m]."""
    wxyz: Quaternion
    """Target orientation, a unit quaternion (w first)."""
    link: Name
    """The robot link whose frame must reach the target."""
    timestep: Timestep | Values[Timestep] | None = None
    """Waypoint index, or a list of them (e.g. a planted foot held at every step); default the
    last."""
    pos_coeffs: Values[NonNegative] = [1.0, 1.0, 1.0]
    """Weights of the position error rows [per m]."""
    rot_coeffs: Values[NonNegative] = [1.0, 1.0, 1.0]
    """Weights of the rotation error rows (quaternion vector part)."""


class CartVelParams(TermParams):
    """``cart_vel``: |p[i+1] − p[i]| ≤ max_displacement per axis, first_step ≤ i < last_step."""

    max_displacement: Distance
    """Largest displacement of the link origin per step and axis [m]."""
    first_step: Timestep
    last_step: Timestep
    """Last waypoint (inclusive)."""
    link: Name
    """The robot link whose origin is limited."""


declare(TermKind("pose", PoseParams, frozenset({"cost", "constraint"}), "abs",
                 "pose of a link at one timestep, T_target⁻¹·T_link (ℓ1 cost or equality)"))
declare(TermKind("cart_vel", CartVelParams, frozenset({"constraint"}), "hinge",
                 "per-axis displacement of a link origin between consecutive steps ≤ d"))


# --------------------------------------------------------------------------- collision

class CollisionParams(TermParams):
    """``collision``: hinge max(0, dist_pen − d) on every pair within the query distance."""

    expand: ClassVar[dict[str, str]] = {"coeffs": "steps", "dist_pen": "steps"}
    coeffs: Values[NonNegative]
    """Penalty coefficient per timestep (1 value expands) [cost per m]."""
    dist_pen: Values[Margin]
    """Safety margin d_safe per timestep (1 value expands) [m]."""
    continuous: bool = True
    """Sweep links between waypoints (swept hulls) instead of checking waypoints only."""
    first_step: Timestep = 0
    last_step: Timestep | None = None
    """Last waypoint (inclusive); default the last."""
    gap: Count = Field(default=1, ge=1)
    """Continuous: sweep from waypoint t to t + gap."""
    stride: int = Field(default=1, ge=1)
    """Check every stride-th waypoint only: waypoints (discrete) or segments starting at
    first_step, first_step + stride, … (self pairs likewise). Fewer rows, faster, but the
    skipped waypoints and segments are not checked (online replanning's tuning knob)."""
    self_collision: bool = True
    """Check link–link pairs (not allowed by the ACM) at the waypoints."""
    self_dist_pen: Margin | None = None
    """Margin of self pairs [m]; default min(0.01, dist_pen) (fixed endpoints sit close)."""
    self_continuous: bool | None = None
    """Continuous: sweep self pairs between waypoints too (each link's motion relative to the
    other link, casplan.collision.swept_self) instead of checking them at the waypoints. Default:
    on when some checked self pair is within 5 cm at the start (casplan.terms.collision)."""
    max_contacts: Count = Field(default=8, ge=1, le=1000)
    """Rows (slots) per waypoint or segment; the closest contacts fill them."""
    max_sweep_step: Float = Field(default=math.inf, gt=0, le=MAX_JOINT)
    """Continuous: a segment whose largest joint step exceeds this is swept in pieces [rad or
    m], since the arc a link draws leaves the hull of its end poses (see
    casplan.collision.segments). Off by default (the original's two-pose hull); a collision
    escalation turns it on."""
    max_sweep_deviation: Float = Field(default=0.01, gt=0, le=MAX_JOINT)
    """Continuous: a segment is also split until each piece's sagitta — how far a link's
    midpoint leaves its chord — is at most this [m] (casplan.collision.segments), so that
    long links turning through large angles are swept along their arcs."""
    sagitta_margin: bool = False
    """Continuous: widen each swept row's margin by how far its link leaves its chord on the
    piece at the current trajectory (casplan.collision.sagitta), so that arcs the solution
    stretches later are covered. Off by default: on the MotionBenchMaker Panda set it let
    converged paths cut 10 cm into a shelf between waypoints (the certificate refused them;
    success fell from 99 % to 94 % on the first 120 problems)."""
    query_distance: Float | None = Field(default=None, gt=0, le=2 * MAX_MARGIN)
    """Contacts farther than this are ignored [m]; default max(dist_pen) + 0.04 for obstacles
    and the self margin + 0.03 for self pairs."""
    links: Values[Name] | None = Field(default=None, min_length=1)
    """Only these links make rows: obstacle pairs of them, self pairs of two of them; default
    every link that moves with the DOFs. The dense check still checks every pair. For a legged
    robot whose arms are fixed, the legs (and the pelvis) are the links whose pairs change: the
    upper body moves rigidly with the floating base."""


declare(TermKind("collision", CollisionParams, frozenset({"cost", "constraint"}), "hinge",
                 "signed-distance hinge vs obstacles and self (FCL)"))


# --------------------------------------------------------------------------- balance

class ZmpParams(TermParams):
    """``zmp``: aᵢ·(c_x, c_y) + cᵢ + margin ≤ 0 over the support polygon's edges, per timestep."""

    planted_links: Values[Name] = Field(min_length=1)
    """The sole links of the feet on the ground; their poses now place the polygon."""
    timestep: Timestep | Values[Timestep] | None = None
    """Waypoint index or indices; default every waypoint."""
    margin: Annotated[Float, Field(ge=0, le=MAX_MARGIN)] = 0.0
    """Inward offset of every edge [m]."""
    sole: Values[Annotated[Float, Field(ge=-MAX_MARGIN, le=MAX_MARGIN)]] | None = Field(
        default=None, min_length=4, max_length=4)
    """Sole rectangle (x_min, x_max, y_min, y_max) [m] in the sole frame; default the robot's
    (``casplan.terms.balance.SOLE_RECTANGLES``)."""
    coeff: NonNegative = 1.0
    """Weight of every row (as a cost: of the hinge, per m)."""
    parameter: Name | None = None
    """Name of a term parameter holding the polygon, so that a solve may change it: 3 ·
    ``max_edges`` values, (a_x, a_y, c) per edge, unused edges padded with (0, 0, −1) (see
    ``casplan.terms.balance.polygon_parameter``); its default is the polygon of
    ``planted_links`` at build time."""
    max_edges: Int = Field(default=8, ge=3, le=64)
    """With ``parameter``: rows per timestep (the hull of two rectangles has at most 8 edges)."""


class FootHeightParams(TermParams):
    """``foot_height``: clearance − z_k ≤ 0 for the four sole corners k, per timestep."""

    link: Name
    """The sole link."""
    clearance: Margin = 0.0
    """Lowest world z of the corners [m]; 0 keeps the sole above the ground."""
    timestep: Timestep | Values[Timestep] | None = None
    """Waypoint index or indices; default every waypoint."""
    sole: Values[Annotated[Float, Field(ge=-MAX_MARGIN, le=MAX_MARGIN)]] | None = Field(
        default=None, min_length=4, max_length=4)
    """Sole rectangle (x_min, x_max, y_min, y_max) [m]; default the robot's."""
    coeff: NonNegative = 1.0
    """Weight of every row."""


class SolePoseParams(TermParams):
    """``sole_pose``: a sole frame flat on the ground at a per-solve pose (x, y, yaw).

    The target is T = [Rz(yaw) | (x, y, height)], the error is ``pose``'s
    E = T⁻¹·T_link → [vec(quat(E)) ∘ rot, E.t ∘ pos], with (x, y, yaw) a term parameter.
    """

    expand: ClassVar[dict[str, str]] = {"pos_coeffs": "xyz", "rot_coeffs": "xyz"}
    link: Name
    """The sole link."""
    parameter: Name
    """Name of the term parameter holding (x [m], y [m], yaw [rad]) of the target."""
    xy_yaw: Values[Position] | None = Field(default=None, min_length=3, max_length=3)
    """Default of the parameter; default the link's ground pose at build time."""
    height: Position = 0.0
    """World z of the sole frame at the target [m]."""
    timestep: Timestep | Values[Timestep] | None = None
    """Waypoint index, or a list of them (a planted foot held at every step); default the
    last."""
    pos_coeffs: Values[NonNegative] = [1.0, 1.0, 1.0]
    """Weights of the position error rows [per m]."""
    rot_coeffs: Values[NonNegative] = [1.0, 1.0, 1.0]
    """Weights of the rotation error rows (quaternion vector part)."""


declare(TermKind("zmp", ZmpParams, frozenset({"cost", "constraint"}), "hinge",
                 "centre of mass over the planted feet's support polygon, A·c_xy + c + margin ≤ 0"))
declare(TermKind("foot_height", FootHeightParams, frozenset({"cost", "constraint"}), "hinge",
                 "the four corners of a sole at or above a clearance, clearance − z ≤ 0"))
declare(TermKind("sole_pose", SolePoseParams, frozenset({"cost", "constraint"}), "abs",
                 "a sole flat on the ground at a per-solve (x, y, yaw), pose's error"))
