"""Penetration depth by the expanding polytope algorithm (EPA), compiled (numba).

When GJK (:func:`casplan.collision.gjk.gjk_simplex`) ends with the origin inside a tetrahedron
of D = A − B, the sets overlap and their signed distance is minus the penetration depth

.. math::

    δ = \\min_{|n| = 1} \\max_{z ∈ D} n·z,

the distance from the origin to D's boundary. EPA grows a polytope inside D from the
tetrahedron: its face nearest the origin (distance f, outward normal n) gives ``f ≤ δ``; the
support point w of D along n gives ``δ ≤ n·w``; when ``n·w − f`` is below
:data:`TOLERANCE` the depth is f, else w is added (the faces it sees are removed and the
horizon joined to it) — van den Bergen, *Collision Detection in Interactive 3D Environments*
§4.3.8. The normal from A to B is n (A moves by −δ n to separate), and the witness points are
the barycentric combination, on the nearest face, of its vertices' points on A and B: ``p_A −
p_B = δ n``.

Polytope obstacles converge in a few steps; a cylinder (smooth) in more; a polytope that would
outgrow :data:`MAX_FACES`, or steps beyond :data:`MAX_STEPS`, report failure (FCL answers).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from casplan.collision.gjk import INSIDE, TOUCHING, gjk_simplex, support_b, support_points

TOLERANCE = 1e-9
"""Largest gap between the depth's lower and upper bound [m]."""
MAX_STEPS = 64
"""Most vertices EPA adds."""
MAX_FACES = 256
"""Most faces of the polytope (every step adds at most a few more than it removes)."""
PENETRATING = 4
"""Status: the sets overlap; ``out`` holds minus the depth and the witness points."""


@njit(cache=True)
def _face(V: np.ndarray, i: int, j: int, k: int, normal: np.ndarray) -> float:
    """The unit normal of triangle (i, j, k) of V (counter-clockwise seen from outside) into
    ``normal``; returns the origin's distance to its plane along it (inf if degenerate)."""
    ax, ay, az = V[j, 0] - V[i, 0], V[j, 1] - V[i, 1], V[j, 2] - V[i, 2]
    bx, by, bz = V[k, 0] - V[i, 0], V[k, 1] - V[i, 1], V[k, 2] - V[i, 2]
    nx, ny, nz = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
    norm = np.sqrt(nx * nx + ny * ny + nz * nz)
    if norm < 1e-18:
        return np.inf
    normal[0], normal[1], normal[2] = nx / norm, ny / norm, nz / norm
    return normal[0] * V[i, 0] + normal[1] * V[i, 1] + normal[2] * V[i, 2]


@njit(cache=True)
def _add_face(V: np.ndarray, F: np.ndarray, N: np.ndarray, dist: np.ndarray,
              alive: np.ndarray, m: int, i: int, j: int, k: int) -> int:
    """Append face (i, j, k) as face m; returns the new face count (-1 when full)."""
    if m >= F.shape[0]:
        return -1
    F[m, 0], F[m, 1], F[m, 2] = i, j, k
    dist[m] = _face(V, i, j, k, N[m])
    alive[m] = True
    return m + 1


@njit(cache=True)
def _witness(V: np.ndarray, VA: np.ndarray, VB: np.ndarray, face: np.ndarray, n: np.ndarray,
             depth: float, out: np.ndarray) -> None:
    """``out[1:4]``, ``out[4:7]``: the points on A and B of the projection ``depth · n`` of the
    origin on the face (barycentric weights from the sub-triangles' areas)."""
    p = depth * n
    a, b, c = V[face[0]], V[face[1]], V[face[2]]
    total = np.cross(b - a, c - a) @ n
    la = np.cross(b - p, c - p) @ n / total
    lb = np.cross(c - p, a - p) @ n / total
    lc = 1.0 - la - lb
    for r in range(3):
        out[1 + r] = la * VA[face[0], r] + lb * VA[face[1], r] + lc * VA[face[2], r]
        out[4 + r] = la * VB[face[0], r] + lb * VB[face[1], r] + lc * VB[face[2], r]


