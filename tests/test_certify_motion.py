"""The certificate's motion bound on a real robot: every shape point, every self pair.

On the PR2's torso (prismatic) and right arm (revolute, two continuous joints), random segments:
the displacement of every core point of every moving shape from a sample stays within
``D(t) = Λ (e^{At} − 1) / A`` (:mod:`casplan.certify.motion`), and the distance of the closest
self pairs of two moving links drops by at most their relative bound.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import casplan
from casplan.certify.motion import interval_floor
from casplan.certify.samples import PairMotion
from casplan.check import certificate_parts, trajectory_is_safe

from .conftest import JOINT_START


@pytest.fixture(scope="module")
def problem(pr2_model: casplan.Robot) -> casplan.Problem:
    spec = {"robot": {"model": "pr2", "start": [0.1, *JOINT_START]},
            "basic_info": {"n_steps": 2, "manip": "torso+rightarm", "start_fixed": False},
            "costs": [], "init_info": {"type": "stationary"}}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return casplan.compile(spec, pr2_model)


def _segments(problem: casplan.Problem, count: int) -> list[tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(7)
    lower = np.maximum(problem.kinematics.lower, -3.0)
    upper = np.minimum(problem.kinematics.upper, 3.0)
    out = []
    for _ in range(count):
        q0 = rng.uniform(lower, upper)
        step = rng.normal(scale=0.4, size=len(q0))
        step[0] = rng.uniform(-0.1, 0.1)  # the torso [m]
        out.append((q0, np.clip(q0 + step, lower, upper)))
    return out


def test_every_shape_point_moves_within_the_bound(problem) -> None:
    table, fk = certificate_parts(problem)
    shapes = [problem.collision.world.entries[i].shape for i in table.moving]
    t = np.linspace(0.0, 1.0, 201)
    for q0, q1 in _segments(problem, 4):
        dq = np.abs(q1 - q0)
        Q = q0 + t[:, None] * (q1 - q0)
        T, dT = fk(Q, problem.collision.params)
        motion = PairMotion(table.moving, len(problem.collision.world.entries), table.self_a,
                            table.self_b, table.points.link_of_shape, table.obstacle_rows, T, dT)
        s = 61  # the sample the bound is taken at (f = 0.305)
        speed = table.points.speeds(T[s:s + 1], dT[s:s + 1])[0] @ dq  # Λ per shape
        growth = motion.omega @ dq  # A per shape
        for e, shape in enumerate(shapes):
            link = table.points.link_of_shape[e]
            V = np.c_[shape.vertices, np.ones(len(shape.vertices))]
            X = np.einsum("nij,mj->nmi", T[:, link, :3, :], V)  # (201, m, 3)
            moved = np.linalg.norm(X - X[s], axis=2).max(axis=1)
            gap = np.abs(t - t[s])
            A = growth[e]
            bound = speed[e] * (np.expm1(A * gap) / A if A > 0 else gap)
            assert np.all(moved <= bound + 1e-9), shape.link
            close = gap <= 0.05  # and not a vacuous bound where samples are spaced
            assert bound[close].max() < 6 * moved[close].max() + 1e-3, shape.link


def test_self_pairs_of_moving_links_stay_above_their_floor(problem) -> None:
    """Exact distances of the nearest moving–moving self pairs on a fine grid never go below
    the floor the certificate computes from the end samples of the grid's intervals."""
    table, fk = certificate_parts(problem)
    world = problem.collision.world
    n_obs = table.n_obstacle_pairs
    both = np.flatnonzero((table.link_row[table.self_a] >= 0) & (table.link_row[table.self_b] >= 0))
    assert both.size > 10
    for q0, q1 in _segments(problem, 3):
        dq = np.abs(q1 - q0)
        t = np.linspace(0.0, 1.0, 201)
        Q = q0 + t[:, None] * (q1 - q0)
        T, dT = fk(Q, problem.collision.params)
        static = table.static_poses()
        c0, _ = table.cheap(table.entry_poses(T[:1], static))
        near = n_obs + both[np.argsort(c0[0, n_obs + both])[:5]]
        d = np.array([table.exact(T[i], static, near)[0] for i in range(len(t))])  # (201, 5)
        motion = PairMotion(table.moving, len(world.entries), table.self_a, table.self_b,
                            table.points.link_of_shape, table.obstacle_rows, T, dT)
        lam = motion.speeds(table.points.speeds(T, dT), np.tile(dq, (len(t), 1)))[:, near]
        A = motion.growth(dq[None])[0, near]
        for a, b in ((0, 200), (40, 120), (100, 110)):  # intervals between two samples
            floor = interval_floor(d[a], d[b], lam[a], lam[b], A, t[b] - t[a])
            assert np.all(d[a:b + 1].min(axis=0) >= floor - 1e-7)


