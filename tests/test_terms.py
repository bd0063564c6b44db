"""Every registered term: its Jacobian against finite differences, and behavioural invariants.

A term type registered without an entry in EXAMPLES fails ``test_every_term_has_an_example``, so
a new term is Jacobian-tested the day it is registered.
"""

from __future__ import annotations

from types import SimpleNamespace

import casadi as ca
import numpy as np
import pytest

import casplan
from casplan.spec.expand import expand_params
from casplan.sym import matrix_to_quat, pose_error, pose_matrix, quat_to_matrix
from casplan.terms import BuildContext, registered_types

N_STEPS = 5
TOOL = "r_gripper_tool_frame"
MID = [-0.5, 0.4, -1.0, -1.0, 0.3, -1.0, 0.2]

EXAMPLES: dict[str, dict] = {
    "joint_vel": {"coeffs": [1, 2, 3, 4, 5, 6, 7]},
    "joint_acc": {"coeffs": [1]},
    "joint_jerk": {"coeffs": [0.5]},
    "joint_pos": {"vals": MID, "coeffs": [1, 0, 2, 1, 1, 1, 3], "timestep": 2},
    "joint": {"vals": MID, "timestep": 2},
    "joint_vel_limits": {"vals": [0.1], "first_step": 1},
    "pose": {
        "xyz": [0.6, -0.3, 0.8],
        "wxyz": [0.9, 0.1, -0.3, 0.3],
        "link": TOOL,
        "timestep": 3,
        "rot_coeffs": [1, 2, 3],
        "pos_coeffs": [3, 2, 1],
    },
    "cart_vel": {"max_displacement": 0.05, "first_step": 0, "last_step": 4, "link": TOOL},
    "collision": {"coeffs": [10], "dist_pen": [0.05], "continuous": False, "query_distance": 0.3,
                  "self_collision": False},
    "zmp": {"planted_links": ["left_sole_link", "right_sole_link"], "timestep": [1, 3],
            "margin": 0.01, "coeff": 2},
    "foot_height": {"link": "right_sole_link", "clearance": 0.05, "timestep": [0, 2, 4]},
    "sole_pose": {"link": "left_sole_link", "parameter": "foot", "xy_yaw": [0.1, 0.2, 0.7],
                  "height": 0.05, "timestep": [1, 3], "rot_coeffs": [1, 2, 3]},
}
"""Parameters of each term type for the PR2 right arm (collision: with the SCENE below), or for
the robot and manip of ROBOTS.

The collision example uses a sphere obstacle: the distance from a sphere to a convex hull is
continuously differentiable outside contact, so finite differences are meaningful everywhere
(face-face contacts between polyhedra have kinks); test_collision.py covers the other pairs."""

ROBOTS: dict[str, tuple[str, str]] = {
    "zmp": ("talos", "floating_base+all_legs"),
    "foot_height": ("talos", "floating_base+all_legs"),
    "sole_pose": ("talos", "floating_base+all_legs"),
}
"""Term types that need another robot: type → (fixture name, manip); default (pr2, rightarm)."""

SCENE = {"obstacles": [{"name": "ball", "type": "sphere", "radius": 0.15,
                        "pose": {"xyz": [0.55, -0.45, 0.75]}}]}

FD_STEP = {"collision": (1e-3, 5e-3)}
"""(step, absolute tolerance) of the finite differences where the default (1e-6, 1e-6) does not
fit: FCL (libccd GJK) distances carry ~1e-6 m of noise, so their differences need a larger step."""


def _spec(term_type: str, role: str) -> dict:
    """A 5-step problem (PR2 right arm, or per ROBOTS) with the single term; the start is free."""
    entry = {"type": term_type, "params": EXAMPLES[term_type]}
    scene = SCENE if term_type == "collision" else None
    manip = ROBOTS.get(term_type, ("pr2", "rightarm"))[1]
    return {
        "scene": scene,
        "basic_info": {"n_steps": N_STEPS, "manip": manip, "start_fixed": False},
        "costs": [entry] if role == "cost" else [],
        "constraints": [entry] if role == "constraint" else [],
        "init_info": {"type": "stationary"},
    }


CASES = [(name, role) for name, t in sorted(registered_types().items()) for role in sorted(t.roles)]


def test_every_term_has_an_example():
    assert set(registered_types()) <= set(EXAMPLES), "add an example for each new term type"


def _random_x(problem, rng) -> np.ndarray:
    lo = np.clip(problem.lower, -np.pi, np.pi)
    hi = np.clip(problem.upper, -np.pi, np.pi)
    return rng.uniform(lo, hi)


def _dense_jacobian(problem, x) -> np.ndarray:
    _, jac = problem.evaluate(x)
    J = np.zeros((problem.rows.n_rows, problem.n_vars))
    J[problem.jac_rows, problem.jac_cols] = jac
    return J


def _fd_jacobian(problem, x, eps) -> np.ndarray:
    cols = []
    for i in range(problem.n_vars):
        e = np.zeros_like(x)
        e[i] = eps
        cols.append((problem.evaluate(x + e)[0] - problem.evaluate(x - e)[0]) / (2 * eps))
    return np.array(cols).T


