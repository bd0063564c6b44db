"""Tests of casplan.scene and casplan.collision: signed distances, shapes, the ACM, the hull
cache, collision worlds (discrete and swept) and scene files."""

from __future__ import annotations

import collections
import math
from pathlib import Path

import fcl
import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from casplan import Robot, data
from casplan.collision import (
    AllowedCollisionMatrix,
    CollisionWorld,
    clear_memory_cache,
    contact_normal,
    convex_geometry,
    convex_sets,
    link_shapes,
    pair_distance,
    signed_distance,
    swept_object,
)
from casplan.collision import shapes as shapes_module
from casplan.collision.shapes import box_shape, capsule_shape, cylinder_shape, sphere_shape
from casplan.errors import CasplanError, RobotModelError, SpecError
from casplan.scene import Obstacle, Scene
from casplan.spec.models import SceneSpec

PANDA = data.robot_dir("panda")
SCENES = data.data_path("scenes/trajopt")
PR2_START = [-1.832, -0.332, -1.011, -1.437, -1.1, -2.106, 3.074]
PR2_TARGET = [0.062, 1.287, 0.1, -1.554, -3.011, -0.268, 2.988]
ARM = [f"panda_joint{i}" for i in range(1, 8)]
READY = [0, -0.785, 0, -2.356, 0, 1.571, 0.785]


@pytest.fixture(autouse=True, scope="module")
def _hull_cache(tmp_path_factory: pytest.TempPathFactory):
    """Keep the hull cache of these tests out of the user's ~/.cache."""
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("CASPLAN_CACHE_DIR", str(tmp_path_factory.mktemp("hull_cache")))
        yield


def pose(R: np.ndarray | None = None, t: tuple | np.ndarray = (0.0, 0.0, 0.0)) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = np.eye(3) if R is None else R
    T[:3, 3] = t
    return T


def rot(seed: int) -> np.ndarray:
    return Rotation.random(random_state=seed).as_matrix()


@pytest.fixture(scope="module")
def panda() -> Robot:
    return Robot.load(PANDA / "panda.urdf")


@pytest.fixture(scope="module")
def pr2() -> Robot:
    return Robot.load("pr2")


@pytest.fixture(scope="module")
def panda_hull(panda: Robot):
    """The Panda link4 convex hull shape."""
    return link_shapes(panda)["panda_link4"][0].shape


@pytest.fixture(scope="module")
def shelf_world(panda: Robot) -> CollisionWorld:
    """Panda hulls vs a small shelf of boxes and a cylinder, close to the arm."""
    scene = Scene()
    for name, size, t in [
        ("back", (0.05, 0.8, 0.8), (0.55, 0, 0.4)),
        ("board", (0.4, 0.8, 0.02), (0.45, 0, 0.45)),
        ("floor", (1.2, 1.2, 0.02), (0.3, 0, -0.02)),
    ]:
        scene.add(Obstacle(name, "box", size=size, T_world=pose(t=t)))
    scene.add(
        Obstacle(
            "can", "cylinder", radius=0.04, length=0.2, T_world=pose(rot(3), (0.35, 0.25, 0.6))
        )
    )
    return CollisionWorld(panda, scene)


# ----------------------------------------------------------------------------- signed distance


def test_sphere_sphere_closed_form_including_coincident_centres() -> None:
    d, pa, pb = signed_distance(fcl.Sphere(0.1), pose(), fcl.Sphere(0.2), pose(t=(1.0, 0, 0)))
    assert d == pytest.approx(0.7)
    np.testing.assert_allclose(pa, [0.1, 0, 0])
    np.testing.assert_allclose(pb, [0.8, 0, 0])
    d, pa, pb = signed_distance(fcl.Sphere(0.1), pose(), fcl.Sphere(0.2), pose(t=(0.2, 0, 0)))
    assert d == pytest.approx(-0.1)
    np.testing.assert_allclose(contact_normal(d, pa, pb), [1, 0, 0], atol=1e-12)
    for offset in (0.0, 1e-3):  # libccd's EPA would hang here
        d, pa, pb = signed_distance(
            fcl.Sphere(0.1), pose(), fcl.Sphere(0.2), pose(t=(offset, 0, 0))
        )
        assert d == pytest.approx(offset - 0.3)
        assert np.linalg.norm(pb - pa) == pytest.approx(abs(d))


def test_box_sphere_witness_points_on_surfaces() -> None:
    d, pa, pb = signed_distance(
        fcl.Box(1, 1, 1), pose(rot(1)), fcl.Sphere(0.1), pose(t=rot(1) @ [1.0, 0, 0])
    )
    assert d == pytest.approx(0.4, abs=1e-6)  # libccd GJK tolerance when separated
    np.testing.assert_allclose(rot(1).T @ pa, [0.5, 0, 0], atol=1e-6)
    assert np.linalg.norm(pb - rot(1) @ [1.0, 0, 0]) == pytest.approx(0.1)


@pytest.mark.parametrize(("x", "expected"), [(1.5, 0.5), (0.8, -0.2), (1.0, 0.0)])
def test_box_box_separated_and_penetrating(x: float, expected: float) -> None:
    d, pa, pb = signed_distance(fcl.Box(1, 1, 1), pose(), fcl.Box(1, 1, 1), pose(t=(x, 0.1, 0)))
    assert d == pytest.approx(expected, abs=1e-6)
    if abs(expected) > 1e-6:
        np.testing.assert_allclose(contact_normal(d, pa, pb), [1, 0, 0], atol=1e-6)
        assert pa[0] == pytest.approx(0.5, abs=1e-6)
        assert pb[0] == pytest.approx(x - 0.5, abs=1e-6)


def test_capsule_in_box_minimum_translation() -> None:
    """Capsule along x, radius 0.1, centre 0.05 below the box's y = 0.5 face: depth 0.15 along y
    (libccd's MPR collide would report a wrong, larger depth)."""
    Ry = Rotation.from_euler("y", 90, degrees=True).as_matrix()
    d, pa, pb = signed_distance(
        fcl.Box(2, 1, 2), pose(), fcl.Capsule(0.1, 1.0), pose(Ry, (0, 0.45, 0))
    )
    assert d == pytest.approx(-0.15, abs=1e-6)
    np.testing.assert_allclose(
        contact_normal(d, pa, pb), [0, 1, 0], atol=1e-9
    )  # moving B along +n separates


def test_convex_box_matches_box_box() -> None:
    cube = trimesh.creation.box((1, 1, 1))
    convex = convex_geometry(cube.vertices, cube.faces)
    for x in (1.3, 0.9):
        T = pose(t=(x, 0.2, -0.1))
        d_conv = signed_distance(convex, pose(), fcl.Box(1, 1, 1), T)[0]
        d_box = signed_distance(fcl.Box(1, 1, 1), pose(), fcl.Box(1, 1, 1), T)[0]
        assert d_conv == pytest.approx(d_box, abs=1e-6)


def test_normal_matches_collide_normal_and_zero_distance_fallback() -> None:
    oa = fcl.CollisionObject(fcl.Box(1, 1, 1), fcl.Transform(rot(5), np.zeros(3)))
    ob = fcl.CollisionObject(
        fcl.Box(0.5, 0.5, 0.5), fcl.Transform(rot(6), np.array([0.6, 0.2, 0.1]))
    )
    d, pa, pb, _, _ = pair_distance(oa, ob)
    assert d < 0
    n = contact_normal(d, pa, pb)
    assert np.linalg.norm(n) == pytest.approx(1.0)
    assert n @ (ob.getTranslation() - oa.getTranslation()) > 0  # from a toward b
    np.testing.assert_allclose(
        contact_normal(0.0, pa, pa, lambda: np.array([0, 2.0, 0])), [0, 1, 0]
    )


@pytest.mark.parametrize("other", ["box", "cylinder", "convex", "capsule"])
def test_closed_forms_match_fcl(other: str) -> None:
    """Sphere vs box/cylinder/convex and capsule vs box: our dispatch equals plain FCL."""
    rng = np.random.default_rng(7)
    cube = trimesh.creation.box((0.3, 0.2, 0.4))
    make = {
        "box": lambda: fcl.Box(0.3, 0.2, 0.4),
        "cylinder": lambda: fcl.Cylinder(0.15, 0.4),
        "convex": lambda: convex_geometry(cube.vertices, cube.faces),
        "capsule": lambda: fcl.Box(0.3, 0.2, 0.4),
    }[other]
    first = (lambda: fcl.Capsule(0.05, 0.2)) if other == "capsule" else (lambda: fcl.Sphere(0.08))
    for trial in range(30):
        Ta, Tb = pose(rot(trial), rng.normal(size=3) * 0.2), pose(rot(trial + 50))
        oa = fcl.CollisionObject(first(), fcl.Transform(Ta[:3, :3], Ta[:3, 3]))
        ob = fcl.CollisionObject(make(), fcl.Transform(Tb[:3, :3], Tb[:3, 3]))
        d, pa, pb, _, _ = pair_distance(oa, ob)
        res = fcl.DistanceResult()
        reference = fcl.distance(oa, ob, fcl.DistanceRequest(True, True), res)
        assert d == pytest.approx(reference, abs=1e-5), trial
        if abs(d) > 1e-6:
            np.testing.assert_allclose(pb - pa, d * contact_normal(d, pa, pb), atol=1e-9)


# ----------------------------------------------------------------------------- finite differences


def _moved(T: np.ndarray, omega: np.ndarray, v: np.ndarray, eps: float) -> np.ndarray:
    """T moved by a rotation eps*omega about its own origin and a translation eps*v."""
    out = T.copy()
    out[:3, :3] = Rotation.from_rotvec(eps * omega).as_matrix() @ T[:3, :3]
    out[:3, 3] = T[:3, 3] + eps * v
    return out


def _pairs(panda_hull):
    hull = panda_hull.make
    return [
        ("box-box sep", lambda: fcl.Box(0.4, 0.3, 0.2), lambda: fcl.Box(0.3, 0.2, 0.5), 0.55),
        ("box-box pen", lambda: fcl.Box(0.4, 0.3, 0.2), lambda: fcl.Box(0.3, 0.2, 0.5), 0.2),
        ("hull-box sep", hull, lambda: fcl.Box(0.2, 0.2, 0.2), 0.35),
        ("hull-box pen", hull, lambda: fcl.Box(0.2, 0.2, 0.2), 0.1),
        ("sphere-box pen", lambda: fcl.Sphere(0.1), lambda: fcl.Box(0.3, 0.3, 0.3), 0.2),
        ("sphere-sphere sep", lambda: fcl.Sphere(0.1), lambda: fcl.Sphere(0.15), 0.4),
        ("sphere-sphere pen", lambda: fcl.Sphere(0.1), lambda: fcl.Sphere(0.15), 0.1),
        ("sphere-hull sep", lambda: fcl.Sphere(0.05), hull, 0.3),
        ("capsule-sphere pen", lambda: fcl.Capsule(0.05, 0.3), lambda: fcl.Sphere(0.1), 0.1),
        ("capsule-box sep", lambda: fcl.Capsule(0.05, 0.3), lambda: fcl.Box(0.2, 0.2, 0.2), 0.45),
        ("capsule-box pen", lambda: fcl.Capsule(0.05, 0.3), lambda: fcl.Box(0.2, 0.2, 0.2), 0.1),
        ("sphere-cylinder pen", lambda: fcl.Sphere(0.1), lambda: fcl.Cylinder(0.1, 0.4), 0.1),
        ("sphere-cylinder sep", lambda: fcl.Sphere(0.1), lambda: fcl.Cylinder(0.1, 0.4), 0.5),
    ]


