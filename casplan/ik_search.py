"""casplan's public IK: random restarts over the joint limits with the tutorial's base trick.

``casplan.ik(robot, target_pose, link, group, scene=..., restarts=N, seed=...)`` tries the seed
(default: the robot's current values), then up to ``restarts`` random starts, and returns the
first solution that reaches the pose and is collision-free (:class:`IKResult`), or raises
:class:`IKFailed` naming the closest miss. Each start is a local Levenberg–Marquardt solve
(:mod:`casplan.ik_local`).

Random starts (the trajoptpy tutorial's ``position_base.py``):

- every joint uniform over its limits, continuous joints (and any unbounded angle) over
  [−π, π];
- with a planar base in the group (``base_x``, ``base_y``, ``base_yaw``): a random heading
  θ ∈ [−π, π), and the base placed 0.5 m back from the target along it:
  (x, y) = target_xy − 0.5 (cos θ, sin θ), yaw = θ.

A solution's continuous joints and base yaw are unwrapped to lie within π of the seed's, so a
straight line from the seed never turns a wheel or the base the long way round.
"""

from __future__ import annotations

import math
import time
import weakref
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from casplan.collision.context import CollisionContext
from casplan.errors import CasplanError
from casplan.ik_local import IKOptions, LocalIK, LocalOutcome, target_vector
from casplan.scene import Scene
from casplan.sym import check_transform, pose_matrix

if TYPE_CHECKING:
    from casplan.collision.context import CollisionOptions
    from casplan.robot import Robot

BASE_BACKOFF = 0.5
"""Distance [m] the tutorial's base trick places the base behind the target, along θ."""
PLANAR = ("base_x", "base_y", "base_yaw")


@dataclass(frozen=True, eq=False)
class IKAttempt:
    """One start and how it ended.

    Attributes:
        index: 0 for the seed, k for the k-th random restart.
        q: Where the local solve stopped (n_dof,).
        position_error: [m]; angle_error: [rad].
        collision: ``"link vs other, depth X mm"`` when it ended in collision, else None.
        iterations: Local-solve iterations.
    """

    index: int
    q: np.ndarray
    position_error: float
    angle_error: float
    collision: str | None
    iterations: int

    def reason(self) -> str:
        """Why this start failed (or "reached")."""
        pose = (f"position error {self.position_error * 1e3:.2f} mm, angle error "
                f"{math.degrees(self.angle_error):.2f}°")
        if self.collision is not None:
            return f"in collision ({self.collision}); {pose}"
        return pose

    def miss(self) -> float:
        """A scalar miss for choosing the closest: position [m] + angle [rad] × 0.1 m, plus 1
        when in collision (a collision-free miss is closer than any colliding one)."""
        return self.position_error + 0.1 * self.angle_error + (self.collision is not None)


@dataclass(frozen=True, eq=False)
class IKResult:
    """A solution of :func:`ik`.

    Attributes:
        q: The DOF values (n_dof,) in ``dofs`` order [rad or m].
        dofs: The group's DOF names.
        restarts: Starts used, the successful one included (1 = the seed worked).
        failures: The starts that failed before it, each with its reason.
        position_error: Of the solution [m]; angle_error [rad].
        time: Wall time of the search [s].
    """

    q: np.ndarray
    dofs: tuple[str, ...]
    restarts: int
    failures: tuple[IKAttempt, ...] = field(default=())
    position_error: float = 0.0
    angle_error: float = 0.0
    time: float = 0.0

    def why_restarted(self) -> list[str]:
        """One line per failed start: ``start 0 (seed): in collision (…)``."""
        return [f"start {a.index}{' (seed)' if a.index == 0 else ''}: {a.reason()}"
                for a in self.failures]


class IKFailed(CasplanError):
    """No start reached the pose collision-free; ``closest`` is the best miss.

    Attributes:
        closest: The attempt with the smallest miss (collision-free ones first), or None.
        attempts: Every attempt.
    """

    def __init__(self, message: str, closest: IKAttempt | None = None,
                 attempts: Sequence[IKAttempt] = ()) -> None:
        super().__init__(message)
        self.closest = closest
        self.attempts = tuple(attempts)


def _target_matrix(target_pose: Any) -> np.ndarray:
    """A target given as a 4x4 transform or as ``(xyz, wxyz)``, as a checked 4x4 matrix."""
    if isinstance(target_pose, tuple | list) and len(target_pose) == 2:
        xyz, wxyz = target_pose
        try:
            return pose_matrix(xyz, wxyz)
        except ValueError as err:
            raise CasplanError(f"ik target_pose: {err}") from None
    return check_transform(target_pose, "ik target_pose")


def _unbounded_angles(robot: Robot, dofs: Sequence[str]) -> np.ndarray:
    """Mask of the DOFs that are angles without limits (continuous joints, base angles)."""
    out = []
    for name in dofs:
        joint = robot.tree.joints.get(name)
        out.append(joint.type == "continuous" if joint is not None
                   else name in ("base_yaw", "base_pitch", "base_roll"))
    return np.array(out, dtype=bool)


