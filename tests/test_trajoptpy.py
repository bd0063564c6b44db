"""casplan.trajoptpy: the original names, argument orders and result accessors."""

from __future__ import annotations

import json

import numpy as np
import pytest

import casplan
from casplan import sym, trajoptpy
from casplan.scene import Obstacle, Scene, pose_matrix

from .conftest import JOINT_START, JOINT_TARGET, TUTORIAL_REQUEST

LINK = "r_gripper_tool_frame"


@pytest.fixture
def env(pr2) -> trajoptpy.Environment:
    return trajoptpy.Environment(pr2)


def up_request(n_steps: int = 5) -> dict:
    return {"basic_info": {"n_steps": n_steps, "manip": "rightarm", "start_fixed": True},
            "costs": [{"type": "joint_vel", "params": {"coeffs": [1]}}],
            # pitch 0.4 − 0.2 − 0.2 = 0 with the rolls at 0: the gripper's z axis stays vertical
            "constraints": [{"type": "joint", "params": {"vals": [0.3, 0.4, 0, -0.2, 0, -0.2,
                                                                  0]}}],
            "init_info": {"type": "stationary"}}


def test_tutorial_request_round_trip(env):
    prob = trajoptpy.ConstructProblem(json.dumps(TUTORIAL_REQUEST), env)
    result = trajoptpy.OptimizeProblem(prob)
    traj = result.GetTraj()
    assert traj.shape == (10, 7)
    np.testing.assert_allclose(traj[0], JOINT_START)
    np.testing.assert_allclose(traj[-1], JOINT_TARGET, atol=1e-6)
    assert dict(result.GetCosts()).keys() == {"joint_vel"}
    assert dict(result.GetConstraints())["joint"] < 1e-6
    assert "status      converged" in str(result) and result.result.converged
    assert prob.GetDOFIndices() == [env.robot.dof_names.index(d) for d in prob.problem.dofs]
    assert prob.GetNumSteps() == 10


def test_environment_forms(pr2):
    for env in (pr2, (pr2, None), trajoptpy.Environment(pr2)):
        prob = trajoptpy.ConstructProblem(TUTORIAL_REQUEST, env)
        assert prob.problem.robot is pr2
    assert trajoptpy.Environment(pr2).GetRobots() == [pr2]


def test_add_constraint_both_argument_orders(pr2):
    """The tutorial's 'up' constraint: numeric, then with its analytic dfdx, same result."""
    pr2.set_joint_values(np.zeros(7), group="rightarm")
    trajs = []
    for with_jac in (False, True):
        prob = trajoptpy.ConstructProblem(up_request(), pr2)
        problem = prob.builder

        def f(x, problem=problem):
            return sym.link_direction(problem, LINK, [0, 0, 1], x)[:2]

        def dfdx(x, problem=problem):
            d = sym.link_direction(problem, LINK, [0, 0, 1], x)
            return np.array([np.cross(sym.joint_axis(problem, j, x), d)[:2]
                             for j in problem.dofs]).T

        for t in range(1, 5):
            args = (f, dfdx) if with_jac else (f,)
            prob.AddConstraint(*args, [(t, j) for j in range(7)], "EQ", f"up{t}")
        result = trajoptpy.OptimizeProblem(prob)
        names = dict(result.GetConstraints())
        assert {"up1", "up4", "joint"} <= names.keys()
        assert max(names.values()) < 1e-4
        trajs.append(result.GetTraj())
    np.testing.assert_allclose(trajs[0], trajs[1], atol=1e-6)


def test_error_costs_and_scalar_cost_keep_their_names(env):
    prob = trajoptpy.ConstructProblem(up_request(), env)
    prob.AddErrorCost(lambda x: x - 0.1, [(2, 0)], "ABS", "pan_abs")
    prob.AddErrCost(lambda x: x - 0.1, lambda x: [[1.0]], [(2, 1)], "SQUARED", "lift_sq")
    prob.AddErrorCost(lambda x: x, [(2, 2)], "HINGE", "roll_hinge")
    prob.AddCost(lambda x: float(np.sum(x ** 2)), [(3, 0), (3, 1)], "small")
    costs = dict(trajoptpy.OptimizeProblem(prob).GetCosts())
    assert {"joint_vel", "pan_abs", "lift_sq", "roll_hinge", "small"} == costs.keys()


def test_state_is_restored_and_bad_arguments(env):
    before = env.robot.joint_values(env.robot.dof_names)
    prob = trajoptpy.ConstructProblem(up_request(), env)
    trajoptpy.OptimizeProblem(prob)
    np.testing.assert_array_equal(env.robot.joint_values(env.robot.dof_names), before)
    with pytest.raises(casplan.CasplanError, match=r"AddConstraint\(f, \[dfdx,\] var_ijs"):
        prob.AddConstraint(lambda x: x)
    with pytest.raises(casplan.CasplanError, match="kind must be one of eq, ineq"):
        prob.AddConstraint(lambda x: x, [(1, 0)], "LEQ", "c")
    prob.SetRobotActiveDOFs()
    assert list(env.robot.active_dofs) == list(prob.problem.dofs)


def test_set_interactive_without_viewer_warns(monkeypatch):
    import casplan.viewer.server

    def missing():
        raise casplan.CasplanError("the viewer needs viser")

    monkeypatch.setattr(casplan.viewer.server, "import_viser", missing)
    with pytest.warns(trajoptpy.ViewerMissingWarning, match="stored and ignored"):
        trajoptpy.SetInteractive(True)
    assert trajoptpy.GetInteractive()
    trajoptpy.SetInteractive(False)
    assert not trajoptpy.GetInteractive()


def test_traj_is_safe(pr2):
    table = Obstacle("table", "box", size=[0.4, 0.4, 0.02],
                     T_world=pose_matrix([0.6, -0.2, 0.4], [1, 0, 0, 0]))
    prob = trajoptpy.ConstructProblem(TUTORIAL_REQUEST, trajoptpy.Environment(pr2,
                                                                               Scene([table])))
    start = np.tile(JOINT_START, (10, 1))
    assert trajoptpy.traj_is_safe(start, prob)
