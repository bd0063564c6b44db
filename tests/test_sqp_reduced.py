"""Reduced model QPs: hinge rows that no point of the trust box activates are left out."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import scipy.sparse as sp

from casplan.qp import make_backend, make_with_fallback
from casplan.qp.backend import FallbackBackend
from casplan.qp.clarabel_backend import ClarabelBackend
from casplan.qp.inplace import InPlaceOSQP
from casplan.qp.osqp_backend import OSQPBackend
from casplan.solving import _TimedBackend
from casplan.sqp import SQP, RowKind
from casplan.sqp.convexify import ConvexModel, _submatrix
from casplan.sqp.inplace_model import InPlaceModel
from tests.test_sqp import ToyProblem

G = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 1.0, 1.0], [-1.0, 0.5, 0.0],
              [0.0, 0.0, 0.0], [0.2, -0.3, 0.1]])
"""Gradients of the hinge rows g·x − b: the fifth row is an unused slot (no gradient)."""
B = np.array([0.5, 4.0, 0.2, 6.0, 1.0, -0.1])
"""Their offsets: rows 1 and 3 are far (idle near the origin), row 4 is negative everywhere."""


def hinge_problem(role: RowKind = RowKind.HINGE) -> ToyProblem:
    """min Σ (x − (1, 1, 1))² + |x0 − x1 − 0.2| + Σ max(0, g·x − b) (``role`` HINGE: a cost;
    INEQ: penalized constraints) s.t. x0 + x1 + x2 ≤ 5, over three variables: every block of
    the model's rows (hard linear, abs, hinge, bounds) is there."""
    kinds = [RowKind.SQUARED] * 3 + [RowKind.ABS] + [role] * len(B)
    return ToyProblem(lambda x: np.concatenate([x - 1.0, [x[0] - x[1] - 0.2], G @ x - B]),
                      lambda x: np.vstack([np.eye(3), [[1.0, -1.0, 0.0]], G]), kinds,
                      n_vars=3, weights=[1.0] * 4 + [5.0 + k for k in range(len(B))],
                      linear=(np.ones((1, 3)), np.array([-np.inf]), np.array([5.0])))


def _model_at(problem: ToyProblem, x0: np.ndarray) -> tuple[ConvexModel, np.ndarray, np.ndarray]:
    values, jac = problem.evaluate(x0)
    return ConvexModel(problem), values, jac


def test_a_hinge_is_idle_when_no_corner_of_the_box_activates_it():
    """a(x) = J x + c is linear: its largest value over the box is at a corner."""
    problem = hinge_problem()
    x0 = np.array([0.1, -0.2, 0.3])
    model, values, jac = _model_at(problem, x0)
    c = values - np.bincount(problem.jac_rows, weights=jac * x0[problem.jac_cols],
                             minlength=len(values))
    for box in (0.05, 0.41, 0.5, 3.0):  # at 0.41 row 0 reaches 0.01 above zero: kept
        lo, hi = x0 - box, x0 + box
        idle = model.idle_hinges(c, jac, lo, hi)
        corners = np.array(list(itertools.product(*zip(lo, hi, strict=True))))
        most = (corners @ G.T - B).max(axis=0)  # each hinge row's largest a over the corners
        assert idle.shape == most.shape
        np.testing.assert_array_equal(idle, most <= 0.0)
    assert model.idle_hinges(c, jac, x0 - 0.05, x0 + 0.05).tolist() == [
        True, True, False, True, True, False]  # rows 2 and 5 can turn on within 0.05


@pytest.mark.parametrize(("role", "kind"), [(RowKind.HINGE, ConvexModel),
                                            (RowKind.INEQ, ConvexModel),
                                            (RowKind.HINGE, InPlaceModel)])
def test_a_reduced_qp_has_the_full_qps_minimizer(role, kind):
    problem = hinge_problem(role)
    x0 = np.array([0.1, -0.2, 0.3])
    values, jac = problem.evaluate(x0)
    model = kind(problem)
    mu = np.full(len(problem.rows.group_names), 20.0)
    full = model.build(x0, values, jac, mu, 0.45)
    reduced = model.build(x0, values, jac, mu, 0.45, reduced=True)
    kept = 3  # rows 0, 2 and 5 can turn on within 0.45 of x0
    assert reduced.A.shape == (full.A.shape[0] - 2 * (len(B) - kept),
                               full.A.shape[1] - (len(B) - kept))
    backend = ClarabelBackend(tol_gap_abs=1e-11, tol_gap_rel=1e-11, tol_feas=1e-11)
    a, b = backend.solve(full), backend.solve(reduced)
    np.testing.assert_allclose(b.x[:3], a.x[:3], atol=1e-5)  # P ≻ 0 on x: one minimizer
    assert np.all(np.abs(b.x[:3] - x0) <= 0.45 + 1e-9)  # the box is kept

    def objective(qp, z):
        return 0.5 * z @ (qp.P @ z) + qp.q @ z

    assert objective(reduced, b.x) == pytest.approx(objective(full, a.x), abs=1e-8)


