"""Pydantic models of a casplan problem spec.

A spec has the four sections of the original TrajOpt request (``basic_info``, ``costs``,
``constraints``, ``init_info``), so a TrajOpt request loads unchanged, plus casplan's own
``robot``, ``scene`` and ``solver`` sections. Every model forbids unknown keys and non-finite
numbers. Term ``params`` are validated per term ``type`` by :mod:`casplan.spec.loader` against the
term registry, so this module stays free of robots and CasADi.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

FiniteFloat = float  # non-finite values are rejected by the model config (allow_inf_nan=False)


class StrictModel(BaseModel):
    """Base of every spec model: unknown keys and NaN/inf are errors."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)


class BasicInfo(StrictModel):
    """The ``basic_info`` section: size of the trajectory and which DOFs it optimizes."""

    n_steps: int = Field(ge=1, le=100_000)
    """Number of waypoints T; the variables are a (T, n_dof) matrix."""
    manip: str
    """DOFs: a group (``rightarm``), ``+``-joined groups or joints, ``base``, ``active``."""
    start_fixed: bool = True
    """Fix the first waypoint to the robot's current (start) DOF values."""
    dofs_fixed: list[int] = Field(default_factory=list)
    """Columns j held at their start value at every timestep (x[t, j] = x[0, j])."""
    robot: str = ""
    """Name of the robot (the original's field); "" means the spec's robot. Checked when given."""


class TermEntry(StrictModel):
    """One entry of ``costs`` or ``constraints``: ``{type, name, params}``."""

    type: str
    """Term type, a key of the term registry (``joint_vel``, ``pose``, ...)."""
    name: str | None = None
    """Name in results and messages; defaults to the type."""
    params: dict[str, Any] = Field(default_factory=dict)
    """Per-type parameters, validated against the term's own model."""
    penalty: Literal["squared", "abs", "hinge"] | None = None
    """Costs only: penalty of the term's residual; the term's default when omitted."""


class InitInfo(StrictModel):
    """The ``init_info`` section: the initial trajectory."""

    type: str
    """``stationary``, ``straight_line``, ``given_traj`` or ``ik``."""
    endpoint: list[float] | None = None
    """``straight_line``: final DOF values (n_dof)."""
    data: list[list[float]] | None = None
    """``given_traj``: the trajectory, n_steps rows of n_dof values."""
    link: str | None = None
    """``ik``: the link whose pose the IK endpoint reaches."""
    xyz: list[float] | None = None
    """``ik``: target position [m] in the world frame."""
    wxyz: list[float] | None = None
    """``ik``: target orientation (unit quaternion, w first)."""
    pos_coeffs: list[float] | None = None
    """``ik``: weights of the position error (default [1, 1, 1])."""
    rot_coeffs: list[float] | None = None
    """``ik``: weights of the rotation error (default [1, 1, 1])."""
    waypoints: list[list[float]] = Field(default_factory=list)
    """Multi-start: if the first init does not give a safe solution, try start → waypoint →
    goal through each of these postures (n_dof values), the waypoint at row (n_steps − 1) // 2."""


class RobotSpec(StrictModel):
    """The ``robot`` section: which model, and its start state."""

    model: str | None = None
    """Short name of an installed model (``pr2``, ``panda``, ``talos``, ``ur5``) or a URDF path."""
    urdf: str | None = None
    """Path to a URDF (relative to the spec file); alternative to ``model``."""
    srdf: str | None = None
    """Path to an SRDF (relative to the spec file); default: found beside the URDF."""
    named_state: str | None = None
    """An SRDF posture (``group_state``, e.g. Talos's ``half_sitting``) applied first; with a
    floating base it also sets the base pose."""
    joint_values: dict[str, float] = Field(default_factory=dict)
    """Current values of any joints by name [rad or m], applied before ``start``."""
    start: list[float] | None = None
    """Start values of the manip DOFs, in the order of ``basic_info.manip``."""
    base_pose: list[float] | None = None
    """Base pose: planar (x [m], y [m], yaw [rad]) or, for a floating base, (x, y, z [m], yaw,
    pitch, roll [rad])."""
    place_on_ground: list[str] = Field(default_factory=list)
    """Frames (e.g. the sole links) put on the ground z = 0 last, by moving a floating base
    vertically until the lowest of them touches it."""
    collision_mode: Literal["hull", "pieces"] = "hull"
    """Collision geometry of mesh links: one convex hull, or convex pieces (a decomposition)."""
    collision_per_link: dict[str, Literal["hull", "pieces"]] = Field(default_factory=dict)
    """Per-link override of ``collision_mode``."""
    collision_urdf: str | None = None
    """Another URDF giving the collision elements (e.g. a sphere model), relative to the spec."""
    allow_collisions: list[tuple[str, str]] = Field(default_factory=list)
    """Link pairs never checked (added to the ACM: adjacent links and the SRDF's pairs)."""
    check_collisions: list[tuple[str, str]] = Field(default_factory=list)
    """Link pairs checked even if the SRDF disables them."""

    @model_validator(mode="after")
    def _one_source(self) -> RobotSpec:
        if self.model is not None and self.urdf is not None:
            raise ValueError("give either 'model' or 'urdf', not both")
        return self


