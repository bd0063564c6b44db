"""The dense safety check of a finished trajectory.

Waypoints are interpolated linearly in joint space, finely enough that between two samples no
joint moves more than ``max_joint_step`` [rad or m] and no point of a link's collision shapes
more than ``max_point_step`` [m]; every sample is checked against the obstacles and for
self-collision (the ACM's pairs excepted), and every waypoint against the joint limits (a fixed
start outside them excepted: it is the user's, and warned about when the problem is built). This
is the check that decides success, independent of the optimizer's own linearized view (which
only sees waypoints and swept hulls).
"""

from __future__ import annotations

import math
import weakref
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING

import numpy as np

from casplan.collision.kinematics import LinkJacobians
from casplan.collision.world import CollisionWorld

if TYPE_CHECKING:
    from casplan.problem import Problem

LIMIT_TOLERANCE = 1e-6
"""A waypoint beyond a joint limit by more than this is unsafe [rad or m]."""


@dataclass(frozen=True)
class SafetyReport:
    """What the dense check found.

    Attributes:
        safe: No sample is in collision.
        samples: Number of samples checked.
        first_collision: The first colliding sample, or None: ``segment`` (waypoint index t of
            the segment t → t+1), ``fraction`` along it, ``link``, ``other``, ``depth`` [m].
        min_clearance: The smallest distance seen within ``clearance_query`` [m] (None when
            nothing came that close); negative when in collision.
        joint_limit: The first waypoint beyond a joint limit, or None: ``step``, ``joint``,
            ``value``, ``limit``, ``excess`` [rad or m].
    """

    safe: bool
    samples: int
    first_collision: dict | None
    min_clearance: float | None
    joint_limit: dict | None = None

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> SafetyReport:
        return cls(**data)

    def describe(self) -> str:
        if self.joint_limit is not None:
            j = self.joint_limit
            return (f"beyond a joint limit at waypoint {j['step']}: {j['joint']} = "
                    f"{j['value']:.4g}, limit {j['limit']:.4g} (by {j['excess']:.3g})")
        if self.safe:
            clear = "n/a" if self.min_clearance is None else f"{self.min_clearance * 1e3:.1f} mm"
            return f"safe ({self.samples} samples, min clearance {clear})"
        c = self.first_collision
        return (f"in collision at segment {c['segment']} + {c['fraction']:.2f}: {c['link']} vs "
                f"{c['other']}, depth {c['depth'] * 1e3:.1f} mm")


def collision_world(problem: Problem) -> CollisionWorld:
    """The problem's collision world (built on first use)."""
    return problem.collision.world


def joint_limit_violation(trajectory: np.ndarray, problem: Problem) -> dict | None:
    """The first waypoint beyond a joint limit by more than :data:`LIMIT_TOLERANCE`, or None.

    A fixed start outside a limit is the user's (the robot is there): the limit is widened to
    the start's value, so staying there or moving back inside is allowed, going further is not.
    """
    lower, upper = problem.kinematics.lower, problem.kinematics.upper
    if problem.spec.raw.basic_info.start_fixed:
        lower, upper = np.minimum(lower, problem.start), np.maximum(upper, problem.start)
    for t in range(len(trajectory)):
        q = trajectory[t]
        excess = np.maximum(lower - q, q - upper)
        j = int(np.argmax(excess))
        if excess[j] > LIMIT_TOLERANCE:
            limit = lower[j] if q[j] < lower[j] else upper[j]
            return {"step": t, "joint": problem.dofs[j], "value": float(q[j]),
                    "limit": float(limit), "excess": float(excess[j])}
    return None


def _box_corners(points: np.ndarray, inflate: float) -> np.ndarray:
    """The 8 corners of the axis-aligned box around ``points`` grown by ``inflate`` (link frame)."""
    lo, hi = points.min(axis=0) - inflate, points.max(axis=0) + inflate
    return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                     for z in (lo[2], hi[2])])


_VERTICES: weakref.WeakKeyDictionary[CollisionWorld, dict] = weakref.WeakKeyDictionary()
"""Per world and link list, the points of :func:`_vertices` (its shapes never change)."""


