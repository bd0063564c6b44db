"""Running benchmark problems in worker processes (or on a Ray cluster), with partial results.

Each worker loads the robots once, before its first problem, and keeps them. Every finished
problem is appended to a JSON-lines file at once (:mod:`casplan.bench.journal`), so an
interrupted run keeps what it did; the returned list is in the problems' order whatever executed
them. Faults cost one problem each (:mod:`casplan.bench.pool`): a worker that dies records its
problem as ``crashed``, one that runs past ``time_limit + kill_after`` is killed and its problem
recorded as ``timeout``, a Python error in a problem as ``error`` — all three count as valid,
unsolved problems — and the run goes on with a new worker. A problem whose start or goal lies
outside the joint limits or in collision, or that casplan rejects (a
:class:`~casplan.errors.CasplanError`, e.g. from its spec), is invalid, with the reason. Ctrl-C
kills the workers and raises :class:`BenchInterrupted` with the rows finished so far.
"""

from __future__ import annotations

import contextlib
import functools
import json
import os
import time
import warnings
import zlib
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, TypeVar

import numpy as np

from casplan.bench.journal import append, read_partial
from casplan.bench.pool import ProcessBackend, Task, run_tasks
from casplan.bench.problems import BenchProblem, problem_spec
from casplan.bench.progress import progress_bar
from casplan.bench.settings import BenchSettings
from casplan.errors import CasplanError

if TYPE_CHECKING:
    from casplan.solving import Waypoints

__all__ = ["BenchInterrupted", "read_partial", "run_all", "run_problem"]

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


LIMIT_TOLERANCE = 1e-6
"""How far [rad or m] a start or goal may lie outside a joint's limits and still be valid."""


def _outside_limits(problem, spec_problem) -> str | None:
    """Why the start or goal lies outside the joint limits, or None."""
    dofs = list(problem.dofs)
    lower, upper = problem.robot.dof_limits(dofs)
    for name, values in (("start", spec_problem.start), ("goal", spec_problem.goal)):
        q = np.asarray(values, dtype=float)
        bad = np.flatnonzero(~((q >= lower - LIMIT_TOLERANCE) & (q <= upper + LIMIT_TOLERANCE)))
        if bad.size:
            j = int(bad[0])
            more = f" (and {bad.size - 1} more joints)" if bad.size > 1 else ""
            return (f"{name} outside the joint limits: {dofs[j]} = {q[j]:.6g}, limits "
                    f"[{lower[j]:.6g}, {upper[j]:.6g}]{more}")
    return None


def _validity(problem, spec_problem) -> str | None:
    """Why a problem is invalid in our model (start or goal outside the joint limits or in
    collision), or None."""
    from casplan.check import collision_world

    outside = _outside_limits(problem, spec_problem)
    if outside is not None:
        return outside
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


T = TypeVar("T")


@dataclass
class Stopwatch:
    """Seconds summed over the stretches it ran (:meth:`running`)."""

    seconds: float = 0.0

    @contextlib.contextmanager
    def running(self) -> Iterator[None]:
        """Add the seconds the ``with`` block takes."""
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.seconds += time.perf_counter() - t0


def timed(items: Iterator[T], watch: Stopwatch) -> Iterator[T]:
    """``items``, the seconds each takes to come (and the last, to find there is none)
    added to ``watch``."""
    while True:
        with watch.running():
            try:
                item = next(items)
            except StopIteration:
                return
        yield item


def _waypoints(compiled, problem: BenchProblem, settings: BenchSettings, sources: list[str],
               deadline: float, sampling: Stopwatch) -> tuple[list[np.ndarray], Waypoints]:
    """(lead, waypoints) of the multi-start: the set's own waypoints (or the settings'), else
    a function finding them — sampled paths, then postures derived from the robot and the
    scene (:mod:`casplan.waypoints`) — with a sampled path to lead when the straight line is
    blocked (:func:`_sampled`); the sources are recorded, the sampled paths' seconds on
    ``sampling``. ``deadline``: the end of the problem's budget (a ``time.perf_counter()``
    value)."""
    from casplan.waypoints import derived_waypoints, problem_seed

    own = list(compiled.spec.raw.init_info.waypoints)
    if not settings.multi_init:
        return [], own
    extra = functools.partial(random_waypoints, compiled, problem.key, settings.random_waypoints)
    if own or not settings.derived_waypoints:
        return [], own + extra()
    lead, paths = _sampled(compiled, problem, settings, sources, deadline, sampling)

    def find() -> Iterator[np.ndarray | list[float]]:
        yield from paths
        found = derived_waypoints(compiled, np.asarray(problem.goal, float),
                                  settings.derived_waypoints, settings.waypoint_samples,
                                  problem_seed(problem.key))
        sources.extend(c.source for c in found)
        yield from [c.q for c in found] + extra()

    return lead, find


