"""Tests of the compiled GJK distance and EPA depth (casplan.collision.gjk, .epa): against the
plane bound along their own normal (exact where they meet it: any direction's bound is at most
the signed distance) and against FCL, for point sets and exact cylinders."""

from __future__ import annotations

import fcl
import numpy as np
import pytest

from casplan.collision import convex_geometry, pair_distance
from casplan.collision.epa import PENETRATING, signed_distance
from casplan.collision.gjk import BEYOND, CYLINDER, POINTS, SEPARATED, TOUCHING, gjk_distance


def _cylinder(rng: np.random.Generator, spread: float) -> tuple[np.ndarray, fcl.CollisionObject]:
    """A random cylinder (half length 0.1, radius 0.05): its parameters and an FCL object."""
    c, a = rng.normal(size=3) * spread, rng.normal(size=3)
    a /= np.linalg.norm(a)
    z = np.array([0.0, 0.0, 1.0])
    v, cos = np.cross(z, a), float(z @ a)
    K = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    R = np.eye(3) + K + K @ K * ((1 - cos) / float(v @ v))
    return np.array([*c, *a, 0.1, 0.05]), fcl.CollisionObject(fcl.Cylinder(0.05, 0.2),
                                                               fcl.Transform(R, c))


def _lowest(kind: int, B: np.ndarray, cyl: np.ndarray, n: np.ndarray) -> float:
    """min n·z over B (exact)."""
    if kind == POINTS:
        return float((n @ B).min())
    along = float(n @ cyl[3:6])
    return float(n @ cyl[:3]) - abs(along) * cyl[6] - cyl[7] * np.sqrt(max(1 - along**2, 0.0))


@pytest.mark.parametrize("kind", [POINTS, CYLINDER])
@pytest.mark.parametrize("spread", [0.3, 0.08])  # mostly apart, mostly overlapping
def test_distance_and_depth_are_exact_and_never_above_fcl(kind: int, spread: float) -> None:
    rng = np.random.default_rng(kind * 10 + int(spread * 100))
    out = np.empty(7)
    counts = {SEPARATED: 0, PENETRATING: 0, TOUCHING: 0}
    for _ in range(400):
        A = rng.normal(size=(3, int(rng.integers(1, 30)))) * 0.1
        if kind == POINTS:
            B, cyl = rng.normal(size=(3, 8)) * 0.1 + rng.normal(size=(3, 1)) * spread, np.zeros(8)
            obj = fcl.CollisionObject(convex_geometry(B.T, None), fcl.Transform())
        else:
            (cyl, obj), B = _cylinder(rng, spread), np.zeros((3, 1))
        found = signed_distance(A, A.shape[1], kind, B, B.shape[1] if kind == POINTS else 0, cyl,
                                out)
        counts[found] += 1
        if found == TOUCHING:
            continue
        d, pa, pb = out[0], out[1:4], out[4:7]
        n = (pb - pa) / d  # from A to B, also in penetration (p_b − p_a = d n)
        assert np.linalg.norm(n) == pytest.approx(1.0, abs=1e-9)
        plane = _lowest(kind, B, cyl, n) - float((n @ A).max())  # at most the truth
        assert d == pytest.approx(plane, abs=1e-8)
        cloud = np.vstack([A.T] * 3) if A.shape[1] < 3 else A.T
        reference = pair_distance(fcl.CollisionObject(convex_geometry(cloud, None),
                                                      fcl.Transform()), obj)[0]
        assert d <= reference + 1e-6
        if found == SEPARATED:
            assert gjk_distance(A, A.shape[1], kind, B, B.shape[1], cyl, out) == SEPARATED
            assert out[0] == pytest.approx(d, abs=1e-12)
    assert counts[SEPARATED] > 20 and counts[PENETRATING] > 20 and counts[TOUCHING] < 8, counts


