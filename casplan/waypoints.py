"""Waypoint postures for the multi-start, derived from the robot and the scene.

A start → waypoint → goal initial trajectory (:func:`casplan.initial.waypoint_path`) gets the
optimizer out of the local minimum of a straight line through an obstacle. The postures are
found for any robot, not read from a table:

1. **Candidates.** The SRDF's ``group_state`` postures that set at least half of the problem's
   DOFs (the others at the mean of start and goal), and ``samples`` postures drawn uniformly
   within the joint limits (continuous joints in [−π, π]), seeded so runs repeat. Each comes
   with its *yaw* joint — the first revolute DOF whose axis is vertical (turning it moves no
   point up or down: the Panda's joint 1, the UR5's and the Fetch's shoulder pan) — also set to
   the mean of the start's and goal's values, as the original benchmark's "ready" variants do.
2. **Clearance.** A candidate must be free of collision (obstacles and self, the ACM's pairs
   excepted).
3. **The path.** Each free candidate's straight segments start → waypoint → goal are sampled at
   :data:`PATH_SAMPLES` interior points each and scored by the clearance they lack,
   ``Σ max(0, m − d)`` over the samples with m = :data:`PATH_MARGIN` and d the smallest
   obstacle distance there (a self penetration counts as its depth below zero): a path the
   optimizer has little to repair first. Ties (several free paths) go to the shorter path in
   joint space. A candidate is abandoned as soon as its partial score exceeds the
   ``count``-th best so far.

The best ``count`` postures, no two within 0.2 rad of each other (max norm), are returned in
that order — after the SRDF postures themselves (:func:`named_postures`), tried first with the
yaw joint at the mean of start and goal, at the goal's and at the start's value, as the original
benchmark tries its "ready" posture (on the Panda dev set the ranked postures alone solved
97.4 % against 99.4 % for "ready" with those three variants). Measured on the
MotionBenchMaker dev sets: see :mod:`casplan.bench.settings`.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from casplan.initial import waypoint_path

if TYPE_CHECKING:
    from casplan.problem import Problem

PATH_MARGIN = 0.05
"""Clearance a path sample should have [m]; what it lacks is its score."""
PATH_SAMPLES = 8
"""Interior samples per straight segment of a candidate's path."""
DISTINCT = 0.2
"""Returned postures differ from each other by more than this in some joint [rad or m]."""


@dataclass(frozen=True)
class Candidate:
    """A waypoint posture and its path's score: ``deficit`` (clearance lacking along the path,
    Σ over the samples [m]) and ``length`` (joint-space length start → q → goal [rad or m])."""

    q: np.ndarray
    source: str
    deficit: float = 0.0
    length: float = 0.0


def yaw_joint(problem: Problem) -> int | None:
    """Index of the first revolute DOF whose axis is vertical at the start, or None.

    Turning a vertical axis moves no point up or down, so the moving links' heights do not
    change when that DOF alone moves by 0.3 rad (and some point moves sideways).
    """
    poser, p = problem.collision.poser, problem.collision.params
    if not poser.links:
        return None
    q0 = np.asarray(problem.start, float)
    joints = problem.robot.tree.joints
    base = poser.poses_many(q0[None], p)[0][:, :3, 3]
    for j, name in enumerate(problem.dofs):
        joint = joints.get(name)
        if joint is None or joint.type not in ("revolute", "continuous"):
            continue
        q = q0.copy()
        q[j] += 0.3
        moved = poser.poses_many(q[None], p)[0][:, :3, 3]
        if np.abs(moved[:, 2] - base[:, 2]).max() < 1e-6 and np.abs(moved - base).max() > 1e-4:
            return j
    return None


def _srdf_postures(problem: Problem, fill: np.ndarray) -> list[tuple[str, np.ndarray]]:
    """The SRDF postures that set at least half of the DOFs; the others at ``fill``."""
    out = []
    dofs = list(problem.dofs)
    for name, state in problem.robot.named_states.items():
        known = [j for j, d in enumerate(dofs) if d in state]
        if 2 * len(known) < len(dofs):
            continue
        q = fill.copy()
        for j in known:
            q[j] = state[dofs[j]]
        out.append((f"srdf {name}", q))
    return out


def _random_postures(problem: Problem, count: int, seed: int) -> list[tuple[str, np.ndarray]]:
    lower, upper = problem.kinematics.lower, problem.kinematics.upper
    lower, upper = np.clip(lower, -np.pi, np.pi), np.clip(upper, -np.pi, np.pi)
    rng = np.random.default_rng(seed)
    return [(f"random {k}", rng.uniform(lower, upper)) for k in range(count)]


def candidates(problem: Problem, goal: np.ndarray, samples: int, seed: int
               ) -> list[tuple[str, np.ndarray]]:
    """(source, posture) of every candidate, with its yaw variant (see the module docstring)."""
    start = np.asarray(problem.start, float)
    middle = (start + goal) / 2.0
    base = _srdf_postures(problem, middle) + _random_postures(problem, samples, seed)
    yaw = yaw_joint(problem)
    out = []
    for source, q in base:
        out.append((source, q))
        if yaw is not None and abs(q[yaw] - middle[yaw]) > 1e-9:
            turned = q.copy()
            turned[yaw] = middle[yaw]
            out.append((f"{source}, yaw at the mean", turned))
    lower, upper = problem.kinematics.lower, problem.kinematics.upper
    return [(s, np.clip(q, lower, upper)) for s, q in out]