def _sampled(compiled, problem: BenchProblem, settings: BenchSettings, sources: list[str],
             deadline: float, sampling: Stopwatch
             ) -> tuple[list[np.ndarray], Iterator[np.ndarray]]:
    """(lead, rest): the inner nodes of up to ``settings.sampled_paths`` sampled paths start →
    goal (:func:`casplan.sampling.seed.planned_starts`, seeds from the problem's key on, each
    searched only when the start before failed, for at most ``sampled_path_time`` and never
    into the budget's last :data:`~casplan.sampling.seed.SOLVE_RESERVE` seconds) — the first
    searched at once, to lead, when the straight line is blocked. All of it — the test of the
    straight line, the checker, the searches and their shortcuts — runs on ``sampling``."""
    from casplan.sampling.seed import planned_starts
    from casplan.waypoints import problem_seed

    with sampling.running():
        planned = planned_starts(compiled, compiled.x_init.reshape(compiled.n_steps, -1),
                                 settings.sampled_paths, settings.sampled_path_time,
                                 problem_seed(problem.key), deadline)

    def recorded(k: int, path: np.ndarray, search, before: str = "") -> np.ndarray:
        sources.append(f"sampled path {k} ({len(path)} nodes, {search.rounds} rounds, "
                       f"{search.seconds:.2f} s){before}")
        return path[1:-1]

    lead = [recorded(0, path, search, ", before the straight line")
            for path, search in planned.lead]
    rest = (recorded(len(lead) + k, path, search) for k, (path, search)
            in enumerate(timed(planned.rest, sampling)))
    return lead, rest


def _path_metrics(traj: np.ndarray) -> dict:
    steps = np.abs(np.diff(traj, axis=0))
    return {"path_length": float(np.linalg.norm(np.diff(traj, axis=0), axis=1).sum()),
            "max_joint_step": float(steps.max(initial=0.0))}


SPLIT = ("collision", "qp", "casadi", "check")
"""Parts of a problem's solve time (see :mod:`casplan.solving`); with ``sampling`` (the sampled
paths' stage), the rest is ``other``."""


def time_split(result, total: float, sampling: float = 0.0) -> dict[str, float]:
    """Seconds per part of the solve, summed over its attempts, ``sampling`` (the sampled
    paths' stage, :func:`_sampled`) and ``other`` (the rest of ``total``: building the views
    and QPs, the derived waypoints, bookkeeping)."""
    split = {k: sum(a.get("split", {}).get(k, 0.0) for a in result.attempts) for k in SPLIT}
    split["sampling"] = sampling
    split["other"] = max(total - sum(split.values()), 0.0)
    return split


def run_problem(problem_data: dict, settings_data: dict) -> dict:
    """Solve one problem; returns its metrics (plain data, picklable)."""
    from casplan.compiler import compile as compile_problem
    from casplan.solving import solve

    warnings.simplefilter("ignore")
    problem = BenchProblem(**problem_data)
    settings = BenchSettings(**settings_data)
    out = {"key": problem.key, "set": problem.set, "scene": problem.scene,
           "index": problem.index}
    t0, cpu0 = time.perf_counter(), time.process_time()
    compiled = compile_problem(problem_spec(problem, settings), _robot(problem.robot))
    reason = _validity(compiled, problem)
    if reason is not None:
        return {**out, "valid": False, "status": "invalid", "invalid_reason": reason}
    sources: list[str] = []
    sampling = Stopwatch()
    begun = time.perf_counter()  # the problem's budget starts now
    lead, waypoints = _waypoints(compiled, problem, settings, sources,
                                 begun + settings.time_limit, sampling)
    searched = time.perf_counter() - begun  # a leading path's search, before the solve
    result = solve(compiled, time_limit=max(settings.time_limit - searched, 0.0),
                   waypoints=waypoints, lead=lead)
    total = searched + result.timings["total"]
    first = result.attempts[0]
    return {**out, "valid": True, "success": result.success,
            "first_init_success": bool(first["success"]), "init": result.init,
            "status": result.status, "safe": result.safe,
            "sqp_status_per_attempt": [a["status"] for a in result.attempts],
            "attempt_records": [{k: a.get(k) for k in ("init", "success", "iterations", "time",
                                                       "costs")} for a in result.attempts],
            "attempts": len(result.attempts), "time": total,
            "wall_time": time.perf_counter() - t0, "cpu_time": time.process_time() - cpu0,
            "iterations": int(sum(a["iterations"] for a in result.attempts)),
            "min_clearance": (result.safety or {}).get("min_clearance"),
            "certified_clearance": (result.safety or {}).get("certified_clearance"),
            "dofs": list(result.dofs), "trajectory": result.trajectory.tolist(),
            "split": time_split(result, total, sampling.seconds),
            "waypoint_sources": sources,
            **_path_metrics(result.trajectory)}


