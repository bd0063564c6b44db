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
def _solve3(G: np.ndarray, b: np.ndarray, m: int, out: np.ndarray) -> bool:
    """Solve G μ = b for the leading m × m block (m ≤ 3) by Cramer's rule into ``out``;
    False when G is near singular (relative to its diagonal)."""
    scale = 0.0
    for r in range(m):
        scale = max(scale, G[r, r])
    if m == 1:
        if G[0, 0] <= 1e-24:  # two points within 1e-12 m
            return False
        out[0] = b[0] / G[0, 0]
        return True
    if m == 2:
        det = G[0, 0] * G[1, 1] - G[0, 1] * G[1, 0]
        if abs(det) <= 1e-12 * scale * scale:
            return False
        out[0] = (b[0] * G[1, 1] - G[0, 1] * b[1]) / det
        out[1] = (G[0, 0] * b[1] - b[0] * G[1, 0]) / det
        return True
    det = (G[0, 0] * (G[1, 1] * G[2, 2] - G[1, 2] * G[2, 1])
           - G[0, 1] * (G[1, 0] * G[2, 2] - G[1, 2] * G[2, 0])
           + G[0, 2] * (G[1, 0] * G[2, 1] - G[1, 1] * G[2, 0]))
    if abs(det) <= 1e-12 * scale * scale * scale:
        return False
    for c in range(3):
        M = G.copy()
        for r in range(3):
            M[r, c] = b[r]
        out[c] = (M[0, 0] * (M[1, 1] * M[2, 2] - M[1, 2] * M[2, 1])
                  - M[0, 1] * (M[1, 0] * M[2, 2] - M[1, 2] * M[2, 0])
                  + M[0, 2] * (M[1, 0] * M[2, 1] - M[1, 1] * M[2, 0])) / det
    return True


@njit(cache=True)
def _nearest_in_simplex(S: np.ndarray, k: int, v: np.ndarray) -> int:
    """The point v of conv(S[:k]) (k ≤ 4 points) nearest the origin; S keeps, in front, only
    the vertices that carry it, and their number is returned. Every face is tried (its affine
    hull's nearest point, kept when its barycentric weights are all positive): the hull's
    nearest point is the smallest of those."""
    G, b, mu = np.zeros((3, 3)), np.zeros(3), np.zeros(3)
    best, best_mask = np.inf, 1
    best_v = np.zeros(3)
    idx = np.zeros(4, np.int64)
    for mask in range(1, 1 << k):
        m = 0
        for i in range(k):
            if mask & (1 << i):
                idx[m] = i
                m += 1
        s0 = S[idx[0]]
        for r in range(m - 1):
            er = S[idx[r + 1]] - s0
            b[r] = -(er[0] * s0[0] + er[1] * s0[1] + er[2] * s0[2])
            for c in range(m - 1):
                ec = S[idx[c + 1]] - s0
                G[r, c] = er[0] * ec[0] + er[1] * ec[1] + er[2] * ec[2]
        if m > 1 and not _solve3(G, b, m - 1, mu):
            continue
        weight0, ok = 1.0, True
        for r in range(m - 1):
            weight0 -= mu[r]
            ok = ok and mu[r] > 0.0
        if not (ok and weight0 > 0.0) and m > 1:
            continue
        p0, p1, p2 = s0[0], s0[1], s0[2]
        for r in range(m - 1):
            e = S[idx[r + 1]] - s0
            p0, p1, p2 = p0 + mu[r] * e[0], p1 + mu[r] * e[1], p2 + mu[r] * e[2]
        norm2 = p0 * p0 + p1 * p1 + p2 * p2
        if norm2 < best:
            best, best_mask = norm2, mask
            best_v[0], best_v[1], best_v[2] = p0, p1, p2
    v[:] = best_v
    m = 0
    kept = S.copy()
    for i in range(k):
        if best_mask & (1 << i):
            S[m] = kept[i]
            m += 1
    return m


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
    S = np.empty((4, 3))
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
        k = _nearest_in_simplex(S, k + 1, v)
    return best