def test_a_dof_driving_two_joints_of_a_chain_is_refused(pr2_model) -> None:
    spec = {"robot": {"model": "pr2"},
            "basic_info": {"n_steps": 2, "manip": "r_gripper_l_finger_joint", "start_fixed": False},
            "costs": [], "init_info": {"type": "stationary"}}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        problem = casplan.compile(spec, pr2_model)
    report = trajectory_is_safe(np.array([[0.1], [0.3]]), problem)
    assert not report.safe and "mimic" in report.unproven["reason"]
    assert "not proven safe" in report.describe()


def test_cheap_bounds_are_below_the_distances_and_use_the_boxes_near(problem) -> None:
    """At random postures every self pair's cheap bound is at most its exact distance; pairs
    whose spheres are within FAR get at least their boxes' gap, the others their spheres'."""
    from casplan.certify.clearance import FAR
    from casplan.collision.pairs import aabb_gap, world_boxes

    table, fk = certificate_parts(problem)
    static = table.static_poses()
    n_obs, pairs = table.n_obstacle_pairs, np.arange(len(table.self_a))
    rng = np.random.default_rng(3)
    lower = np.maximum(problem.kinematics.lower, -3.0)
    upper = np.minimum(problem.kinematics.upper, 3.0)
    touched = 0
    for q in rng.uniform(lower, upper, size=(12, len(lower))):
        T, _ = fk(q[None], problem.collision.params)
        P = table.entry_poses(T, static)
        bound = table.cheap(P)[0][0, n_obs:]
        exact = table.exact(T[0], static, n_obs + pairs)[0]
        assert np.all(bound <= exact + 1e-9)
        a, b = table.self_a, table.self_b
        centres = np.einsum("eij,ej->ei", P[0, :, :3, :3], table.centre) + P[0, :, :3, 3]
        sphere = np.linalg.norm(centres[a] - centres[b], axis=1) - table.radius[a] - table.radius[b]
        lo, hi, _ = world_boxes(P[0], table.box_c, table.box_h)
        boxes = aabb_gap(lo[a], hi[a], lo[b], hi[b])
        close = sphere < FAR
        assert close.any() and (~close).any()
        np.testing.assert_allclose(bound[~close], sphere[~close])
        positive = close & (boxes > 0)
        assert np.all(bound[positive] >= boxes[positive] - 1e-12)
        touching = close & (boxes == 0)  # overlapping boxes: the spheres' gap, or the OBBs' > 0
        touched += int(touching.sum())
        assert np.all(np.isclose(bound[touching], sphere[touching]) | (bound[touching] > 0))
        assert np.any(bound[positive] > sphere[positive] + 1e-6)  # the boxes do tighten it
    assert touched


def test_shape_and_pair_speeds_match_their_definitions(problem) -> None:
    """ρ per shape is the largest Jacobian norm over its bounding points (plus |ω| times its
    inflation), and Λ per self pair sums ρ |Δq| over the DOFs that move one link and not the
    other — computed here pair by pair, shape by shape, against the vectorized ones."""
    from casplan.certify.motion import angular_speeds, bounding_points, chain_masks

    table, fk = certificate_parts(problem)
    world = problem.collision.world
    shapes = [world.entries[i].shape for i in table.moving]
    assert len(table.points.buckets) > 1  # links of very different point counts
    rng = np.random.default_rng(5)
    lower = np.maximum(problem.kinematics.lower, -2)
    q = rng.uniform(lower, np.minimum(problem.kinematics.upper, 2), size=(2, problem.n_dof))
    T, dT = fk(q, problem.collision.params)
    rho = table.points.speeds(T, dT)
    omega = angular_speeds(T, dT)
    for e, shape in enumerate(shapes):
        link = table.points.link_of_shape[e]
        V = np.c_[bounding_points(shape.vertices), np.ones(len(bounding_points(shape.vertices)))]
        J = np.einsum("nrcj,vc->nvjr", dT[:, link], V)
        expected = np.sqrt((J * J).sum(axis=3)).max(axis=1) + omega[:, link] * shape.inflate
        np.testing.assert_allclose(rho[:, e], expected, rtol=1e-12, atol=1e-15)
    motion = PairMotion(table.moving, len(world.entries), table.self_a, table.self_b,
                        table.points.link_of_shape, table.obstacle_rows, T, dT)
    dq = np.abs(rng.normal(size=(2, problem.n_dof)))
    lam = motion.speeds(rho, dq)
    chain = np.vstack([chain_masks(dT)[table.points.link_of_shape],
                       np.zeros((1, problem.n_dof), dtype=bool)])
    full = np.concatenate([rho, np.zeros((2, 1, problem.n_dof))], axis=1)
    pos = np.full(len(world.entries), len(table.moving))
    pos[table.moving] = np.arange(len(table.moving))
    for k in rng.choice(len(table.self_a), size=200, replace=False):
        a, b = pos[table.self_a[k]], pos[table.self_b[k]]
        expected = ((full[:, a] * dq * ~chain[b]).sum(axis=1)
                    + (full[:, b] * dq * ~chain[a]).sum(axis=1))
        np.testing.assert_allclose(lam[:, k], expected, rtol=1e-12, atol=1e-15)


