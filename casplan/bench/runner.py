"""Running benchmark problems in worker processes (or on a Ray cluster), with partial results.

Each worker keeps its robots loaded between problems. Every finished problem is appended to a
JSON-lines file at once, so an interrupted run keeps what it did; the returned list is in the
problems' order whatever executed them.
"""

from __future__ import annotations

import json
import os
import time
import warnings
import zlib
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np

from casplan.bench.problems import BenchProblem, problem_spec
from casplan.bench.progress import progress_bar
from casplan.bench.settings import BenchSettings

_ROBOTS: dict[str, tuple] = {}


def _robot(source: dict):
    """A worker-local robot per source, reset to its initial state for every problem."""
    from casplan.robot import Robot

    key = json.dumps(source, sort_keys=True)
    if key not in _ROBOTS:
        robot = Robot.load(source.get("urdf") or source["model"], srdf=source.get("srdf"))
        _ROBOTS[key] = (robot, robot.joint_values(robot.dof_names))
    robot, initial = _ROBOTS[key]
    robot.set_joint_values(initial, robot.dof_names)
    return robot


def _validity(problem, spec_problem) -> str | None:
    """Why a problem is invalid in our model (start or goal in collision), or None."""
    from casplan.check import collision_world

    world = collision_world(problem)
    for name, q in (("start", spec_problem.start), ("goal", spec_problem.goal)):
        contact = world.first_collision(world.poses_at(q, list(problem.dofs)))
        if contact is not None:
            return (f"{name} in collision: {contact.link_a} vs {contact.name_b}, "
                    f"depth {-contact.distance * 1e3:.1f} mm")
    return None


def random_waypoints(problem, key: str, count: int, tries: int = 50) -> list[list[float]]:
    """Up to ``count`` collision-free postures drawn uniformly within the joint limits
    (continuous joints in [−π, π]), seeded by the problem's key so runs repeat."""
    from casplan.check import collision_world

    if count <= 0:
        return []
    world = collision_world(problem)
    lower, upper = problem.robot.dof_limits(list(problem.dofs))
    lower, upper = np.clip(lower, -np.pi, np.pi), np.clip(upper, -np.pi, np.pi)
    rng = np.random.default_rng(zlib.crc32(key.encode()))
    found: list[list[float]] = []
    for _ in range(tries):
        q = rng.uniform(lower, upper)
        if world.first_collision(world.poses_at(q, list(problem.dofs))) is None:
            found.append(q.tolist())
            if len(found) == count:
                break
    return found


def _path_metrics(traj: np.ndarray) -> dict:
    steps = np.abs(np.diff(traj, axis=0))
    return {"path_length": float(np.linalg.norm(np.diff(traj, axis=0), axis=1).sum()),
            "max_joint_step": float(steps.max(initial=0.0))}


def run_problem(problem_data: dict, settings_data: dict) -> dict:
    """Solve one problem; returns its metrics (plain data, picklable)."""
    from casplan.problem import compile as compile_problem
    from casplan.solve import solve

    warnings.simplefilter("ignore")
    problem = BenchProblem(**problem_data)
    settings = BenchSettings(**settings_data)
    out = {"key": problem.key, "set": problem.set, "scene": problem.scene,
           "index": problem.index}
    t0 = time.perf_counter()
    compiled = compile_problem(problem_spec(problem, settings), _robot(problem.robot))
    reason = _validity(compiled, problem)
    if reason is not None:
        return {**out, "valid": False, "invalid_reason": reason}
    waypoints = list(compiled.spec.raw.init_info.waypoints)
    if settings.multi_init:
        waypoints += random_waypoints(compiled, problem.key, settings.random_waypoints)
    result = solve(compiled, time_limit=settings.time_limit, waypoints=waypoints)
    first = result.attempts[0]
    return {**out, "valid": True, "success": result.success,
            "first_init_success": bool(first["success"]), "init": result.init,
            "status": result.status, "safe": result.safe,
            "sqp_status_per_attempt": [a["status"] for a in result.attempts],
            "attempts": len(result.attempts), "time": result.timings["total"],
            "wall_time": time.perf_counter() - t0,
            "iterations": int(sum(a["iterations"] for a in result.attempts)),
            "min_clearance": (result.safety or {}).get("min_clearance"),
            **_path_metrics(result.trajectory)}


def _write(out_file: Path | None, row: dict) -> None:
    if out_file is not None:
        with out_file.open("a") as f:
            f.write(json.dumps(row) + "\n")


def run_all(problems: list[BenchProblem], settings: BenchSettings, workers: int | None = None,
            out_file: str | Path | None = None, ray_address: str | None = None,
            progress: bool = True) -> list[dict]:
    """Run every problem; results in the problems' order.

    Args:
        problems: The problems.
        settings: How they are posed and solved.
        workers: Worker processes (default the core count); 1 runs in this process.
        out_file: JSON-lines file that receives each result as it finishes (appended).
        ray_address: Run on this Ray cluster instead ("local" starts one here).
        progress: Show progress (tqdm's bar when installed, else a line per tenth).
    """
    out_path = Path(out_file) if out_file is not None else None
    payload = [(p.to_dict(), settings.model_dump()) for p in problems]
    bar = progress_bar(len(payload), "solving") if progress else None
    results: dict[int, dict] = {}

    def finished(i: int, row: dict) -> None:
        results[i] = row
        _write(out_path, row)
        if bar is not None:
            bar.update(1)

    if ray_address is not None:
        from casplan.bench.ray_backend import run_on_ray

        run_on_ray(payload, ray_address, finished)
    else:
        _run_local(payload, workers or os.cpu_count() or 1, finished)
    if bar is not None:
        bar.close()
    return [results[i] for i in range(len(payload))]


def _run_local(payload: list, workers: int, finished: Callable[[int, dict], None]) -> None:
    if workers <= 1:
        for i, args in enumerate(payload):
            finished(i, run_problem(*args))
        return
    with ProcessPoolExecutor(max_workers=workers) as pool:
        futures = {pool.submit(run_problem, *args): i for i, args in enumerate(payload)}
        for future in as_completed(futures):
            finished(futures[future], future.result())


def read_partial(path: str | Path) -> Iterable[dict]:
    """The rows of a JSON-lines results file (e.g. of an interrupted run)."""
    for line in Path(path).read_text().splitlines():
        if line.strip():
            yield json.loads(line)
