"""Waypoint postures for the multi-start, derived from the robot and the scene
(:mod:`casplan.waypoints`), and their lazy use by ``casplan.solve``."""

from __future__ import annotations

import numpy as np
import pytest

import casplan
from casplan import data
from casplan.initial import waypoint_path
from casplan.waypoints import derived_waypoints, path_deficit, ranked_waypoints, yaw_joint

PANDA_ARM = "+".join(f"panda_joint{i}" for i in range(1, 8))
READY = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
GOAL = [1.2, 0.3, 0.0, -1.6, 0.0, 1.9, 0.785]
WALL = {"name": "block", "type": "box", "size": [0.12, 0.12, 0.12],
        "pose": {"xyz": [0.42, 0.28, 0.58]}}
"""A block where the hand is halfway along the straight line READY → GOAL."""


def arm_problem(robot: casplan.Robot, manip: str, start, goal, obstacles: list[dict],
                waypoints: list | None = None, n_steps: int = 10) -> casplan.Problem:
    """A joint-goal problem of ``manip`` among ``obstacles``: joint velocity, collision cost
    (20, 3 cm), a straight-line start and the waypoints given."""
    return casplan.compile({
        "robot": {"urdf": str(robot.urdf_path), "start": list(start)},
        "scene": {"obstacles": obstacles},
        "basic_info": {"n_steps": n_steps, "manip": manip},
        "costs": [{"type": "joint_vel", "params": {"coeffs": [1]}},
                  {"type": "collision", "params": {"coeffs": [20], "dist_pen": [0.03]}}],
        "constraints": [{"type": "joint", "params": {"vals": list(goal)}}],
        "init_info": {"type": "straight_line", "endpoint": list(goal),
                      "waypoints": waypoints or []},
    }, robot)


@pytest.fixture(scope="module")
def panda() -> casplan.Robot:
    return casplan.Robot.load(data.robot_urdf("panda"))


@pytest.mark.parametrize(("name", "manip", "expected"), [
    ("panda", PANDA_ARM, "panda_joint1"),
    ("ur5", "manipulator", "shoulder_pan_joint"),
    ("fetch", "arm_with_torso", "shoulder_pan_joint"),  # not the torso lift before it
])
def test_the_yaw_joint_is_the_first_vertical_revolute_dof(name, manip, expected):
    robot = casplan.Robot.load(data.robot_urdf(name))
    problem = casplan.compile({"robot": {"urdf": str(robot.urdf_path)},
                               "basic_info": {"n_steps": 2, "manip": manip},
                               "costs": [{"type": "joint_vel", "params": {"coeffs": [1]}}],
                               "init_info": {"type": "stationary"}},
                              robot)
    assert problem.dofs[yaw_joint(problem)] == expected


def test_ranked_waypoints_are_free_distinct_and_ranked_by_their_paths(panda):
    """Through the block the straight line collides; the ranked postures are collision-free,
    within the limits, pairwise distinct, ordered by the clearance their paths lack (then
    length), and the best path lacks less than the straight line."""
    problem = arm_problem(panda, PANDA_ARM, READY, GOAL, [WALL])
    goal = np.array(GOAL)
    found = ranked_waypoints(problem, goal, count=4, samples=24, seed=3)
    assert 2 <= len(found) <= 4
    lower, upper = problem.kinematics.lower, problem.kinematics.upper
    for c in found:
        assert np.all(c.q >= lower - 1e-12) and np.all(c.q <= upper + 1e-12)
        assert problem.collision.first_collision(c.q) is None
        assert c.deficit == pytest.approx(path_deficit(problem, c.q, goal))
    keys = [(round(c.deficit, 6), c.length) for c in found]
    assert keys == sorted(keys)
    for i, a in enumerate(found):
        for b in found[i + 1 :]:
            assert np.abs(a.q - b.q).max() > 0.2
    straight = path_deficit(problem, (np.array(READY) + goal) / 2, goal)
    assert straight > 0.05 and found[0].deficit < straight


def test_named_postures_come_first_with_three_yaw_variants(panda):
    """The SRDF's 'ready' with the yaw joint (the Panda's joint 1) at the mean of start and
    goal, at the goal's and at the start's value leads; the ranked postures follow, distinct
    from them."""
    from casplan.waypoints import named_postures

    problem = arm_problem(panda, PANDA_ARM, READY, GOAL, [WALL])
    goal = np.array(GOAL)
    named = named_postures(problem, goal, 4)
    assert [c.source for c in named[:3]] == [f"srdf ready, yaw at the {k}"
                                             for k in ("mean", "goal", "start")]
    assert [c.q[0] for c in named[:3]] == pytest.approx(
        [(READY[0] + GOAL[0]) / 2, GOAL[0], READY[0]])
    assert named[0].q[1:] == pytest.approx(READY[1:])
    for c in named:
        assert problem.collision.first_collision(c.q) is None
    found = derived_waypoints(problem, goal, count=4, samples=24, seed=3)
    assert [c.source for c in found[: len(named)]] == [c.source for c in named]
    rest = found[len(named):]
    assert rest
    for a in rest:
        assert all(np.abs(a.q - b.q).max() > 0.2 for b in named)


def test_srdf_postures_and_their_yaw_variants_are_candidates(panda):
    from casplan.waypoints import candidates

    problem = arm_problem(panda, PANDA_ARM, READY, GOAL, [])
    found = dict(candidates(problem, np.array(GOAL), samples=0, seed=0))
    assert {"srdf ready", "srdf ready, yaw at the mean", "srdf extended"} <= set(found)
    assert found["srdf ready, yaw at the mean"][0] == pytest.approx((READY[0] + GOAL[0]) / 2)
    assert found["srdf ready"][1:] == pytest.approx(READY[1:])


def test_a_callable_waypoint_source_is_asked_only_when_the_first_start_fails(panda):
    calls: list[int] = []

    def source() -> list:
        calls.append(1)
        return [np.array(READY)]

    free = arm_problem(panda, PANDA_ARM, READY, GOAL, [])
    result = casplan.solve(free, waypoints=source)
    assert result.success and calls == [] and len(result.attempts) == 1
    blocked = arm_problem(panda, PANDA_ARM, READY, GOAL, [WALL])
    stop_at_once = casplan.SQPParams(max_iter=1, max_merit_coeff_increases=1)
    result = casplan.solve(blocked, waypoints=source, escalate=0, params=stop_at_once)
    assert not result.attempts[0]["success"]  # one step cannot clear the block
    assert calls == [1] and [a["init"] for a in result.attempts][1:] == ["waypoint 0"]


def test_a_solve_without_its_check_stops_at_the_first_feasible_start(panda):
    """check=False (the caller certifies elsewhere): no waypoint start is tried after a
    feasible one, and nothing is called a success before a check is recorded."""
    from casplan.check import trajectory_is_safe
    from casplan.solving import record_check

    calls: list[int] = []

    def source() -> list:
        calls.append(1)
        return [np.array(READY)]

    free = arm_problem(panda, PANDA_ARM, READY, GOAL, [])
    result = casplan.solve(free, waypoints=source, check=False)
    assert result.feasible and result.safe is None and not result.success
    assert calls == [] and len(result.attempts) == 1 and "check" not in result.timings
    record_check(result, trajectory_is_safe(result.trajectory, free), 0.01)
    assert result.success and result.attempts[-1]["success"] is True


def test_waypoint_paths_put_the_posture_in_the_middle():
    path = waypoint_path(np.zeros(2), np.ones(2), np.array([2.0, 0.0]), 5)
    assert path[2] == pytest.approx([1.0, 1.0]) and path[-1] == pytest.approx([2.0, 0.0])
