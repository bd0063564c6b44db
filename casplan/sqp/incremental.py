"""The trust-region SQP stepped one iteration at a time, for problems that change between steps.

:class:`IncrementalSQP` keeps what a solve builds — one convex model (its index arrays, fixed
for the problem's life) and one QP backend (its setup and warm start) — alive between calls. A
caller that changes its problem between iterations (an obstacle moved, a term parameter set)
calls :meth:`~IncrementalSQP.refresh` and steps again; nothing is rebuilt.

One :meth:`~IncrementalSQP.step` is one convexification and its trust-region loop, as in
:class:`casplan.sqp.SQP` (with an optional proximal term in the model, see
:class:`~casplan.sqp.inplace_model.InPlaceModel`): at x the model QP inside a box of
half-width Δ gives x'; with the merit m and model merit m̂,

    approx = m(x) − m̂(x'),  exact = m(x) − m(x'),

the step converges when approx < min_approx_improve or approx < min_approx_improve_frac·|m(x)|,
is accepted when exact > 0 and exact / approx ≥ improve_ratio_threshold (the QP's point is
clipped to the variable bounds first: ADMM meets them to its tolerance only), and is otherwise
rejected (Δ ← trust_shrink_ratio·Δ, the next model solved) until Δ < min_trust_box_size. The
penalties μ are the caller's (:meth:`~IncrementalSQP.raise_penalties`), and per-group factors on
them (:attr:`~IncrementalSQP.factors`) relax a constraint group towards a cost without a new QP.

With a backend taking values in place (:class:`InPlaceBackend`, such as
:class:`casplan.qp.inplace.InPlaceOSQP`) the model's data go straight into the backend's setup;
any other :class:`~casplan.qp.QPBackend` gets a new :class:`~casplan.qp.QP` per model.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any, Protocol, cast, runtime_checkable

import numpy as np

from casplan.qp import QP, QPBackend, QPSolution, make_backend
from casplan.sqp.inplace_model import InPlaceModel
from casplan.sqp.model import NLProblem, RowKind
from casplan.sqp.params import SQPParams
from casplan.sqp.project import project_point


@runtime_checkable
class InPlaceBackend(Protocol):
    """A QP backend set up once on a pattern, then given the data arrays alone."""

    name: str

    @property
    def ready(self) -> bool:
        """Whether :meth:`setup` has run."""
        ...

    def setup(self, qp: QP) -> None:
        """Set up on ``qp``; its pattern is fixed from now on."""
        ...

    def update(self, P_data: np.ndarray | None, q: np.ndarray, A_data: np.ndarray | None,
               l: np.ndarray, u: np.ndarray) -> None:
        """New values in the setup's CSC order (None: unchanged)."""
        ...

    def solve_current(self) -> QPSolution:
        """Solve the QP as it stands."""
        ...


@dataclass(frozen=True)
class StepOutcome:
    """How one :meth:`IncrementalSQP.step` ended.

    Attributes:
        outcome: ``accepted`` (x moved), ``converged`` (no model improvement, or Δ below
            min_trust_box_size), ``rejected`` (the model limit was reached), ``time_limit``
            (the deadline passed between models) or ``qp_failed``.
        merit: Exact merit at the point after the step (the new point when accepted).
        approx_improve: The last model's predicted merit decrease.
        exact_improve: The realized decrease (0 unless a trial point was evaluated).
        trust_box: Half-width Δ of the last model solved [rad or m].
        qp_solves: Models solved in this step.
        message: Why, in words (the QP status on a failure).
    """

    outcome: str
    merit: float
    approx_improve: float
    exact_improve: float
    trust_box: float
    qp_solves: int
    message: str = ""


