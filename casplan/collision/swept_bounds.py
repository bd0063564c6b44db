"""The swept pairs' first filter, compiled: projection bounds of every link shape × piece.

:func:`casplan.collision.swept._candidates` asks, for each link shape swept between two poses
and each obstacle piece, for a lower bound of their distance — the gap of the swept core
points' world AABB to the piece's, and the largest gap of their projections on the piece box's
axes — and keeps the pairs it does not rule out. In NumPy that is a dozen (shapes × pieces × 3)
temporaries per segment: ~4 ms a segment against the thousand boxes of a depth image (0.1 s of
every evaluation of a 24-waypoint drive-and-reach). This loop computes the same bounds, in the
same order, without them; :func:`place_cores` places the core points and their extents
along the axes at every pose of a stack in one loop (a third of NumPy's time: its stacked
3 × 3 products are slow). :func:`self_candidates` does the same for the swept self pairs'
filter (:func:`casplan.collision.swept_self._candidates`: ~0.4 ms a segment in NumPy for the
Panda's few dozen pairs, a tenth of its solve time).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from casplan.collision.box_gaps import box_gap


@njit(cache=True)
def swept_candidates(lo: np.ndarray, hi: np.ndarray, piece_lo: np.ndarray, piece_hi: np.ndarray,
                     index: np.ndarray, axis_lo: np.ndarray, axis_hi: np.ndarray,
                     reach: np.ndarray, max_distance: float
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(shape, piece, lower bound) of the pairs the bounds leave, shape-major.

    Args:
        lo, hi: (E, u) the swept core points' extent along each projection axis (the world
            axes first) [m].
        piece_lo, piece_hi: (M, 3) the pieces' world AABBs [m].
        index, axis_lo, axis_hi: (3M,) for axis k of piece j (entry 3j + k) its row among the
            projection axes and the piece's interval along it [m].
        reach: (E,) each shape's inflation radius plus core excess [m].
        max_distance: Pairs whose bound minus reach reaches this are left out [m].

    Returns:
        shape (K,), piece (K,) and their bound on the swept distance (K,) [m]: the core
        bound minus the reach, −inf where the boxes overlap (every pair kept then).
    """
    E = lo.shape[0]
    near = _near_pieces(lo, hi, piece_lo, piece_hi, reach, max_distance)
    shapes = np.empty(E * near.size, np.int64)
    pieces = np.empty(E * near.size, np.int64)
    bounds = np.empty(E * near.size)
    n = 0
    for s in range(E):
        for j in near:
            bound = box_gap(lo[s], hi[s], piece_lo[j], piece_hi[j])
            for k in range(3):
                e, u = 3 * j + k, index[3 * j + k]
                bound = max(bound, axis_lo[e] - hi[s, u], lo[s, u] - axis_hi[e])
            if bound <= 0.0 or bound - reach[s] < max_distance:
                shapes[n], pieces[n] = s, j
                bounds[n] = bound - reach[s] if bound > 0.0 else -np.inf
                n += 1
    return shapes[:n], pieces[:n], bounds[:n]


