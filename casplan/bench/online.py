"""``casplan bench online``: tesseract's online-planning benchmark, replanned by casplan.

The gantry + ABB IRB2400 workcell plans 12 waypoints from q = 0 to a tool0 pose while the
human cylinder moves (online_planning_reference.md): a full solve with the human at its zero
(world x = 3), then ``--ticks`` replans, the human at x = 3 + law(i) before replan i (default
law ``x: 0.5 + 0.3*sin(0.3*i), y: 0``; ``--human-law`` takes any law of the tick index i, e.g.
a faster sine ``x: 0.5 + 0.3*sin(0.6*i)`` or a step ``x: 0.5 + 0.3*step(i - 100)``). A replan
is :meth:`casplan.online.Replanner.step` — one SQP iteration warm-started from the last plan —
and its time is what is reported (the obstacle update is not in it, as in tesseract's loop):
mean, median and p95 [ms], and Hz = 1000 / mean. Every tick's plan is checked: its clearance to
the human over a dense check (between waypoints too, FCL on the actual shapes), its largest
constraint violation and Σ‖q[k+1] − q[k]‖². After the ticks the human goes back to where the
first replan had it and ``--settle`` more ticks run: Σdq² there is compared with the first
replan's (a full solve, since the human jumps 0.5 m then).

Modes (``--modes``): ``discrete`` (collision at waypoints 1…11), ``continuous`` (swept
segments) and ``none`` (no collision term). ``--knobs`` also measures tesseract's tuning knobs on
continuous collision — collision on every N-th segment only (the term's ``stride``), fewer
waypoints, SQP iterations per tick — as a table of speed against clearance. ``--view`` shows the
continuous run live in the viewer.

``--json FILE``: ``{"benchmark": "online", "ticks", "runs", "law", "load", "modes": {mode:
{"median_ms", "p95_ms", "mean_ms", "hz", "cpu_median_ms", "cpu_p95_ms", "first_solve_ms",
"min_dense_clearance_m" (over every tick after the first solve), "max_violation",
"median_violation", "sum_dq2" (the last tick's), "sum_dq2_first", "sum_dq2_settled",
"statuses"}}, "knobs": [{"knob", "mode", "median_ms", "p95_ms", "hz",
"min_dense_clearance_m", "sum_dq2"}]}``; medians over ``--runs`` runs.
"""

from __future__ import annotations

import os
import statistics
import time
import warnings
from dataclasses import dataclass, field

import numpy as np

from casplan.bench import bench_parser, positive_int
from casplan.bench.report import write_json
from casplan.online import OnlineSettings, Replanner, Tick
from casplan.online.laws import MotionLaw
from casplan.online.quality import dense_clearance, sum_dq2
from casplan.online.scenes import HUMAN, MODES, benchmark_problem, load_workcell, translation

REFERENCE_LAW = "x: 0.5 + 0.3*sin(0.3*i), y: 0"
TESSERACT = {"discrete": (16.90, 17.37, 18.97, 59.2), "continuous": (59.33, 57.48, 70.2, 16.9),
             "none": (0.49, 0.47, 0.61, 2021.0)}
"""tesseract's mean, median, p95 [ms] and Hz per mode (reference §5)."""


@dataclass
class Run:
    """One mode's run: per-tick times and quality."""

    wall: list[float] = field(default_factory=list)
    cpu: list[float] = field(default_factory=list)
    clearance: list[float] = field(default_factory=list)
    violation: list[float] = field(default_factory=list)
    statuses: dict[str, int] = field(default_factory=dict)
    first_solve: float = 0.0
    sum_dq2: float = 0.0
    sum_dq2_first: float = 0.0
    sum_dq2_settled: float = 0.0


def _tick(replanner: Replanner, base: np.ndarray, offset: np.ndarray, run: Run | None) -> Tick:
    replanner.update_obstacle(HUMAN, translation(base + offset))
    cpu = time.process_time()
    tick = replanner.step()
    if run is not None:
        run.cpu.append(time.process_time() - cpu)
        run.wall.append(tick.seconds)
        run.violation.append(tick.max_violation)
        run.statuses[tick.status.value] = run.statuses.get(tick.status.value, 0) + 1
    return tick