def test_witness_point_gradient_matches_finite_differences(panda_hull) -> None:
    """d(Δ) ≈ d + nᵀ(δp_b − δp_a): move B (translation + rotation) and A, compare to FD."""
    rng = np.random.default_rng(0)
    eps = 1e-5
    for name, make_a, make_b, offset in _pairs(panda_hull):
        for trial in range(3):
            ga, gb = make_a(), make_b()
            Ta = pose(rot(trial), rng.normal(size=3) * 0.01)
            Tb = pose(
                rot(trial + 7),
                Ta[:3, 3] + offset * Rotation.random(random_state=trial + 20).apply([1.0, 0, 0]),
            )
            d, pa, pb = signed_distance(ga, Ta, gb, Tb)
            assert (d < 0) == ("pen" in name), (name, d)
            n = contact_normal(d, pa, pb)
            omega, v = rng.normal(size=3), rng.normal(size=3)
            for which, sign in (("b", 1.0), ("a", -1.0)):
                T0 = Tb if which == "b" else Ta
                p = pb if which == "b" else pa
                predicted = sign * n @ (v + np.cross(omega, p - T0[:3, 3]))
                args = [ga, Ta, gb, Tb]
                idx = 3 if which == "b" else 1
                args[idx] = _moved(T0, omega, v, eps)
                d_plus = signed_distance(*args)[0]
                args[idx] = _moved(T0, omega, v, -eps)
                d_minus = signed_distance(*args)[0]
                fd = (d_plus - d_minus) / (2 * eps)
                assert fd == pytest.approx(predicted, abs=2e-3), (name, trial, which)


# ----------------------------------------------------------------------------- swept hulls


def test_point_cloud_convex_equals_trimesh_hull(panda_hull) -> None:
    """The point-cloud Convex (one dummy face) gives the distance of the real convex hull."""
    rng = np.random.default_rng(1)
    V = panda_hull.vertices
    for trial in range(40):
        T0, T1 = (
            pose(rot(trial), rng.normal(size=3) * 0.05),
            pose(rot(trial + 100), rng.normal(size=3) * 0.1),
        )
        W = np.vstack([V @ T0[:3, :3].T + T0[:3, 3], V @ T1[:3, :3].T + T1[:3, 3]])
        hull = trimesh.convex.convex_hull(W)
        box_T = pose(rot(trial + 200), rng.normal(size=3) * 0.25)
        box = fcl.CollisionObject(
            fcl.Box(0.2, 0.3, 0.1), fcl.Transform(box_T[:3, :3], box_T[:3, 3])
        )
        cloud = fcl.CollisionObject(convex_geometry(W, None))
        real = fcl.CollisionObject(convex_geometry(hull.vertices, hull.faces))
        d_cloud = pair_distance(cloud, box)[0]
        d_real = pair_distance(real, box)[0]
        assert d_cloud == pytest.approx(d_real, abs=1e-6), trial


def test_swept_sphere_is_the_capsule_between_centres() -> None:
    obj, rest = swept_object(np.array([[0.0, 0, 0]]), np.array([[1.0, 0, 0]]), 0.1)
    assert rest == 0.0
    box = fcl.CollisionObject(fcl.Box(0.2, 0.2, 0.2), fcl.Transform(np.array([0.5, 0.5, 0])))
    assert pair_distance(obj, box)[0] == pytest.approx(0.3, abs=1e-6)
    ball = fcl.CollisionObject(fcl.Sphere(0.1), fcl.Transform(np.array([0.5, 0.1, 0])))
    assert pair_distance(obj, ball)[0] == pytest.approx(-0.1)


def _brute_swept(world: CollisionWorld, P0: dict, P1: dict, margin: float) -> dict:
    """Swept distance of every (link, shape, obstacle) pair, no prefilter."""
    out = {}
    for link in P0:
        for s in world.shapes[link]:
            V0 = s.vertices @ P0[link][:3, :3].T + P0[link][:3, 3]
            V1 = s.vertices @ P1[link][:3, :3].T + P1[link][:3, 3]
            obj, rest = swept_object(V0, V1, s.inflate)
            for o in world.obstacle_entries:
                d = pair_distance(obj, o.obj)[0] - rest
                if d < margin:
                    out[(link, s.index, o.obstacle.name)] = d
    return out


def test_prefilter_never_skips_a_close_swept_pair(
    panda: Robot, shelf_world: CollisionWorld
) -> None:
    rng = np.random.default_rng(2)
    kin = panda.kinematics(ARM)
    lower, upper = panda.dof_limits(ARM)
    links = [k for k in shelf_world.links if k != "panda_link0"]
    margin = 0.05
    for _ in range(12):
        q0 = rng.uniform(lower, upper)
        q1 = q0 + rng.normal(size=7) * 0.15
        P0 = {k: kin.link_transform_numeric(k, q0) for k in links}
        P1 = {k: kin.link_transform_numeric(k, q1) for k in links}
        got = {(c.link, c.shape, c.obstacle): c for c in shelf_world.swept_contacts(P0, P1, margin)}
        want = _brute_swept(shelf_world, P0, P1, margin)
        assert set(got) == set(want)
        for key, d in want.items():
            c = got[key]
            assert c.distance == pytest.approx(d, abs=1e-6)
            assert c.distance <= min(c.distance0, c.distance1) + 1e-6
            delta = np.max(
                np.linalg.norm(
                    shelf_world.shapes[key[0]][key[1]].vertices
                    @ (P1[key[0]][:3, :3] - P0[key[0]][:3, :3]).T
                    + (P1[key[0]][:3, 3] - P0[key[0]][:3, 3]),
                    axis=1,
                )
            )
            assert max(c.distance0, c.distance1) - delta <= c.distance + 1e-6  # the bound holds


CUBE_URDF = """<robot name="cube"><link name="root"/>
<link name="cube"><collision><geometry><box size="0.1 0.1 0.1"/></geometry></collision></link>
<joint name="slide" type="prismatic"><parent link="root"/><child link="cube"/>
<axis xyz="1 0 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>"""


def test_swept_alpha_and_support_points(tmp_path: Path) -> None:
    """A 0.1 m cube moving toward (α = 1), away from (α = 0) and along (0 < α < 1) a wall."""
    (tmp_path / "cube.urdf").write_text(CUBE_URDF)
    robot = Robot.load(tmp_path / "cube.urdf")
    scene = Scene([Obstacle("wall", "box", size=(0.1, 2, 2), T_world=pose(t=(1.0, 0, 0)))])
    world = CollisionWorld(robot, scene)
    near, far, side = pose(t=(0.8, 0, 0)), pose(t=(0.5, 0, 0)), pose(t=(0.8, 0.3, 0))
    for T0, T1, alpha in [(far, near, 1.0), (near, far, 0.0)]:
        (c,) = world.swept_contacts({"cube": T0}, {"cube": T1}, 0.2)
        assert c.distance == pytest.approx(0.1, abs=1e-6)
        assert c.alpha == alpha
        np.testing.assert_allclose(c.normal, [1, 0, 0], atol=1e-6)
        # the supporting pose's point is on its face toward the wall (its witness point)
        supported = c.p1_local if alpha == 1.0 else c.p0_local
        assert supported[0] == pytest.approx(0.05, abs=1e-9)
        assert np.abs(supported[1:]).max() <= 0.05 + 1e-9
        other = c.p0_local if alpha == 1.0 else c.p1_local
        np.testing.assert_allclose(other, [0.05, 0, 0], atol=1e-9)  # the face's centre
        assert sorted([c.distance0, c.distance1]) == pytest.approx([0.1, 0.4], abs=1e-6)
    (c,) = world.swept_contacts({"cube": near}, {"cube": side}, 0.2)
    assert 0.0 < c.alpha < 1.0
    np.testing.assert_allclose(c.p0_local, [0.05, 0, 0], atol=1e-9)
    np.testing.assert_allclose(c.p1_local, [0.05, 0, 0], atol=1e-9)
    assert c.point_link[0] == pytest.approx(0.85, abs=1e-6)


def _qp_distance(points: np.ndarray, T: np.ndarray, size) -> float:
    """Ground truth: the distance of conv(points) (N, 3) to a box (pose T, full sizes), by a QP."""
    import clarabel
    from scipy import sparse

    R, c, h = T[:3, :3], T[:3, 3], np.asarray(size, dtype=float) / 2.0
    n = len(points)
    M = np.hstack([points.T, -R])  # x - y = M z - c, z = (convex weights, box-frame point)
    P = sparse.csc_matrix(np.triu(2.0 * M.T @ M))
    rows = [
        np.hstack([np.ones((1, n)), np.zeros((1, 3))]),  # weights sum to 1
        np.hstack([-np.eye(n), np.zeros((n, 3))]),  # weights >= 0
        np.hstack([np.zeros((3, n)), np.eye(3)]),  # |y| <= h
        np.hstack([np.zeros((3, n)), -np.eye(3)]),
    ]
    b = np.concatenate([[1.0], np.zeros(n), h, h])
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = 1e-12
    cones = [clarabel.ZeroConeT(1), clarabel.NonnegativeConeT(n + 6)]
    solver = clarabel.DefaultSolver(
        P, -2.0 * M.T @ c, sparse.csc_matrix(np.vstack(rows)), b, cones, settings
    )
    z = np.array(solver.solve().x)
    return float(np.linalg.norm(M @ z - c))