@njit(cache=True)
def place_cores(T: np.ndarray, cores: np.ndarray, counts: np.ndarray, axes: np.ndarray,
                points: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> None:
    """World core points of link shapes and their extent along projection axes, at a stack
    of poses: for pose t and shape e with rotation R and translation p (``T[t, e]``),

    .. math::

        P_{te} = R\\,V_e + p, \\qquad lo_{teu} = \\min_k a_u \\cdot P_{te,k}, \\qquad
        hi_{teu} = \\max_k a_u \\cdot P_{te,k}

    over the first ``counts[e]`` columns of the link-frame cores ``V_e`` (the rest of
    ``points[t, e]`` is padded with the first point, as the cores are).

    Args:
        T: (n, E, 4, 4) world poses of the shapes' links.
        cores: (E, 3, N) link-frame core points [m], padded.
        counts: (E,) each core's number of points.
        axes: (u, 3) unit projection axes (the world axes first).
        points: (n, E, 3, N) out: world core points [m].
        lo, hi: (n, E, u) out: smallest and largest projection on each axis [m].
    """
    n, E, N, u = T.shape[0], T.shape[1], cores.shape[2], axes.shape[0]
    low, high = np.empty(u), np.empty(u)
    for t in range(n):
        for e in range(E):
            R, P, V = T[t, e], points[t, e], cores[e]
            low[:] = np.inf
            high[:] = -np.inf
            for k in range(counts[e]):
                v0, v1, v2 = V[0, k], V[1, k], V[2, k]
                x = (R[0, 0] * v0 + R[0, 1] * v1 + R[0, 2] * v2) + R[0, 3]
                y = (R[1, 0] * v0 + R[1, 1] * v1 + R[1, 2] * v2) + R[1, 3]
                z = (R[2, 0] * v0 + R[2, 1] * v1 + R[2, 2] * v2) + R[2, 3]
                P[0, k], P[1, k], P[2, k] = x, y, z
                for a in range(u):
                    q = axes[a, 0] * x + axes[a, 1] * y + axes[a, 2] * z
                    low[a] = min(low[a], q)
                    high[a] = max(high[a], q)
            lo[t, e, :] = low
            hi[t, e, :] = high
            for k in range(counts[e], N):
                P[0, k], P[1, k], P[2, k] = P[0, 0], P[1, 0], P[2, 0]


@njit(cache=True)
def _near_pieces(lo: np.ndarray, hi: np.ndarray, piece_lo: np.ndarray, piece_hi: np.ndarray,
                 reach: np.ndarray, max_distance: float) -> np.ndarray:
    """The pieces (ascending) whose AABB gap to the box around every shape's world extent,
    minus the largest reach, is below ``max_distance``: every other pair's AABB gap, a lower
    bound of its ``bound``, already rules it out (a scene of a thousand voxel boxes keeps the
    few near the links before the pairs are bounded one by one)."""
    E, M = lo.shape[0], piece_lo.shape[0]
    box_lo, box_hi = np.full(3, np.inf), np.full(3, -np.inf)
    for s in range(E):
        for k in range(3):
            box_lo[k] = min(box_lo[k], lo[s, k])
            box_hi[k] = max(box_hi[k], hi[s, k])
    largest = reach.max() if E else 0.0
    keep = np.empty(M, np.int64)
    n = 0
    for j in range(M):
        gap = box_gap(box_lo, box_hi, piece_lo[j], piece_hi[j])
        if gap == 0.0 or gap - largest < max_distance:
            keep[n] = j
            n += 1
    return keep[:n]


@njit(cache=True)
def _relative(T: np.ndarray, b: int, a: int, out: np.ndarray) -> None:
    """out = T[b]⁻¹ T[a] for rigid transforms T (n, 4, 4): a's pose in b's frame."""
    for r in range(3):
        for c in range(3):
            out[r, c] = T[b, 0, r] * T[a, 0, c] + T[b, 1, r] * T[a, 1, c] + T[b, 2, r] * T[a, 2, c]
        out[r, 3] = (T[b, 0, r] * (T[a, 0, 3] - T[b, 0, 3]) + T[b, 1, r] * (T[a, 1, 3] - T[b, 1, 3])
                     + T[b, 2, r] * (T[a, 2, 3] - T[b, 2, 3]))
    out[3, 0] = out[3, 1] = out[3, 2] = 0.0
    out[3, 3] = 1.0


@njit(cache=True)
def _apply(M: np.ndarray, p: np.ndarray, out: np.ndarray) -> None:
    for r in range(3):
        out[r] = M[r, 0] * p[0] + M[r, 1] * p[1] + M[r, 2] * p[2] + M[r, 3]


@njit(cache=True)
def self_candidates(T0: np.ndarray, T1: np.ndarray, owner: np.ndarray, A: np.ndarray,
                    B: np.ndarray, centre: np.ndarray, radius: np.ndarray, corners: np.ndarray,
                    lo: np.ndarray, hi: np.ndarray, max_distance: float
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(pair, lower bound, rel₀, rel₁) of the self pairs (A[k] swept, B[k] fixed in its frame)
    the sphere and box bounds leave, in pair order.

    Args:
        T0, T1: (L, 4, 4) world poses of the links at the two poses.
        owner: (n,) the link (index into T0, T1) of each shape.
        A, B: (K,) the swept shape and the other of each pair.
        centre, radius: (n, 3), (n,) bounding spheres in the link frames [m].
        corners: (n, 8, 3) corners of each shape's link-frame box; ``lo``, ``hi`` (n, 3) the
            box [m].
        max_distance: Pairs whose bound reaches this are left out [m].

    Returns:
        The kept pairs' indices into A (m,), their bound (m,) — the larger of the sphere
        bound ``dist(c_b, [c′₀, c′₁]) − r_a − r_b`` and the gap of the box around a's corners
        at both poses to b's box (when positive) — and a's pose in b's frame at each pose
        (m, 4, 4).
    """
    K = A.shape[0]
    keep = np.empty(K, np.int64)
    low = np.empty(K)
    rel0 = np.empty((K, 4, 4))
    rel1 = np.empty((K, 4, 4))
    c0, c1, p = np.empty(3), np.empty(3), np.empty(3)
    box_lo, box_hi = np.empty(3), np.empty(3)
    n = 0
    for k in range(K):
        a, b = A[k], B[k]
        _relative(T0, owner[b], owner[a], rel0[n])
        _relative(T1, owner[b], owner[a], rel1[n])
        _apply(rel0[n], centre[a], c0)
        _apply(rel1[n], centre[a], c1)
        den = s = 0.0
        for r in range(3):
            den += (c1[r] - c0[r]) ** 2
            s += (centre[b, r] - c0[r]) * (c1[r] - c0[r])
        s = min(max(s / den, 0.0), 1.0) if den > 1e-18 else 0.0
        g2 = 0.0
        for r in range(3):
            g2 += (centre[b, r] - c0[r] - s * (c1[r] - c0[r])) ** 2
        gap = np.sqrt(g2) - radius[a] - radius[b]
        if gap >= max_distance:
            continue
        box_lo[:] = np.inf
        box_hi[:] = -np.inf
        for rel in (rel0[n], rel1[n]):
            for i in range(8):
                _apply(rel, corners[a, i], p)
                for r in range(3):
                    box_lo[r] = min(box_lo[r], p[r])
                    box_hi[r] = max(box_hi[r], p[r])
        b2 = 0.0
        for r in range(3):
            d = max(lo[b, r] - box_hi[r], box_lo[r] - hi[b, r], 0.0)
            b2 += d * d
        box = np.sqrt(b2)
        if box > 0.0 and box >= max_distance:
            continue
        keep[n], low[n] = k, max(gap, box if box > 0.0 else -np.inf)
        n += 1
    return keep[:n], low[:n], rel0[:n], rel1[:n]


def warm_up() -> None:
    """Compile (or load from numba's disk cache) :func:`swept_candidates`,
    :func:`place_cores`, :func:`self_candidates`, the compiled swept passes
    (:func:`casplan.collision.swept_compiled.warm_up`) and the certificate's distances
    (:func:`casplan.collision.core_distance.warm_up`) for the arrays the collision rows pass,
    so that no solve is charged for them."""
    from casplan.collision.box_gaps import warm_up as warm_up_boxes
    from casplan.collision.core_distance import warm_up as warm_up_distances
    from casplan.collision.swept_compiled import warm_up as warm_up_passes

    warm_up_passes()
    warm_up_distances()
    warm_up_boxes()
    one, three = np.zeros((1, 3)), np.zeros(3)
    swept_candidates(one, one, one, one, np.zeros(3, np.int64), three, three, np.zeros(1), 0.1)
    place_cores(np.tile(np.eye(4), (1, 1, 1, 1)), np.zeros((1, 3, 1)), np.ones(1, np.int64),
                np.eye(3), np.empty((1, 1, 3, 1)), np.empty((1, 1, 3)), np.empty((1, 1, 3)))
    poses, pair = np.tile(np.eye(4), (2, 1, 1)), np.zeros(1, np.int64)
    self_candidates(poses, poses, np.arange(2), pair, pair + 1, np.zeros((2, 3)), np.ones(2),
                    np.zeros((2, 8, 3)), np.zeros((2, 3)), np.zeros((2, 3)), 0.1)
