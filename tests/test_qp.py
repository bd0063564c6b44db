"""Tests of casplan.qp: the QP form, the OSQP and Clarabel backends, and backend lookup."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
import scipy.sparse as sp

from casplan.errors import SolverNotFound
from casplan.qp import QP, available_backends, make_backend

INF = np.inf
TOL = 1e-5
BACKENDS = available_backends()


@dataclass(frozen=True)
class Case:
    """A QP with its known optimum (x*, y* in OSQP's sign convention, objective f*)."""

    qp: QP
    x: np.ndarray
    y: np.ndarray
    f: float


def _qp(P: list, q: list, A: list, lo: list, up: list) -> QP:
    """QP from dense lists; P is given upper-triangular (its stored pattern is the nonzeros)."""
    return QP(
        sp.csc_matrix(np.array(P, float)),
        np.array(q, float),
        sp.csc_matrix(np.array(A, float)),
        np.array(lo, float),
        np.array(up, float),
    )


def one_active_inequality() -> Case:
    """min (x₁−1)² + (x₂−1)² s.t. x₁ + x₂ ≤ 1.

    P = 2I, q = (−2, −2). The projection of (1, 1) on the half-plane: x* = (½, ½),
    f* = ½·2·½ − 2 = −1.5, and Px* + q = (−1, −1) = −Aᵀy gives y* = 1 (upper side active).
    """
    return Case(
        _qp([[2, 0], [0, 2]], [-2, -2], [[1, 1]], [-INF], [1]),
        np.array([0.5, 0.5]),
        np.array([1.0]),
        -1.5,
    )


def equality_constrained() -> Case:
    """min ½‖x‖² s.t. x₁ + x₂ + x₃ = 3, x₁ − x₂ = 0.

    The minimum-norm point: x* = (1, 1, 1), f* = 1.5; x* + Aᵀy = 0 gives y* = (−1, 0).
    """
    return Case(
        _qp(np.eye(3).tolist(), [0, 0, 0], [[1, 1, 1], [1, -1, 0]], [3, 0], [3, 0]),
        np.ones(3),
        np.array([-1.0, 0.0]),
        1.5,
    )


def infinite_bounds() -> Case:
    """min (x₁−2)² + (x₂−2)² s.t. x₁ ≤ 1, x₂ ≥ −5, x₁ + x₂ free, x₂ ≥ 2.5.

    Rows: (−inf, 1], [−5, +inf), (−inf, +inf), [2.5, +inf). P = 2I, q = (−4, −4).
    x* = (1, 2.5), f* = 7.25 − 14 = −6.75. Px* + q = (−2, 1) so y* = (2, 0, 0, −1): the upper
    side of row 0 and the lower side of row 3 are active (negative dual on a lower bound).
    """
    A = [[1, 0], [0, 1], [1, 1], [0, 1]]
    return Case(
        _qp([[2, 0], [0, 2]], [-4, -4], A, [-INF, -5, -INF, 2.5], [1, INF, INF, INF]),
        np.array([1.0, 2.5]),
        np.array([2.0, 0.0, 0.0, -1.0]),
        -6.75,
    )


def box_coupled() -> Case:
    """min ½xᵀPx + qᵀx, P = [[2, 1], [1, 2]] (stored as its upper triangle), q = (−6, 0), on
    the box −1 ≤ x ≤ 1.

    x₁ = 1 is at its upper bound; then ∂f/∂x₂ = x₁ + 2x₂ = 0 gives x₂ = −½ (interior).
    x* = (1, −½), f* = ½(2 − 1 + ½) − 6 = −5.25, y* = (4.5, 0) (∂f/∂x₁ = 2 − ½ − 6 = −4.5).
    """
    return Case(
        _qp([[2, 1], [0, 2]], [-6, 0], np.eye(2).tolist(), [-1, -1], [1, 1]),
        np.array([1.0, -0.5]),
        np.array([4.5, 0.0]),
        -5.25,
    )


CASES = [one_active_inequality, equality_constrained, infinite_bounds, box_coupled]


def primal_infeasible() -> QP:
    """x₁ + x₂ ≤ 1 and x₁ + x₂ ≥ 2: no feasible point."""
    return _qp([[2, 0], [0, 2]], [0, 0], [[1, 1], [1, 1]], [-INF, 2], [1, INF])


@pytest.fixture(params=BACKENDS)
def backend_name(request: pytest.FixtureRequest) -> str:
    """Each available backend name in turn."""
    return request.param


@pytest.mark.parametrize("make_case", CASES, ids=lambda f: f.__name__)
def test_known_optimum(backend_name: str, make_case) -> None:
    case = make_case()
    sol = make_backend(backend_name).solve(case.qp)
    assert sol.status == "solved" and sol.found
    np.testing.assert_allclose(sol.x, case.x, atol=TOL)
    np.testing.assert_allclose(sol.y, case.y, atol=TOL)
    assert sol.objective == pytest.approx(case.f, abs=TOL)
    assert sol.solve_time > 0 and sol.iterations >= 0 and sol.setup  # Clarabel may take 0


@pytest.mark.skipif(len(BACKENDS) < 2, reason="needs two QP backends")
@pytest.mark.parametrize("make_case", CASES, ids=lambda f: f.__name__)
def test_backends_agree(make_case) -> None:
    case = make_case()
    sols = [make_backend(name).solve(case.qp) for name in BACKENDS]
    for other in sols[1:]:
        np.testing.assert_allclose(other.x, sols[0].x, atol=TOL)
        np.testing.assert_allclose(other.y, sols[0].y, atol=TOL)
        assert other.objective == pytest.approx(sols[0].objective, abs=TOL)


def test_primal_infeasible_is_a_status(backend_name: str) -> None:
    sol = make_backend(backend_name).solve(primal_infeasible())
    assert sol.status == "primal_infeasible"
    assert not sol.found and sol.x is None and sol.objective is None


def test_dual_infeasible_is_a_status(backend_name: str) -> None:
    """min −x₁ + x₂² s.t. x₁ ≥ 0: unbounded below."""
    qp = _qp([[0, 0], [0, 2]], [-1, 0], [[1, 0]], [0], [INF])
    sol = make_backend(backend_name).solve(qp)
    assert sol.status == "dual_infeasible" and not sol.found


def test_unknown_setting_is_named(backend_name: str) -> None:
    with pytest.raises(ValueError, match=r"'eps_absolute'.*(eps_abs|tol_feas)"):
        make_backend(backend_name, eps_absolute=1e-3)


# --- OSQP: setup reuse ------------------------------------------------------------------------

needs_osqp = pytest.mark.skipif("osqp" not in BACKENDS, reason="osqp is not installed")


def _shifted(case: Case, dq: np.ndarray) -> QP:
    """The same QP (same arrays' pattern) with q replaced by q + dq."""
    qp = case.qp
    return QP(qp.P.copy(), qp.q + dq, qp.A.copy(), qp.l, qp.u)


@needs_osqp
def test_osqp_same_pattern_updates_without_setup() -> None:
    """box_coupled with q = (−6, −3): x₁ = 1 stays active, x₂ = (3 − 1)/2 = 1 hits its bound."""
    backend = make_backend("osqp")
    first = backend.solve(box_coupled().qp)
    again = backend.solve(_shifted(box_coupled(), np.array([0.0, -3.0])))
    assert first.setup and not again.setup and again.found
    np.testing.assert_allclose(again.x, [1.0, 1.0], atol=TOL)
    # f = ½(2 + 2 + 2) − 6 − 3 = −6; duals: ∂f = (2+1−6, 1+2−3) = (−3, 0) → y = (3, 0)
    assert again.objective == pytest.approx(-6.0, abs=TOL)
    np.testing.assert_allclose(again.y, [3.0, 0.0], atol=TOL)


@needs_osqp
def test_osqp_changed_pattern_sets_up_again_and_reset_forces_setup() -> None:
    backend = make_backend("osqp")
    assert backend.solve(one_active_inequality().qp).setup
    assert backend.solve(box_coupled().qp).setup  # same n, different P and A patterns
    assert not backend.solve(box_coupled().qp).setup
    backend.reset()
    sol = backend.solve(box_coupled().qp)
    assert sol.setup
    np.testing.assert_allclose(sol.x, box_coupled().x, atol=TOL)


def _box_with_zeros(c: float, a: float) -> QP:
    """Box QP whose P(0,1) = c and A(0,1) = a are *stored* entries even when 0.0."""
    P = sp.csc_matrix((np.array([2.0, c, 2.0]), np.array([0, 0, 1]), np.array([0, 1, 3])), (2, 2))
    A = sp.csc_matrix((np.array([1.0, a, 1.0]), np.array([0, 0, 1]), np.array([0, 1, 3])), (2, 2))
    return QP(P, np.array([-6.0, 0.0]), A, np.array([-1.0, -1.0]), np.array([1.0, 1.0]))


@needs_osqp
def test_osqp_explicit_zeros_are_part_of_the_pattern() -> None:
    """c = a = 0: separable, x* = (1, 0). c = 1, a = 0: box_coupled, x* = (1, −½).

    Then a = 1 (row 0 is x₁ + x₂ ≤ 1) must match a fresh setup of the same QP.
    """
    backend = make_backend("osqp")
    zero = _box_with_zeros(0.0, 0.0)
    assert zero.P.nnz == 3 and zero.A.nnz == 3  # explicit zeros kept by QP
    sol = backend.solve(zero)
    np.testing.assert_allclose(sol.x, [1.0, 0.0], atol=TOL)
    sol = backend.solve(_box_with_zeros(1.0, 0.0))
    assert not sol.setup
    np.testing.assert_allclose(sol.x, [1.0, -0.5], atol=TOL)
    assert sol.objective == pytest.approx(-5.25, abs=TOL)
    sol = backend.solve(_box_with_zeros(1.0, 1.0))
    fresh = make_backend("osqp").solve(_box_with_zeros(1.0, 1.0))
    assert not sol.setup and fresh.setup
    np.testing.assert_allclose(sol.x, fresh.x, atol=TOL)


@needs_osqp
def test_osqp_update_does_not_touch_earlier_qps() -> None:
    backend = make_backend("osqp")
    first = _box_with_zeros(0.0, 0.0)
    backend.solve(first)
    backend.solve(_box_with_zeros(1.0, 1.0))
    np.testing.assert_array_equal(first.P.data, [2.0, 0.0, 2.0])
    np.testing.assert_array_equal(first.A.data, [1.0, 0.0, 1.0])


@needs_osqp
def test_osqp_recovers_after_infeasible() -> None:
    backend = make_backend("osqp")
    assert backend.solve(primal_infeasible()).status == "primal_infeasible"
    case = one_active_inequality()
    qp = QP(
        case.qp.P,
        case.qp.q,
        sp.csc_matrix(np.array([[1.0, 1.0], [1.0, 1.0]])),
        np.array([-INF, -INF]),
        np.array([1.0, INF]),
    )  # same pattern as primal_infeasible
    sol = backend.solve(qp)
    assert not sol.setup and sol.found
    np.testing.assert_allclose(sol.x, case.x, atol=TOL)


# --- QP validation and backend lookup -----------------------------------------------------


def test_qp_rejects_bad_input() -> None:
    P, A = sp.csc_matrix(np.eye(2)), sp.csc_matrix(np.ones((1, 2)))
    q, lo, up = np.zeros(2), np.zeros(1), np.ones(1)
    with pytest.raises(ValueError, match="upper triangle"):
        QP(sp.csc_matrix(np.ones((2, 2))), q, A, lo, up)
    with pytest.raises(ValueError, match="columns"):
        QP(P, q, sp.csc_matrix(np.ones((1, 3))), lo, up)
    with pytest.raises(ValueError, match=r"QP\.q must be a vector of length 2"):
        QP(P, np.zeros(3), A, lo, up)
    with pytest.raises(ValueError, match=r"row 0 has l=2\.0 > u=1\.0"):
        QP(P, q, A, np.array([2.0]), up)
    with pytest.raises(ValueError, match=r"QP\.l contains \+inf"):
        QP(P, q, A, np.array([INF]), np.array([INF]))


def test_make_backend_unknown_name() -> None:
    with pytest.raises(SolverNotFound) as info:
        make_backend("osq")
    message = str(info.value)
    assert "unknown QP backend 'osq' (did you mean 'osqp'?)" in message
    assert message.endswith("available: " + ", ".join(BACKENDS))


def test_available_backends_are_constructible() -> None:
    assert BACKENDS, "no QP backend installed"
    for name in BACKENDS:
        assert make_backend(name).name == name


def test_cone_form_stacks_equalities_upper_and_negated_lower_rows() -> None:
    """Clarabel's form of l ≤ Ax ≤ u: [A_E; A_U; −A_L] x + s = [u_E; u_U; −l_L], s ∈ {0} × ℝ₊,
    rows in order within each block (a two-sided row in both inequality blocks, a free row in
    none)."""
    from casplan.qp.clarabel_backend import to_cone_form

    rng = np.random.default_rng(3)
    A = sp.random(9, 5, density=0.5, random_state=4, format="csc")
    l = np.array([1.0, -np.inf, 0.0, -2.0, -np.inf, 3.0, -1.0, -np.inf, 0.5])
    u = np.array([1.0, 2.0, np.inf, 2.0, np.inf, 3.0, 4.0, 1.0, np.inf])
    qp = QP(sp.csc_matrix(sp.eye(5)), np.zeros(5), A, l, u)
    before = A.copy()
    form = to_cone_form(qp)
    eq, up, lo = [0, 5], [1, 3, 6, 7], [2, 3, 6, 8]
    assert (form.eq.tolist(), form.up.tolist(), form.lo.tolist()) == (eq, up, lo)
    x = rng.normal(size=5)
    Ax = A @ x
    np.testing.assert_allclose(form.A @ x, np.concatenate([Ax[eq], Ax[up], -Ax[lo]]),
                               atol=1e-14)
    np.testing.assert_array_equal(form.b, np.concatenate([u[eq], u[up], -l[lo]]))
    assert sp.issparse(form.A) and form.A.format == "csc" and form.A.has_sorted_indices
    assert (before != qp.A).nnz == 0  # the QP's own matrix is untouched
