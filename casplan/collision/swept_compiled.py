"""Swept obstacle pairs measured in one compiled pass (GJK, :mod:`casplan.collision.gjk`).

For a link shape with world core points ``P0`` (3, N) and ``P1`` at the two poses of a segment
and an obstacle piece ``B`` (core points and radius, or a cylinder), the swept hull's signed
distance is

.. math::

    d = \\operatorname{dist}(\\operatorname{conv}(P_0 ∪ P_1), B_{core}) - r_{link} - r_{piece},

exact while the cores are apart (a core inflated by a ball of radius r: the distance of the
inflated sets is the cores' minus r, separated or penetrating); the witness points move by the
radii along the unit normal ``n`` from the link to the piece. The discrete distances ``d0``,
``d1`` at the poses are the same with ``P0`` or ``P1`` alone, and the support points and α are
those of :func:`casplan.collision.swept._swept_contact` (the module docstring of
:mod:`casplan.collision.swept`): the mean of the core points within ``SUPPORT_TOL`` of the
largest projection on ``n`` (plus ``r_link n``), the witness itself where one pose alone
supports the hull.

Pairs whose cores touch or overlap, and link shapes whose core is not exact (cylinders: a
circumscribed prism), are left to FCL (:data:`ASK_FCL`): their signed distance needs a
penetration depth.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from casplan.collision.gjk import BEYOND, CYLINDER, POINTS, SEPARATED, TOUCHING, gjk_distance

ALPHA_GAP = 0.01
"""Support difference [m] beyond which α is 0 or 1 (as in :mod:`casplan.collision.swept`)."""
SUPPORT_TOL = 1e-3
"""Core points within this of the largest support [m] are averaged into a support point."""

FAR = 0
"""Status of a pair: its swept distance is at least the margin (no contact)."""
NEAR = 1
"""Status of a pair: a contact, its fields in the pair's row of values."""
ASK_FCL = 2
"""Status of a pair: not measured here (touching cores, or a core that is not exact)."""

FIELDS = 19
"""Values per pair: d, point on the link (3), on the piece (3), normal (3), link-frame support
points at pose 0 and 1 (3 + 3), α, d0, d1."""


@dataclass(frozen=True, eq=False)
class PieceCores:
    """Every obstacle piece's world core for the compiled pass, at one obstacle version.

    Attributes:
        version: The obstacle set's version these were built at.
        kind: (m,) :data:`casplan.collision.gjk.POINTS` or ``CYLINDER``.
        points: (3, total) world core points of the point pieces, stacked.
        first: (m,) a piece's first column in ``points``; ``count`` (m,) its number.
        radius: (m,) the radius around a point core [m] (sphere, capsule; 0 otherwise).
        cylinder: (m, 8) a cylinder's centre, unit axis, half length and radius [m].
    """

    version: int
    kind: np.ndarray
    points: np.ndarray
    first: np.ndarray
    count: np.ndarray
    radius: np.ndarray
    cylinder: np.ndarray


def piece_cores(entries: list, version: int) -> PieceCores:
    """The :class:`PieceCores` of obstacle entries (``shape``, ``obstacle.T_world``)."""
    m = len(entries)
    kind, first, count = np.zeros(m, np.int64), np.zeros(m, np.int64), np.zeros(m, np.int64)
    radius, cylinder = np.zeros(m), np.zeros((m, 8))
    columns, total = [], 0
    for row, entry in enumerate(entries):
        shape, T = entry.shape, entry.obstacle.T_world
        if shape.kind == "cylinder":
            r, length = shape.dims
            kind[row] = CYLINDER
            cylinder[row] = [*T[:3, 3], *T[:3, 2], length / 2.0, r]
            continue
        V = T[:3, :3] @ np.asarray(shape.vertices, float).T + T[:3, 3:4]
        kind[row], first[row], count[row] = POINTS, total, V.shape[1]
        radius[row] = shape.inflate
        columns.append(V)
        total += V.shape[1]
    points = np.ascontiguousarray(np.hstack(columns)) if columns else np.zeros((3, 1))
    return PieceCores(version, kind, points, first, count, radius, cylinder)


@njit(cache=True)
def _support(P: np.ndarray, count: int, n: np.ndarray, inflate: float,
             out: np.ndarray) -> float:
    """The support point of P[:, :count] along n (the mean of the points within SUPPORT_TOL of
    the largest projection, plus ``inflate n``) into ``out``; returns its projection."""
    top, j = -np.inf, 0
    for c in range(count):
        s = n[0] * P[0, c] + n[1] * P[1, c] + n[2] * P[2, c]
        if s > top:
            top, j = s, c
    total, m = np.zeros(3), 0
    for c in range(count):
        if n[0] * P[0, c] + n[1] * P[1, c] + n[2] * P[2, c] >= top - SUPPORT_TOL:
            for r in range(3):
                total[r] += P[r, c]
            m += 1
    if m == 1:
        level = top
        for r in range(3):
            out[r] = P[r, j]
    else:
        for r in range(3):
            out[r] = total[r] / m
        level = n[0] * out[0] + n[1] * out[1] + n[2] * out[2]
    for r in range(3):
        out[r] += inflate * n[r]
    return level + inflate


