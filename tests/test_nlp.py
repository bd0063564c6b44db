"""The Ipopt back end: every spec with both back ends, statuses, options, external rows."""

from __future__ import annotations

import numpy as np
import pytest

import casplan
from casplan import data, sym
from casplan.cli import main as cli_main
from casplan.nlp import STATUS, IpoptSolver, split_options
from casplan.result import build_result

from .conftest import SPECS

SPEC_FILES = sorted(p for p in SPECS.iterdir() if p.suffix in (".yaml", ".yml", ".json"))
LINK = "r_gripper_tool_frame"


def small_request(n_steps: int = 4, **solver) -> dict:
    request = {"basic_info": {"n_steps": n_steps, "manip": "rightarm", "start_fixed": True},
               "costs": [{"type": "joint_vel", "params": {"coeffs": [1]}}],
               "init_info": {"type": "stationary"}}
    if solver:
        request["solver"] = solver
    return request


@pytest.fixture
def arm(pr2_model):
    pr2_model.set_joint_values(pr2_model.initial_values, pr2_model.dof_names)
    return pr2_model


@pytest.mark.parametrize("path", SPEC_FILES, ids=lambda p: p.name)
def test_spec_solves_with_sqp_and_ipopt(path):
    """Both back ends converge, satisfy the constraints and — without obstacles — agree on the
    cost within 2 %.

    (The SQP stops when its model improves the merit by less than 0.1 %, the original's rule,
    so its cost may sit slightly above Ipopt's. Around obstacles the problem is non-convex and
    the two may end in different local optima: the PR2 driving through the kitchen does, 9 %
    apart in cost, both safe.)"""
    problem = casplan.compile(path)
    tol = problem.spec.sqp_params.cnt_tolerance
    results = {s: casplan.solve(problem, solver=s) for s in ("sqp", "ipopt")}
    for solver, result in results.items():
        assert result.converged and result.success, f"{solver}: {result.message}"
        assert result.max_violation <= tol
        assert result.safe is True or not result.check_required
    assert results["ipopt"].solver == "ipopt" and set(results["ipopt"].costs) == set(
        results["sqp"].costs)
    if not problem.has_collision:
        assert results["ipopt"].total_cost == pytest.approx(results["sqp"].total_cost, rel=0.02)


@pytest.mark.parametrize("external", ["auto", "callback", "linearize"])
def test_collision_rows_every_way(external):
    problem = casplan.compile(SPECS / "pr2_arm_to_cart_target_table.yaml")
    outcome = IpoptSolver(problem, {"external": external}).solve(problem.x_init)
    result = build_result(problem, outcome, "ipopt")
    assert result.converged, result.message
    assert casplan.check.trajectory_is_safe(result.trajectory, problem).safe


def test_options_pass_through_the_spec(arm):
    problem = casplan.compile({
        **small_request(), "solver": {"type": "ipopt", "ipopt": {"max_iter": 1}},
        "constraints": [{"type": "joint", "params": {"vals": [0.3, 0, 0, -0.3, 0, -0.3, 0]}}],
        "init_info": {"type": "stationary"}}, arm)
    result = casplan.solve(problem)  # solver.type: ipopt
    assert result.solver == "ipopt"
    assert result.status == "iteration_limit" and "Maximum_Iterations_Exceeded" in result.message
    assert not result.converged


def test_unknown_option_names_the_spec_path(arm):
    problem = casplan.compile({**small_request(), "solver": {"type": "ipopt",
                                                             "ipopt": {"tolerance": 1e-6}}}, arm)
    with pytest.raises(casplan.SpecError, match=r"solver.ipopt.tolerance: unknown Ipopt option"):
        casplan.solve(problem)
    problem = casplan.compile({**small_request(), "solver": {"type": "ipopt",
                                                             "ipopt": {"max_iters": 3}}}, arm)
    with pytest.raises(casplan.SpecError, match=r"max_iters'.*did you mean 'max_iter'"):
        casplan.solve(problem)
    with pytest.raises(casplan.SpecError, match=r"solver\.ipopt\.external"):
        split_options({"external": "sometimes"})
    with pytest.raises(casplan.SpecError, match=r"solver\.ipopt\.common_subexpressions: "
                       r"expected true or false, got 'yes'"):
        split_options({"common_subexpressions": "yes"})


