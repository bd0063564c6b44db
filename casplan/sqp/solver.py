"""The trust-region SQP with ℓ1 penalties: the sco algorithm of the original TrajOpt.

Penalty loop → convexify loop → trust-region loop. At x the rows are linearized into a convex
model (:class:`~casplan.sqp.convexify.ConvexModel`); the QP inside a trust box of half-width Δ
gives x'. With merit m(·) (costs + μ·violations) and model merit m̂(·):

    approx = m(x) − m̂(x'),  exact = m(x) − m(x'),  ratio = exact / approx

A round converges when approx < min_approx_improve, approx / m(x) < min_approx_improve_frac or
Δ < min_trust_box_size. A step is accepted when exact > 0 and ratio ≥ improve_ratio_threshold
(Δ ← 1.5Δ), else rejected (Δ ← 0.1Δ). After each round, every constraint group still violated
beyond cnt_tolerance has its own μ multiplied by merit_coeff_increase_ratio. Unlike the original,
the iteration limit ends only the round, Δ is reset each round, the trial point is evaluated
exactly (so rejected steps see fresh contacts), and ``max_time`` works.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from casplan.qp import QP, QPBackend, QPSolution, make_with_fallback
from casplan.sqp.convexify import ConvexModel
from casplan.sqp.model import NLProblem, group_max, row_penalties, row_violations
from casplan.sqp.params import SQPParams
from casplan.sqp.project import project_point
from casplan.sqp.result import IterationRecord, SQPResult, SQPStatus

STANDING = 10.0
"""A violation *stands* (:attr:`SQPParams.penalty_patience`) above this many
``cnt_tolerance``: below it, a curved equality's ℓ1 steps wander a few tolerances off and
back as they slide along it (the unit circle's: 1e-5 to 6e-4), which a higher μ only slows."""

Callback = Callable[[IterationRecord, np.ndarray], bool | None]


class _Stop(Exception):
    def __init__(self, status: SQPStatus, message: str) -> None:
        self.status, self.message = status, message


class SQP:
    """A trust-region SQP bound to one problem; reusable across solves (state is per solve).

    Args:
        problem: The problem (see :class:`~casplan.sqp.model.NLProblem`).
        params: Algorithm parameters.
        qp: Name of the QP backend (``osqp`` or ``clarabel``).
        qp_options: Settings passed to the backend.
    """

    def __init__(
        self,
        problem: NLProblem,
        params: SQPParams | None = None,
        qp: str = "osqp",
        qp_options: dict[str, Any] | None = None,
        qp_fallback: str | None = "clarabel",
    ) -> None:
        self.problem = problem
        self.params = params or SQPParams()
        self.model = ConvexModel(problem)
        self.qp_name, self.qp_fallback = qp, qp_fallback
        self._qp_options = dict(qp_options or {})
        self.backend: QPBackend = make_with_fallback(qp, qp_fallback, **self._qp_options)
        """The model QPs' backend: ``qp`` with its options, and — unless ``qp_fallback`` is None
        or the same — a :class:`~casplan.qp.FallbackBackend` policy: when ``qp`` fails a QP
        (e.g. OSQP's iteration cap on a badly scaled QP) the fallback solves it once."""

    def solve_qp(self, qp: QP) -> tuple[QPSolution, int]:
        """Solve one model QP through the backend policy: (solution, backend solves used)."""
        sol = self.backend.solve(qp)
        return sol, 2 if "fallback_from" in sol.extras else 1

    def merit(self, values: np.ndarray, mu: np.ndarray) -> float:
        """Exact (or, given model values, model) merit of residual values."""
        return float(row_penalties(values, self.problem.rows, mu).sum())

    def solve(self, x_init: np.ndarray, callback: Callback | None = None,
              time_limit: float | None = None) -> SQPResult:
        """Run the SQP from x_init (projected first onto the bounds and linear constraints).

        Args:
            x_init: (n,) initial point.
            callback: Called after each accepted step with (record, x); False stops the solve.
            time_limit: Seconds for this solve (the smaller of it and ``params.max_time``).
        """
        max_time = self.params.max_time if time_limit is None else min(self.params.max_time,
                                                                       time_limit)
        run = _Run(self, np.asarray(x_init, dtype=float), callback, max_time)
        return run.execute()


class _Run:
    """The state of one solve."""

    def __init__(self, sqp: SQP, x_init: np.ndarray, callback: Callback | None,
                 max_time: float) -> None:
        self.sqp, self.p, self.params = sqp, sqp.problem, sqp.params
        self.callback, self.max_time = callback, max_time
        self.start = time.perf_counter()
        rows = self.p.rows
        self.mu = np.where(rows.group_is_constraint, self.params.merit_error_coeff, 1.0)
        self.log: list[IterationRecord] = []
        self.n_qp = self.n_eval = self.iteration = 0
        self.standing: np.ndarray | None = None
        """The terms whose violation stood in the last round (``penalty_patience``)."""
        self._model_violations = np.zeros(0)
        self.x_init = x_init
        self.x = x_init
        self.values: np.ndarray = np.zeros(0)
        self.jac: np.ndarray = np.zeros(0)
        self._evaluated = False

    def evaluate(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Residuals and Jacobian at x; a non-finite one stops the solve, naming its row (the
        last accepted point is what the result returns)."""
        self.n_eval += 1
        values, jac = self.p.evaluate(x)
        if not (np.all(np.isfinite(values)) and np.all(np.isfinite(jac))):
            bad = ~np.isfinite(values)
            if bad.any():
                row, what = int(np.flatnonzero(bad)[0]), f"value {values[bad][0]}"
            else:
                entry = int(np.flatnonzero(~np.isfinite(jac))[0])
                row, what = int(self.p.jac_rows[entry]), f"Jacobian {jac[entry]}"
            where = "the initial point" if self.n_eval == 1 else "a trial point"
            raise _Stop(SQPStatus.EVALUATION_FAILED,
                        f"{self.p.rows.describe_row(row)} is not finite at {where} ({what}); "
                        "the last finite point is returned")
        return values, jac

    def execute(self) -> SQPResult:
        status, message = SQPStatus.PENALTY_ITERATION_LIMIT, ""
        try:
            self.x = self._project()
            self.values, self.jac = self.evaluate(self.x)
            self._evaluated = True
            status, message = self._penalty_loop()
        except _Stop as stop:
            status, message = stop.status, stop.message
        return self._result(status, message)

    def _project(self) -> np.ndarray:
        sqp = self.sqp
        backend = make_with_fallback(sqp.qp_name, sqp.qp_fallback, **sqp._qp_options)
        self.n_qp += 1
        x, status = project_point(self.p, self.x_init, backend)
        if status == "primal_infeasible":
            raise _Stop(SQPStatus.QP_FAILED, "the bounds and linear constraints are infeasible "
                        f"(projection of the initial trajectory, {backend.name})")
        if status not in ("solved", "solved_inaccurate"):
            raise _Stop(SQPStatus.QP_FAILED, "the projection of the initial trajectory onto the "
                        f"bounds and linear constraints failed ({backend.name}: {status})")
        return x

    def _penalty_loop(self) -> tuple[SQPStatus, str]:
        pr = self.params
        previous = np.inf
        for round_index in range(pr.max_merit_coeff_increases):
            outcome = self._round(round_index)
            viol = self._violations()
            violated = viol > pr.cnt_tolerance
            worst = float(viol.max(initial=0.0))
            if pr.stall_iterations > 0 and violated.any() and worst > 0.9 * previous:
                raise _Stop(SQPStatus.STALLED, f"stalled: violation {worst:.3g} did not fall "
                                               f"in penalty round {round_index}")
            previous = worst
            if not violated.any():
                if outcome == "converged":
                    return SQPStatus.CONVERGED, "converged with all constraints satisfied"
                return SQPStatus.ITERATION_LIMIT, (
                    f"constraints satisfied, but the round reached max_iter = {pr.max_iter}"
                )
            if outcome == "violation_stands" and self.standing is not None:
                violated &= self.standing  # the others' violations are still falling
            self.mu = np.where(violated, self.mu * pr.merit_coeff_increase_ratio, self.mu)
        return SQPStatus.PENALTY_ITERATION_LIMIT, (
            f"constraints still violated after {pr.max_merit_coeff_increases} penalty rounds"
        )

    def _round(self, round_index: int) -> str:
        """One convexify loop; returns 'converged', 'iteration_limit' or 'violation_stands'
        (:attr:`SQPParams.penalty_patience`: :attr:`standing` then holds the terms whose
        violation stood)."""
        box = self.params.trust_box_size
        merit = self.sqp.merit(self.values, self.mu)
        history, violations = [merit], [self._violations()]
        patient = round_index < self.params.max_merit_coeff_increases - 1
        for _ in range(self.params.max_iter):
            step = self._trust_region(round_index, merit, box)
            if step is None:
                return "converged"
            merit, box = step
            history.append(merit)
            self._check_stall(history)
            violations.append(self._model_violations)
            self.standing = self._standing(violations) if patient else None
            if self.standing is not None and self.standing.any():
                return "violation_stands"
        return "iteration_limit"

    def _violations(self, values: np.ndarray | None = None) -> np.ndarray:
        """(n_groups,) each term's largest violation of ``values`` (default: at the current
        point) [m or rad]."""
        return group_max(row_violations(self.values if values is None else values,
                                        self.p.rows), self.p.rows)

    def _standing(self, violations: list[np.ndarray]) -> np.ndarray | None:
        """(n_groups,) whether each term's violation *stood* — in the model of each of the last
        ``penalty_patience`` accepted steps above :data:`STANDING` × ``cnt_tolerance``, and at
        the last not below its value that many steps before (``violations[0]``: the round's
        start, exact) — or None before that many steps. The model's, not the exact violation:
        a step along a curved constraint meets its linearization and leaves the constraint by
        the curvature only, which a higher μ does not mend (it only shortens the steps); a μ
        below the constraint's multiplier makes the model itself keep the violation."""
        k = self.params.penalty_patience
        if not 0 < k < len(violations):
            return None
        recent = np.array(violations[-k:])
        above = (recent > STANDING * self.params.cnt_tolerance).all(axis=0)
        return above & (violations[-1] >= violations[-1 - k])

    def _check_stall(self, history: list[float]) -> None:
        """Stop when the last ``stall_iterations`` accepted steps barely lowered the merit."""
        k = self.params.stall_iterations
        if k <= 0 or len(history) <= k:
            return
        before, now = history[-k - 1], history[-1]
        if before - now < self.params.stall_improve_frac * abs(before):
            raise _Stop(SQPStatus.STALLED, f"stalled: merit fell {before - now:.3g} over {k} "
                                           f"steps")

    def _trust_region(self, round_index: int, merit: float, box: float
                      ) -> tuple[float, float] | None:
        """Solve models until a step is accepted: (new merit, new box), or None if converged."""
        pr, model = self.params, self.sqp.model
        while box >= pr.min_trust_box_size:
            self._check_time()
            qp = model.build(self.x, self.values, self.jac, self.mu, box,
                             reduced=self.sqp.backend.fresh_setup)
            sol, count = self.sqp.solve_qp(qp)
            self.n_qp += count
            if not sol.found or sol.x is None:
                raise _Stop(SQPStatus.QP_FAILED, f"QP backend {self.sqp.backend.name}: "
                                                 f"{sol.status}")
            x_new = sol.x[: self.p.n_vars]
            model_values = self._model_values(x_new)
            approx = merit - self.sqp.merit(model_values, self.mu)
            if approx < pr.min_approx_improve or approx < pr.min_approx_improve_frac * abs(merit):
                self._record(round_index, merit, approx, 0.0, box, "converged")
                return None
            values_new, jac_new = self.evaluate(x_new)
            new_merit = self.sqp.merit(values_new, self.mu)
            exact = merit - new_merit
            if exact <= 0 or exact / approx < pr.improve_ratio_threshold:
                self._record(round_index, merit, approx, exact, box, "rejected")
                box *= pr.trust_shrink_ratio
                continue
            self._record(round_index, new_merit, approx, exact, box, "accepted")
            self._model_violations = self._violations(model_values)
            self.x, self.values, self.jac = x_new, values_new, jac_new
            self.iteration += 1
            self._notify()
            return new_merit, box * pr.trust_expand_ratio
        return None

    def _model_values(self, x_new: np.ndarray) -> np.ndarray:
        p = self.p
        dx = x_new - self.x
        change: np.ndarray = np.bincount(p.jac_rows, weights=self.jac * dx[p.jac_cols],
                                         minlength=p.rows.n_rows)
        out: np.ndarray = self.values + change
        return out

    def _check_time(self) -> None:
        pr = self.params
        if time.perf_counter() - self.start > self.max_time:
            raise _Stop(SQPStatus.TIME_LIMIT, f"time limit of {self.max_time:.3g} s reached")
        if self.n_qp >= pr.max_qp_solves:
            raise _Stop(SQPStatus.ITERATION_LIMIT, f"max_qp_solves = {pr.max_qp_solves} reached")

    def _record(self, round_index: int, merit: float, approx: float, exact: float, box: float,
                outcome: str) -> None:
        viol = row_violations(self.values, self.p.rows)
        self.log.append(
            IterationRecord(
                round=round_index,
                iteration=self.iteration,
                merit=merit,
                approx_improve=approx,
                exact_improve=exact,
                trust_box=box,
                max_penalty=float(self.mu.max(initial=0.0)),
                max_violation=float(viol.max(initial=0.0)),
                outcome=outcome,
                time=time.perf_counter() - self.start,
            )
        )

    def _notify(self) -> None:
        if self.callback is not None and self.callback(self.log[-1], self.x.copy()) is False:
            raise _Stop(SQPStatus.STOPPED_BY_CALLBACK, "stopped by the iteration callback")

    def _result(self, status: SQPStatus, message: str) -> SQPResult:
        values = self.values
        if not self._evaluated:
            values, _ = self.p.evaluate(self.x)
        viol = row_violations(values, self.p.rows)
        max_viol = max(float(viol.max(initial=0.0)), linear_violation(self.p, self.x))
        if status == SQPStatus.CONVERGED and max_viol > self.params.cnt_tolerance:
            status = SQPStatus.PENALTY_ITERATION_LIMIT
            message = f"constraint violation {max_viol:.3g} exceeds cnt_tolerance"
        return SQPResult(
            x=self.x,
            status=status,
            message=message,
            values=values,
            mu=self.mu,
            merit=self.sqp.merit(values, self.mu),
            max_violation=max_viol,
            iterations=self.iteration,
            qp_solves=self.n_qp,
            evaluations=self.n_eval,
            log=self.log,
            solve_time=time.perf_counter() - self.start,
            cnt_tolerance=self.params.cnt_tolerance,
        )


def linear_violation(problem: NLProblem, x: np.ndarray) -> float:
    """Largest violation of the variable bounds and hard linear constraints at x."""
    ax = problem.linear_A @ x
    parts = [problem.lower - x, x - problem.upper, problem.linear_l - ax, ax - problem.linear_u]
    return float(max((np.max(v, initial=0.0) for v in parts), default=0.0))
