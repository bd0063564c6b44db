"""The ``collision`` term: a hinge on signed distances, discrete or swept (continuous).

Cost: Σ coeff · max(0, dist_pen − d) over the contact pairs of each step; as a constraint,
d ≥ dist_pen for every pair. ``continuous: true`` (the original's default) sweeps each link's
convex shapes between waypoints t and t+gap against the obstacles; self pairs are swept too
(``self_continuous``, by default when the start has links within 5 cm of each other, as most
arm starts do), else checked at the waypoints, unless ``self_collision: false``. Distances are
computed by FCL outside the CasADi graph and linearized at each iterate
(:mod:`casplan.collision.linearization`).
"""

from __future__ import annotations

from types import SimpleNamespace

from casplan.blocks import RowBlock
from casplan.collision.linearization import build_collision_block
from casplan.errors import SpecError, did_you_mean
from casplan.sqp.model import RowKind
from casplan.terms.base import BuildContext, TermOutput
from casplan.terms.registry import register


class CollisionTerm:
    """A collision term waiting for the problem's fixed steps (an
    :class:`~casplan.terms.base.ExternalTerm`); ``make_block`` builds its rows."""

    def __init__(self, params: SimpleNamespace, ctx: BuildContext) -> None:
        self.params, self.context, self.path = params, ctx.collision, ctx.path

    def make_block(self, group: int, kind: RowKind, fixed_steps: frozenset[int]) -> RowBlock:
        shaped = self.context.world.links if self.params.links else []
        for i, link in enumerate(self.params.links or []):
            if link not in shaped:
                raise SpecError(f"{self.path}.params.links[{i}]",
                                f"link '{link}' has no collision geometry")
        return build_collision_block(self.params, self.context, group, kind, fixed_steps)


AUTO_SELF_SWEEP = 0.05
"""``self_continuous`` defaults to on when a checked self pair is this close at the start [m]."""


def start_near_itself(ctx: BuildContext, distance: float = AUTO_SELF_SWEEP) -> bool:
    """Whether some checked self pair (not allowed by the ACM) is within ``distance`` [m] at the
    start (the robot's state when the problem is built)."""
    context = ctx.collision
    q = ctx.robot.joint_values(list(ctx.dofs))
    context.world.set_link_poses(context.link_poses(q))
    return bool(context.world.contacts(distance, self_collision=True, obstacles=False,
                                       links=context.poser.links))


def build_collision(params: SimpleNamespace, ctx: BuildContext) -> list[TermOutput]:
    first = ctx.check_step(params.first_step, "first_step")
    last = ctx.n_steps - 1 if params.last_step is None else params.last_step
    ctx.check_step(last, "last_step")
    if last < first:
        raise SpecError(f"{ctx.path}.params.last_step", f"expected ≥ first_step ({first})")
    params.last_step = last
    for i, link in enumerate(params.links or []):
        if link not in ctx.robot.link_names:
            raise SpecError(f"{ctx.path}.params.links[{i}]", f"unknown link '{link}' of "
                            f"{ctx.robot.name}{did_you_mean(link, ctx.robot.link_names)}")
    if params.self_continuous and params.links is not None:
        raise SpecError(f"{ctx.path}.params.self_continuous", "swept self pairs need every "
                        "moving link's poses: drop 'links' or set self_continuous: false")
    if params.self_continuous is None:
        params.self_continuous = bool(params.continuous and params.self_collision
                                      and params.links is None and start_near_itself(ctx))
    return [CollisionTerm(params, ctx)]


register("collision", build_collision)