def _with_linear_solver(arm, name):
    return casplan.compile({**small_request(), "solver": {
        "type": "ipopt", "ipopt": {"linear_solver": name}}}, arm)


def test_a_linear_solver_ipopt_cannot_use_is_refused_by_name(arm):
    """Without the HSL library Ipopt answers Invalid_Option and no reason, and 'custom' crashes
    the process: both are refused at solver.ipopt.linear_solver, naming what is usable."""
    from casplan.nlp.solver import linear_solver_loads

    with pytest.raises(casplan.SpecError, match=r"solver\.ipopt\.linear_solver: expected one "
                       r"of mumps, spral.*got 'custom'"):
        casplan.solve(_with_linear_solver(arm, "custom"))
    with pytest.raises(casplan.SpecError, match=r"got 'mumsp'.*did you mean 'mumps'"):
        casplan.solve(_with_linear_solver(arm, "mumsp"))
    assert linear_solver_loads("mumps")
    assert casplan.solve(_with_linear_solver(arm, "mumps")).converged
    missing = next((n for n in ("ma27", "ma57", "pardiso") if not linear_solver_loads(n)), None)
    if missing is None:
        pytest.skip("every HSL solver loads here")
    with pytest.raises(casplan.SpecError, match=rf"linear_solver: '{missing}' cannot be loaded "
                       r"by this Ipopt.*usable here: mumps"):
        casplan.solve(_with_linear_solver(arm, missing))


def test_common_subexpressions_shrink_the_derivatives_and_keep_the_solution():
    """The cart target's pose rows share the arm's poses: merged, Ipopt's Jacobian and
    Hessian graphs are smaller, and the solve ends at the same point."""
    problem = casplan.compile(SPECS / "pr2_arm_to_cart_target.yaml")
    plain, merged = (IpoptSolver(problem, {"common_subexpressions": flag}) for flag in
                     (False, True))
    assert "common_subexpressions" not in merged.ipopt_options  # casplan's key, not Ipopt's
    for name in ("nlp_jac_g", "nlp_hess_l"):
        assert merged.solver.get_function(name).n_nodes() < plain.solver.get_function(
            name).n_nodes()
    a, b = plain.solve(problem.x_init), merged.solve(problem.x_init)
    assert a.status == b.status == casplan.Status.CONVERGED
    np.testing.assert_allclose(a.x, b.x, atol=1e-6)


def test_status_is_never_converged_when_violated(arm):
    """An equality outside the joint limits: Ipopt detects infeasibility; casplan says so."""
    builder = casplan.builder(small_request(), arm)
    builder.add_constraint(lambda v: v - 1.2, [(3, 3)], "eq", symbolic=True, name="impossible")
    result = casplan.solve(builder.build(), solver="ipopt")
    assert result.status in ("infeasible", "solver_failed"), result.message
    assert not result.success and result.violations["impossible"] > 0.1


def test_status_table_is_honest():
    assert STATUS["Solve_Succeeded"] == "converged"
    assert STATUS["Infeasible_Problem_Detected"] == "infeasible"
    assert STATUS["Maximum_Iterations_Exceeded"] == "iteration_limit"
    assert "Restoration_Failed" not in STATUS  # → solver_failed


@pytest.mark.parametrize("mode", ["numerical", "symbolic"])
def test_user_terms_solve_with_ipopt(arm, mode):
    """A nonlinear user equality (tool height) and an abs cost, numeric (callback, L-BFGS) or
    symbolic (in the graph): Ipopt and the SQP reach the same point."""
    results = []
    for solver in ("sqp", "ipopt"):
        builder = casplan.builder(small_request(), arm)
        target = float(sym.link_position(builder, LINK, np.zeros(7))[2]) + 0.05
        builder.add_constraint(lambda q, builder=builder, target=target:
                               sym.link_position(builder, LINK, q)[2:3] - target,
                               [(3, j) for j in range(7)], name="lift",
                               symbolic=mode == "symbolic")
        builder.add_err_cost(lambda v: v - 0.1, [(3, 0)], "abs", coeff=0.5, name="pan",
                             symbolic=mode == "symbolic")
        results.append(casplan.solve(builder.build(), solver=solver))
        assert results[-1].converged, f"{solver}: {results[-1].message}"
        assert results[-1].violations["lift"] < 1e-5
    assert results[1].total_cost == pytest.approx(results[0].total_cost, rel=1e-3)
    np.testing.assert_allclose(results[1].trajectory, results[0].trajectory, atol=2e-3)


