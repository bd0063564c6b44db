"""Inverse kinematics: ``casplan.ik(...)`` (:func:`casplan.ik_search.ik`), the ``ik`` init, and
IK as a one-timestep casplan problem (:func:`solve_ik`).

``casplan.ik(robot, target_pose, link, group, scene=..., restarts=N, seed=...)`` is the public
IK: random restarts with the tutorial's base trick, a Levenberg–Marquardt solve per start,
collision-free answers (:mod:`casplan.ik_search`). This module is callable so that the name
``casplan.ik`` is both the function and the module (``from casplan.ik import IKFailed`` works).

:func:`solve_ik` is trajectory optimization with n_steps = 1 and a free start: a ``pose``
constraint on the link and a small ``joint_pos`` cost toward the seed, solved by the same SQP.
Random restarts within the joint limits (continuous joints clipped to [−π, π]) follow the seed
when a solve fails.
"""

from __future__ import annotations

import sys
import types
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from casplan.building import ProblemBuilder
from casplan.errors import RobotModelError, SpecError
from casplan.ik_search import IKFailed, IKResult, IKSolver, ik
from casplan.solving import solve, solve_unchecked
from casplan.status import Status

if TYPE_CHECKING:
    from casplan.robot import Robot
    from casplan.scene import Scene
    from casplan.spec.models import InitInfo

IK_FIELDS = ("link", "xyz", "wxyz", "pos_coeffs", "rot_coeffs")
__all__ = ["IKFailed", "IKResult", "ik", "ik_spec", "init_endpoint", "solve_ik"]


def ik_spec(
    manip: str,
    link: str,
    xyz,
    wxyz,
    seed: np.ndarray,
    pos_coeffs=None,
    rot_coeffs=None,
    seed_weight: float = 0.1,
) -> dict:
    """The spec dict of the one-timestep IK problem."""
    pose = {
        "xyz": list(map(float, xyz)),
        "wxyz": list(map(float, wxyz)),
        "link": link,
        "timestep": 0,
    }
    if pos_coeffs is not None:
        pose["pos_coeffs"] = list(pos_coeffs)
    if rot_coeffs is not None:
        pose["rot_coeffs"] = list(rot_coeffs)
    return {
        "basic_info": {"n_steps": 1, "manip": manip, "start_fixed": False},
        "costs": [
            {
                "type": "joint_pos",
                "name": "ik_seed",
                "params": {"vals": seed.tolist(), "coeffs": [seed_weight], "timestep": 0},
            }
        ],
        "constraints": [{"type": "pose", "name": "ik_pose", "params": pose}],
        "init_info": {"type": "stationary"},
        "solver": {"params": {"max_iter": 100, "cnt_tolerance": 1e-5}},
    }


def _restart_seeds(lower, upper, seed, n: int, rng) -> list[np.ndarray]:
    lo, hi = np.clip(lower, -np.pi, np.pi), np.clip(upper, -np.pi, np.pi)
    return [np.clip(seed, lower, upper)] + [rng.uniform(lo, hi) for _ in range(n)]


