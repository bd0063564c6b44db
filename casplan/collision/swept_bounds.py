"""The swept pairs' first filter, compiled: projection bounds of every link shape × piece.

:func:`casplan.collision.swept._candidates` asks, for each link shape swept between two poses
and each obstacle piece, for a lower bound of their distance — the gap of the swept core
points' world AABB to the piece's, and the largest gap of their projections on the piece box's
axes — and keeps the pairs it does not rule out. In NumPy that is a dozen (shapes × pieces × 3)
temporaries per segment: ~4 ms a segment against the thousand boxes of a depth image (0.1 s of
every evaluation of a 24-waypoint drive-and-reach). This loop computes the same bounds, in the
same order, without them.
"""

from __future__ import annotations

import numpy as np
from numba import njit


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
    E, M = lo.shape[0], piece_lo.shape[0]
    shapes = np.empty(E * M, np.int64)
    pieces = np.empty(E * M, np.int64)
    bounds = np.empty(E * M)
    n = 0
    for s in range(E):
        for j in range(M):
            g2 = 0.0
            for k in range(3):
                d = max(piece_lo[j, k] - hi[s, k], lo[s, k] - piece_hi[j, k], 0.0)
                g2 += d * d
            bound = np.sqrt(g2)
            for k in range(3):
                e, u = 3 * j + k, index[3 * j + k]
                bound = max(bound, axis_lo[e] - hi[s, u], lo[s, u] - axis_hi[e])
            if bound <= 0.0 or bound - reach[s] < max_distance:
                shapes[n], pieces[n] = s, j
                bounds[n] = bound - reach[s] if bound > 0.0 else -np.inf
                n += 1
    return shapes[:n], pieces[:n], bounds[:n]


def warm_up() -> None:
    """Compile (or load from numba's disk cache) :func:`swept_candidates` for the arrays the
    collision rows pass, so that no solve is charged for it."""
    one, three = np.zeros((1, 3)), np.zeros(3)
    swept_candidates(one, one, one, one, np.zeros(3, np.int64), three, three, np.zeros(1), 0.1)
