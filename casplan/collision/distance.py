"""Signed distance between two FCL shapes, with world-frame witness points.

Conventions: ``d > 0`` separated, ``d < 0`` penetrating (``-d`` is the minimum translation
distance); ``p_a`` on A and ``p_b`` on B in the world frame; the unit normal from A to B is

.. math::

    n = (p_b - p_a) / d

in both regimes (when penetrating, ``p_b - p_a`` and ``d`` both flip). To first order a motion
``δa`` of A's witness point and ``δb`` of B's changes the distance by ``nᵀ(δb - δa)``.

Sphere–sphere and sphere–capsule pairs are computed in closed form (libccd's EPA loops forever
on near-concentric spheres); every other pair uses ``fcl.distance`` with
``enable_signed_distance=True``, nearest points, ``GST_LIBCCD`` and a fresh ``DistanceResult``
per query. Never pass BVH meshes here: their signed distances and points are wrong.
"""

from __future__ import annotations

from collections.abc import Callable

import fcl
import numpy as np

SIGNED_REQUEST = fcl.DistanceRequest(enable_nearest_points=True, enable_signed_distance=True,
                                     gjk_solver_type=fcl.GJKSolverType.GST_LIBCCD)
"""The request of every FCL signed-distance query."""
_PLAIN_REQUEST = fcl.DistanceRequest()
"""Unsigned, no points: used only to learn the geometries of a pair (closed-form cases)."""
_SPHERE = fcl.NODE_TYPE.GEOM_SPHERE
_CAPSULE = fcl.NODE_TYPE.GEOM_CAPSULE
NORMAL_EPS = 1e-7
"""|d| [m] below which the witness points are treated as coincident (normal from collide)."""
_Z = np.array([0.0, 0.0, 1.0])

DistanceTuple = tuple[float, np.ndarray, np.ndarray]


def fcl_transform(T: np.ndarray) -> fcl.Transform:
    """``fcl.Transform`` of a 4x4 pose."""
    return fcl.Transform(T[:3, :3], T[:3, 3])


def sphere_sphere(c_a: np.ndarray, r_a: float, c_b: np.ndarray, r_b: float) -> DistanceTuple:
    """Closed form: ``d = |c_b - c_a| - r_a - r_b``, points ``c_a + r_a u``, ``c_b - r_b u``.

    ``u`` is the unit vector from ``c_a`` to ``c_b`` (+z for coincident centres).
    """
    delta = np.asarray(c_b, dtype=float) - c_a
    dist = float(np.linalg.norm(delta))
    u = delta / dist if dist > 1e-12 else _Z
    return dist - r_a - r_b, c_a + r_a * u, c_b - r_b * u


def _segment_point(p0: np.ndarray, p1: np.ndarray, c: np.ndarray) -> np.ndarray:
    """The point of segment ``p0 p1`` nearest to ``c``."""
    axis = p1 - p0
    length2 = float(axis @ axis)
    s = 0.0 if length2 < 1e-24 else float(np.clip((c - p0) @ axis / length2, 0.0, 1.0))
    return p0 + s * axis


