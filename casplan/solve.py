"""``casplan.solve``: run the solver the spec chooses, check the result, try more starts.

For a problem with collision terms, every attempt is checked densely
(:func:`casplan.check.trajectory_is_safe`); a result is a success only when the check passes
and the constraints hold. With waypoint postures (``init_info.waypoints`` or ``waypoints=``), a
failed first attempt is followed by start → waypoint → goal starts, as the original benchmark
does, until one succeeds; the result records every attempt and which one won.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from casplan.errors import CasplanError, SolverNotFound, SpecError, did_you_mean
from casplan.init import waypoint_path
from casplan.result import Result, make_result
from casplan.sqp import SQP, SQPParams

SOLVERS = ("sqp", "ipopt")


def _make_sqp(problem, qp: str, params: SQPParams | None) -> SQP:
    options = problem.spec.raw.solver.qp_options.get(qp, {})
    try:
        return SQP(problem, params or problem.spec.sqp_params, qp=qp, qp_options=options)
    except ValueError as err:
        raise SpecError(f"solver.qp_options.{qp}", str(err)) from err


def _starts(problem, x_init, waypoints) -> list[tuple[str, np.ndarray]]:
    """(label, initial trajectory) of every attempt, in order."""
    first = problem.x_init if x_init is None else np.asarray(x_init, float)
    first = first.reshape(problem.n_steps, problem.n_dof)
    starts = [(problem.spec.raw.init_info.type if x_init is None else "given", first)]
    for i, wp in enumerate(waypoints):
        wp = np.asarray(wp, float)
        if wp.shape != (problem.n_dof,):
            raise SpecError(f"init_info.waypoints[{i}]",
                            f"expected {problem.n_dof} values (one per DOF), got {wp.size}")
        starts.append((f"waypoint {i}", waypoint_path(first[0], wp, first[-1], problem.n_steps)))
    return starts


def _ipopt_runner(problem, callback, time_limit: float | None):
    """x → Result through Ipopt (:mod:`casplan.nlp`), options from the spec's solver.ipopt."""
    from casplan.nlp import IpoptSolver

    if callback is not None:
        raise CasplanError("an iteration callback needs solver 'sqp'; Ipopt runs without one")
    options = dict(problem.spec.raw.solver.ipopt)
    if time_limit is not None:
        options.setdefault("max_wall_time", float(time_limit))
    return IpoptSolver(problem, options).solve


def _attempt(problem, run, label: str, start: np.ndarray, check: bool) -> Result:
    result = run(start.reshape(-1))
    if check:
        from casplan.check import trajectory_is_safe

        t0 = time.perf_counter()
        report = trajectory_is_safe(result.trajectory, problem)
        result.safe, result.safety = report.safe, report.to_dict()
        result.timings["check"] = time.perf_counter() - t0
    result.init = label
    return result


def solve(problem, solver: str | None = None, qp: str | None = None,
          params: SQPParams | None = None, x_init: np.ndarray | None = None, callback=None,
          waypoints: list | None = None, check: bool | None = None,
          time_limit: float | None = None) -> Result:
    """Solve a compiled problem.

    Args:
        problem: From :func:`casplan.compile`.
        solver: ``sqp`` or ``ipopt`` (default: the spec's ``solver.type``); Ipopt options come
            from the spec's ``solver.ipopt`` (:mod:`casplan.nlp`).
        qp: QP backend of the SQP, ``osqp`` or ``clarabel`` (default: the spec's ``solver.qp``).
        params: SQP parameters (default: the spec's ``solver.params``).
        x_init: (n_steps, n_dof) initial trajectory (default: the spec's ``init_info``).
        callback: Called after each accepted step with (record, x); returning False stops.
        waypoints: Postures (n_dof each) for further starts (default: ``init_info.waypoints``).
        check: Run the dense safety check (default: when the problem has a collision term).
        time_limit: Seconds for all attempts together; each attempt's SQP gets what is left
            (its ``max_time``), and no attempt starts once it is spent.

    Returns:
        The first successful attempt, or the last one; a failed solve still returns its
        trajectory with a status saying why. ``attempts`` summarizes every attempt.
    """
    solver = solver or problem.spec.raw.solver.type
    if solver not in ("sqp", "ipopt"):
        raise SolverNotFound(f"solver '{solver}' is not available{did_you_mean(solver, SOLVERS)}"
                             f"; available: {', '.join(SOLVERS)}")
    sqp = None
    if solver == "ipopt":
        run = _ipopt_runner(problem, callback, time_limit)
    else:
        qp = qp or problem.spec.raw.solver.qp
        if qp == "auto":
            qp = "clarabel" if problem.has_collision else "osqp"
        sqp = _make_sqp(problem, qp, params)

        def run(x: np.ndarray, qp: str = qp) -> Result:
            return make_result(problem, sqp.solve(x, callback=callback), f"sqp/{qp}")
    from casplan.viewer.interactive import wrap_callback  # casplan.set_interactive(True)

    callback = wrap_callback(problem, callback)
    check = problem.has_collision if check is None else check
    waypoints = problem.spec.raw.init_info.waypoints if waypoints is None else waypoints
    attempts, result = [], None
    t0 = time.perf_counter()
    for label, start in _starts(problem, x_init, waypoints):
        if time_limit is not None:
            left = time_limit - (time.perf_counter() - t0)
            if left <= 0 and result is not None:
                break
            if sqp is not None:
                sqp.params = dataclasses.replace(sqp.params, max_time=max(left, 0.0))
        result = _attempt(problem, run, label, start, check)
        attempts.append(result.attempt_summary())
        if result.success or result.status == "stopped_by_callback":
            break
    result.attempts = attempts
    result.timings["total"] = sum(a["time"] for a in attempts)
    return result
