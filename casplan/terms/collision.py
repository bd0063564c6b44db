"""The ``collision`` term: a hinge on signed distances, discrete or swept (continuous).

Cost: Σ coeff · max(0, dist_pen − d) over the contact pairs of each step; as a constraint,
d ≥ dist_pen for every pair. ``continuous: true`` (the original's default) sweeps each link's
convex shapes between waypoints t and t+gap against the obstacles; self-collision is checked at
the waypoints (discrete) in both modes unless ``self_collision: false``. Distances are computed by
FCL outside the CasADi graph and linearized at each iterate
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
    return [CollisionTerm(params, ctx)]


register("collision", build_collision)
