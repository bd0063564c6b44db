"""Cartesian terms: ``pose`` (a link's pose at one timestep) and ``cart_vel`` (its displacement)."""

from __future__ import annotations

from types import SimpleNamespace

import casadi as ca
import numpy as np

from casplan.sym import pose_error, pose_matrix
from casplan.terms.base import BuildContext, Residual, TermOutput, resolve_timesteps
from casplan.terms.registry import register


def _check_quaternion(wxyz: list[float], ctx: BuildContext) -> None:
    from casplan.errors import SpecError

    norm = float(np.linalg.norm(wxyz))
    if abs(norm - 1.0) > 1e-3:
        raise SpecError(
            f"{ctx.path}.params.wxyz", f"expected a unit quaternion, norm is {norm:.4g}"
        )


def build_pose(params: SimpleNamespace, ctx: BuildContext) -> list[TermOutput]:
    steps = resolve_timesteps(params.timestep, ctx, "last")
    _check_quaternion(params.wxyz, ctx)
    target = pose_matrix(params.xyz, params.wxyz)
    weights = np.concatenate([params.rot_coeffs, params.pos_coeffs])
    keep = np.flatnonzero(weights > 0)
    if keep.size == 0:
        return []
    rows, labels = [], []
    for t in steps:
        err = pose_error(ctx.link_pose(params.link, t), target)
        rows += [err[int(i)] for i in keep]
        labels += [f"t={t} {('rx', 'ry', 'rz', 'x', 'y', 'z')[i]}" for i in keep]
    return [Residual(ca.vertcat(*rows), np.tile(weights[keep], len(steps)), "eq", tuple(labels))]


def build_cart_vel(params: SimpleNamespace, ctx: BuildContext) -> list[TermOutput]:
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


register("pose", build_pose)
register("cart_vel", build_cart_vel)
