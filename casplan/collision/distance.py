"""Signed distance between two FCL shapes, with world-frame witness points.

Conventions: ``d > 0`` separated, ``d < 0`` penetrating (``-d`` is the minimum translation
distance); ``p_a`` on A and ``p_b`` on B in the world frame; the unit normal from A to B is

.. math::

    n = (p_b - p_a) / d

in both regimes (when penetrating, ``p_b - p_a`` and ``d`` both flip). To first order a motion
``δa`` of A's witness point and ``δb`` of B's changes the distance by ``nᵀ(δb - δa)``.

Dispatch (see :mod:`casplan.collision.closed_form`):

- sphere vs sphere, capsule, box, cylinder: closed form (libccd's EPA hangs on near-concentric
  spheres, and GJK on smooth shapes leaves ~1e-4 m errors in the witness points);
- sphere vs convex: FCL between the *centre point* and the polytope (exact), inflated by r;
- capsule vs box or convex: FCL between the axis segment (a 3-point Convex) and the polytope,
  inflated by r;
- everything else: ``fcl.distance`` with ``enable_signed_distance=True``, nearest points,
  ``GST_LIBCCD`` and a fresh ``DistanceResult`` per query (witness points of smooth shapes —
  cylinders, capsules against each other — are good to ~1e-4 m).

Never pass BVH meshes here: their signed distances and points are wrong.
"""

from __future__ import annotations

from collections.abc import Callable

import fcl
import numpy as np

from casplan.collision.closed_form import (
    DistanceTuple,
    inflate,
    point_box,
    point_cylinder,
    sphere_capsule,
    sphere_sphere,
)
from casplan.errors import CasplanError

SIGNED_REQUEST = fcl.DistanceRequest(
    enable_nearest_points=True,
    enable_signed_distance=True,
    gjk_solver_type=fcl.GJKSolverType.GST_LIBCCD,
)
"""The request of every FCL signed-distance query."""
_PLAIN_REQUEST = fcl.DistanceRequest()
"""Unsigned, no points: used only to learn the geometries of a callback pair."""
_SPHERE = fcl.NODE_TYPE.GEOM_SPHERE
_CAPSULE = fcl.NODE_TYPE.GEOM_CAPSULE
_ROUND = (_SPHERE, _CAPSULE)
_POINT = fcl.Sphere(0.0)
NORMAL_EPS = 1e-7
"""|d| [m] below which the witness points are treated as coincident (normal from collide)."""
_Z = np.array([0.0, 0.0, 1.0])


def fcl_transform(T: np.ndarray) -> fcl.Transform:
    """``fcl.Transform`` of a 4x4 pose."""
    return fcl.Transform(T[:3, :3], T[:3, 3])


def _pose(obj: fcl.CollisionObject) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = obj.getRotation(), obj.getTranslation()
    return T


def _capsule_ends(obj: fcl.CollisionObject, geom: fcl.Capsule) -> tuple[np.ndarray, np.ndarray]:
    """World end points of a capsule's axis segment."""
    t, axis = obj.getTranslation(), obj.getRotation()[:, 2] * (geom.lz / 2.0)
    return t - axis, t + axis


def _fcl(o1: fcl.CollisionObject, o2: fcl.CollisionObject) -> DistanceTuple:
    res = fcl.DistanceResult()
    d = fcl.distance(o1, o2, SIGNED_REQUEST, res)
    p1, p2 = res.nearest_points
    return d, p1, p2


def _sphere_vs(c: np.ndarray, r: float, o2: fcl.CollisionObject, g2: object) -> DistanceTuple:
    """A sphere (centre, radius) vs another object: closed form or point query, inflated."""
    if isinstance(g2, fcl.Sphere):
        return sphere_sphere(c, r, o2.getTranslation(), g2.radius)
    if isinstance(g2, fcl.Capsule):
        return sphere_capsule(c, r, *_capsule_ends(o2, g2), g2.radius)
    if isinstance(g2, fcl.Box):
        found = inflate(c, r, *point_box(c, _pose(o2), np.asarray(g2.side) / 2.0))
    elif isinstance(g2, fcl.Cylinder):
        found = inflate(c, r, *point_cylinder(c, _pose(o2), g2.radius, g2.lz))
    elif isinstance(g2, fcl.Convex):
        d, _, q = _fcl(fcl.CollisionObject(_POINT, fcl.Transform(c)), o2)
        found = inflate(c, r, d, q)
    else:
        found = None
    if found is not None:
        return found
    return _fcl(fcl.CollisionObject(fcl.Sphere(r), fcl.Transform(c)), o2)


def _capsule_vs(o1: fcl.CollisionObject, g1: fcl.Capsule, o2: fcl.CollisionObject) -> DistanceTuple:
    """A capsule vs a polytope: its axis segment (3-point Convex) vs the polytope, inflated."""
    from casplan.collision.shapes import convex_geometry

    p0, p1 = _capsule_ends(o1, g1)
    segment = fcl.CollisionObject(convex_geometry(np.array([p0, p1, (p0 + p1) / 2.0]), None))
    d, q1, q2 = _fcl(segment, o2)
    n = (q2 - q1) / d if abs(d) > 1e-12 else None
    if n is None:
        return _fcl(o1, o2)
    return d - g1.radius, q1 + g1.radius * n, q2


