"""The ``collision`` term: a hinge on signed distances, discrete or swept (continuous).

Cost: Σ coeff · max(0, dist_pen − d) over the contact pairs of each step; as a constraint,
d ≥ dist_pen for every pair. ``continuous: true`` (the original's default) sweeps each link's
convex shapes between waypoints t and t+gap against the obstacles; self-collision is checked at
the waypoints (discrete) in both modes unless ``self_collision: false``. Distances are computed by
FCL outside the CasADi graph and linearized at each iterate (:mod:`casplan.collision.term`).
"""

from __future__ import annotations

import math
from types import SimpleNamespace
from typing import ClassVar

from pydantic import Field

from casplan.terms.base import BuildContext
from casplan.terms.params import (
    MAX_JOINT,
    MAX_MARGIN,
    Count,
    Float,
    Margin,
    NonNegative,
    TermParams,
    Timestep,
    Values,
)
from casplan.terms.registry import TermType, register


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
    self_collision: bool = True
    """Check link–link pairs (not allowed by the ACM) at the waypoints."""
    self_dist_pen: Margin | None = None
    """Margin of self pairs [m]; default min(0.01, dist_pen) (fixed endpoints sit close)."""
    max_contacts: Count = Field(default=8, ge=1, le=1000)
    """Rows (slots) per waypoint or segment; the closest contacts fill them."""
    max_sweep_step: Float = Field(default=math.inf, gt=0, le=MAX_JOINT)
    """Continuous: a segment whose largest joint step exceeds this is swept in pieces [rad or
    m], since the arc a link draws leaves the hull of its end poses (see collision/sweep.py).
    Off by default (the original's two-pose hull); a collision escalation turns it on."""
    query_distance: Float | None = Field(default=None, gt=0, le=2 * MAX_MARGIN)
    """Contacts farther than this are ignored [m]; default max(dist_pen) + 0.04."""




class CollisionTerm:
    """A collision term waiting for the problem's fixed steps; ``make_block`` builds its rows."""

    def __init__(self, params: SimpleNamespace, ctx: BuildContext) -> None:
        self.params, self.ctx = params, ctx

    def make_block(self, group: int, kind: int, fixed_steps: frozenset[int]):
        from casplan.collision.builder import build_collision_block

        return build_collision_block(self.params, self.ctx, group, kind, fixed_steps)


def build_collision(params: SimpleNamespace, ctx: BuildContext) -> list:
    first = ctx.check_step(params.first_step, "first_step")
    last = ctx.n_steps - 1 if params.last_step is None else params.last_step
    ctx.check_step(last, "last_step")
    if last < first:
        from casplan.errors import SpecError

        raise SpecError(f"{ctx.path}.params.last_step", f"expected ≥ first_step ({first})")
    params.last_step = last
    return [CollisionTerm(params, ctx)]


register(TermType("collision", CollisionParams, frozenset({"cost", "constraint"}), "hinge",
                  build_collision, "signed-distance hinge vs obstacles and self (FCL)"))
