"""``casplan bench collision``: the collision targets, medians over ``--runs``.

1. The tutorial's arm_to_joint_target with the table (spec in specs/): solve time, and whether
   the result is safe (the dense check's time is reported apart).
2. One Panda waypoint against 20 boxes: discrete collision query + linearization (self included).
3. A 20-step Panda trajectory in a MotionBenchMaker scene: swept (continuous) + self collision
   evaluation and linearization of the whole trajectory.
4. MotionBenchMaker Panda ``bookshelf_small`` problem 1: the whole multi-start solve with its check.

``--json FILE``: ``{"benchmark": "collision", "runs": N, "rows": [...]}``, one row per figure
with ``case``, ``median_ms`` [ms], ``target_ms`` [ms], ``valid`` (the results were safe and
converged, the rows finite), ``ok`` (valid and the median within the target) and, for the
tutorial, ``check_ms`` (the dense check [ms]).
"""

from __future__ import annotations

import statistics
import time
import warnings
from pathlib import Path

import numpy as np

from casplan import data
from casplan.bench import bench_parser, positive_int
from casplan.bench.mbm import load_mbm, problem_spec
from casplan.bench.report import write_json
from casplan.compiler import compile as compile_problem
from casplan.robot import Robot
from casplan.solving import solve

ROOT = Path(__file__).resolve().parents[2]


def _median_ms(fn, runs: int) -> float:
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times) * 1e3


def tutorial_table(runs: int) -> dict:
    problem = compile_problem(ROOT / "specs" / "pr2_arm_to_joint_target_table.yaml")
    results = [solve(problem) for _ in range(runs)]
    return {"case": "tutorial joint target + table: solve",
            "median_ms": statistics.median(r.timings["solve"] for r in results) * 1e3,
            "check_ms": statistics.median(r.timings["check"] for r in results) * 1e3,
            "valid": all(r.safe and r.converged for r in results), "target_ms": 50}


def _finite(evaluated: tuple[np.ndarray, np.ndarray]) -> bool:
    """Whether a block evaluation's values and Jacobian entries are all finite."""
    return bool(all(np.isfinite(part).all() for part in evaluated))


def judged(row: dict) -> dict:
    """The row with ``ok``: valid and its median within its target."""
    return {**row, "ok": bool(row["valid"] and row["median_ms"] <= row["target_ms"])}


def _random_boxes(n: int, rng) -> list[dict]:
    boxes = []
    for i in range(n):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        centre = rng.uniform([-0.8, -0.8, 0.0], [0.8, 0.8, 1.2])
        while np.linalg.norm(centre[:2]) < 0.25:
            centre = rng.uniform([-0.8, -0.8, 0.0], [0.8, 0.8, 1.2])
        boxes.append({"name": f"box{i}", "type": "box", "size": rng.uniform(0.05, 0.3, 3).tolist(),
                      "pose": {"xyz": centre.tolist(), "wxyz": q.tolist()}})
    return boxes


def panda_waypoint(runs: int, robot: Robot) -> dict:
    rng = np.random.default_rng(0)
    mbm = load_mbm(data.mbm_file("panda"))
    q = np.asarray(mbm.problems["bookshelf_small"][0].start)
    spec = {"robot": {"urdf": str(data.robot_urdf("panda")), "start": q.tolist()},
            "scene": {"obstacles": _random_boxes(20, rng)},
            "basic_info": {"n_steps": 1, "manip": "+".join(mbm.joints), "start_fixed": False},
            "costs": [{"type": "collision", "params": {"coeffs": [20], "dist_pen": [0.03],
                                                       "continuous": False}}],
            "init_info": {"type": "stationary"}}
    problem = compile_problem(spec, robot)
    block = problem.blocks[1]
    return {"case": "Panda waypoint vs 20 boxes: query + linearization",
            "median_ms": _median_ms(lambda: block.evaluate(q), runs * 20),
            "valid": _finite(block.evaluate(q)), "target_ms": 0.3}


def _mbm_problem(robot: Robot, scene: str, index: int):
    mbm = load_mbm(data.mbm_file("panda"))
    return compile_problem(problem_spec(mbm.problems[scene][index], mbm, robot.urdf_path, robot),
                           robot)


def panda_swept(runs: int, robot: Robot) -> dict:
    problem = _mbm_problem(robot, "bookshelf_small", 0)
    x = problem.x_init.ravel()
    block = problem.blocks[1]
    return {"case": "Panda 20 steps, bookshelf_small: swept + self eval + linearization",
            "median_ms": _median_ms(lambda: block.evaluate(x), runs),
            "valid": _finite(block.evaluate(x)), "target_ms": 10}


def panda_mbm_solve(runs: int, robot: Robot) -> dict:
    problem = _mbm_problem(robot, "bookshelf_small", 0)
    results = [solve(problem) for _ in range(runs)]
    return {"case": "MBM bookshelf_small #1: multi-start solve + check",
            "median_ms": statistics.median(r.timings["total"] for r in results) * 1e3,
            "valid": all(r.success for r in results), "target_ms": 500}


def main(argv: list[str]) -> int:
    parser = bench_parser("casplan bench collision", __doc__)
    parser.add_argument("--runs", type=positive_int, default=10, metavar="N",
                        help="repetitions per figure: a positive integer (default 10)")
    args = parser.parse_args(argv)
    warnings.simplefilter("ignore")
    panda = Robot.load(data.robot_urdf("panda"))
    rows = [judged(r) for r in (
        tutorial_table(args.runs), panda_waypoint(args.runs, panda),
        panda_swept(args.runs, panda), panda_mbm_solve(max(args.runs // 2, 3), panda))]
    print(f"casplan bench collision: medians over {args.runs} runs")
    print(f"{'case':<68} {'median ms':>10} {'target ms':>10}  valid  ok")
    for r in rows:
        extra = f"  (dense check {r['check_ms']:.1f} ms)" if "check_ms" in r else ""
        print(f"{r['case']:<68} {r['median_ms']:>10.2f} {r['target_ms']:>10}  "
              f"{r['valid']!s:5}  {r['ok']!s:5}{extra}")
    if args.json:
        summary = {"benchmark": "collision", "runs": args.runs, "rows": rows}
        print(f"wrote {write_json(args.json, summary)}")
    return 0
