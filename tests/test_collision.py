"""The collision term in problems: pushing a path clear, the safety check, ACM edits, roles."""

from __future__ import annotations

import copy

import numpy as np
import pytest

import casplan
from casplan import SpecError, StartInCollisionWarning
from casplan.check import collision_world, trajectory_is_safe

from .conftest import JOINT_START, JOINT_TARGET, SPECS

TABLE = {
    "name": "table",
    "type": "box",
    "size": [1.7, 1.1, 0.02],
    "pose": {"xyz": [1.1, 0.0, 0.635], "wxyz": [1, 0, 0, 0]},
}


def _spec(obstacles, costs=None, constraints=None, n_steps=10, torso=0.3, init=None):
    return {
        "robot": {
            "model": "pr2",
            "start": JOINT_START,
            "joint_values": {"torso_lift_joint": torso},
        },
        "scene": {"obstacles": obstacles},
        "basic_info": {"n_steps": n_steps, "manip": "rightarm"},
        "costs": costs
        if costs is not None
        else [
            {"type": "joint_vel", "params": {"coeffs": [1]}},
            {"type": "collision", "params": {"coeffs": [20], "dist_pen": [0.025]}},
        ],
        "constraints": constraints
        if constraints is not None
        else [{"type": "joint", "params": {"vals": JOINT_TARGET}}],
        "init_info": init or {"type": "straight_line", "endpoint": JOINT_TARGET},
    }


def _midway_box(size=(0.12, 0.12, 0.12)) -> dict:
    """A box around the gripper at the middle of the straight-line path."""
    robot = casplan.Robot.load("pr2")
    robot.set_joint_values([0.3], ["torso_lift_joint"])
    mid = (np.asarray(JOINT_START) + np.asarray(JOINT_TARGET)) / 2
    T = robot.kinematics("rightarm").link_transform_numeric("r_wrist_roll_link", mid)
    return {
        "name": "block",
        "type": "box",
        "size": list(size),
        "pose": {"xyz": T[:3, 3].tolist(), "wxyz": [1, 0, 0, 0]},
    }


def test_tutorial_with_table_is_solved_and_safe():
    result = casplan.solve(casplan.compile(SPECS / "pr2_arm_to_joint_target_table.yaml"))
    assert result.converged and result.safe and result.success
    assert result.safety["min_clearance"] > 0


def test_a_straight_line_through_a_box_is_pushed_clear():
    problem = casplan.compile(_spec([_midway_box()]))
    assert not trajectory_is_safe(problem.x_init, problem).safe
    result = casplan.solve(problem)
    assert result.safe, result.safety
    assert result.success


def test_safety_check_catches_tunnelling_through_a_thin_wall(pr2):
    """Two waypoints on either side of a 1 cm wall: both collision-free, the motion is not."""
    kin = pr2.kinematics("rightarm")
    a, b = np.asarray(JOINT_START), np.asarray(JOINT_TARGET)
    pa = kin.link_transform_numeric("r_gripper_tool_frame", a)[:3, 3]
    pb = kin.link_transform_numeric("r_gripper_tool_frame", b)[:3, 3]
    mid = (pa + pb) / 2
    wall = {
        "name": "wall",
        "type": "box",
        "size": [0.01, 0.3, 0.3],
        "pose": {"xyz": mid.tolist(), "wxyz": [1, 0, 0, 0]},
    }
    assert min(pa[0], pb[0]) < mid[0] < max(pa[0], pb[0])
    spec = _spec([wall], costs=[], torso=0.0, n_steps=2)
    problem = casplan.compile(spec, pr2)
    world = collision_world(problem)
    for q in (a, b):
        poses = world.poses_at(q, "rightarm")
        assert world.first_collision(poses, self_collision=False) is None
    report = trajectory_is_safe(np.vstack([a, b]), problem)
    assert not report.safe
    assert report.first_collision["other"] == "wall"
    assert report.first_collision["depth"] > 0


