"""Swept obstacle and self pairs measured in one compiled pass (GJK and EPA:
:mod:`casplan.collision.gjk`, :mod:`casplan.collision.epa`).

For a link shape with world core points ``P0`` (3, N) and ``P1`` at the two poses of a segment
and an obstacle piece ``B`` (core points and radius, or a cylinder), the swept hull's signed
distance is

.. math::

    d = \\operatorname{dist}(\\operatorname{conv}(P_0 ∪ P_1), B_{core}) - r_{link} - r_{piece},

exact for cores apart (GJK) or overlapping (EPA, :mod:`casplan.collision.epa`) — a core
inflated by a ball of radius r: the signed distance of the inflated sets is the cores' minus r,
separated or penetrating; the witness points move by the radii along the unit normal ``n`` from
the link to the piece. The discrete distances ``d0``,
``d1`` at the poses are the same with ``P0`` or ``P1`` alone, and the support points and α are
those of :func:`casplan.collision.swept._swept_contact` (the module docstring of
:mod:`casplan.collision.swept`): the mean of the core points within ``SUPPORT_TOL`` of the
largest projection on ``n`` (plus ``r_link n``), the witness itself where one pose alone
supports the hull.

Pairs whose cores touch (within GJK's :data:`casplan.collision.gjk.TOUCH`, where the normal is
undefined, or where EPA cannot tell), and link shapes whose core is not exact (cylinders: a
circumscribed prism), are left to FCL (:data:`ASK_FCL`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from casplan.collision.epa import signed_distance
from casplan.collision.gjk import BEYOND, CYLINDER, POINTS, TOUCH, TOUCHING

ALPHA_GAP = 0.01
"""Support difference [m] beyond which α is 0 or 1 (here and in the FCL path,
:mod:`casplan.collision.swept`)."""
SUPPORT_TOL = 1e-3
"""Core points within this of the largest support [m] are averaged into a support point."""

FAR = 0
"""Status of a pair: its swept distance is at least the margin (no contact)."""
NEAR = 1
"""Status of a pair: a contact, its fields in the pair's row of values."""
ASK_FCL = 2
"""Status of a pair: not measured here (touching cores, or a core that is not exact)."""

LOW_SLACK = 1e-6
"""[m]: with a limit of k contacts, a candidate whose lower bound exceeds the k-th closest
contact measured so far by more than this is not measured (it cannot be among the k)."""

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
    kind, first, count = np.full(m, POINTS, np.int64), np.zeros(m, np.int64), np.zeros(m, np.int64)
    radius, cylinder = np.zeros(m), np.zeros((m, 8))
    runs: list[tuple[np.ndarray, list[np.ndarray]]] = []  # consecutive pieces of one pose
    for row, entry in enumerate(entries):
        shape, T = entry.shape, entry.obstacle.T_world
        if shape.kind == "cylinder":
            r, length = shape.dims
            kind[row] = CYLINDER
            cylinder[row] = [*T[:3, 3], *T[:3, 2], length / 2.0, r]
            continue
        V = np.asarray(shape.vertices, float)
        count[row], radius[row] = len(V), shape.inflate
        if not runs or runs[-1][0] is not T:
            runs.append((T, []))
        runs[-1][1].append(V)
    first[kind == POINTS] = np.cumsum(count[kind == POINTS]) - count[kind == POINTS]
    columns = [T[:3, :3] @ np.concatenate(local).T + T[:3, 3:4] for T, local in runs]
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
    if signed_distance(P, count, kind, B, count_b, cyl, out) == TOUCHING:
        return np.nan
    return out[0] - radii


