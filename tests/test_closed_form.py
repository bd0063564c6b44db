"""The closed-form distances against brute force over densely sampled boundaries.

Each closed form returns a signed distance ``d`` and a nearest boundary point ``q``. Exact
properties are checked to round-off: ``|p - q| = |d|``, ``q`` lies on the boundary, ``d < 0``
exactly when ``p`` is inside, and ``|d|`` never exceeds the distance to any boundary sample
(the nearest point is nearest). The sampled minimum then bounds ``|d|`` from above within the
sampling spacing. Query points are drawn in every region: inside near each face, beside, above,
at edges and corners, and on the cylinder's axis.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial import cKDTree

from casplan.collision.closed_form import (
    inflate,
    point_box,
    point_cylinder,
    segment_point,
    sphere_capsule,
    sphere_sphere,
)

RNG_SEED = 20261217
ROUND_OFF = 1e-9


def _random_pose(rng: np.random.Generator) -> np.ndarray:
    """A random rigid transform (rotation from a QR of a Gaussian matrix)."""
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = q, rng.uniform(-1.0, 1.0, 3)
    return T


def _to_world(T: np.ndarray, local: np.ndarray) -> np.ndarray:
    return local @ T[:3, :3].T + T[:3, 3]


def _box_boundary(half: np.ndarray, n: int = 60) -> np.ndarray:
    """Points on the six faces of a box, a grid of ``n x n`` on each."""
    faces = []
    for axis in range(3):
        u, v = [k for k in range(3) if k != axis]
        gu, gv = np.meshgrid(np.linspace(-half[u], half[u], n), np.linspace(-half[v], half[v], n))
        for sign in (-1.0, 1.0):
            face = np.zeros((n * n, 3))
            face[:, u], face[:, v], face[:, axis] = gu.ravel(), gv.ravel(), sign * half[axis]
            faces.append(face)
    return np.vstack(faces)


def _cylinder_boundary(radius: float, half: float, n_angle: int = 360) -> np.ndarray:
    """Points on the side and both caps of a z-axis cylinder."""
    angle = np.linspace(0.0, 2.0 * math.pi, n_angle, endpoint=False)
    za, zz = np.meshgrid(angle, np.linspace(-half, half, 200))
    side = np.stack([radius * np.cos(za), radius * np.sin(za), zz], axis=-1).reshape(-1, 3)
    ra, rr = np.meshgrid(angle, np.linspace(0.0, radius, 60))
    disk = np.stack([rr * np.cos(ra), rr * np.sin(ra), np.zeros_like(rr)], axis=-1).reshape(-1, 3)
    caps = [disk + np.array([0.0, 0.0, sign * half]) for sign in (-1.0, 1.0)]
    return np.vstack([side, *caps])


def _box_queries(half: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Local query points: inside near each face, and outside in face, edge and corner regions."""
    inside = rng.uniform(-0.95, 0.95, (120, 3)) * half
    outside = rng.uniform(-2.5, 2.5, (240, 3)) * half
    outside = outside[np.any(np.abs(outside) > half, axis=1)]
    near_faces = []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            p = rng.uniform(-0.6, 0.6, (10, 3)) * half
            p[:, axis] = sign * half[axis] * rng.uniform(0.8, 0.99, 10)
            near_faces.append(p)
    return np.vstack([inside, outside, *near_faces])


