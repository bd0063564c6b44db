"""Closed-form signed distances of points and spheres to primitives (world frame).

A sphere (centre ``c``, radius ``r``) is a point inflated by ``r``; for any convex ``X``,
``sd(sphere, X) = sd(c, X) - r`` exactly (separated or penetrating), with the witness point on
the sphere ``c + r n`` and ``n = (q - c) / sd(c, X)`` (``q`` the nearest boundary point of X).
These are exact where libccd's GJK on a smooth shape stops about 1e-4 m short in the witness
points, and they avoid EPA's hang on near-concentric spheres.
"""

from __future__ import annotations

import math

import numpy as np

_Z = np.array([0.0, 0.0, 1.0])
DistanceTuple = tuple[float, np.ndarray, np.ndarray]


def sphere_sphere(c_a: np.ndarray, r_a: float, c_b: np.ndarray, r_b: float) -> DistanceTuple:
    """``d = |c_b - c_a| - r_a - r_b``, points ``c_a + r_a u`` and ``c_b - r_b u``.

    ``u`` is the unit vector from ``c_a`` to ``c_b`` (+z for coincident centres).
    """
    delta = np.asarray(c_b, dtype=float) - c_a
    dist = math.sqrt(delta @ delta)
    u = delta / dist if dist > 1e-12 else _Z
    return dist - r_a - r_b, c_a + r_a * u, c_b - r_b * u


def segment_point(p0: np.ndarray, p1: np.ndarray, c: np.ndarray) -> np.ndarray:
    """The point of segment ``p0 p1`` nearest to ``c``."""
    axis = p1 - p0
    length2 = float(axis @ axis)
    s = 0.0 if length2 < 1e-24 else min(max(float((c - p0) @ axis) / length2, 0.0), 1.0)
    return p0 + s * axis


def sphere_capsule(
    c: np.ndarray, r: float, p0: np.ndarray, p1: np.ndarray, r_cap: float
) -> DistanceTuple:
    """Sphere (centre ``c``, radius ``r``) vs capsule (axis segment ``p0 p1``, radius ``r_cap``).

    Returns (d, point on the sphere, point on the capsule); a centre on the axis takes any
    direction perpendicular to it.
    """
    q = segment_point(p0, p1, c)
    delta = q - c
    dist = math.sqrt(delta @ delta)
    if dist > 1e-12:
        u = delta / dist
    else:
        axis = p1 - p0
        along_x = abs(axis[0]) > 0.9 * float(np.linalg.norm(axis))
        u = np.cross(axis, [0.0, 1.0, 0.0] if along_x else [1.0, 0.0, 0.0])
        norm = float(np.linalg.norm(u))
        u = u / norm if norm > 1e-12 else _Z
    return dist - r - r_cap, c + r * u, q - r_cap * u


def point_box(p: np.ndarray, T: np.ndarray, half: np.ndarray) -> tuple[float, np.ndarray]:
    """Signed distance of point ``p`` to the box (pose ``T``, half extents ``half``) and the
    nearest point of its boundary (world). Inside: the nearest face (depth ``min(h - |l|)``)."""
    R, t = T[:3, :3], T[:3, 3]
    local = (p - t) @ R
    if np.all(np.abs(local) <= half):
        gaps = half - np.abs(local)
        k = int(np.argmin(gaps))
        q = local.copy()
        q[k] = math.copysign(half[k], local[k])
        return -float(gaps[k]), R @ q + t
    q = np.clip(local, -half, half)
    return float(np.linalg.norm(local - q)), R @ q + t


def point_cylinder(
    p: np.ndarray, T: np.ndarray, radius: float, length: float
) -> tuple[float, np.ndarray]:
    """Signed distance of point ``p`` to a cylinder along its local z (full ``length``) and the
    nearest point of its boundary (world)."""
    R, t = T[:3, :3], T[:3, 3]
    x, y, z = (p - t) @ R
    half = length / 2.0
    rho = math.hypot(x, y)
    ux, uy = (x / rho, y / rho) if rho > 1e-12 else (1.0, 0.0)
    if rho <= radius and abs(z) <= half:
        side, cap = radius - rho, half - abs(z)
        if side < cap:
            q = np.array([ux * radius, uy * radius, z])
            return -side, R @ q + t
        return -cap, R @ np.array([x, y, math.copysign(half, z)]) + t
    rc = min(rho, radius)
    q = np.array([ux * rc, uy * rc, min(max(z, -half), half)])
    return math.sqrt((x - q[0]) ** 2 + (y - q[1]) ** 2 + (z - q[2]) ** 2), R @ q + t


def inflate(c: np.ndarray, r: float, d_point: float, q: np.ndarray) -> DistanceTuple | None:
    """A sphere's (d, p_sphere, p_other) from its centre's distance ``d_point`` and point ``q``.

    None when the centre lies on the boundary (|d_point| < 1e-12: no direction).
    """
    if abs(d_point) < 1e-12:
        return None
    n = (q - c) / d_point
    return d_point - r, c + r * n, q