def test_far_pairs_stop_at_the_bound_and_overlaps_are_reported() -> None:
    out = np.empty(7)
    A = np.array([[0.0, 0.1], [0.0, 0.0], [0.0, 0.0]])  # a segment along x
    B = np.array([[0.5, 0.6, 0.5], [0.0, 0.0, 0.1], [0.0, 0.0, 0.0]])  # 0.4 beyond its end
    assert gjk_distance(A, 2, POINTS, B, 3, np.zeros(8), out) == SEPARATED
    assert out[0] == pytest.approx(0.4, abs=1e-12)
    assert gjk_distance(A, 2, POINTS, B, 3, np.zeros(8), out, 0.3) == BEYOND
    assert gjk_distance(A, 2, POINTS, B, 3, np.zeros(8), out, 0.5) == SEPARATED
    cube = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]).T * 0.1
    inner = cube + np.array([[0.05], [0.013], [0.007]])
    assert gjk_distance(cube, 8, POINTS, inner, 8, np.zeros(8), out) == TOUCHING
    assert signed_distance(cube, 8, POINTS, inner, 8, np.zeros(8), out) == PENETRATING
    assert out[0] == pytest.approx(-0.15, abs=1e-9)  # move 0.15 m along x to separate
    np.testing.assert_allclose((out[4:7] - out[1:4]) / out[0], [1.0, 0, 0], atol=1e-9)  # A→B


def test_core_bounds_subtract_both_radii_and_take_the_nearest_piece() -> None:
    """Two spheres (cores: their centres) 0.5 m apart, radii 0.1 and 0.15; a capsule core (a
    segment) against two sphere pieces: lower bounds within 2e-9 of the truth, never above."""
    from casplan.collision.core_distance import TOUCH_FLAG, core_gap, nearest_piece

    a, b = np.zeros((3, 1)), np.array([[0.5], [0.0], [0.0]])
    assert 0.25 - 2e-9 <= core_gap(a, 0.1, b, 0.15) <= 0.25
    assert np.isnan(core_gap(a, 0.3, b, 0.25))  # overlapping radii: FCL's to tell
    segment = np.array([[0.0, 0.0], [0.0, 0.0], [-0.2, 0.2]])
    pieces = np.array([[0.6, 0.0], [0.0, 0.3], [0.0, 0.0]])  # sphere centres, radii below
    radius = np.array([0.05, 0.1])
    index = np.zeros(2, np.int64)
    gaps = np.zeros(2)  # no box bound: both pieces are measured
    d, j = nearest_piece(segment, 0.05, np.arange(2), gaps, index, pieces, np.arange(2),
                         index + 1, radius, np.zeros((2, 8)))
    assert j == 1 and 0.15 - 2e-9 <= d <= 0.15  # 0.3 - 0.05 - 0.1 (the other: 0.5)
    d, j = nearest_piece(segment, 0.2, np.arange(2), gaps, index, pieces, np.arange(2),
                         index + 1, radius, np.zeros((2, 8)))
    assert j == TOUCH_FLAG  # 0.3 - 0.2 - 0.1 = 0: no proven sign


def test_the_nearest_piece_by_gaps_is_that_of_every_piece_in_gap_order() -> None:
    """A box core among 300 sphere pieces with box gaps (lower bounds, many tied): the same
    (bound, piece) as measuring in the stable order of every gap, touching included."""
    from casplan.collision.core_distance import TOUCH_FLAG, nearest_piece, nearest_piece_by_gaps

    rng = np.random.default_rng(9)
    core = np.array([[x, y, z] for x in (-0.1, 0.1) for y in (-0.1, 0.1)
                     for z in (-0.1, 0.1)], dtype=float).T
    m = 300
    index, one = np.zeros(m, np.int64), np.arange(m)
    seen = set()
    for trial in range(40):
        centres = rng.uniform(-1.0, 1.0, (3, m))
        radius = rng.uniform(0.0, 0.1, m)
        gaps = np.maximum(np.abs(centres).max(axis=0) - 0.1 - radius, 0.0)
        gaps = np.round(gaps, 1) - 0.1  # lower bounds still, and many equal
        inflate = 0.3 if trial % 10 == 0 else 0.0  # some overlap: touching, FCL's to tell
        want = nearest_piece(core, inflate, np.argsort(gaps, kind="stable"), gaps, index,
                             centres, one, index + 1, radius, np.zeros((m, 8)))
        got = nearest_piece_by_gaps(core, inflate, gaps, index, centres, one, index + 1,
                                    radius, np.zeros((m, 8)))
        assert got == want
        seen.add(want[1] == TOUCH_FLAG)
    assert seen == {True, False}