def test_speeds_are_computed_only_for_the_dofs_that_move_a_link(problem) -> None:
    """The FK's chains are the links' DOFs (the derivative is exactly zero off a chain), the
    speed buckets group links by them, and ρ equals the one computed for every DOF."""
    from casplan.certify.motion import ShapePoints, chain_masks

    table, fk = certificate_parts(problem)
    rng = np.random.default_rng(11)
    q = rng.uniform(np.maximum(problem.kinematics.lower, -2),
                    np.minimum(problem.kinematics.upper, 2), size=(3, problem.n_dof))
    T, dT = fk(q, problem.collision.params)
    np.testing.assert_array_equal(fk.chains, chain_masks(dT))
    assert len({tuple(row) for row in fk.chains}) > 3  # the torso and the arm's joints
    shapes = [problem.collision.world.entries[i].shape for i in table.moving]
    index = {link: i for i, link in enumerate(table.links)}
    every = ShapePoints(shapes, index)
    assert all(b.dofs is not None for b in table.points.buckets)
    assert all(b.dofs is None for b in every.buckets)
    assert any(len(b.dofs) < problem.n_dof for b in table.points.buckets)  # type: ignore[arg-type]
    grouped = {tuple(b.dofs) for b in table.points.buckets}  # type: ignore[arg-type]
    assert len(grouped) < len({tuple(row) for row in fk.chains})  # links share their DOFs
    np.testing.assert_allclose(table.points.speeds(T, dT), every.speeds(T, dT), rtol=0, atol=0)


def test_rigid_pairs_have_no_speed_and_the_motion_is_kept(problem) -> None:
    """A rigid pair (both links moved by the same DOFs) has Λ = 0: its floor is its bound (the
    search skips it); the pairs are rigid or changing, never both; the motion bounds are built
    once per table and reused by every later certificate."""
    table, fk = certificate_parts(problem)
    rng = np.random.default_rng(13)
    q = rng.uniform(np.maximum(problem.kinematics.lower, -2),
                    np.minimum(problem.kinematics.upper, 2), size=(2, problem.n_dof))
    trajectory_is_safe(q, problem)
    (motion,) = table.motions.values()
    assert motion.rigid.size and motion.changing.size
    assert not np.intersect1d(motion.rigid, motion.changing).size
    assert motion.rigid.size + motion.changing.size == table.n_pairs
    T, dT = fk(q, problem.collision.params)
    lam = motion.speeds(table.points.speeds(T, dT), np.abs(rng.normal(size=(2, problem.n_dof))))
    assert np.all(lam[:, motion.rigid] == 0.0) and np.all(lam[:, motion.changing] > 0.0)
    np.testing.assert_array_equal(motion.changing_self, motion.changing - table.n_obstacle_pairs)
    trajectory_is_safe(q[::-1], problem)
    assert list(table.motions.values()) == [motion]


def test_cheap_bounds_of_some_self_pairs_match_all(problem) -> None:
    table, fk = certificate_parts(problem)
    q = np.clip(np.zeros((2, problem.n_dof)) + 0.3, problem.kinematics.lower,
                problem.kinematics.upper)
    T, _ = fk(q, problem.collision.params)
    P = table.entry_poses(T, table.static_poses())
    every, piece = table.cheap(P)
    rows = np.arange(0, len(table.self_a), 3)
    some, piece_some = table.cheap(P, rows)
    n_obs = table.n_obstacle_pairs
    np.testing.assert_array_equal(some[:, n_obs + rows], every[:, n_obs + rows])
    others = np.setdiff1d(np.arange(len(table.self_a)), rows)
    assert np.all(some[:, n_obs + others] == -np.inf)
    np.testing.assert_array_equal(piece_some, piece)


