"""The SQP on small analytic problems with known optima, and the truth of its statuses."""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
import pytest
import scipy.sparse as sp

from casplan.qp import available_backends
from casplan.sqp import SQP, RowInfo, RowKind, SQPParams, SQPStatus


@dataclass
class ToyProblem:
    """n variables, residual rows given by f(x) -> values and a dense Jacobian function."""

    f: object
    jac: object
    kinds: list
    n_vars: int = 2
    lower: np.ndarray = None
    upper: np.ndarray = None
    linear: tuple | None = None
    weights: list | None = None

    def __post_init__(self):
        m = len(self.kinds)
        self.lower = np.full(self.n_vars, -10.0) if self.lower is None else self.lower
        self.upper = np.full(self.n_vars, 10.0) if self.upper is None else self.upper
        A, l, u = self.linear or (np.zeros((0, self.n_vars)), np.zeros(0), np.zeros(0))
        self.linear_A, self.linear_l, self.linear_u = sp.csc_matrix(A), np.asarray(l), np.asarray(u)
        weights = np.ones(m) if self.weights is None else np.asarray(self.weights, float)
        constraint = [k in (RowKind.EQ, RowKind.INEQ) for k in self.kinds]
        self.rows = RowInfo(
            np.array(self.kinds),
            weights,
            np.arange(m),
            tuple(f"row{i}" for i in range(m)),
            np.array(constraint),
        )
        self.jac_rows, self.jac_cols = (a.ravel() for a in np.indices((m, self.n_vars)))

    def evaluate(self, x):
        return np.asarray(self.f(x), float), np.asarray(self.jac(x), float).ravel()


def squares_to(target) -> ToyProblem:
    """min Σ (xᵢ − targetᵢ)²: optimum x = target."""
    t = np.asarray(target, float)
    return ToyProblem(
        lambda x: x - t, lambda x: np.eye(len(t)), [RowKind.SQUARED] * len(t), n_vars=len(t)
    )


def disk_problem() -> ToyProblem:
    """min (x0 − 2)² + (x1 − 2)² s.t. x0² + x1² − 1 ≤ 0: optimum (1/√2, 1/√2)."""
    return ToyProblem(
        lambda x: [x[0] - 2, x[1] - 2, x[0] ** 2 + x[1] ** 2 - 1],
        lambda x: [[1, 0], [0, 1], [2 * x[0], 2 * x[1]]],
        [RowKind.SQUARED, RowKind.SQUARED, RowKind.INEQ],
    )


def circle_eq_problem() -> ToyProblem:
    """min |x0 + x1 + 2| s.t. x0² + x1² = 1: optimum (−1/√2, −1/√2), cost 2 − √2."""
    return ToyProblem(
        lambda x: [x[0] + x[1] + 2, x[0] ** 2 + x[1] ** 2 - 1],
        lambda x: [[1, 1], [2 * x[0], 2 * x[1]]],
        [RowKind.ABS, RowKind.EQ],
    )


TIGHT = SQPParams(min_approx_improve=1e-9, min_approx_improve_frac=0.0, max_iter=400)
"""Convergence tests tight enough to meet an analytic optimum to 1e-4. Along a curved equality
the ℓ1 SQP (no constraint curvature in its model) takes many short steps, hence max_iter."""


def infeasible_problem() -> ToyProblem:
    """x0² + 1 = 0 has no solution: the penalty loop must give up, never claim convergence."""
    return ToyProblem(lambda x: [x[0] ** 2 + 1], lambda x: [[2 * x[0], 0]], [RowKind.EQ])


BACKENDS = available_backends()


@pytest.mark.parametrize("qp", BACKENDS)
def test_unconstrained_squares_reach_the_target(qp):
    res = SQP(squares_to([1.0, -2.0, 0.5]), qp=qp).solve(np.zeros(3))
    assert res.status == SQPStatus.CONVERGED
    np.testing.assert_allclose(res.x, [1.0, -2.0, 0.5], atol=1e-4)


@pytest.mark.parametrize("qp", BACKENDS)
def test_inequality_constrained_optimum(qp):
    res = SQP(disk_problem(), TIGHT, qp=qp).solve(np.zeros(2))
    assert res.status == SQPStatus.CONVERGED
    np.testing.assert_allclose(res.x, [2**-0.5, 2**-0.5], atol=1e-4)
    assert res.max_violation <= 1e-4