def _identity(problem_data: dict) -> dict:
    problem = BenchProblem(**problem_data)
    return {"key": problem.key, "set": problem.set, "scene": problem.scene,
            "index": problem.index}


def guarded(task: Task, problem_data: dict, settings_data: dict) -> dict:
    """``task(problem_data, settings_data)``; a CasplanError makes the problem invalid."""
    try:
        return task(problem_data, settings_data)
    except CasplanError as err:
        return {**_identity(problem_data), "valid": False, "status": "invalid",
                "invalid_reason": str(err)}


def lost_row(problem: BenchProblem, status: str, reason: str, seconds: float) -> dict:
    """The row of a problem that did not return (``crashed``, ``timeout`` or ``error``): valid,
    not solved, its time the seconds it held its worker."""
    return {"key": problem.key, "set": problem.set, "scene": problem.scene,
            "index": problem.index, "valid": True, "success": False,
            "first_init_success": False, "status": status, "reason": reason, "time": seconds,
            "wall_time": seconds}


def preload(sources: list[dict], sampling: bool = False) -> None:
    """Load these robots into the worker's cache, the collision rows' and the certificate's
    compiled loops, and with ``sampling`` those of the sampled paths (run in each new
    worker)."""
    from casplan.sampling.checker import warm_up
    from casplan.solving import warm_up as warm_up_solve

    warnings.simplefilter("ignore")
    for source in sources:
        _robot(source)
    warm_up_solve()
    if sampling:
        warm_up()


class BenchInterrupted(KeyboardInterrupt):
    """Ctrl-C during :func:`run_all`; ``rows`` are the problems finished before, in order."""

    def __init__(self, rows: list[dict]) -> None:
        super().__init__(f"interrupted after {len(rows)} problems")
        self.rows = rows


def run_all(problems: list[BenchProblem], settings: BenchSettings, workers: int | None = None,
            out_file: str | Path | None = None, ray_address: str | None = None,
            progress: bool = True, done: dict[str, dict] | None = None,
            task: Task = run_problem) -> list[dict]:
    """Run every problem in worker processes; results in the problems' order.

    Args:
        problems: The problems.
        settings: How they are posed and solved; ``time_limit + kill_after`` [s] is the
            deadline of each problem.
        workers: Workers at the same time (default: the core count, or the Ray cluster's CPUs).
        out_file: JSON-lines file that receives each result as it finishes (appended).
        ray_address: Run on this Ray cluster instead ("local" starts one here).
        progress: Show progress (tqdm's bar when installed, else a line per tenth).
        done: Rows already finished, by key (a resumed run): those problems are not run.
        task: What a worker runs per problem (``task(problem dict, settings dict) -> row``; a
            module-level function).

    Raises:
        BenchInterrupted: Ctrl-C (the workers are killed; the rows finished so far attached).
    """
    out_path = Path(out_file) if out_file is not None else None
    results: dict[str, dict] = dict(done or {})
    todo = [p for p in problems if p.key not in results]
    bar = progress_bar(len(todo), "solving") if progress and todo else None

    def finished(i: int, row: dict) -> None:
        results[todo[i].key] = row
        append(out_path, row)
        if bar is not None:
            bar.update(1)

    def lost(i: int, status: str, reason: str, seconds: float) -> None:
        finished(i, lost_row(todo[i], status, reason, seconds))

    try:
        if todo:
            _run(todo, settings, workers, ray_address, task, finished, lost)
    except KeyboardInterrupt:
        raise BenchInterrupted([results[p.key] for p in problems if p.key in results]) from None
    finally:
        if bar is not None:
            bar.close()
    return [results[p.key] for p in problems]


def _run(todo: list[BenchProblem], settings: BenchSettings, workers: int | None,
         ray_address: str | None, task: Task, finished, lost) -> None:
    """The problems on local worker processes or on Ray actors."""
    tasks = [(p.to_dict(), settings.model_dump()) for p in todo]
    sources = list({json.dumps(p.robot, sort_keys=True): p.robot for p in todo}.values())
    work = functools.partial(guarded, task)
    init = functools.partial(preload, sources, settings.sampled_paths > 0)
    deadline = settings.time_limit + settings.kill_after
    from casplan.solving import warm_up as warm_up_solve

    warm_up_solve()  # compiled here once: the workers then load numba's cache
    if settings.sampled_paths > 0:
        from casplan.sampling.checker import warm_up

        warm_up()
    if ray_address is None:
        run_tasks(ProcessBackend(work, init), tasks, workers or os.cpu_count() or 1, deadline,
                  finished, lost)
        return
    from casplan.bench.ray_backend import RayBackend, cluster_cpus, connect

    started = connect(ray_address)
    try:
        run_tasks(RayBackend(work, init), tasks, workers or cluster_cpus(), deadline,
                  finished, lost)
    finally:
        if started:
            import ray

            ray.shutdown()