MIMIC_ACROSS = """<robot name="tongs">
  <link name="base"><collision><geometry><box size="0.1 0.1 0.1"/></geometry></collision></link>
  <link name="left"><collision><origin xyz="0 0.1 0.2"/>
    <geometry><box size="0.02 0.02 0.3"/></geometry></collision></link>
  <link name="right"><collision><origin xyz="0 -0.1 0.2"/>
    <geometry><box size="0.02 0.02 0.3"/></geometry></collision></link>
  <joint name="open" type="revolute"><parent link="base"/><child link="left"/>
    <axis xyz="1 0 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <joint name="open_mirror" type="revolute"><parent link="base"/><child link="right"/>
    <axis xyz="1 0 0"/><mimic joint="open" multiplier="-1"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
</robot>
"""


def test_a_dof_driving_a_joint_on_each_link_of_a_pair_is_refused(tmp_path) -> None:
    """Tongs: one DOF turns both jaws (one mimics the other, in mirror), each on its own
    chain. The jaws move relative to each other although the same DOF moves both, so the
    bound that treats a shared DOF as a common motion does not apply: refused, not proven."""
    path = tmp_path / "tongs.urdf"
    path.write_text(MIMIC_ACROSS)
    robot = casplan.Robot.load(path)
    spec = {"basic_info": {"n_steps": 2, "manip": "open", "start_fixed": False},
            "costs": [], "init_info": {"type": "stationary"}}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        problem = casplan.compile(spec, robot)
    report = trajectory_is_safe(np.array([[0.0], [-0.9]]), problem)
    assert not report.safe and report.first_collision is None
    assert "'open'" in report.unproven["reason"] and "mimic" in report.unproven["reason"]


@pytest.mark.parametrize("skip", [False, True])
def test_skipping_the_rigid_pairs_certifies_the_same(problem, skip) -> None:
    """Bounds and floors of the changing pairs alone (the search's shortcut where rigid pairs
    are many) certify as all pairs do: the same samples and certified clearance."""
    table, _ = certificate_parts(problem)
    rng = np.random.default_rng(17)
    lower = np.maximum(problem.kinematics.lower, -2)
    upper = np.minimum(problem.kinematics.upper, 2)
    q0 = rng.uniform(lower, upper, size=problem.n_dof)
    X = np.linspace(q0, np.clip(q0 + 1.5, lower, upper), 2)
    reference = trajectory_is_safe(X, problem)
    (motion,) = table.motions.values()
    saved = motion.skip_rigid
    try:
        motion.skip_rigid = skip
        again = trajectory_is_safe(X, problem)
    finally:
        motion.skip_rigid = saved
    assert reference.samples > len(X) and again.samples == reference.samples
    assert again.safe == reference.safe
    assert again.certified_clearance == pytest.approx(reference.certified_clearance, abs=1e-9)


def hand_sideways(robot: casplan.Robot) -> tuple[casplan.Problem, np.ndarray]:
    """A PR2 torso + right-arm problem without obstacles and a two-waypoint motion in which the
    shoulder pans the hand sideways."""
    spec = {"robot": {"model": "pr2", "start": [0.1, *JOINT_START]},
            "basic_info": {"n_steps": 2, "manip": "torso+rightarm", "start_fixed": False},
            "costs": [], "init_info": {"type": "stationary"}}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        problem = casplan.compile(spec, robot)
    kin = problem.kinematics
    q0 = np.clip(problem.x_init.reshape(problem.n_steps, -1)[0], kin.lower, kin.upper)
    q1 = q0.copy()
    q1[1] += 0.6
    return problem, np.array([q0, q1])


def box_on_the_path(problem: casplan.Problem, X: np.ndarray):
    """A 10 cm box where the palm is halfway along the motion X."""
    from casplan.scene import Obstacle

    pose = np.eye(4)
    pose[:3, 3] = problem.kinematics.link_transform_numeric("r_gripper_palm_link",
                                                            X.mean(axis=0))[:3, 3]
    return Obstacle("box", "box", size=[0.1, 0.1, 0.1], T_world=pose)


