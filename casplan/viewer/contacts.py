"""Contacts at each waypoint, for display: witness points, normals, distances and margins.

The colour of a contact says how its signed distance d compares with the margin d_safe of the
collision term (``dist_pen``)::

    d ≤ 0            red     (penetration)
    0 < d < d_safe   red → yellow, by d / d_safe (inside the margin: penalized)
    d ≥ d_safe       green   (clear; shown because it is within the query distance)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

DEFAULT_MARGIN = 0.025
"""Margin [m] used for colours when the problem has no collision term."""
SHOW_BEYOND = 0.04
"""Contacts up to d_safe + this [m] are shown (the collision term's default query distance)."""
RED, YELLOW, GREEN = np.array([220, 30, 30]), np.array([240, 200, 0]), np.array([40, 170, 60])


@dataclass(frozen=True)
class ShownContact:
    """One contact at one waypoint (world frame).

    Attributes:
        link: The robot link.
        other: The obstacle, or the other link of a self pair.
        distance: Signed distance d [m] (< 0: penetration depth).
        margin: The collision term's margin d_safe for this pair [m].
        point_a: Witness point on ``link`` (3,) [m].
        point_b: Witness point on ``other`` (3,) [m].
        normal: Unit normal from a to b (3,).
    """

    link: str
    other: str
    distance: float
    margin: float
    point_a: np.ndarray
    point_b: np.ndarray
    normal: np.ndarray

    @property
    def color(self) -> tuple[int, int, int]:
        """RGB 0–255 of d relative to d_safe (see the module docstring)."""
        r, g, b = (int(c) for c in contact_color(self.distance, self.margin))
        return r, g, b

    def describe(self) -> str:
        return (f"{self.link} – {self.other}: {self.distance * 1e3:.1f} mm "
                f"(margin {self.margin * 1e3:.0f} mm)")


def contact_color(distance: float, margin: float) -> np.ndarray:
    """RGB (3,) 0–255 of a signed distance [m] against a margin [m]."""
    if distance <= 0.0:
        return RED.copy()
    if distance >= margin:
        return GREEN.copy()
    s = distance / margin
    return np.round((1 - s) * RED + s * YELLOW).astype(int)


def _collision_params(problem) -> list:
    return [t.params for t in problem.spec.terms if t.type == "collision"]


def margins(problem, step: int) -> tuple[float, float, bool]:
    """(obstacle margin, self margin, self pairs checked) at a waypoint [m].

    The largest margin over the problem's collision terms; defaults when there is none.
    """
    params = _collision_params(problem)
    if not params:
        return DEFAULT_MARGIN, min(0.01, DEFAULT_MARGIN), True
    obstacle, self_margin = 0.0, 0.0
    for p in params:
        values = np.asarray(p.dist_pen, float)
        m = float(values[0] if values.size == 1 else values[np.clip(step - p.first_step, 0,
                                                                    values.size - 1)])
        obstacle = max(obstacle, m)
        self_margin = max(self_margin, p.self_dist_pen if p.self_dist_pen is not None
                          else min(0.01, m))
    return obstacle, self_margin, any(p.self_collision for p in params)


def contacts_along(problem, trajectory: np.ndarray) -> list[list[ShownContact]]:
    """The contacts at every waypoint of a (n_steps, n_dof) trajectory, closest first.

    Uses the problem's collision world (built if the problem has no collision term); an empty
    scene without self pairs gives empty lists. Call it from the thread that solves (the
    collision world is not thread-safe).
    """
    context = problem.collision
    out = []
    for t, q in enumerate(np.asarray(trajectory, float)):
        margin, self_margin, self_pairs = margins(problem, t)
        found = context.contacts_at(q, max(margin, self_margin) + SHOW_BEYOND,
                                    self_collision=self_pairs)
        shown = [ShownContact(c.link_a, c.name_b, float(c.distance),
                              self_margin if c.is_self else margin,
                              np.asarray(c.point_a, float), np.asarray(c.point_b, float),
                              np.asarray(c.normal, float)) for c in found]
        out.append(sorted(shown, key=lambda c: c.distance))
    return out