def _cylinder_queries(radius: float, half: float, rng: np.random.Generator) -> np.ndarray:
    """Local query points in every region of a z-axis cylinder, the axis included."""
    def ring(rho: np.ndarray, z: np.ndarray) -> np.ndarray:
        angle = rng.uniform(0.0, 2.0 * math.pi, rho.size)
        return np.stack([rho * np.cos(angle), rho * np.sin(angle), z], axis=1)

    n = 40
    return np.vstack([
        ring(rng.uniform(0.0, 0.95, n) * radius, rng.uniform(-0.95, 0.95, n) * half),  # inside
        ring(rng.uniform(0.7, 0.98, n) * radius, rng.uniform(-0.2, 0.2, n) * half),  # near side
        ring(rng.uniform(0.0, 0.3, n) * radius, rng.uniform(0.8, 0.98, n) * half),  # near cap
        ring(rng.uniform(1.05, 3.0, n) * radius, rng.uniform(-0.95, 0.95, n) * half),  # beside
        ring(rng.uniform(0.0, 0.95, n) * radius, rng.uniform(1.05, 3.0, n) * half),  # above
        ring(rng.uniform(0.0, 0.95, n) * radius, -rng.uniform(1.05, 3.0, n) * half),  # below
        ring(rng.uniform(1.05, 3.0, n) * radius, rng.uniform(1.05, 3.0, n) * half),  # rim
        ring(np.zeros(n), rng.uniform(-3.0, 3.0, n) * half),  # on the axis
    ])


def _assert_nearest(
    d: float, p: np.ndarray, q: np.ndarray, inside: bool, boundary: cKDTree, spacing: float
) -> None:
    assert abs(np.linalg.norm(p - q) - abs(d)) < ROUND_OFF
    assert (d < 0.0) == inside
    sampled = float(boundary.query(p)[0])
    assert abs(d) <= sampled + ROUND_OFF
    assert sampled - abs(d) <= spacing


def test_point_box_matches_the_boundary() -> None:
    rng = np.random.default_rng(RNG_SEED)
    for _ in range(3):
        T, half = _random_pose(rng), rng.uniform(0.05, 0.4, 3)
        boundary = cKDTree(_to_world(T, _box_boundary(half)))
        spacing = float(np.linalg.norm(2.0 * half / 59))
        for local in _box_queries(half, rng):
            p = _to_world(T, local)
            d, q = point_box(p, T, half)
            q_local = (q - T[:3, 3]) @ T[:3, :3]
            assert np.all(np.abs(q_local) <= half + ROUND_OFF)
            assert np.any(np.abs(np.abs(q_local) - half) < ROUND_OFF)  # on a face
            _assert_nearest(d, p, q, bool(np.all(np.abs(local) < half)), boundary, spacing)


def test_point_cylinder_matches_the_boundary() -> None:
    rng = np.random.default_rng(RNG_SEED + 1)
    for _ in range(3):
        T = _random_pose(rng)
        radius, length = rng.uniform(0.03, 0.2), rng.uniform(0.1, 0.6)
        half = length / 2.0
        boundary = cKDTree(_to_world(T, _cylinder_boundary(radius, half)))
        spacing = math.hypot(2.0 * math.pi * radius / 360, length / 199, radius / 59)
        for local in _cylinder_queries(radius, half, rng):
            p = _to_world(T, local)
            d, q = point_cylinder(p, T, radius, length)
            x, y, z = (q - T[:3, 3]) @ T[:3, :3]
            rho = math.hypot(x, y)
            on_side = abs(rho - radius) < ROUND_OFF and abs(z) <= half + ROUND_OFF
            on_cap = abs(abs(z) - half) < ROUND_OFF and rho <= radius + ROUND_OFF
            assert on_side or on_cap
            inside = math.hypot(local[0], local[1]) < radius and abs(local[2]) < half
            _assert_nearest(d, p, q, inside, boundary, spacing)


def test_point_cylinder_on_the_axis_inside_takes_the_nearer_face() -> None:
    T = np.eye(4)
    d_cap, q_cap = point_cylinder(np.array([0.0, 0.0, 0.18]), T, 0.1, 0.4)
    assert d_cap == pytest.approx(-0.02) and q_cap == pytest.approx([0.0, 0.0, 0.2])
    d_side, q_side = point_cylinder(np.zeros(3), T, 0.1, 0.4)
    assert d_side == pytest.approx(-0.1)
    assert math.hypot(q_side[0], q_side[1]) == pytest.approx(0.1) and q_side[2] == 0.0


