"""Compiling specs against a robot: errors by path, the start outside limits, bounds and inits."""

from __future__ import annotations

import numpy as np
import pytest

import casplan
from casplan import SpecError, StartOutsideLimitsWarning

from .conftest import JOINT_START, JOINT_TARGET


def _compile_error(spec, robot) -> SpecError:
    with pytest.raises(SpecError) as info:
        casplan.compile(spec, robot)
    return info.value


@pytest.mark.parametrize(
    ("mutate", "path", "words"),
    [
        (
            lambda d: d["basic_info"].update(manip="rightarn"),
            "basic_info.manip",
            "did you mean 'rightarm'",
        ),
        (
            lambda d: d["costs"][0]["params"].update(coeffs=[1, 2, 3]),
            "costs[0].params.coeffs",
            "expected 1 or 7 values (one per DOF of 'rightarm'), got 3",
        ),
        (
            lambda d: d["constraints"][0]["params"].update(vals=[0.0] * 6),
            "constraints[0].params.vals",
            "expected 7 values",
        ),
        (
            lambda d: d["constraints"][0]["params"].update(timestep=10),
            "constraints[0].params.timestep",
            "out of range: expected 0..9",
        ),
        (
            lambda d: d["constraints"][0]["params"].update(timestep=-1),
            "constraints[0].params.timestep",
            "out of range",
        ),
        (
            lambda d: d["init_info"].update(endpoint=[0.0] * 3),
            "init_info.endpoint",
            "expected 7 values",
        ),
        (
            lambda d: d["basic_info"].update(dofs_fixed=[7]),
            "basic_info.dofs_fixed[0]",
            "out of range",
        ),
        (lambda d: d["basic_info"].update(robot="panda"), "basic_info.robot", "'pr2'"),
        (
            lambda d: d["constraints"][0]["params"].update(vals=[*JOINT_TARGET[:5], 0.5, 0.0]),
            "constraints[0].params.vals[5]",
            "outside the limits",
        ),
    ],
)
def test_compile_errors_name_the_path(pr2, request_dict, mutate, path, words):
    mutate(request_dict)
    err = _compile_error(request_dict, pr2)
    assert err.path == path, str(err)
    assert words in str(err)


def test_unknown_link_lists_a_suggestion(pr2, request_dict):
    request_dict["constraints"] = [
        {
            "type": "pose",
            "params": {"xyz": [0.5, 0, 1], "wxyz": [1, 0, 0, 0], "link": "r_gripper_tool_fram"},
        }
    ]
    err = _compile_error(request_dict, pr2)
    assert err.path == "constraints[0].params.link"
    assert "did you mean 'r_gripper_tool_frame'" in str(err)


def test_non_unit_quaternion_is_an_error(pr2, request_dict):
    request_dict["constraints"] = [
        {
            "type": "pose",
            "params": {"xyz": [0.5, 0, 1], "wxyz": [1, 1, 0, 0], "link": "r_gripper_tool_frame"},
        }
    ]
    assert _compile_error(request_dict, pr2).path == "constraints[0].params.wxyz"


def test_unknown_robot_and_joint_values(request_dict):
    request_dict["robot"] = {"model": "pr3"}
    err = _compile_error(request_dict, None)
    assert err.path == "robot.model" and "pr2" in str(err)
    request_dict["robot"] = {"model": "pr2", "joint_values": {"torso_lift": 0.1}}
    err = _compile_error(request_dict, None)
    assert err.path == "robot.joint_values.torso_lift"


def test_no_robot_at_all(request_dict):
    assert _compile_error(request_dict, None).path == "robot"


def test_given_traj_shape_and_start_checks(pr2, request_dict):
    traj = np.linspace(JOINT_START, JOINT_TARGET, 10)
    request_dict["init_info"] = {"type": "given_traj", "data": traj[:9].tolist()}
    assert "expected 10 rows" in str(_compile_error(request_dict, pr2))
    bad = traj.tolist()
    bad[3] = bad[3][:6]
    request_dict["init_info"] = {"type": "given_traj", "data": bad}
    assert _compile_error(request_dict, pr2).path == "init_info.data[3]"
    shifted = (traj + 0.01).tolist()
    request_dict["init_info"] = {"type": "given_traj", "data": shifted}
    assert _compile_error(request_dict, pr2).path == "init_info.data[0]"
    request_dict["init_info"] = {"type": "given_traj", "data": traj.tolist()}
    np.testing.assert_allclose(casplan.compile(request_dict, pr2).x_init, traj)


