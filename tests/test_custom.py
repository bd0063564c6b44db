"""Costs and constraints written in Python: numerical, analytic and symbolic, and bad input."""

from __future__ import annotations

import warnings

import casadi as ca
import numpy as np
import pytest
from scipy.optimize import brentq

import casplan
from casplan import sym
from casplan.sqp.model import RowKind
from casplan.terms.python_numeric import (
    FD_STEP,
    JacobianMismatchWarning,
    UserFunctionError,
    central_jacobian,
    curvature_diagonal,
)

LINK = "r_gripper_tool_frame"


def small_request(n_steps: int = 4) -> dict:
    """A stationary 4-step right-arm problem from the zero posture with a joint_vel cost."""
    return {"basic_info": {"n_steps": n_steps, "manip": "rightarm", "start_fixed": True},
            "costs": [{"type": "joint_vel", "params": {"coeffs": [1]}}],
            "init_info": {"type": "stationary"}}


@pytest.fixture
def arm(pr2_model):
    """The PR2 at its zero posture (every right-arm joint 0: the tool's z axis points up)."""
    pr2_model.set_joint_values(pr2_model.initial_values, pr2_model.dof_names)
    return pr2_model


def test_central_differences_are_accurate():
    v = np.array([0.3, -1.2, 2.0])
    J = central_jacobian(lambda u: np.array([np.sin(u[0]) * u[1], u[2] ** 3]), v)
    exact = np.array([[np.cos(0.3) * -1.2, np.sin(0.3), 0], [0, 0, 3 * 4.0]])
    np.testing.assert_allclose(J, exact, atol=1e-9)
    g, h = curvature_diagonal(lambda u: np.array([np.cos(u[0]) + u[1] ** 2]), v[:2],
                              np.cos(0.3) + 1.44)
    np.testing.assert_allclose(g, [-np.sin(0.3), -2.4], atol=1e-7)
    np.testing.assert_allclose(h, [-np.cos(0.3), 2.0], atol=1e-5)
    assert 5e-6 < FD_STEP < 7e-6


def solve_lift(robot, mode: str):
    """Lift the tool by 5 cm at the last step, h(q₃) = h₀ + 0.05: one nonlinear equality whose
    Jacobian is numerical, analytic (∂p/∂q_j = ω_j × (p − o_j)) or symbolic."""
    builder = casplan.builder(small_request(), robot)
    target = float(sym.link_position(builder, LINK, np.zeros(7))[2]) + 0.05

    def lift(q):
        return sym.link_position(builder, LINK, q)[2:3] - target

    def dlift(q):
        p, joints = sym.link_position(builder, LINK, q), builder.robot.tree.joints
        return np.array([[np.cross(sym.joint_axis(builder, j, q),
                                   p - sym.link_position(builder, joints[j].child, q))[2]
                          for j in builder.dofs]])

    builder.add_constraint(lift, [(3, j) for j in range(7)], "eq", name="lift",
                           jac=dlift if mode == "analytic" else None,
                           symbolic=mode == "symbolic", check_jacobian=mode == "analytic")
    problem = builder.build()
    return problem, casplan.solve(problem), target


def test_constraint_modes_reach_the_same_trajectory(arm):
    trajectories = []
    for mode in ("numerical", "analytic", "symbolic"):
        with warnings.catch_warnings():
            warnings.simplefilter("error", JacobianMismatchWarning)
            problem, result, target = solve_lift(arm, mode)
        assert result.converged, f"{mode}: {result.message}"
        assert result.violations["lift"] < 1e-5
        reached = sym.link_position(problem, LINK, result.trajectory[3])[2]
        assert reached == pytest.approx(target, abs=1e-4)
        trajectories.append(result.trajectory)
    for trajectory in trajectories[1:]:
        np.testing.assert_allclose(trajectory, trajectories[0], atol=1e-5)
    assert problem.terms[-1].type == "casadi"