def _vertices(world: CollisionWorld, links: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """Points bounding the links' collision shapes (M, 3) in their link frames, and their links
    (computed once per world and link list).

    Between two samples a link moves rigidly, and the displacement |ΔR p + Δt| of a point is
    convex in p, so its largest value over a shape is at most its largest value over the corners
    of a box around the shape: 8 corners per shape bound the point steps conservatively.
    """
    known: dict = _VERTICES.setdefault(world, {})
    if tuple(links) in known:
        return known[tuple(links)]
    points, owner = [], []
    for k, link in enumerate(links):
        for shape in world.shapes[link]:
            points.append(_box_corners(np.asarray(shape.vertices, float), shape.inflate))
            owner.append(np.full(8, k))
    found = ((np.vstack(points), np.concatenate(owner)) if points else
             (np.zeros((0, 3)), np.zeros(0, dtype=int)))
    known[tuple(links)] = found
    return found


def _max_point_step(poses: np.ndarray, verts: tuple[np.ndarray, np.ndarray]) -> float:
    """Largest displacement of any shape point between consecutive samples [m].

    poses: (S, n_links, 4, 4). Points at every sample: R[s, link(m)] v_m + t[s, link(m)].
    """
    v, owner = verts
    if len(v) == 0 or len(poses) < 2:
        return 0.0
    chosen = poses[:, owner]  # (S, M, 4, 4)
    R, t = chosen[..., :3, :3], chosen[..., :3, 3]
    world = (R @ v[None, :, :, None])[..., 0] + t
    return float(np.sqrt((np.diff(world, axis=0) ** 2).sum(axis=2)).max())


def _sample_poses(poser: LinkJacobians, p: np.ndarray, q0, q1, fractions) -> np.ndarray:
    """(S, n_links, 4, 4) link poses at the joint-space interpolation points, one FK call."""
    Q = (1 - fractions)[:, None] * q0 + fractions[:, None] * q1
    return poser.poses_many(Q, p)


def _segment_samples(q0, q1, poser, p, verts, max_joint_step, max_point_step):
    """(fractions, poses) of a segment sampled finely enough for both step limits."""
    n = max(1, math.ceil(float(np.max(np.abs(q1 - q0))) / max_joint_step))
    while True:
        fractions = np.linspace(0.0, 1.0, n + 1)
        poses = _sample_poses(poser, p, q0, q1, fractions)
        worst = _max_point_step(poses, verts)
        if worst <= max_point_step or n >= 10_000:
            return fractions, poses
        n = math.ceil(n * worst / max_point_step * 1.05)


def trajectory_is_safe(trajectory: np.ndarray, problem: Problem, max_joint_step: float = 0.01,
                       max_point_step: float = 0.01, clearance_query: float = 0.05
                       ) -> SafetyReport:
    """Check a trajectory densely for collisions (obstacles and self).

    Args:
        trajectory: (n_steps, n_dof) waypoints of the problem's DOFs.
        problem: The compiled problem (robot, scene, ACM and collision geometry).
        max_joint_step: Largest joint change between samples [rad or m].
        max_point_step: Largest displacement of a collision-shape point between samples [m].
        clearance_query: Distances up to this are measured for ``min_clearance`` [m].
    """
    context = problem.collision
    world, poser, p = context.world, context.poser, context.params
    links = poser.links
    verts = _vertices(world, links)
    traj = np.asarray(trajectory, float).reshape(-1, len(problem.dofs))
    beyond = joint_limit_violation(traj, problem)
    if beyond is not None:
        return SafetyReport(False, 0, None, None, beyond)
    samples, min_clear = 0, math.inf
    segments = max(len(traj) - 1, 1)
    for t in range(segments):
        q0, q1 = traj[t], traj[min(t + 1, len(traj) - 1)]
        fractions, poses = _segment_samples(q0, q1, poser, p, verts, max_joint_step,
                                            max_point_step)
        start = 0 if t == 0 else 1
        for f, T in zip(fractions[start:], poses[start:], strict=True):
            samples += 1
            world.set_link_poses({link: T[k] for k, link in enumerate(links)})
            found = world.contacts(clearance_query, links=links)
            if not found:
                continue
            worst = min(found, key=lambda c: c.distance)
            min_clear = min(min_clear, worst.distance)
            if worst.distance < 0:
                hit = {"segment": t, "fraction": float(f), "link": worst.link_a,
                       "other": worst.name_b, "depth": float(-worst.distance)}
                return SafetyReport(False, samples, hit, float(worst.distance))
    clearance = None if math.isinf(min_clear) else float(min_clear)
    return SafetyReport(True, samples, None, clearance)
