"""Where the feet stand during a static walk, and the support polygons of its phases.

A foot on the ground is a ground pose (x [m], y [m], yaw [rad]) of its sole frame (z = 0, flat).
A walk goes along the heading h of the start (the mean yaw of the two soles) with unit direction
d = (cos h, sin h) and lateral n = (−sin h, cos h): each step lands the swing foot
``step_length`` ahead of the stance foot along d, at the swing foot's own lateral offset along n
and with yaw h. The first step lands ``step_length`` ahead of where both feet stood, every later
one moves its foot 2 · ``step_length``; the feet alternate, the first one given by ``first``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from casplan.errors import CasplanError
from casplan.terms.balance import ground_corners, polygon_parameter, support_polygon

SIDES = ("left", "right")


def other(side: str) -> str:
    """The other foot: ``left`` ↔ ``right``."""
    return SIDES[1 - SIDES.index(side)]


@dataclass(frozen=True)
class Step:
    """One step of a walk.

    Attributes:
        index: 1, 2, … in walking order.
        swing: The foot that moves (``left`` or ``right``).
        feet: Ground poses (x, y, yaw) of both feet before the step, by side.
        target: The swing foot's ground pose after the step.
    """

    index: int
    swing: str
    feet: Mapping[str, np.ndarray]
    target: np.ndarray

    @property
    def stance(self) -> str:
        return other(self.swing)

    @property
    def after(self) -> dict[str, np.ndarray]:
        """Ground poses of both feet after the step."""
        return {self.swing: self.target, self.stance: self.feet[self.stance]}


def heading(feet: Mapping[str, np.ndarray]) -> float:
    """The walking direction [rad]: the circular mean of the feet's yaws."""
    yaws = np.array([feet[s][2] for s in SIDES])
    return float(np.arctan2(np.sin(yaws).sum(), np.cos(yaws).sum()))


def plan_footsteps(feet: Mapping[str, np.ndarray], steps: int, step_length: float,
                   first: str = "left") -> list[Step]:
    """The steps of a walk from the feet's start poses (see the module docstring).

    Raises:
        CasplanError: ``steps`` below 1, a non-finite ``step_length`` or an unknown ``first``.
    """
    if steps < 1:
        raise CasplanError(f"plan_walk: steps must be at least 1, got {steps}")
    if not np.isfinite(step_length):
        raise CasplanError(f"plan_walk: step_length must be finite, got {step_length}")
    if first not in SIDES:
        raise CasplanError(f"plan_walk: first must be 'left' or 'right', got {first!r}")
    h = heading(feet)
    d, n = np.array([np.cos(h), np.sin(h)]), np.array([-np.sin(h), np.cos(h)])
    now = {s: np.asarray(feet[s], float).copy() for s in SIDES}
    out, swing = [], first
    for k in range(1, steps + 1):
        stance = now[other(swing)]
        xy = (d @ stance[:2] + step_length) * d + (n @ now[swing][:2]) * n
        target = np.array([xy[0], xy[1], h])
        out.append(Step(k, swing, dict(now), target))
        now[swing], swing = target, other(swing)
    return out


def feet_points(rects: Mapping[str, np.ndarray], feet: Mapping[str, np.ndarray],
                sides: tuple[str, ...]) -> np.ndarray:
    """(4 · len(sides), 2) ground corners of the soles of ``sides`` at their poses."""
    return np.vstack([ground_corners(rects[s], *feet[s]) for s in sides])


def support_values(points: np.ndarray, max_edges: int, path: str) -> np.ndarray:
    """A ``zmp`` polygon parameter (see :func:`casplan.terms.balance.polygon_parameter`) of the
    convex hull of ground points (k, 2).

    Raises:
        SpecError: Fewer than 3 distinct points, collinear points, or more edges than
            ``max_edges``; the message starts with ``path``.
    """
    A, c = support_polygon(points, path)
    return polygon_parameter(A, c, max_edges, path)


def hull_vertices(points: np.ndarray) -> np.ndarray:
    """(k, 2) vertices of the convex hull of ground points, counter-clockwise (for drawing)."""
    from scipy.spatial import ConvexHull

    hull = ConvexHull(np.unique(np.round(points, 9), axis=0))
    return hull.points[hull.vertices]
