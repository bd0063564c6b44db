"""Axis-aligned box gaps of link boxes × obstacle pieces, compiled.

The broadphase of a query (:meth:`casplan.collision.world.CollisionWorld.contacts`) and the
certificate's cheap bounds (:mod:`casplan.certify.clearance`) take the gap of every link box to
every obstacle piece's box,

    gap(a, b) = ‖max(lo_b − hi_a, lo_a − hi_b, 0)‖₂   [m],

0 where the boxes overlap. In NumPy (:func:`casplan.collision.pairs.aabb_gap`, broadcasting)
that is half a dozen (links × pieces × 3) temporaries: ~25 ms a query for the PR2's link boxes
against the 1500 voxel boxes of two depth images, most of a drive-and-reach's collision time.
These loops compute the same gaps (the same operations in the same order: the same bits)
without them.

:func:`near_self_pairs` is the self pairs' filter (:meth:`casplan.collision.self_pairs.
SelfPairs.near`): the bounding-sphere bound, then the oriented boxes' separating-axis bound
(face axes, as :func:`casplan.collision.pairs.obb_gap`) — in NumPy ~0.65 ms a query over the
PR2's 10 000 pairs of V-HACD pieces, a dozen microseconds here.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def box_gap(lo: np.ndarray, hi: np.ndarray, other_lo: np.ndarray, other_hi: np.ndarray
            ) -> float:
    """The gap [m] between the axis-aligned boxes [lo, hi] and [other_lo, other_hi] (their
    first three coordinates: the world axes); 0 where they overlap."""
    g2 = 0.0
    for k in range(3):
        d = max(other_lo[k] - hi[k], lo[k] - other_hi[k], 0.0)
        g2 += d * d
    return np.sqrt(g2)


@njit(cache=True)
def box_gaps(lo: np.ndarray, hi: np.ndarray, other_lo: np.ndarray, other_hi: np.ndarray
             ) -> np.ndarray:
    """(N, M) gaps [m] of the boxes [lo, hi] (N, 3) to the boxes [other_lo, other_hi] (M, 3)."""
    N, M = lo.shape[0], other_lo.shape[0]
    out = np.empty((N, M))
    for i in range(N):
        for j in range(M):
            out[i, j] = box_gap(lo[i], hi[i], other_lo[j], other_hi[j])
    return out


@njit(cache=True)
def near_box_pairs(lo: np.ndarray, hi: np.ndarray, other_lo: np.ndarray, other_hi: np.ndarray,
                   rows: np.ndarray, margin: float) -> tuple[np.ndarray, np.ndarray]:
    """(i, j) of the box pairs whose gap is below ``margin`` [m] or 0 (overlapping), for the
    boxes i where ``rows[i]``, in row-major order (``np.nonzero`` of the gap matrix's test)."""
    N, M = lo.shape[0], other_lo.shape[0]
    first = np.empty(N * M, np.int64)
    second = np.empty(N * M, np.int64)
    n = 0
    for i in range(N):
        if not rows[i]:
            continue
        for j in range(M):
            gap = box_gap(lo[i], hi[i], other_lo[j], other_hi[j])
            if gap < margin or gap <= 0.0:
                first[n], second[n] = i, j
                n += 1
    return first[:n], second[:n]


@njit(cache=True)
def obb_gap_one(Ra: np.ndarray, ca: np.ndarray, ha: np.ndarray, Rb: np.ndarray,
                cb: np.ndarray, hb: np.ndarray) -> float:
    """Separating-axis lower bound [m] of the distance of two oriented boxes, face axes only:
    the largest over the six axes u (the columns of ``Ra`` and ``Rb``) of
    ``|u·(cb − ca)| − Σ_k |u·a_k| ha_k − Σ_k |u·b_k| hb_k``, 0 when none separates."""
    best = 0.0
    for side in range(2):
        R = Ra if side == 0 else Rb
        for axis in range(3):
            u0, u1, u2 = R[0, axis], R[1, axis], R[2, axis]
            reach = 0.0
            for k in range(3):
                reach += abs(u0 * Ra[0, k] + u1 * Ra[1, k] + u2 * Ra[2, k]) * ha[k]
                reach += abs(u0 * Rb[0, k] + u1 * Rb[1, k] + u2 * Rb[2, k]) * hb[k]
            d = (u0 * (cb[0] - ca[0]) + u1 * (cb[1] - ca[1]) + u2 * (cb[2] - ca[2]))
            best = max(best, abs(d) - reach)
    return best


@njit(cache=True)
def near_self_pairs(P: np.ndarray, I: np.ndarray, J: np.ndarray, radius_sums: np.ndarray,
                    centres: np.ndarray, poses: np.ndarray, halves: np.ndarray, margin: float,
                    first: int = 0) -> np.ndarray:
    """The pairs ``P`` (their shapes ``I``, ``J``, ``radius_sums`` r_i + r_j) that neither
    the sphere bound ``|c_i − c_j| − r_i − r_j < margin`` nor the oriented boxes' bound
    (:func:`obb_gap_one` below ``margin`` or 0) rules out, in order (the ``first`` of them
    only, when above 0).

    Args:
        centres: (E, 3) world centres of the shapes' boxes (and spheres) [m].
        poses: (E, 4, 4) the shapes' world poses (their boxes' axes: the rotation's columns).
        halves: (E, 3) the boxes' half extents [m].
    """
    keep = np.empty(P.size, np.int64)
    n = 0
    for k in range(P.size):
        i, j = I[k], J[k]
        reach = radius_sums[k] + margin
        if reach <= 0.0:
            continue
        d2 = 0.0
        for a in range(3):
            d = centres[i, a] - centres[j, a]
            d2 += d * d
        if d2 >= reach * reach:
            continue
        box = obb_gap_one(poses[i, :3, :3], centres[i], halves[i], poses[j, :3, :3],
                          centres[j], halves[j])
        if box < margin or box <= 0.0:
            keep[n] = P[k]
            n += 1
            if n == first:
                break
    return keep[:n]


@njit(cache=True)
def any_near_self_pair(P: np.ndarray, I: np.ndarray, J: np.ndarray, radius_sums: np.ndarray,
                       box_centres: np.ndarray, poses: np.ndarray, halves: np.ndarray,
                       margin: float) -> np.ndarray:
    """(n,) whether :func:`near_self_pairs` keeps a pair at each of n poses ``poses`` (n, E,
    4, 4) of the shapes, their boxes' world centres ``R c + t`` from the link-frame
    ``box_centres`` (E, 3) (stopping at the first pair kept)."""
    n, E = poses.shape[0], poses.shape[1]
    out = np.zeros(n, np.bool_)
    centres = np.empty((E, 3))
    for t in range(n):
        for e in range(E):
            for r in range(3):
                centres[e, r] = (poses[t, e, r, 0] * box_centres[e, 0]
                                 + poses[t, e, r, 1] * box_centres[e, 1]
                                 + poses[t, e, r, 2] * box_centres[e, 2] + poses[t, e, r, 3])
        out[t] = near_self_pairs(P, I, J, radius_sums, centres, poses[t], halves, margin,
                                 1).size > 0
    return out


@njit(cache=True)
def oriented_box_gaps(lo: np.ndarray, hi: np.ndarray, R: np.ndarray, c: np.ndarray,
                      h: np.ndarray, other_lo: np.ndarray, other_hi: np.ndarray,
                      other_R: np.ndarray, other_c: np.ndarray, other_h: np.ndarray,
                      near: float) -> np.ndarray:
    """(N, M) gaps [m] of N oriented boxes to M others: the axis-aligned boxes' gap
    (:func:`box_gap`), and where it is below ``near`` the larger of it and the oriented boxes'
    bound (:func:`obb_gap_one`). Box i: world AABB [lo, hi] (N, 3), axes R (N, 3, 3)
    (columns), centre c (N, 3) and half extents h (N, 3); the others likewise."""
    N, M = lo.shape[0], other_lo.shape[0]
    out = np.empty((N, M))
    for i in range(N):
        for j in range(M):
            gap = box_gap(lo[i], hi[i], other_lo[j], other_hi[j])
            if gap < near:
                gap = max(gap, obb_gap_one(R[i], c[i], h[i], other_R[j], other_c[j],
                                           other_h[j]))
            out[i, j] = gap
    return out


def warm_up() -> None:
    """Compile (or load from numba's disk cache) the loops for the arrays the callers pass."""
    one = np.zeros((1, 3))
    box_gaps(one, one, one, one)
    near_box_pairs(one, one, one, one, np.ones(1, np.bool_), 0.1)
    pair = np.zeros(1, np.int64)
    near_self_pairs(pair, pair, pair, np.ones(1), one, np.eye(4)[None], one, 0.1)
    any_near_self_pair(pair, pair, pair, np.ones(1), one, np.eye(4)[None, None], one, 0.1)
    rot = np.eye(3)[None]
    oriented_box_gaps(one, one, rot, one, one, one, one, rot, one, one, 0.1)