def test_collision_as_a_constraint_counts_violations():
    spec = _spec(
        [_midway_box()],
        costs=[{"type": "joint_vel", "params": {"coeffs": [1]}}],
        constraints=[
            {"type": "joint", "params": {"vals": JOINT_TARGET}},
            {"type": "collision", "params": {"coeffs": [1], "dist_pen": [0.02]}},
        ],
    )
    problem = casplan.compile(spec)
    assert "collision" in {t.type for t in problem.terms if t.role == "constraint"}
    result = casplan.solve(problem)
    assert "collision" in result.violations
    assert result.success == (result.violations["collision"] <= 1e-4 and result.safe)
    assert result.safe


def test_start_in_collision_is_reported_by_name_and_depth():
    robot = casplan.Robot.load("pr2")
    robot.set_joint_values([0.3], ["torso_lift_joint"])
    T = robot.kinematics("rightarm").link_transform_numeric("r_forearm_link", JOINT_START)
    blob = {"name": "blob", "type": "sphere", "radius": 0.05, "pose": {"xyz": T[:3, 3].tolist()}}
    message = r"start is in collision: r_\w+ vs blob, depth \d"
    with pytest.warns(StartInCollisionWarning, match=message):
        problem = casplan.compile(_spec([blob]))
    result = casplan.solve(problem)
    assert result.safe is False and not result.success


def test_acm_edits_from_the_spec(request_dict):
    spec = _spec([TABLE])
    spec["robot"]["allow_collisions"] = [["r_forearm_link", "tabel"]]
    with pytest.raises(SpecError) as err:
        casplan.compile(spec)
    assert err.value.path == "robot.allow_collisions[0]"
    spec["robot"]["allow_collisions"] = [["r_elbow_flex_link", "base_link"]]
    problem = casplan.compile(spec)
    assert problem.collision.world.acm.is_allowed("base_link", "r_elbow_flex_link")


def test_multi_init_records_the_attempts():
    problem = casplan.compile(_spec([_midway_box((0.3, 0.3, 0.3))]))
    waypoint = [-0.5, 0.8, -1.5, -1.2, -1.0, -1.0, 3.0]
    result = casplan.solve(problem, waypoints=[waypoint])
    labels = [a["init"] for a in result.attempts]
    assert labels[0] == "straight_line"
    assert set(labels) <= {"straight_line", "straight_line (collision ×10)",
                           "straight_line (collision ×100)", "waypoint 0",
                           "waypoint 0 (collision ×10)", "waypoint 0 (collision ×100)"}
    assert result.init == labels[-1]
    assert not any(a["success"] for a in result.attempts[:-1])
    for a in result.attempts:
        if "×" in a["init"]:
            assert a["safe"] is not None  # an escalation follows an unsafe attempt


def test_escalation_restores_weights_and_sweeps():
    problem = casplan.compile(_spec([_midway_box((0.3, 0.3, 0.3))]))
    block = problem.blocks[1]
    weights = block.weights.copy()
    casplan.solve(problem, waypoints=[], escalate=2)
    np.testing.assert_array_equal(block.weights, weights)
    assert block.max_sweep_step == float("inf")


def test_collision_coeff_lengths_follow_the_steps_rule():
    spec = _spec([TABLE])
    spec["costs"][1]["params"]["coeffs"] = [20, 20, 20]
    with pytest.raises(SpecError) as err:
        casplan.compile(spec)
    assert err.value.path == "costs[1].params.coeffs"
    assert "one per timestep" in str(err.value)
    spec = copy.deepcopy(_spec([TABLE]))
    spec["costs"][1]["params"]["coeffs"] = [20.0] * 10
    casplan.compile(spec)


def test_sphere_model_and_convex_pieces_work_in_problems(tmp_path, monkeypatch):
    """The three geometry models: hulls (the other tests), spheres, convex pieces per link."""
    from casplan import data
    from casplan.bench.mbm import load_mbm, problem_spec

    urdf = data.robot_urdf("panda")
    mbm = load_mbm(data.mbm_file("panda"))
    robot = casplan.Robot.load(urdf)
    spec = problem_spec(mbm.problems["bookshelf_small"][0], mbm, urdf, robot)
    spec["robot"]["collision_urdf"] = str(data.robot_urdf("panda", "_spherized"))
    problem = casplan.compile(spec, robot)
    kinds = {s.kind for shapes in problem.collision.world.shapes.values()
             for s in shapes}
    assert kinds == {"sphere"}
    values, _ = problem.evaluate(problem.x_init.ravel())
    assert np.isfinite(values).all()
    assert trajectory_is_safe(np.array([problem.start]), problem).safe

    monkeypatch.setenv("CASPLAN_CACHE_DIR", str(tmp_path))
    spec = casplan.load_spec(SPECS / "pr2_arm_to_joint_target_table.yaml").to_dict()
    spec["robot"]["collision_per_link"] = {"base_link": "pieces"}
    problem = casplan.compile(spec)
    assert len(problem.collision.world.shapes["base_link"]) > 1
    result = casplan.solve(problem)
    assert result.success


