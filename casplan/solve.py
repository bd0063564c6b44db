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


ESCALATION_FACTOR = 10.0
"""Factor on the collision coefficients per escalation."""
ESCALATION_SWEEP_STEP = 0.25
"""Largest joint step [rad] of a swept piece once escalated (see casplan.collision.sweep)."""


def _time_left(time_limit: float | None, t0: float, sqp) -> bool:
    """Whether time remains (and give the SQP what is left)."""
    if time_limit is None:
        return True
    left = time_limit - (time.perf_counter() - t0)
    if sqp is not None:
        sqp.params = dataclasses.replace(sqp.params, max_time=max(left, 0.0))
    return left > 0


def _escalate(problem, run, label, result, check, attempts, times: int, time_left) -> Result:
    """Re-solve an unsafe result with heavier collision costs and finer sweeps.

    A trajectory that converged yet fails the dense check usually collides between waypoints
    where the two-pose swept hull misses the arc, or sits where the penalty was too cheap:
    each escalation multiplies the collision coefficients by 10 and sweeps segments in pieces
    of at most ESCALATION_SWEEP_STEP. Weights and sweeps are restored afterwards.
    """
    factor = 1.0
    sweeps = [(b, b.max_sweep_step) for b in problem.blocks if hasattr(b, "max_sweep_step")]
    try:
        for _ in range(times):
            if result.success or result.safe is not False or not time_left():
                break
            problem.scale_weights("collision", ESCALATION_FACTOR)
            factor *= ESCALATION_FACTOR
            for block, step in sweeps:
                block.max_sweep_step = min(step, ESCALATION_SWEEP_STEP)
            result = _attempt(problem, run, f"{label} (collision ×{factor:g})",
                              result.trajectory, check)
            attempts.append(result.attempt_summary())
    finally:
        if factor != 1.0:
            problem.scale_weights("collision", 1.0 / factor)
        for block, step in sweeps:
            block.max_sweep_step = step
    return result


def solve(problem, solver: str | None = None, qp: str | None = None,
          params: SQPParams | None = None, x_init: np.ndarray | None = None, callback=None,
          waypoints: list | None = None, check: bool | None = None,
          time_limit: float | None = None, escalate: int | None = None) -> Result:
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
        escalate: Collision escalations per start (default: ``solver.collision_escalation``):
            a start whose result fails the dense check is re-solved from that result with the
            collision coefficients ×10, up to this many times.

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
    escalate = problem.spec.raw.solver.collision_escalation if escalate is None else escalate
    t0 = time.perf_counter()
    for label, start in _starts(problem, x_init, waypoints):
        if not _time_left(time_limit, t0, sqp) and result is not None:
            break
        result = _attempt(problem, run, label, start, check)
        attempts.append(result.attempt_summary())
        if check and not result.success and result.safe is False:
            result = _escalate(problem, run, label, result, check, attempts, escalate,
                               lambda: _time_left(time_limit, t0, sqp))
        if result.success or result.status == "stopped_by_callback":
            break
    result.attempts = attempts
    result.timings["total"] = sum(a["time"] for a in attempts)
    return result
