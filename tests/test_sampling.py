"""Sampled seeds (:mod:`casplan.sampling`): the compiled kinematics, the approximate posture
check against FCL's distances, RRT-Connect paths, and their use as a solve's starts."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

import casplan
from casplan import data
from casplan.collision.shapes import box_shape, cylinder_shape, sphere_shape
from casplan.initial import polyline
from casplan.sampling import PostureChecker, kernel, sampled_path
from casplan.sampling.bodies import DIRECTIONS, dop_offsets
from casplan.sampling.checker import SELF_TOLERANCE
from casplan.sampling.descent import descent_gap
from casplan.sampling.rrt import segment_free
from casplan.sampling.seed import sampling_box, search_for
from casplan.solving import starts

from .test_waypoints import GOAL, PANDA_ARM, READY, arm_problem

WALL = {"name": "wall", "type": "box", "size": [0.5, 0.04, 0.7],
        "pose": {"xyz": [0.45, 0.2, 0.45]}}
"""A wall across the straight line READY → GOAL (the hand passes through it halfway)."""
TABLE = {"name": "table", "type": "box", "size": [1.2, 1.2, 0.04], "pose": {"xyz": [0.5, 0, -0.03]}}
POST = {"name": "post", "type": "cylinder", "radius": 0.05, "length": 0.8,
        "pose": {"xyz": [0.3, -0.35, 0.4]}}
MANIPS = {"panda": PANDA_ARM, "ur5": "manipulator", "fetch": "arm_with_torso"}
OTHER_JOINTS = {"panda": {"base_x": 0.05, "base_yaw": 0.4}, "ur5": {"base_y": -0.05},
                "fetch": {"base_x": 0.05, "base_yaw": -0.5}}
"""DOFs outside the group (the base) set away from zero: the compiled chain must read them."""


def _problem(robot: casplan.Robot, manip: str, start, goal, obstacles: list[dict]
             ) -> casplan.Problem:
    return arm_problem(robot, manip, start, goal, obstacles, n_steps=12)


@pytest.fixture(scope="module", autouse=True)
def compiled_loops() -> None:
    """The searches here have time limits: the compiled loops are compiled (or loaded from
    numba's cache) first, as ``casplan bench`` does — cold, that takes ~30 s, and inside a
    search's 3 s it would leave none for searching."""
    from casplan.sampling.checker import warm_up

    warm_up()


@pytest.fixture(scope="module")
def panda() -> casplan.Robot:
    return casplan.Robot.load(data.robot_urdf("panda"))


@pytest.fixture(scope="module")
def panda_on_wheels() -> casplan.Robot:
    """The Panda on a planar base (x, y, yaw), its arm held at READY."""
    robot = casplan.Robot.load(data.robot_urdf("panda"), base="planar")
    robot.set_joint_values(dict(zip(robot.kinematics(PANDA_ARM).dofs, READY, strict=True)))
    return robot


@pytest.fixture(scope="module")
def walled(panda) -> casplan.Problem:
    return _problem(panda, PANDA_ARM, READY, GOAL, [WALL, TABLE, POST])


def _robot_problem(name: str) -> casplan.Problem:
    robot = casplan.Robot.load(data.robot_urdf(name))
    robot.set_joint_values(OTHER_JOINTS[name])
    kin = robot.kinematics(MANIPS[name])
    lower, upper = np.clip(kin.lower, -np.pi, np.pi), np.clip(kin.upper, -np.pi, np.pi)
    middle = list((lower + upper) / 2)
    return _problem(robot, MANIPS[name], middle, middle, [TABLE, POST])


def _postures(problem: casplan.Problem, count: int, seed: int) -> np.ndarray:
    lower, upper = sampling_box(problem, np.asarray(problem.start, float))
    return np.random.default_rng(seed).uniform(lower, upper, (count, problem.n_dof))


def _fcl_distances(problem: casplan.Problem, q: np.ndarray) -> tuple[float, float]:
    """(smallest obstacle distance, smallest self distance) at q, capped at 0.2 m."""
    found = problem.collision.contacts_at(q, 0.2)
    obstacle = min([0.2] + [c.distance for c in found if not c.is_self])
    own = min([0.2] + [c.distance for c in found if c.is_self])
    return obstacle, own


@pytest.mark.parametrize("name", ["panda", "ur5", "fetch"])
def test_compiled_kinematics_equal_casadi(name):
    problem = _robot_problem(name)
    checker = PostureChecker(problem)
    assert checker.chain is not None
    Q = _postures(problem, 50, seed=1)
    reference = problem.collision.poser.poses_many(Q, problem.collision.params)
    compiled = np.array([kernel.link_poses(q, checker.chain.arrays()) for q in Q])
    np.testing.assert_allclose(compiled, reference, atol=1e-12)


def test_compiled_kinematics_read_the_joints_outside_the_group():
    """The PR2's right arm hangs from its torso: the torso's value (a parameter) moves it."""
    robot = casplan.Robot.load("pr2")
    robot.set_joint_values({"torso_lift_joint": 0.2, "l_shoulder_pan_joint": 0.5})
    kin = robot.kinematics("right_arm")
    middle = list((np.clip(kin.lower, -np.pi, np.pi) + np.clip(kin.upper, -np.pi, np.pi)) / 2)
    problem = _problem(robot, "right_arm", middle, middle, [TABLE])
    checker = PostureChecker(problem)
    Q = _postures(problem, 20, seed=6)
    reference = problem.collision.poser.poses_many(Q, problem.collision.params)
    compiled = np.array([kernel.link_poses(q, checker.chain.arrays()) for q in Q])
    np.testing.assert_allclose(compiled, reference, atol=1e-12)


@pytest.mark.parametrize(("base", "manip"), [("planar", PANDA_ARM + "+base"),
                                              ("floating", PANDA_ARM + "+floating_base"),
                                              ("floating", PANDA_ARM + "+base")])
def test_compiled_kinematics_move_with_the_base(base, manip):
    """A base among the DOFs is the chain's first joints (prismatic x, y (z), revolute yaw
    (pitch, roll)), those outside the group constants: the poses still equal CasADi's, the
    base's values far from zero."""
    robot = casplan.Robot.load(data.robot_urdf("panda"), base=base)
    if manip.endswith("+base") and base == "floating":  # z, pitch and roll held, not planned
        robot.set_joint_values({"base_z": 0.3, "base_pitch": 0.2, "base_roll": -0.1})
    n_base = 3 if manip.endswith("+base") else 6
    ends = [*READY, *([0.0] * n_base)]
    problem = _problem(robot, manip, ends, ends, [TABLE])
    Q = _postures(problem, 30, seed=8)
    Q[:, 7:] = np.random.default_rng(9).uniform(-2.0, 2.0, (30, n_base))
    checker = PostureChecker(problem)
    reference = problem.collision.poser.poses_many(Q, problem.collision.params)
    compiled = np.array([kernel.link_poses(q, checker.chain.arrays()) for q in Q])
    np.testing.assert_allclose(compiled, reference, atol=1e-12)


def test_a_base_is_sampled_around_a_wall_within_reach_of_its_ends(panda_on_wheels):
    """The base alone drives 2 m past a wall that blocks the straight line: the path leaves
    the line, each of its segments is free, and the base stays within BASE_PAD of the box of
    its start and goal."""
    wall = {"name": "wall", "type": "box", "size": [0.2, 1.2, 1.5],
            "pose": {"xyz": [1.0, 0.0, 0.75]}}
    start, goal = [0.0, 0.0, 0.0], [2.0, 0.0, 0.0]
    problem = _problem(panda_on_wheels, "base", start, goal, [wall])
    found = sampled_path(problem, np.array(goal), time_limit=5.0, seed=3)
    assert found.path is not None and len(found.path) >= 3
    assert np.abs(found.path[:, 1]).max() > 0.6  # around the wall's end, not through it
    lower, upper = sampling_box(problem, np.array(goal))
    np.testing.assert_allclose([lower[0], upper[0], lower[1], upper[1]], [-1, 3, -1, 1])
    assert ((found.path >= lower - 1e-12) & (found.path <= upper + 1e-12)).all()
    checker = PostureChecker(problem)
    for a, b in zip(found.path[:-1], found.path[1:], strict=True):
        steps = int(np.ceil(np.abs(b - a).max() / 0.02)) + 1
        assert checker.free(np.linspace(a, b, steps)).all()


@pytest.mark.parametrize("name", ["panda", "ur5", "fetch"])
def test_the_check_clears_only_what_fcl_clears(name):
    """Free in the approximate check ⇒ FCL finds every obstacle pair apart and no link pair
    deeper than SELF_TOLERANCE; and postures FCL puts 3 cm from every obstacle and 1 cm from
    every checked link pair (some pairs of these arms never part by more than ~2 cm) are nearly
    all free (the check errs toward "not free", but not by much)."""
    problem = _robot_problem(name)
    checker = PostureChecker(problem)
    Q = _postures(problem, 150, seed=2)
    free = checker.free(Q)
    roomy = []
    for q, ok in zip(Q, free, strict=True):
        obstacle, own = _fcl_distances(problem, q)
        if ok:
            assert obstacle >= 0.0 and own >= -SELF_TOLERANCE
        if obstacle >= 0.03 and own >= 0.01:
            roomy.append(ok)
    assert 0.3 < free.mean() < 1.0  # the draw has both kinds
    assert len(roomy) >= 10 and np.mean(roomy) >= 0.9


def test_a_margin_beyond_the_true_clearance_is_never_met(walled):
    """Each test is a lower bound of the distance: against the obstacles alone, a margin 1 mm
    above FCL's smallest obstacle distance makes the posture touch."""
    checked = 0
    for q in _postures(walled, 200, seed=3):
        obstacle, _ = _fcl_distances(walled, q)
        if 0.0 < obstacle < 0.1:
            checker = PostureChecker(walled, margin=obstacle + 1e-3, self_collision=False)
            assert not checker.free(q[None])[0]
            checked += 1
        if checked == 5:
            break
    assert checked == 5


def test_batches_segments_and_single_postures_agree(walled):
    checker = PostureChecker(walled)
    Q = _postures(walled, 64, seed=4)
    free = checker.free(Q)
    single = [not kernel.posture_touching(q, checker.chain.arrays(), checker.solids) for q in Q]
    assert free.tolist() == single
    first = int(np.flatnonzero(~free)[0])
    assert checker.free_prefix(Q) == first
    a, b = np.array(READY), np.array(GOAL)
    steps = int(np.ceil(np.abs(b - a).max() / 0.05))
    done, total = kernel.segment_prefix(a, b, 0.05, checker.chain.arrays(), checker.solids,
                                        np.zeros((0, 7)), 0.0)
    samples = a + (np.arange(1, steps + 1)[:, None] / steps) * (b - a)
    assert total == steps and done == checker.free_prefix(samples) < steps  # the wall


@pytest.mark.parametrize("shape", [box_shape([0.3, 0.1, 0.2]), cylinder_shape(0.1, 0.4),
                                   sphere_shape(0.15)])
def test_a_dop_holds_its_shape_and_underestimates_distances(shape):
    offsets = dop_offsets(shape)
    rng = np.random.default_rng(5)
    inside = rng.uniform(-0.3, 0.3, (4000, 3))
    if shape.kind == "box":
        true = np.abs(inside) - np.asarray(shape.dims) / 2
        outside = np.linalg.norm(np.maximum(true, 0.0), axis=1) + np.minimum(true.max(1), 0.0)
    elif shape.kind == "sphere":
        outside = np.linalg.norm(inside, axis=1) - shape.dims[0]
    else:
        radial = np.linalg.norm(inside[:, :2], axis=1) - shape.dims[0]
        axial = np.abs(inside[:, 2]) - shape.dims[1] / 2
        outside = (np.hypot(np.maximum(radial, 0), np.maximum(axial, 0))
                   + np.minimum(np.maximum(radial, axial), 0.0))
    clearance = (inside @ DIRECTIONS.T - offsets).max(axis=1)  # max_f (u_f · y − h_f)
    assert np.all(clearance <= outside + 1e-12)  # never more than the true distance
    assert np.all(clearance[outside <= 0] <= 1e-12)  # a point of the shape is in its DOP
    if shape.kind == "box":  # a box is its own DOP: exact depth inside, exact off a face
        face = (outside > 0) & ((np.abs(inside) > np.asarray(shape.dims) / 2).sum(1) == 1)
        np.testing.assert_allclose(clearance[face], outside[face], atol=1e-12)
        np.testing.assert_allclose(clearance[outside <= 0], outside[outside <= 0], atol=1e-12)


def test_a_sampled_path_goes_around_the_wall_and_seeds_a_certified_solve(walled):
    goal = np.array(GOAL)
    found = sampled_path(walled, goal, time_limit=5.0, seed=7)
    assert found.path is not None and len(found.path) >= 3  # not the blocked straight line
    np.testing.assert_array_equal(found.path[0], READY)
    np.testing.assert_array_equal(found.path[-1], goal)
    search, ends = search_for(walled, goal), np.array([READY, goal])  # the path's own model
    assert search.near == 0.0  # neither end touches: every sample counts
    for a, b in zip(found.path[:-1], found.path[1:], strict=True):
        assert segment_free(search, ends, a, b)
    lower, upper = sampling_box(walled, goal)
    assert np.all(found.path >= lower) and np.all(found.path <= upper)
    again = sampled_path(walled, goal, time_limit=5.0, seed=7)
    np.testing.assert_array_equal(again.path, found.path)  # a seed repeats its path
    result = casplan.solve(walled, x_init=polyline(found.path, walled.n_steps), waypoints=[])
    assert result.success and result.safe


def test_the_search_stops_at_its_time_limit(panda):
    """The hand inside a box at the goal: no path, and the search gives up on time."""
    goal = [0.0, 0.0, 0.0, -0.3, 0.0, 0.5, 0.785]
    hand = panda.kinematics(PANDA_ARM).link_transform_numeric("panda_hand", goal)[:3, 3]
    box = {"name": "box", "type": "box", "size": [0.3, 0.3, 0.3],
           "pose": {"xyz": hand.tolist()}}
    problem = _problem(panda, PANDA_ARM, READY, goal, [box])
    found = sampled_path(problem, np.array(goal), time_limit=0.6)
    assert found.path is None and found.rounds > 0
    assert found.seconds < 0.6 + 0.5


def test_a_read_only_posture_compiles_no_other_variant(walled):
    """A frozen problem's start is read-only: the segment check copies it rather than have
    numba compile a variant for read-only arrays (seconds, inside a search's time, when the
    cache is cold)."""
    search = search_for(walled, np.array(GOAL))
    start = np.asarray(walled.start, float)
    assert not start.flags.writeable
    segment_free(search, np.array([READY, GOAL]), start, np.array(GOAL))
    variants = len(kernel.segment_prefix.signatures)
    frozen = np.array([READY, GOAL])
    frozen.setflags(write=False)
    segment_free(search, frozen, frozen[0], frozen[1])
    assert len(kernel.segment_prefix.signatures) == variants
    PostureChecker(walled, 0.02, ends=frozen)  # the ends' pairs measured at each posture
    variants = len(kernel.pairs_touching.signatures)
    PostureChecker(walled, 0.02, ends=frozen)
    assert len(kernel.pairs_touching.signatures) == variants == 1


def test_the_tree_with_fewer_nodes_extends():
    """(sizes, round) → the tree a round extends: the smaller; the two in turn when equal."""
    for sizes, round_number, tree in (((5, 1), 0, 1), ((1, 5), 1, 0), ((3, 3), 0, 0),
                                      ((3, 3), 1, 1), ((4, 3), 2, 1)):
        assert kernel.extending_tree(np.array(sizes), round_number) == tree


@pytest.mark.parametrize("n_dof", [1, 3, 4, 5, 8, 11])
def test_the_nearest_node_is_the_first_of_the_least_max_norm_gap(n_dof):
    """The tree's node nearest a target in the max norm, the first on ties — ties made by
    nodes repeated later in the tree and by a lattice where many nodes share the gap — as a
    brute-force argmin finds it; nodes past ``size`` are never looked at."""
    rng = np.random.default_rng(n_dof)
    for lattice in (False, True):
        nodes = rng.uniform(-3.0, 3.0, (600, n_dof))
        if lattice:
            nodes = np.round(nodes)  # whole numbers: many nodes at the same gap
        nodes[300:] = nodes[:300]  # each node again, later
        for _ in range(40):
            q = rng.uniform(-3.0, 3.0, n_dof)
            size = int(rng.integers(1, 600))
            gaps = np.abs(nodes[:size] - q).max(axis=1)
            assert kernel._nearest(nodes, size, q) == int(np.argmin(gaps))


def test_a_trapped_tree_gets_the_rounds(panda):
    """The hand boxed in at the goal: the goal's tree cannot grow, so it is the one that keeps
    trying, and the start's tree does not fill the free space meanwhile (with the trees in
    turn it had ~870 nodes after these 2000 rounds)."""
    from casplan.sampling.rrt import LOCAL

    goal = [0.0, 0.0, 0.0, -0.3, 0.0, 0.5, 0.785]
    hand = panda.kinematics(PANDA_ARM).link_transform_numeric("panda_hand", goal)[:3, 3]
    box = {"name": "box", "type": "box", "size": [0.3, 0.3, 0.3],
           "pose": {"xyz": hand.tolist()}}
    problem = _problem(panda, PANDA_ARM, READY, goal, [box])
    search = search_for(problem, np.array(goal))
    nodes = np.zeros((2, 100, problem.n_dof))
    nodes[0, 0], nodes[1, 0] = READY, goal
    parent = np.full((2, 100), -1, dtype=np.int64)
    sizes = np.ones(2, dtype=np.int64)
    kernel.seed_random(0)
    done, a, _ = kernel.rrt_rounds(nodes, parent, sizes, search.lower, search.upper,
                                   search.step, search.resolution, LOCAL, 0, 2000,
                                   search.chain, search.solids, search.near)
    assert (done, a) == (2000, -1)
    assert sizes[1] == 1 and sizes[0] <= 3


def _segment_closest(q: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """(distance from q to the segment a → b, fraction along it of the closest point)."""
    d = b - a
    f = float(np.clip(np.dot(q - a, d) / max(float(np.dot(d, d)), 1e-300), 0.0, 1.0))
    return float(np.linalg.norm(q - (a + f * d))), f


def _off_path(q: np.ndarray, nodes: np.ndarray) -> float:
    """Distance from q to the piecewise-linear path through ``nodes``."""
    return min(_segment_closest(q, a, b)[0] for a, b in itertools.pairwise(nodes))


def _along_path(q: np.ndarray, nodes: np.ndarray) -> float:
    """Arc length along the path through ``nodes`` to q, a posture on it (first segment that
    holds it)."""
    lengths = np.linalg.norm(np.diff(nodes, axis=0), axis=1)
    for k, (a, b) in enumerate(itertools.pairwise(nodes)):
        distance, f = _segment_closest(q, a, b)
        if distance < 1e-12:
            return float(lengths[:k].sum() + f * lengths[k])
    raise AssertionError("not on the path")


def test_a_path_waypoint_is_a_start_through_its_nodes(walled):
    via = np.array([[0.5, -0.5, 0.0, -2.0, 0.0, 1.6, 0.785],
                    [1.0, 0.0, 0.0, -1.8, 0.0, 1.8, 0.785]])
    labels = list(starts(walled, None, [via, via[0]]))
    assert [label for label, _ in labels] == ["straight_line", "path 0", "waypoint 1"]
    led = list(starts(walled, None, [via[0]], lead=[via]))
    assert [label for label, _ in led] == ["path 0", "straight_line", "waypoint 1"]
    np.testing.assert_array_equal(led[0][1], labels[1][1])
    np.testing.assert_array_equal(led[1][1], labels[0][1])
    path = labels[1][1]  # on the path through the nodes, its ways out and in whole
    nodes = np.vstack([READY, via, GOAL])
    assert path.shape == (walled.n_steps, walled.n_dof)
    np.testing.assert_array_equal(path[[0, -1]], nodes[[0, -1]])
    assert max(_off_path(q, nodes) for q in path) < 1e-12
    along = np.array([_along_path(q, nodes) for q in path])
    kept = [int(np.abs(path - q).max(axis=1).argmin()) for q in via]
    for q, row in zip(via, kept, strict=True):
        np.testing.assert_allclose(path[row], q, atol=1e-12)
    for a, b in itertools.pairwise([0, *kept, walled.n_steps - 1]):  # evenly within a part
        gaps = np.diff(along[a:b + 1])
        np.testing.assert_allclose(gaps, gaps.mean())
    with pytest.raises(casplan.SpecError, match=r"init_info.waypoints\[0\]"):
        list(starts(walled, None, [np.zeros((2, 3))]))


def test_a_polyline_spaces_its_rows_evenly_and_keeps_the_ways_out_and_in():
    nodes = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [4.0, 2.0], [4.0, 3.0]])
    rows = polyline(nodes, 7)  # parts 2, 4, 1 long: 2, 3 and 1 of the 6 intervals
    np.testing.assert_allclose(rows, [[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [2.0, 4 / 3],
                                      [8 / 3, 2.0], [4.0, 2.0], [4.0, 3.0]])  # (2, 2) cut
    np.testing.assert_array_equal(rows[[0, -1]], nodes[[0, -1]])
    diagonal = polyline(np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 1.0], [3.0, 1.0], [3.0, 2.0]]), 6)
    middle = 1 + 0.5 * (1 + np.sqrt(2)) / np.sqrt(2)  # half the middle's Euclidean length
    np.testing.assert_allclose(diagonal[3], [middle, middle - 1])
    repeated = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 0.0], [3.0, 1.0], [3.0, 1.0]])
    rows = polyline(repeated, 9)  # two segments, both kept: 6 and 2 of the 8 intervals
    np.testing.assert_allclose(rows[:7, 0], np.arange(7) * 0.5)
    np.testing.assert_allclose(rows[:7, 1], 0.0)
    np.testing.assert_allclose(rows[6:], [[3.0, 0.0], [3.0, 0.5], [3.0, 1.0]])
    np.testing.assert_array_equal(polyline(nodes, 4), nodes[[0, 1, 3, 4]])  # one interval a part
    few = polyline(nodes, 3)  # fewer intervals than parts: the whole path evenly
    np.testing.assert_allclose(few[1], [2.0, 1.5])
    np.testing.assert_allclose(polyline(nodes[:2], 3), [[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    np.testing.assert_allclose(polyline(nodes[:1], 4), np.zeros((4, 2)))
    np.testing.assert_allclose(polyline(np.zeros((3, 2)), 4), np.zeros((4, 2)))
    np.testing.assert_array_equal(polyline(nodes, 1), nodes[:1])


def test_the_benchmark_searches_each_sampled_path_only_when_it_is_needed(walled):
    """``casplan bench``'s sampled starts: one search per start taken, each with its own seed,
    none once the budget (less the solve's reserve) is spent, none when switched off."""
    import time
    from types import SimpleNamespace

    from casplan.bench.runner import Stopwatch, _sampled
    from casplan.bench.settings import BenchSettings
    from casplan.sampling.seed import SOLVE_RESERVE

    problem = SimpleNamespace(goal=GOAL, key="test/walled/0")
    settings = BenchSettings(sampled_paths=3, sampled_path_time=3.0)
    sources: list[str] = []
    watch = Stopwatch()
    lead, paths = _sampled(walled, problem, settings, sources, time.perf_counter() + 30.0,
                           watch)
    assert len(lead) == 1 and len(sources) == 1  # the line is blocked: path 0 leads, at once
    assert sources[0].startswith("sampled path 0") and "before the straight line" in sources[0]
    searched = watch.seconds
    assert searched > 0.0  # the lead's search is on the stopwatch …
    first = next(paths)
    assert len(sources) == 2 and sources[1].startswith("sampled path 1")
    assert watch.seconds > searched  # … and so is each later one, as it is asked for
    second = next(paths)
    assert sources[2].startswith("sampled path 2") and not np.array_equal(first, second)
    assert not np.array_equal(first, lead[0])
    assert next(paths, None) is None
    late = _sampled(walled, problem, settings, sources, time.perf_counter() + SOLVE_RESERVE,
                    Stopwatch())
    assert late[0] == [] and next(late[1], None) is None and len(sources) == 3
    off = _sampled(walled, problem, BenchSettings(sampled_paths=0), sources,
                   time.perf_counter() + 30.0, Stopwatch())
    assert off[0] == [] and next(off[1], None) is None
    open_problem = _problem(walled.robot, PANDA_ARM, READY, GOAL, [TABLE, POST])
    lead, paths = _sampled(open_problem, problem, settings, sources, time.perf_counter() + 30.0,
                           Stopwatch())
    assert lead == [] and len(sources) == 3  # not blocked: nothing searched before asked


def _two_boxes(turn: float, gap: float) -> tuple[np.ndarray, tuple]:
    """Link poses (1, 1, 4, 4) and solids: a 0.2 m cube on a moving link, turned ``turn`` about
    z, its face ``gap`` [m] from the corner edge of a fixed 0.2 m cube turned by 45°."""
    from casplan.sampling.checker import pack_solids

    cube = box_shape([0.2, 0.2, 0.2])
    fixed = np.eye(4)
    c, s = np.cos(np.pi / 4), np.sin(np.pi / 4)
    fixed[:2, :2] = [[c, -s], [s, c]]  # its edge at x = 0.1 √2 points along +x
    moving = np.eye(4)
    c, s = np.cos(turn), np.sin(turn)
    moving[:2, :2] = [[c, -s], [s, c]]
    normal = moving[:3, 0]  # the moving cube's face −x faces the fixed cube
    moving[:3, 3] = np.array([0.1 * np.sqrt(2), 0, 0]) + (0.1 + gap) * normal
    S = pack_solids([(0, np.eye(4), cube), (-1, fixed, cube)])
    return moving[None, None], S.kernel_arrays(np.zeros(1, np.int64), np.ones(1, np.int64),
                                               np.zeros(1))


@pytest.mark.parametrize("turn", [0.0, 0.3])
def test_either_shapes_axes_can_separate_a_pair(turn):
    """A cube's face 1 cm from another's edge: clear — along the moving cube's own face
    normal when it is turned off the fixed cube's 26 directions (0.3 rad) — and touching at
    1 cm overlap."""
    for gap, touching in ((0.01, False), (-0.01, True)):
        T, solids = _two_boxes(turn, gap)
        assert kernel.first_collision(T, solids, False)[0] == touching


def test_the_descent_gap_is_a_tight_lower_bound_where_fixed_axes_are_not():
    """Two boxes at random orientations, 0–3 cm apart by FCL (or overlapping): the descent's
    gap never exceeds the true distance and is within 0.1 mm of it when apart, and is negative
    when they overlap (up to 2 cm); the 26 axes of one box leave more than 5 mm on some."""
    import fcl
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(11)
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    half_a, half_b = np.array([0.2, 0.05, 0.03]), np.array([0.1, 0.1, 0.04])
    points = np.vstack([signs * half_a, signs * half_b])
    offsets_b = dop_offsets(box_shape(2 * half_b))
    loose = apart = overlapping = 0
    while apart < 40 or overlapping < 10:
        R, t = Rotation.random(random_state=rng).as_matrix(), rng.uniform(-0.3, 0.3, 3)
        request = fcl.DistanceRequest(enable_signed_distance=True)
        true = fcl.distance(fcl.CollisionObject(fcl.Box(*(2 * half_a)), fcl.Transform(R, t)),
                            fcl.CollisionObject(fcl.Box(*(2 * half_b)), fcl.Transform()),
                            request, fcl.DistanceResult())
        if not -0.02 < true < 0.03:
            continue
        apart, overlapping = apart + (true > 0.0), overlapping + (true <= 0.0)
        toward = tuple(t)
        gap = descent_gap(R, t, points, 0, 8, 8, 8, toward, np.inf)
        assert gap <= true + 1e-9
        if true > 0.0:
            assert gap >= true - 1e-4
            fixed = kernel._best_gap(R, t, points, 0, 8, offsets_b, DIRECTIONS, np.inf)
            loose += fixed < true - 5e-3
        else:
            assert gap < 0.0
    assert loose >= 5


def test_pairs_within_the_margin_at_an_end_are_held_only_to_touching(walled, panda):
    """A posture of the straight line 0.5–3 cm from the wall is not free at a 4 cm margin,
    but is with itself among the ends: the pairs closer than the margin there (not all pairs)
    are held to touching (0, link pairs −SELF_TOLERANCE), the rest and the blocks keep theirs,
    and a posture inside the wall still touches; a search from that posture leaves it
    without ``near``."""
    line = np.linspace(READY, GOAL, 60)
    distances = [_fcl_distances(walled, q)[0] for q in line]
    q = next(q for q, d in zip(line, distances, strict=True) if 0.005 < d < 0.03)
    inside = next(q for q, d in zip(line, distances, strict=True) if d < 0.0)
    plain = PostureChecker(walled, margin=0.04)
    relaxed = PostureChecker(walled, margin=0.04, ends=np.array([q, READY]))  # q not last
    assert not plain.free(q[None])[0] and relaxed.free(q[None])[0]
    assert not relaxed.free(inside[None])[0]
    near = kernel.pairs_touching(q, plain.chain.arrays(), plain.solids)
    near |= kernel.pairs_touching(np.array(READY), plain.chain.arrays(), plain.solids)
    before, after = plain.solids[12], relaxed.solids[12]
    floor = np.where(before == 0.04, 0.0, -SELF_TOLERANCE)  # obstacle pairs, link pairs
    assert 0 < near.sum() < len(near) and len(np.unique(floor[near])) == 2
    np.testing.assert_array_equal(after[near], floor[near])
    np.testing.assert_array_equal(after[~near], before[~near])
    np.testing.assert_array_equal(relaxed.solids[16], plain.solids[16])
    from_q = _problem(panda, PANDA_ARM, list(q), GOAL, [WALL, TABLE, POST])
    assert search_for(from_q, np.array(GOAL), 0.04).near == 0.0  # the start does not touch


def test_a_segment_may_leave_a_touching_end_within_near(walled):
    """From a posture inside the wall, samples within ``near`` of it count as free; with
    ``near`` 0 the first sample already touches."""
    checker = PostureChecker(walled)
    a, b = np.array(READY), np.array(GOAL)
    samples = a + np.linspace(0, 1, 81)[:, None] * (b - a)
    bad = np.flatnonzero(~checker.free(samples))
    run = bad[: np.argmax(np.diff(np.append(bad, bad[-1] + 2)) > 1) + 1]  # the first run
    inside = samples[run[len(run) // 2]]
    assert not checker.free(inside[None])[0]
    args = (checker.chain.arrays(), checker.solids)
    assert kernel.segment_prefix(inside, b, 0.02, *args, inside[None], 0.0)[0] == 0
    done, _ = kernel.segment_prefix(inside, b, 0.02, *args, inside[None], 0.1)
    assert done >= int(0.1 / 0.02)


@pytest.fixture(scope="module")
def pr2_in_rubble() -> casplan.Problem:
    """The PR2 planning base, torso and right arm among 80 small boxes: enough pieces to be
    clustered, and every link pair moves (the base moves them all)."""
    robot = casplan.Robot.load("pr2")
    kin = robot.kinematics("rightarm+torso+base")
    rng = np.random.default_rng(11)
    rubble = [{"name": f"stone{k}", "type": "box", "size": [0.08, 0.08, 0.08],
               "pose": {"xyz": [float(v) for v in rng.uniform([-3.0, -3.0, 0.2],
                                                              [3.0, 3.0, 1.8])]}}
              for k in range(80)]
    middle = (np.clip(kin.lower, -np.pi, np.pi) + np.clip(kin.upper, -np.pi, np.pi)) / 2
    middle[-3:] = 0.0
    return _problem(robot, "rightarm+torso+base", middle, middle, rubble)


def _pr2_postures(problem: casplan.Problem, count: int) -> np.ndarray:
    Q = _postures(problem, count, seed=12)
    Q[:, -3:] = np.random.default_rng(13).uniform([-1, -1, -np.pi], [1, 1, np.pi], (count, 3))
    return Q


@pytest.mark.parametrize("margin", [0.0, 0.05])
def test_blocks_skip_only_pairs_that_are_apart(pr2_in_rubble, monkeypatch, margin):
    """Clustered pieces and link-pair blocks answer exactly as every pair tested one by one —
    also with a margin and the pairs within it at some ends held to touching, so that a
    block's pairs have margins of both kinds."""
    from casplan.sampling import blocks
    from casplan.sampling import checker as checker_module

    Q = _pr2_postures(pr2_in_rubble, 300)
    ends = Q[:40] if margin else None
    layered = PostureChecker(pr2_in_rubble, margin, ends=ends)
    free = layered.free(Q)
    if margin:
        assert len(np.unique(layered.solids[12])) == 4  # margin, less the tolerance, 0, −tol
    monkeypatch.setattr(blocks, "CLUSTER_FROM", 10**9)
    monkeypatch.setattr(checker_module, "lay_link_pairs",
                        lambda layout, pairs, owner, sphere: layout.block(pairs))
    flat = PostureChecker(pr2_in_rubble, margin, ends=ends)
    assert len(flat.solids[13]) == 2 < len(layered.solids[13])  # obstacles + links, or many
    assert flat.n_pairs == layered.n_pairs
    np.testing.assert_array_equal(flat.free(Q), free)
    assert 0.1 < free.mean() < 0.9


def test_a_block_is_skipped_by_the_largest_margin_of_its_pairs():
    """Two balls 18 cm apart (their bounding spheres 3.4 cm), one block holding their pair
    twice, held to touching (margin 0) and to 20 cm: the block's spheres are apart by 0 but not
    by 20 cm, so it is not skipped, and the second pair touches; with 3 cm for the second, the
    block is skipped."""
    from casplan.sampling.checker import pack_solids

    ball, other = sphere_shape(0.1), np.eye(4)
    other[0, 3] = 0.38
    pairs, block = np.zeros(2, np.int64), (np.array([2]), np.array([0]), np.array([1]))
    packed = pack_solids([(0, np.eye(4), ball), (-1, other, ball)])
    assert 0.38 - 2 * packed.radius[0] == pytest.approx(0.0336, abs=1e-4)
    for margins, touching in (([0.0, 0.2], True), ([0.0, 0.03], False)):
        solids = packed.kernel_arrays(pairs, pairs + 1, np.array(margins), block)
        assert kernel.first_collision(np.eye(4)[None, None], solids, False)[0] == touching


def test_pairs_the_dofs_do_not_move_are_checked_once(pr2_in_rubble, monkeypatch):
    """Links only the base moves (head, left arm, the base's own) keep their relative pose:
    such pairs clear at the start are left out, and the answers do not change."""
    from casplan.sampling import checker as checker_module

    fewer = PostureChecker(pr2_in_rubble)
    Q = _pr2_postures(pr2_in_rubble, 300)
    monkeypatch.setattr(checker_module, "varying_pairs", lambda pairs, *args: pairs)
    every = PostureChecker(pr2_in_rubble)
    assert fewer.n_pairs < every.n_pairs
    np.testing.assert_array_equal(fewer.free(Q), every.free(Q))


def test_pairs_the_dofs_do_not_move_touching_at_the_start_stay_checked():
    """The base alone moves: every link pair keeps its pose, so the only pairs left are those
    touching at the start — the PR2's left gripper pushed into its base — and they touch at
    every posture."""
    robot = casplan.Robot.load("pr2")
    robot.set_joint_values(dict(zip(robot.kinematics("leftarm").dofs,
                                    [-0.342, 0.764, 1.751, -0.893, -0.731, -0.006, 3.021],
                                    strict=True)))
    problem = _problem(robot, "base", [0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [])
    checker = PostureChecker(problem)
    assert 0 < checker.n_pairs <= 4
    Q = np.random.default_rng(14).uniform([-2, -2, -np.pi], [2, 2, np.pi], (50, 3))
    assert not checker.free(Q).any()


def test_a_spec_asks_for_sampled_starts_after_its_waypoints(panda):
    """``init_info.sampled_paths``: after the straight line through a wide wall fails (the
    goal hand grazes it) and the spec's waypoint too, starts along sampled paths — at most as
    many as asked for, after the waypoints; none without."""
    import time

    from casplan.solving import Budget, spec_starts

    wide = {**WALL, "size": [0.6, 0.04, 0.8], "pose": {"xyz": [0.45, 0.2, 0.4]}}
    spec = _problem(panda, PANDA_ARM, READY, GOAL, [wide, TABLE, POST]).spec.raw.model_dump(
        exclude_none=True)
    spec["init_info"].update(sampled_paths=2, sampled_path_time=3.0, waypoints=[READY])
    problem = casplan.compile(spec, panda)
    result = casplan.solve(problem)
    labels = [a["init"] for a in result.attempts]
    assert labels[0] == "straight_line" and not result.attempts[0]["success"]
    firsts = [k for k in labels if k in ("waypoint 0", "path 1", "path 2", "path 3")]
    assert firsts[:2] == ["waypoint 0", "path 1"]  # the further starts numbered in order
    assert "path 3" not in firsts
    lead, further = spec_starts(problem, None, Budget(None, time.perf_counter()))
    assert lead == []  # the spec's own waypoints come first: nothing leads
    further = further()
    np.testing.assert_array_equal(next(further), READY)  # the waypoint, nothing searched yet
    nodes = next(further)
    assert nodes.ndim == 2 and nodes.shape[1] == 7 and len(list(further)) <= 1
    spec["init_info"]["sampled_paths"] = 0
    result = casplan.solve(casplan.compile(spec, panda))
    assert not [a for a in result.attempts if a["init"].startswith("path")]
    spec["init_info"]["sampled_paths"] = -1
    with pytest.raises(casplan.SpecError, match=r"init_info\.sampled_paths"):
        casplan.compile(spec, panda)


def test_a_blocked_straight_line_follows_the_first_sampled_path(walled, panda):
    """Two thirds of the straight line READY → GOAL run through the wall: a spec without
    waypoints of its own tries its first sampled path before it. Without the wall the line
    leads."""
    from casplan.sampling.seed import blocked

    assert blocked(walled, walled.x_init.reshape(walled.n_steps, walled.n_dof))
    spec = walled.spec.raw.model_dump(exclude_none=True)
    spec["init_info"].update(sampled_paths=2, sampled_path_time=3.0)
    result = casplan.solve(casplan.compile(spec, panda))
    labels = [a["init"] for a in result.attempts]
    assert labels[0] == "path 0" and result.success
    assert labels[1:2] in ([], ["straight_line"])
    open_spec = _problem(panda, PANDA_ARM, READY, GOAL, [TABLE, POST]).spec.raw.model_dump(
        exclude_none=True)
    open_spec["init_info"].update(sampled_paths=2, sampled_path_time=3.0)
    problem = casplan.compile(open_spec, panda)
    assert not blocked(problem, problem.x_init.reshape(problem.n_steps, problem.n_dof))
    assert casplan.solve(problem).attempts[0]["init"] == "straight_line"



def test_penetrating_rows_are_the_penetrating_pairs_of_each_row(walled):
    """Rows through the wall, grazing it, folded into the arm itself and clear of all: the
    pairs of each row (its bounds rule some out unqueried) and the world's link poses
    afterwards are those of asking every row."""
    context = walled.collision
    rng = np.random.default_rng(3)
    ends = [READY, GOAL, np.array([0.3, 0.9, 0.2, -2.9, 2.6, 0.4, -0.6])]
    Q = np.vstack([np.linspace(a, b, 6) for a, b in itertools.pairwise(ends)]
                  + [READY + rng.normal(size=(6, 7)) * 0.4])
    rows = context.penetrating_rows(Q)
    poses = {k: v.copy() for k, v in context.world.link_poses.items()}
    every = [context.penetrating(q) for q in Q]
    assert [[(c.link_a, c.name_b, c.shape_a, c.shape_b, c.distance) for c in row]
            for row in rows] == [[(c.link_a, c.name_b, c.shape_a, c.shape_b, c.distance)
                                  for c in row] for row in every]
    assert 0 < sum(bool(row) for row in rows) < len(Q)
    for link, T in context.world.link_poses.items():
        np.testing.assert_array_equal(poses[link], T)


def test_a_straight_line_through_the_robots_still_body_is_blocked():
    """Blocked: more than BLOCKED_SHARE of the rows penetrate, or any row has a moving link
    penetrating one the DOFs do not move (the base); one row through an obstacle, two moving
    links folding into each other, or a pair with the base only near, is not."""
    from types import SimpleNamespace

    from casplan.collision.context import CollisionContext
    from casplan.collision.pairs import Contact
    from casplan.sampling.seed import BLOCKED_SHARE, blocked

    def contact(distance: float, other: str) -> Contact:
        zero, is_self = np.zeros(3), other != "wall"
        return Contact("hand", other, is_self, 0, 0, distance, zero, zero,
                       np.array([1.0, 0.0, 0.0]), zero, zero if is_self else None)

    def line(found: dict[int, list[Contact]]) -> bool:
        collision = SimpleNamespace(contacts_at=lambda q, margin: found.get(int(q[0]), []),
                                    moving_links=lambda: ["hand", "forearm"])
        collision.penetrating = lambda q: CollisionContext.penetrating(collision, q)
        collision.penetrating_rows = lambda Q: [collision.penetrating(q) for q in Q]
        return blocked(SimpleNamespace(collision=collision), np.arange(10.0)[:, None])

    assert line({3: [contact(-0.01, "base")]})
    assert not line({3: [contact(-0.01, "wall")]})
    assert not line({3: [contact(-0.01, "forearm")]})
    assert not line({3: [contact(0.005, "base"), contact(-0.01, "wall")]})
    over = int(BLOCKED_SHARE * 10) + 1
    assert line({k: [contact(-0.01, "wall")] for k in range(over)})
    assert not line({k: [contact(-0.01, "forearm")] for k in range(over - 1)})


def test_sampled_starts_keep_the_clearance_where_they_can_then_only_avoid_touching(walled,
                                                                                     monkeypatch):
    """Around the wall there is room: the first path's nodes keep CLEARANCE from every
    obstacle (FCL). When the clearance search finds nothing in its CLEARANCE_ROUNDS rounds,
    the same seed searches again at margin 0, without a round limit, for the rest of the time,
    and that path is yielded, pulled taut only where it keeps CLEARANCE."""
    import time

    from casplan.sampling import seed as seed_module

    goal = np.array(GOAL)
    path, found = next(seed_module.sampled_starts(walled, goal, 1, 4.0, seed=3))
    assert len(path) >= 3 and found.path is path
    assert min(_fcl_distances(walled, q)[0] for q in path) >= seed_module.CLEARANCE - 1e-9
    calls = []
    real = seed_module._searched

    def searched(search, start, end, seconds, seed, t0, taut, rounds):
        margin = float(search.solids[12][0])
        calls.append((margin, seconds, seed, float(taut.solids[12][0]), rounds))
        if margin > 0.0:
            time.sleep(0.2)
            return seed_module.SampledPath(None, rounds, 0.2)
        return real(search, start, end, seconds, seed, t0, taut, rounds)

    monkeypatch.setattr(seed_module, "_searched", searched)
    path, _ = next(seed_module.sampled_starts(walled, goal, 1, 4.0, seed=3))
    assert len(path) >= 3
    (m0, s0, k0, t0, r0), (m1, s1, k1, t1, r1) = calls
    assert m0 == seed_module.CLEARANCE and r0 == seed_module.CLEARANCE_ROUNDS
    assert 3.9 < s0 <= 4.0 and m1 == 0.0 and r1 is None
    assert 3.0 < s1 <= 4.0 - 0.2 and k0 == k1 == 3  # the rest of the time
    assert t0 == t1 == seed_module.CLEARANCE  # either path is pulled taut keeping CLEARANCE


def test_a_checker_at_a_smaller_margin_answers_as_one_built_there(walled):
    """``at_margin`` reuses the solids: at 0 (and at 4 cm with the ends held) it answers as a
    checker built at that margin, and a margin above its own is an error."""
    wide = PostureChecker(walled, margin=0.04)
    Q = _postures(walled, 200, seed=21)
    for margin, ends in ((0.0, None), (0.04, Q[:5])):
        fresh = PostureChecker(walled, margin=margin, ends=ends)
        reused = wide.at_margin(margin, ends)
        np.testing.assert_array_equal(reused.free(Q), fresh.free(Q))
        np.testing.assert_array_equal(reused.solids[12], fresh.solids[12])
    assert 0.0 < wide.at_margin(0.0).free(Q).mean() != wide.free(Q).mean()
    with pytest.raises(ValueError, match="above"):
        wide.at_margin(0.05)



def _slider_past_a_wall(width: float = 1.0, x: float = 0.0) -> tuple[tuple, tuple]:
    """(chain, solids) of a 0.1 m cube on two prismatic joints (x, y) [m] and a wall
    ``width`` wide (x) and 4 m long (y) at (x, 0): with the defaults the cube is clear where
    |x| ≥ 0.55 or |y| ≥ 2.05."""
    from casplan.sampling.chain import PRISMATIC, Chain
    from casplan.sampling.checker import pack_solids

    two, wall = np.ones(2), np.eye(4)
    wall[0, 3] = x
    chain = Chain(np.array([0, 1]), np.array([np.eye(4), np.eye(4)]),
                  np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]), np.full(2, PRISMATIC),
                  np.array([0, 1]), two, 0 * two, np.eye(4), np.array([2])).arrays()
    solids = pack_solids([(0, np.eye(4), box_shape([0.1, 0.1, 0.1])),
                          (-1, wall, box_shape([width, 4.0, 0.1]))]).kernel_arrays(
        np.array([0]), np.array([1]), np.zeros(1))
    return chain, solids


def test_a_round_budget_ends_the_search_at_the_same_answer_on_any_machine(monkeypatch):
    """RRT-Connect round the slider's wall: ``max_rounds`` ends a search within that many
    rounds however much time is left, and a search the rounds end (or that finds its path
    first) answers the same every time: the same seed, the same path."""
    from casplan.sampling.rrt import Search, rrt_connect

    chain, solids = _slider_past_a_wall()
    search = Search(chain, solids, np.full(2, -3.0), np.full(2, 3.0), step=0.8,
                    resolution=0.05)
    start, goal = np.array([-1.5, 0.0]), np.array([1.5, 0.0])
    calls = []
    real = kernel.rrt_rounds

    def counted(*args):
        calls.append(args[9])  # the rounds asked for
        return real(*args)

    monkeypatch.setattr(kernel, "rrt_rounds", counted)
    cut = rrt_connect(search, start, goal, 2, 60.0, max_rounds=3)
    assert cut.path is None and cut.rounds == 3 and calls == [3]  # stopped by the rounds
    found = rrt_connect(search, start, goal, 2, 60.0, max_rounds=5000)
    assert found.path is not None and 3 < found.rounds < 5000
    again = rrt_connect(search, start, goal, 2, 60.0, max_rounds=found.rounds)
    assert again.rounds == found.rounds
    np.testing.assert_array_equal(again.path, found.path)
    assert rrt_connect(search, start, goal, 2, 60.0, max_rounds=found.rounds - 1).path is None


def test_partial_shortcuts_pull_a_detour_taut_around_an_obstacle():
    """A detour over the wall's end, (−1.5, 0) → (−1.5, 3) → (1.5, 3) → (1.5, 0) (9 m), that
    node-to-node shortcuts cannot shorten (no two non-adjacent nodes see each other): partial
    shortcuts pull it to within 3 % of the shortest way round the corners (±0.55, 2.05) of
    the wall grown by the cube (5.62 m), every segment free, the ends kept."""
    from casplan.sampling.rrt import shortcut
    from casplan.sampling.taut import partial_shortcuts

    chain, solids = _slider_past_a_wall()
    ends = np.array([[-1.5, 0.0], [1.5, 0.0]])

    def free(a: np.ndarray, b: np.ndarray) -> bool:
        done, steps = kernel.segment_prefix(np.array(a, float), np.array(b, float), 0.01, chain,
                                            solids, ends, 0.0)
        return bool(done == steps)

    def length(path: np.ndarray) -> float:
        return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())

    detour = np.array([ends[0], [-1.5, 3.0], [1.5, 3.0], ends[1]])
    assert length(shortcut(detour, free, np.random.default_rng(0))) == pytest.approx(9.0)
    kernel.seed_random(0)
    taut = partial_shortcuts(detour, 300, 0.04, 4, chain, solids, ends, 0.0)
    shortest = 2 * np.hypot(0.95, 2.05) + 1.1
    assert shortest - 1e-6 < length(taut) < 1.03 * shortest
    np.testing.assert_array_equal(taut[[0, -1]], ends)
    assert all(free(a, b) for a, b in itertools.pairwise(taut))
    kernel.seed_random(0)
    np.testing.assert_array_equal(partial_shortcuts(detour, 0, 0.04, 4, chain, solids, ends, 0.0),
                                  detour)


def test_a_shortcut_segment_is_checked_at_every_refined_sample_and_leaves_a_touching_end():
    """(−1, 0) → (1, 0) at resolution 0.5, refined 4×: 16 samples 0.125 m apart, and a plate
    0.05 m thick that only the first (k = 1, visited last, coarse to fine) touches. Within
    ``near`` of an end a touching posture counts as free: a segment leaving the plate is."""
    from casplan.sampling.kernel import _scratch
    from casplan.sampling.taut import _free

    chain, solids = _slider_past_a_wall(width=0.05, x=-0.875)
    a, b, none = np.array([-1.0, 0.0]), np.array([1.0, 0.0]), np.zeros((0, 2))
    scratch = _scratch(solids)
    assert kernel.posture_touching(np.array([-0.875, 0.0]), chain, solids)
    assert not _free(a, b, 0.5, 4, chain, solids, none, 0.0, scratch)
    assert _free(a, b, 0.5, 2, chain, solids, none, 0.0, scratch)  # 8 samples pass the plate
    leave, out = np.array([-0.93, 0.0]), np.array([-0.5, 0.0])  # samples 0.0215 m apart
    assert not _free(leave, out, 0.1, 4, chain, solids, none, 0.0, scratch)
    assert _free(leave, out, 0.1, 4, chain, solids, leave[None], 0.15, scratch)


def test_a_path_found_touching_is_pulled_taut_only_where_it_keeps_the_margin(walled):
    """A path searched at margin 0 and pulled taut over the CLEARANCE search: every segment
    the partial shortcuts made (both ends new) keeps CLEARANCE; pulled over the search itself
    it ends elsewhere, tighter."""
    import time

    from casplan.sampling import seed as seed_module
    from casplan.sampling.rrt import rrt_connect, shortcut

    start, goal = np.array(READY, float), np.array(GOAL, float)
    ends = np.array([start, goal])
    bare = seed_module.search_for(walled, goal, 0.0)
    kept = seed_module.search_for(walled, goal, seed_module.CLEARANCE)
    loose = seed_module._searched(bare, start, goal, 3.0, 5, time.perf_counter(), kept).path
    tight = seed_module._searched(bare, start, goal, 3.0, 5, time.perf_counter()).path
    planned = rrt_connect(bare, start, goal, 5, 3.0).path
    nodes = shortcut(planned, lambda a, b: segment_free(bare, ends, a, b),
                     np.random.default_rng(5))

    def made(path: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
        new = [np.abs(nodes - q).max(axis=1).min() > 1e-12 for q in path]
        return [(path[k], path[k + 1]) for k in range(len(path) - 1) if new[k] and new[k + 1]]

    assert made(loose) and all(segment_free(kept, ends, a, b) for a, b in made(loose))
    assert not all(segment_free(kept, ends, a, b) for a, b in made(tight))