@pytest.mark.parametrize(("x0", "box"), [((0.1, -0.2, 0.3), 0.41), ((0.0, 3.5, 0.0), 0.1),
                                        ((0.0, 3.95, 0.0), 0.1), ((2.0, 0.0, 0.0), 0.1)])
def test_a_reduced_qp_drops_exactly_the_rows_no_corner_of_the_box_activates(x0, box):
    problem = hinge_problem()
    x0 = np.asarray(x0, float)
    model, values, jac = _model_at(problem, x0)
    reduced = model.build(x0, values, jac, np.full(len(problem.rows.group_names), 20.0), box,
                          reduced=True)
    corners = np.array(list(itertools.product(*zip(x0 - box, x0 + box, strict=True))))
    idle = int(((corners @ G.T - B).max(axis=0) <= 0.0).sum())
    assert reduced.A.shape == (model.n_A_rows - 2 * idle, model.n_z - idle)


def test_a_qp_with_no_idle_hinge_is_built_whole():
    problem = hinge_problem()
    x0 = np.zeros(3)
    model, values, jac = _model_at(problem, x0)
    mu = np.full(len(problem.rows.group_names), 20.0)
    wide = model.build(x0, values, jac, mu, 50.0, reduced=True)  # every live row can turn on
    assert wide.A.shape[1] == model.n_z - 1  # only the unused slot (row 4, a = −1) is left out
    assert model.n_z == 3 + 2 + len(B)  # x, the abs row's two slacks, one slack per hinge
    fixed = ConvexModel(ToyProblem(lambda x: x - 1.0, lambda x: np.eye(3),
                                   [RowKind.SQUARED] * 3, n_vars=3))
    v, j = fixed.problem.evaluate(x0)
    same = fixed.build(x0, v, j, np.ones(3), 0.1, reduced=True)
    assert same.A.shape == fixed.build(x0, v, j, np.ones(3), 0.1).A.shape


def test_the_sqp_reduces_its_qps_only_for_a_backend_that_sets_up_every_solve(monkeypatch):
    asked: list[bool] = []
    build = ConvexModel.build

    def spy(self, *args, reduced=False):
        asked.append(reduced)
        return build(self, *args, reduced=reduced)

    monkeypatch.setattr(ConvexModel, "build", spy)
    results = {}
    for qp in ("clarabel", "osqp"):
        asked.clear()
        results[qp] = SQP(hinge_problem(), qp=qp).solve(np.array([3.0, -2.0, 2.0]))
        assert set(asked) == {qp == "clarabel"}
    np.testing.assert_allclose(results["clarabel"].x, results["osqp"].x, atol=1e-3)


def test_the_reduced_and_the_whole_qps_take_the_sqp_the_same_way(monkeypatch):
    start = np.array([3.0, -2.0, 2.0])
    reduced = SQP(hinge_problem(), qp="clarabel").solve(start)
    monkeypatch.setattr(ClarabelBackend, "fresh_setup", False)
    whole = SQP(hinge_problem(), qp="clarabel").solve(start)
    assert reduced.iterations == whole.iterations
    np.testing.assert_allclose(reduced.x, whole.x, atol=1e-4)  # the QPs' tolerance, per step


def test_which_backends_set_up_every_solve():
    assert ClarabelBackend.fresh_setup and not OSQPBackend.fresh_setup
    assert not InPlaceOSQP.fresh_setup
    assert not make_with_fallback("osqp", "clarabel").fresh_setup
    both = FallbackBackend(make_backend("clarabel"), make_backend("clarabel"))
    assert both.fresh_setup
    assert _TimedBackend(make_backend("clarabel")).fresh_setup
    assert not _TimedBackend(make_backend("osqp")).fresh_setup


def test_a_submatrix_by_entry_masks_is_scipys_fancy_indexing():
    rng = np.random.default_rng(3)
    mat = sp.random(40, 30, density=0.2, random_state=4, format="csc")
    rows = np.sort(rng.choice(40, 25, replace=False))
    cols = np.sort(rng.choice(30, 12, replace=False))
    sub = _submatrix(mat, rows, cols)
    assert sub.shape == (25, 12) and sub.has_sorted_indices
    np.testing.assert_array_equal(sub.toarray(), mat.toarray()[np.ix_(rows, cols)])
