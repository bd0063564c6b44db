"""A sampled path as a multi-start's initial trajectory.

:func:`sampled_path` plans start → goal with RRT-Connect (:mod:`casplan.sampling.rrt`) over the
compiled approximate check (:class:`~casplan.sampling.checker.PostureChecker`), shortcuts it, and
returns its nodes; :func:`casplan.initial.polyline` lays them on the trajectory's waypoints. The
optimizer then repairs what the approximation missed and the certificate decides success — a
sampled path is a start, never a result.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from casplan.sampling import kernel
from casplan.sampling.checker import PostureChecker
from casplan.sampling.rrt import Search, rrt_connect, segment_free, shortcut

if TYPE_CHECKING:
    from casplan.problem import Problem

NEAR = 0.05
"""When the start or the goal touches in the approximate model, postures within this of either
(max norm) [rad or m] count as free: the trees can leave them."""
STEP = 1.6
"""Longest RRT-Connect extension [rad or m, max norm]."""
RESOLUTION = 0.1
"""Segment sampling of the checks [rad or m, max norm]."""


@dataclass(frozen=True)
class SampledPath:
    """What :func:`sampled_path` found: ``path`` (k, n_dof) from start to goal, or None; the
    RRT-Connect rounds and the seconds it all took."""

    path: np.ndarray | None
    rounds: int
    seconds: float


def sampling_box(problem: Problem, goal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The joint limits, continuous joints in [−π, π], widened to hold the start and goal."""
    ends = np.vstack([np.asarray(problem.start, float), goal])
    lower = np.minimum(np.clip(problem.kinematics.lower, -np.pi, np.pi), ends.min(axis=0))
    upper = np.maximum(np.clip(problem.kinematics.upper, -np.pi, np.pi), ends.max(axis=0))
    return lower, upper


def sampled_path(problem: Problem, goal: np.ndarray, time_limit: float = 2.0, seed: int = 0,
                 margin: float = 0.0) -> SampledPath:
    """A shortcut RRT-Connect path from the problem's start to ``goal`` (module docstring).

    Args:
        problem: The compiled problem (robot, scene, ACM, DOFs).
        goal: (n_dof,) the goal posture.
        time_limit: Seconds for the search (the shortcutting adds a few checks).
        seed: Seed of the random postures.
        margin: Clearance every pair must keep [m].

    Returns:
        The path, or None in ``path`` when none was found in time or the robot's root moves
        with the DOFs (a planar base: the compiled kinematics do not cover it).
    """
    t0 = time.perf_counter()
    start, goal = np.asarray(problem.start, float), np.asarray(goal, float)
    checker = PostureChecker(problem, margin)
    if checker.chain is None:
        return SampledPath(None, 0, time.perf_counter() - t0)
    ends, chain = np.array([start, goal]), checker.chain.arrays()
    touching = [kernel.posture_touching(q, chain, checker.solids) for q in ends]
    search = Search(chain, checker.solids, *sampling_box(problem, goal),
                    step=STEP, resolution=RESOLUTION, near=NEAR if any(touching) else 0.0)
    planned = rrt_connect(search, start, goal, seed, time_limit)
    path = planned.path
    if path is not None:
        path = shortcut(path, lambda a, b: segment_free(search, ends, a, b),
                        np.random.default_rng(seed))
    return SampledPath(path, planned.rounds, time.perf_counter() - t0)
