"""The two sides of a fast posture check: link spheres and 26-DOP bodies.

A sampling planner asks "is this posture free?" tens of thousands of times; FCL's signed
distance answers in ~1 ms a posture from Python. These models answer for many postures in one
vectorized pass, at the price of exactness — they seed the optimizer, whose result the dense
certificate still proves (:mod:`casplan.certify`):

- A **link shape** (of a moving link) is covered by spheres: its surface is sampled densely
  (spacing δ = s / 3), the samples are grouped by a voxel grid of size s, and each group becomes
  a sphere about its mean whose radius reaches the group's farthest sample plus δ (the gap
  between samples). Spheres and capsules are their own spheres.
- Every **body** a sphere can hit — an obstacle piece, or a link shape — is its 26-DOP: the
  half-spaces ``u_f · y ≤ h(u_f)`` of the 26 directions u_f ∈ {−1, 0, 1}³ \\ 0 (normalized)
  in the shape's own frame, h the shape's exact support function. The DOP contains the shape, so
  ``max_f (u_f · y − h(u_f))`` — a lower bound on the distance from y to the DOP, and the
  exact depth inside it — never overstates the clearance: a box is its own DOP, a cylinder's
  cross-section an octagon around its circle.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
import trimesh

from casplan.collision.shapes import Shape

DIRECTIONS = np.array([d for d in itertools.product((-1.0, 0.0, 1.0), repeat=3) if any(d)])
DIRECTIONS /= np.linalg.norm(DIRECTIONS, axis=1, keepdims=True)
"""(26, 3) unit directions of the DOP's half-spaces."""

SPHERE_SPACING = 0.03
"""Voxel size s grouping a link surface's samples into spheres [m]."""


def dop_offsets(shape: Shape) -> np.ndarray:
    """(26,) support values h(u_f) = max over the shape of u_f · y, in its own frame [m]."""
    eye = np.eye(4)
    return np.array([shape.support(eye, u) for u in DIRECTIONS])


def dop_depth(y: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """max_f (u_f · y − h_f) for points y (m, 3) against DOP offsets (m, 26) [m]: at most the
    distance of y to the DOP, the exact depth (negative) inside it."""
    return (y @ DIRECTIONS.T - offsets).max(axis=1)


@dataclass(frozen=True)
class Spheres:
    """Spheres covering a shape: centres (k, 3) in the shape's frame and radii (k,) [m]."""

    centres: np.ndarray
    radii: np.ndarray


def _surface(shape: Shape, spacing: float, seed: int) -> np.ndarray | None:
    """Samples of a polyhedral shape's surface (its core's hull), about ``spacing`` apart."""
    points = np.asarray(shape.vertices, float)
    try:
        hull = trimesh.convex.convex_hull(points)
    except Exception:
        return None
    count = int(np.clip(hull.area / spacing**2, 64, 20000))
    samples, _ = trimesh.sample.sample_surface(hull, count, seed=seed)
    return np.vstack([np.asarray(samples), points])


def _segment_spheres(shape: Shape, spacing: float) -> Spheres:
    """A sphere or a capsule: spheres of its radius along its core segment."""
    a, b = shape.vertices[0], shape.vertices[-1]
    steps = max(int(np.ceil(np.linalg.norm(b - a) / spacing)), 0)
    centres = np.linspace(a, b, steps + 1)
    return Spheres(centres, np.full(len(centres), shape.inflate))


def cover(shape: Shape, spacing: float = SPHERE_SPACING, seed: int = 0) -> Spheres:
    """Spheres whose union holds the shape's surface (see the module docstring).

    Args:
        shape: The shape (its own frame).
        spacing: Voxel size s [m]; the spheres' radii are about s √3 / 2 + s / 3.
        seed: Seed of the surface sampling.
    """
    if shape.kind in ("sphere", "capsule"):
        return _segment_spheres(shape, spacing)
    gap = spacing / 3.0
    points = _surface(shape, gap, seed)
    if points is None:
        points = np.asarray(shape.vertices, float)
    keys = np.floor(points / spacing).astype(np.int64)
    _, group = np.unique(keys, axis=0, return_inverse=True)
    group = group.reshape(-1)
    n = int(group.max()) + 1
    counts = np.bincount(group, minlength=n)[:, None]
    centres = np.stack([np.bincount(group, points[:, k], n) for k in range(3)], axis=1) / counts
    reach = np.linalg.norm(points - centres[group], axis=1)
    radii = np.zeros(n)
    np.maximum.at(radii, group, reach)
    return Spheres(centres, radii + gap + shape.inflate)
