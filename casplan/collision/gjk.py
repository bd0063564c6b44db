"""Gilbert–Johnson–Keerthi distance with witness points, compiled (numba).

The distance of two convex sets A and B is that of their difference D = A − B = {a − b} to the
origin. GJK keeps a simplex of up to four points of D, each the difference ``a_i − b_i`` of
support points, and moves ``v`` (the simplex's point nearest the origin) toward D's: for the
support point ``w`` of D along ``−v``,

.. math::

    \\frac{v·w}{|v|} \\le \\operatorname{dist}(A, B) \\le |v|,

so the steps stop when ``|v|² − v·w ≤ ε |v|`` (the gap of the two bounds is then at most ε
[m]). With the simplex's barycentric weights ``λ`` the witness points are ``Σ λ_i a_i`` on A
and ``Σ λ_i b_i`` on B, their distance ``|v|`` (Gilbert, Johnson and Keerthi 1988; van den
Bergen, *Collision Detection in Interactive 3D Environments* §4.3).

A is a point set (the core points of a link shape, or the swept cloud of both poses); B is a
point set or a cylinder (its exact support: ``c + sign(a·u) h a + r (u − (a·u) a) / |u − (a·u)
a|``). Sets that touch (``|v|`` below :data:`TOUCH` [m]) or overlap (the origin inside a
tetrahedron of D) are reported as such: an overlap's depth is
:func:`casplan.collision.epa.signed_distance`'s.
"""

from __future__ import annotations

import numpy as np
from numba import njit

TOLERANCE = 1e-9
"""Largest gap between the upper and lower bound of a returned distance [m]."""
TOUCH = 1e-7
"""Nearer than this [m] the sets count as touching (a penetration depth is asked elsewhere)."""
MAX_STEPS = 96
"""Most GJK steps (a polytope pair converges in a few; a cylinder, a smooth set, in tens)."""

SEPARATED = 0
"""Status: separated, the distance and witness points are exact to :data:`TOLERANCE`."""
TOUCHING = 1
"""Status: touching or overlapping (or not converged): no distance."""
BEYOND = 2
"""Status: a lower bound of the distance reached ``beyond``: no distance."""
INSIDE = 3
"""Status of :func:`gjk_simplex`: the origin inside a tetrahedron of D (the sets overlap)."""

POINTS = 0
"""Kind of B: a point set (``B`` (3, count) columns)."""
CYLINDER = 1
"""Kind of B: a cylinder, ``cylinder`` = (centre (3), unit axis (3), half length, radius) [m]."""


@njit(cache=True)
def _face_point(S: np.ndarray, m: int, i0: int, i1: int, i2: int, i3: int,
                weights: np.ndarray) -> float:
    """The nearest point to the origin of the affine hull of rows i0 … (m ≤ 4 of S), as
    weights on them (Cramer's rule on the normal equations); returns its squared norm, or inf
    when a weight is not positive or the rows are near dependent (relative to their Gram
    diagonal)."""
    x0, y0, z0 = S[i0, 0], S[i0, 1], S[i0, 2]
    if m == 1:
        weights[0] = 1.0
        return x0 * x0 + y0 * y0 + z0 * z0
    ax, ay, az = S[i1, 0] - x0, S[i1, 1] - y0, S[i1, 2] - z0
    g00, b0 = ax * ax + ay * ay + az * az, -(ax * x0 + ay * y0 + az * z0)
    if m == 2:
        if g00 <= 1e-24:  # two points within 1e-12 m
            return np.inf
        mu0, mu1, mu2 = b0 / g00, 0.0, 0.0
    else:
        bx, by, bz = S[i2, 0] - x0, S[i2, 1] - y0, S[i2, 2] - z0
        g01, g11 = ax * bx + ay * by + az * bz, bx * bx + by * by + bz * bz
        b1 = -(bx * x0 + by * y0 + bz * z0)
        if m == 3:
            scale = max(g00, g11)
            det = g00 * g11 - g01 * g01
            if abs(det) <= 1e-12 * scale * scale:
                return np.inf
            mu0, mu1, mu2 = (b0 * g11 - g01 * b1) / det, (g00 * b1 - b0 * g01) / det, 0.0
        else:
            cx, cy, cz = S[i3, 0] - x0, S[i3, 1] - y0, S[i3, 2] - z0
            g02, g12 = ax * cx + ay * cy + az * cz, bx * cx + by * cy + bz * cz
            g22, b2 = cx * cx + cy * cy + cz * cz, -(cx * x0 + cy * y0 + cz * z0)
            scale = max(g00, max(g11, g22))
            det = (g00 * (g11 * g22 - g12 * g12) - g01 * (g01 * g22 - g12 * g02)
                   + g02 * (g01 * g12 - g11 * g02))
            if abs(det) <= 1e-12 * scale * scale * scale:
                return np.inf
            mu0 = (b0 * (g11 * g22 - g12 * g12) - g01 * (b1 * g22 - g12 * b2)
                   + g02 * (b1 * g12 - g11 * b2)) / det
            mu1 = (g00 * (b1 * g22 - g12 * b2) - b0 * (g01 * g22 - g12 * g02)
                   + g02 * (g01 * b2 - b1 * g02)) / det
            mu2 = (g00 * (g11 * b2 - b1 * g12) - g01 * (g01 * b2 - b1 * g02)
                   + b0 * (g01 * g12 - g11 * g02)) / det
    weight0 = 1.0 - mu0 - mu1 - mu2
    if weight0 <= 0.0 or mu0 <= 0.0 or (m > 2 and mu1 <= 0.0) or (m > 3 and mu2 <= 0.0):
        return np.inf
    weights[0], weights[1], weights[2], weights[3] = weight0, mu0, mu1, mu2
    px, py, pz = x0 + mu0 * ax, y0 + mu0 * ay, z0 + mu0 * az
    if m > 2:
        px, py, pz = px + mu1 * bx, py + mu1 * by, pz + mu1 * bz
    if m > 3:
        px, py, pz = px + mu2 * cx, py + mu2 * cy, pz + mu2 * cz
    return px * px + py * py + pz * pz