class Pose(StrictModel):
    """A world-frame pose: position [m] and unit quaternion (w, x, y, z)."""

    xyz: list[float] = Field(default_factory=lambda: [0.0, 0.0, 0.0], min_length=3, max_length=3)
    wxyz: list[float] = Field(
        default_factory=lambda: [1.0, 0.0, 0.0, 0.0], min_length=4, max_length=4
    )


class Obstacle(StrictModel):
    """A scene obstacle (``casplan-scene-v1``): box, sphere, cylinder, capsule or mesh."""

    name: str
    type: Literal["box", "sphere", "cylinder", "capsule", "mesh"]
    size: list[float] | None = Field(default=None, min_length=3, max_length=3)
    """Box: full edge lengths [m]."""
    radius: float | None = Field(default=None, gt=0)
    """Sphere, cylinder, capsule: radius [m]."""
    length: float | None = Field(default=None, gt=0)
    """Cylinder, capsule: full length along the local z axis [m]."""
    file: str | None = None
    """Mesh: path of the mesh file."""
    decomposition: Literal["hull", "pieces"] = "hull"
    """Mesh: one convex hull, or convex pieces (V-HACD; needs a watertight mesh)."""
    pose: Pose = Field(default_factory=Pose)

    @model_validator(mode="after")
    def _shape_fields(self) -> Obstacle:
        needed = {
            "box": ("size",),
            "sphere": ("radius",),
            "cylinder": ("radius", "length"),
            "capsule": ("radius", "length"),
            "mesh": ("file",),
        }[self.type]
        missing = [f for f in needed if getattr(self, f) is None]
        if missing:
            raise ValueError(f"a {self.type} needs {', '.join(missing)}")
        if self.size is not None and min(self.size) <= 0:
            raise ValueError(f"box size must be positive, got {self.size}")
        return self


class SceneSpec(StrictModel):
    """The ``scene`` section: obstacles inline and/or a ``casplan-scene-v1`` file."""

    file: str | None = None
    """Path of a scene file (relative to the spec file)."""
    obstacles: list[Obstacle] = Field(default_factory=list)


class SolverSpec(StrictModel):
    """The ``solver`` section: which optimizer, which QP backend, and their parameters."""

    type: Literal["sqp", "ipopt"] = "sqp"
    qp: str = "auto"
    """QP backend of the SQP: ``osqp``, ``clarabel``, or ``auto`` (Clarabel when the problem has
    a collision term, OSQP otherwise). Measured on MotionBenchMaker Panda problems, OSQP's ADMM
    needs thousands of iterations on the hinge-heavy QPs of collision terms (0.1–0.5 s each)
    where Clarabel's interior point takes 13 (5 ms); OSQP is faster on smooth problems and
    warm-starts."""
    params: dict[str, Any] = Field(default_factory=dict)
    """SQP parameters (:class:`casplan.sqp.SQPParams` fields)."""
    collision_escalation: int = Field(default=2, ge=0, le=10)
    """When a start ends in collision by the dense check, re-solve from its trajectory with the
    collision coefficients ×10, up to this many times, before the next start."""
    qp_options: dict[str, dict[str, Any]] = Field(default_factory=dict)
    """Settings per QP backend, e.g. ``{osqp: {eps_abs: 1e-5}, clarabel: {tol_feas: 1e-8}}``."""
    ipopt: dict[str, Any] = Field(default_factory=dict)
    """Options of ``type: ipopt``: Ipopt's own (``tol``, ``max_iter``, ``print_level``,
    ``hessian_approximation`` …; casplan's defaults are in :data:`casplan.nlp.DEFAULT_OPTIONS`)
    plus casplan's ``external: auto | callback | linearize`` (how rows computed outside the graph
    enter), ``box``, ``step_tol`` and ``max_rounds`` (the linearize loop), see
    :mod:`casplan.nlp`."""


class RawSpec(StrictModel):
    """A whole spec before term parameters are validated."""

    basic_info: BasicInfo
    costs: list[TermEntry] = Field(default_factory=list)
    constraints: list[TermEntry] = Field(default_factory=list)
    init_info: InitInfo
    robot: RobotSpec | None = None
    scene: SceneSpec | None = None
    solver: SolverSpec = Field(default_factory=SolverSpec)