@pytest.mark.parametrize("qp", BACKENDS)
def test_equality_constrained_l1_optimum(qp):
    """Along the circle the cost is flat to second order at the optimum (f ≈ f* + θ²/√2), and
    the trust box collapses once tangent steps cost μ·Δ² of violation: the merit is optimal to
    3e-4 while x is within 2e-2."""
    res = SQP(circle_eq_problem(), TIGHT, qp=qp).solve(np.array([-0.3, -0.9]))
    assert res.status == SQPStatus.CONVERGED
    assert res.max_violation <= 1e-4
    assert res.merit == pytest.approx(2 - 2**0.5, abs=3e-4)
    np.testing.assert_allclose(res.x, [-(2**-0.5), -(2**-0.5)], atol=2e-2)


def test_infeasible_constraint_is_never_reported_converged():
    res = SQP(infeasible_problem()).solve(np.array([0.3, 0.0]))
    assert res.status == SQPStatus.PENALTY_ITERATION_LIMIT
    assert res.max_violation >= 1.0
    assert res.mu.max() == pytest.approx(20 * 10**5)


def test_per_constraint_penalties_grow_only_where_violated():
    """Row 0 (x0 = 0.5) is satisfiable, row 1 (x1² + 1 = 0) is not: only μ₁ grows."""
    prob = ToyProblem(
        lambda x: [x[0] - 0.5, x[1] ** 2 + 1],
        lambda x: [[1, 0], [0, 2 * x[1]]],
        [RowKind.EQ, RowKind.EQ],
    )
    res = SQP(prob).solve(np.array([0.0, 0.4]))
    assert res.mu[0] == pytest.approx(20.0)
    assert res.mu[1] > 20.0
    assert abs(res.x[0] - 0.5) < 1e-4


def test_hard_linear_constraints_hold_exactly():
    """min (x0 − 1)² + (x1 − 1)² s.t. x0 + 2 x1 = 1 (hard): optimum (0.6, 0.2)."""
    prob = squares_to([1.0, 1.0])
    prob.linear_A, prob.linear_l, prob.linear_u = sp.csc_matrix([[1.0, 2.0]]), [1.0], [1.0]
    prob.linear_l, prob.linear_u = np.array([1.0]), np.array([1.0])
    res = SQP(prob).solve(np.zeros(2))
    np.testing.assert_allclose(res.x, [0.6, 0.2], atol=1e-4)
    assert abs(res.x[0] + 2 * res.x[1] - 1) < 1e-6


def test_infeasible_linear_constraints_fail_the_qp():
    prob = squares_to([1.0, 1.0])
    prob.linear_A = sp.csc_matrix([[1.0, 0.0], [1.0, 0.0]])
    prob.linear_l, prob.linear_u = np.array([0.0, 1.0]), np.array([0.0, 1.0])
    res = SQP(prob).solve(np.zeros(2))
    assert res.status == SQPStatus.QP_FAILED


def test_iteration_limit_ends_the_round_not_the_solve_silently():
    res = SQP(disk_problem(), SQPParams(max_iter=1, trust_box_size=0.01)).solve(np.zeros(2))
    assert res.status in (SQPStatus.ITERATION_LIMIT, SQPStatus.PENALTY_ITERATION_LIMIT)
    assert res.iterations >= 1


def test_time_limit():
    res = SQP(disk_problem(), SQPParams(max_time=0.0)).solve(np.zeros(2))
    assert res.status == SQPStatus.TIME_LIMIT


def test_callback_can_stop_the_solve():
    seen = []

    def callback(record, x):
        seen.append(x)
        return False

    res = SQP(disk_problem()).solve(np.zeros(2), callback=callback)
    assert res.status == SQPStatus.STOPPED_BY_CALLBACK and len(seen) == 1


def test_accepted_steps_lower_the_merit_and_rejections_shrink_the_box():
    res = SQP(disk_problem()).solve(np.zeros(2))
    log = res.log
    assert sum(r.outcome == "accepted" for r in log) >= 2
    assert any(r.outcome == "rejected" for r in log)
    for prev, rec in itertools.pairwise(log):
        if rec.outcome == "accepted" and rec.round == prev.round and prev.outcome == "accepted":
            assert rec.merit < prev.merit
        if prev.outcome == "rejected" and rec.round == prev.round:
            assert rec.trust_box == pytest.approx(prev.trust_box * 0.1)


def test_solver_is_reusable_and_state_is_per_solve():
    sqp = SQP(disk_problem())
    first = sqp.solve(np.zeros(2))
    second = sqp.solve(np.zeros(2))
    np.testing.assert_allclose(first.x, second.x, atol=1e-6)
    assert first.iterations == second.iterations
    assert sqp.params.trust_box_size == 0.1


def test_backends_agree_on_a_constrained_problem():
    xs = [SQP(disk_problem(), qp=qp).solve(np.zeros(2)).x for qp in BACKENDS]
    for x in xs[1:]:
        np.testing.assert_allclose(x, xs[0], atol=1e-4)


