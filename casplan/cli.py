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
    from casplan.solving import solve
    from casplan.viewer.cli import after_solve, solve_callback

    if args.out:
        _check_out_path(args.out)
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


def _check_out_path(out: str) -> None:
    """``--out`` names a file that can be written, before anything is solved."""
    from pathlib import Path

    path = Path(out)
    if path.is_dir():
        raise CasplanError(f"--out {out}: is a folder; give a file name (e.g. {path / 'r.json'})")
    if not path.parent.is_dir():
        raise CasplanError(f"--out {out}: the folder {path.parent} does not exist")


def _cmd_check(args: argparse.Namespace) -> int:
    from casplan.compiler import compile as compile_problem
    from casplan.solving import validate

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        problem = compile_problem(args.spec)
        validate(problem)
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
    """Safety certificate of a result file's trajectory: exit 0 when proven safe, 3 when not.

    Only ``format``, ``robot``, ``dofs`` and ``trajectory`` are read (a hand-edited result need
    not be complete); the file is read by the safe document reader and the trajectory validated
    (finite joint values within bounds, one per DOF, at least one row) before anything runs.
    """
    from pathlib import Path

    from casplan.check import as_trajectory, trajectory_is_safe
    from casplan.result import FORMAT
    from casplan.spec.reader import read_document

    data = read_document(Path(path), "result file")
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        found = type(data).__name__ if not isinstance(data, dict) else repr(data.get("format"))
        raise CasplanError(f"{path}: not a casplan result (expected a JSON object with format "
                           f"{FORMAT!r}, got {found[:60]})")
    robot, dofs = data.get("robot"), data.get("dofs")
    if dofs != list(problem.dofs) or robot != problem.robot.name:
        raise CasplanError(f"{path}: the result is for {str(robot)[:60]} {str(dofs)[:200]}, the "
                           f"spec plans {problem.robot.name} {list(problem.dofs)}")
    trajectory = as_trajectory(data.get("trajectory"), len(problem.dofs), f"{path}: trajectory")
    report = trajectory_is_safe(trajectory, problem)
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
