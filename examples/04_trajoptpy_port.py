"""The tutorial's first script (arm_to_joint_target.py, with its table) ported to casplan.trajoptpy.

What changed from the original: the imports, the robot and table loading (casplan.Robot and a
Scene instead of an OpenRAVE environment), ``set_joint_values`` for ``SetDOFValues``,
``traj_is_safe(traj, prob)`` taking the problem, and Python 3's print. The request, the calls
``ConstructProblem`` / ``OptimizeProblem`` / ``GetTraj`` and the safety assertion are the
original's. One deviation of the model, not of the API: example-robot-data's PR2 puts the elbow
inside the base's hull at the target with the torso down, so the torso is raised to 0.3 m (see
specs/pr2_arm_to_joint_target_table.yaml). Run: ``python examples/04_trajoptpy_port.py
[--interactive]``.
"""

import argparse
import json
import time

import casplan
from casplan import trajoptpy
from casplan.scene import Obstacle, Scene, pose_matrix


def load_environment() -> trajoptpy.Environment:
    """The PR2 and the tutorial's table.xml (1.7 × 1.1 × 0.02 m, centred at (1.1, 0, 0.635))."""
    robot = casplan.Robot.load("pr2")
    robot.set_joint_values([0.3], ["torso_lift_joint"])
    table = Obstacle("table", "box", size=[1.7, 1.1, 0.02],
                     T_world=pose_matrix([1.1, 0.0, 0.635], [1, 0, 0, 0]))
    return trajoptpy.Environment(robot, Scene([table]))


def tutorial_request(joint_target: list[float]) -> dict:
    """The tutorial's request, comments and all."""
    return {
        "basic_info": {
            "n_steps": 10,
            "manip": "rightarm",  # see below for valid values
            "start_fixed": True,  # DOF values at the first timestep are the robot's current ones
        },
        "costs": [
            {
                "type": "joint_vel",  # joint-space velocity cost
                "params": {"coeffs": [1]},  # a list of length one expands to one per DOF
            },
            {
                "type": "collision",
                "params": {
                    "coeffs": [20],  # penalty coefficients; length one expands to n_timesteps
                    "dist_pen": [0.025],  # robot-obstacle distance where the penalty kicks in
                },
            },
        ],
        "constraints": [
            {
                "type": "joint",  # joint-space target
                "params": {"vals": joint_target},  # length of vals = # dofs of manip
            }
        ],
        "init_info": {
            "type": "straight_line",  # straight line in joint space
            "endpoint": joint_target,
        },
    }


def main(argv=None) -> trajoptpy.TrajOptResult:
    parser = argparse.ArgumentParser()
    parser.add_argument("--interactive", action="store_true")
    args = parser.parse_args(argv)

    env = load_environment()
    trajoptpy.SetInteractive(args.interactive)  # pause every iteration (needs the viewer)
    robot = env.GetRobots()[0]

    joint_start = [-1.832, -0.332, -1.011, -1.437, -1.1, -2.106, 3.074]
    robot.set_joint_values(joint_start, group="rightarm")

    joint_target = [0.062, 1.287, 0.1, -1.554, -3.011, -0.268, 2.988]
    request = tutorial_request(joint_target)
    s = json.dumps(request)  # convert the dictionary into JSON text
    prob = trajoptpy.ConstructProblem(s, env)  # the object that stores the optimization problem
    t_start = time.time()
    result = trajoptpy.OptimizeProblem(prob)  # do the optimization
    t_elapsed = time.time() - t_start
    print(result)
    print(f"optimization took {t_elapsed:.3f} seconds")

    prob.SetRobotActiveDOFs()  # set the robot's DOFs to those of the problem
    assert trajoptpy.traj_is_safe(result.GetTraj(), prob)  # check the trajectory is safe
    return result


if __name__ == "__main__":
    main()