@njit(cache=True)
def _swept_pair(cloud: np.ndarray, size: int, inflate: float, kind: int, B: np.ndarray,
                count_b: int, cyl: np.ndarray, radius_b: float, max_distance: float,
                need0: bool, need1: bool, n: np.ndarray, pl: np.ndarray, pb: np.ndarray,
                p0: np.ndarray, p1: np.ndarray, result: np.ndarray) -> int:
    """One swept pair: the core points ``cloud[:, :size]`` at pose 0 and ``cloud[:, size:2
    size]`` at pose 1 (radius ``inflate``) against B (see :func:`signed_distance`, radius
    ``radius_b``).

    Writes, for a :data:`NEAR` pair: the normal ``n``, the witness points ``pl`` (on the
    swept shape) and ``pb`` (on B), the support points ``p0``, ``p1`` (in the cloud's frame),
    and ``result`` = (d, α, d0, d1), d0 (d1) nan unless ``need0`` (``need1``): each is a
    GJK/EPA of its own, asked for only where a margin is clipped to an endpoint's clearance.
    Returns FAR, NEAR or ASK_FCL.
    """
    work = np.empty(7)
    radii = inflate + radius_b
    found = signed_distance(cloud, 2 * size, kind, B, count_b, cyl, work, max_distance + radii)
    if found == BEYOND:  # a lower bound past the query: ``work`` holds no distance
        return FAR
    if found == TOUCHING or abs(work[0]) < TOUCH:
        return ASK_FCL
    d = work[0] - radii
    if d >= max_distance:
        return FAR
    for r in range(3):
        n[r] = (work[4 + r] - work[1 + r]) / work[0]
        pl[r] = work[1 + r] + inflate * n[r]
        pb[r] = work[4 + r] - radius_b * n[r]
    d0 = d1 = np.nan
    if need0:
        d0 = _pose_distance(cloud[:, :size], size, kind, B, count_b, cyl, radii, work)
        if np.isnan(d0):
            return ASK_FCL
    if need1:
        d1 = _pose_distance(cloud[:, size:], size, kind, B, count_b, cyl, radii, work)
        if np.isnan(d1):
            return ASK_FCL
    level0 = _support(cloud[:, :size], size, n, inflate, p0)
    level1 = _support(cloud[:, size:], size, n, inflate, p1)
    alpha = _alpha(p0, p1, pl, level0, level1)
    if level0 - level1 > ALPHA_GAP:  # pose 0 alone supports: the witness lies on it
        p0[:] = pl
    elif level1 - level0 > ALPHA_GAP:
        p1[:] = pl
    result[0], result[1], result[2], result[3] = d, alpha, d0, d1
    return NEAR


@njit(cache=True)
def measuring_order(low: np.ndarray, limit: int) -> np.ndarray:
    """The order to measure candidates in: by their lower bounds ``low`` when only the
    ``limit`` closest are wanted (so that :func:`closer_than_kept` can stop early), else as
    given (``limit`` 0)."""
    return np.argsort(low) if limit > 0 else np.arange(low.size)


@njit(cache=True)
def keep_closest(kept: np.ndarray, d: float) -> None:
    """Insert ``d`` into ``kept``, the ascending distances of the closest contacts so far,
    dropping the largest."""
    k = kept.size - 1
    if d >= kept[k]:
        return
    while k > 0 and kept[k - 1] > d:
        kept[k] = kept[k - 1]
        k -= 1
    kept[k] = d


@njit(cache=True)
def closer_than_kept(bound: float, kept: np.ndarray) -> bool:
    """Whether a candidate with lower bound ``bound`` may still be among the closest: no
    limit (``kept`` empty), fewer found than the limit (its last +inf) or the bound within
    :data:`LOW_SLACK` of the farthest kept."""
    return kept.size == 0 or bound <= kept[kept.size - 1] + LOW_SLACK


@njit(cache=True)
def drop_beyond_kept(values: np.ndarray, status: np.ndarray, kept: np.ndarray) -> None:
    """Mark :data:`FAR` the measured contacts farther than the farthest of the ``kept``
    closest (ties kept): with a limit k, k contacts are closer than each of them."""
    if kept.size == 0 or not np.isfinite(kept[kept.size - 1]):
        return
    for p in range(status.size):
        if status[p] == NEAR and values[p, 0] > kept[kept.size - 1]:
            status[p] = FAR


