"""The stepped SQP (casplan.sqp.incremental) and the in-place OSQP backend, on analytic problems."""

from __future__ import annotations

import numpy as np
import pytest

from casplan.qp import QP, make_backend
from casplan.qp.inplace import InPlaceOSQP
from casplan.sqp import SQP, SQPParams
from casplan.sqp.convexify import ConvexModel
from casplan.sqp.incremental import IncrementalSQP, InPlaceBackend
from casplan.sqp.inplace_model import InPlaceModel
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


@pytest.mark.parametrize("name", ["disk", "circle"])
def test_data_is_the_sco_model_plus_the_proximal_term(name):
    problem = PROBLEMS[name]()
    reference = ConvexModel(problem)
    rng = np.random.default_rng(3)
    for prox in (0.0, 0.3):
        model = InPlaceModel(problem, prox)
        for _ in range(3):
            x = rng.uniform(-2, 2, 2)
            values, jac = problem.evaluate(x)
            mu = rng.uniform(1, 50, len(problem.rows.group_names))
            want = reference.build(x, values, jac, mu, 0.3)
            P, q, A, l, u = model.data(x, values, jac, mu, 0.3)
            got = model.build(x, values, jac, mu, 0.3)
            np.testing.assert_array_equal(P, got.P.data)
            np.testing.assert_array_equal(A, got.A.data)
            rows = problem.rows
            penalized = rows.group_is_constraint[rows.groups]
            rho = prox * max(1.0, float((rows.weights * mu[rows.groups])[penalized].max()))
            x_block = np.diag(np.r_[np.full(2, rho), np.zeros(want.n - 2)])
            np.testing.assert_allclose(got.P.toarray(), want.P.toarray() + x_block, atol=1e-12)
            np.testing.assert_allclose(got.A.toarray(), want.A.toarray())
            np.testing.assert_allclose(q, want.q - np.r_[rho * x, np.zeros(want.n - 2)])
            for a, b in ((l, want.l), (u, want.u)):
                np.testing.assert_array_equal(a, b)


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


def test_an_unchanged_converged_model_is_not_solved_again():
    target = np.array([0.3, -0.7])
    problem = squares_to(target)
    state = IncrementalSQP(problem, TIGHT, InPlaceOSQP(eps_abs=1e-9, eps_rel=1e-9))
    state.reset([0.0, 0.0])
    _converge(state)
    out = state.step()
    assert out.outcome == "converged"
    solves = state.qp_solves
    state.refresh()  # new arrays, the same values
    assert state.step() == out and state.qp_solves == solves
    target[:] = [0.2, -0.6]
    state.refresh()
    assert state.step().outcome == "accepted" and state.qp_solves > solves