def _sphere_first(o1: fcl.CollisionObject, g1: object, o2: fcl.CollisionObject, g2: object
                  ) -> DistanceTuple:
    assert isinstance(g1, fcl.Sphere)
    return _sphere_vs(o1.getTranslation(), g1.radius, o2, g2)


def _capsule_first(o1: fcl.CollisionObject, g1: object, o2: fcl.CollisionObject, g2: object
                   ) -> DistanceTuple:
    assert isinstance(g1, fcl.Capsule)
    return _capsule_vs(o1, g1, o2)


def _by_fcl(o1: fcl.CollisionObject, g1: object, o2: fcl.CollisionObject, g2: object
            ) -> DistanceTuple:
    return _fcl(o1, o2)


PairFunction = Callable[[fcl.CollisionObject, object, fcl.CollisionObject, object],
                        DistanceTuple]
_T = fcl.NODE_TYPE
_SOLID = (_T.GEOM_BOX, _T.GEOM_CONVEX, _T.GEOM_CYLINDER, _T.GEOM_CAPSULE, _T.GEOM_SPHERE)
PAIRS: dict[tuple[int, int], PairFunction] = {
    **{(_T.GEOM_SPHERE, b): _sphere_first for b in _SOLID},
    (_T.GEOM_CAPSULE, _T.GEOM_BOX): _capsule_first,
    (_T.GEOM_CAPSULE, _T.GEOM_CONVEX): _capsule_first,
    **{(a, b): _by_fcl for a in (_T.GEOM_BOX, _T.GEOM_CONVEX, _T.GEOM_CYLINDER, _T.GEOM_CAPSULE)
       for b in (_T.GEOM_BOX, _T.GEOM_CONVEX, _T.GEOM_CYLINDER, _T.GEOM_CAPSULE)
       if _T.GEOM_CAPSULE not in (a, b) or {a, b} <= {_T.GEOM_CAPSULE, _T.GEOM_CYLINDER}},
}
"""The one dispatch table of signed distances, keyed by the pair of FCL node types (looked up
in both orders; see the module docstring). A pair missing here — a BVH mesh, a plane — fails
loudly, naming both."""


_NAMES = {getattr(_T, n): n.removeprefix("GEOM_") for n in dir(_T) if n.isupper()}


def _pair_function(t1: int, t2: int) -> tuple[PairFunction, bool]:
    """(function, swapped) for node types t1, t2; swapped: call it with the objects swapped."""
    found = PAIRS.get((t1, t2))
    if found is not None:
        return found, False
    found = PAIRS.get((t2, t1))
    if found is not None:
        return found, True
    raise CasplanError(f"no signed distance between {_NAMES.get(t1, t1)} and "
                       f"{_NAMES.get(t2, t2)} (BVH meshes and planes are not supported: use "
                       "convex shapes)")


def pair_distance(
    o1: fcl.CollisionObject, o2: fcl.CollisionObject, g1: object = None, g2: object = None
) -> tuple[float, np.ndarray, np.ndarray, object, object]:
    """Signed distance of two collision objects, also usable on broadphase callback copies.

    Args:
        o1: First object (or a callback copy).
        o2: Second object.
        g1: o1's geometry when known (saves an identity query for spheres and capsules).
        g2: o2's geometry when known.

    Returns:
        (d, p1, p2, g1, g2): distance [m], world witness points on o1 and o2, and the two
        original Python geometry objects (the identity of callback copies; None for non-round
        pairs when not given).

    Raises:
        CasplanError: A pair of shapes without an exact signed distance (see :data:`PAIRS`).
    """
    t1, t2 = o1.getNodeType(), o2.getNodeType()
    function, swapped = _pair_function(t1, t2)
    if t1 in _ROUND or t2 in _ROUND:
        if g1 is None or g2 is None:
            res = fcl.DistanceResult()
            fcl.distance(o1, o2, _PLAIN_REQUEST, res)
            g1, g2 = res.o1, res.o2
        if swapped:
            d, p2, p1 = function(o2, g2, o1, g1)
        else:
            d, p1, p2 = function(o1, g1, o2, g2)
        return d, p1, p2, g1, g2
    res = fcl.DistanceResult()
    d = fcl.distance(o1, o2, SIGNED_REQUEST, res)
    p1, p2 = res.nearest_points
    return d, p1, p2, res.o1, res.o2


def signed_distance(
    geom_a: fcl.CollisionGeometry, T_a: np.ndarray, geom_b: fcl.CollisionGeometry, T_b: np.ndarray
) -> DistanceTuple:
    """Signed distance between two geometries at world poses ``T_a``, ``T_b`` (4, 4).

    Returns:
        (d, p_a, p_b): distance [m] (< 0 when penetrating) and world witness points on A and B.
    """
    o_a = fcl.CollisionObject(geom_a, fcl_transform(np.asarray(T_a, dtype=float)))
    o_b = fcl.CollisionObject(geom_b, fcl_transform(np.asarray(T_b, dtype=float)))
    d, p_a, p_b, _, _ = pair_distance(o_a, o_b, geom_a, geom_b)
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


def contact_normal(
    d: float,
    p_a: np.ndarray,
    p_b: np.ndarray,
    fallback: np.ndarray | Callable[[], np.ndarray | None] | None = None,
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
