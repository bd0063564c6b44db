"""Cartesian terms: ``pose`` (a link's pose at one timestep) and ``cart_vel`` (its displacement)."""

from __future__ import annotations

from types import SimpleNamespace
from typing import ClassVar

import casadi as ca
import numpy as np

from casplan.sym import pose_error, pose_matrix
from casplan.terms.base import BuildContext, Residual
from casplan.terms.params import (
    XYZ,
    Distance,
    Name,
    NonNegative,
    Quaternion,
    TermParams,
    Timestep,
    Values,
)
from casplan.terms.registry import TermType, register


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
    timestep: Timestep | None = None
    """Waypoint index; default the last."""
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


def _check_quaternion(wxyz: list[float], ctx: BuildContext) -> None:
    from casplan.errors import SpecError

    norm = float(np.linalg.norm(wxyz))
    if abs(norm - 1.0) > 1e-3:
        raise SpecError(
            f"{ctx.path}.params.wxyz", f"expected a unit quaternion, norm is {norm:.4g}"
        )


def build_pose(params: SimpleNamespace, ctx: BuildContext) -> list[Residual]:
    t = ctx.check_step(ctx.n_steps - 1 if params.timestep is None else params.timestep, "timestep")
    _check_quaternion(params.wxyz, ctx)
    err = pose_error(ctx.link_pose(params.link, t), pose_matrix(params.xyz, params.wxyz))
    weights = np.concatenate([params.rot_coeffs, params.pos_coeffs])
    labels = tuple(f"t={t} {k}" for k in ("rx", "ry", "rz", "x", "y", "z"))
    keep = np.flatnonzero(weights > 0)
    if keep.size == 0:
        return []
    rows = ca.vertcat(*[err[int(i)] for i in keep])
    return [Residual(rows, weights[keep], "eq", tuple(labels[i] for i in keep))]


def build_cart_vel(params: SimpleNamespace, ctx: BuildContext) -> list[Residual]:
    from casplan.errors import SpecError

    first = ctx.check_step(params.first_step, "first_step")
    last = ctx.check_step(params.last_step, "last_step")
    if last <= first:
        raise SpecError(
            f"{ctx.path}.params.last_step", f"expected last_step > first_step ({first}), got {last}"
        )
    positions = [ctx.link_pose(params.link, t)[:3, 3] for t in range(first, last + 1)]
    rows, labels = [], []
    d = params.max_displacement
    for i in range(last - first):
        step = positions[i + 1] - positions[i]
        rows += [step - d, -step - d]
        t = first + i
        labels += [f"t={t} {a}+" for a in "xyz"] + [f"t={t} {a}-" for a in "xyz"]
    return [Residual(ca.vertcat(*rows), np.ones(len(labels)), "ineq", tuple(labels))]


register(
    TermType(
        "pose",
        PoseParams,
        frozenset({"cost", "constraint"}),
        "abs",
        build_pose,
        "pose of a link at one timestep, T_target⁻¹·T_link (ℓ1 cost or equality)",
    )
)
register(
    TermType(
        "cart_vel",
        CartVelParams,
        frozenset({"constraint"}),
        "hinge",
        build_cart_vel,
        "per-axis displacement of a link origin between consecutive steps ≤ d",
    )
)
