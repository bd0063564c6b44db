"""Talos shifts its weight onto the right foot: a floating base, held feet and a ``zmp`` term.

Talos (example-robot-data, 90.3 kg) starts at the SRDF's ``half_sitting`` posture with both
soles on the ground (``place_on_ground`` sets the floating base's z). The optimized DOFs are the
6-DOF floating base and the 12 leg joints (``floating_base+all_legs``); arms, torso and head are
fixed parameters. Both feet are held at their start poses by ``pose`` constraints at every
timestep after the first; ``zmp`` keeps the centre of mass over the support polygon of both feet
until the last waypoint, where it must be over the right foot alone, 2 cm inside its sole
rectangle. The cost is ``joint_vel`` (self-collision is not part of this problem).

It prints the compile time, each solver's solve time (median over ``--runs``; Ipopt's includes
building its NLP), and the centre of mass's lateral position along the trajectory.
Run: ``python examples/10_talos_weight_shift.py [--steps 10] [--solver sqp|ipopt|both]``.
"""

import argparse
import statistics
import time

import numpy as np
from scipy.spatial.transform import Rotation

import casplan

FEET = ["left_sole_link", "right_sole_link"]
MANIP = "floating_base+all_legs"
MARGIN = 0.02


def hold(robot: casplan.Robot, link: str, steps: list[int]) -> dict:
    """A ``pose`` constraint keeping ``link`` at its current world pose at ``steps``."""
    kin = robot.kinematics(MANIP)
    T = kin.link_transform_numeric(link, robot.joint_values(kin.dofs))
    x, y, z, w = Rotation.from_matrix(T[:3, :3]).as_quat()
    return {
        "type": "pose",
        "name": f"hold {link}",
        "params": {"link": link, "xyz": T[:3, 3].tolist(), "wxyz": [w, x, y, z], "timestep": steps},
    }


def weight_shift(robot: casplan.Robot, n_steps: int) -> dict:
    """The spec: feet held at t ≥ 1, COM over both feet at 1 … n−2, over the right foot at n−1."""
    later = list(range(1, n_steps))
    zmp_right = {"planted_links": ["right_sole_link"], "timestep": n_steps - 1, "margin": MARGIN}
    constraints = [hold(robot, foot, later) for foot in FEET]
    constraints.append({"type": "zmp", "name": "zmp right", "params": zmp_right})
    if n_steps > 2:
        both = {"planted_links": FEET, "timestep": later[:-1]}
        constraints.append({"type": "zmp", "name": "zmp both", "params": both})
    return {
        "basic_info": {"n_steps": n_steps, "manip": MANIP, "start_fixed": True},
        "costs": [{"type": "joint_vel", "params": {"coeffs": [1]}}],
        "constraints": constraints,
        "init_info": {"type": "stationary"},
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=10)
    parser.add_argument("--solver", choices=["sqp", "ipopt", "both"], default="both")
    parser.add_argument("--runs", type=int, default=1, help="timed repetitions (medians)")
    args = parser.parse_args()
    robot = casplan.Robot.load("talos")
    robot.set_named_state("half_sitting")
    robot.place_on_ground(FEET)
    spec = weight_shift(robot, max(args.steps, 2))
    compile_times, problem = [], None
    for _ in range(args.runs):
        t0 = time.perf_counter()
        problem = casplan.compile(spec, robot)
        compile_times.append(time.perf_counter() - t0)
    assert problem is not None
    print(f"compile {statistics.median(compile_times) * 1e3:.0f} ms ({problem.n_vars} variables)")
    kin = robot.kinematics(MANIP)
    solvers = ["sqp", "ipopt"] if args.solver == "both" else [args.solver]
    for solver in solvers:
        times, result = [], None
        for _ in range(args.runs):
            t0 = time.perf_counter()
            result = casplan.solve(problem, solver=solver)
            times.append(time.perf_counter() - t0)
        assert result is not None
        com_y = [float(kin.com_function()(q, kin.parameter_values())[1]) for q in result.trajectory]
        print(f"\n{solver}: solve {statistics.median(times) * 1e3:.0f} ms (median of {args.runs})")
        print(f"COM y [mm]: {np.round(np.array(com_y) * 1e3, 1).tolist()}")
        print(result.summary())


if __name__ == "__main__":
    main()
