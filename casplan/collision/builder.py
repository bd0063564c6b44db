"""Building a collision term's rows: the shared world, the link Jacobians, the slots."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from casplan.collision.kinematics import LinkJacobians
from casplan.collision.term import CollisionBlock, Slots
from casplan.collision.world import CollisionWorld
from casplan.terms.base import BuildContext

DEFAULT_SELF_MARGIN = 0.01
"""Self-collision margin cap [m]: fixed start/goal postures often have links ~2 cm apart."""


def shared_world(ctx: BuildContext) -> CollisionWorld:
    """The problem's collision world, built once (options from ``ctx.shared``)."""
    if "collision_world" not in ctx.shared:
        options = ctx.shared.get("collision_options", {})
        ctx.shared["collision_world"] = CollisionWorld(ctx.robot, ctx.scene, **options)
    return ctx.shared["collision_world"]


def moving_link_jacobians(kin, world: CollisionWorld, n_steps: int
                          ) -> tuple[LinkJacobians, np.ndarray]:
    """FK of the world's links that move with the group, and the parameters it uses.

    The links that do not move get their (constant) poses set in the world once, here.
    """
    moving = [link for link in kin.moving_links() if link in world.links]
    static = [link for link in world.links if link not in set(moving)]
    p = kin.parameter_values()
    q0 = np.zeros(kin.n_dof)
    world.set_link_poses({k: kin.link_transform_numeric(k, q0, p) for k in static})
    return LinkJacobians(kin, moving, n_steps), p


def shared_jacobians(ctx: BuildContext, world: CollisionWorld) -> LinkJacobians:
    """Poses and derivatives of the moving collision links, built once per problem."""
    if "collision_jacobians" not in ctx.shared:
        jac, p = moving_link_jacobians(ctx.kinematics, world, ctx.n_steps)
        ctx.shared["collision_jacobians"], ctx.shared["collision_params"] = jac, p
    return ctx.shared["collision_jacobians"]


def _slots(params: SimpleNamespace, ctx: BuildContext, fixed: frozenset[int]) -> list[Slots]:
    first, last, K = params.first_step, params.last_step, params.max_contacts
    margins = np.asarray(params.dist_pen, float)
    self_margin = (min(DEFAULT_SELF_MARGIN, float(margins.min()))
                   if params.self_collision and params.self_dist_pen is None
                   else params.self_dist_pen)
    slots: list[Slots] = []

    def add(kind: str, t: int, t1: int, margin: float, **flags) -> None:
        first_row = sum(s.count for s in slots)
        slots.append(Slots(kind, t, t1, float(margin), K, first_row, **flags))

    steps = [t for t in range(first, last + 1) if t not in fixed]
    if params.continuous:
        for t in range(first, last - params.gap + 1):
            t1 = t + params.gap
            if t in fixed and t1 in fixed:
                continue
            add("swept", t, t1, margins[t - first], fixed0=t in fixed, fixed1=t1 in fixed)
    else:
        for t in steps:
            add("obstacle", t, t, margins[t - first])
    if params.self_collision:
        for t in steps:
            add("self", t, t, self_margin)
    return slots


def _weights(slots: list[Slots], coeffs: np.ndarray, first: int) -> np.ndarray:
    return np.concatenate([np.full(s.count, coeffs[s.step - first]) for s in slots] or [[]])


def build_collision_block(params: SimpleNamespace, ctx: BuildContext, group: int, kind: int,
                          fixed_steps: frozenset[int]) -> CollisionBlock:
    """The rows of one collision term (see :mod:`casplan.collision.term`)."""
    world = shared_world(ctx)
    jacobians = shared_jacobians(ctx, world)
    slots = _slots(params, ctx, fixed_steps)
    weights = _weights(slots, np.asarray(params.coeffs, float), params.first_step)
    margins = [s.margin for s in slots] or [0.0]
    query = params.query_distance or max(float(np.max(params.dist_pen)) + 0.04, max(margins))
    return CollisionBlock(world, jacobians, ctx.kinematics.parameter_values(), slots, group,
                          kind, weights, ctx.n_dof, query, params.max_sweep_step)
