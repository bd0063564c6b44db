"""The orchestration of a solve: the time budget across attempts, the QP backend chosen by
``auto``, the fallback policy, and the collision escalation."""

from __future__ import annotations

import time

import numpy as np
import pytest

import casplan
from casplan.qp import FallbackBackend, make_backend
from casplan.qp.problem import QP
from casplan.sqp import SQP, SQPParams
from casplan.status import Status

from .test_collision import _midway_box, _spec
from .test_qp import box_coupled

SMALL = {"basic_info": {"n_steps": 4, "manip": "rightarm", "start_fixed": True},
         "costs": [{"type": "joint_vel", "params": {"coeffs": [1]}}],
         "constraints": [{"type": "joint", "params": {"vals": [0.3, 0, 0, -0.4, 0, -0.3, 0]}}],
         "init_info": {"type": "stationary"}}


@pytest.fixture
def arm(pr2_model):
    pr2_model.set_joint_values(pr2_model.initial_values, pr2_model.dof_names)
    return pr2_model


def _slow_problem(robot, delay: float) -> casplan.Problem:
    """SMALL with a Python cost that takes ``delay`` seconds per call (and never settles)."""
    builder = casplan.builder(SMALL, robot)

    def slow(v):
        time.sleep(delay)
        return np.array([np.sin(3 * v[0]) + v[0] ** 2])

    builder.add_err_cost(slow, [(2, 0)], name="slow")
    return builder.build()


@pytest.mark.parametrize("solver", ["sqp", "ipopt"])
def test_the_time_limit_covers_every_attempt(arm, solver):
    """Five starts that each take longer than the budget: the solve stops at the budget (one
    evaluation late at most), later starts never begin, and the result says time_limit."""
    problem = _slow_problem(arm, 0.01)
    waypoints = [np.zeros(7).tolist()] * 4
    t0 = time.perf_counter()
    result = casplan.solve(problem, solver=solver, waypoints=waypoints, time_limit=0.25,
                           params=SQPParams(max_iter=1000, min_approx_improve=0.0,
                                            min_approx_improve_frac=0.0))
    spent = time.perf_counter() - t0
    # unbounded, each start would run a thousand 10 ms steps; bounded, the solve ends soon after
    # the budget (its dense check and one evaluation later; generous for a loaded machine)
    assert spent < 0.25 + 5.0, spent
    assert len(result.attempts) <= 2
    assert result.attempts[0]["status"] == "time_limit"


def test_auto_picks_clarabel_with_collision_and_osqp_without(arm):
    plain = casplan.solve(casplan.compile(SMALL, arm))
    assert plain.solver == "sqp/osqp"
    table = casplan.solve(casplan.compile(_spec([_midway_box()])))
    assert table.solver == "sqp/clarabel"


def test_the_fallback_policy():
    """OSQP capped at one iteration fails a QP: the fallback (Clarabel) solves that QP once, and
    the answer says it came from the fallback; a primary that succeeds is used as it is."""
    qp = box_coupled().qp
    policy = FallbackBackend(make_backend("osqp", max_iter=1), make_backend("clarabel"))
    sol = policy.solve(qp)
    assert sol.found and sol.extras["fallback_from"] == {"backend": "osqp", "status": "max_iter"}
    np.testing.assert_allclose(sol.x, [1.0, -0.5], atol=1e-6)
    assert policy.fallbacks == 1 and policy.last_solves == 2
    easy = FallbackBackend(make_backend("osqp"), make_backend("clarabel"))
    assert easy.solve(qp).found and easy.fallbacks == 0 and easy.last_solves == 1
    assert "fallback_from" not in easy.solve(QP(qp.P, qp.q, qp.A, qp.l, qp.u)).extras


def test_the_sqp_counts_fallback_solves_and_fails_without_a_fallback(arm):
    problem = casplan.compile(SMALL, arm).view()
    x0 = problem.problem.x_init.reshape(-1)
    with_fallback = SQP(problem, qp="osqp", qp_options={"max_iter": 1}).solve(x0)
    assert with_fallback.status == Status.CONVERGED
    alone = SQP(problem, qp="osqp", qp_options={"max_iter": 1}, qp_fallback=None).solve(x0)
    assert alone.status == Status.QP_FAILED and "osqp" in alone.message
    assert with_fallback.qp_solves > alone.qp_solves


def test_escalation_turns_an_unsafe_result_safe():
    """A collision cost too cheap to keep the arm out of a box: the first solve converges in
    collision; the escalation re-solves with the collision weights ×10 (an argument of the
    attempt, never a change to the problem) and the result is proved safe."""
    cheap = [{"type": "joint_vel", "params": {"coeffs": [1]}},
             {"type": "collision", "params": {"coeffs": [1], "dist_pen": [0.025]}}]
    problem = casplan.compile(_spec([_midway_box()], costs=cheap))
    weights = problem.rows.weights.copy()
    result = casplan.solve(problem, waypoints=[], escalate=2)
    first, last = result.attempts[0], result.attempts[-1]
    assert first["safe"] is False and first["status"] == "converged"
    assert "collision ×10" in last["init"] and last["safe"] is True
    assert result.success and result.safe
    np.testing.assert_array_equal(problem.rows.weights, weights)
    without = casplan.solve(problem, waypoints=[], escalate=0)
    assert not without.success and len(without.attempts) == 1