class IKSolver:
    """The IK of one link over one group, for one robot state and scene; reused over targets.

    Args:
        robot: The robot; the joints outside ``group`` keep their current values.
        link: The link to place.
        group: A manip string (``rightarm+torso+base``) or a DOF list.
        scene: Obstacles (None or empty: collisions are not checked, self-collision neither).
        options: Tolerances and local-solve settings.
        pos_coeffs, rot_coeffs: Weights of the position and rotation rows (0 drops a row, e.g.
            ``rot_coeffs=[0, 0, 0]`` for a position-only target).
        collision_options: How the collision world is built (default: hulls, the SRDF's ACM).
        context: A collision context of this robot, group and scene to use instead of one of
            its own (a problem builder's: one FCL world for the IK and the problem, not two —
            0.14 s of compiling the drive-and-reach against 1462 boxes); ``collision_options``
            are then the context's.

    Raises:
        CasplanError: A ``context`` of another group or scene.
    """

    def __init__(self, robot: Robot, link: str, group: str | Sequence[str],
                 scene: Scene | None = None, options: IKOptions | None = None,
                 pos_coeffs: Sequence[float] | None = None,
                 rot_coeffs: Sequence[float] | None = None,
                 collision_options: CollisionOptions | None = None,
                 context: CollisionContext | None = None) -> None:
        self.robot, self.link = robot, link
        self.dofs = tuple(robot.resolve_group(group) if isinstance(group, str)
                          else robot.check_dofs(group))
        self.options = options or IKOptions()
        kin = robot.kinematics(list(self.dofs))
        kin.link_pose(link)  # an unknown link fails here, by name
        if context is not None and (context.kinematics is not kin or context.scene is not scene):
            raise CasplanError("IKSolver: the collision context given is of another group or "
                               "scene than the IK's")
        if scene is None or not len(scene):
            context = None
        elif context is None:
            context = CollisionContext(robot, scene, kin, 1, collision_options)
        weights = np.concatenate([_weights(rot_coeffs, "rot_coeffs"),
                                  _weights(pos_coeffs, "pos_coeffs")])
        self.local = LocalIK(kin, link, context, weights, self.options)
        self.lower, self.upper = kin.lower, kin.upper
        self.angles = _unbounded_angles(robot, self.dofs)
        self.base = [self.dofs.index(d) for d in PLANAR] if set(PLANAR) <= set(self.dofs) else []

    def random_start(self, rng: np.random.Generator, target_xyz: np.ndarray) -> np.ndarray:
        """A start uniform over the limits clipped to [−π, π], with the base trick."""
        lo, hi = np.clip(self.lower, -math.pi, math.pi), np.clip(self.upper, -math.pi, math.pi)
        q = rng.uniform(lo, hi)
        if self.base:
            theta = rng.uniform(-math.pi, math.pi)
            ix, iy, iyaw = self.base
            q[ix] = target_xyz[0] - BASE_BACKOFF * math.cos(theta)
            q[iy] = target_xyz[1] - BASE_BACKOFF * math.sin(theta)
            q[iyaw] = theta
        return q

    def unwrap(self, q: np.ndarray, seed: np.ndarray) -> np.ndarray:
        """q with its unbounded angles moved by multiples of 2π to within π of ``seed``."""
        out = q.copy()
        turns = np.round((q - seed) / (2 * math.pi))
        out[self.angles] -= 2 * math.pi * turns[self.angles]
        return out

    def _attempt(self, index: int, start: np.ndarray, target: np.ndarray) -> tuple[
            IKAttempt, LocalOutcome]:
        out = self.local.solve(start, target)
        hit = None
        if out.contact is not None:
            c = out.contact
            hit = f"{c.link_a} vs {c.name_b}, depth {-c.distance * 1e3:.1f} mm"
        attempt = IKAttempt(index, out.q, out.position_error, out.angle_error, hit,
                            out.iterations)
        return attempt, out

    def solve(self, target_pose: Any, restarts: int = 50, seed: int = 0,
              q_seed: Sequence[float] | np.ndarray | None = None, time_limit: float | None = None
              ) -> IKResult:
        """The first start (seed, then random restarts) that reaches ``target_pose``.

        Args:
            target_pose: A 4x4 world transform, or ``(xyz [m], wxyz)``.
            restarts: Random starts after the seed.
            seed: Seed of the random generator (the result is deterministic).
            q_seed: The first start (default: the robot's current values of the group).
            time_limit: Stop restarting after this many seconds (None: no limit).

        Raises:
            IKFailed: No start reached the pose collision-free (the message names the closest
                miss, its position and angle errors).
        """
        t0 = time.perf_counter()
        T = _target_matrix(target_pose)
        target = target_vector(T)
        first = (self.robot.joint_values(list(self.dofs)) if q_seed is None
                 else np.asarray(q_seed, float).reshape(len(self.dofs)))
        rng = np.random.default_rng(seed)
        failures: list[IKAttempt] = []
        for index in range(restarts + 1):
            start = first if index == 0 else self.random_start(rng, T[:3, 3])
            attempt, out = self._attempt(index, start, target)
            if out.success(self.options):
                q = self.unwrap(out.q, first)
                return IKResult(q, self.dofs, index + 1, tuple(failures), out.position_error,
                                out.angle_error, time.perf_counter() - t0)
            failures.append(attempt)
            if time_limit is not None and time.perf_counter() - t0 > time_limit:
                break
        raise _failure(self.link, T, failures)


