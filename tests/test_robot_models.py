"""Collision models for robots other than the Panda: simplified large hulls, convex pieces."""

from __future__ import annotations

import numpy as np
import trimesh

from casplan.collision.simplify import SIMPLIFY_ABOVE, simplify_hull


def _outside(points: np.ndarray, V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Largest violation of the face planes of hull (V, F) by each point [m]."""
    mesh = trimesh.Trimesh(V, F, process=False)
    n = mesh.face_normals
    return (points @ n.T - np.einsum("ij,ij->i", n, V[F[:, 0]])).max(axis=1)


def test_a_large_hull_is_simplified_to_a_containing_polytope() -> None:
    """A 1024-sided cylinder (2048 hull vertices): the polytope holds every vertex of the hull,
    none of its own vertices is farther than the tolerance from the hull, and it has far fewer
    vertices."""
    cylinder = trimesh.creation.cylinder(radius=0.04, height=0.03, sections=1024)
    hull = cylinder.convex_hull
    V, F = np.asarray(hull.vertices), np.asarray(hull.faces)
    assert len(V) > SIMPLIFY_ABOVE
    P, Q = simplify_hull(V, F, tolerance=0.001)
    assert len(P) < len(V) / 8
    assert _outside(V, P, Q).max() <= 1e-9  # the hull lies inside the polytope
    _, distance, _ = trimesh.proximity.closest_point(hull, P)
    assert distance.max() <= 0.001 + 1e-9
    assert _outside(P, V, F).max() > 1e-4  # and it is not the hull itself


def test_a_small_hull_is_kept() -> None:
    box = trimesh.creation.box([0.1, 0.2, 0.3])
    V, F = np.asarray(box.vertices), np.asarray(box.faces)
    P, Q = simplify_hull(V, F)
    assert np.array_equal(P, V) and np.array_equal(Q, F)
