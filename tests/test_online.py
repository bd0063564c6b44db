"""Online replanning on tesseract's gantry workcell: safety, no rebuilding, bad input, blocking."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from casplan.online import OnlineInputError, OnlineSettings, Replanner
from casplan.online.collision import FastCollisionRows
from casplan.online.laws import MotionLaw
from casplan.online.quality import dense_clearance, sum_dq2
from casplan.online.scenes import (
    HUMAN,
    START,
    TARGET_Q,
    benchmark_problem,
    load_workcell,
    target_pose,
    translation,
)
from casplan.status import Status

LAW = MotionLaw("x: 0.5 + 0.3*sin(0.3*i), y: 0")


@pytest.fixture(scope="module")
def workcell():
    return load_workcell()  # casplan ships the scene (casplan/data/scenes/)


def _human(replanner: Replanner, offset) -> None:
    replanner.update_obstacle(HUMAN, translation(np.array([3.0, 4.0, 0.0]) + offset))


def test_workcell_forward_kinematics_match_the_reference(workcell):
    robot, human = workcell
    kin = robot.kinematics("manipulator")
    for q, tool0, base in ((START, (0.201, 1.860, 0.545), (0.200, 0.920, 2.000)),
                           (TARGET_Q, (5.703, 4.860, 0.545), (5.702, 3.920, 2.000))):
        np.testing.assert_allclose(kin.link_transform_numeric("tool0", q)[:3, 3], tool0,
                                   atol=1e-3)
        np.testing.assert_allclose(kin.link_transform_numeric("base_link", q)[:3, 3], base,
                                   atol=1e-3)
    assert (human.radius, human.length) == (0.5, 2.0)
    np.testing.assert_allclose(human.T_world[:3, 3], [3.0, 4.0, 0.0])
    assert "human_estop_zone" not in robot.link_names
    assert target_pose(robot)[0] == pytest.approx([5.703, 4.860, 0.545], abs=1e-3)


def test_twenty_ticks_keep_dense_clearance_without_rebuilding(workcell):
    problem = benchmark_problem("continuous", workcell=workcell)
    replanner = Replanner(problem)
    first = replanner.step()
    assert first.full_solve and first.feasible
    parts = (replanner.rows, replanner.sqp, replanner.sqp.model, replanner.backend,
             replanner.backend._solver, problem.collision.world, replanner.rows.collision[0])
    for i in range(20):
        _human(replanner, LAW.offset(i))
        tick = replanner.step()
        assert tick.status in (Status.CONVERGED, Status.ITERATION_LIMIT), tick.message
        clearance = dense_clearance(problem, tick.trajectory, [HUMAN])
        assert clearance.distance >= 0.0, (i, clearance)
        now = (replanner.rows, replanner.sqp, replanner.sqp.model, replanner.backend,
               replanner.backend._solver, problem.collision.world, replanner.rows.collision[0])
        assert all(a is b for a, b in zip(now, parts, strict=True)), "a tick rebuilt a part"
    assert replanner.backend.setups == 1
    assert replanner.rows.collision[0].stats["closed_form"] > 0


def test_fast_rows_decline_a_collision_term_limited_to_some_links(workcell):
    """Such a term's self pairs are only those between two listed links, which the fast rows
    (a moving link against every other) would not reproduce: the block evaluates itself."""
    problem = benchmark_problem("discrete", workcell=workcell)
    block = next(b for b in problem.blocks if FastCollisionRows.supports(b))
    limited = copy.copy(block)
    limited.pair_links = tuple(block.jacobians.links[:2])
    assert not FastCollisionRows.supports(limited)


def test_fast_collision_rows_equal_the_block_rows(workcell):
    problem = benchmark_problem("discrete", workcell=workcell)
    block = next(b for b in problem.blocks if FastCollisionRows.supports(b))
    fast = FastCollisionRows(block, problem.kinematics)
    rng = np.random.default_rng(2)
    x0 = problem.x_init.ravel()
    for scale in (0.0, 0.05, 0.2):
        x = x0 + rng.normal(0.0, scale, x0.size)
        want_v, want_j = block.evaluate(x)
        got_v, got_j = fast.evaluate(x)
        np.testing.assert_allclose(got_v, want_v, atol=2e-4)  # FCL's GJK on cylinders: ~1e-4
        np.testing.assert_allclose(got_j, want_j, atol=5e-3)


def test_rejected_inputs_keep_the_last_good_trajectory(workcell):
    problem = benchmark_problem("continuous", workcell=workcell)
    replanner = Replanner(problem)
    replanner.step()
    good = replanner.trajectory.copy()
    bad_pose = np.eye(4)
    bad_pose[0, 3] = np.nan
    cases = [(lambda: replanner.update_obstacle("humn", np.eye(4)), "unknown obstacle"),
             (lambda: replanner.update_obstacle(HUMAN, bad_pose), "finite"),
             (lambda: replanner.step(current_state=np.full(8, 50.0)), "outside its limits"),
             (lambda: replanner.step(current_state=[0.0, 0.0]), "expected 8 finite values")]
    for action, words in cases:
        with pytest.raises(OnlineInputError, match=words):
            action()
        assert replanner.status == Status.INVALID_INPUT
        assert "keeps its last good trajectory" in replanner.message
        np.testing.assert_array_equal(replanner.trajectory, good)
    np.testing.assert_allclose(problem.scene[HUMAN].T_world[:3, 3], [3.0, 4.0, 0.0])
    tick = replanner.step()
    assert tick.status != Status.INVALID_INPUT and replanner.status == tick.status


def test_a_blocked_goal_keeps_clearance_and_says_blocked(workcell):
    problem = benchmark_problem("continuous", workcell=workcell)
    replanner = Replanner(problem)
    replanner.step()
    goal = np.array(target_pose(workcell[0])[0])
    replanner.update_obstacle(HUMAN, translation([goal[0], goal[1], 0.0]))
    tick = replanner.step()
    for _ in range(5):
        if tick.status == Status.BLOCKED:
            break
        tick = replanner.step()
    assert tick.status == Status.BLOCKED, tick.message
    assert tick.goal_violation > replanner.settings.tolerance
    assert dense_clearance(problem, tick.trajectory, [HUMAN]).distance >= 0.0
    _human(replanner, [0.0, 0.0, 0.0])  # gone: the goal is reached again
    for _ in range(40):
        tick = replanner.step()
        if tick.status != Status.BLOCKED and tick.goal_violation <= 0.01:
            break
    assert tick.status != Status.BLOCKED and tick.goal_violation <= 0.01, tick.message
    assert dense_clearance(problem, tick.trajectory, [HUMAN]).distance >= 0.0


def test_time_shift_drops_the_executed_waypoint(workcell):
    problem = benchmark_problem("continuous", workcell=workcell)
    replanner = Replanner(problem, OnlineSettings(shift=True))
    plan = replanner.step().trajectory
    tick = replanner.step(current_state=plan[1])
    np.testing.assert_allclose(tick.trajectory[0], plan[1], atol=1e-3)
    np.testing.assert_allclose(replanner.rows.parameter("start"), plan[1])
    assert tick.trajectory.shape == plan.shape


@pytest.mark.filterwarnings("ignore::casplan.problem.NoCollisionTermWarning")
def test_no_collision_mode_ignores_the_human(workcell):
    problem = benchmark_problem("none", workcell=workcell)
    replanner = Replanner(problem)
    first = replanner.step()
    assert not replanner.rows.collision
    for i in range(5):
        _human(replanner, LAW.offset(i))
        tick = replanner.step()
        assert tick.feasible
        assert sum_dq2(tick.trajectory) <= sum_dq2(first.trajectory) * (1 + 1e-6)
    assert dense_clearance(problem, tick.trajectory, [HUMAN]).distance < 0.0


def test_stride_checks_every_nth_segment(workcell):
    full = benchmark_problem("continuous", workcell=workcell)
    sparse = benchmark_problem("continuous", stride=2, workcell=workcell)
    slots = {p: [s for b in p.blocks if FastCollisionRows.supports(b) for s in b.slots]
             for p in (full, sparse)}
    swept = {p: [(s.step, s.step1) for s in v if s.kind == "swept"] for p, v in slots.items()}
    assert swept[full] == [(t, t + 1) for t in range(11)]
    assert swept[sparse] == [(t, t + 1) for t in range(0, 11, 2)]


@pytest.mark.filterwarnings("ignore::casplan.problem.NoCollisionTermWarning")
def test_joint_pos_constraint_follows_its_parameter(workcell):
    problem = benchmark_problem("none", workcell=workcell)
    term = next(t for t in problem.terms if t.name == "home_position")
    assert term.role == "constraint" and problem.linear_A.shape[0] == 0  # penalized, not hard
    from casplan.online.rows import OnlineRows

    rows = OnlineRows(problem)
    x = problem.x_init.ravel().copy()
    before = rows.evaluate(x)[0]
    rows.set_parameter("start", np.full(8, 0.1))
    after = rows.evaluate(x)[0]
    changed = np.flatnonzero(np.abs(after - before) > 1e-12)
    assert changed.size == 8 and np.allclose(after[changed] - before[changed], -0.1)
    with pytest.raises(Exception, match="expected 8 values"):
        rows.set_parameter("start", [1.0])


def test_bench_online_writes_every_mode_figure(workcell, tmp_path, capsys):
    import json

    from casplan.bench.online import main

    out = tmp_path / "online.json"
    assert main(["--ticks", "3", "--modes", "continuous,none", "--settle", "2", "--json",
                 str(out)]) == 0
    data = json.loads(out.read_text())
    assert data["benchmark"] == "online" and data["ticks"] == 3
    for mode in ("continuous", "none"):
        row = data["modes"][mode]
        for key in ("median_ms", "p95_ms", "hz", "min_dense_clearance_m", "max_violation",
                    "sum_dq2"):
            assert isinstance(row[key], float), (mode, key)
        assert row["hz"] == pytest.approx(1000.0 / row["mean_ms"])
    assert data["modes"]["continuous"]["min_dense_clearance_m"] >= 0.0
    assert data["modes"]["none"]["min_dense_clearance_m"] < 0.0  # no collision term
    printed = capsys.readouterr().out
    assert "continuous" in printed and "tesseract" in printed


def test_bench_online_refuses_an_unsafe_law(capsys):
    from casplan.bench.online import main
    from casplan.online.laws import LawError

    with pytest.raises(LawError, match="--human-law"):
        main(["--human-law", "x: __import__('os')"])


def test_live_view_follows_the_replanner(workcell):
    pytest.importorskip("viser")
    from casplan.viewer.online import LiveView

    problem = benchmark_problem("continuous", workcell=workcell)
    replanner = Replanner(problem)
    view = LiveView(replanner, port=0, out=None)
    try:
        view.update(replanner.step())
        for i in range(3):
            _human(replanner, LAW.offset(i))
            tick = replanner.step()
            view.update(tick, tick.trajectory[i], clearance=0.1)
        names = set(view.node_names())
        for name in ("/robot/link_6", "/scene/human", "/trajectory/ee_path",
                     "/trajectory/ghosts/robot_estop_zone/visual_0", "/contacts/points"):
            assert name in names, name
        human = view.server.scene.get_handle_by_name("/scene/human")
        np.testing.assert_allclose(human.position, problem.scene[HUMAN].T_world[:3, 3])
        ghosts = view.server.scene.get_handle_by_name(
            "/trajectory/ghosts/robot_estop_zone/visual_0")
        assert len(ghosts.batched_positions) == problem.n_steps
        assert "tick 3" in view.status.content and "robot_estop_zone" in view.status.content
        assert len(view.plot.data[0]) == 4
    finally:
        view.close()


def test_a_fixed_start_follows_the_current_state(workcell):
    import copy

    from casplan.compiler import compile as compile_problem
    from casplan.online.scenes import benchmark_spec

    robot, human = workcell
    robot.set_joint_values(START, "manipulator")
    spec = benchmark_spec(robot, "continuous")
    spec["basic_info"]["start_fixed"] = True
    spec["constraints"] = [c for c in spec["constraints"] if c["type"] != "joint_pos"]
    from casplan.scene import Scene

    problem = compile_problem(spec, robot, Scene([copy.deepcopy(human)]))
    replanner = Replanner(problem, OnlineSettings(shift=True))
    plan = replanner.step().trajectory
    tick = replanner.step(current_state=plan[1])
    np.testing.assert_array_equal(tick.trajectory[0], plan[1])
    assert tick.feasible
