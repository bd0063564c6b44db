"""``casplan bench humanoid``: Talos walks four steps (two cycles, eight phases) per back end.

The three phase problems (``specs/talos_*.yaml``) are compiled once; a first walk builds each
back end's per-problem state (Ipopt's ``nlpsol``, kept by the problems) and is timed apart;
then ``--runs`` walks are timed, each re-solving the same three problems with new parameters.
A walk's time is everything ``plan_walk`` does until every phase is solved and certified free
of self-collision (on two cores the certificates run in a worker beside the solves,
:mod:`casplan.humanoid.certifier`). Figures are medians over the runs.

``--json FILE``: ``{"benchmark": "humanoid", "runs": N, "steps": S, "step_length": L,
"compile_s": …, "load": [1, 5, 15 min load averages], "backends": {NAME: {...}}}``, per back end
(``ipopt``, ``sqp``) ``total_s`` (median walk [s]), ``cpu_s`` (median CPU time of a walk
in the walking process [s]: steadier than wall time on a shared machine; background
certificates are in ``check_s``), ``first_walk_s``, ``solve_s`` and ``check_s`` (medians of
the phases' solve and dense-check sums, wherever they ran), ``success`` (every phase of
every run), ``same_problems`` (every phase re-solved one of the three compiled problems) and
``phases``: per phase of the median run ``name``, ``status``, ``max_violation``,
``min_support_margin_m``, ``iterations`` and ``time_s``.
"""

from __future__ import annotations

import os
import statistics
import time
import warnings
from typing import Any

from casplan.bench import bench_parser, positive_int
from casplan.bench.report import write_json
from casplan.humanoid import WalkProblems, WalkResult, plan_walk
from casplan.robot import Robot

FEET = ["left_sole_link", "right_sole_link"]
BACKENDS = ("ipopt", "sqp")


def talos() -> Robot:
    """Talos at half-sitting with both soles on the ground."""
    robot = Robot.load("talos")
    robot.set_named_state("half_sitting")
    robot.place_on_ground(FEET)
    return robot


def _phase_rows(walk: WalkResult) -> list[dict]:
    return [{"name": p.name, "status": p.status, "max_violation": p.max_violation,
             "min_support_margin_m": p.min_support_margin_m,
             "iterations": p.result.iterations if p.result else 0, "time_s": p.solve_s}
            for p in walk.phases]


def _split(walk: WalkResult) -> tuple[float, float]:
    """(solve, dense check) seconds summed over the phases."""
    results = [p.result for p in walk.phases if p.result is not None]
    return (sum(r.timings["solve"] for r in results),
            sum(r.timings.get("check", 0.0) for r in results))


def run_backend(robot: Robot, problems: WalkProblems, solver: str, runs: int, steps: int,
                step_length: float) -> dict[str, Any]:
    """One back end: a first walk, then ``runs`` timed walks (medians, the median run's
    phases)."""
    first = plan_walk(robot, steps, step_length, solver=solver, phases=problems)
    walks, cpu = [], []
    for _ in range(runs):
        c0 = time.process_time()
        walks.append(plan_walk(robot, steps, step_length, solver=solver, phases=problems))
        cpu.append(time.process_time() - c0)
    ordered = sorted(walks, key=lambda w: w.timings["total"])
    median = ordered[len(ordered) // 2]
    splits = [_split(w) for w in walks]
    built = {id(p) for p in problems.problems.values()}
    return {
        "total_s": statistics.median(w.timings["total"] for w in walks),
        "cpu_s": statistics.median(cpu),
        "first_walk_s": first.timings["total"],
        "solve_s": statistics.median(s for s, _ in splits),
        "check_s": statistics.median(c for _, c in splits),
        "success": all(w.success for w in [first, *walks]),
        "same_problems": all(id(p.problem) in built for w in walks for p in w.phases),
        "message": median.message,
        "phases": _phase_rows(median),
    }


def format_report(data: dict) -> str:
    lines = [f"casplan bench humanoid: Talos, {data['steps']} steps of {data['step_length']} m "
             f"({2 * data['steps']} phases), medians of {data['runs']} walks; compile "
             f"{data['compile_s']:.2f} s once; load {data['load']}"]
    for name, b in data["backends"].items():
        lines.append(f"\n{name}: total {b['total_s']:.3f} s, CPU {b['cpu_s']:.3f} s (solve "
                     f"{b['solve_s']:.3f} s, dense check {b['check_s']:.3f} s; first walk "
                     f"{b['first_walk_s']:.3f} s), "
                     f"{'all phases converged' if b['success'] else b['message']}")
        lines.append(f"  {'phase':<38} {'status':<10} {'violation':>9} {'margin mm':>9} "
                     f"{'iter':>4} {'ms':>6}")
        for p in b["phases"]:
            lines.append(f"  {p['name']:<38} {p['status']:<10} {p['max_violation']:>9.1e} "
                         f"{p['min_support_margin_m'] * 1e3:>9.1f} {p['iterations']:>4} "
                         f"{p['time_s'] * 1e3:>6.1f}")
    return "\n".join(lines)


def main(argv: list[str]) -> int:
    parser = bench_parser("casplan bench humanoid", __doc__)
    parser.add_argument("--runs", type=positive_int, default=5, metavar="N",
                        help="timed walks per back end (default 5)")
    parser.add_argument("--steps", type=positive_int, default=4, help="steps per walk (4)")
    parser.add_argument("--step-length", type=float, default=0.1, help="[m] (0.1)")
    parser.add_argument("--backends", nargs="+", choices=BACKENDS, default=list(BACKENDS))
    args = parser.parse_args(argv)
    robot = talos()
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        problems = WalkProblems(robot)
    data: dict[str, Any] = {"benchmark": "humanoid", "runs": args.runs, "steps": args.steps,
                            "step_length": args.step_length,
                            "compile_s": time.perf_counter() - t0,
                            "load": [round(x, 2) for x in os.getloadavg()], "backends": {}}
    for name in args.backends:
        data["backends"][name] = run_backend(robot, problems, name, args.runs, args.steps,
                                             args.step_length)
    print(format_report(data))
    if args.json:
        print(f"wrote {write_json(args.json, data)}")
    return 0 if all(b["success"] for b in data["backends"].values()) else 3
