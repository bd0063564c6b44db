"""Joint-space terms: position, velocity, acceleration, jerk, targets and velocity limits.

All are linear in the trajectory, so as squared costs they are exact quadratics in the QP, and as
constraints they are hard rows of every QP. Differences carry no dt: ``joint_vel`` penalizes
x[t+1] - x[t] [rad or m per step].
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import ClassVar

import casadi as ca
import numpy as np

from casplan.terms.base import BuildContext, Residual
from casplan.terms.params import Joint, JointStep, NonNegative, TermParams, Timestep, Values
from casplan.terms.registry import TermType, register

# Finite-difference stencils over consecutive waypoints: velocity, acceleration, jerk.
STENCILS: dict[str, tuple[float, ...]] = {
    "joint_vel": (-1.0, 1.0),
    "joint_acc": (1.0, -2.0, 1.0),
    "joint_jerk": (-1.0, 3.0, -3.0, 1.0),
}


class CoeffsParams(TermParams):
    """``joint_vel`` / ``joint_acc`` / ``joint_jerk``: Σₜ Σⱼ cⱼ (Δᵏ x[t, j])²."""

    expand: ClassVar[dict[str, str]] = {"coeffs": "dof"}
    coeffs: Values[NonNegative] = [1.0]
    """Weight per DOF (1 value expands to every DOF) [cost per rad² per step]."""


class JointPosParams(TermParams):
    """``joint_pos``: Σⱼ cⱼ (x[t, j] − valsⱼ)² at one timestep."""

    expand: ClassVar[dict[str, str]] = {"vals": "dof_exact", "coeffs": "dof"}
    vals: Values[Joint]
    """Target DOF values [rad or m], one per DOF."""
    coeffs: Values[NonNegative]
    """Weight per DOF (1 value expands to every DOF)."""
    timestep: Timestep | None = None
    """Waypoint index; default the last."""


class JointTargetParams(TermParams):
    """``joint``: x[t, j] = valsⱼ, a hard linear equality."""

    expand: ClassVar[dict[str, str]] = {"vals": "dof_exact"}
    vals: Values[Joint]
    """Target DOF values [rad or m], one per DOF."""
    timestep: Timestep | None = None
    """Waypoint index; default the last."""


class JointVelLimitsParams(TermParams):
    """``joint_vel_limits``: |x[i+1, j] − x[i, j]| ≤ valsⱼ for first_step ≤ i < last_step."""

    expand: ClassVar[dict[str, str]] = {"vals": "dof"}
    vals: Values[JointStep]
    """Largest change per step of each DOF [rad or m]."""
    first_step: Timestep = 0
    last_step: Timestep | None = None
    """Last waypoint (inclusive); default the last."""


def _dof_labels(ctx: BuildContext, t: int) -> tuple[str, ...]:
    return tuple(f"t={t} {name}" for name in ctx.dofs)


def _difference_residual(stencil: tuple[float, ...], params: SimpleNamespace, ctx: BuildContext):
    """Rows Σₖ sₖ x[t+k] for every window of the stencil, weighted per DOF."""
    width = len(stencil)
    blocks, labels = [], []
    for t in range(ctx.n_steps - width + 1):
        blocks.append(sum(s * ctx.q(t + k) for k, s in enumerate(stencil)))
        labels.extend(_dof_labels(ctx, t))
    if not blocks:
        return []
    weights = np.tile(params.coeffs, len(blocks))
    return [Residual(ca.vertcat(*blocks), weights, "eq", tuple(labels))]


def _keep_weighted(expr: ca.SX, weights: np.ndarray, sense, labels) -> list[Residual]:
    """Drop rows with zero weight (zero weight ≡ absent)."""
    keep = np.flatnonzero(weights > 0)
    if keep.size == 0:
        return []
    rows = ca.vertcat(*[expr[int(i)] for i in keep])
    return [Residual(rows, weights[keep], sense, tuple(labels[i] for i in keep))]


def build_joint_pos(params: SimpleNamespace, ctx: BuildContext) -> list[Residual]:
    t = ctx.check_step(ctx.n_steps - 1 if params.timestep is None else params.timestep, "timestep")
    expr = ctx.q(t) - ca.DM(params.vals)
    return _keep_weighted(expr, np.asarray(params.coeffs), "eq", _dof_labels(ctx, t))


def _check_within_limits(vals: np.ndarray, ctx: BuildContext) -> None:
    """A hard target outside the joint limits makes every QP infeasible: say so up front."""
    from casplan.errors import SpecError

    lower, upper = ctx.kinematics.lower, ctx.kinematics.upper
    for j, v in enumerate(vals):
        if not lower[j] - 1e-9 <= v <= upper[j] + 1e-9:
            raise SpecError(
                f"{ctx.path}.params.vals[{j}]",
                f"{v:.6g} is outside the limits [{lower[j]:.6g}, {upper[j]:.6g}] of {ctx.dofs[j]}",
            )


def build_joint_target(params: SimpleNamespace, ctx: BuildContext) -> list[Residual]:
    t = ctx.check_step(ctx.n_steps - 1 if params.timestep is None else params.timestep, "timestep")
    _check_within_limits(np.asarray(params.vals), ctx)
    expr = ctx.q(t) - ca.DM(params.vals)
    return [Residual(expr, np.ones(ctx.n_dof), "eq", _dof_labels(ctx, t))]


def build_joint_vel_limits(params: SimpleNamespace, ctx: BuildContext) -> list[Residual]:
    first = ctx.check_step(params.first_step, "first_step")
    last = ctx.n_steps - 1 if params.last_step is None else params.last_step
    ctx.check_step(last, "last_step")
    rows, labels = [], []
    for i in range(first, last):
        step = ctx.q(i + 1) - ctx.q(i)
        rows += [step - ca.DM(params.vals), -step - ca.DM(params.vals)]
        labels += [f"{lab} +" for lab in _dof_labels(ctx, i)]
        labels += [f"{lab} -" for lab in _dof_labels(ctx, i)]
    if not rows:
        return []
    n = len(labels)
    return [Residual(ca.vertcat(*rows), np.ones(n), "ineq", tuple(labels))]


def _difference_builder(type_name: str):
    stencil = STENCILS[type_name]
    return lambda params, ctx: _difference_residual(stencil, params, ctx)


for _name, _summary in (
    ("joint_vel", "joint velocity cost Σ c (x[t+1] − x[t])²"),
    ("joint_acc", "joint acceleration cost Σ c (x[t+1] − 2x[t] + x[t−1])²"),
    ("joint_jerk", "joint jerk cost Σ c (third difference)²"),
):
    register(
        TermType(
            _name,
            CoeffsParams,
            frozenset({"cost"}),
            "squared",
            _difference_builder(_name),
            _summary,
        )
    )

register(
    TermType(
        "joint_pos",
        JointPosParams,
        frozenset({"cost"}),
        "squared",
        build_joint_pos,
        "joint position cost Σ c (x[t] − vals)² at one timestep",
    )
)
register(
    TermType(
        "joint",
        JointTargetParams,
        frozenset({"constraint"}),
        "squared",
        build_joint_target,
        "joint target x[t] = vals (hard linear equality)",
    )
)
register(
    TermType(
        "joint_vel_limits",
        JointVelLimitsParams,
        frozenset({"constraint"}),
        "squared",
        build_joint_vel_limits,
        "|x[i+1] − x[i]| ≤ vals per DOF (hard linear)",
    )
)