@njit(cache=True)
def _alpha(p0: np.ndarray, p1: np.ndarray, pc: np.ndarray, level0: float,
           level1: float) -> float:
    """TrajOpt's α from the support points' projections and the contact point ``pc``."""
    if level0 - level1 > ALPHA_GAP:
        return 0.0
    if level1 - level0 > ALPHA_GAP:
        return 1.0
    a = np.sqrt(((pc - p0) ** 2).sum())
    b = np.sqrt(((pc - p1) ** 2).sum())
    return 0.5 if a + b < 1e-3 else a / (a + b)


@njit(cache=True)
def _local(T: np.ndarray, p: np.ndarray, out: np.ndarray) -> None:
    """``out = Rᵀ (p − t)`` for the pose T (4, 4): a world point in the link frame."""
    for c in range(3):
        out[c] = ((p[0] - T[0, 3]) * T[0, c] + (p[1] - T[1, 3]) * T[1, c]
                  + (p[2] - T[2, 3]) * T[2, c])


@njit(cache=True)
def _pose_distance(P: np.ndarray, count: int, kind: int, B: np.ndarray, count_b: int,
                   cyl: np.ndarray, radii: float, out: np.ndarray) -> float:
    """Signed distance of one pose's core (minus the radii) to the piece; nan when touching."""
    if gjk_distance(P, count, kind, B, count_b, cyl, out) != SEPARATED:
        return np.nan
    return out[0] - radii


@njit(cache=True)
def measure_pairs(P0: np.ndarray, P1: np.ndarray, counts: np.ndarray, inflate: np.ndarray,
                  exact: np.ndarray, T0: np.ndarray, T1: np.ndarray, I: np.ndarray,
                  J: np.ndarray, kind: np.ndarray, points: np.ndarray, first: np.ndarray,
                  count: np.ndarray, radius: np.ndarray, cylinder: np.ndarray,
                  max_distance: float, values: np.ndarray, status: np.ndarray) -> None:
    """Measure the swept pairs (I[p], J[p]) (link shape, piece) of one segment.

    Args:
        P0, P1: (E, 3, N_max) world core points of the link shapes at the two poses [m].
        counts: (E,) core points per shape; inflate (E,) their radii [m]; exact (E,) False for
            a core that is not exact (left to FCL).
        T0, T1: (E, 4, 4) the shapes' link poses at the two poses.
        I, J: (p,) the pairs' shapes and pieces.
        kind, points, first, count, radius, cylinder: the pieces (:class:`PieceCores`).
        max_distance: The margin [m]: pairs at least this far are :data:`FAR`.
        values: (p, FIELDS) written for :data:`NEAR` pairs (see :data:`FIELDS`).
        status: (p,) written: FAR, NEAR or ASK_FCL.
    """
    out, n = np.empty(7), np.empty(3)
    pl, p0, p1 = np.empty(3), np.empty(3), np.empty(3)
    cloud = np.empty((3, 2 * P0.shape[2]))
    filled = -1
    for p in range(I.size):
        i, j = I[p], J[p]
        if not exact[i]:
            status[p] = ASK_FCL
            continue
        size = counts[i]
        if i != filled:
            cloud[:, :size] = P0[i, :, :size]
            cloud[:, size:2 * size] = P1[i, :, :size]
            filled = i
        B = points[:, first[j]:first[j] + count[j]]
        radii = inflate[i] + radius[j]
        found = gjk_distance(cloud, 2 * size, kind[j], B, count[j], cylinder[j], out,
                             max_distance + radii)
        if found == TOUCHING:
            status[p] = ASK_FCL
            continue
        d = out[0] - radii
        if found == BEYOND or d >= max_distance:
            status[p] = FAR
            continue
        for r in range(3):
            n[r] = (out[4 + r] - out[1 + r]) / out[0]
            pl[r] = out[1 + r] + inflate[i] * n[r]
            values[p, 4 + r] = out[4 + r] - radius[j] * n[r]
        d0 = _pose_distance(P0[i], size, kind[j], B, count[j], cylinder[j], radii, out)
        d1 = _pose_distance(P1[i], size, kind[j], B, count[j], cylinder[j], radii, out)
        if np.isnan(d0) or np.isnan(d1):
            status[p] = ASK_FCL
            continue
        level0 = _support(P0[i], size, n, inflate[i], p0)
        level1 = _support(P1[i], size, n, inflate[i], p1)
        alpha = _alpha(p0, p1, pl, level0, level1)
        if level0 - level1 > ALPHA_GAP:  # pose 0 alone supports: the witness lies on it
            p0[:] = pl
        elif level1 - level0 > ALPHA_GAP:
            p1[:] = pl
        values[p, 0] = d
        values[p, 1:4] = pl
        values[p, 7:10] = n
        _local(T0[i], p0, values[p, 10:13])
        _local(T1[i], p1, values[p, 13:16])
        values[p, 16], values[p, 17], values[p, 18] = alpha, d0, d1
        status[p] = NEAR
