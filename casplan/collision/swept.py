"""Continuous collision: the swept hull of each link shape between two poses vs obstacles.

For a polyhedral shape with link-frame core points ``V`` the swept hull between poses ``T0`` and
``T1`` is ``conv(T0 V ∪ T1 V)``, built as a point-cloud ``fcl.Convex`` (no qhull; python-fcl
0.7.0.11's Convex support is a maximum over its vertices). A sphere sweeps the capsule between
its two centres. Intermediate poses are not modelled (TrajOpt §3.3). Obstacles only, no self
pairs.

**Exact prefilter.** Every point of the swept hull lies within ``δ`` (the largest displacement
of a core point between the poses) of the shape at either pose, so

.. math::

    d_{swept} \\ge \\max(d_0, d_1) - δ,

and a pair is skipped when ``max(d0, d1) - δ ≥ max_distance`` (``d0``, ``d1`` the discrete
distances, a few µs each), after a cheaper AABB test of the swept points against the obstacle.

**Support points and α** (TrajOpt §3.3). ``n`` is the unit normal from the link's swept hull to
the obstacle. The link points most *toward* the obstacle maximise ``n·v``, so the support point
at pose k is the mean of the core points with ``n·v ≥ max n·v − 1e-3`` (plus ``inflate · n`` for
spheres). With ``s_k = n·p_k``: ``α = 0`` if ``s0 − s1 > 0.01`` (pose 0 is the one reaching
toward the obstacle), ``α = 1`` if ``s1 − s0 > 0.01``, else
``α = |pc − p0| / (|pc − p0| + |pc − p1|)`` (0.5 when that sum < 1e-3), ``pc`` the contact point
on the hull. The linearization is then
``d ≈ d₀ + (1−α) nᵀ(−J_{t}(p0)) Δx_t + α nᵀ(−J_{t+1}(p1)) Δx_{t+1}``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import fcl
import numpy as np

from casplan.collision.distance import contact_normal, fcl_transform, pair_distance
from casplan.collision.pairs import aabb_gap, fallback_normal, world_boxes
from casplan.collision.shapes import convex_geometry
from casplan.errors import CasplanError

if TYPE_CHECKING:
    from casplan.collision.pairs import LinkEntry, ObstacleEntry
    from casplan.collision.robot_geometry import LinkShape
    from casplan.collision.world import CollisionWorld

SUPPORT_TOL = 1e-3
"""Core points within this of the maximum support [m] are averaged into a support point."""
ALPHA_GAP = 0.01
"""Support difference [m] beyond which α is 0 or 1."""


@dataclass(frozen=True, slots=True)
class SweptContact:
    """A link shape's swept hull closer than the margin to an obstacle piece.

    Attributes:
        link: The robot link.
        shape: Index of the link's shape.
        obstacle: Obstacle name.
        obstacle_shape: Index of the obstacle's piece.
        distance: Signed distance of the swept hull to the obstacle [m].
        point_link: Witness point on the swept hull, world frame (3,) [m].
        point_obstacle: Witness point on the obstacle, world frame (3,) [m].
        normal: Unit normal from the link's hull to the obstacle (3,).
        p0_local: Support point at pose 0, link frame (3,) [m].
        p1_local: Support point at pose 1, link frame (3,) [m].
        alpha: Weight of pose 1 in the gradient (0: all on pose 0).
        distance0: Discrete signed distance at pose 0 [m].
        distance1: Discrete signed distance at pose 1 [m].
    """

    link: str
    shape: int
    obstacle: str
    obstacle_shape: int
    distance: float
    point_link: np.ndarray
    point_obstacle: np.ndarray
    normal: np.ndarray
    p0_local: np.ndarray
    p1_local: np.ndarray
    alpha: float
    distance0: float
    distance1: float


def _frame_along(u: np.ndarray) -> np.ndarray:
    """A rotation whose z column is the unit vector ``u``."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(u[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(helper, u)
    e1 /= np.linalg.norm(e1)
    return np.column_stack([e1, np.cross(u, e1), u])