def test_a_penetrating_waypoint_tells_a_start_unsafe_without_the_search(pr2):
    """The straight line through a block penetrates at its middle waypoint: the first such
    waypoint is the report (its deepest pair, waypoints_only); no waypoint deeper than the
    tolerance gives None, left to the certificate; the certificate's own report is not
    waypoints_only."""
    from casplan.check import penetrating_waypoint

    problem = casplan.compile(_spec([_midway_box()]), pr2)
    traj = problem.x_init.reshape(problem.n_steps, problem.n_dof)
    report = penetrating_waypoint(traj, problem)
    assert report is not None and not report.safe and report.waypoints_only
    t = report.first_collision["segment"]
    assert report.samples == t + 1 and report.first_collision["depth"] > 0
    depths = [problem.collision.first_collision(q) for q in traj]
    assert all(c is None for c in depths[:t]) and depths[t] is not None
    assert report.first_collision["depth"] == pytest.approx(-depths[t].distance)
    assert report.first_collision["other"] == "block"
    assert penetrating_waypoint(traj[:1], problem) is None  # the start is clear
    deepest = max(-c.distance for c in depths if c is not None)
    assert penetrating_waypoint(traj, problem, tolerance=deepest + 1e-4) is None
    shallow = penetrating_waypoint(traj, problem, tolerance=-depths[t].distance - 1e-4)
    assert shallow is not None and shallow.first_collision["segment"] == t
    full = trajectory_is_safe(traj, problem)
    assert not full.safe and not full.waypoints_only


def test_a_start_far_in_collision_skips_the_search_unless_it_is_returned(monkeypatch):
    """A big block around the goal's gripper and a collision cost too light to matter: every
    start ends deep in collision (its rows lack more than ESCALATION_MAX_DEFICIT). The
    certificate's search runs only for the result returned, whose report is then the
    search's (earliest contact)."""
    from casplan import check as check_module
    from casplan.solving import ESCALATION_MAX_DEFICIT, collision_deficit

    robot = casplan.Robot.load("pr2")
    robot.set_joint_values([0.3], ["torso_lift_joint"])
    T = robot.kinematics("rightarm").link_transform_numeric("r_wrist_roll_link", JOINT_TARGET)
    block = {"name": "block", "type": "box", "size": [0.3, 0.3, 0.3],
             "pose": {"xyz": T[:3, 3].tolist(), "wxyz": [1, 0, 0, 0]}}
    light = [{"type": "joint_vel", "params": {"coeffs": [1]}},
             {"type": "collision", "params": {"coeffs": [0.1], "dist_pen": [0.025]}}]
    problem = casplan.compile(_spec([block], costs=light), robot)
    searched = []
    real = check_module.trajectory_is_safe

    def counted(traj, prob, *args, **kwargs):
        searched.append(np.array(traj))
        return real(traj, prob, *args, **kwargs)

    monkeypatch.setattr(check_module, "trajectory_is_safe", counted)
    through = (np.asarray(JOINT_START) + np.asarray(JOINT_TARGET)) / 2  # the block's middle
    result = casplan.solve(problem, waypoints=[through], escalate=0)
    assert not result.success and len(result.attempts) == 2
    assert not any(a["safe"] for a in result.attempts)
    assert collision_deficit(problem, result) > ESCALATION_MAX_DEFICIT
    assert len(searched) == 1 and np.array_equal(searched[0], result.trajectory)
    assert not result.safety["waypoints_only"] and result.safety["first_collision"]
