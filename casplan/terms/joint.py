"""Joint-space terms: position, velocity, acceleration, jerk, targets and velocity limits.

All are linear in the trajectory, so as squared costs they are exact quadratics in the QP, and as
constraints they are hard rows of every QP. Differences carry no dt: ``joint_vel`` penalizes
x[t+1] - x[t] [rad or m per step].
"""

from __future__ import annotations

from types import SimpleNamespace

import casadi as ca
import numpy as np

from casplan.terms.base import BuildContext, Residual, Sense, TermOutput
from casplan.terms.registry import register

# Finite-difference stencils over consecutive waypoints: velocity, acceleration, jerk.
STENCILS: dict[str, tuple[float, ...]] = {
    "joint_vel": (-1.0, 1.0),
    "joint_acc": (1.0, -2.0, 1.0),
    "joint_jerk": (-1.0, 3.0, -3.0, 1.0),
}


def _dof_labels(ctx: BuildContext, t: int) -> tuple[str, ...]:
    return tuple(f"t={t} {name}" for name in ctx.dofs)


def _difference_residual(stencil: tuple[float, ...], params: SimpleNamespace, ctx: BuildContext
                         ) -> list[TermOutput]:
    """Rows Σₖ sₖ x[t+k] for every window of the stencil, weighted per DOF: one product
    X Dᵀ of the (n_dof, n_steps) waypoint matrix and the stencil's band matrix D (windows,
    n_steps), not a sum per window (a symbolic operation per DOF costs ~50 µs in CasADi's
    Python layer: 4 ms of a 20-step problem's 15 ms build)."""
    windows = ctx.n_steps - len(stencil) + 1
    if windows < 1:
        return []
    D = np.zeros((windows, ctx.n_steps))  # row t: the stencil from waypoint t on
    for k, s in enumerate(stencil):
        D[np.arange(windows), np.arange(windows) + k] = s
    X = ca.reshape(ctx.x[: ctx.n_steps * ctx.n_dof], ctx.n_dof, ctx.n_steps)  # column t: q(t)
    rows = ca.vec(ca.mtimes(X, ca.sparsify(ca.DM(D.T))))  # window 0's DOFs first, then window 1's …
    labels = [label for t in range(windows) for label in _dof_labels(ctx, t)]
    weights = np.tile(params.coeffs, windows)
    return [Residual(rows, weights, "eq", tuple(labels))]


def _keep_weighted(expr: ca.SX, weights: np.ndarray, sense: Sense, labels: tuple[str, ...]
                   ) -> list[TermOutput]:
    """Drop rows with zero weight (zero weight ≡ absent)."""
    keep = np.flatnonzero(weights > 0)
    if keep.size == 0:
        return []
    rows = ca.vertcat(*[expr[int(i)] for i in keep])
    return [Residual(rows, weights[keep], sense, tuple(labels[i] for i in keep))]


def build_joint_pos(params: SimpleNamespace, ctx: BuildContext) -> list[TermOutput]:
    t = ctx.check_step(ctx.n_steps - 1 if params.timestep is None else params.timestep, "timestep")
    target = ca.DM(params.vals) if params.parameter is None else ctx.parameter(params.parameter,
                                                                                params.vals)
    expr = ctx.q(t) - target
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


def build_joint_target(params: SimpleNamespace, ctx: BuildContext) -> list[TermOutput]:
    """x[t] = vals; with ``parameter``, x[t] = p (a term parameter, default vals or the robot's
    current DOF values): the rows then stay smooth, so a solve may change the target."""
    from casplan.errors import SpecError

    t = ctx.check_step(ctx.n_steps - 1 if params.timestep is None else params.timestep, "timestep")
    target: ca.SX | ca.DM
    if params.parameter is not None:
        default = ctx.robot.joint_values(list(ctx.dofs)) if params.vals is None else params.vals
        target = ctx.parameter(params.parameter, default)
    elif params.vals is None:
        raise SpecError(f"{ctx.path}.params.vals", "expected the target values (one per DOF), "
                        "or a parameter name giving them per solve")
    else:
        _check_within_limits(np.asarray(params.vals), ctx)
        target = ca.DM(params.vals)
    return [Residual(ctx.q(t) - target, np.ones(ctx.n_dof), "eq", _dof_labels(ctx, t))]


def build_joint_vel_limits(params: SimpleNamespace, ctx: BuildContext) -> list[TermOutput]:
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


for _name in STENCILS:
    register(_name, _difference_builder(_name))
register("joint_pos", build_joint_pos)
register("joint", build_joint_target)
register("joint_vel_limits", build_joint_vel_limits)
