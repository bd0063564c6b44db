"""Move the PR2's right gripper to a pose target, initialised from numerical IK.

The pose constraint replaces the joint target of example 01. The initial trajectory is a straight
line to an IK solution, and the IK itself is a one-timestep casplan problem (a pose constraint and
a small pull toward the start) solved by the same SQP: :func:`casplan.ik.solve_ik`.
Run: ``python examples/02_arm_to_cart_target.py``.
"""

import time

import numpy as np

import casplan
from casplan.ik import solve_ik

JOINT_START = [-1.832, -0.332, -1.011, -1.437, -1.1, -2.106, 3.074]
XYZ_TARGET = [0.6510734, -0.1876736, 0.4910619]
WXYZ_TARGET = [1.0, 0.0, 0.0, 0.0]
LINK = "r_gripper_tool_frame"


def main() -> casplan.Result:
    robot = casplan.Robot.load("pr2")
    robot.set_joint_values(JOINT_START, group="rightarm")
    ik_solution = solve_ik(robot, "rightarm", LINK, XYZ_TARGET, WXYZ_TARGET)
    request = {
        "basic_info": {"n_steps": 10, "manip": "rightarm", "start_fixed": True},
        "costs": [{"type": "joint_vel", "params": {"coeffs": [1]}}],
        "constraints": [
            {
                "type": "pose",
                "params": {"xyz": XYZ_TARGET, "wxyz": WXYZ_TARGET, "link": LINK, "timestep": 9},
            }
        ],
        "init_info": {"type": "straight_line", "endpoint": ik_solution.tolist()},
    }
    problem = casplan.compile(request, robot)
    t0 = time.perf_counter()
    result = casplan.solve(problem)
    print(result.summary())
    print(f"optimization took {time.perf_counter() - t0:.3f} s")
    reached = problem.robot.kinematics("rightarm").link_transform_numeric(
        LINK, result.trajectory[-1]
    )
    print("gripper position error [m]:", np.abs(reached[:3, 3] - XYZ_TARGET).max())
    assert result.converged, result.message
    return result


if __name__ == "__main__":
    main()