def solve_ik(
    robot: Robot,
    manip: str,
    link: str,
    xyz: Sequence[float],
    wxyz: Sequence[float],
    seed: np.ndarray | None = None,
    pos_coeffs=None,
    rot_coeffs=None,
    restarts: int = 20,
    rng_seed: int = 0,
    path: str = "ik",
    scene: Scene | None = None,
    margin: float = 0.025,
) -> np.ndarray:
    """DOF values of ``manip`` that put ``link`` at the pose (xyz [m], wxyz).

    Args:
        robot: The robot (its state is restored afterwards).
        manip: The DOF group.
        link: The link to place.
        xyz: Target position in the world frame [m].
        wxyz: Target orientation (unit quaternion, w first).
        seed: First initial guess (default the current values); also what the solution stays near.
        pos_coeffs: Weights of the position rows (0 drops a row).
        rot_coeffs: Weights of the rotation rows (0 drops a row).
        restarts: Random restarts after the seed.
        rng_seed: Seed of the restart generator (results are deterministic).
        path: Spec path for errors.
        scene: Obstacles; when it has any, the IK adds a discrete collision cost (coeff 20,
            ``margin``) and a solution counts only if it is certified collision-free (self
            included); without, it is an init's endpoint, not checked (the motion it seeds is
            certified as a whole when its problem has a scene or a collision term).
        margin: Collision margin of the IK problem [m].

    Raises:
        IKFailed: No start reached the pose.
    """
    dofs = robot.resolve_group(manip)
    saved = robot.joint_values(dofs)
    seed = saved if seed is None else np.asarray(seed, dtype=float)
    lower, upper = robot.dof_limits(dofs)
    rng = np.random.default_rng(rng_seed)
    spec = ik_spec(manip, link, xyz, wxyz, seed, pos_coeffs, rot_coeffs)
    if scene is not None and len(scene):
        spec["costs"].append({"type": "collision", "name": "ik_collision", "params": {
            "coeffs": [20], "dist_pen": [margin], "continuous": False}})
    try:
        problem = ProblemBuilder(spec, robot, scene).build()
    except SpecError as err:
        field = err.path.rsplit(".", 1)[-1]
        where = f"{path}.{field}" if field in IK_FIELDS else path
        raise SpecError(where, f"IK endpoint: {err.message}") from err
    finally:
        robot.set_joint_values(saved, dofs)
    for guess in _restart_seeds(lower, upper, seed, restarts, rng):
        if problem.needs_check:
            result = solve(problem, x_init=guess[None, :])
        else:  # no obstacles: an init's endpoint, certified with the whole motion it seeds
            result = solve_unchecked(problem, guess[None, :])
        if result.status == Status.CONVERGED and result.safe is not False:
            return result.trajectory[0]
    raise IKFailed(
        f"{path}: no IK solution for {link} at xyz {list(xyz)} wxyz {list(wxyz)} "
        f"after {restarts + 1} starts"
    )


def init_endpoint(init: InitInfo, builder: ProblemBuilder) -> np.ndarray:
    """The endpoint of a spec's ``ik`` init, seeded at the start, clear of the builder's scene.

    With base DOFs in the problem (``rightarm+torso+base``) it is :func:`casplan.ik_search.ik`
    (random restarts with the tutorial's base trick, the spec's collision options, continuous
    joints and the base yaw unwrapped toward the start); without, the one-timestep SQP
    :func:`solve_ik` (its joint_pos pull keeps the arm's answer near the start).

    Raises:
        SpecError: ``init_info.link`` unknown. IKFailed: no start reached the pose (the message
            names the closest miss).
    """
    assert init.link is not None and init.xyz is not None and init.wxyz is not None
    if not set(builder.robot.base.dofs) & set(builder.dofs):
        return solve_ik(builder.robot, builder.spec.raw.basic_info.manip, init.link, init.xyz,
                        init.wxyz, pos_coeffs=init.pos_coeffs, rot_coeffs=init.rot_coeffs,
                        seed=builder.start, path="init_info", scene=builder.scene)
    try:
        solver = IKSolver(builder.robot, init.link, list(builder.dofs), builder.scene,
                          pos_coeffs=init.pos_coeffs, rot_coeffs=init.rot_coeffs,
                          context=builder.collision)  # not cached: the context is the builder's
        return solver.solve((init.xyz, init.wxyz), q_seed=builder.start).q
    except RobotModelError as err:
        raise SpecError("init_info.link", f"IK endpoint: {err}") from err
    except IKFailed as err:
        raise IKFailed(f"init_info: {err}", err.closest, err.attempts) from None


class _CallableModule(types.ModuleType):
    """The module type of :mod:`casplan.ik`: calling it calls :func:`casplan.ik_search.ik`."""

    def __call__(self, *args: Any, **kwargs: Any) -> IKResult:
        return ik(*args, **kwargs)


sys.modules[__name__].__class__ = _CallableModule