def run_mode(mode: str, law: MotionLaw, ticks: int, settle: int, workcell,
             settings: OnlineSettings | None = None, n_steps: int = 12, stride: int = 1,
             check: bool = True) -> Run:
    """The benchmark loop of one mode (see the module docstring). The dense checks run after
    the timed loop, each plan against the human where it was planned (so that they do not
    disturb the ticks' timing)."""
    problem = benchmark_problem(mode, n_steps=n_steps, stride=stride, workcell=workcell)
    base = problem.scene[HUMAN].T_world[:3, 3].copy()
    replanner = Replanner(problem, settings)
    run = Run()
    run.first_solve = replanner.step().seconds
    plans = []
    for i in range(ticks):
        tick = _tick(replanner, base, law.offset(i), run)
        plans.append((tick.trajectory, law.offset(i)))
        if i == 0:
            run.sum_dq2_first = sum_dq2(tick.trajectory)
    run.sum_dq2 = sum_dq2(replanner.trajectory)
    for trajectory, offset in plans if check else []:
        problem.collision.move_obstacle(HUMAN, translation(base + offset))
        run.clearance.append(dense_clearance(problem, trajectory, [HUMAN]).distance)
    for _ in range(settle):
        _tick(replanner, base, law.offset(0), None)
    run.sum_dq2_settled = sum_dq2(replanner.trajectory)
    return run


def summarize(runs: list[Run]) -> dict:
    """The JSON row of a mode: medians over runs of the runs' figures."""
    def med(values: list[float]) -> float:
        return float(statistics.median(values))

    means = [statistics.fmean(r.wall) * 1e3 for r in runs]
    clear = [min(r.clearance) for r in runs if r.clearance]
    out = {"median_ms": med([statistics.median(r.wall) * 1e3 for r in runs]),
           "p95_ms": med([float(np.percentile(r.wall, 95)) * 1e3 for r in runs]),
           "mean_ms": med(means), "hz": 1000.0 / med(means),
           "cpu_median_ms": med([statistics.median(r.cpu) * 1e3 for r in runs]),
           "cpu_p95_ms": med([float(np.percentile(r.cpu, 95)) * 1e3 for r in runs]),
           "first_solve_ms": med([r.first_solve * 1e3 for r in runs]),
           "min_dense_clearance_m": min(clear) if clear else None,
           "max_violation": max(max(r.violation) for r in runs),
           "median_violation": med([statistics.median(r.violation) for r in runs]),
           "sum_dq2": med([r.sum_dq2 for r in runs]),
           "sum_dq2_first": med([r.sum_dq2_first for r in runs]),
           "sum_dq2_settled": med([r.sum_dq2_settled for r in runs]),
           "statuses": runs[-1].statuses}
    return out


def _print_modes(rows: dict[str, dict], ticks: int, runs: int, law: str) -> None:
    print(f"casplan bench online: {ticks} replans after the full solve, {runs} run(s), "
          f"law '{law}', load {_load()}")
    head = (f"{'mode':<11} {'mean':>6} {'median':>7} {'p95':>6} {'Hz':>7} {'cpu':>5} "
            f"{'cpu95':>5} {'clear m':>8} {'viol':>8} {'Σdq²':>6} {'first':>6} {'settled':>7}"
            "  tesseract")
    print(head)
    for mode, r in rows.items():
        t = TESSERACT.get(mode)
        ref = f"{t[1]:.2f} ms / {t[3]:.0f} Hz" if t else ""
        clear = "n/a" if r["min_dense_clearance_m"] is None else \
            f"{r['min_dense_clearance_m']:.3f}"
        print(f"{mode:<11} {r['mean_ms']:6.2f} {r['median_ms']:7.2f} {r['p95_ms']:6.2f} "
              f"{r['hz']:7.0f} {r['cpu_median_ms']:5.2f} {r['cpu_p95_ms']:5.2f} {clear:>8} "
              f"{r['max_violation']:8.2g} {r['sum_dq2']:6.2f} {r['sum_dq2_first']:6.2f} "
              f"{r['sum_dq2_settled']:7.2f}  {ref}")
    print("times in ms per replan (cpu, cpu95: process time, median and p95); clear: the "
          "smallest dense clearance "
          "robot–human over every replan; viol: the largest constraint violation; Σdq²: the last "
          "replan's, the first replan's (a full solve) and after the human settled back")