@njit(cache=True)
def nearest_in_simplex(S: np.ndarray, k: int, v: np.ndarray, weights: np.ndarray) -> int:
    """The point v of conv(S[:k]) (k ≤ 4 rows) nearest the origin, and the bit mask of the
    vertices that carry it (their barycentric weights in ``weights``, in vertex order). Every
    face is tried (its affine hull's nearest point, kept when its weights are all positive):
    the hull's nearest point lies inside one face, and is the smallest of those."""
    best, best_mask = np.inf, 1
    w0 = w1 = w2 = w3 = 0.0
    trial = weights  # scratch for each face; the best face's weights are kept in w0 … w3
    for mask in range(1, 1 << k):
        m, i0, i1, i2, i3 = 0, 0, 0, 0, 0
        for i in range(k):
            if mask & (1 << i):
                if m == 0:
                    i0 = i
                elif m == 1:
                    i1 = i
                elif m == 2:
                    i2 = i
                else:
                    i3 = i
                m += 1
        norm2 = _face_point(S, m, i0, i1, i2, i3, trial)
        if norm2 < best:
            best, best_mask = norm2, mask
            w0, w1, w2, w3 = trial[0], trial[1], trial[2], trial[3]
    weights[0], weights[1], weights[2], weights[3] = w0, w1, w2, w3
    v[0] = v[1] = v[2] = 0.0
    j = 0
    for i in range(k):
        if best_mask & (1 << i):
            for r in range(3):
                v[r] += weights[j] * S[i, r]
            j += 1
    return best_mask


@njit(cache=True)
def keep_carriers(S: np.ndarray, k: int, mask: int) -> int:
    """Move the rows of S[:k] in ``mask`` to the front (in order); returns their number."""
    m = 0
    for i in range(k):
        if mask & (1 << i):
            if m != i:
                S[m, 0], S[m, 1], S[m, 2] = S[i, 0], S[i, 1], S[i, 2]
            m += 1
    return m


@njit(cache=True)
def support_points(P: np.ndarray, count: int, u0: float, u1: float, u2: float,
                    out: np.ndarray) -> None:
    """The column of P[:, :count] maximising u · p, written to ``out``."""
    best, j = -np.inf, 0
    for c in range(count):
        value = u0 * P[0, c] + u1 * P[1, c] + u2 * P[2, c]
        if value > best:
            best, j = value, c
    out[0], out[1], out[2] = P[0, j], P[1, j], P[2, j]


@njit(cache=True)
def _support_cylinder(cyl: np.ndarray, u0: float, u1: float, u2: float,
                      out: np.ndarray) -> None:
    """The point of the cylinder ``cyl`` maximising u · p, written to ``out``."""
    a0, a1, a2, half, radius = cyl[3], cyl[4], cyl[5], cyl[6], cyl[7]
    along = u0 * a0 + u1 * a1 + u2 * a2
    side = half if along >= 0.0 else -half
    r0, r1, r2 = u0 - along * a0, u1 - along * a1, u2 - along * a2
    norm = np.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
    scale = radius / norm if norm > 1e-12 else 0.0
    for k in range(3):
        out[k] = cyl[k] + side * cyl[3 + k]
    out[0] += scale * r0
    out[1] += scale * r1
    out[2] += scale * r2


