"""Carry a cup upright: a constraint written in Python (the tutorial's ``this_side_up.py``).

The PR2's right gripper moves to a position-only target (``rot_coeffs: [0, 0, 0]``) with a
``cart_vel`` limit of 0.05 m per step, and a Python constraint keeps a gripper-frame direction
(the tool frame's z axis) vertical at every timestep after the first: the x and y components
of d_world = R_world_tool(q_t) · [0, 0, 1] are zero, two equality rows per timestep.

``--diff`` picks how the constraint is differentiated:

- ``numerical``: ``up(q)`` alone; casplan takes central differences (14 calls per evaluation).
- ``analytic``: ``up`` with the tutorial's Jacobian, column j = (ω_j × d_world)[:2], ω_j the
  world axis of joint j.
- ``symbolic``: the same ``up`` called once with CasADi symbols (``casplan.sym`` answers in
  kind), so the rows join the compiled graph with exact Jacobians.

``--diff all`` (the default) runs the three and prints their times and how far apart their
trajectories are; ``--use-cost`` makes the rows an ℓ1 cost instead (the tutorial's option), and
``--solver ipopt`` solves with Ipopt.
The original also lists a collision cost, but with only the robot in its scene and the swept
(continuous) term excluding self-collision, that term had nothing to do; it is left out here.
Run: ``python examples/03_this_side_up.py [--diff numerical|analytic|symbolic|all]``.
"""

import argparse
import time

import numpy as np

import casplan
from casplan import sym
from casplan.ik import solve_ik

N_STEPS = 15
LINK = "r_gripper_tool_frame"
XYZ_TARGET = [0.6, -0.6, 1.0]
LOCAL_DIR = [0.0, 0.0, 1.0]
MODES = ("numerical", "analytic", "symbolic")


def make_request(endpoint: np.ndarray) -> dict:
    """The tutorial's request: joint_vel cost, position-only pose target, cart_vel limit."""
    return {
        "basic_info": {"n_steps": N_STEPS, "manip": "rightarm", "start_fixed": True},
        "costs": [{"type": "joint_vel", "params": {"coeffs": [1]}}],
        "constraints": [
            {"type": "pose", "params": {"xyz": XYZ_TARGET, "wxyz": [1, 0, 0, 0], "link": LINK,
                                        "rot_coeffs": [0, 0, 0], "pos_coeffs": [10, 10, 10]}},
            {"type": "cart_vel", "name": "cart_vel",
             "params": {"max_displacement": 0.05, "first_step": 0, "last_step": N_STEPS - 1,
                        "link": LINK}},
        ],
        "init_info": {"type": "straight_line", "endpoint": endpoint.tolist()},
    }


def add_up_terms(builder: casplan.ProblemBuilder, diff: str, use_cost: bool) -> None:
    """The 'up' rows at t = 1 … n_steps − 1, differentiated as ``diff`` says."""

    def up(q):
        return sym.link_direction(builder, LINK, LOCAL_DIR, q)[:2]

    def dup(q):
        d = sym.link_direction(builder, LINK, LOCAL_DIR, q)
        return np.array([np.cross(sym.joint_axis(builder, j, q), d)[:2]
                         for j in builder.dofs]).T

    for t in range(1, N_STEPS):
        variables = [(t, j) for j in range(builder.n_dof)]
        jac = dup if diff == "analytic" else None
        options = {"jac": jac, "name": f"up{t}", "symbolic": diff == "symbolic"}
        if use_cost:
            builder.add_err_cost(up, variables, "abs", **options)
        else:
            builder.add_constraint(up, variables, "eq", **options)


def solve(robot: casplan.Robot, endpoint: np.ndarray, diff: str, use_cost: bool, solver: str):
    """(result, seconds to add the terms and build the problem, seconds to solve)."""
    builder = casplan.builder(make_request(endpoint), robot)
    t0 = time.perf_counter()
    add_up_terms(builder, diff, use_cost)
    problem = builder.build()  # the CasADi block is compiled once, here
    t1 = time.perf_counter()
    result = casplan.solve(problem, solver=solver)
    return problem, result, t1 - t0, time.perf_counter() - t1


def tilt_deg(problem: casplan.Problem, trajectory: np.ndarray) -> float:
    """Largest angle between the tool's z axis and the vertical after the first step [deg]."""
    dz = [sym.link_direction(problem, LINK, LOCAL_DIR, q)[2] for q in trajectory[1:]]
    return float(np.degrees(np.arccos(np.clip(np.abs(dz), 0, 1))).max())


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--diff", choices=[*MODES, "all"], default="all")
    parser.add_argument("--use-cost", action="store_true", help="an abs cost, not a constraint")
    parser.add_argument("--solver", choices=["sqp", "ipopt"], default="sqp")
    args = parser.parse_args(argv)
    robot = casplan.Robot.load("pr2")  # every joint at 0: the gripper's z axis points up
    endpoint = solve_ik(robot, "rightarm", LINK, XYZ_TARGET, [1, 0, 0, 0])
    results, lines = {}, []
    for diff in MODES if args.diff == "all" else (args.diff,):
        problem, result, add_s, solve_s = solve(robot, endpoint, diff, args.use_cost, args.solver)
        results[diff] = result
        print(f"--- {diff}\n{result.summary()}")
        lines.append(f"{diff:<10} {add_s * 1e3:>7.1f} {solve_s * 1e3:>8.1f} {result.iterations:>5} "
                     f"{result.total_cost:>9.5f} {result.max_violation:>9.1e} "
                     f"{tilt_deg(problem, result.trajectory):>8.4f}")
        assert result.success, result.message
    print(f"\n{'diff':<10} {'add ms':>7} {'solve ms':>8} {'iters':>5} {'cost':>9} "
          f"{'max viol':>9} {'tilt deg':>8}\n" + "\n".join(lines))
    if len(results) > 1:
        trajs = [r.trajectory for r in results.values()]
        gap = max(float(np.abs(a - trajs[0]).max()) for a in trajs[1:])
        print(f"largest difference between the trajectories: {gap:.2e} rad")
        assert gap < 1e-3, "the three ways of differentiating should reach the same trajectory"
    return results


if __name__ == "__main__":
    main()