def test_scalar_cost_with_ipopt(arm):
    """c = −10 cos(v − 0.4): exact through the callback (the diagonal rows give its curvature)."""
    builder = casplan.builder(small_request(3), arm)
    builder.add_cost(lambda v: -10 * np.cos(v[0] - 0.4), [(2, 0)], name="well")
    result = casplan.solve(builder.build(), solver="ipopt")
    assert result.converged
    from scipy.optimize import brentq

    optimum = brentq(lambda x: x + 10 * np.sin(x - 0.4), 0.0, 0.4)
    assert result.trajectory[2, 0] == pytest.approx(optimum, abs=1e-5)


def test_unknown_solver(arm):
    problem = casplan.compile(small_request(), arm)
    with pytest.raises(casplan.SolverNotFound, match="did you mean 'ipopt'"):
        casplan.solve(problem, solver="ipop")


@pytest.mark.parametrize("spec", ["pr2_arm_to_joint_target.yaml",
                                  "pr2_arm_to_joint_target_table.yaml"])
def test_ipopt_calls_the_iteration_callback_and_stops_on_false(spec):
    """Ipopt reports each iterate (or linearization round, with collision) to a callback, and
    a callback returning False stops it with ``stopped_by_callback``."""
    problem = casplan.compile(SPECS / spec)
    seen = []
    result = casplan.solve(problem, solver="ipopt",
                           callback=lambda record, x: seen.append((record, x.copy())))
    assert result.converged and len(seen) >= 1
    assert all(x.shape == (problem.n_vars,) for _, x in seen)
    assert [r.iteration for r, _ in seen] == list(range(len(seen)))
    stopped = casplan.solve(problem, solver="ipopt", callback=lambda record, x: False)
    assert stopped.status == "stopped_by_callback"


def test_cli_solver_ipopt(capsys):
    code = cli_main(["solve", str(SPECS / "pr2_arm_to_joint_target.yaml"), "--solver", "ipopt"])
    out = capsys.readouterr().out
    assert code == 0 and "Ipopt: Solve_Succeeded" in out


def test_bench_solvers_table(tmp_path, capsys):
    from casplan.bench import run_benchmark

    (tmp_path / "s.yaml").write_text((SPECS / "pr2_arm_to_joint_target.yaml").read_text())
    code = run_benchmark("solvers", ["--runs", "1", "--specs", str(tmp_path),
                                     "--solvers", "sqp/osqp,ipopt"])
    out = capsys.readouterr().out
    assert code == 0 and "s.yaml" in out and "ipopt" in out and "converged" in out


def test_the_outer_loop_stops_when_its_frozen_rows_are_inactive():
    """A Talos weight shift keeps its legs > 5 mm apart without trying: one linearization round,
    and the same solution as the exact rows by callback."""
    problem = casplan.compile(data.data_path("humanoid") / "talos_shift_weight.yaml")
    auto = IpoptSolver(problem, {}).solve(problem.x_init)
    exact = IpoptSolver(problem, {"external": "callback"}).solve(problem.x_init)
    assert "1 linearization rounds, frozen rows inactive" in auto.message
    assert auto.qp_solves == 1 and auto.status == exact.status == casplan.Status.CONVERGED
    np.testing.assert_allclose(auto.x, exact.x, atol=1e-5)
    collision = problem.rows.groups == problem.rows.group_names.index("self-collision")
    assert auto.values[collision].max() < -1e-3  # inactive, not merely satisfied