@njit(cache=True)
def measure_pairs(P0: np.ndarray, P1: np.ndarray, counts: np.ndarray, inflate: np.ndarray,
                  exact: np.ndarray, T0: np.ndarray, T1: np.ndarray, I: np.ndarray,
                  J: np.ndarray, kind: np.ndarray, points: np.ndarray, first: np.ndarray,
                  count: np.ndarray, radius: np.ndarray, cylinder: np.ndarray,
                  max_distance: float, need0: bool, need1: bool, low: np.ndarray,
                  limit: int, values: np.ndarray, status: np.ndarray) -> None:
    """Measure the swept pairs (I[p], J[p]) (link shape, piece) of one segment.

    With a ``limit`` k > 0 the pairs are measured in order of their lower bounds ``low`` and
    the pass stops once k contacts are closer than the next bound: every pair left unmeasured
    (:data:`FAR`) is farther than k measured contacts, so the k closest of all — ties
    included — are among those measured; of those, the ones farther than the k-th are
    reported :data:`FAR` too.

    Args:
        P0, P1: (E, 3, N_max) world core points of the link shapes at the two poses [m].
        counts: (E,) core points per shape; inflate (E,) their radii [m]; exact (E,) False for
            a core that is not exact (left to FCL).
        T0, T1: (E, 4, 4) the shapes' link poses at the two poses.
        I, J: (p,) the pairs' shapes and pieces.
        kind, points, first, count, radius, cylinder: the pieces (:class:`PieceCores`).
        max_distance: The margin [m]: pairs at least this far are :data:`FAR`.
        need0, need1: Measure the discrete distances d0, d1 at pose 0 / pose 1 (else nan).
        low: (p,) lower bounds on the pairs' swept distances [m] (−inf allowed).
        limit: The number of closest contacts wanted (0: every contact).
        values: (p, FIELDS) written for :data:`NEAR` pairs (see :data:`FIELDS`).
        status: (p,) written: FAR, NEAR or ASK_FCL.
    """
    n, pl, pb, p0, p1, result = (np.empty(3), np.empty(3), np.empty(3), np.empty(3),
                                 np.empty(3), np.empty(4))
    cloud = np.empty((3, 2 * P0.shape[2]))
    filled = -1
    status[:] = FAR
    kept = np.full(limit, np.inf)
    for p in measuring_order(low, limit):
        if not closer_than_kept(low[p], kept):
            break
        i, j = I[p], J[p]
        if not exact[i]:
            status[p] = ASK_FCL
            continue
        size = counts[i]
        if i != filled:
            cloud[:, :size] = P0[i, :, :size]
            cloud[:, size:2 * size] = P1[i, :, :size]
            filled = i
        status[p] = _swept_pair(cloud[:, :2 * size], size, inflate[i], kind[j],
                                points[:, first[j]:first[j] + count[j]], count[j],
                                cylinder[j], radius[j], max_distance, need0, need1, n, pl,
                                pb, p0, p1, result)
        if status[p] != NEAR:
            continue
        if limit > 0:
            keep_closest(kept, result[0])
        values[p, 0] = result[0]
        values[p, 1:4] = pl
        values[p, 4:7] = pb
        values[p, 7:10] = n
        _local(T0[i], p0, values[p, 10:13])
        _local(T1[i], p1, values[p, 13:16])
        values[p, 16], values[p, 17], values[p, 18] = result[1], result[2], result[3]
    drop_beyond_kept(values, status, kept)


SELF_FIELDS = 19
"""Values per self pair: d, normal (3, in b's frame), the support points at pose 0 in a's and
b's frame (3 + 3), at pose 1 (3 + 3), α, d0, d1."""


