"""The casplan command: solve, check, schema, bench, view, render and walk.

Exit status: 0 success (constraints hold and, with a scene or a collision term, the motion is
proved collision-free); 1 bad input (a one-line message, no traceback); 3 a solve or check that
did not succeed (its result is still printed and written); 130 interrupted.
"""

from __future__ import annotations

import argparse
import json
import sys
import warnings
from collections.abc import Sequence

from casplan.errors import CasplanError

EXIT_INPUT, EXIT_FAILED, EXIT_INTERRUPTED = 1, 3, 130
EPILOG = """exit status: 0 success; 1 bad input; 3 the solve (or check) did not succeed: a
constraint is violated or the motion is not proved collision-free (the result is still printed
and written); 130 interrupted."""


def _parser() -> argparse.ArgumentParser:
    from casplan.bench import BENCHMARKS, benchmark_list, describe
    from casplan.qp import BACKENDS

    parser = argparse.ArgumentParser(prog="casplan",
                                     description=describe(__doc__.splitlines()[0]),
                                     epilog=EPILOG)
    sub = parser.add_subparsers(dest="command", required=True)
    solve = sub.add_parser("solve", help="solve a spec and print a summary", epilog=EPILOG)
    solve.add_argument("spec", help="a .yaml or .json spec file")
    solve.add_argument("--out", help="write the result as JSON to this file")
    solve.add_argument("--qp", choices=[*BACKENDS, "auto"], help="QP backend of the SQP")
    solve.add_argument("--solver", choices=["sqp", "ipopt"],
                       help="optimizer (default: the spec's solver.type); ipopt options come "
                            "from the spec's solver.ipopt")
    check = sub.add_parser("check", help="validate a spec against its robot, without solving")
    check.add_argument("spec")
    check.add_argument("--traj", help="also check a result's trajectory densely for collisions")
    sub.add_parser("schema", help="print the JSON Schema of a spec")
    bench = sub.add_parser("bench", help=f"run a benchmark: {', '.join(BENCHMARKS)}",
                           description="Run a benchmark (casplan/bench/).", epilog=benchmark_list(),
                           formatter_class=argparse.RawDescriptionHelpFormatter)
    bench.add_argument("name", nargs="?", help="the benchmark (none: list them)")
    bench.add_argument("rest", nargs=argparse.REMAINDER, help="the benchmark's own options")
    from casplan.humanoid.cli import add_parser as add_walk
    from casplan.viewer.cli import add_parsers

    add_parsers(sub, solve)
    add_walk(sub)
    return parser


def _print_warnings(caught: list[warnings.WarningMessage]) -> None:
    for w in caught:
        print(f"warning: {w.message}", file=sys.stderr)


def _cmd_solve(args: argparse.Namespace) -> int:
    from casplan.compiler import compile as compile_problem
    from casplan.solve import solve
    from casplan.viewer.cli import after_solve, solve_callback

    if args.qp is not None and args.solver == "ipopt":
        print("warning: --qp is ignored with --solver ipopt (the QP backend is the SQP's)",
              file=sys.stderr)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        problem = compile_problem(args.spec)
        session = solve_callback(args, problem)
        result = solve(problem, solver=args.solver, qp=args.qp, callback=session)
    _print_warnings([w for w in caught if str(w.message) not in result.warnings])
    print(result.summary())
    if args.out:
        result.to_json(args.out)
        print(f"result written to {args.out}")
    after_solve(args, problem, result, session)
    return 0 if result.success else EXIT_FAILED


def _cmd_check(args: argparse.Namespace) -> int:
    from casplan.compiler import compile as compile_problem

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        problem = compile_problem(args.spec)
    _print_warnings(caught)
    if args.traj:
        return _check_trajectory(problem, args.traj)
    print(
        f"ok: {args.spec}: {problem.n_steps} steps × {problem.n_dof} DOFs "
        f"({', '.join(problem.dofs)}), {len(problem.spec.terms)} terms, "
        f"{problem.rows.n_rows} residual rows, {problem.linear_A.shape[0]} linear rows"
    )
    return 0


def _check_trajectory(problem, path: str) -> int:
    """Dense safety check of a result file's trajectory: exit 0 when safe, 3 when not."""
    from casplan.check import trajectory_is_safe
    from casplan.result import Result

    try:
        result = Result.load(path)
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise CasplanError(f"{path}: cannot read the result: {err}") from err
    if result.dofs != list(problem.dofs) or result.robot != problem.robot.name:
        raise CasplanError(f"{path}: the result is for {result.robot} {result.dofs}, the spec "
                           f"plans {problem.robot.name} {list(problem.dofs)}")
    report = trajectory_is_safe(result.trajectory, problem)
    print(f"{path}: {report.describe()}")
    return 0 if report.safe else EXIT_FAILED


def _cmd_bench(args: argparse.Namespace) -> int:
    from casplan.bench import benchmark_list, run_benchmark

    if args.name is None:
        print(benchmark_list())
        return 0
    return run_benchmark(args.name, args.rest)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``casplan`` console script."""
    args = _parser().parse_args(argv)
    try:
        if args.command == "schema":
            from casplan.spec.schema import json_schema

            print(json.dumps(json_schema(), indent=2))
            return 0
        from casplan.humanoid.cli import cmd_walk
        from casplan.viewer.cli import cmd_render, cmd_view

        handler = {"solve": _cmd_solve, "check": _cmd_check, "bench": _cmd_bench,
                   "view": cmd_view, "render": cmd_render, "walk": cmd_walk}[args.command]
        return handler(args)
    except CasplanError as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_INPUT
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