def _weights(values: Sequence[float] | None, name: str) -> np.ndarray:
    if values is None:
        return np.ones(3)
    arr = np.asarray(values, float).reshape(-1)
    if arr.size == 1:
        arr = np.full(3, arr[0])
    if arr.size != 3 or not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise CasplanError(f"ik {name}: expected 1 or 3 weights ≥ 0, got {list(arr)}")
    return arr


def _failure(link: str, T: np.ndarray, attempts: list[IKAttempt]) -> IKFailed:
    closest = min(attempts, key=IKAttempt.miss) if attempts else None
    xyz = [round(float(v), 4) for v in T[:3, 3]]
    message = f"no IK solution for {link} at xyz {xyz} after {len(attempts)} starts"
    if closest is not None:
        message += (f"; closest miss: start {closest.index}, {closest.reason()}")
    return IKFailed(message, closest, attempts)


_SOLVERS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
"""Robot → {key: IKSolver}: the solvers :func:`ik` made (they follow the robot's lifetime)."""


def solver_for(robot: Robot, link: str, group: str | Sequence[str], scene: Scene | None,
               options: IKOptions, pos_coeffs: Any = None, rot_coeffs: Any = None,
               collision_options: CollisionOptions | None = None) -> IKSolver:
    """A cached :class:`IKSolver`: the same robot state (joints outside the group), group, link,
    scene object and settings give the same solver (its CasADi functions and collision world
    are built once)."""
    dofs = tuple(robot.resolve_group(group) if isinstance(group, str) else group)
    others = [d for d in robot.dof_names if d not in dofs]
    key = (link, dofs, id(scene), robot.joint_values(others).tobytes(), options,
           None if pos_coeffs is None else tuple(np.ravel(pos_coeffs)),
           None if rot_coeffs is None else tuple(np.ravel(rot_coeffs)), id(collision_options))
    cache = _SOLVERS.setdefault(robot, {})
    found = cache.get(key)
    if found is None or found[0]() is not scene:
        if len(cache) >= 16:
            cache.clear()
        solver = IKSolver(robot, link, group, scene, options, pos_coeffs, rot_coeffs,
                          collision_options)
        cache[key] = found = ((lambda: None) if scene is None else weakref.ref(scene), solver)
    return found[1]


def ik(robot: Robot, target_pose: Any, link: str, group: str | Sequence[str], *,
       scene: Scene | None = None, restarts: int = 50, seed: int = 0,
       q_seed: Sequence[float] | np.ndarray | None = None, options: IKOptions | None = None,
       pos_coeffs: Sequence[float] | None = None, rot_coeffs: Sequence[float] | None = None,
       time_limit: float | None = None,
       collision_options: CollisionOptions | None = None) -> IKResult:
    """Collision-aware IK of ``link`` over ``group`` with random restarts (module docstring).

    Args:
        robot: The robot (its state is not changed; joints outside ``group`` stay as they are).
        target_pose: A 4x4 world transform, or ``(xyz [m], wxyz)`` (quaternion w first).
        link: The link to place (e.g. ``r_gripper_tool_frame``).
        group: A manip string (``rightarm``, ``rightarm+torso+base``) or a DOF list.
        scene: Obstacles; with any, a solution must be free of them and of self-collision.
        restarts: Random starts after the seed (the tutorial's loop tries up to 100).
        seed: Seed of the random starts (deterministic results).
        q_seed: The first start (default: the robot's current values of the group).
        options: Tolerances (default 1 mm, 0.01 rad) and local-solve settings.
        pos_coeffs, rot_coeffs: Row weights; 0 drops a row from the solve and the tolerance.
        time_limit: Stop restarting after this many seconds.
        collision_options: How the collision world is built (a spec's ``robot`` section).

    Returns:
        The solution, the number of starts used and why the earlier ones failed.

    Raises:
        IKFailed: No start worked; the message names the closest miss (position and angle
            errors, and its collision if it had one).
        RobotModelError: Unknown link or group.
    """
    solver = solver_for(robot, link, group, scene, options or IKOptions(), pos_coeffs,
                        rot_coeffs, collision_options)
    return solver.solve(target_pose, restarts, seed, q_seed, time_limit)
