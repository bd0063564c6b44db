"""casplan.ik: restarts with the tutorial's base trick, collision-free answers, IKFailed."""

from __future__ import annotations

import math

import numpy as np
import pytest

import casplan
from casplan import data
from casplan.ik_local import IKOptions, LocalIK, pose_error_function, target_vector
from casplan.ik_search import IKFailed, IKSolver
from casplan.scene import Scene
from casplan.sym import pose_matrix

LINK = "r_gripper_tool_frame"
SIDE = [-1.832, -0.332, -1.011, -1.437, -1.1, -1.9, 3.074]


@pytest.fixture
def pr2():
    robot = casplan.Robot.load("pr2")
    robot.set_joint_values(SIDE, "rightarm")
    robot.set_joint_values([-v for v in SIDE[:1]] + SIDE[1:2] + [-SIDE[2]] + SIDE[3:4]
                           + [-SIDE[4]] + SIDE[5:6] + [-SIDE[6]], "leftarm")
    return robot


def test_the_module_is_callable_and_reaches_the_pose(pr2):
    target = ([0.6, -0.2, 0.8], [1, 0, 0, 0])
    result = casplan.ik(pr2, target, LINK, "rightarm", seed=3)
    T = pr2.kinematics("rightarm").link_transform_numeric(LINK, result.q)
    assert np.linalg.norm(T[:3, 3] - target[0]) <= 1e-3
    assert abs(T[0, 0] - 1.0) < 1e-4 and result.restarts >= 1
    assert casplan.ik.solve_ik is not None and casplan.IKResult is type(result)


def test_pose_error_jacobian_matches_finite_differences(pr2):
    kin = pr2.kinematics("rightarm+torso+base")
    f = pose_error_function(kin, LINK)
    q = np.array([0.2, 0.3, -1.0, -1.2, 0.4, -0.6, 0.5, 0.1, 0.3, -0.2, 0.7])
    target = target_vector(pose_matrix([0.7, 0.1, 0.9], [0.9, 0.1, 0.3, 0.2]))
    p = kin.parameter_values()
    _, J = (np.asarray(a) for a in f(q, p, target))
    h = 1e-6
    numeric = np.column_stack([(np.asarray(f(q + h * e, p, target)[0])
                                - np.asarray(f(q - h * e, p, target)[0])).ravel() / (2 * h)
                               for e in np.eye(q.size)])
    np.testing.assert_allclose(J, numeric, atol=1e-6)


def test_collision_rows_predict_the_distance_change(pr2):
    scene = Scene.load(data.scene_file("table"))
    solver = IKSolver(pr2, LINK, "rightarm", scene)
    local: LocalIK = solver.local
    q = np.array([0.1, 0.9, 0.0, -0.6, 0.0, -0.5, 0.0])  # the forearm near the table
    r, J, contacts = local.collision_rows(q)
    assert contacts, "the posture must have a pair within the margin"
    rng = np.random.default_rng(0)
    step = 1e-4 * rng.standard_normal(q.size)
    r2, _, contacts2 = local.collision_rows(q + step)
    first = {(c.link_a, c.name_b, c.shape_a, c.shape_b): k for k, c in enumerate(contacts)}
    matched = 0
    for k, c in enumerate(contacts2):
        i = first.get((c.link_a, c.name_b, c.shape_a, c.shape_b))
        if i is not None:
            assert abs(r2[k] - (r[i] + J[i] @ step)) < 5e-6
            matched += 1
    assert matched


def test_base_trick_places_the_base_behind_the_target(pr2):
    solver = IKSolver(pr2, LINK, "rightarm+torso+base")
    rng = np.random.default_rng(1)
    target = np.array([0.4, 1.0, 0.9])
    for _ in range(20):
        q = solver.random_start(rng, target)
        x, y, yaw = q[-3:]
        assert -math.pi <= yaw < math.pi
        assert math.isclose(math.hypot(target[0] - x, target[1] - y), 0.5, abs_tol=1e-12)
        assert math.isclose(math.atan2(target[1] - y, target[0] - x), yaw, abs_tol=1e-9)
        assert np.all(np.abs(q[:8]) <= math.pi + 1e-12)
        lo, hi = solver.lower, solver.upper
        assert np.all((q[:8] >= np.clip(lo[:8], -math.pi, math.pi))
                      & (q[:8] <= np.clip(hi[:8], -math.pi, math.pi)))


def test_kitchen_answer_is_collision_free_and_unwrapped(pr2):
    scene = Scene.load(data.scene_file("kitchen"))
    pr2.base_pose = [1.3, 1.2, math.pi]
    target = ([0.4, 1.0, 0.9], [0, 0, 0, 1])
    result = casplan.ik(pr2, target, LINK, "rightarm+torso+base", scene=scene, seed=2)
    solver = IKSolver(pr2, LINK, "rightarm+torso+base", scene)
    assert solver.local.deepest(result.q) is None
    assert abs(result.q[-1] - math.pi) <= math.pi  # the yaw within π of the seed's
    assert result.position_error <= 1e-3 and result.angle_error <= 1e-2
    assert len(result.failures) == result.restarts - 1
    for line in result.why_restarted():
        assert line.startswith("start ") and ("error" in line)


def test_unreachable_target_names_the_closest_miss(pr2):
    with pytest.raises(IKFailed) as caught:
        casplan.ik(pr2, ([3.0, 0.0, 0.8], [1, 0, 0, 0]), LINK, "rightarm", restarts=4)
    err = caught.value
    assert len(err.attempts) == 5 and err.closest is not None
    assert err.closest.position_error > 1.5  # 3 m away: the arm cannot get near
    message = str(err)
    assert "closest miss" in message and "position error" in message and "angle error" in message
    assert f"{err.closest.position_error * 1e3:.2f} mm" in message


