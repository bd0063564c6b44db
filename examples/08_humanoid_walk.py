"""Talos walks four steps forward: footstep phases built once, re-solved per step.

Each step is two phases — shift the weight onto the stance foot, then swing the other foot
``--step-length`` ahead of it — and each phase is one of three casplan problems written as
specs (``talos_shift_weight.yaml``, ``talos_swing_left.yaml`` and ``talos_swing_right.yaml``,
shipped in ``casplan/data/humanoid/``): compiled once, then solved again for every step with new
term parameters (the start, the feet's ground poses, the support polygons). The centre of mass
stays 2 cm inside the support polygon, the planted feet stay put, the swing foot clears the
ground by 3 cm, self-collision and joint limits hold.

It prints one line per phase (status, largest violation, support margin, time) and, with
``--view``, shows the walk in the browser: the support polygon of each phase on the ground, the
centre of mass's ground projection and its path, and the phases on the timeline.
Run: ``python examples/08_humanoid_walk.py [--steps 4] [--solver ipopt|sqp] [--view]``.
"""

import argparse
import time

import casplan
from casplan.humanoid import WalkProblems, plan_walk

FEET = ["left_sole_link", "right_sole_link"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=4)
    parser.add_argument("--step-length", type=float, default=0.1, help="[m]")
    parser.add_argument("--solver", choices=["ipopt", "sqp"], default="ipopt")
    parser.add_argument("--view", action="store_true", help="show the walk in the browser")
    args = parser.parse_args()
    robot = casplan.Robot.load("talos")
    robot.set_named_state("half_sitting")
    robot.place_on_ground(FEET)
    t0 = time.perf_counter()
    problems = WalkProblems(robot)  # the three phase problems, compiled once
    print(f"compiled the phases in {time.perf_counter() - t0:.2f} s")
    walk = plan_walk(robot, steps=args.steps, step_length=args.step_length, solver=args.solver,
                     phases=problems)
    print(walk.summary())
    kinds = {p.kind: p.problem for p in walk.phases}
    print(f"{len(walk.phases)} phases solved with {len(kinds)} problems "
          f"({', '.join(sorted(kinds))}), {len(walk.trajectory)} waypoints")
    if args.view:
        from casplan.viewer.commands import serve
        from casplan.viewer.walk import view_walk

        serve(view_walk(walk))


if __name__ == "__main__":
    main()