def swept_object(
    V0: np.ndarray, V1: np.ndarray, inflate: float
) -> tuple[fcl.CollisionObject, float]:
    """The swept hull of core points ``V0 → V1`` (world) and the radius still to subtract.

    Polyhedra: a point-cloud Convex (radius 0). A sphere (one core point): the capsule (or
    sphere) it sweeps (radius 0). Other inflated cores: the point cloud, radius ``inflate``.
    """
    if inflate > 0.0 and len(V0) == 1:
        c0, c1 = V0[0], V1[0]
        length = float(np.linalg.norm(c1 - c0))
        if length < 1e-9:
            return fcl.CollisionObject(fcl.Sphere(inflate), fcl.Transform(c0)), 0.0
        R = _frame_along((c1 - c0) / length)
        return fcl.CollisionObject(
            fcl.Capsule(inflate, length), fcl.Transform(R, (c0 + c1) / 2.0)
        ), 0.0
    cloud = convex_geometry(np.vstack([V0, V1]), None)
    return fcl.CollisionObject(cloud, fcl.Transform()), inflate


def support_point(V: np.ndarray, n: np.ndarray, inflate: float) -> np.ndarray:
    """Mean of the core points (N, 3) maximising ``n·v`` within SUPPORT_TOL, plus ``inflate n``."""
    s = V @ n
    return V[s >= s.max() - SUPPORT_TOL].mean(axis=0) + inflate * n


def swept_alpha(p0: np.ndarray, p1: np.ndarray, pc: np.ndarray, n: np.ndarray) -> float:
    """TrajOpt's α from the support points, the contact point ``pc`` and the normal."""
    s0, s1 = float(n @ p0), float(n @ p1)
    if s0 - s1 > ALPHA_GAP:
        return 0.0
    if s1 - s0 > ALPHA_GAP:
        return 1.0
    a, b = float(np.linalg.norm(pc - p0)), float(np.linalg.norm(pc - p1))
    return 0.5 if a + b < 1e-3 else a / (a + b)


def _probe_distances(entry: LinkEntry, T: np.ndarray, targets: list[ObstacleEntry]) -> list[float]:
    """Discrete distances of a link shape at link pose ``T`` to each target obstacle piece."""
    if entry.probe is None:
        entry.probe_geom = entry.shape.make_geometry()
        entry.probe = fcl.CollisionObject(entry.probe_geom, fcl.Transform())
    Tw = T @ entry.shape.T_link_shape if entry.offset else T
    entry.probe.setTransform(fcl_transform(Tw))
    return [pair_distance(entry.probe, o.obj, entry.probe_geom, o.geom)[0] for o in targets]


def _candidates(
    world: CollisionWorld, V0: np.ndarray, V1: np.ndarray, reach: float, max_distance: float
) -> np.ndarray:
    """Obstacle pieces whose AABB is within ``max_distance`` of the swept points' AABB."""
    lo = np.minimum(V0.min(axis=0), V1.min(axis=0)) - reach
    hi = np.maximum(V0.max(axis=0), V1.max(axis=0)) + reach
    bound = aabb_gap(lo, hi, world.obstacle_lo, world.obstacle_hi)
    return np.flatnonzero((bound < max_distance) | (bound <= 0.0))


def _entry_contacts(
    world: CollisionWorld, entry: LinkEntry, T0: np.ndarray, T1: np.ndarray, max_distance: float
) -> list[SweptContact]:
    """Swept contacts of one link shape."""
    shape = entry.shape
    V0 = shape.vertices @ T0[:3, :3].T + T0[:3, 3]
    V1 = shape.vertices @ T1[:3, :3].T + T1[:3, 3]
    excess = shape.inflate + shape.shape.excess
    found = _candidates(world, V0, V1, excess, max_distance)
    if found.size == 0:
        return []
    targets = [world.obstacle_entries[i] for i in found]
    delta = float(np.sqrt(((V1 - V0) ** 2).sum(axis=1).max())) + shape.shape.excess
    d0s = _probe_distances(entry, T0, targets)
    d1s = _probe_distances(entry, T1, targets)
    out, swept = [], None
    for target, d0, d1 in zip(targets, d0s, d1s, strict=True):
        if max(d0, d1) - delta >= max_distance:
            continue
        if swept is None:
            swept = swept_object(V0, V1, shape.inflate)
        contact = _swept_contact(shape, swept, target, (V0, V1), (T0, T1), (d0, d1))
        if contact.distance < max_distance:
            out.append(contact)
    return out