def knobs(law: MotionLaw, ticks: int, workcell) -> list[dict]:
    """Tesseract's tuning knobs on continuous collision: speed against clearance."""
    cases = [("reference (stride 1, 12 waypoints, 1 iteration)", {}),
             ("collision on every 2nd segment", {"stride": 2}),
             ("collision on every 3rd segment", {"stride": 3}),
             ("8 waypoints", {"n_steps": 8}),
             ("2 SQP iterations per tick", {"settings": OnlineSettings(iterations=2)}),
             ("3 SQP iterations per tick", {"settings": OnlineSettings(iterations=3)}),
             ("trust box 0.01 (tesseract's)", {"settings": OnlineSettings(trust_box=0.01)})]
    rows = []
    for name, kw in cases:
        run = run_mode("continuous", law, ticks, 0, workcell, **kw)  # type: ignore[arg-type]
        row = summarize([run])
        rows.append({"knob": name, "mode": "continuous", **{k: row[k] for k in (
            "median_ms", "p95_ms", "hz", "min_dense_clearance_m", "sum_dq2")}})
    print(f"\ntuning knobs (continuous collision, {ticks} replans)")
    print(f"{'knob':<50} {'median ms':>9} {'p95 ms':>7} {'Hz':>6} {'clear m':>8} {'Σdq²':>6}")
    for r in rows:
        print(f"{r['knob']:<50} {r['median_ms']:9.2f} {r['p95_ms']:7.2f} {r['hz']:6.0f} "
              f"{r['min_dense_clearance_m']:8.3f} {r['sum_dq2']:6.2f}")
    return rows


def _load() -> str:
    try:
        return " ".join(f"{v:.2f}" for v in os.getloadavg())
    except OSError:
        return "n/a"


def main(argv: list[str]) -> int:
    parser = bench_parser("casplan bench online", __doc__)
    parser.add_argument("--ticks", type=positive_int, default=200, metavar="N",
                        help="replans after the full solve (default 200)")
    parser.add_argument("--runs", type=positive_int, default=1, metavar="N",
                        help="runs per mode; medians over them (default 1)")
    parser.add_argument("--modes", default=",".join(MODES), metavar="LIST",
                        help=f"comma-separated modes (default {','.join(MODES)})")
    parser.add_argument("--human-law", default=REFERENCE_LAW, metavar="LAW",
                        help=f"the human's offset per axis in the tick index i (default "
                             f"'{REFERENCE_LAW}')")
    parser.add_argument("--settle", type=int, default=100, metavar="N",
                        help="ticks with the human back at the first replan's place (default "
                             "100)")
    parser.add_argument("--knobs", action="store_true", help="also measure the tuning knobs")
    parser.add_argument("--view", action="store_true",
                        help="show the continuous run live in the viewer (no figures)")
    args = parser.parse_args(argv)
    law = MotionLaw(args.human_law, "--human-law")
    modes = [m.strip() for m in args.modes.split(",") if m.strip()]
    unknown = [m for m in modes if m not in MODES]
    if unknown:
        parser.error(f"--modes: unknown mode '{unknown[0]}'; expected {', '.join(MODES)}")
    warnings.simplefilter("ignore")
    workcell = load_workcell()
    if args.view:
        from casplan.viewer.online import view_benchmark

        return view_benchmark(law, args.ticks, workcell)
    rows = {m: summarize([run_mode(m, law, args.ticks, args.settle, workcell)
                          for _ in range(args.runs)]) for m in modes}
    _print_modes(rows, args.ticks, args.runs, args.human_law)
    table = knobs(law, args.ticks, workcell) if args.knobs else []
    if args.json:
        data = {"benchmark": "online", "ticks": args.ticks, "runs": args.runs,
                "law": args.human_law, "load": _load(), "modes": rows, "knobs": table}
        print(f"wrote {write_json(args.json, data)}")
    return 0
