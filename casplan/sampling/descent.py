"""The last test of a pair (:mod:`casplan.sampling.kernel`): a lower bound of two cores'
distance from the axes of Gilbert–Johnson–Keerthi's iteration, compiled.

The cores are point sets (hull vertices, box corners …) of two convex solids; D = {x − y} their
difference (x of A in B's frame, y of B). For any nonzero v the support point z = argmin_D v · z
gives the gap ``v · z / |v|`` — a lower bound of the cores' distance along the axis v/|v|, as
every unit axis's gap is. GJK moves v to the point of the simplex of support points nearest the
origin, which converges to D's nearest point (the distance) in a few steps where the 26 fixed
axes of the earlier tests leave centimetres (two hulls at an odd angle). Only bounds are taken
from it: the answer errs toward "touching" when it stops early.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from casplan.collision.gjk import keep_carriers, nearest_in_simplex

DESCENT_STEPS = 24
"""Most GJK steps of :func:`descent_gap`."""
DESCENT_TOLERANCE = 1e-4
"""When an axis's gap is this close to the iterate's length [m], the steps stop."""


@njit(cache=True)
def _support_difference(R: np.ndarray, t: np.ndarray, points: np.ndarray, first_a: int,
                        count_a: int, first_b: int, count_b: int, v: np.ndarray,
                        out: np.ndarray) -> float:
    """The point z of D = {R x + t − y} (x in A's core points, y in B's) that minimizes v · z,
    written to ``out``; returns v · z. R (3, 3), t (3,): A's frame in B's."""
    w0 = R[0, 0] * v[0] + R[1, 0] * v[1] + R[2, 0] * v[2]  # Rᵀ v: v · R x = (Rᵀ v) · x
    w1 = R[0, 1] * v[0] + R[1, 1] * v[1] + R[2, 1] * v[2]
    w2 = R[0, 2] * v[0] + R[1, 2] * v[1] + R[2, 2] * v[2]
    low, ia = np.inf, first_a
    for p in range(first_a, first_a + count_a):
        value = w0 * points[p, 0] + w1 * points[p, 1] + w2 * points[p, 2]
        if value < low:
            low, ia = value, p
    high, ib = -np.inf, first_b
    for p in range(first_b, first_b + count_b):
        value = v[0] * points[p, 0] + v[1] * points[p, 1] + v[2] * points[p, 2]
        if value > high:
            high, ib = value, p
    for r in range(3):
        out[r] = (R[r, 0] * points[ia, 0] + R[r, 1] * points[ia, 1] + R[r, 2] * points[ia, 2]
                  + t[r] - points[ib, r])
    return low + v[0] * t[0] + v[1] * t[1] + v[2] * t[2] - high


@njit(cache=True)
def descent_gap(R: np.ndarray, t: np.ndarray, points: np.ndarray, first_a: int, count_a: int,
                 first_b: int, count_b: int, toward: tuple, need: float) -> float:
    """Largest gap ``min_D û · z`` of the cores' difference D (:func:`_support_difference`)
    over the axes û of up to :data:`DESCENT_STEPS` steps of Gilbert–Johnson–Keerthi's distance
    iteration (the nearest point of a simplex of D's support points, moved toward D's point
    nearest the origin), from ``toward`` (A's centre minus B's); ``need``: stop when reached.
    Each axis's gap is a lower bound of the cores' distance, as any unit axis's is: the steps
    only make it tight where the 26 fixed axes are not (two hulls at an odd angle)."""
    v, z = np.empty(3), np.empty(3)
    S, weights = np.empty((4, 3)), np.empty(4)
    v[0], v[1], v[2] = toward[0], toward[1], toward[2]
    k, best = 0, -np.inf
    for _ in range(DESCENT_STEPS):
        norm = np.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
        if norm < 1e-12:  # the cores overlap
            return best
        gap = _support_difference(R, t, points, first_a, count_a, first_b, count_b, v, z) / norm
        if gap > best:
            best = gap
            if best >= need:
                return best
        if norm - gap < DESCENT_TOLERANCE or k == 4:  # v is D's nearest point, to tolerance
            return best
        S[k] = z
        k = keep_carriers(S, k + 1, nearest_in_simplex(S, k + 1, v, weights))
    return best
