"""Fewer vertices for a large convex hull, without giving up containment.

A finely tessellated mesh (a cylinder of a few thousand triangles, as the UR5's force sensor) has a
hull with thousands of vertices; every FCL query, swept point cloud and bound over it costs in
proportion. :func:`simplify_hull` replaces such a hull H by a polytope P ⊇ H cut out by a few of
H's own supporting planes:

    P = ∩_{i ∈ S} {x : n_i·x ≤ h_i},   h_i = max_{v ∈ H} n_i·v

starting from the 14 supporting planes along the axes and the cube diagonals (so P is bounded)
and adding, while the largest distance from P to H exceeds the tolerance ε, the face plane of H
most violated by P's farthest vertex. Since dist(·, H) is convex, its maximum over P is at a
vertex of P, so ``max_v dist(v, H) ≤ ε`` bounds the excess everywhere: H ⊆ P ⊆ H ⊕ ball(ε).

Measured (ε = 1 mm): the UR5's ``fts_robotside`` hull goes from 4093 to 132 vertices and the
Robotiq base from 781 to 120. Hulls of a few hundred vertices gain nothing (a polytope cut by
planes has simple vertices, about twice as many as its faces), so only hulls above
:data:`SIMPLIFY_ABOVE` vertices are simplified.
"""

from __future__ import annotations

import numpy as np

SIMPLIFY_ABOVE = 256
"""Hulls with more vertices than this are simplified."""
SIMPLIFY_TOLERANCE = 0.001
"""Largest distance [m] of the simplified polytope from the hull it contains."""
MAX_PLANES = 600
"""Planes at most (then the hull is kept as it is)."""


def _start_directions() -> np.ndarray:
    axes = np.vstack([np.eye(3), -np.eye(3)])
    corners = np.array([[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)], float)
    return np.vstack([axes, corners / np.sqrt(3.0)])


def simplify_hull(vertices: np.ndarray, faces: np.ndarray, tolerance: float = SIMPLIFY_TOLERANCE
                  ) -> tuple[np.ndarray, np.ndarray]:
    """A polytope containing the hull (V, F), within ``tolerance`` [m] of it (see the module
    docstring); the hull itself when it is small, degenerate, or needs too many planes.

    Returns:
        (vertices (M, 3), triangles (K, 3)) of the polytope.
    """
    import trimesh
    from scipy.spatial import HalfspaceIntersection, QhullError

    V = np.asarray(vertices, float)
    F = np.asarray(faces, np.int64).reshape(-1, 3)
    if len(V) <= SIMPLIFY_ABOVE:
        return V, F
    hull = trimesh.Trimesh(V, F, process=False)
    normals = hull.face_normals
    offsets = np.einsum("ij,ij->i", normals, V[F[:, 0]])
    dirs = _start_directions()
    A, b = list(dirs), list((V @ dirs.T).max(axis=0))
    inside = V.mean(axis=0)
    try:
        while len(A) <= MAX_PLANES:
            halfspaces = np.column_stack([np.array(A), -np.array(b)])
            P = HalfspaceIntersection(halfspaces, inside).intersections
            violation = P @ normals.T - offsets  # > 0: outside that face plane of H
            outside = violation.max(axis=1) > 0.0
            if not outside.any():
                break
            _, distance, _ = trimesh.proximity.closest_point(hull, P)
            distance = np.where(outside, distance, 0.0)
            worst = int(np.argmax(distance))
            if distance[worst] <= tolerance:
                break
            face = int(np.argmax(violation[worst]))
            A.append(normals[face])
            b.append(offsets[face])
        else:
            return V, F
        out = trimesh.convex.convex_hull(P)
    except (QhullError, ValueError):
        return V, F
    if len(out.vertices) >= len(V):
        return V, F
    return np.asarray(out.vertices, float), np.asarray(out.faces, np.int64)