def _term_residual(problem, x) -> np.ndarray:
    """The term's residual evaluated straight from its builder (independent of compilation)."""
    term = problem.spec.terms[0]
    kin = problem.robot.kinematics(list(problem.dofs))
    xs = ca.SX.sym("x", problem.n_vars)
    ctx = BuildContext(xs, kin.p, problem.n_steps, problem.dofs, kin, term.path, problem.robot,
                       problem.scene, problem.collision)
    manip = problem.spec.raw.basic_info.manip
    params = SimpleNamespace(**expand_params(term.params, "p", problem.n_dof, manip))
    exprs = [r.expr for r in registered_types()[term.type].build(params, ctx)]
    f = ca.Function("f", [xs, kin.p], [ca.vertcat(*exprs)])
    return np.asarray(f(x, kin.parameter_values())).ravel()


@pytest.mark.parametrize(("term_type", "role"), CASES)
def test_jacobian_matches_finite_differences(request, term_type, role):
    robot = request.getfixturevalue(ROBOTS.get(term_type, ("pr2", ""))[0])
    problem = casplan.compile(_spec(term_type, role), robot)
    rng = np.random.default_rng(7)
    n_checked = problem.rows.n_rows + problem.linear_A.shape[0]
    assert n_checked > 0, "the term produced no rows"
    eps, atol = FD_STEP.get(term_type, (1e-6, 1e-6))
    for _ in range(3):
        x = _random_x(problem, rng)
        if problem.rows.n_rows:
            np.testing.assert_allclose(
                _dense_jacobian(problem, x), _fd_jacobian(problem, x, eps), atol=atol, rtol=1e-5
            )
        if problem.linear_A.shape[0]:
            linear_residual = problem.linear_A @ x - problem.linear_u
            np.testing.assert_allclose(linear_residual, _term_residual(problem, x), atol=1e-12)


def test_zero_weight_is_the_same_as_absent(pr2):
    spec = _spec("joint_pos", "cost")
    spec["costs"][0]["params"] = {"vals": MID, "coeffs": [0]}
    assert casplan.compile(spec, pr2).rows.n_rows == 0


def test_pose_residual_is_zero_at_the_target(pr2):
    T = pr2.kinematics("rightarm").link_transform_numeric(TOOL, MID)
    R = T[:3, :3]
    w = np.sqrt(1 + np.trace(R)) / 2
    vec = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]) / (4 * w)
    wxyz = [w, *vec]
    spec = _spec("pose", "constraint")
    spec["constraints"][0]["params"] = {
        "xyz": T[:3, 3].tolist(),
        "wxyz": wxyz,
        "link": TOOL,
        "timestep": 3,
    }
    problem = casplan.compile(spec, pr2)
    x = np.zeros((N_STEPS, 7))
    x[3] = MID
    values, _ = problem.evaluate(x.ravel())
    np.testing.assert_allclose(values, 0, atol=1e-9)
    x[3, 0] += 0.01
    assert np.abs(problem.evaluate(x.ravel())[0]).max() > 1e-3


def test_pose_error_vanishes_at_target_and_measures_offsets():
    rng = np.random.default_rng(1)
    for _ in range(20):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        T = pose_matrix(rng.normal(size=3), q)
        err = np.asarray(ca.DM(pose_error(ca.SX(ca.DM(T)), T))).ravel()
        np.testing.assert_allclose(err, 0, atol=1e-12)
        shifted = T.copy()
        shifted[:3, 3] += T[:3, :3] @ np.array([0.01, -0.02, 0.03])
        err = np.asarray(ca.DM(pose_error(ca.SX(ca.DM(shifted)), T))).ravel()
        np.testing.assert_allclose(err, [0, 0, 0, 0.01, -0.02, 0.03], atol=1e-12)


@pytest.mark.parametrize("angle", [0.1, 1.0, 2.5, 3.1])
@pytest.mark.parametrize("axis", [(1, 0, 0), (0, 1, 0), (0, 0, 1), (1, 1, 1)])
def test_matrix_to_quat_is_the_inverse_of_quat_to_matrix(angle, axis):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    q = np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * axis])
    R = ca.SX(ca.DM(quat_to_matrix(q)))
    np.testing.assert_allclose(np.asarray(ca.DM(matrix_to_quat(R))).ravel(), q, atol=1e-12)


@pytest.mark.parametrize("name", ["joint_vel", "joint_acc", "joint_jerk"])
@pytest.mark.parametrize("n_steps", [2, 3, 6])
def test_difference_rows_are_the_finite_differences(name, n_steps):
    """joint_vel / acc / jerk rows are the first / second / third differences of the
    waypoints, window by window with the DOFs of a window together — none where the stencil
    is wider than the trajectory."""
    from casplan.terms.joint import STENCILS, _difference_residual

    n_dof = 3
    x = ca.SX.sym("x", n_steps * n_dof)
    ctx = SimpleNamespace(x=x, n_steps=n_steps, n_dof=n_dof, dofs=("a", "b", "c"))
    out = _difference_residual(STENCILS[name], SimpleNamespace(coeffs=np.ones(n_dof)), ctx)
    order = len(STENCILS[name]) - 1
    if order >= n_steps:
        assert out == []
        return
    X = np.random.default_rng(1).normal(size=(n_steps, n_dof))
    rows = np.asarray(ca.Function("f", [x], [out[0].expr])(X.ravel())).ravel()
    np.testing.assert_allclose(rows, np.diff(X, n=order, axis=0).ravel(), atol=1e-12)
    assert out[0].labels[:n_dof] == ("t=0 a", "t=0 b", "t=0 c")