def _distance(problem: Problem, T: np.ndarray, cap: float) -> float:
    """At link poses T (n_links, 4, 4): the smallest obstacle distance, capped at ``cap`` [m],
    or the deepest self penetration when that is smaller (negative) [m]."""
    context = problem.collision
    links = context.poser.links
    context.world.set_link_poses({link: T[i] for i, link in enumerate(links)})
    found = context.world.contacts(cap, self_collision=False, links=links)
    found += [c for c in context.world.contacts(0.0, obstacles=False, links=links)
              if c.distance < 0.0]
    return min([cap] + [c.distance for c in found])


def _poses(problem: Problem, Q: np.ndarray) -> np.ndarray:
    return problem.collision.poser.poses_many(Q, problem.collision.params)


def _path(problem: Problem, q: np.ndarray, goal: np.ndarray, samples: int) -> np.ndarray:
    """The interior samples (2 samples, n_dof) of start → q → goal."""
    start = np.asarray(problem.start, float)
    path = waypoint_path(start, q, goal, 2 * samples + 3, samples + 1)
    return np.vstack([path[1 : samples + 1], path[samples + 2 : -1]])


def path_deficit(problem: Problem, waypoint: np.ndarray, goal: np.ndarray,
                 samples: int = PATH_SAMPLES, give_up: float = np.inf) -> float:
    """Σ max(0, PATH_MARGIN − d) [m] over ``samples`` interior points of each straight segment
    start → waypoint → goal (checked in order of distance from the ends' midpoints; inf once
    the sum passes ``give_up``)."""
    poses = _poses(problem, _path(problem, waypoint, goal, samples))
    total = 0.0
    for k in _order(samples):
        total += max(0.0, PATH_MARGIN - _distance(problem, poses[k], PATH_MARGIN))
        if total > give_up:
            return np.inf
    return total


def _order(samples: int) -> list[int]:
    """Sample indices, the middle of each segment first (where a straight path hits most)."""
    half = list(range(samples))
    half.sort(key=lambda k: abs(k - (samples - 1) / 2))
    return [k for pair in zip(half, [k + samples for k in half], strict=True) for k in pair]


def named_postures(problem: Problem, goal: np.ndarray, count: int) -> list[Candidate]:
    """Up to ``count`` collision-free SRDF postures with the yaw joint at the mean of start and
    goal, at the goal's and at the start's value (in that order per posture, postures in SRDF
    order): the original benchmark's "ready" variants, for any robot with group states."""
    start = np.asarray(problem.start, float)
    yaw = yaw_joint(problem)
    if yaw is None or count <= 0:
        return []
    out: list[Candidate] = []
    lower, upper = problem.kinematics.lower, problem.kinematics.upper
    for source, q in _srdf_postures(problem, (start + goal) / 2.0):
        for label, value in (("mean", (start[yaw] + goal[yaw]) / 2.0),
                             ("goal", goal[yaw]), ("start", start[yaw])):
            turned = q.copy()
            turned[yaw] = value
            turned = np.clip(turned, lower, upper)
            free = _distance(problem, _poses(problem, turned[None])[0], 0.0) >= 0.0
            distinct = all(np.abs(turned - c.q).max() > DISTINCT for c in out)
            if free and distinct:
                out.append(Candidate(turned, f"{source}, yaw at the {label}"))
            if len(out) == count:
                return out
    return out


def derived_waypoints(problem: Problem, goal: np.ndarray, count: int = 4, samples: int = 32,
                      seed: int = 0) -> list[Candidate]:
    """The multi-start's waypoint postures for a problem (see the module docstring): the
    named postures first (:func:`named_postures`, up to ``count``), then up to ``count``
    candidates ranked by their paths.

    Args:
        problem: The compiled problem (its start, robot, scene and collision model).
        goal: The goal posture (n_dof,).
        count: Postures at most, of each kind.
        samples: Random postures drawn.
        seed: Seed of the draw.
    """
    goal = np.asarray(goal, float)
    named = named_postures(problem, goal, count)
    return named + ranked_waypoints(problem, goal, count, samples, seed, named)


def ranked_waypoints(problem: Problem, goal: np.ndarray, count: int, samples: int, seed: int,
                     taken: list[Candidate] | None = None) -> list[Candidate]:
    """Up to ``count`` free candidates (:func:`candidates`) by their paths' deficit, then
    length, each more than :data:`DISTINCT` from the others and from ``taken``."""
    start = np.asarray(problem.start, float)
    found = candidates(problem, goal, samples, seed)
    if not found or count <= 0:
        return []
    Q = np.array([q for _, q in found])
    free = [(s, q) for (s, q), T in zip(found, _poses(problem, Q), strict=True)
            if _distance(problem, T, 0.0) >= 0.0]
    scored: list[Candidate] = []
    for source, q in free:
        bar = sorted(c.deficit for c in scored)[count - 1] if len(scored) >= count else np.inf
        deficit = path_deficit(problem, q, goal, give_up=bar)
        if np.isfinite(deficit):
            length = float(np.linalg.norm(q - start) + np.linalg.norm(goal - q))
            scored.append(Candidate(q, source, deficit, length))
    scored.sort(key=lambda c: (round(c.deficit, 6), c.length))
    chosen: list[Candidate] = []
    for c in scored:
        if all(np.abs(c.q - other.q).max() > DISTINCT for other in chosen + list(taken or [])):
            chosen.append(c)
        if len(chosen) == count:
            break
    return chosen


def problem_seed(key: str) -> int:
    """A seed from a problem's key (so that a problem's draw repeats across runs)."""
    return zlib.crc32(key.encode())
