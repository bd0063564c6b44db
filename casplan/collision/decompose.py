"""Convex pieces of a concave mesh that still contain it, and when a link needs them.

V-HACD (through trimesh/vhacdx) approximates a mesh by convex pieces, but its pieces are fitted
to a voxelization: parts of the surface may stick out of every piece, which would make a
collision model that is not conservative. :func:`covering_pieces` grows the pieces until they
cover the surface: the mesh is subdivided into triangles of edges at most :data:`COVER_EDGE`;
every triangle that no piece holds whole is given to the piece nearest its centroid, and that
piece becomes the hull of its own vertices and those of its triangles. A triangle lies in the
hull of its three vertices, so every triangle — the whole surface — lies in some piece, and a
piece grows only by small triangles near it.

:func:`needs_pieces` decides the ``auto`` collision mode per mesh: pieces when the mesh is
watertight (V-HACD needs a closed surface) and its hull's volume exceeds the mesh's by more than
:data:`OVERFILL` times and by more than :data:`OVERFILL_VOLUME`. Measured: the UR5's upper arm
(hull 1.46 times the mesh, 2.5 dm³ more) and forearm (1.55, 1.4 dm³) get pieces; the Robotiq
fingers (1.65–2.46 times, but at most 16 cm³ more) and every Panda and Fetch collision mesh
(≤ 1.07 times) keep their hulls.
"""

from __future__ import annotations

from typing import Any

import numpy as np

OVERFILL = 1.3
"""A watertight mesh whose hull is larger than this times its volume is split into pieces …"""
OVERFILL_VOLUME = 1.25e-4
"""… when the hull's excess volume is also larger than this [m³] (a 5 cm cube): a small part
(a finger) over-filled by a few millimetres is not worth the extra shapes."""


COVER_EDGE = 0.01
"""The mesh is split into triangles of edges at most this long [m] before they are handed to
the pieces, so that a piece grows by at most about this much."""


def needs_pieces(mesh: Any) -> bool:
    """Whether a (trimesh) mesh should be modelled by convex pieces (see the module docstring)."""
    if not mesh.is_watertight or mesh.volume <= 0.0:
        return False
    hull = mesh.convex_hull.volume
    return bool(hull > OVERFILL * mesh.volume and hull - mesh.volume > OVERFILL_VOLUME)


def covering_pieces(mesh: Any, parts: list[np.ndarray]) -> list[np.ndarray]:
    """The vertex sets of pieces that cover ``mesh``'s surface: each of ``parts`` (vertex
    arrays of V-HACD's pieces) grown by the (subdivided) mesh triangles that no piece contains
    and that are nearest to it."""
    import trimesh

    hulls = [trimesh.convex.convex_hull(np.asarray(p, float)) for p in parts if len(p) >= 4]
    if not hulls:
        return [np.asarray(mesh.vertices, float)]
    V, F = trimesh.remesh.subdivide_to_size(mesh.vertices, mesh.faces, COVER_EDGE)
    inside = np.array([_inside(h, V) for h in hulls])  # (pieces, vertices)
    covered = inside[:, F].all(axis=2).any(axis=0)  # some piece holds the whole triangle
    loose = F[~covered]
    out = [np.asarray(h.vertices, float) for h in hulls]
    if len(loose):
        centres = V[loose].mean(axis=1)
        gap = np.array([_outside(h, centres) for h in hulls])
        owner = gap.argmin(axis=0)
        for k in range(len(hulls)):
            own = np.unique(loose[owner == k].ravel())
            if own.size:
                out[k] = np.vstack([out[k], V[own]])
    return out


def _planes(hull: Any) -> tuple[np.ndarray, np.ndarray]:
    n = hull.face_normals
    return n, np.einsum("ij,ij->i", n, hull.vertices[hull.faces[:, 0]])


def _outside(hull: Any, points: np.ndarray) -> np.ndarray:
    """Largest violation of the hull's face planes by each point [m] (≤ 0 inside)."""
    n, offset = _planes(hull)
    return (points @ n.T - offset).max(axis=1)


def _inside(hull: Any, points: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    return _outside(hull, points) <= tol