class IncrementalSQP:
    """A trust-region SQP on one problem whose iterations the caller steps (module docstring).

    Args:
        problem: The problem; it may change between steps (call :meth:`refresh` after).
        params: SQP parameters (trust region, improvement thresholds, μ₀).
        backend: The QP backend, kept for the state's life (default: OSQP with casplan's
            settings); an :class:`InPlaceBackend` takes the model's data in place.
        fallback: A backend given the whole QP once when ``backend`` fails on it (None: none).
        prox: Proximal weight ρ of the model (see :class:`InPlaceModel`; 0: the sco model).

    Attributes:
        x: The current point (n,); values, jac: its residuals and Jacobian values.
        mu: (n_groups,) penalty of every group (1 for cost groups).
        factors: (n_groups,) factors on the penalties (1: as is); a factor below 1 on a
            constraint group makes it a weaker, cost-like term for the next steps.
        qp_solves, evaluations, accepted: Counters over the state's life (QPs solved, problem
            evaluations, accepted steps).
    """

    def __init__(self, problem: NLProblem, params: SQPParams | None = None,
                 backend: QPBackend | None = None, fallback: QPBackend | None = None,
                 prox: float = 0.0) -> None:
        self.problem = problem
        self.params = params or SQPParams()
        self.model = InPlaceModel(problem, prox)
        self.backend: QPBackend = backend if backend is not None else make_backend("osqp")
        self.fallback = fallback
        self._in_place = isinstance(self.backend, InPlaceBackend)  # a Protocol check is slow
        rows = problem.rows
        self.mu = np.where(rows.group_is_constraint, self.params.merit_error_coeff, 1.0)
        self.factors = np.ones(len(rows.group_names))
        self.x = np.zeros(problem.n_vars)
        self.values = np.zeros(rows.n_rows)
        self.jac = np.zeros(len(problem.jac_rows))
        self.qp_solves = self.evaluations = self.accepted = 0
        self.qp_seconds = 0.0
        """Time spent building, updating and solving model QPs [s] (accumulated)."""
        kinds = rows.kinds
        sq = np.flatnonzero(kinds == RowKind.SQUARED)
        one = np.flatnonzero(np.isin(kinds, (RowKind.ABS, RowKind.EQ)))
        plus = np.flatnonzero(np.isin(kinds, (RowKind.HINGE, RowKind.INEQ)))
        lin = np.flatnonzero(kinds == RowKind.LINEAR)
        self._perm = np.concatenate([sq, one, plus, lin])  # rows by merit kind
        self._cuts = np.cumsum([len(sq), len(one), len(plus)])
        self._w_key: bytes = b""
        self._w_perm = np.zeros(len(self._perm))
        self._merit: tuple[np.ndarray, bytes, float] | None = None
        self._eq = np.flatnonzero(kinds == RowKind.EQ)
        self._ineq = np.flatnonzero(kinds == RowKind.INEQ)
        cons = np.concatenate([self._eq, self._ineq])
        order = np.argsort(rows.groups[cons], kind="stable")
        self._cons, self._n_eq = cons[order], len(self._eq)
        self._cons_is_eq = order < len(self._eq)
        g = rows.groups[self._cons]
        self._starts = np.flatnonzero(np.r_[True, g[1:] != g[:-1]]) if g.size else np.zeros(
            0, np.int64)
        self._starts_group = g[self._starts]
        self._viol: tuple[np.ndarray, np.ndarray] | None = None
        # the inputs (key, x, values, jac) and outcome of a converged step
        self._converged: tuple[tuple[Any, ...], np.ndarray, np.ndarray, Any, StepOutcome] | None
        self._converged = None

    # ------------------------------------------------------------------------- point

    def reset(self, x: np.ndarray) -> None:
        """Start from x: projected onto the bounds and hard linear rows, then evaluated."""
        x = np.asarray(x, float).reshape(self.problem.n_vars)
        p = self.problem
        if p.linear_A.shape[0]:
            x, ok = project_point(p, x, make_backend("osqp"))
            if not ok:
                raise ValueError("the bounds and linear constraints are infeasible")
        self.x = np.clip(x, p.lower, p.upper)
        self.refresh()

    def refresh(self) -> None:
        """Evaluate the problem again at the current point (after the problem changed)."""
        self.values, self.jac = self.problem.evaluate(self.x)
        self.evaluations += 1

    def move_to(self, x: np.ndarray, values: np.ndarray | None = None,
                jac: np.ndarray | None = None) -> None:
        """Go to the point x (within the bounds; not projected), with its residuals and
        Jacobian values when the caller has them (else x is evaluated)."""
        self.x = np.asarray(x, float).reshape(self.problem.n_vars).copy()
        if values is None or jac is None:
            self.refresh()
        else:
            self.values, self.jac = values, jac

    # ------------------------------------------------------------------------- merit

    def effective_mu(self) -> np.ndarray:
        """μ times the factors: the penalties the next model uses."""
        return self.mu * self.factors

    def merit(self, values: np.ndarray | None = None, mu: np.ndarray | None = None) -> float:
        """Σ of the rows' merit contributions (see :mod:`casplan.sqp.model`) at ``values``
        (default: the current point's, kept until it changes), with penalties ``mu`` (default:
        :meth:`effective_mu`)."""
        mu = self.effective_mu() if mu is None else mu
        key = mu.tobytes()
        if values is None:
            cached = self._merit
            if cached is not None and cached[0] is self.values and cached[1] == key:
                return cached[2]
        if key != self._w_key:
            self._w_perm = self.model.weights(mu)[self._perm]
            self._w_key = key
        v = (self.values if values is None else values)[self._perm]
        w, (a, b, c) = self._w_perm, self._cuts
        total = float(w[:a] @ (v[:a] * v[:a])) + float(w[a:b] @ np.abs(v[a:b]))
        total += float(w[b:c] @ np.maximum(v[b:c], 0.0))
        if c < len(v):
            total += float(w[c:] @ v[c:])
        if values is None:
            self._merit = (self.values, key, total)
        return total

    def violations(self, values: np.ndarray | None = None) -> np.ndarray:
        """(n_groups,) largest constraint violation of each group [row units] (0 for costs);
        kept for the current point until it changes."""
        if values is None and self._viol is not None and self._viol[0] is self.values:
            return self._viol[1]
        v = (self.values if values is None else values)[self._cons]
        viol = np.where(self._cons_is_eq, np.abs(v), np.maximum(v, 0.0))
        out = np.zeros(len(self.problem.rows.group_names))
        if viol.size:
            out[self._starts_group] = np.maximum.reduceat(viol, self._starts)
        if values is None:
            self._viol = (self.values, out)
        return out

    def raise_penalties(self, groups: np.ndarray, ratio: float | None = None,
                        cap: float = math.inf) -> None:
        """μ_g ← min(ratio·μ_g, cap) for the groups where ``groups`` (a boolean mask) is True
        (ratio default: merit_coeff_increase_ratio)."""
        r = self.params.merit_coeff_increase_ratio if ratio is None else ratio
        self.mu = np.where(groups, np.minimum(self.mu * r, cap), self.mu)

    # ------------------------------------------------------------------------- one step

    def step(self, box: float | None = None, deadline: float | None = None,
             models: int | None = None) -> StepOutcome:
        """One convexification and its trust-region loop (see the module docstring).

        Args:
            box: Initial trust box half-width Δ (default: params.trust_box_size).
            deadline: ``time.perf_counter()`` value after which no further model is solved.
            models: Solve at most this many models; a step still rejected then ends with
                outcome ``rejected`` (x unchanged).

        A step whose model is the one of the last step, and that one converged (same point,
        residuals, Jacobian, penalties, box and proximal weight), returns that outcome again
        without solving a QP.
        """
        pr = self.params
        box = pr.trust_box_size if box is None else box
        mu = self.effective_mu()
        key = (box, self.model.prox, mu.tobytes())
        last = self._converged
        if last is not None and last[0] == key and np.array_equal(last[1], self.x) and \
                np.array_equal(last[2], self.values) and np.array_equal(last[3], self.jac):
            return last[4]  # the same model converged already: no QP to solve
        outcome = self._step(box, mu, deadline, models)
        self._converged = (key, self.x, self.values, self.jac, outcome) \
            if outcome.outcome == "converged" else None
        return outcome

    def _step(self, box: float, mu: np.ndarray, deadline: float | None,
              models: int | None) -> StepOutcome:
        pr = self.params
        merit = self.merit(mu=mu)
        solves, approx = 0, 0.0
        while box >= pr.min_trust_box_size:
            if deadline is not None and solves and time.perf_counter() > deadline:
                return StepOutcome("time_limit", merit, approx, 0.0, box, solves,
                                   "the deadline passed")
            sol, used = self._solve_model(mu, box)
            solves += used
            if not sol.found:
                return StepOutcome("qp_failed", merit, approx, 0.0, box, solves,
                                   f"QP backend {self.backend.name}: {sol.status}")
            assert sol.x is not None  # found
            x_new = np.clip(sol.x[: self.problem.n_vars], self.problem.lower, self.problem.upper)
            approx = merit - self.merit(self._model_values(x_new), mu)
            if approx < pr.min_approx_improve or approx < pr.min_approx_improve_frac * abs(merit):
                return StepOutcome("converged", merit, approx, 0.0, box, solves,
                                   "the model predicts no improvement")
            values, jac = self.problem.evaluate(x_new)
            self.evaluations += 1
            exact = merit - self.merit(values, mu)
            if exact <= 0 or exact / approx < pr.improve_ratio_threshold:
                box *= pr.trust_shrink_ratio
                if models is not None and solves >= models:
                    return StepOutcome("rejected", merit, approx, exact, box, solves,
                                       f"rejected after {solves} model(s)")
                continue
            self.x, self.values, self.jac = x_new, values, jac
            self.accepted += 1
            return StepOutcome("accepted", merit - exact, approx, exact, box, solves)
        return StepOutcome("converged", merit, approx, 0.0, box, solves,
                           "the trust box fell below min_trust_box_size")

    def _model_values(self, x_new: np.ndarray) -> np.ndarray:
        p = self.problem
        dx = x_new - self.x
        return self.values + np.bincount(p.jac_rows, weights=self.jac * dx[p.jac_cols],
                                         minlength=self.values.shape[0])

    def _solve_model(self, mu: np.ndarray, box: float) -> tuple[QPSolution, int]:
        """The model QP's solution and the backend solves it took."""
        start = time.perf_counter()
        try:
            return self._solve(mu, box)
        finally:
            self.qp_seconds += time.perf_counter() - start

    def _solve(self, mu: np.ndarray, box: float) -> tuple[QPSolution, int]:
        if self._in_place:
            backend = cast(InPlaceBackend, self.backend)  # checked once, at init
            if not backend.ready:
                backend.setup(self.model.build(self.x, self.values, self.jac, mu, box))
            else:
                backend.update(*self.model.data(self.x, self.values, self.jac, mu, box))
            sol = backend.solve_current()
        else:
            sol = self.backend.solve(self.model.build(self.x, self.values, self.jac, mu, box))
        self.qp_solves += 1
        if sol.found or self.fallback is None:
            return sol, 1
        self.qp_solves += 1
        return self.fallback.solve(self.model.build(self.x, self.values, self.jac, mu, box)), 2
