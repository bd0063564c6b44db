"""``casplan.solve``: run the solver the spec chooses, check the result, try more starts.

For a problem with collision terms, every attempt is checked densely
(:func:`casplan.check.trajectory_is_safe`); a result is a success only when the check passes
and the constraints hold. With waypoint postures (``init_info.waypoints`` or ``waypoints=``), a
failed first attempt is followed by start → waypoint → goal starts, as the original benchmark
does, until one succeeds; the result records every attempt and which one won.
"""

from __future__ import annotations

import time

import numpy as np

from casplan.errors import SolverNotFound, SpecError
from casplan.init import waypoint_path
from casplan.result import Result, make_result
from casplan.sqp import SQP, SQPParams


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


def _attempt(problem, sqp: SQP, label: str, start: np.ndarray, qp: str, callback,
             check: bool) -> Result:
    result = make_result(problem, sqp.solve(start.reshape(-1), callback=callback), f"sqp/{qp}")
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
          waypoints: list | None = None, check: bool | None = None) -> Result:
    """Solve a compiled problem.

    Args:
        problem: From :func:`casplan.compile`.
        solver: ``sqp`` (default: the spec's ``solver.type``).
        qp: QP backend of the SQP, ``osqp`` or ``clarabel`` (default: the spec's ``solver.qp``).
        params: SQP parameters (default: the spec's ``solver.params``).
        x_init: (n_steps, n_dof) initial trajectory (default: the spec's ``init_info``).
        callback: Called after each accepted step with (record, x); returning False stops.
        waypoints: Postures (n_dof each) for further starts (default: ``init_info.waypoints``).
        check: Run the dense safety check (default: when the problem has a collision term).

    Returns:
        The first successful attempt, or the last one; a failed solve still returns its
        trajectory with a status saying why. ``attempts`` summarizes every attempt.
    """
    solver = solver or problem.spec.raw.solver.type
    if solver != "sqp":
        raise SolverNotFound(f"solver '{solver}' is not available; available: sqp")
    qp = qp or problem.spec.raw.solver.qp
    if qp == "auto":
        qp = "clarabel" if problem.has_collision else "osqp"
    sqp = _make_sqp(problem, qp, params)
    check = problem.has_collision if check is None else check
    waypoints = problem.spec.raw.init_info.waypoints if waypoints is None else waypoints
    attempts, result = [], None
    for label, start in _starts(problem, x_init, waypoints):
        result = _attempt(problem, sqp, label, start, qp, callback, check)
        attempts.append(result.attempt_summary())
        if result.success or result.status == "stopped_by_callback":
            break
    result.attempts = attempts
    result.timings["total"] = sum(a["time"] for a in attempts)
    return result