@pytest.mark.parametrize("compiled", [True, False])
@pytest.mark.parametrize("kind", ["box", "cylinder"])
def test_swept_distances_are_certified_exact(panda: Robot, kind: str, compiled: bool) -> None:
    """Swept distances answered by the compiled pass (GJK, EPA), or through FCL — a pose's
    discrete result or a reduced cloud — are exact.

    For every contact: between the plane bound along the reported normal (a lower bound on the
    true distance) and the smallest of FCL's own answers (the whole cloud's and the two poses',
    upper bounds); nearly always within 1e-6 of that plane bound (certified exact), and then,
    for separated boxes, within 1e-6 of a QP's ground truth.
    """
    rng = np.random.default_rng(11)
    kin = panda.kinematics(ARM)
    lower, upper = panda.dof_limits(ARM)
    links = [f"panda_link{i}" for i in range(3, 8)] + ["panda_hand", "panda_leftfinger"]
    size = (0.3, 0.04, 0.25)
    if kind == "box":
        start = Obstacle("o", "box", size=size, T_world=pose(t=(9.0, 0, 0)))
    else:
        start = Obstacle("o", "cylinder", radius=0.04, length=0.25, T_world=pose(t=(9.0, 0, 0)))
    scene = Scene([start])
    world = CollisionWorld(panda, scene)
    world.swept.compiled = compiled
    before = dict(world.swept.stats)
    checked = certified = truths = separated = 0
    for trial in range(40):
        q0 = rng.uniform(lower, upper)
        q1 = q0 + rng.normal(size=7) * rng.choice([0.02, 0.1, 0.25])
        P0 = {k: kin.link_transform_numeric(k, q0) for k in links}
        P1 = {k: kin.link_transform_numeric(k, q1) for k in links}
        link = links[trial % len(links)]
        T_obs = pose(rot(trial + 300), P0[link][:3, 3] + rng.normal(size=3) * 0.06)
        scene.set_pose("o", T_obs)  # the world follows (and drops its cached results)
        piece = world.obstacle_entries[0]
        for c in world.swept_contacts(P0, P1, 0.05, links):
            V = world.shapes[c.link][c.shape].vertices
            A = np.vstack([V @ P[c.link][:3, :3].T + P[c.link][:3, 3] for P in (P0, P1)])
            whole = pair_distance(swept_object(A[: len(V)], A[len(V) :], 0.0)[0], piece.obj)[0]
            n = c.normal
            plane = -piece.shape.support(T_obs, -n) - float((A @ n).max())  # <= the truth
            assert np.linalg.norm(n) == pytest.approx(1.0)
            fcl_bound = min(whole, c.distance0, c.distance1)  # FCL's answers (upper bounds)
            assert plane - 1e-9 <= c.distance <= fcl_bound + 1e-6, trial  # (EPA: to ~1e-7)
            separated += c.distance > 1e-6
            if c.distance <= plane + 1e-6:  # certified: exact to 1e-6
                certified += 1
                if kind == "box" and c.distance > 1e-3 and truths < 12:
                    truth = _qp_distance(A, T_obs, size)
                    assert c.distance == pytest.approx(truth, abs=1e-6), (trial, truth)
                    truths += 1
            checked += 1
    assert checked > 20 and certified > (0.9 if kind == "box" else 0.5) * checked
    assert truths > 5 or kind != "box"
    used = {k: world.swept.stats[k] - before[k] for k in before}
    if compiled:  # the compiled pass's pairs (GJK apart, EPA overlapping) are exact: all of
        # them for a box; a cylinder (smooth) can outlast EPA's steps, and FCL answers then
        assert certified == checked and separated > 20
        assert used["compiled"] == checked if kind == "box" else used["compiled"] > 0.95 * checked
    else:
        assert used["discrete"] > 0 and used["reduced"] > 0  # both shortcuts were exercised
        assert used["compiled"] == 0


@pytest.mark.parametrize("model", ["panda.urdf", "panda_spherized.urdf"])
def test_the_compiled_swept_pass_is_exact_and_never_above_fcl(tmp_path: Path, model: str
                                                              ) -> None:
    """Against every obstacle kind (box, sphere, capsule, cylinder, a mesh's hull), for hulls and
    spheres (inflated cores), apart or overlapping: the compiled pass finds the pairs FCL
    finds, its distance is the plane bound along its normal (exact) and never above FCL's, its
    witness points are a distance apart along the normal, and its pose distances hold the
    swept one."""
    robot = Robot.load(PANDA / model)
    mesh = trimesh.creation.icosphere(subdivisions=1, radius=0.06)
    mesh.export(tmp_path / "ball.stl")
    scene = Scene([
        Obstacle("box", "box", size=(0.3, 0.05, 0.25), T_world=pose(rot(1), (0.45, 0.1, 0.5))),
        Obstacle("ball", "sphere", radius=0.05, T_world=pose(t=(0.3, -0.3, 0.6))),
        Obstacle("pill", "capsule", radius=0.03, length=0.3,
                 T_world=pose(rot(2), (0.2, 0.35, 0.4))),
        Obstacle("can", "cylinder", radius=0.04, length=0.2,
                 T_world=pose(rot(3), (0.5, -0.1, 0.3))),
        Obstacle("hull", "mesh", file=str(tmp_path / "ball.stl"),
                 T_world=pose(t=(0.1, 0.4, 0.8))),
    ])
    compiled, reference = CollisionWorld(robot, scene), CollisionWorld(robot, scene)
    reference.swept.compiled = False
    kin = robot.kinematics(ARM)
    lower, upper = robot.dof_limits(ARM)
    links = [k for k in compiled.links if k != "panda_link0"]
    rng = np.random.default_rng(5)
    margin, matched, overlapping = 0.1, collections.Counter(), 0
    for _ in range(40):
        q0 = rng.uniform(lower, upper)
        q1 = q0 + rng.normal(size=7) * rng.choice([0.05, 0.2])
        P0 = {k: kin.link_transform_numeric(k, q0) for k in links}
        P1 = {k: kin.link_transform_numeric(k, q1) for k in links}
        got = {(c.link, c.shape, c.obstacle): c for c in compiled.swept_contacts(P0, P1, margin)}
        want = {(c.link, c.shape, c.obstacle): c for c in reference.swept_contacts(P0, P1, margin)}
        assert {k for k, c in want.items() if c.distance < margin - 1e-5} <= set(got)
        for key, c in got.items():
            f = want.get(key)
            assert f is not None or c.distance > margin - 1e-5
            if abs(c.distance) <= 1e-6:  # touching: FCL's answer in both
                continue
            entry = next(e for e in compiled.obstacle_entries if e.obstacle.name == key[2])
            shape = compiled.shapes[key[0]][key[1]]
            A = np.vstack([shape.vertices @ P[key[0]][:3, :3].T + P[key[0]][:3, 3]
                           for P in (P0, P1)])
            n = c.normal
            plane = (-entry.shape.support(entry.obstacle.T_world, -n) - float((A @ n).max())
                     - shape.inflate)
            assert np.linalg.norm(n) == pytest.approx(1.0)
            assert c.distance == pytest.approx(plane, abs=1e-7)  # exact
            np.testing.assert_allclose(c.point_obstacle - c.point_link, c.distance * n,
                                       atol=1e-7)
            assert c.distance - 1e-9 <= min(c.distance0, c.distance1)
            assert 0.0 <= c.alpha <= 1.0
            if f is not None:
                assert c.distance <= f.distance + 1e-6
                assert c.distance0 <= f.distance0 + 1e-6 and c.distance1 <= f.distance1 + 1e-6
                matched[entry.shape.kind] += 1
                overlapping += c.distance < 0.0
    assert set(matched) == {"box", "sphere", "capsule", "cylinder", "convex"}, matched
    assert overlapping > 0  # (test_swept_distances_are_certified_exact has ~100 more)


def _folding_motions(kin, links: list[str], rng: np.random.Generator, n: int):
    """``n`` small motions (link poses at both ends) of the arm with its elbow and wrist
    folded: the hand near the arm."""
    for _ in range(n):
        q0 = np.array(READY) + rng.normal(size=7) * 0.8
        q0[3], q0[5] = -3.0, 3.4
        q1 = q0 + rng.normal(size=7) * 0.1
        yield tuple({k: kin.link_transform_numeric(k, q) for k in links} for q in (q0, q1))


@pytest.mark.parametrize("model", ["panda.urdf", "panda_spherized.urdf"])
def test_the_compiled_self_pass_is_exact_and_never_above_fcl(model: str) -> None:
    """Swept self pairs of a folding arm (hulls, and spheres), apart or overlapping: the
    compiled pass finds the pairs FCL finds, its distance is the plane bound along its normal
    in b's frame (exact) and never above FCL's, and its pose distances (asked for) hold the
    swept one."""
    robot = Robot.load(PANDA / model)
    compiled, reference = CollisionWorld(robot, Scene()), CollisionWorld(robot, Scene())
    reference.self_sweeps.compiled = False
    kin = robot.kinematics(ARM)
    links = [k for k in compiled.links if k != "panda_link0"]
    shapes = {(e.shape.link, e.shape.index): e.shape for e in compiled.entries}
    margin, matched, overlapping = 0.05, 0, 0
    for P0, P1 in _folding_motions(kin, links, np.random.default_rng(8), 30):
        got, want = ({(c.link, c.shape, c.other, c.other_shape): c for c in
                      w.swept_self_contacts(P0, P1, margin, links, (True, True))}
                     for w in (compiled, reference))
        assert {k for k, c in want.items() if c.distance < margin - 1e-5} <= set(got)
        for key, c in got.items():
            f = want.get(key)
            assert f is not None or c.distance > margin - 1e-5
            if abs(c.distance) <= 1e-6:  # touching cores: FCL's answer in both
                continue
            a, b = shapes[key[:2]], shapes[key[2:]]
            at = [{k: P.get(k, compiled.link_poses[k]) for k in (key[0], key[2])}
                  for P in (P0, P1)]  # panda_link0 does not move
            rel = [np.linalg.solve(T[key[2]], T[key[0]]) for T in at]
            A = np.vstack([a.vertices @ T[:3, :3].T + T[:3, 3] for T in rel])
            n = c.normal
            plane = (float((b.vertices @ n).min()) - float((A @ n).max()) - a.inflate
                     - b.inflate)
            assert c.distance == pytest.approx(plane, abs=1e-7)  # exact
            assert c.distance - 1e-9 <= min(c.distance0, c.distance1)
            np.testing.assert_allclose(rel[0][:3, :3] @ c.p0_a + rel[0][:3, 3], c.p0_b,
                                       atol=1e-9)
            assert 0.0 <= c.alpha <= 1.0
            if f is not None:
                assert c.distance <= f.distance + 1e-6
                assert c.distance0 <= f.distance0 + 1e-6 and c.distance1 <= f.distance1 + 1e-6
                matched += 1
                overlapping += c.distance < 0.0
    assert compiled.self_sweeps.stats["compiled"] > 0 and matched > 10, matched
    assert overlapping > 5, overlapping