@njit(cache=True)
def _placed(rel: np.ndarray, V: np.ndarray, count: int, out: np.ndarray) -> None:
    """``out[:, :count] = R V + t`` for the pose ``rel`` (4, 4) and link-frame points V."""
    for c in range(count):
        for r in range(3):
            out[r, c] = (rel[r, 0] * V[0, c] + rel[r, 1] * V[1, c] + rel[r, 2] * V[2, c]
                         + rel[r, 3])


@njit(cache=True)
def measure_self_pairs(rel0: np.ndarray, rel1: np.ndarray, A: np.ndarray, B: np.ndarray,
                       points: np.ndarray, first: np.ndarray, count: np.ndarray,
                       inflate: np.ndarray, exact: np.ndarray, max_distance: float,
                       need0: bool, need1: bool, low: np.ndarray, limit: int,
                       values: np.ndarray, status: np.ndarray) -> None:
    """Measure the swept self pairs (A[p], B[p]): shape a's core at the poses ``rel0[p]`` and
    ``rel1[p]`` in b's link frame, against b's core (both cores link-frame columns of
    ``points``, ``first`` … ``count``, radii ``inflate``; ``exact`` False for a core left to
    FCL). Writes ``values`` (p, SELF_FIELDS) and ``status`` as :func:`measure_pairs` (d0, d1
    nan unless ``need0``, ``need1``; with a ``limit`` in order of the bounds ``low``, stopping
    as it does)."""
    n, pl, pb, p0, p1, result = (np.empty(3), np.empty(3), np.empty(3), np.empty(3),
                                 np.empty(3), np.empty(4))
    cyl = np.zeros(8)
    cloud = np.empty((3, 2 * int(count.max()) if count.size else 2))
    status[:] = FAR
    kept = np.full(limit, np.inf)
    for p in measuring_order(low, limit):
        if not closer_than_kept(low[p], kept):
            break
        a, b = A[p], B[p]
        if not (exact[a] and exact[b]):
            status[p] = ASK_FCL
            continue
        size = count[a]
        V = points[:, first[a]:first[a] + size]
        _placed(rel0[p], V, size, cloud)
        _placed(rel1[p], V, size, cloud[:, size:])
        status[p] = _swept_pair(cloud[:, :2 * size], size, inflate[a], POINTS,
                                points[:, first[b]:first[b] + count[b]], count[b], cyl,
                                inflate[b], max_distance, need0, need1, n, pl, pb, p0, p1,
                                result)
        if status[p] != NEAR:
            continue
        if limit > 0:
            keep_closest(kept, result[0])
        values[p, 0] = result[0]
        values[p, 1:4] = n
        _local(rel0[p], p0, values[p, 4:7])
        values[p, 7:10] = p0
        _local(rel1[p], p1, values[p, 10:13])
        values[p, 13:16] = p1
        values[p, 16], values[p, 17], values[p, 18] = result[1], result[2], result[3]
    drop_beyond_kept(values, status, kept)


def warm_up() -> None:
    """Compile (or load from numba's disk cache) both passes for the arrays the collision rows
    pass, so that no solve is charged for them (cold: ~10 s)."""
    cores, poses = np.zeros((1, 3, 1)), np.tile(np.eye(4), (1, 1, 1))
    one, index = np.zeros(1), np.zeros(1, np.int64)
    exact = np.ones(1, dtype=bool)
    values, status = np.empty((1, FIELDS)), np.empty(1, np.int64)
    measure_pairs(cores, cores, index + 1, one, exact, poses, poses, index, index,
                  np.zeros(1, np.int64), np.zeros((3, 1)), index, index + 1, one,
                  np.zeros((1, 8)), 0.1, True, True, one, 1, values, status)
    measure_self_pairs(poses, poses, index, index, np.ones((3, 1)), index, index + 1, one,
                       exact, 0.1, True, True, one, 1, np.empty((1, SELF_FIELDS)), status)