def test_err_cost_penalties_are_reported_by_name(arm):
    builder = casplan.builder(small_request(), arm)

    def r(v):
        return np.array([v[0] - 0.2, 0.1 - v[0]])

    for penalty in ("squared", "abs", "hinge"):
        builder.add_err_cost(r, [(2, 0)], penalty, coeff=[2.0, 3.0], name=penalty)
    problem = builder.build()
    x = problem.x_init.reshape(-1)
    values, _ = problem.evaluate(x)
    costs, _ = casplan.result.term_report(problem, x, values)
    assert costs["squared"] == pytest.approx(2 * 0.04 + 3 * 0.01)
    assert costs["abs"] == pytest.approx(2 * 0.2 + 3 * 0.1)
    assert costs["hinge"] == pytest.approx(3 * 0.1)
    info = problem.terms[-1]
    assert info.role == "cost" and info.type == "python" and "test_custom.py" in info.path


def test_hinge_cost_optimum(arm):
    """min Σ joint_vel + 10·max(0, 0.3 − v): the hinge pulls x[3, 0] up to 0.3 exactly."""
    builder = casplan.builder(small_request(), arm)
    builder.add_err_cost(lambda v: 0.3 - v, [(3, 0)], "hinge", coeff=10.0, name="at_least")
    problem = builder.build()
    result = casplan.solve(problem)
    assert result.converged and result.trajectory[3, 0] == pytest.approx(0.3, abs=1e-4)
    assert result.costs["at_least"] == pytest.approx(0.0, abs=1e-3)


@pytest.mark.parametrize("mode", ["numerical", "analytic", "symbolic"])
def test_scalar_cost_may_be_negative(arm, mode):
    """c(v) = −cos(v − 0.4) (in [−1, 1]; a √c row would be unsound) is minimal at v = 0.4."""
    builder = casplan.builder(small_request(3), arm)
    cos = ca.cos if mode == "symbolic" else np.cos
    grad = (lambda v: np.sin(v - 0.4)) if mode == "analytic" else None
    builder.add_cost(lambda v: -cos(v[0] - 0.4) * 10, [(2, 0)], grad=None if grad is None
                     else (lambda v: 10 * grad(v)), name="well", symbolic=mode == "symbolic")
    problem = builder.build()
    result = casplan.solve(problem)
    assert result.converged, result.message
    # joint_vel (x0 = 0, x1 = x2 / 2) costs x2² / 2: the optimum solves x + 10 sin(x − 0.4) = 0
    optimum = brentq(lambda x: x + 10 * np.sin(x - 0.4), 0.0, 0.4)
    assert result.trajectory[2, 0] == pytest.approx(optimum, abs=1e-3)
    assert result.costs["well"] < -9.9
    kinds = problem.rows.kinds[problem.rows.groups == len(problem.terms) - 1]
    assert RowKind.LINEAR in kinds


def test_check_jacobian_warns_on_a_wrong_jacobian(arm):
    builder = casplan.builder(small_request(), arm)
    with pytest.warns(JacobianMismatchWarning, match=r"'wrong' \(t=1\).*row 0, var \(1, 0\)"):
        builder.add_constraint(lambda v: np.sin(v), [(1, 0)], jac=lambda v: [[2.0]],
                               name="wrong", check_jacobian=True)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        builder.add_constraint(lambda v: np.sin(v), [(1, 1)], jac=lambda v: [[np.cos(v[0])]],
                               name="right", check_jacobian=True)


def test_affine_symbolic_constraint_becomes_hard_rows(arm):
    k = casplan.compile(small_request(), arm).linear_A.shape[0]
    builder = casplan.builder(small_request(), arm)
    builder.add_constraint(lambda v: v[0] + v[1] - 0.5, [(3, 0), (3, 1)], "eq", symbolic=True,
                           name="sum")
    problem = builder.build()
    assert problem.linear_A.shape[0] == k + 1
    result = casplan.solve(problem)
    assert result.trajectory[3, 0] + result.trajectory[3, 1] == pytest.approx(0.5, abs=1e-6)
    assert "sum" in result.violations