def sphere_capsule(c: np.ndarray, r: float, p0: np.ndarray, p1: np.ndarray,
                   r_cap: float) -> DistanceTuple:
    """Closed form sphere (centre ``c``, radius ``r``) vs capsule (segment ``p0 p1``, ``r_cap``).

    Returns (d, point on the sphere, point on the capsule). When the centre lies on the axis the
    direction is any unit vector perpendicular to it.
    """
    q = _segment_point(p0, p1, c)
    delta = q - c
    dist = float(np.linalg.norm(delta))
    if dist > 1e-12:
        u = delta / dist
    else:
        axis = p1 - p0
        u = np.cross(axis, [1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 * np.linalg.norm(axis) \
            else np.cross(axis, [0.0, 1.0, 0.0])
        norm = float(np.linalg.norm(u))
        u = u / norm if norm > 1e-12 else _Z
    return dist - r - r_cap, c + r * u, q - r_cap * u


def _capsule_ends(obj: fcl.CollisionObject, geom: fcl.Capsule) -> tuple[np.ndarray, np.ndarray]:
    """World end points of a capsule's axis segment."""
    t, axis = obj.getTranslation(), obj.getRotation()[:, 2] * (geom.lz / 2.0)
    return t - axis, t + axis


def _closed_form(o1: fcl.CollisionObject, g1: object, o2: fcl.CollisionObject,
                 g2: object) -> DistanceTuple:
    """Sphere–sphere or sphere–capsule (either order) in closed form."""
    if isinstance(g1, fcl.Sphere) and isinstance(g2, fcl.Sphere):
        return sphere_sphere(o1.getTranslation(), g1.radius, o2.getTranslation(), g2.radius)
    if isinstance(g1, fcl.Sphere):
        return sphere_capsule(o1.getTranslation(), g1.radius, *_capsule_ends(o2, g2), g2.radius)
    d, p_sphere, p_cap = sphere_capsule(o2.getTranslation(), g2.radius, *_capsule_ends(o1, g1),
                                        g1.radius)
    return d, p_cap, p_sphere


def pair_distance(o1: fcl.CollisionObject,
                  o2: fcl.CollisionObject) -> tuple[float, np.ndarray, np.ndarray, object, object]:
    """Signed distance of two collision objects, also usable on broadphase callback copies.

    Returns:
        (d, p1, p2, g1, g2): distance [m], world witness points on o1 and o2, and the two
        original Python geometry objects (the identity of callback copies).
    """
    t1, t2 = o1.getNodeType(), o2.getNodeType()
    res = fcl.DistanceResult()
    if (t1 == _SPHERE and t2 in (_SPHERE, _CAPSULE)) or (t1 == _CAPSULE and t2 == _SPHERE):
        fcl.distance(o1, o2, _PLAIN_REQUEST, res)
        d, p1, p2 = _closed_form(o1, res.o1, o2, res.o2)
        return d, p1, p2, res.o1, res.o2
    d = fcl.distance(o1, o2, SIGNED_REQUEST, res)
    p1, p2 = res.nearest_points
    return float(d), np.asarray(p1, dtype=float), np.asarray(p2, dtype=float), res.o1, res.o2


def signed_distance(geom_a: fcl.CollisionGeometry, T_a: np.ndarray,
                    geom_b: fcl.CollisionGeometry, T_b: np.ndarray) -> DistanceTuple:
    """Signed distance between two geometries at world poses ``T_a``, ``T_b`` (4, 4).

    Returns:
        (d, p_a, p_b): distance [m] (< 0 when penetrating) and world witness points on A and B.
    """
    o_a = fcl.CollisionObject(geom_a, fcl_transform(np.asarray(T_a, dtype=float)))
    o_b = fcl.CollisionObject(geom_b, fcl_transform(np.asarray(T_b, dtype=float)))
    d, p_a, p_b, _, _ = pair_distance(o_a, o_b)
    return d, p_a, p_b


def collide_normal(o_a: fcl.CollisionObject, o_b: fcl.CollisionObject) -> np.ndarray | None:
    """The unit contact normal from A to B of ``fcl.collide`` (None when they do not touch)."""
    request = fcl.CollisionRequest(num_max_contacts=1, enable_contact=True)
    result = fcl.CollisionResult()
    if fcl.collide(o_a, o_b, request, result) == 0 or not result.contacts:
        return None
    n = np.asarray(result.contacts[0].normal, dtype=float)
    norm = float(np.linalg.norm(n))
    return n / norm if norm > 1e-12 else None


def contact_normal(d: float, p_a: np.ndarray, p_b: np.ndarray,
                   fallback: np.ndarray | Callable[[], np.ndarray | None] | None = None
                   ) -> np.ndarray:
    """The unit normal from A to B: ``(p_b - p_a) / d``, or ``fallback`` when |d| ≈ 0.

    Args:
        d: Signed distance [m].
        p_a: World witness point on A.
        p_b: World witness point on B.
        fallback: Used when ``|d| < NORMAL_EPS``: a unit vector, or a callable returning one or
            None (e.g. ``lambda: collide_normal(o_a, o_b)``); +z as a last resort.

    Returns:
        (3,) unit vector.
    """
    delta = np.asarray(p_b, dtype=float) - p_a
    norm = float(np.linalg.norm(delta))
    if abs(d) >= NORMAL_EPS and norm > 1e-12:
        return delta / norm if d > 0 else -delta / norm
    n = fallback() if callable(fallback) else fallback
    if n is None:
        return _Z.copy()
    n = np.asarray(n, dtype=float)
    return n / float(np.linalg.norm(n))
