"""Move the PR2's right arm to a joint-space target (the TrajOpt tutorial's first script).

The robot's current state is the start: set it first, as the tutorial does with OpenRAVE. The
request is the tutorial's, unchanged but for the collision cost, which needs a scene (see the
collision examples). Run: ``python examples/01_arm_to_joint_target.py``.
"""

import time

import casplan

JOINT_START = [-1.832, -0.332, -1.011, -1.437, -1.1, -2.106, 3.074]
JOINT_TARGET = [0.062, 1.287, 0.1, -1.554, -3.011, -0.268, 2.988]

request = {
    "basic_info": {"n_steps": 10, "manip": "rightarm", "start_fixed": True},
    "costs": [{"type": "joint_vel", "params": {"coeffs": [1]}}],
    "constraints": [{"type": "joint", "params": {"vals": JOINT_TARGET}}],
    "init_info": {"type": "straight_line", "endpoint": JOINT_TARGET},
}


def main() -> casplan.Result:
    robot = casplan.Robot.load("pr2")
    robot.set_joint_values(JOINT_START, group="rightarm")
    problem = casplan.compile(request, robot)  # warns: the start is 0.012 rad outside a limit
    t0 = time.perf_counter()
    result = casplan.solve(problem)
    print(result.summary())
    print(f"optimization took {time.perf_counter() - t0:.3f} s")
    assert result.converged, result.message
    return result


if __name__ == "__main__":
    main()
