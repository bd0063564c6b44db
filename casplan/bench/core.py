"""``casplan bench core``: compile and solve times of the tutorial specs with both QP backends.

Compile time is measured with the robot already loaded (the spec's robot section is replaced by
the loaded model); solve time is the SQP alone. Medians over ``--runs`` repetitions, and the
largest difference between the two backends' trajectories.

``--json FILE``: ``{"benchmark": "core", "runs": N, "rows": [...]}``, one row per (spec, QP
backend) with ``spec``, ``qp``, ``compile_ms`` and ``solve_ms`` (medians [ms]), ``status`` (of
the last solve), ``qp_solves`` and ``backend_gap`` (largest joint difference between the two
backends' trajectories [rad]).
"""

from __future__ import annotations

import statistics
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from casplan.bench import bench_parser, positive_int
from casplan.bench.report import write_json
from casplan.compiler import compile as compile_problem
from casplan.robot import Robot
from casplan.solving import solve
from casplan.spec import load_spec

SPECS = ("pr2_arm_to_joint_target.yaml", "pr2_arm_to_cart_target.yaml")
BACKENDS = ("osqp", "clarabel")


def _specs_dir() -> Path:
    return Path(__file__).resolve().parents[2] / "specs"


def _time_compile(spec, robot: Robot, runs: int) -> tuple[float, Any]:
    times, problem = [], None
    for _ in range(runs):
        t0 = time.perf_counter()
        problem = compile_problem(spec, robot)
        times.append(time.perf_counter() - t0)
    return statistics.median(times), problem


def _time_solve(problem, qp: str, runs: int) -> tuple[float, Any]:
    times, result = [], None
    for _ in range(runs):
        result = solve(problem, qp=qp)
        times.append(result.timings["solve"])
    return statistics.median(times), result


def run(runs: int, specs_dir: Path) -> list[dict]:
    """One row per (spec, backend): median compile and solve [s], status, QPs, and the gap."""
    robot = Robot.load("pr2")
    rows = []
    for name in SPECS:
        spec = load_spec(specs_dir / name)
        compile_s, problem = _time_compile(spec, robot, runs)
        trajectories = {}
        for qp in BACKENDS:
            solve_s, result = _time_solve(problem, qp, runs)
            trajectories[qp] = result.trajectory
            rows.append(
                {
                    "spec": name,
                    "qp": qp,
                    "compile_ms": compile_s * 1e3,
                    "solve_ms": solve_s * 1e3,
                    "status": result.status,
                    "qp_solves": result.qp_solves,
                }
            )
        gap = float(np.abs(trajectories["osqp"] - trajectories["clarabel"]).max())
        for row in rows[-len(BACKENDS) :]:
            row["backend_gap"] = gap
    return rows


def format_table(rows: list[dict]) -> str:
    head = (
        f"{'spec':<30} {'qp':<9} {'compile ms':>10} {'solve ms':>9} {'QPs':>4}  {'status':<10} gap"
    )
    lines = [head, "-" * len(head)]
    for r in rows:
        lines.append(
            f"{r['spec']:<30} {r['qp']:<9} {r['compile_ms']:>10.2f} {r['solve_ms']:>9.2f} "
            f"{r['qp_solves']:>4}  {r['status']:<10} {r['backend_gap']:.1e}"
        )
    return "\n".join(lines)


def main(argv: list[str]) -> int:
    parser = bench_parser("casplan bench core", __doc__)
    parser.add_argument("--runs", type=positive_int, default=15, metavar="N",
                        help="repetitions per figure: a positive integer, 10 or more for "
                             "steady medians (default 15)")
    parser.add_argument("--specs", type=Path, default=_specs_dir(), help="folder of the specs")
    args = parser.parse_args(argv)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rows = run(args.runs, args.specs)
    print(f"casplan bench core: medians over {args.runs} runs (compile with the robot loaded)")
    print(format_table(rows))
    if args.json:
        data = {"benchmark": "core", "runs": args.runs, "rows": rows}
        print(f"wrote {write_json(args.json, data)}")
    return 0