@njit(cache=True)
def penetration(A: np.ndarray, count_a: int, kind: int, B: np.ndarray, count_b: int,
                cyl: np.ndarray, W: np.ndarray, PA: np.ndarray, PB: np.ndarray,
                out: np.ndarray) -> int:
    """EPA from GJK's tetrahedron (W, PA, PB (4, 3), the origin inside): writes ``out`` =
    (−δ, witness on A, witness on B) and returns :data:`PENETRATING`, or :data:`TOUCHING`
    when it cannot tell (a degenerate start, the polytope full, or no convergence)."""
    size = MAX_STEPS + 4
    V, VA, VB = np.empty((size, 3)), np.empty((size, 3)), np.empty((size, 3))
    F, N = np.empty((MAX_FACES, 3), np.int64), np.empty((MAX_FACES, 3))
    dist, alive = np.empty(MAX_FACES), np.zeros(MAX_FACES, dtype=np.bool_)
    V[:4], VA[:4], VB[:4] = W, PA, PB
    m = 0
    for i, j, k, o in ((0, 1, 2, 3), (0, 3, 1, 2), (0, 2, 3, 1), (1, 3, 2, 0)):
        if (np.cross(V[j] - V[i], V[k] - V[i]) @ (V[o] - V[i])) > 0.0:
            j, k = k, j  # the fourth vertex must lie behind the face
        m = _add_face(V, F, N, dist, alive, m, i, j, k)
    nv = 4
    a, bb = np.empty(3), np.empty(3)
    edges = np.empty((3 * MAX_FACES, 2), np.int64)
    for _ in range(MAX_STEPS + 1):
        best, f = np.inf, -1
        for q in range(m):
            if alive[q] and dist[q] < best:
                best, f = dist[q], q
        if f < 0 or not np.isfinite(best) or best < -1e-9:
            return TOUCHING
        n = N[f]
        support_points(A, count_a, n[0], n[1], n[2], a)
        support_b(kind, B, count_b, cyl, -n[0], -n[1], -n[2], bb)
        w = a - bb
        if n @ w - best <= TOLERANCE:
            out[0] = -max(best, 0.0)
            _witness(V, VA, VB, F[f], n, max(best, 0.0), out)
            return PENETRATING
        if nv >= size:
            return TOUCHING
        V[nv], VA[nv], VB[nv] = w, a, bb
        ne = 0
        for q in range(m):  # the faces w sees go; their unshared edges are the horizon
            if alive[q] and N[q] @ (w - V[F[q, 0]]) > 0.0:
                alive[q] = False
                for e in range(3):
                    u, v = F[q, e], F[q, (e + 1) % 3]
                    shared = -1
                    for x in range(ne):
                        if edges[x, 0] == v and edges[x, 1] == u:
                            shared = x
                    if shared >= 0:
                        ne -= 1
                        edges[shared, 0], edges[shared, 1] = edges[ne, 0], edges[ne, 1]
                    else:
                        edges[ne, 0], edges[ne, 1] = u, v
                        ne += 1
        for x in range(ne):
            m = _add_face(V, F, N, dist, alive, m, edges[x, 0], edges[x, 1], nv)
            if m < 0:
                return TOUCHING
        nv += 1
    return TOUCHING


@njit(cache=True)
def signed_distance(A: np.ndarray, count_a: int, kind: int, B: np.ndarray, count_b: int,
                    cyl: np.ndarray, out: np.ndarray, beyond: float = np.inf) -> int:
    """:func:`casplan.collision.gjk.gjk_distance` that also measures overlapping sets: returns
    SEPARATED, BEYOND, :data:`PENETRATING` (``out[0]`` minus the depth) or TOUCHING (no
    answer: touching within GJK's tolerance, or EPA could not tell)."""
    W, PA, PB = np.empty((4, 3)), np.empty((4, 3)), np.empty((4, 3))
    found = gjk_simplex(A, count_a, kind, B, count_b, cyl, out, beyond, W, PA, PB)
    if found == INSIDE:
        return penetration(A, count_a, kind, B, count_b, cyl, W, PA, PB, out)
    return found