def test_segment_point_is_the_nearest_sample() -> None:
    rng = np.random.default_rng(RNG_SEED + 2)
    s = np.linspace(0.0, 1.0, 20001)[:, None]
    for _ in range(200):
        p0, p1, c = rng.uniform(-1.0, 1.0, (3, 3))
        samples = p0 + s * (p1 - p0)
        best = float(np.min(np.linalg.norm(samples - c, axis=1)))
        near = segment_point(p0, p1, c)
        assert np.linalg.norm(np.cross(near - p0, p1 - p0)) < 1e-9  # on the line
        assert np.linalg.norm(near - c) <= best + ROUND_OFF
        assert best - np.linalg.norm(near - c) < 1e-4
    point = np.array([0.3, -0.2, 0.1])
    assert segment_point(point, point, np.zeros(3)) == pytest.approx(point)


def test_sphere_sphere_points_face_each_other() -> None:
    c_a, c_b = np.array([0.0, 0.0, 0.0]), np.array([0.3, 0.4, 0.0])
    d, p_a, p_b = sphere_sphere(c_a, 0.1, c_b, 0.2)
    assert d == pytest.approx(0.2)
    assert p_a == pytest.approx([0.06, 0.08, 0.0]) and p_b == pytest.approx([0.18, 0.24, 0.0])
    d, p_a, p_b = sphere_sphere(c_a, 0.1, c_a, 0.2)  # coincident: +z by convention
    assert d == pytest.approx(-0.3)
    assert p_a == pytest.approx([0.0, 0.0, 0.1]) and p_b == pytest.approx([0.0, 0.0, -0.2])


def test_sphere_capsule_is_the_nearest_axis_sphere() -> None:
    rng = np.random.default_rng(RNG_SEED + 3)
    s = np.linspace(0.0, 1.0, 20001)[:, None]
    for _ in range(200):
        c, p0, p1 = rng.uniform(-1.0, 1.0, (3, 3))
        r, r_cap = rng.uniform(0.01, 0.3, 2)
        d, on_sphere, on_capsule = sphere_capsule(c, r, p0, p1, r_cap)
        axis_distance = float(np.min(np.linalg.norm(p0 + s * (p1 - p0) - c, axis=1)))
        assert d == pytest.approx(axis_distance - r - r_cap, abs=1e-4)
        assert np.linalg.norm(on_sphere - c) == pytest.approx(r)
        assert np.linalg.norm(on_capsule - segment_point(p0, p1, c)) == pytest.approx(r_cap)
        assert np.linalg.norm(on_capsule - on_sphere) == pytest.approx(abs(d))


@pytest.mark.parametrize("axis", [[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.6, 0.8, 0.0]])
def test_sphere_capsule_centre_on_the_axis_takes_a_perpendicular(axis: list[float]) -> None:
    p0, p1 = np.zeros(3), 0.5 * np.array(axis)
    c = 0.5 * p1
    d, on_sphere, on_capsule = sphere_capsule(c, 0.05, p0, p1, 0.1)
    assert d == pytest.approx(-0.15)
    u = (on_sphere - c) / 0.05
    assert np.linalg.norm(u) == pytest.approx(1.0)
    assert abs(u @ np.array(axis)) < 1e-12
    assert on_capsule == pytest.approx(c - 0.1 * u)


def test_inflate_moves_the_witness_onto_the_sphere() -> None:
    c, q = np.zeros(3), np.array([0.0, 0.3, 0.0])
    outside = inflate(c, 0.1, 0.3, q)
    assert outside is not None
    assert outside[0] == pytest.approx(0.2) and outside[1] == pytest.approx([0.0, 0.1, 0.0])
    assert outside[2] is q
    inside = inflate(c, 0.1, -0.3, -q)  # the centre inside, its nearest boundary point at -q
    assert inside is not None
    assert inside[0] == pytest.approx(-0.4) and inside[1] == pytest.approx([0.0, 0.1, 0.0])
    assert inflate(c, 0.1, 0.0, c) is None
