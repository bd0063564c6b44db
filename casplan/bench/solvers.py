"""``casplan bench solvers``: SQP-OSQP, SQP-Clarabel and Ipopt on every spec in ``specs/``.

For each spec and solver: the median solve time over ``--runs`` (the robot loaded and the
problem compiled beforehand; the dense collision check, when the spec has a collision term, is
included, since it decides success), iterations (SQP: accepted steps; Ipopt: its iterations,
summed over rounds with ``linearize``), the final cost, the largest constraint violation, the
status and whether the dense check passed. ``ipopt/linearize`` is the outer-loop way of handling
the rows outside the graph (see :mod:`casplan.nlp`); ``--python-terms`` adds the tutorial's
this_side_up problem with its 'up' constraints written in Python (numerical and symbolic).

``--json FILE``: ``{"benchmark": "solvers", "runs": N, "rows": [...]}``, one row per (spec,
solver) with ``spec``, ``solver``, ``time_ms`` (median [ms]), ``iterations``, ``cost``,
``cost_gap`` (over the best solver's cost on the spec), ``traj_gap`` (largest joint difference
from the first solver's trajectory [rad]), ``max_violation``, ``status`` and ``safe`` (the dense
check; null without a collision term).
"""

from __future__ import annotations

import dataclasses
import functools
import statistics
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from casplan.bench import bench_parser, positive_int
from casplan.bench.report import write_json
from casplan.compiler import compile as compile_problem
from casplan.errors import CasplanError
from casplan.robot import Robot
from casplan.solving import solve
from casplan.spec import load_spec

SOLVERS: dict[str, dict] = {
    "sqp/osqp": {"solver": "sqp", "qp": "osqp"},
    "sqp/clarabel": {"solver": "sqp", "qp": "clarabel"},
    "ipopt": {"solver": "ipopt"},
    "ipopt/callback": {"solver": "ipopt", "external": "callback"},
    "ipopt/linearize": {"solver": "ipopt", "external": "linearize"},
}


def _specs_dir() -> Path:
    return Path(__file__).resolve().parents[2] / "specs"


def _problem(path: Path, external: str | None):
    """The spec at ``path`` compiled with its own (freshly loaded) robot; with ``external``, its
    solver.ipopt.external set to it."""
    spec = load_spec(path)
    if external is None:
        return compile_problem(spec)
    data = spec.to_dict()
    solver = dict(data.get("solver", {}))
    solver["ipopt"] = {**solver.get("ipopt", {}), "external": external}
    data["solver"] = solver
    return compile_problem(dataclasses.replace(load_spec(data), base_dir=spec.base_dir))


def measure(make_problem, settings: dict, runs: int) -> dict:
    """Median time and the last result's figures of one (problem, solver) pair."""
    problem = make_problem(settings.get("external"))
    solve(problem, solver=settings["solver"], qp=settings.get("qp"))  # warm-up (first calls)
    times, result = [], None
    for _ in range(runs):
        t0 = time.perf_counter()
        result = solve(problem, solver=settings["solver"], qp=settings.get("qp"))
        times.append(time.perf_counter() - t0)
    assert result is not None, "runs must be at least 1"
    return {"time_ms": statistics.median(times) * 1e3, "iterations": result.iterations,
            "cost": result.total_cost, "max_violation": result.max_violation,
            "status": result.status, "safe": result.safe, "trajectory": result.trajectory}


MakeProblem = Callable[[str | None], Any]
"""external mode (None: the spec's own) → a compiled problem."""


def _spec_cases(specs_dir: Path) -> list[tuple[str, MakeProblem]]:
    paths = sorted(p for p in specs_dir.iterdir() if p.suffix in (".yaml", ".yml", ".json"))
    return [(p.name, functools.partial(_problem, p)) for p in paths]