def _swept_contact(
    shape: LinkShape,
    swept: tuple[fcl.CollisionObject, float],
    target: ObstacleEntry,
    V: tuple[np.ndarray, np.ndarray],
    T: tuple[np.ndarray, np.ndarray],
    discrete: tuple[float, float],
) -> SweptContact:
    """The swept contact of one hull–obstacle pair: distance, normal, supports and α."""
    d, pl, po, _, _ = pair_distance(swept[0], target.obj)
    n = contact_normal(d, pl, po, lambda: fallback_normal(swept[0], target.obj))
    d, pl = d - swept[1], pl + swept[1] * n
    p0 = support_point(V[0], n, shape.inflate)
    p1 = support_point(V[1], n, shape.inflate)
    local0 = (p0 - T[0][:3, 3]) @ T[0][:3, :3]
    local1 = (p1 - T[1][:3, 3]) @ T[1][:3, :3]
    alpha = swept_alpha(p0, p1, pl, n)
    head = (shape.link, shape.index, target.obstacle.name, target.index)
    return SweptContact(*head, d, pl, po, n, local0, local1, alpha, *discrete)


def swept_contacts(
    world: CollisionWorld,
    poses0: Mapping[str, np.ndarray],
    poses1: Mapping[str, np.ndarray],
    max_distance: float,
    links: Sequence[str] | None = None,
) -> list[SweptContact]:
    """Every link shape whose swept hull between two poses is within ``max_distance`` [m].

    Args:
        world: The collision world (its link objects and poses are not changed).
        poses0: Link → world pose (4, 4) at the first waypoint.
        poses1: Link → world pose (4, 4) at the second waypoint.
        max_distance: Margin [m]: pairs with swept distance < max_distance are returned.
        links: Links to sweep (default: every world link present in both pose maps).

    Raises:
        CasplanError: When a requested link lacks a pose in either map.
    """
    if links is None:
        chosen = [k for k in world.links if k in poses0 and k in poses1]
    else:
        chosen = [k for k in world._check_links(links) if k in world.shapes]
        missing = [k for k in chosen if k not in poses0 or k not in poses1]
        if missing:
            raise CasplanError(f"swept_contacts: no pose for links {missing} in both pose maps")
    entries = [e for k in chosen for e in world._by_link[k]]
    if not world.obstacle_entries or not entries:
        return []
    T0 = np.array([poses0[e.shape.link] for e in entries], dtype=float)
    T1 = np.array([poses1[e.shape.link] for e in entries], dtype=float)
    out: list[SweptContact] = []
    for k in _near_entries(world, entries, T0, T1, max_distance):
        out += _entry_contacts(world, entries[k], T0[k], T1[k], max_distance)
    return out


def _near_entries(
    world: CollisionWorld,
    entries: list[LinkEntry],
    T0: np.ndarray,
    T1: np.ndarray,
    max_distance: float,
) -> list[int]:
    """Entries whose link-frame boxes at both poses come within the margin of some obstacle.

    The swept hull lies in the union of the two boxes' world AABBs (one vectorized test for
    all entries; the exact vertex AABB test follows per entry).
    """
    slots = [e.slot for e in entries]
    c, h = world._box_c[slots], world._box_h[slots]
    lo0, hi0, _ = world_boxes(T0, c, h)
    lo1, hi1, _ = world_boxes(T1, c, h)
    lo, hi = np.minimum(lo0, lo1), np.maximum(hi0, hi1)
    bound = aabb_gap(
        lo[:, None, :], hi[:, None, :], world.obstacle_lo[None], world.obstacle_hi[None]
    )
    return np.flatnonzero(((bound < max_distance) | (bound <= 0.0)).any(axis=1)).tolist()