@pytest.mark.parametrize("model", ["panda.urdf", "panda_spherized.urdf"])
def test_the_certificates_exact_distances_are_lower_bounds(model: str) -> None:
    """The certificate's exact distance of a link shape (a hull, a sphere) to the obstacles
    (and of two cores) is a lower bound of the truth (a QP's), within 2e-9 of it, with the
    nearest piece; FCL's own answer is not a lower bound (libccd's GJK can stop long)."""
    from casplan.certify.clearance import PairTable
    from casplan.collision.core_distance import core_gap

    sizes = [(0.3, 0.05, 0.25), (0.05, 0.6, 0.4), (0.2, 0.2, 0.02)]
    scene = Scene([Obstacle(f"box{k}", "box", size=size, T_world=pose(rot(k + 20), t))
                   for k, (size, t) in enumerate(zip(sizes, [(0.5, 0.1, 0.5), (0.1, 0.5, 0.4),
                                                            (0.3, -0.3, 0.2)], strict=True))])
    panda = Robot.load(PANDA / model)
    world = CollisionWorld(panda, scene)
    links = [k for k in world.links if k != "panda_link0"]
    table = PairTable(world, links)
    kin = panda.kinematics(ARM)
    lower, upper = panda.dof_limits(ARM)
    rng = np.random.default_rng(4)
    static, boxes = table.static_poses(), [o.T_world for o in scene]
    checked = fcl_long = 0
    for _ in range(25):
        q = rng.uniform(lower, upper)
        T = np.array([kin.link_transform_numeric(k, q) for k in links])
        pairs = np.arange(table.n_obstacle_pairs)
        d, piece = table.exact(T, static, pairs)
        for k in pairs.tolist():
            entry = table.moving[table.obstacle_rows[k]]
            shape = world.entries[entry].shape
            Tl = T[links.index(shape.link)]
            V = shape.vertices @ Tl[:3, :3].T + Tl[:3, 3]
            truths = [_qp_distance(V, Tb, size) - shape.inflate
                      for Tb, size in zip(boxes, sizes, strict=True)]
            truth = min(truths)
            if truth < 1e-4:  # touching or penetrating: FCL's depth
                continue
            assert truth - 2e-9 <= d[k] <= truth, (k, d[k], truth)
            assert truths[piece[k]] == truth
            box = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
            Tb = boxes[piece[k]]
            corners = (box * np.asarray(sizes[piece[k]]) / 2.0) @ Tb[:3, :3].T + Tb[:3, 3]
            gap = core_gap(np.ascontiguousarray(V.T), shape.inflate,
                           np.ascontiguousarray(corners.T), 0.0)
            assert truth - 2e-9 <= gap <= truth
            obj = fcl.CollisionObject(shape.make_geometry(), fcl.Transform(
                Tl[:3, :3] @ shape.T_link_shape[:3, :3], Tl[:3, :3] @ shape.T_link_shape[:3, 3]
                + Tl[:3, 3]))
            fcl_long += pair_distance(obj, world.obstacle_entries[piece[k]].obj)[0] > truth + 1e-6
            checked += 1
    assert checked > 50, checked
    print(f"FCL above the truth by more than 1e-6 m: {fcl_long} of {checked}")


def test_swept_results_follow_moving_obstacles(panda: Robot) -> None:
    """Consecutive segments reuse the shared pose's results, but never after the scene moves."""
    scene = Scene([Obstacle("wall", "box", size=(0.05, 1, 1), T_world=pose(t=(0.45, 0, 0.5)))])
    world = CollisionWorld(panda, scene)
    kin = panda.kinematics(ARM)
    qs = [np.array(READY) + np.array([0.25 * k, 0.1 * k, 0, 0, 0, 0, 0]) for k in range(3)]
    P = [{k: kin.link_transform_numeric(k, q) for k in world.links} for q in qs]

    def swept(w: CollisionWorld, a: dict, b: dict) -> dict:
        return {(c.link, c.obstacle): c.distance for c in w.swept_contacts(a, b, 0.3)}

    first, second = swept(world, P[0], P[1]), swept(world, P[1], P[2])  # P[1] shared
    scene.set_pose("wall", pose(t=(0.4, 0.05, 0.5)))
    moved = swept(world, P[1], P[2])  # same poses as the last call, moved wall
    fresh = CollisionWorld(panda, scene)
    assert moved == pytest.approx(swept(fresh, P[1], P[2]), abs=1e-12)
    assert moved != second and first and second
    scene.set_pose("wall", pose(t=(0.45, 0, 0.5)))
    assert swept(world, P[1], P[2]) == pytest.approx(second, abs=1e-12)


def test_obstacle_frames_bound_every_piece(panda: Robot) -> None:
    """The projection intervals of ``frames()`` are each box's exact extent along the axis,
    also when nearly parallel axes share a row."""
    yaw = Rotation.from_euler("z", 30, degrees=True).as_matrix()
    almost = Rotation.from_euler("z", 30 + 1e-7, degrees=True).as_matrix()
    scene = Scene(
        [
            Obstacle("a", "box", size=(0.2, 0.3, 0.4), T_world=pose(yaw, (0.5, 0, 0))),
            Obstacle("b", "box", size=(0.1, 0.1, 0.6), T_world=pose(almost, (0, 0.5, 0.2))),
            Obstacle("c", "cylinder", radius=0.1, length=0.3, T_world=pose(rot(4), (0, 0, 1))),
        ]
    )
    world = CollisionWorld(panda, scene)
    axes, index, lo, hi = world.obstacles.frames()
    assert len(axes) == 3 + 2 + 3  # the world axes, the shared yaw's x and y, the cylinder's
    np.testing.assert_allclose(axes @ axes.T * np.eye(len(axes)), np.eye(len(axes)), atol=1e-12)
    for j, entry in enumerate(world.obstacle_entries):
        centre, half = entry.shape.local_box()
        T = entry.obstacle.T_world
        corners = (box_shape(2 * half).vertices + centre) @ T[:3, :3].T + T[:3, 3]
        for k in range(3):
            proj = corners @ axes[index[3 * j + k]]
            assert lo[3 * j + k] == pytest.approx(proj.min(), abs=1e-12)
            assert hi[3 * j + k] == pytest.approx(proj.max(), abs=1e-12)


@pytest.mark.parametrize("kind", ["box", "sphere", "capsule", "cylinder", "convex"])
def test_shape_support_is_exact(kind: str, panda_hull) -> None:
    shape = {
        "box": box_shape((0.3, 0.2, 0.1)),
        "sphere": sphere_shape(0.1),
        "capsule": capsule_shape(0.05, 0.3),
        "cylinder": cylinder_shape(0.1, 0.3),
        "convex": panda_hull,
    }[kind]
    geom = fcl.CollisionObject(shape.make(), fcl.Transform())
    rng = np.random.default_rng(8)
    for trial in range(10):
        T = pose(rot(trial), rng.normal(size=3))
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        h = shape.support(T, u)
        # a far plane perpendicular to u: its distance to the shape is (plane offset - support)
        plane = fcl.CollisionObject(fcl.Box(50, 50, 1.0), fcl.Transform())
        R = np.column_stack([np.cross(u, [0.6, 0.8, 0]), np.zeros(3), u])
        R[:, 0] /= np.linalg.norm(R[:, 0])
        R[:, 1] = np.cross(u, R[:, 0])
        offset = float(u @ T[:3, 3]) + 2.0
        plane.setTransform(
            fcl.Transform(R, u * (offset + 0.5) + (np.eye(3) - np.outer(u, u)) @ T[:3, 3])
        )
        geom.setTransform(fcl.Transform(T[:3, :3], T[:3, 3]))
        d = pair_distance(geom, plane)[0]
        assert offset - h == pytest.approx(d, abs=2e-6), (kind, trial)


def test_set_link_poses_skips_unchanged_poses(panda: Robot, shelf_world: CollisionWorld) -> None:
    rng = np.random.default_rng(12)
    lower, upper = panda.dof_limits(ARM)
    world = CollisionWorld(panda, shelf_world.scene)
    for _ in range(4):
        poses = world.poses_at(rng.uniform(lower, upper), ARM)
        world.set_link_poses(poses)
        first = sorted((c.link_a, c.name_b, c.distance) for c in world.contacts(0.1))
        bounds = world.link_bounds()
        world.set_link_poses({k: T.copy() for k, T in poses.items()})  # equal values
        assert world.link_bounds() is bounds  # nothing was invalidated
        assert sorted((c.link_a, c.name_b, c.distance) for c in world.contacts(0.1)) == first
        for k, T in poses.items():
            np.testing.assert_array_equal(world.link_poses[k], T)
    moved = dict(poses)
    moved["panda_hand"] = pose(t=(5.0, 0, 0)) @ poses["panda_hand"]
    world.set_link_poses(moved)
    assert all(c.link_a != "panda_hand" for c in world.contacts(0.1, self_collision=False))
    with pytest.raises(CasplanError, match="4x4"):
        world.set_link_poses({"panda_hand": np.eye(3)})


# ----------------------------------------------------------------------------- ACM


def test_acm_adjacency_srdf_and_overrides(panda: Robot) -> None:
    acm = AllowedCollisionMatrix(panda)
    assert acm.is_allowed("panda_link1", "panda_link2")
    assert acm.is_allowed("panda_link7", "panda_hand")  # via the fixed link8
    assert acm.is_allowed("panda_link7", "panda_leftfinger")  # neighbour of the rigid hand
    assert not acm.is_allowed("panda_link1", "panda_link5")
    srdf_only = [
        tuple(p)
        for p in panda.disabled_collision_pairs
        if not AllowedCollisionMatrix(panda, use_srdf=False).is_allowed(*p)
    ]
    assert srdf_only and all(acm.is_allowed(*p) for p in srdf_only)
    assert not acm.is_allowed("panda_link5", "panda_link7")
    acm.allow("panda_link5", "panda_link7")
    assert acm.is_allowed("panda_link7", "panda_link5")
    acm.disallow("panda_link1", "panda_link2")
    assert not acm.is_allowed("panda_link1", "panda_link2")
    with pytest.raises(RobotModelError, match=r"unknown link 'panda_lnk3'.*panda_link3"):
        acm.is_allowed("panda_lnk3", "panda_link1")


def test_world_skips_allowed_pairs(panda: Robot) -> None:
    world = CollisionWorld(panda)
    world.set_link_poses(world.poses_at(READY, ARM))
    found = world.contacts(0.5, obstacles=False)
    assert found and all(not world.acm.is_allowed(c.link_a, c.name_b) for c in found)
    assert not any({c.link_a, c.name_b} == {"panda_link6", "panda_link7"} for c in found)


# ----------------------------------------------------------------------------- hull cache