def test_start_outside_limits_warns_by_name_and_amount(pr2, request_dict):
    with pytest.warns(StartOutsideLimitsWarning, match=r"r_wrist_flex_joint \(-2.106\) is 0.012"):
        problem = casplan.compile(request_dict, pr2)
    result = casplan.solve(problem)
    assert result.converged
    traj = result.trajectory
    np.testing.assert_allclose(traj[0], JOINT_START)
    lower, upper = pr2.dof_limits(problem.dofs)
    assert np.all(traj[1:] >= lower - 1e-9) and np.all(traj[1:] <= upper + 1e-9)


def test_start_outside_limits_with_a_free_start_moves_inside(pr2, request_dict):
    request_dict["basic_info"]["start_fixed"] = False
    with pytest.warns(StartOutsideLimitsWarning, match="moved inside"):
        problem = casplan.compile(request_dict, pr2)
    traj = casplan.solve(problem).trajectory
    lower, _ = pr2.dof_limits(problem.dofs)
    assert traj[0, 5] >= lower[5] - 1e-9


def test_dofs_fixed_holds_columns(pr2, request_dict):
    request_dict["basic_info"]["dofs_fixed"] = [2]
    request_dict["constraints"][0]["params"]["vals"] = [
        *JOINT_TARGET[:2],
        JOINT_START[2],
        *JOINT_TARGET[3:],
    ]
    request_dict["init_info"] = {"type": "stationary"}
    result = casplan.solve(casplan.compile(request_dict, pr2))
    assert result.converged
    np.testing.assert_allclose(result.trajectory[:, 2], JOINT_START[2], atol=1e-6)
    assert "dofs_fixed" in result.violations


def test_joint_vel_limits_are_hard(pr2, request_dict):
    request_dict["constraints"].append({"type": "joint_vel_limits", "params": {"vals": [0.3]}})
    result = casplan.solve(casplan.compile(request_dict, pr2))
    steps = np.abs(np.diff(result.trajectory[1:], axis=0))
    assert steps.max() <= 0.3 + 1e-6


def test_robot_section_sets_the_start(request_dict):
    request_dict["robot"] = {
        "model": "pr2",
        "start": JOINT_START,
        "joint_values": {"torso_lift_joint": 0.2},
    }
    problem = casplan.compile(request_dict)
    np.testing.assert_allclose(problem.start, JOINT_START)
    assert problem.robot.joint_values(["torso_lift_joint"])[0] == pytest.approx(0.2)


def test_pose_target_is_reached_and_backends_agree(pr2, request_dict):
    kin = pr2.kinematics("rightarm")
    T = kin.link_transform_numeric("r_gripper_tool_frame", JOINT_TARGET)
    request_dict["constraints"] = [
        {
            "type": "pose",
            "params": {
                "xyz": T[:3, 3].tolist(),
                "wxyz": [1, 0, 0, 0],
                "link": "r_gripper_tool_frame",
                "rot_coeffs": [0, 0, 0],
            },
        }
    ]
    request_dict["init_info"] = {
        "type": "ik",
        "link": "r_gripper_tool_frame",
        "xyz": T[:3, 3].tolist(),
        "wxyz": [1, 0, 0, 0],
        "rot_coeffs": [0, 0, 0],
    }
    problem = casplan.compile(request_dict, pr2)
    results = [casplan.solve(problem, qp=qp) for qp in ("osqp", "clarabel")]
    for r in results:
        assert r.converged
        reached = kin.link_transform_numeric("r_gripper_tool_frame", r.trajectory[-1])
        np.testing.assert_allclose(reached[:3, 3], T[:3, 3], atol=1e-4)
    np.testing.assert_allclose(results[0].trajectory, results[1].trajectory, atol=1e-4)
