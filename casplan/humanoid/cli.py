"""``casplan walk SPEC``: plan the walk of a walk file, print its phases, write or show it."""

from __future__ import annotations

import argparse
from pathlib import Path

from casplan.bench import positive_int
from casplan.viewer.server import DEFAULT_HOST, DEFAULT_PORT

EXIT_FAILED = 3


def add_parser(sub) -> None:
    """Add ``walk`` to the ``casplan`` subcommands."""
    walk = sub.add_parser("walk", help="plan a humanoid walk from a walk file (casplan-walk-v1)",
                          description="Plan a static walk: per step, shift the weight onto the "
                                      "stance foot, then swing the other foot (phase problems "
                                      "built once, re-solved per step).")
    walk.add_argument("spec", help="a walk file, e.g. specs/walks/talos_four_steps.yaml")
    walk.add_argument("--solver", choices=["ipopt", "sqp"], help="default: the file's solver")
    walk.add_argument("--qp", choices=["osqp", "clarabel"], help="QP backend of the SQP")
    walk.add_argument("--steps", type=positive_int, help="number of steps (default: the file's)")
    walk.add_argument("--out", help="write the walk (trajectory and phases) as JSON")
    walk.add_argument("--view", action="store_true",
                      help="show the walk in the browser (casplan[viewer])")
    walk.add_argument("--host", default=DEFAULT_HOST, help="--view: address to serve on")
    walk.add_argument("--port", type=int, default=DEFAULT_PORT, help="--view: first port")


def cmd_walk(args: argparse.Namespace) -> int:
    """Plan, print the per-phase table, write ``--out``, serve ``--view``."""
    from casplan.humanoid.spec import load_walk, walk_robot
    from casplan.humanoid.walk import plan_walk

    if args.view:
        from casplan.viewer.server import import_viser

        import_viser()  # fail before planning when the extra is missing
    walk, phases = load_walk(args.spec)
    robot = walk_robot(walk.robot, Path(args.spec).parent)
    steps = walk.steps if args.steps is None else args.steps
    result = plan_walk(robot, steps=steps, step_length=walk.step_length,
                       first=walk.first, solver=args.solver or walk.solver, qp=args.qp,
                       phases=phases, feet=walk.feet)
    print(result.summary())
    if args.out:
        result.to_json(args.out)
        print(f"walk written to {args.out}")
    if args.view and result.phases:
        from casplan.viewer.commands import serve
        from casplan.viewer.walk import view_walk

        serve(view_walk(result, host=args.host, port=args.port))
    return 0 if result.success else EXIT_FAILED