def _python_cases() -> list[tuple[str, MakeProblem]]:
    """The this_side_up problem of examples/03 (numerical and symbolic 'up' constraints)."""
    import importlib.util

    path = Path(__file__).resolve().parents[2] / "examples" / "03_this_side_up.py"
    module_spec = importlib.util.spec_from_file_location("this_side_up", path)
    if module_spec is None or module_spec.loader is None:
        raise CasplanError(f"{path}: cannot load the example")
    ex = importlib.util.module_from_spec(module_spec)
    module_spec.loader.exec_module(ex)
    from casplan.ik import solve_ik

    robot = Robot.load("pr2")
    endpoint = solve_ik(robot, "rightarm", ex.LINK, ex.XYZ_TARGET, [1, 0, 0, 0])
    cases: list[tuple[str, MakeProblem]] = []
    for diff in ("numerical", "symbolic"):
        def make(external, diff=diff):
            request = ex.make_request(endpoint)
            if external is not None:
                request["solver"] = {"ipopt": {"external": external}}
            problem = compile_problem(request, robot)
            ex.add_up_terms(problem, diff, False)
            return problem

        cases.append((f"this_side_up ({diff})", make))
    return cases


def run(runs: int, specs_dir: Path, solvers: list[str], python_terms: bool) -> list[dict]:
    """One row per (case, solver)."""
    cases = _spec_cases(specs_dir) + (_python_cases() if python_terms else [])
    rows = []
    for name, make in cases:
        best = None
        for label in solvers:
            row = {"spec": name, "solver": label, **measure(make, SOLVERS[label], runs)}
            rows.append(row)
            best = row["cost"] if best is None else min(best, row["cost"])
        for row in rows[-len(solvers) :]:
            row["cost_gap"] = row["cost"] - best
            row["traj_gap"] = float(np.abs(row["trajectory"] - rows[-len(solvers)]["trajectory"]
                                           ).max())
    return rows


def format_table(rows: list[dict]) -> str:
    head = (f"{'spec':<36} {'solver':<16} {'time ms':>8} {'iters':>5} {'cost':>9} "
            f"{'Δcost':>8} {'max viol':>8}  {'status':<16} safe")
    lines = [head, "-" * len(head)]
    for r in rows:
        safe = "-" if r["safe"] is None else ("yes" if r["safe"] else "NO")
        lines.append(f"{r['spec']:<36} {r['solver']:<16} {r['time_ms']:>8.1f} "
                     f"{r['iterations']:>5} {r['cost']:>9.5f} {r['cost_gap']:>8.1e} "
                     f"{r['max_violation']:>8.1e}  {r['status']:<16} {safe}")
    return "\n".join(lines)


def main(argv: list[str]) -> int:
    parser = bench_parser("casplan bench solvers", __doc__)
    parser.add_argument("--runs", type=positive_int, default=5, metavar="N",
                        help="repetitions per figure: a positive integer (default 5)")
    parser.add_argument("--specs", type=Path, default=_specs_dir(), help="folder of the specs")
    parser.add_argument("--solvers", default="sqp/osqp,sqp/clarabel,ipopt",
                        help=f"comma-separated, from {', '.join(SOLVERS)}")
    parser.add_argument("--python-terms", action="store_true",
                        help="also the this_side_up problem with Python-written constraints")
    args = parser.parse_args(argv)
    solvers = [s.strip() for s in args.solvers.split(",") if s.strip()]
    unknown = [s for s in solvers if s not in SOLVERS]
    if unknown:
        parser.error(f"unknown solver(s) {unknown}; known: {', '.join(SOLVERS)}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rows = run(args.runs, args.specs, solvers, args.python_terms)
    print(f"casplan bench solvers: medians over {args.runs} runs (solve + dense check; "
          "Δcost against the best solver on the spec)")
    print(format_table(rows))
    if args.json:
        table = [{k: v for k, v in row.items() if k != "trajectory"} for row in rows]
        data = {"benchmark": "solvers", "runs": args.runs, "rows": table}
        print(f"wrote {write_json(args.json, data)}")
    return 0
