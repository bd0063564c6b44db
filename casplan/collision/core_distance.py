"""Lower bounds of signed distances at one pose from the shapes' cores, compiled (GJK).

Every shape is ``conv(core) ⊕ ball(r)`` (:mod:`casplan.collision.shapes`) — exactly, or, for a
link cylinder, a core that contains it — so ``dist(core_a, core_b) − r_a − r_b`` is at most the
shapes' distance. GJK (:func:`casplan.collision.gjk.gjk_distance`) stops with the cores'
distance within :data:`casplan.collision.gjk.TOLERANCE` of a proven lower bound, which is
subtracted: what these return is a lower bound, never FCL's estimate (libccd's GJK can report
a distance up to a few tenths of a millimetre long). A bound below 0 proves nothing (neither
clearance nor contact): touching cores, shapes within :data:`casplan.collision.gjk.TOLERANCE`
of touching and overlapping radii are reported as touching, for FCL to answer (a signed
distance, its penetration depth where they overlap).

Used by the safety certificate (:mod:`casplan.certify.clearance`), whose sample distances must
be lower bounds.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from casplan.collision.gjk import BEYOND, POINTS, TOLERANCE, TOUCHING, gjk_distance

TOUCH_FLAG = -1
"""The piece index :func:`nearest_piece` returns when a bound is below 0 (FCL to tell)."""


@njit(cache=True)
def nearest_piece(V: np.ndarray, inflate: float, order: np.ndarray, gaps: np.ndarray,
                  kind: np.ndarray, points: np.ndarray, first: np.ndarray, count: np.ndarray,
                  radius: np.ndarray, cylinder: np.ndarray) -> tuple[float, int]:
    """(lower bound of the distance to the nearest piece [m], that piece) of the world core V
    (3, n) with radius ``inflate``: the pieces in ``order`` (by their box ``gaps``, a lower
    bound each), stopping at the first whose gap exceeds the best bound found (branch and
    bound: every piece not measured is farther than it). ``(0.0, TOUCH_FLAG)`` when a piece's
    bound is below 0 (see the module docstring). The pieces:
    :class:`casplan.collision.swept_compiled.PieceCores`."""
    out = np.empty(7)
    best, nearest = np.inf, -1
    for j in order:
        if gaps[j] > best:
            break
        radii = inflate + radius[j]
        found = gjk_distance(V, V.shape[1], kind[j], points[:, first[j]:first[j] + count[j]],
                             count[j], cylinder[j], out, best + radii + TOLERANCE)
        if found == TOUCHING:
            return 0.0, TOUCH_FLAG
        if found == BEYOND:
            continue
        d = out[0] - TOLERANCE - radii
        if d < 0.0:  # within TOLERANCE of touching, or inside a radius: FCL tells
            return 0.0, TOUCH_FLAG
        if d < best:
            best, nearest = d, j
    return best, nearest


@njit(cache=True)
def nearest_piece_by_gaps(V: np.ndarray, inflate: float, gaps: np.ndarray, kind: np.ndarray,
                          points: np.ndarray, first: np.ndarray, count: np.ndarray,
                          radius: np.ndarray, cylinder: np.ndarray) -> tuple[float, int]:
    """:func:`nearest_piece` with the pieces in the stable order of their ``gaps``, sorting
    only the pieces the first one's bound leaves: the piece of the smallest gap is measured
    first, and no piece with a gap above its distance is visited (the same measurements,
    in the same order, as over every piece sorted)."""
    if gaps.size == 0:
        return np.inf, -1
    nearest = np.argmin(gaps)  # the first of the smallest: the stable order's first
    bound, piece = nearest_piece(V, inflate, np.array([nearest]), gaps, kind, points, first,
                                 count, radius, cylinder)
    if piece == TOUCH_FLAG:
        return bound, piece
    left = np.nonzero(gaps <= bound)[0]
    order = left[np.argsort(gaps[left], kind="mergesort")]
    return nearest_piece(V, inflate, order, gaps, kind, points, first, count, radius,
                         cylinder)


@njit(cache=True)
def core_gap(Va: np.ndarray, ra: float, Vb: np.ndarray, rb: float) -> float:
    """Lower bound of the distance [m] of two world cores (3, n) with radii; nan when it is
    below 0 (see the module docstring)."""
    out = np.empty(7)
    if gjk_distance(Va, Va.shape[1], POINTS, Vb, Vb.shape[1], np.zeros(8), out) == TOUCHING:
        return np.nan
    d = out[0] - TOLERANCE - ra - rb
    return d if d >= 0.0 else np.nan  # within TOLERANCE of touching, or inside the radii


def warm_up() -> None:
    """Compile (or load from numba's disk cache) both for the arrays the certificate passes."""
    V, one, index = np.ones((3, 1)), np.zeros(1), np.zeros(1, np.int64)
    nearest_piece(V, 0.0, index, one, index, np.zeros((3, 1)), index, index + 1, one,
                  np.zeros((1, 8)))
    nearest_piece_by_gaps(V, 0.0, one, index, np.zeros((3, 1)), index, index + 1, one,
                          np.zeros((1, 8)))
    core_gap(V, 0.0, np.zeros((3, 1)), 0.0)