def test_sym_helpers_agree_numeric_and_symbolic(arm):
    problem = casplan.compile(small_request(), arm)
    q = np.array([0.1, 0.2, -0.3, -0.4, 0.5, -0.6, 0.7])
    T = sym.link_pose(problem, LINK, q)
    np.testing.assert_allclose(T, problem.robot.kinematics("rightarm")
                               .link_transform_numeric(LINK, q), atol=1e-12)
    qs = ca.SX.sym("q", 7)
    f = ca.Function("d", [qs, problem.kinematics.p], [sym.link_direction(problem, LINK,
                                                                          [0, 0, 1], qs)])
    np.testing.assert_allclose(np.asarray(f(q, problem.robot_p)).ravel(),
                               T[:3, 2], atol=1e-12)
    d = lambda u: sym.link_direction(problem, LINK, [0, 0, 1], u)  # noqa: E731
    J = central_jacobian(d, q)
    analytic = np.array([np.cross(sym.joint_axis(problem, j, q), d(q)) for j in problem.dofs]).T
    np.testing.assert_allclose(J, analytic, atol=1e-8)
    with pytest.raises(ValueError, match="7 DOF values of one timestep"):
        sym.link_pose(problem, LINK, q[:3])


# --- bad input -------------------------------------------------------------------------------

@pytest.mark.parametrize(("vars", "message"), [
    ([(4, 0)], r"vars\[0\]: timestep 4 out of range: expected 0..3"),
    ([(1, 7)], r"vars\[0\]: DOF index 7 out of range: expected 0..6"),
    ([(1, "r_elbow")], r"unknown DOF 'r_elbow'"),
    ([(1, 0), (1, 0)], "twice"),
    ([], "vars is empty"),
    ([3], r"vars\[0\] = 3 is not a \(timestep, dof\) pair"),
])
def test_bad_vars_fail_before_the_solve(arm, vars, message):
    builder = casplan.builder(small_request(), arm)
    with pytest.raises(casplan.CasplanError, match=message):
        builder.add_constraint(lambda v: v, vars, name="c")


def test_dof_names_are_accepted(arm):
    builder = casplan.builder(small_request(), arm)
    builder.add_constraint(lambda v: v - 0.1, [(2, "r_elbow_flex_joint")], "ineq", name="c")
    problem = builder.build()
    assert problem.rows.n_rows > 0


@pytest.mark.parametrize(("f", "message"), [
    (lambda v: [np.nan, 0.0], r"term 'bad' \(t=1..2\): f returned non-finite values \[nan, 0.0\]"),
    (lambda v: 1 / 0, r"term 'bad' \(t=1..2\): f raised ZeroDivisionError"),
    (lambda v: "up", r"f returned 'up', not numbers"),
])
def test_bad_functions_are_named(arm, f, message):
    builder = casplan.builder(small_request(), arm)
    with pytest.raises(UserFunctionError, match=message):
        builder.add_constraint(f, [(1, 0), (2, 0)], name="bad")


def test_wrong_length_during_the_solve_names_term_and_step(arm):
    builder = casplan.builder(small_request(), arm)
    calls = []

    def shrinking(v):
        calls.append(1)
        return v - 0.2 if len(calls) < 3 else v[:0]

    builder.add_constraint(shrinking, [(2, 1)], name="shrinks")
    with pytest.raises(UserFunctionError, match=r"'shrinks' \(t=2\): f returned 0 values "
                                                r"\[\], expected 1"):
        problem = builder.build()
        casplan.solve(problem)


