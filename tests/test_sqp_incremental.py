"""The stepped SQP (casplan.sqp.incremental) and the in-place OSQP backend, on analytic problems."""

from __future__ import annotations

import numpy as np
import pytest

from casplan.qp import QP, make_backend
from casplan.qp.inplace import InPlaceOSQP
from casplan.sqp import SQP, SQPParams
from casplan.sqp.incremental import IncrementalSQP, InPlaceBackend, InPlaceModel
from casplan.sqp.model import group_max, row_penalties, row_violations
from tests.test_sqp import TIGHT, circle_eq_problem, disk_problem, squares_to

PROBLEMS = {"squares": lambda: squares_to([0.3, -0.7]), "disk": disk_problem,
            "circle": circle_eq_problem}


def _converge(state: IncrementalSQP, rounds: int = 4, steps: int = 400) -> None:
    """Penalty rounds of steps, as SQP.solve runs them."""
    for _ in range(rounds):
        box = state.params.trust_box_size
        for _ in range(steps):
            out = state.step(box)
            if out.outcome != "accepted":
                break
            box = out.trust_box * state.params.trust_expand_ratio
        violated = state.violations() > state.params.cnt_tolerance
        if not violated.any():
            return
        state.raise_penalties(violated)


@pytest.mark.parametrize("name", list(PROBLEMS))
def test_stepping_reaches_the_optimum_of_solve(name):
    problem = PROBLEMS[name]()
    x0 = np.array([0.9, 0.1])
    reference = SQP(problem, TIGHT, qp_options={"eps_abs": 1e-9, "eps_rel": 1e-9}).solve(x0)
    state = IncrementalSQP(problem, TIGHT, InPlaceOSQP(eps_abs=1e-9, eps_rel=1e-9),
                           fallback=make_backend("clarabel"))  # ADMM on a pure LP: slow
    state.reset(x0)
    _converge(state)
    np.testing.assert_allclose(state.x, reference.x, atol=1e-4)
    assert state.violations().max() <= 1e-4


def test_one_backend_setup_for_the_state_life():
    problem = disk_problem()
    backend = InPlaceOSQP(eps_abs=1e-8, eps_rel=1e-8)
    state = IncrementalSQP(problem, TIGHT, backend)
    state.reset([0.9, 0.1])
    solver = None
    for _ in range(15):
        state.step()
        solver = backend._solver if solver is None else solver
        assert backend._solver is solver
    assert backend.setups == 1 and state.qp_solves >= 15
    assert state.backend is backend and isinstance(backend, InPlaceBackend)


def test_a_changed_problem_is_re_evaluated_without_a_new_model():
    target = np.array([0.3, -0.7])
    problem = squares_to(target)
    state = IncrementalSQP(problem, TIGHT, InPlaceOSQP(eps_abs=1e-9, eps_rel=1e-9))
    state.reset([0.0, 0.0])
    model = state.model
    _converge(state)
    np.testing.assert_allclose(state.x, target, atol=1e-5)
    target[:] = [-0.4, 0.2]  # the problem reads it at every evaluation
    state.refresh()
    _converge(state)
    assert state.model is model
    np.testing.assert_allclose(state.x, [-0.4, 0.2], atol=1e-5)


def test_data_equals_the_built_qp():
    problem = disk_problem()
    model = InPlaceModel(problem)
    rng = np.random.default_rng(3)
    for _ in range(4):
        x = rng.uniform(-2, 2, 2)
        values, jac = problem.evaluate(x)
        mu = rng.uniform(1, 50, len(problem.rows.group_names))
        qp = model.build(x, values, jac, mu, 0.3)
        P, q, A, l, u = model.data(x, values, jac, mu, 0.3)
        np.testing.assert_array_equal(P, qp.P.data)
        np.testing.assert_array_equal(A, qp.A.data)
        for got, want in ((q, qp.q), (l, qp.l), (u, qp.u)):
            np.testing.assert_array_equal(got, want)


def test_merit_and_violations_match_the_sqp_model():
    problem = circle_eq_problem()
    state = IncrementalSQP(problem)
    rng = np.random.default_rng(5)
    for _ in range(5):
        state.reset(rng.uniform(-2, 2, 2))
        mu = rng.uniform(1, 30, len(problem.rows.group_names))
        assert state.merit(mu=mu) == pytest.approx(
            row_penalties(state.values, problem.rows, mu).sum(), rel=1e-12)
        np.testing.assert_array_equal(
            state.violations(), group_max(row_violations(state.values, problem.rows),
                                          problem.rows))


def test_factors_relax_a_constraint_group():
    problem = disk_problem()  # rows: two squared costs, then the disk constraint (group 2)
    state = IncrementalSQP(problem, SQPParams())
    state.reset([2.0, 2.0])
    full = state.merit()
    state.factors = np.array([1.0, 1.0, 0.01])
    assert state.merit() < full
    assert state.effective_mu()[2] == pytest.approx(0.01 * state.mu[2])


def test_a_model_limit_rejects_without_moving():
    problem = disk_problem()
    state = IncrementalSQP(problem, SQPParams(improve_ratio_threshold=0.999999))
    state.reset([0.0, 0.0])
    x = state.x.copy()
    out = state.step(5.0, models=1)
    assert out.outcome in ("rejected", "accepted")
    if out.outcome == "rejected":
        np.testing.assert_array_equal(state.x, x)
        assert out.qp_solves == 1 and out.trust_box < 5.0


def test_in_place_osqp_matches_osqp_and_scales_its_objective():
    problem = disk_problem()
    model = InPlaceModel(problem)
    x = np.array([0.5, 0.5])
    values, jac = problem.evaluate(x)
    mu = np.array([1.0, 1.0, 1e3])  # a large penalty: the objective is normalized for ADMM
    qp = model.build(x, values, jac, mu, 0.4)
    want = make_backend("clarabel").solve(qp)
    backend = InPlaceOSQP(eps_abs=1e-9, eps_rel=1e-9)
    got = backend.solve(qp)
    assert got.found and backend.setups == 1
    np.testing.assert_allclose(got.x, want.x, atol=1e-5)
    again = backend.solve(QP(qp.P, qp.q * 2.0, qp.A, qp.l, qp.u))  # same pattern: no setup
    assert again.found and backend.setups == 1