def test_a_target_inside_an_obstacle_fails_in_collision(pr2):
    scene = Scene.load(data.scene_file("table"))  # the table top at z 0.625–0.645
    with pytest.raises(IKFailed) as caught:
        casplan.ik(pr2, ([0.7, -0.2, 0.635], [1, 0, 0, 0]), LINK, "rightarm", scene=scene,
                   restarts=3, options=IKOptions(collision_iter=5))
    assert any(a.collision is not None for a in caught.value.attempts)
    assert "vs table" in str(caught.value) or "position error" in str(caught.value)


def test_bad_target_and_weights_are_errors(pr2):
    with pytest.raises(casplan.CasplanError, match="target_pose"):
        casplan.ik(pr2, np.eye(3), LINK, "rightarm")
    with pytest.raises(casplan.CasplanError, match="pos_coeffs"):
        casplan.ik(pr2, ([0.6, 0, 0.8], [1, 0, 0, 0]), LINK, "rightarm", pos_coeffs=[1, 2])
    with pytest.raises(casplan.RobotModelError, match="unknown link"):
        casplan.ik(pr2, ([0.6, 0, 0.8], [1, 0, 0, 0]), "r_gripper_tool_frme", "rightarm")


def test_ik_init_of_a_problem_with_a_base(pr2):
    spec = {
        "basic_info": {"n_steps": 4, "manip": "rightarm+torso+base"},
        "costs": [{"type": "joint_vel", "params": {"coeffs": [1]}}],
        "constraints": [{"type": "pose", "params": {"xyz": [1.5, 0.5, 0.9],
                                                     "wxyz": [1, 0, 0, 0], "link": LINK}}],
        "init_info": {"type": "ik", "link": LINK, "xyz": [1.5, 0.5, 0.9], "wxyz": [1, 0, 0, 0]},
    }
    problem = casplan.compile(spec, pr2)
    end = problem.x_init[-1]
    T = problem.kinematics.link_transform_numeric(LINK, end)
    np.testing.assert_allclose(T[:3, 3], [1.5, 0.5, 0.9], atol=1e-3)
    assert np.allclose(problem.x_init[0], problem.start)


def test_joint_vel_weighs_base_dofs_per_coefficient(pr2):
    """A metre of base travel costs c_x per step², a radian of a joint c_j: per-DOF coeffs."""
    spec = {"basic_info": {"n_steps": 2, "manip": "torso+base", "start_fixed": False},
            "costs": [{"type": "joint_vel", "params": {"coeffs": [1, 4, 4, 0.25]}}],
            "init_info": {"type": "stationary"}}
    problem = casplan.compile(spec, pr2)
    x = np.zeros(8)
    x[4:] = [0.1, 1.0, 1.0, 2.0]  # torso +0.1 m, base (1, 1) m and 2 rad
    r, _ = problem.evaluate(x)
    weights = problem.rows.weights[: len(r)]
    cost = float(np.sum(weights * r[: len(weights)] ** 2))
    assert math.isclose(cost, 1 * 0.1**2 + 4 * 1 + 4 * 1 + 0.25 * 4, rel_tol=1e-9)


def test_solve_unchecked_refuses_a_problem_whose_success_needs_the_check(pr2):
    from casplan.solving import solve_unchecked

    spec = {"robot": {"model": "pr2"}, "basic_info": {"n_steps": 2, "manip": "rightarm"},
            "costs": [{"type": "joint_vel", "params": {"coeffs": [1]}}],
            "init_info": {"type": "stationary"}}
    free = casplan.compile(spec, pr2)
    result = solve_unchecked(free, free.x_init)
    assert result.converged and result.safe is None and result.safety is None
    box = {"name": "b", "type": "box", "size": [0.1, 0.1, 0.1], "pose": {"xyz": [2, 0, 0]}}
    with pytest.warns(UserWarning, match="no collision term"):
        boxed = casplan.compile({**spec, "scene": {"obstacles": [box]}}, pr2)
    with pytest.raises(ValueError, match="certifies"):
        solve_unchecked(boxed, boxed.x_init)
    with pytest.raises(casplan.SpecError, match="x_init"):
        solve_unchecked(free, np.zeros(3))


def test_the_ik_init_uses_the_problems_collision_world(pr2, monkeypatch):
    """An ``ik`` init with a base plans against the problem's own FCL world: one is built."""
    import casplan.collision.context as context_module

    built = []

    class Counted(context_module.CollisionWorld):
        def __init__(self, *args, **kwargs):
            built.append(1)
            super().__init__(*args, **kwargs)

    monkeypatch.setattr(context_module, "CollisionWorld", Counted)
    scene = Scene.load(data.scene_file("kitchen"))
    pr2.base_pose = [1.3, 1.2, math.pi]
    target = {"xyz": [0.4, 1.0, 0.9], "wxyz": [0, 0, 0, 1]}
    spec = {"basic_info": {"n_steps": 4, "manip": "rightarm+torso+base"},
            "costs": [{"type": "joint_vel", "params": {"coeffs": [1]}},
                      {"type": "collision", "params": {"coeffs": [20], "dist_pen": [0.02]}}],
            "constraints": [{"type": "pose", "params": {**target, "link": LINK}}],
            "init_info": {"type": "ik", "link": LINK, **target}}
    problem = casplan.compile(spec, pr2, scene)
    assert len(built) == 1 and problem.collision.built
    end = problem.x_init[-1]
    assert not [c for c in problem.collision.contacts_at(end, 0.0) if c.distance < 0.0]
    with pytest.raises(casplan.CasplanError, match="another group or scene"):
        IKSolver(pr2, LINK, "rightarm", scene, context=problem.collision)