def test_an_obstacle_added_after_a_certificate_is_certified_against(pr2_model) -> None:
    """The motion bounds kept from a certificate without obstacles are not reused once an
    obstacle joins the scene: a box on the hand's path is then found."""
    problem, X = hand_sideways(pr2_model)
    assert trajectory_is_safe(X, problem).safe
    table, _ = certificate_parts(problem)
    problem.collision.add_obstacle(box_on_the_path(problem, X))
    report = trajectory_is_safe(X, problem)
    assert not report.safe and report.first_collision["other"] == "box"
    assert len(table.motions) == 2


def _numpy_floor(ca, cb, la, lb, A, L):
    """The interval floor's closed form as NumPy expressions (the compiled loop's reference)."""
    from casplan.certify.motion import MAX_EXPONENT, TINY_SPEED

    la, lb = np.maximum(la, TINY_SPEED), np.maximum(lb, TINY_SPEED)
    x = A * L
    small = x < 1e-4
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        E = np.exp(np.minimum(x, MAX_EXPONENT))
        Ap = np.where(small, 1.0, A)
        B = Ap * (ca - cb) + la - lb
        root = np.sqrt(B * B + 4.0 * la * lb * E)
        u = np.clip(np.where(B >= 0, (B + root) / (2.0 * la), 2.0 * lb * E / (root - B)), 1.0, E)
        curved = np.minimum(ca - la * (u - 1.0) / Ap, cb - lb * (E / u - 1.0) / Ap)
        ga, gb = la * E, lb * E
        s = np.clip((ca - cb + gb * L) / (ga + gb), 0.0, L)
        straight = np.minimum(ca - ga * s, cb - gb * (L - s))
    return np.where(x > MAX_EXPONENT, -np.inf, np.where(small, straight, curved))


def test_the_compiled_interval_floor_equals_the_closed_form() -> None:
    """Element by element and broadcast as NumPy would: straight (A L < 1e-4), curved, split
    (A L > 30) and unknown (−inf) ends, speeds of 0."""
    rng = np.random.default_rng(2)
    n, K = 50, 9
    ca, cb = rng.uniform(-0.05, 0.3, (n, K)), rng.uniform(-0.05, 0.3, (n, K))
    ca[3, :4] = -np.inf
    la, lb = rng.uniform(0.0, 2.0, (n, K)), rng.uniform(0.0, 2.0, (n, K))
    la[5] = 0.0
    A = rng.choice([0.0, 1e-6, 0.5, 3.0, 80.0], (n, K))
    L = rng.uniform(0.0, 1.0, (n, 1))  # broadcast over the pairs
    got = interval_floor(ca, cb, la, lb, A, L)
    assert got.shape == (n, K)
    np.testing.assert_allclose(got, _numpy_floor(ca, cb, la, lb, A, L), rtol=1e-12, atol=1e-15)
    assert np.isneginf(got).any() and (got > 0).any()


def test_bounding_points_hold_the_vertices_and_are_kept_per_set_of_vertices() -> None:
    from casplan.certify.motion import bounding_points

    rng = np.random.default_rng(2)
    many = rng.normal(size=(40, 3)) @ np.diag([0.3, 0.1, 0.02])  # a flat cloud
    points = bounding_points(many)
    assert points.shape == (8, 3) and not points.flags.writeable
    # the box's corners hold every vertex: each is a convex combination of them
    centre = points.mean(axis=0)
    axes = np.linalg.svd(points - centre)[2]
    extent = np.abs((points - centre) @ axes.T).max(axis=0)
    assert np.all(np.abs((many - centre) @ axes.T) <= extent + 1e-12)
    assert bounding_points(many.copy()) is points  # equal vertices, another array: kept
    turn = np.linalg.qr(rng.normal(size=(3, 3)))[0]  # tilted: its principal box, not its AABB
    tilted = bounding_points(many @ turn.T)
    sides = np.linalg.svd(tilted - tilted.mean(axis=0))[2]
    extent = np.ptp((tilted - tilted.mean(axis=0)) @ sides.T, axis=0)
    assert np.prod(extent) < 0.5 * np.prod(np.ptp(many @ turn.T, axis=0))
    few = rng.normal(size=(5, 3))
    kept = bounding_points(few)
    np.testing.assert_array_equal(kept, few)
    few[0] = 9.0  # the caller's array changes; the kept points do not
    assert kept[0, 0] != 9.0
    np.testing.assert_array_equal(bounding_points(few)[0], [9.0, 9.0, 9.0])