def test_a_stalled_solve_is_abandoned_with_its_own_status():
    """Sliding along the circle gains little per step: with a demanding stall rule it stops."""
    params = SQPParams(stall_iterations=3, stall_improve_frac=0.5, max_iter=400)
    res = SQP(circle_eq_problem(), params).solve(np.array([-0.3, -0.9]))
    assert res.status == SQPStatus.STALLED
    assert 3 <= res.iterations < 40
    off = SQP(circle_eq_problem(), SQPParams(max_iter=400)).solve(np.array([-0.3, -0.9]))
    assert off.status != SQPStatus.STALLED


def pulled_off_problem() -> ToyProblem:
    """min 10 (x0 − 2)² + x1² s.t. x0 = 0: the cost's pull at the optimum (40) is above
    μ₀ = 20, so the ℓ1 merit's minimum at μ₀ is x0 = 1, a violation of 1; at 10 μ₀ it is x0 = 0."""
    return ToyProblem(lambda x: [x[0] - 2, x[1], x[0]], lambda x: [[1, 0], [0, 1], [1, 0]],
                      [RowKind.SQUARED, RowKind.SQUARED, RowKind.EQ], weights=[10, 1, 1])


def test_a_round_whose_violation_stands_ends_early_and_the_penalty_rises():
    """The pull drags x0 off its constraint: with patience 3 the first round ends after three
    accepted steps (the violation not below its start's) and the second meets x0 = 0; without
    patience the first round runs until it converges at x0 = 1. The last round is never cut."""
    patient = SQP(pulled_off_problem(), SQPParams(penalty_patience=3)).solve(np.zeros(2))
    assert patient.status == SQPStatus.CONVERGED and abs(patient.x[0]) < 1e-4

    def accepted(res, round_index: int) -> int:
        return sum(r.outcome == "accepted" and r.round == round_index for r in res.log)

    assert accepted(patient, 0) == 3 and patient.mu[2] == pytest.approx(200.0)
    off = SQP(pulled_off_problem(), SQPParams(penalty_patience=0)).solve(np.zeros(2))
    assert off.status == SQPStatus.CONVERGED and abs(off.x[0]) < 1e-4
    assert accepted(off, 0) > 3 and off.iterations > patient.iterations
    last = SQP(pulled_off_problem(), SQPParams(max_merit_coeff_increases=1)).solve(np.zeros(2))
    assert last.status == SQPStatus.PENALTY_ITERATION_LIMIT
    assert accepted(last, 0) > 3 and last.max_violation == pytest.approx(1.0, abs=1e-3)
    with pytest.raises(ValueError, match="penalty_patience"):
        SQPParams(penalty_patience=-1)


def test_a_standing_violation_is_above_ten_tolerances_throughout_and_not_falling():
    """The rule's truth table (patience 3, tolerance 1e-4: standing above 1e-3): the round's
    start and three accepted steps' model violations."""
    from casplan.sqp.solver import _Run

    run = _Run(SQP(pulled_off_problem(), SQPParams(penalty_patience=3)), np.zeros(2), None,
               np.inf)

    def stands(*steps: float) -> bool | None:
        found = run._standing([np.array([v]) for v in steps])
        return None if found is None else bool(found[0])

    assert stands(0.0, 0.01, 0.01) is None  # three steps not yet taken
    assert stands(0.0, 0.01, 0.01, 0.01) and stands(0.01, 0.01, 0.01, 0.01)  # not falling
    assert not stands(0.0, 5e-4, 0.01, 0.01)  # one step within ten tolerances
    assert not stands(0.0, 5e-4, 5e-4, 5e-4)
    assert not stands(0.02, 0.01, 0.01, 0.015)  # fell below the value three steps before
    assert stands(0.0, 0.02, 0.0, 0.01, 0.01, 0.01)  # the last three steps count


def test_only_the_standing_term_gets_a_higher_penalty():
    """x0 pulled off its constraint, x1 = 0.5 reached step by step: when x0's violation stands
    the round ends with x1's still falling (and above tolerance); only x0's μ rises."""
    problem = ToyProblem(lambda x: [x[0] - 2, x[0], x[1] - 0.5],
                         lambda x: [[1, 0], [1, 0], [0, 1]],
                         [RowKind.SQUARED, RowKind.EQ, RowKind.EQ], weights=[10, 1, 1])
    res = SQP(problem, SQPParams(penalty_patience=3)).solve(np.zeros(2))
    first_round = [r for r in res.log if r.round == 0]
    assert first_round[-1].max_violation > 1e-4 and sum(r.round == 1 for r in res.log)
    assert res.status == SQPStatus.CONVERGED
    assert res.mu[1] == pytest.approx(200.0) and res.mu[2] == pytest.approx(20.0)