def test_bad_jacobian_shape_and_names(arm):
    builder = casplan.builder(small_request(), arm)
    expected = r"'j' \(t=1\): jac returned 3 values.*expected an \(2, 2\) array"
    with pytest.raises(UserFunctionError, match=expected):
        builder.add_constraint(lambda v: v, [(1, 0), (1, 1)], jac=lambda v: [1, 2, 3], name="j")
    builder.add_constraint(lambda v: v, [(1, 0)], name="dup")
    with pytest.raises(casplan.CasplanError, match="a term named 'dup' already exists"):
        builder.add_constraint(lambda v: v, [(1, 1)], name="dup")
    with pytest.raises(casplan.CasplanError, match="kind must be one of eq, ineq"):
        builder.add_constraint(lambda v: v, [(1, 1)], kind="less")
    with pytest.raises(casplan.CasplanError, match="penalty must be one of"):
        builder.add_err_cost(lambda v: v, [(1, 1)], penalty="l2")
    with pytest.raises(casplan.CasplanError, match="coeff must be one or 1 finite values"):
        builder.add_err_cost(lambda v: v, [(1, 1)], coeff=[1, 2])
    with pytest.raises(UserFunctionError, match="f returned 2 values"):
        builder.add_cost(lambda v: v, [(1, 0), (1, 1)], name="notscalar")


def test_symbolic_function_that_is_not_symbolic_is_explained(arm):
    builder = casplan.builder(small_request(), arm)

    def numeric_only(v):
        return [float(v[0])]

    with pytest.raises(UserFunctionError, match="write it with CasADi operations"):
        builder.add_constraint(numeric_only, [(1, 0)], symbolic=True, name="s")
    with pytest.raises(UserFunctionError, match="not finite at the initial trajectory"):
        builder.add_constraint(lambda v: ca.log(v - 1), [(1, 0)], symbolic=True, name="log")


def test_user_terms_reach_results_and_viewer_panels(arm):
    from casplan.viewer.panels import costs_markdown

    builder = casplan.builder(small_request(), arm)
    builder.add_constraint(lambda v: v - 0.1, [(3, 0)], name="up3")
    builder.add_err_cost(lambda v: v, [(2, 1)], "abs", name="keep_low", symbolic=True)
    problem = builder.build()
    result = casplan.solve(problem)
    assert "up3" in result.violations and "keep_low" in result.costs
    table = costs_markdown(result.costs, result.violations)
    assert "up3" in table and "keep_low" in table
    assert casplan.Result.from_dict(result.to_dict()).violations.keys() == result.violations.keys()


def test_a_built_problem_is_frozen(arm):
    """Python terms go on the builder; the problem refuses them, and a builder builds once."""
    builder = casplan.builder(small_request(), arm)
    problem = builder.build()
    with pytest.raises(casplan.CasplanError, match=r"frozen.*ProblemBuilder"):
        problem.add_constraint(lambda v: v, [(1, 0)])
    with pytest.raises(casplan.CasplanError, match="built its problem"):
        builder.add_constraint(lambda v: v, [(1, 0)])
    with pytest.raises(casplan.CasplanError, match="built its problem already"):
        builder.build()
    with pytest.raises(AttributeError):
        problem.n_steps = 3  # type: ignore[misc]
    with pytest.raises(ValueError):
        problem.x_init[0, 0] = 1.0


def test_a_symbolic_term_that_turns_nan_mid_solve_is_named(arm):
    """√(v − 0.5) is finite at the start (v = 1 at t = 2) but not where a linear cost pulls v
    (down, past 0.5): the solve stops, names the term and its timestep, and returns the last
    finite trajectory."""
    request = small_request()
    request["init_info"] = {"type": "given_traj", "data": [[0.0] * 7] + [[1.0] + [0.0] * 6] * 3}
    request["basic_info"]["start_fixed"] = False
    builder = casplan.builder(request, arm)
    builder.add_err_cost(lambda v: ca.sqrt(v - 0.5), [(2, 0)], name="wall", symbolic=True)
    builder.add_cost(lambda v: 10 * v[0], [(2, 0)], name="pull", symbolic=True)
    result = casplan.solve(builder.build())
    assert result.status == "evaluation_failed"
    assert "term 'wall' (t=2" in result.message and "not finite" in result.message
    assert np.all(np.isfinite(result.trajectory))
    assert result.trajectory[2, 0] > 0.5  # the last point where √ was defined