def test_cache_file_round_trips_sets_of_different_sizes(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    sets = [(rng.normal(size=(n, 3)), rng.integers(0, n, size=(m, 3)))
            for n, m in ((4, 4), (9, 14), (30, 56))]
    file = tmp_path / "sets.npz"
    shapes_module._write_cache(file, sets)
    back = shapes_module._read_cache(file)
    assert back is not None and len(back) == len(sets)
    for (V, F), (V2, F2) in zip(sets, back, strict=True):
        np.testing.assert_array_equal(V, V2)
        np.testing.assert_array_equal(F, F2)
        assert V2.dtype == np.float64 and F2.dtype == np.int64
    file.write_bytes(b"not a zip")
    assert shapes_module._read_cache(file) is None


def test_hull_cache_second_load_does_not_recompute(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setenv("CASPLAN_CACHE_DIR", str(tmp_path))
    mesh = PANDA / "meshes" / "collision" / "link3.obj"
    clear_memory_cache()
    before = dict(shapes_module.CACHE_STATS)
    first = convex_sets(mesh, scale=[1.0, 1.0, 1.0])
    assert shapes_module.CACHE_STATS["computed"] == before["computed"] + 1
    assert len(list(tmp_path.glob("*.npz"))) == 1
    clear_memory_cache()

    def boom(*args, **kwargs):
        raise AssertionError("hull recomputed")

    monkeypatch.setattr(shapes_module, "compute_convex_sets", boom)
    second = convex_sets(mesh, scale=1.0)
    assert shapes_module.CACHE_STATS["disk_hits"] == before["disk_hits"] + 1
    np.testing.assert_array_equal(first[0][0], second[0][0])
    np.testing.assert_array_equal(first[0][1], second[0][1])
    with pytest.raises(AssertionError, match="recomputed"):
        convex_sets(mesh, scale=2.0)  # another key
    clear_memory_cache()


# ----------------------------------------------------------------------------- robots


def _pr2_distances(pr2: Robot, world: CollisionWorld, torso: float, q: list[float]):
    pr2.set_joint_values({"torso_lift_joint": torso})
    pr2.set_joint_values(q, "rightarm")
    kin = pr2.kinematics(pr2.joint_names)
    q_all = pr2.joint_values(pr2.joint_names)
    world.set_link_poses({k: kin.link_transform_numeric(k, q_all) for k in world.links})
    found = world.contacts(0.3)
    world_min = min((c for c in found if not c.is_self), key=lambda c: c.distance)
    self_min = min((c for c in found if c.is_self), key=lambda c: c.distance)
    return world_min, self_min


def test_pr2_table_start_and_target(pr2: Robot) -> None:
    """Torso 0.3: start and target clear (target 9 mm from the table); torso 0: the target puts
    r_elbow_flex_link about 9 cm inside base_link's hull."""
    saved = pr2.joint_values(pr2.dof_names)
    try:
        world = CollisionWorld(pr2, Scene.load(SCENES / "table.yaml"))
        w, s = _pr2_distances(pr2, world, 0.3, PR2_START)
        assert min(w.distance, s.distance) > 0.1
        w, s = _pr2_distances(pr2, world, 0.3, PR2_TARGET)
        assert (w.link_a, w.name_b) == ("r_elbow_flex_link", "table")
        assert w.distance == pytest.approx(0.009, abs=0.003)
        assert s.distance > 0
        _, s = _pr2_distances(pr2, world, 0.0, PR2_TARGET)
        assert {s.link_a, s.name_b} == {"base_link", "r_elbow_flex_link"}
        assert s.distance == pytest.approx(-0.09, abs=0.01)
    finally:
        pr2.set_joint_values(saved, pr2.dof_names)


def test_spherized_panda_gives_spheres(panda: Robot) -> None:
    spheres = Robot.load(PANDA / "panda_spherized.urdf")
    shapes = link_shapes(spheres)
    assert sum(len(v) for v in shapes.values()) == 59
    assert {s.kind for v in shapes.values() for s in v} == {"sphere"}
    via_urdf = link_shapes(panda, urdf=PANDA / "panda_spherized.urdf")
    assert sum(len(v) for v in via_urdf.values()) == 59
    scene = Scene([Obstacle("ball", "sphere", radius=0.05, T_world=pose(t=(0.0, 0, 0.05)))])
    world = CollisionWorld(spheres, scene)  # concentric with link0's first sphere: closed form
    world.set_link_poses(world.poses_at(np.zeros(7), ARM))
    assert world.first_collision(self_collision=False) is not None
    assert all(np.isfinite(c.distance) for c in world.contacts(0.05))


def test_pieces_for_a_watertight_link(pr2: Robot) -> None:
    hull = link_shapes(pr2)["laser_tilt_mount_link"]
    pieces = link_shapes(pr2, per_link={"laser_tilt_mount_link": "pieces"})
    parts = pieces["laser_tilt_mount_link"]
    assert len(hull) == 1 and len(parts) > 1
    assert [p.index for p in parts] == list(range(len(parts)))
    assert {p.kind for p in parts} == {"convex"} and len(pieces["base_link"]) == 1
    lo, hi = hull[0].vertices.min(axis=0), hull[0].vertices.max(axis=0)
    for part in parts:  # V-HACD pieces stay (nearly) within the mesh's hull
        assert np.all(part.vertices >= lo - 0.01) and np.all(part.vertices <= hi + 0.01)


def test_link_shapes_errors(panda: Robot) -> None:
    with pytest.raises(RobotModelError, match="unknown collision mode"):
        link_shapes(panda, mode="hulls")
    with pytest.raises(RobotModelError, match="per_link: unknown link 'panda_link9'"):
        link_shapes(panda, per_link={"panda_link9": "hull"})
    with pytest.raises(RobotModelError, match=r"panda_link0.*not watertight"):
        link_shapes(panda, mode="pieces")


# ----------------------------------------------------------------------------- scenes


def test_scene_files_load() -> None:
    scene = Scene.load(SCENES / "table.yaml")
    (table,) = scene.obstacles
    assert (table.name, table.type) == ("table", "box")
    np.testing.assert_allclose(table.size, [1.7, 1.1, 0.02])
    np.testing.assert_allclose(table.T_world[:3, 3], [1.1, 0, 0.635])
    np.testing.assert_allclose(scene.robot_base_pose, np.eye(4))
    counts = {f.stem: len(Scene.load(f)) for f in SCENES.glob("*.yaml")}
    assert counts == {
        "table": 1,
        "tabletop": 1,
        "bookshelves": 6,
        "kitchen_counter": 52,
        "kitchen": 50,
    }


def _scene_file(tmp_path: Path, obstacle: str) -> Path:
    path = tmp_path / "scene.yaml"
    path.write_text(
        f"format: casplan-scene-v1\nobstacles:\n  - {{name: a, type: box, "
        f"size: [1, 1, 1]}}\n  - {obstacle}\n"
    )
    return path


@pytest.mark.parametrize(
    ("obstacle", "where", "what"),
    [
        ("{name: b, type: sphere, radius: -0.1}", "obstacles[1].radius", "greater than 0"),
        ("{name: b, type: box}", "obstacles[1]", "needs size"),
        ("{name: b, type: cone, radius: 1}", "obstacles[1].type", "box"),
        ("{name: b, type: mesh, file: nothere.stl}", "obstacles[1].file", "not found"),
        ("{name: a, type: sphere, radius: 0.1}", "obstacles[1].name", "duplicate"),
        (
            "{name: b, type: box, size: [1, 1, 1], pose: {wxyz: [0, 0, 0, 0]}}",
            "obstacles[1].pose.wxyz",
            "zero norm",
        ),
    ],
)
def test_bad_scene_files(tmp_path: Path, obstacle: str, where: str, what: str) -> None:
    path = _scene_file(tmp_path, obstacle)
    with pytest.raises(SpecError, match=what) as info:
        Scene.load(path)
    assert info.value.path == f"{path}: {where}"


def test_bad_scene_format(tmp_path: Path) -> None:
    path = tmp_path / "s.yaml"
    path.write_text("format: casplan-scene-v2\nobstacles: []\n")
    with pytest.raises(SpecError, match="casplan-scene-v1") as info:
        Scene.load(path)
    assert info.value.path == f"{path}: format"


def _write_mesh(path: Path, closed: bool = True) -> Path:
    mesh = trimesh.creation.box((0.2, 0.2, 0.2))
    if not closed:
        mesh = trimesh.Trimesh(mesh.vertices, mesh.faces[:-2])
    mesh.export(path)
    return path


def test_scene_from_spec_and_mesh_obstacles(tmp_path: Path, panda: Robot) -> None:
    _write_mesh(tmp_path / "cube.stl")
    mesh = {"name": "m", "type": "mesh", "file": "cube.stl", "pose": {"xyz": [0.5, 0, 0.3]}}
    pieces = {
        "name": "p",
        "type": "mesh",
        "file": "cube.stl",
        "decomposition": "pieces",
        "pose": {"xyz": [0.5, 0, 0.6]},
    }
    spec = SceneSpec(file=str(SCENES / "table.yaml"), obstacles=[mesh, pieces])
    scene = Scene.from_spec(spec, tmp_path)
    assert scene.names == ["table", "m", "p"]
    assert Scene.from_spec(None, tmp_path).names == []
    world = CollisionWorld(panda, scene)
    world.set_link_poses(world.poses_at(READY, ARM))
    near = {c.name_b for c in world.contacts(1.0, self_collision=False)}
    assert {"m", "p"} <= near


BAD_SECTIONS = [
    ({"file": "missing.yaml"}, "scene.file", "not found"),
    ({"file": "tabel"}, "scene.file", r"tabel.*did you mean 'table'"),
    (
        {"obstacles": [{"name": "x", "type": "mesh", "file": "nope.obj"}]},
        "scene.obstacles[0].file",
        "not found",
    ),
    (
        {
            "obstacles": [
                {"name": "x", "type": "mesh", "file": "open.stl", "decomposition": "pieces"}
            ]
        },
        "scene.obstacles[0].decomposition",
        "watertight",
    ),
    (
        {
            "file": str(SCENES / "table.yaml"),
            "obstacles": [{"name": "table", "type": "sphere", "radius": 1}],
        },
        "scene.obstacles[0].name",
        "duplicate",
    ),
]


@pytest.mark.parametrize(("section", "where", "what"), BAD_SECTIONS)
def test_bad_scene_sections(tmp_path: Path, section: dict, where: str, what: str) -> None:
    _write_mesh(tmp_path / "open.stl", closed=False)
    with pytest.raises(SpecError, match=what) as info:
        Scene.from_spec(SceneSpec(**section), tmp_path)
    assert info.value.path == where


def test_bad_obstacles_in_python() -> None:
    with pytest.raises(SpecError, match=r"unknown obstacle type 'sphre'.*sphere"):
        Obstacle("o", "sphre", radius=1.0)
    with pytest.raises(SpecError, match="radius must be positive"):
        Obstacle("o", "sphere", radius=-1.0)
    with pytest.raises(SpecError, match="a cylinder needs length") as info:
        Obstacle("o", "cylinder", radius=1.0)
    assert info.value.path == "obstacle 'o'.length"


# ----------------------------------------------------------------------------- worlds


def test_contact_fields_are_consistent(panda: Robot, shelf_world: CollisionWorld) -> None:
    rng = np.random.default_rng(3)
    lower, upper = panda.dof_limits(ARM)
    seen = 0
    for _ in range(10):
        poses = shelf_world.poses_at(rng.uniform(lower, upper), ARM)
        shelf_world.set_link_poses(poses)
        for c in shelf_world.contacts(0.1):
            seen += 1
            assert c.distance < 0.1
            assert np.linalg.norm(c.normal) == pytest.approx(1.0)
            if abs(c.distance) > 1e-6:
                np.testing.assert_allclose(c.point_b - c.point_a, c.distance * c.normal, atol=1e-6)
            T = poses[c.link_a]
            np.testing.assert_allclose(
                T[:3, :3] @ c.point_a_local + T[:3, 3], c.point_a, atol=1e-12
            )
            if c.is_self:
                Tb = poses[c.name_b]
                np.testing.assert_allclose(
                    Tb[:3, :3] @ c.point_b_local + Tb[:3, 3], c.point_b, atol=1e-12
                )
            else:
                assert c.name_b in shelf_world.scene and c.point_b_local is None
    assert seen > 5


def test_fcl_broadphase_agrees_with_aabb(panda: Robot, shelf_world: CollisionWorld) -> None:
    other = CollisionWorld(panda, shelf_world.scene, broadphase="fcl")
    rng = np.random.default_rng(4)
    lower, upper = panda.dof_limits(ARM)
    for _ in range(10):
        poses = shelf_world.poses_at(rng.uniform(lower, upper), ARM)
        for world in (shelf_world, other):
            world.set_link_poses(poses)
        for links in (None, ["panda_link5", "panda_hand"]):
            a = {
                (c.link_a, c.shape_a, c.name_b, c.shape_b): c.distance
                for c in shelf_world.contacts(0.07, links=links)
            }
            b = {
                (c.link_a, c.shape_a, c.name_b, c.shape_b): c.distance
                for c in other.contacts(0.07, links=links)
            }
            assert a.keys() == b.keys()
            for key, d in a.items():
                assert b[key] == pytest.approx(
                    d, abs=1e-6
                )  # GJK on the cylinder depends on the order


def test_obstacles_move_without_rebuilding(panda: Robot) -> None:
    scene = Scene([Obstacle("box", "box", size=(0.2, 0.2, 0.2), T_world=pose(t=(2.0, 0, 0.5)))])
    world = CollisionWorld(panda, scene)
    world.set_link_poses(world.poses_at(READY, ARM))
    objects = [e.obj for e in world.obstacle_entries]
    assert world.first_collision() is None
    scene.set_pose("box", pose(t=(0.0, 0.0, 0.5)))
    hit = world.first_collision()
    assert hit is not None and hit.name_b == "box" and hit.distance < 0
    assert [e.obj for e in world.obstacle_entries] == objects
    assert world.in_collision()
    scene.obstacles[0].T_world = pose(t=(3.0, 0, 0))
    world.sync_obstacles()
    assert not world.in_collision(threshold=0.5, self_collision=False)
    scene.add(Obstacle("ball", "sphere", radius=0.1, T_world=pose(t=(0.0, 0, 0.5))))
    assert world.first_collision().name_b == "ball"
    scene.remove("ball")
    assert world.first_collision() is None
    closest = world.min_distance(self_collision=False)
    assert closest is not None and closest.name_b == "box" and closest.distance > 2.0
    with pytest.raises(Exception, match="unknown obstacle 'bx'"):
        scene.set_pose("bx", np.eye(4))


def test_world_errors(panda: Robot) -> None:
    with pytest.raises(RobotModelError, match="unknown link 'panda_link77'"):
        CollisionWorld(panda, links=["panda_link77"])
    world = CollisionWorld(panda, links=["panda_link3", "panda_link5"])
    assert world.links == ["panda_link3", "panda_link5"]
    with pytest.raises(Exception, match="never set"):
        world.contacts(0.1)
    world.set_link_poses({"panda_link3": np.eye(4), "panda_link8": np.eye(4)})
    with pytest.raises(RobotModelError, match="unknown link"):
        world.set_link_poses({"nolink": np.eye(4)})
    assert math.isfinite(len(world.contacts(0.1, links=["panda_link3"])))


def test_every_obstacle_type_has_a_shape_and_a_mesh() -> None:
    """One table of obstacle types; the collision shapes, the viewer and the spec agree on it."""
    from typing import get_args

    from casplan.collision.shapes import OBSTACLE_SHAPES
    from casplan.spec.models import OBSTACLE_FIELDS, ObstacleType
    from casplan.viewer.nodes import OBSTACLE_MESHES

    assert set(get_args(ObstacleType)) == set(OBSTACLE_FIELDS)
    assert set(OBSTACLE_SHAPES) == set(OBSTACLE_FIELDS) == set(OBSTACLE_MESHES)


def test_pairs_without_a_signed_distance_fail_by_name() -> None:
    mesh = fcl.BVHModel()
    mesh.beginModel(3, 1)
    mesh.addSubModel(np.eye(3), np.array([[0, 1, 2]]))
    mesh.endModel()
    with pytest.raises(CasplanError, match="between BV_OBBRSS and BOX"):
        signed_distance(mesh, np.eye(4), fcl.Box(1, 1, 1), np.eye(4))
    with pytest.raises(CasplanError, match="between SPHERE and BV_OBBRSS"):
        signed_distance(fcl.Sphere(0.1), np.eye(4), mesh, np.eye(4))


def _self_contacts(world: CollisionWorld, poses: dict, margin: float) -> dict:
    world.set_link_poses(poses)
    return {(c.link_a, c.name_b, c.shape_a, c.shape_b): c
            for c in world.contacts(margin, obstacles=False)}


def test_self_pairs_of_unchanged_relative_pose_reuse_their_query(talos, monkeypatch):
    """Talos's arms and torso move rigidly with the base: a second query after moving the base
    and the legs reuses their results, and every contact equals a fresh world's."""
    import casplan.collision.self_pairs as self_pairs

    legs = [f"leg_{s}_{i}_joint" for s in ("left", "right") for i in range(1, 7)]
    dofs = list(talos.base.dofs) + legs
    kin = talos.kinematics(dofs)
    q0 = talos.joint_values(dofs)
    q1 = q0 + np.r_[0.2, -0.1, 0.05, 0.3, 0.02, -0.03, np.linspace(-0.2, 0.2, 12)]
    poses = [{k: kin.link_transform_numeric(k, q) for k in kin.moving_links()} for q in (q0, q1)]
    calls = []

    def counted(*args):
        calls.append(1)
        return pair_distance(*args)

    monkeypatch.setattr(self_pairs, "pair_distance", counted)
    reused = CollisionWorld(talos)
    _self_contacts(reused, poses[0], 0.05)
    calls.clear()
    second = _self_contacts(reused, poses[1], 0.05)
    queried = len(calls)
    calls.clear()
    fresh = _self_contacts(CollisionWorld(talos), poses[1], 0.05)
    assert 0 < queried < len(calls)  # the leg pairs were queried again, the torso–arm ones not
    narrow = CollisionWorld(talos)  # a first query with a narrower margin: points come later
    _self_contacts(narrow, poses[0], 0.001)
    for found in (second, _self_contacts(narrow, poses[1], 0.05)):
        assert found.keys() == fresh.keys() and len(fresh) > 10
        for key, c in fresh.items():
            assert found[key].distance == pytest.approx(c.distance, abs=1e-9)
            for field in ("point_a", "point_b", "normal", "point_a_local", "point_b_local"):
                np.testing.assert_allclose(getattr(found[key], field), getattr(c, field),
                                           atol=1e-9)


def test_compiled_swept_bounds_equal_the_numpy_formula() -> None:
    """The compiled first filter keeps the pairs the projection bounds leave, in shape-major
    order, with the same bounds: AABB gap and the gaps along each piece's axes."""
    from casplan.collision.pairs import aabb_gap
    from casplan.collision.swept_bounds import swept_candidates

    rng = np.random.default_rng(4)
    E, M, u = 7, 40, 5
    lo = rng.uniform(-1.0, 1.0, (E, u))
    hi = lo + rng.uniform(0.0, 1.0, (E, u))
    piece_lo = rng.uniform(-1.0, 1.0, (M, 3))
    piece_hi = piece_lo + rng.uniform(0.0, 0.8, (M, 3))
    index = rng.integers(0, u, 3 * M)
    axis_lo = rng.uniform(-1.5, 1.0, 3 * M)
    axis_hi = axis_lo + rng.uniform(0.0, 1.5, 3 * M)
    reach = rng.uniform(0.0, 0.05, E)
    extra = np.random.default_rng(5)  # the last 20 again, moved 0–3 m out: some past them all
    shift = extra.uniform(0.0, 3.0, (20, 1))
    piece_lo = np.vstack([piece_lo, piece_lo[20:] + shift])
    piece_hi = np.vstack([piece_hi, piece_hi[20:] + shift])
    index = np.concatenate([index, index[60:]])
    axis_lo = np.concatenate([axis_lo, axis_lo[60:] + np.repeat(shift[:, 0], 3)])
    axis_hi = np.concatenate([axis_hi, axis_hi[60:] + np.repeat(shift[:, 0], 3)])
    M += 20
    box = aabb_gap(lo[:, None, :3], hi[:, None, :3], piece_lo[None], piece_hi[None])
    gap = np.maximum(axis_lo - hi[:, index], lo[:, index] - axis_hi)
    bound = np.maximum(box, gap.reshape(E, M, 3).max(axis=2))
    kept = (bound - reach[:, None] < 0.1) | (bound <= 0.0)
    low = np.where(bound > 0.0, bound - reach[:, None], -np.inf)
    shapes, pieces, bounds = swept_candidates(lo, hi, piece_lo, piece_hi, index, axis_lo,
                                              axis_hi, reach, 0.1)
    I, J = np.nonzero(kept)
    assert 0 < len(I) < E * M and (bound <= 0.0).any()
    assert 0 < len(set(J.tolist()) & set(range(40, M))) < 20  # some moved ones kept
    np.testing.assert_array_equal(shapes, I)
    np.testing.assert_array_equal(pieces, J)
    np.testing.assert_allclose(bounds, low[I, J], rtol=0, atol=1e-15)
    # a piece 0.12 m past a shape of reach 0.05: its bound 0.07 m is within the 0.1 margin
    one, piece = np.array([[0.0, 0.0, 0.0, 1.0, 1.0, 1.0]]), np.array([[1.12, 0.0, 0.0]])
    kept_one = swept_candidates(one[:, :3], one[:, 3:], piece, piece + 0.5, np.arange(3),
                                np.array([1.12, 0.0, 0.0]), np.array([1.62, 0.5, 0.5]),
                                np.array([0.05]), 0.1)
    assert kept_one[1].tolist() == [0] and kept_one[2][0] == pytest.approx(0.07)
    overlapping = np.nonzero(bound <= 0.0)  # kept whatever the margin, even a negative one
    shapes, pieces, _ = swept_candidates(lo, hi, piece_lo, piece_hi, index, axis_lo, axis_hi,
                                         reach, -1.0)
    np.testing.assert_array_equal(shapes, overlapping[0])
    np.testing.assert_array_equal(pieces, overlapping[1])


def test_pairs_beyond_the_query_are_far_not_left_to_fcl() -> None:
    """A swept pair whose GJK lower bound passes the query is FAR (GJK wrote no distance,
    so nothing of it may decide), a near one NEAR with its distance: none is left to FCL.
    Reading the unwritten distance sent 2440 far self pairs of 14 Fetch problems to FCL."""
    from casplan.collision.swept_compiled import ASK_FCL, FAR, NEAR, SELF_FIELDS, measure_self_pairs

    cube = np.array([[x, y, z] for x in (0, 0.1) for y in (0, 0.1) for z in (0, 0.1)]).T
    points = np.ascontiguousarray(np.hstack([cube, cube]))
    gaps = np.concatenate([np.linspace(0.5, 3.0, 150), [0.02, 0.03]])  # a's x-gap to b [m]
    rel = np.tile(np.eye(4), (gaps.size, 1, 1))
    rel[:, 0, 3] = 0.1 + gaps
    pairs, one = np.zeros(gaps.size, np.int64), np.ones(2, np.int64)
    values, status = np.empty((gaps.size, SELF_FIELDS)), np.empty(gaps.size, np.int64)
    for limit in (0, 2):
        measure_self_pairs(rel, rel, pairs, pairs + 1, points, np.array([0, 8]), 8 * one,
                           np.zeros(2), np.ones(2, bool), 0.05, False, False,
                           gaps - 0.01, limit, values, status)
        assert not (status == ASK_FCL).any()
        assert (status[:-2] == FAR).all() and (status[-2:] == NEAR).all()
        np.testing.assert_allclose(values[-2:, 0], gaps[-2:], atol=1e-9)


def test_placed_cores_equal_the_numpy_formula() -> None:
    """The compiled placement of padded cores: world points R V + p at each pose of a stack,
    the padding columns copies of the first point, and each shape's extent along every
    projection axis over its own points only (a padded column placed far away changes
    nothing)."""
    from scipy.spatial.transform import Rotation

    from casplan.collision.swept import _Cores, placed_cores

    rng = np.random.default_rng(11)
    n, E, N = 3, 4, 6
    counts = np.array([6, 2, 4, 1])
    V = rng.normal(size=(E, 3, N))
    V[1, :, 2:] = 50.0  # padding far from the real points: must not enter the bounds
    T = np.tile(np.eye(4), (n, E, 1, 1))
    T[:, :, :3, :3] = Rotation.random(n * E, random_state=3).as_matrix().reshape(n, E, 3, 3)
    T[:, :, :3, 3] = rng.normal(size=(n, E, 3))
    axes = np.vstack([np.eye(3), Rotation.random(2, random_state=4).as_matrix()[:, 0]])
    cores = _Cores(V, counts.tolist(), np.zeros((E, 1)), counts, np.zeros(E), np.ones(E, bool))
    points, lo, hi = placed_cores(T, cores, axes)
    for t in range(n):
        for e in range(E):
            c = counts[e]
            world = T[t, e, :3, :3] @ V[e, :, :c] + T[t, e, :3, 3:4]
            np.testing.assert_allclose(points[t, e, :, :c], world, atol=1e-12)
            np.testing.assert_array_equal(points[t, e, :, c:],
                                          np.repeat(points[t, e, :, :1], N - c, axis=1))
            np.testing.assert_allclose(lo[t, e], (axes @ world).min(axis=1), atol=1e-12)
            np.testing.assert_allclose(hi[t, e], (axes @ world).max(axis=1), atol=1e-12)


def test_compiled_self_bounds_equal_the_numpy_formula() -> None:
    """The compiled self-pair filter keeps, in pair order, the pairs whose sphere bound
    ``dist(c_b, [c′₀, c′₁]) − r_a − r_b`` is below the margin and whose box gap is below it (or
    overlapping), with the larger bound and a's poses in b's frame — as the NumPy formulas."""
    from casplan.collision.pairs import aabb_gap
    from casplan.collision.swept_bounds import self_candidates

    rng = np.random.default_rng(8)
    L, n, K = 5, 12, 400

    def placed() -> np.ndarray:
        return pose(Rotation.random(random_state=rng).as_matrix(), rng.uniform(-0.8, 0.8, 3))

    T0, T1 = np.array([placed() for _ in range(L)]), np.array([placed() for _ in range(L)])
    T1[0] = T0[0]  # a link that does not move: a sphere bound along a point, not a segment
    owner = rng.integers(0, L, n)
    centre = rng.uniform(-0.1, 0.1, (n, 3))
    radius = rng.uniform(0.0, 0.3, n)  # not always bounding: either bound may decide
    half = rng.uniform(0.01, 0.2, (n, 3))
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    corners = centre[:, None, :] + signs[None] * half[:, None, :]
    lo, hi = centre - half, centre + half
    A, B = rng.integers(0, n, K), rng.integers(0, n, K)
    rel0 = np.linalg.inv(T0[owner[B]]) @ T0[owner[A]]
    rel1 = np.linalg.inv(T1[owner[B]]) @ T1[owner[A]]
    c0 = np.einsum("kij,kj->ki", rel0[:, :3, :3], centre[A]) + rel0[:, :3, 3]
    c1 = np.einsum("kij,kj->ki", rel1[:, :3, :3], centre[A]) + rel1[:, :3, 3]
    ab, c = c1 - c0, centre[B]
    den = np.einsum("ij,ij->i", ab, ab)
    s = np.where(den > 1e-18, np.einsum("ij,ij->i", c - c0, ab) / np.maximum(den, 1e-18), 0.0)

    def sphere_bound(s: np.ndarray) -> np.ndarray:
        return np.linalg.norm(c - (c0 + s[:, None] * ab), axis=1) - radius[A] - radius[B]

    P = np.concatenate([corners[A] @ rel0[:, :3, :3].transpose(0, 2, 1) + rel0[:, None, :3, 3],
                        corners[A] @ rel1[:, :3, :3].transpose(0, 2, 1) + rel1[:, None, :3, 3]],
                       axis=1)
    box = aabb_gap(P.min(axis=1), P.max(axis=1), lo[B], hi[B])

    def expected(gap: np.ndarray, margin: float) -> tuple[np.ndarray, np.ndarray]:
        kept = np.flatnonzero((gap < margin) & ((box < margin) | (box <= 0.0)))
        return kept, np.maximum(gap, np.where(box > 0.0, box, -np.inf))[kept]

    gap = sphere_bound(np.clip(s, 0.0, 1.0))
    for margin in (0.05, -0.05):  # overlapping boxes kept at a negative margin too
        kept, low = expected(gap, margin)
        keep, bound, r0, r1 = self_candidates(T0, T1, owner, A, B, centre, radius, corners, lo,
                                              hi, margin)
        assert 0 < len(kept) < K and (box[kept] <= 0.0).any()
        assert margin < 0 or (box[kept] > 0.0).any()
        np.testing.assert_array_equal(keep, kept)
        np.testing.assert_allclose(bound, low, rtol=0, atol=1e-12)
        np.testing.assert_allclose(r0, rel0[kept], atol=1e-12)
        np.testing.assert_allclose(r1, rel1[kept], atol=1e-12)
    # a's centre moves 0 → 0.2 m along x, b's sits 0.3 m past either end: the segment's end,
    # not the line through it, is the nearest point (sphere bound 0.28 m above the box gap's
    # 0.2 m when the spheres are 1 cm)
    corner = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * 0.05

    def two_cubes(poses: np.ndarray, margin: float) -> tuple:
        return self_candidates(poses[0], poses[1], np.arange(2), np.zeros(1, np.int64),
                               np.ones(1, np.int64), np.zeros((2, 3)), np.full(2, 0.01),
                               np.array([corner, corner]), np.full((2, 3), -0.05),
                               np.full((2, 3), 0.05), margin)

    for b_at in (0.5, -0.3):
        poses = np.tile(np.eye(4), (2, 2, 1, 1))
        poses[1, 0, 0, 3] = 0.2  # link 0 (a) at pose 1
        poses[:, 1, 0, 3] = b_at
        np.testing.assert_allclose(two_cubes(poses, 0.3)[1], [0.28], atol=1e-12)
        assert len(two_cubes(poses, 0.25)[0]) == 0


def test_compiled_box_gaps_equal_the_numpy_formula() -> None:
    """The compiled AABB gaps are the NumPy broadcast's, bit for bit; the near pairs are the
    row-major nonzeros of its test (gap below the margin, or overlapping even at a negative
    margin) over the rows asked for."""
    from casplan.collision.box_gaps import box_gaps, near_box_pairs
    from casplan.collision.pairs import aabb_gap

    rng = np.random.default_rng(11)
    N, M = 9, 60
    lo, piece_lo = rng.uniform(-1.0, 1.0, (N, 3)), rng.uniform(-1.5, 1.5, (M, 3))
    hi, piece_hi = lo + rng.uniform(0.0, 0.5, (N, 3)), piece_lo + rng.uniform(0.0, 0.3, (M, 3))
    gap = aabb_gap(lo[:, None], hi[:, None], piece_lo[None], piece_hi[None])
    np.testing.assert_array_equal(box_gaps(lo, hi, piece_lo, piece_hi), gap)
    rows = np.ones(N, bool)
    rows[np.argmax((gap < 0.2).sum(axis=1))] = False  # a box with near pieces, not asked
    assert ((gap < 0.2) & ~rows[:, None]).any()
    for margin in (0.2, 0.0, -0.1):
        I, J = near_box_pairs(lo, hi, piece_lo, piece_hi, rows, margin)
        expected = np.nonzero(((gap < margin) | (gap <= 0.0)) & rows[:, None])
        assert 0 < len(I) < N * M
        np.testing.assert_array_equal(I, expected[0])
        np.testing.assert_array_equal(J, expected[1])


def test_compiled_self_pair_filter_equals_the_numpy_bounds() -> None:
    """The compiled self-pair filter keeps, in order, the pairs whose bounding spheres are
    within the margin and whose oriented boxes' separating-axis gap
    (:func:`casplan.collision.pairs.obb_gap`) is below it or 0."""
    from casplan.collision.box_gaps import near_self_pairs, obb_gap_one
    from casplan.collision.pairs import obb_gap

    rng = np.random.default_rng(12)
    E, K = 30, 400
    poses = np.array([pose(Rotation.random(random_state=rng).as_matrix(),
                           rng.uniform(-0.6, 0.6, 3)) for _ in range(E)])
    centres, halves = poses[:, :3, 3].copy(), rng.uniform(0.02, 0.25, (E, 3))
    radii = np.linalg.norm(halves, axis=1) * rng.uniform(0.8, 1.0, E)  # not always bounding
    I, J = rng.integers(0, E, K), rng.integers(0, E, K)
    P = np.arange(K) * 3 + 1  # pair labels, kept as given
    R = poses[:, :3, :3]
    box = obb_gap(R[I], centres[I], halves[I], R[J], centres[J], halves[J])
    one = np.array([obb_gap_one(R[i], centres[i], halves[i], R[j], centres[j], halves[j])
                    for i, j in zip(I, J, strict=True)])
    np.testing.assert_allclose(one, box, rtol=0, atol=1e-12)
    sums = radii[I] + radii[J]
    for margin in (0.1, 0.0, -0.05, -1.0):  # −1: no sphere reaches, overlapping boxes or not
        reach = sums + margin
        sphere = (np.sum((centres[I] - centres[J]) ** 2, axis=1) < reach**2) & (reach > 0.0)
        expected = P[sphere & ((box < margin) | (box <= 0.0))]
        kept = near_self_pairs(P, I, J, sums, centres, poses, halves, margin)
        assert 0 < len(kept) < sphere.sum() or margin < 0
        np.testing.assert_array_equal(kept, expected)


def test_oriented_box_gaps_are_the_aabb_gap_raised_by_the_obb_bound_where_near() -> None:
    """Rotated boxes against rotated boxes: the AABB gap everywhere, and where it is below
    ``near`` the larger of it and :func:`casplan.collision.pairs.obb_gap` (to 1e-12)."""
    from casplan.collision.box_gaps import box_gaps, oriented_box_gaps
    from casplan.collision.pairs import obb_gap, world_boxes

    rng = np.random.default_rng(13)

    def boxes(n: int) -> tuple:
        T = np.array([pose(Rotation.random(random_state=rng).as_matrix(),
                           rng.uniform(-0.6, 0.6, 3)) for _ in range(n)])
        h = rng.uniform(0.02, 0.2, (n, 3))
        lo, hi, c = world_boxes(T, np.zeros((n, 3)), h)
        return lo, hi, np.ascontiguousarray(T[:, :3, :3]), c, h

    a, b = boxes(25), boxes(40)
    near = 0.15
    got = oriented_box_gaps(*a, *b, near)
    aabb = box_gaps(a[0], a[1], b[0], b[1])
    I, J = np.meshgrid(np.arange(25), np.arange(40), indexing="ij")
    obb = obb_gap(a[2][I.ravel()], a[3][I.ravel()], a[4][I.ravel()], b[2][J.ravel()],
                  b[3][J.ravel()], b[4][J.ravel()]).reshape(25, 40)
    want = np.where(aabb < near, np.maximum(aabb, obb), aabb)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
    assert ((obb > aabb) & (aabb < near)).any() and ((obb > aabb) & (aabb >= near)).any()


def _swept_fields(c) -> tuple:
    """A swept contact's pair and values (the discrete distances apart)."""
    return (c.link, c.shape, c.obstacle, c.obstacle_shape, c.distance, *c.point_link,
            *c.point_obstacle, *c.normal, *c.p0_local, *c.p1_local, c.alpha)


def _voxel_wall(x: float, cells: int, size: float) -> Scene:
    """A wall of touching cubes (``size`` [m]) in the plane x, ``cells`` × ``cells`` of them."""
    return Scene([Obstacle(f"v{a}_{b}", "box", size=(size, size, size),
                           T_world=pose(t=(x, size * (a - cells / 2), 0.2 + size * b)))
                  for a in range(cells) for b in range(cells)])


def test_a_limited_swept_pass_measures_less_and_keeps_the_same_closest(
    panda: Robot, tmp_path: Path
) -> None:
    """An arm and a cube by a wall of touching 5 cm voxels (the cube's pairs at exactly equal
    distances): the ``limit`` closest swept contacts — ties broken as the unlimited pass
    breaks them — are the unlimited pass's first ``limit`` by distance, fewer pairs are
    measured, and discrete distances come only where ``need`` asks for them (the rest of
    every contact unchanged)."""
    (tmp_path / "cube.urdf").write_text(CUBE_URDF)
    cube = Robot.load(tmp_path / "cube.urdf")
    kin = panda.kinematics(ARM)
    rng = np.random.default_rng(11)
    motions = []
    for _ in range(25):
        q0 = np.array(READY) + rng.normal(size=7) * 0.3
        q1 = q0 + rng.normal(size=7) * 0.1
        motions.append((panda, [{k: kin.link_transform_numeric(k, q) for k in
                                 panda.kinematics(ARM).moving_links()} for q in (q0, q1)]))
    for y in (0.0, 0.01, 0.025):  # toward the wall, a face centred on a voxel and off it
        motions.append((cube, [{"cube": pose(t=(x, y, 0.4))} for x in (0.2, 0.35)]))
    measured, ties = collections.Counter(), 0
    for robot, (P0, P1) in motions:
        world = CollisionWorld(robot, _voxel_wall(0.5, 14, 0.05))
        world.swept.stats["compiled"] = 0
        every = sorted(world.swept_contacts(P0, P1, 0.1), key=lambda c: c.distance)
        measured[None] += world.swept.stats["compiled"]
        distances = [c.distance for c in every]
        ties += len(distances) - len(set(distances))
        for limit, need in [(1, (True, False)), (4, (False, True)), (8, (False, False))]:
            world.swept.stats["compiled"] = 0
            closest = sorted(world.swept_contacts(P0, P1, 0.1, limit=limit, need=need),
                             key=lambda c: c.distance)
            assert [_swept_fields(c) for c in closest] == [_swept_fields(c)
                                                           for c in every[:limit]]
            for c, e in zip(closest, every, strict=False):
                assert c.distance0 == (e.distance0 if need[0] else None)
                assert c.distance1 == (e.distance1 if need[1] else None)
            measured[limit] += world.swept.stats["compiled"]
    assert measured[None] > 500 and ties > 10  # the wall is close and its distances tie
    assert measured[1] < measured[4] < measured[8] < 0.5 * measured[None]


def test_a_limited_self_pass_keeps_the_same_closest(panda: Robot) -> None:
    """The swept self pairs of a folding arm: the ``limit`` closest are the unlimited pass's
    first ``limit`` by distance, discrete distances only where asked for."""
    world = CollisionWorld(panda, Scene())
    kin = panda.kinematics(ARM)
    links = [k for k in world.links if k != "panda_link0"]
    counted, measured = 0, collections.Counter()
    stats = world.self_sweeps.stats
    for P0, P1 in _folding_motions(kin, links, np.random.default_rng(8), 20):
        stats["compiled"] = 0
        every = sorted(world.swept_self_contacts(P0, P1, 0.1, links, (True, True)),
                       key=lambda c: c.distance)
        measured[None] += stats["compiled"]
        for limit, need in [(1, (False, True)), (3, (True, False))]:
            stats["compiled"] = 0
            closest = sorted(world.swept_self_contacts(P0, P1, 0.1, links, need, limit),
                             key=lambda c: c.distance)
            measured[limit] += stats["compiled"]
            assert len(closest) == min(limit, len(every))
            for c, e in zip(closest, every, strict=False):
                assert (c.link, c.shape, c.other, c.other_shape) == (e.link, e.shape, e.other,
                                                                     e.other_shape)
                assert c.distance == e.distance and c.alpha == e.alpha
                np.testing.assert_array_equal(c.normal, e.normal)
                assert c.distance0 == (e.distance0 if need[0] else None)
                assert c.distance1 == (e.distance1 if need[1] else None)
            counted += len(every) > limit
    assert counted > 10
    assert measured[1] < measured[3] < measured[None]  # the limit stops the pass early


def test_axis_rows_are_those_of_one_pass_in_order() -> None:
    """The kept axes and each axis's row: as one pass over the axes appending every axis not
    parallel (up to sign, within 1e-9) to an earlier row would give them."""
    from casplan.collision.obstacles import _axis_rows

    rng = np.random.default_rng(3)
    pool = Rotation.random(4, random_state=3).as_matrix().transpose(0, 2, 1).reshape(-1, 3)
    for _ in range(20):
        axes = pool[rng.integers(0, len(pool), 30)] * rng.choice([-1.0, 1.0], (30, 1))
        axes[::5] = np.eye(3)[rng.integers(0, 3, 6)]
        rows, index = [list(r) for r in np.eye(3)], []
        for a in axes:
            match = [u for u, r in enumerate(rows) if abs(abs(float(a @ r)) - 1.0) < 1e-9]
            if not match:
                rows.append(list(a))
            index.append(match[0] if match else len(rows) - 1)
        got_rows, got_index = _axis_rows(axes)
        np.testing.assert_array_equal(got_rows, np.array(rows))
        assert got_index.tolist() == index


def test_swept_contacts_along_a_pose_stack_are_those_of_each_segment(panda: Robot) -> None:
    """Many segments of one stack of poses (shared poses, a pose in several segments, limits
    and discrete distances per segment; voxels and two turned boxes, whose own axes bound
    the pairs too): every contact, field by field, is the one :meth:`swept_contacts` gives
    for the segment alone."""
    scene = _voxel_wall(0.5, 14, 0.05)
    for k, t in enumerate([(0.35, 0.2, 0.5), (0.3, -0.25, 0.35)]):
        scene.add(Obstacle(f"turned{k}", "box", size=(0.3, 0.04, 0.2),
                           T_world=pose(rot(k + 7), t)))
    world = CollisionWorld(panda, scene)
    kin = panda.kinematics(ARM)
    links = kin.moving_links()
    rng = np.random.default_rng(12)
    Q = np.array(READY) + np.cumsum(rng.normal(size=(7, 7)) * 0.12, axis=0)
    poses = np.array([[kin.link_transform_numeric(k, q) for k in links] for q in Q])
    segments = [(0, 1), (1, 2), (2, 3), (3, 4), (4, 5), (5, 6), (6, 0), (2, 5)]
    limits = [None, 8, 1, 4, None, 8, 2, 3]
    needs = [(True, True), (True, False), (False, True), (False, False)] * 2
    along = world.swept_contacts_along(poses, segments, 0.1, links, limits, needs)
    total = 0
    for (a, b), limit, need, got in zip(segments, limits, needs, along, strict=True):
        alone = world.swept_contacts(dict(zip(links, poses[a], strict=True)),
                                     dict(zip(links, poses[b], strict=True)), 0.1, links,
                                     limit, need)
        assert [(*_swept_fields(c), c.distance0, c.distance1) for c in got] == [
            (*_swept_fields(c), c.distance0, c.distance1) for c in alone]
        total += len(got)
    assert total > 30


def test_swept_self_contacts_along_a_pose_stack_are_those_of_each_segment(panda: Robot
                                                                          ) -> None:
    """Self pairs over many segments of one stack of poses of a folding arm (shared poses,
    limits and discrete distances per segment, the base link at the world's pose): every
    contact, field by field, is the one :meth:`swept_self_contacts` gives for the segment
    alone."""
    world = CollisionWorld(panda, Scene())
    kin = panda.kinematics(ARM)
    links = [k for k in world.links if k != "panda_link0"]
    rng = np.random.default_rng(13)
    Q = np.array(READY) + np.cumsum(rng.normal(size=(6, 7)) * 0.15, axis=0)
    Q[:, 3], Q[:, 5] = -3.0, 3.4  # elbow and wrist folded: the hand near the arm
    poses = np.array([[kin.link_transform_numeric(k, q) for k in links] for q in Q])
    segments = [(0, 1), (1, 2), (2, 3), (3, 4), (4, 5), (5, 0), (1, 4)]
    limits = [None, 8, 1, 4, None, 2, 3]
    needs = ([(True, True), (True, False), (False, True), (False, False)] * 2)[:7]
    along = world.swept_self_contacts_along(poses, segments, 0.15, links, limits, needs)
    total = 0
    for (a, b), limit, need, got in zip(segments, limits, needs, along, strict=True):
        alone = world.swept_self_contacts(dict(zip(links, poses[a], strict=True)),
                                          dict(zip(links, poses[b], strict=True)), 0.15,
                                          links, need, limit)
        assert [_self_fields(c) for c in got] == [_self_fields(c) for c in alone]
        total += len(got)
    assert total > 10


def _self_fields(c) -> tuple:
    """A swept self contact's pair and values."""
    return (c.link, c.shape, c.other, c.other_shape, c.distance, *c.normal, *c.p0_a, *c.p0_b,
            *c.p1_a, *c.p1_b, c.alpha, c.distance0, c.distance1)
