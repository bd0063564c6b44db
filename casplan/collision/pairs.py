"""Contact records, world entries and the vectorized pair bounds of :mod:`casplan.collision.world`.

Lower bounds on the distance between two shapes (both exact, both cheap):

- **AABB gap**: ``|max(lo_b - hi_a, lo_a - hi_b, 0)|`` for world axis-aligned boxes containing
  the shapes. A link shape's box is ``c_w ± |R| h`` for the link-frame box (centre ``c``, half
  extents ``h``) around its core points (grown by the inflation radius and the core excess).
- **Oriented boxes** (separating axes, the 6 face normals only): for each axis ``u`` of either
  box, ``|u·(c_b - c_a)| - Σ_k |u·a_k| h_k - Σ_k |u·b_k| g_k``; the largest (clipped at 0).
- **Bounding spheres**: ``|c_a - c_b| - r_a - r_b`` (also a bound on the *signed* distance).

The box bounds are clipped at 0, so they bound the unsigned separation only: a pair passes
when its bound is below the margin *or* zero.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import fcl
import numpy as np

from casplan.collision.distance import NORMAL_EPS, collide_normal, pair_distance
from casplan.collision.robot_geometry import LinkShape
from casplan.collision.shapes import Shape
from casplan.scene import Obstacle


@dataclass(slots=True)
class Contact:
    """One pair closer than the query margin (a plain record: treat it as read-only).

    Attributes:
        link_a: The robot link (always a link).
        name_b: The obstacle name, or the other link for a self pair.
        is_self: True for a link–link pair.
        shape_a: Index of link_a's shape.
        shape_b: Index of the obstacle's piece, or of link b's shape.
        distance: Signed distance [m] (< 0: penetration depth).
        point_a: Witness point on link_a, world frame (3,) [m].
        point_b: Witness point on b, world frame (3,) [m].
        normal: Unit normal from a to b, world frame (3,): ``d(Δ) ≈ d + nᵀ(Δp_b − Δp_a)``.
        point_a_local: ``point_a`` in link_a's frame (3,) [m].
        point_b_local: ``point_b`` in link b's frame for self pairs; None otherwise.
    """

    link_a: str
    name_b: str
    is_self: bool
    shape_a: int
    shape_b: int
    distance: float
    point_a: np.ndarray
    point_b: np.ndarray
    normal: np.ndarray
    point_a_local: np.ndarray
    point_b_local: np.ndarray | None


@dataclass(eq=False)
class LinkEntry:
    """One link shape in a world.

    Attributes:
        shape: The link shape.
        geom: Its FCL geometry (owned by ``obj`` only).
        obj: Its FCL object, moved lazily to the link pose when a query needs it.
        slot: Its row in the world's arrays.
        offset: True when ``T_link_shape`` is not the identity.
        probe: A second object for swept queries, made on first use.
        probe_geom: The probe's own geometry instance.
    """

    shape: LinkShape
    geom: Any
    obj: fcl.CollisionObject
    slot: int
    offset: bool
    probe: fcl.CollisionObject | None = None
    probe_geom: Any = None


@dataclass(eq=False)
class ObstacleEntry:
    """One obstacle piece in a world (its FCL object follows the obstacle's pose)."""

    obstacle: Obstacle
    index: int
    shape: Shape
    geom: Any
    obj: fcl.CollisionObject


def collect(o1: fcl.CollisionObject, o2: fcl.CollisionObject, data: Any) -> tuple[bool, float]:
    """Broadphase callback: keep every pair with d < margin; never stop, radius = margin."""
    margin, found = data
    d, p1, p2, g1, g2 = pair_distance(o1, o2)
    if d < margin:
        found.append((g1, g2, d, p1, p2))
    return False, margin


def fallback_normal(o_a: fcl.CollisionObject, o_b: fcl.CollisionObject) -> np.ndarray:
    """The collide normal from A to B, else the direction between the objects' origins."""
    n = collide_normal(o_a, o_b)
    return n if n is not None else o_b.getTranslation() - o_a.getTranslation()


def normal_of(
    d: float, p_a: np.ndarray, p_b: np.ndarray, fallback: Callable[[], np.ndarray]
) -> np.ndarray:
    """Unit normal from A to B, ``(p_b - p_a) / d`` (fast path of ``contact_normal``)."""
    if d >= NORMAL_EPS or d <= -NORMAL_EPS:
        n = (p_b - p_a) / d
        nn = n @ n
        if abs(nn - 1.0) < 1e-9:  # |p_b - p_a| = |d| up to rounding (FCL, closed forms)
            return n
        if nn > 0.25:
            return n / math.sqrt(nn)
    n = np.asarray(fallback(), dtype=float)
    norm = float(np.linalg.norm(n))
    return n / norm if norm > 1e-12 else np.array([0.0, 0.0, 1.0])


def to_local(T: np.ndarray, p: np.ndarray) -> np.ndarray:
    """A world point in the frame of pose ``T``: ``Rᵀ (p - t)``."""
    return (p - T[:3, 3]) @ T[:3, :3]


def link_boxes(shapes: list[LinkShape]) -> tuple[np.ndarray, np.ndarray]:
    """Link-frame boxes (centres (n, 3), half extents (n, 3)) around each shape's core points."""
    centres, halves = [], []
    for shape in shapes:
        grow = shape.shape.inflate + shape.shape.excess
        lo, hi = shape.vertices.min(axis=0) - grow, shape.vertices.max(axis=0) + grow
        centres.append((lo + hi) / 2.0)
        halves.append((hi - lo) / 2.0)
    return np.array(centres).reshape(-1, 3), np.array(halves).reshape(-1, 3)


def world_boxes(
    T: np.ndarray, centres: np.ndarray, halves: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World (lo, hi, centre) of link-frame boxes under link poses ``T`` (n, 4, 4)."""
    R = T[:, :3, :3]
    c = np.einsum("nij,nj->ni", R, centres) + T[:, :3, 3]
    ext = np.einsum("nij,nj->ni", np.abs(R), halves)
    return c - ext, c + ext, c


def aabb_gap(lo_a: np.ndarray, hi_a: np.ndarray, lo_b: np.ndarray, hi_b: np.ndarray) -> np.ndarray:
    """Distance lower bound between boxes (broadcasting over leading axes); 0 when overlapping."""
    gap = np.maximum(np.maximum(lo_b - hi_a, lo_a - hi_b), 0.0)
    return np.sqrt((gap * gap).sum(axis=-1))


def obb_gap(
    Ra: np.ndarray, ca: np.ndarray, ha: np.ndarray, Rb: np.ndarray, cb: np.ndarray, hb: np.ndarray
) -> np.ndarray:
    """Separating-axis distance lower bound of oriented boxes, face axes only (vectorized).

    Args:
        Ra: (K, 3, 3) rotations of boxes A (columns: their axes); ``ca`` (K, 3) world centres;
            ``ha`` (K, 3) half extents. ``Rb``, ``cb``, ``hb`` likewise for boxes B.

    Returns:
        (K,) lower bounds [m], 0 when no face axis separates the boxes.
    """
    axes = np.concatenate([Ra, Rb], axis=2)
    Ut = axes.transpose(0, 2, 1)
    reach = np.abs(Ut @ axes) @ np.concatenate([ha, hb], axis=1)[:, :, None]
    gap = np.abs(Ut @ (cb - ca)[:, :, None]) - reach
    return np.maximum(gap.max(axis=(1, 2)), 0.0)