@njit(cache=True)
def support_b(kind: int, B: np.ndarray, count: int, cyl: np.ndarray, u0: float, u1: float,
               u2: float, out: np.ndarray) -> None:
    """The point of B (a point set or a cylinder, see :func:`gjk_distance`) maximising u · p,
    written to ``out``."""
    if kind == CYLINDER:
        _support_cylinder(cyl, u0, u1, u2, out)
    else:
        support_points(B, count, u0, u1, u2, out)


@njit(cache=True)
def gjk_distance(A: np.ndarray, count_a: int, kind: int, B: np.ndarray, count_b: int,
                 cyl: np.ndarray, out: np.ndarray, beyond: float = np.inf) -> int:
    """Distance of conv(A[:, :count_a]) to B (a point set or a cylinder, see ``kind``).

    Args:
        A: (3, ≥ count_a) points, columns [m].
        count_a: How many columns of A.
        kind: :data:`POINTS` (B's first ``count_b`` columns) or :data:`CYLINDER` (``cyl``).
        B, count_b, cyl: B's description.
        out: (7,) written: distance [m], witness on A (3), witness on B (3), when separated.
        beyond: Stop at a lower bound this large [m] (a pair known to be far enough).

    Returns:
        :data:`SEPARATED`, :data:`TOUCHING` or :data:`BEYOND`.
    """
    W, PA, PB = np.empty((4, 3)), np.empty((4, 3)), np.empty((4, 3))
    found = gjk_simplex(A, count_a, kind, B, count_b, cyl, out, beyond, W, PA, PB)
    return TOUCHING if found == INSIDE else found


@njit(cache=True)
def gjk_simplex(A: np.ndarray, count_a: int, kind: int, B: np.ndarray, count_b: int,
                cyl: np.ndarray, out: np.ndarray, beyond: float, W: np.ndarray,
                PA: np.ndarray, PB: np.ndarray) -> int:
    """:func:`gjk_distance`, and :data:`INSIDE` when the origin lies inside a tetrahedron of
    D's support points: then its vertices ``W`` (4, 3) and their points on A and B (``PA``,
    ``PB``) start a penetration depth (:mod:`casplan.collision.epa`)."""
    weights, v, a, bb = np.empty(4), np.empty(3), np.empty(3), np.empty(3)
    # the first point of D: A's first column minus B's support toward it
    support_b(kind, B, count_b, cyl, A[0, 0], A[1, 0], A[2, 0], bb)
    for r in range(3):
        v[r] = A[r, 0] - bb[r]
    k = 0
    for _ in range(MAX_STEPS):
        vv = v[0] * v[0] + v[1] * v[1] + v[2] * v[2]
        if vv < TOUCH * TOUCH:
            return TOUCHING
        support_points(A, count_a, -v[0], -v[1], -v[2], a)
        support_b(kind, B, count_b, cyl, v[0], v[1], v[2], bb)
        w0, w1, w2 = a[0] - bb[0], a[1] - bb[1], a[2] - bb[2]
        vw, norm = v[0] * w0 + v[1] * w1 + v[2] * w2, np.sqrt(vv)
        if vw >= beyond * norm:
            return BEYOND
        if k > 0 and vv - vw <= TOLERANCE * norm:
            break  # |v| is the distance, within TOLERANCE
        repeated = False
        for i in range(k):
            if W[i, 0] == w0 and W[i, 1] == w1 and W[i, 2] == w2:
                repeated = True
        if repeated:
            break
        W[k, 0], W[k, 1], W[k, 2] = w0, w1, w2
        PA[k, 0], PA[k, 1], PA[k, 2] = a[0], a[1], a[2]
        PB[k, 0], PB[k, 1], PB[k, 2] = bb[0], bb[1], bb[2]
        mask = nearest_in_simplex(W, k + 1, v, weights)  # weights: of the kept, in order
        if mask == 15:  # the origin inside the tetrahedron: the sets overlap
            return INSIDE
        keep_carriers(PA, k + 1, mask)
        keep_carriers(PB, k + 1, mask)
        k = keep_carriers(W, k + 1, mask)
    else:
        return TOUCHING  # not converged in MAX_STEPS: leave it to FCL
    for r in range(3):
        pa, pb = 0.0, 0.0
        for i in range(k):
            pa += weights[i] * PA[i, r]
            pb += weights[i] * PB[i, r]
        out[1 + r], out[4 + r] = pa, pb
    d0, d1, d2 = out[1] - out[4], out[2] - out[5], out[3] - out[6]
    out[0] = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
    return SEPARATED
