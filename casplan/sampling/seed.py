"""A sampled path as a multi-start's initial trajectory.

:func:`sampled_path` plans start → goal with RRT-Connect (:mod:`casplan.sampling.rrt`) over the
compiled approximate check (:class:`~casplan.sampling.checker.PostureChecker`), shortcuts it,
pulls it taut (:mod:`casplan.sampling.taut`) and returns its nodes;
:func:`casplan.initial.polyline` lays them on the trajectory's waypoints. The optimizer then
repairs what the approximation missed and the certificate decides success — a sampled path is a
start, never a result.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from casplan.sampling import kernel
from casplan.sampling.checker import PostureChecker
from casplan.sampling.rrt import Search, rrt_connect, segment_free, shortcut
from casplan.sampling.taut import partial_shortcuts

if TYPE_CHECKING:
    from casplan.problem import Problem

NEAR = 0.05
"""When the start or the goal touches in the approximate model, postures within this of either
(max norm) [rad or m] count as free: the trees can leave them."""
STEP = 1.6
"""Longest RRT-Connect extension [rad or m, max norm]."""
RESOLUTION = 0.1
"""Segment sampling of the checks [rad or m, max norm]."""
PARTIAL_TRIES = 150
"""Partial shortcuts tried per path (:mod:`casplan.sampling.taut`). On four problems per scene
of the UR5 and Fetch dev sets, 50, 150 and 300 tries shortened the paths to 86 / 82 / 80 %
(UR5) and 88 / 83 / 79 % (Fetch) of their length, at 14 / 44 / 86 ms (UR5) and 4 / 9 / 18 ms
(Fetch) a path."""

TAUT_REFINE = 4
"""The partial shortcuts check their segments at this many times a search's samples."""


@dataclass(frozen=True)
class SampledPath:
    """What :func:`sampled_path` found: ``path`` (k, n_dof) from start to goal, or None; the
    RRT-Connect rounds and the seconds it all took."""

    path: np.ndarray | None
    rounds: int
    seconds: float


SOLVE_RESERVE = 1.0
"""Seconds before a deadline that :func:`sampled_starts` leaves to the solve from its path."""
BASE_PAD = 1.0
"""How far the base may leave the box of its start and goal positions [m]."""
CLEARANCE = 0.02
"""Clearance [m] the pairs keep along the paths of :func:`sampled_starts` (those closer at the
start or goal are only kept from touching)."""
CLEARANCE_ROUNDS = 5000
"""RRT-Connect rounds spent looking for a path with :data:`CLEARANCE` before the search at
margin 0 (a budget of work, not of seconds: the same paths on any machine at any load). On
eight problems per scene of the UR5 and Fetch dev sets the clearance searches that found a
path took a median 66 (UR5) and 937 (Fetch) rounds, 90 % within 2064 and 5715; 5000 rounds
take ~0.3 s on the UR5 and ~0.1 s on the Fetch, whose posture checks cost a third."""
BLOCKED_SHARE = 0.5
"""A first init with a penetrating pair at more than this share of its waypoints is *blocked*:
the first sampled path is tried before it (:func:`planned_starts`). Of the MotionBenchMaker dev
sets' straight lines so blocked (Fetch 244 of 343, UR5 38 of 345, Panda 69 of 350), 13 %, 21 %
and 62 % solved as the first start; of the others 37 %, 78 % and 94 %."""


def sampling_box(problem: Problem, goal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The joint limits, continuous joints (and the base's angles) in [−π, π], the base's
    position within :data:`BASE_PAD` of the box of start and goal; widened to hold both."""
    kin = problem.kinematics
    ends = np.vstack([np.asarray(problem.start, float), goal])
    lower = np.clip(kin.lower, -np.pi, np.pi)
    upper = np.clip(kin.upper, -np.pi, np.pi)
    for name, motion, _ in kin.base.motions:
        if motion == "prismatic" and name in kin.dofs:
            k = kin.dofs.index(name)
            lower[k] = max(kin.lower[k], ends[:, k].min() - BASE_PAD)
            upper[k] = min(kin.upper[k], ends[:, k].max() + BASE_PAD)
    return np.minimum(lower, ends.min(axis=0)), np.maximum(upper, ends.max(axis=0))


def search_for(problem: Problem, goal: np.ndarray, margin: float = 0.0,
               built: PostureChecker | None = None) -> Search:
    """The RRT-Connect search of a problem toward ``goal``: its compiled check at ``margin``
    (pairs closer at the start or goal held only to touching: the checker's ``ends``), the
    sampling box, and ``near`` when the start or goal touches. The checker is built here —
    the costly part with many obstacle pieces: ~0.2 s for the thousand-odd boxes of the
    drive-and-reach — unless ``built`` (at a margin no smaller) is given."""
    ends = np.array([np.asarray(problem.start, float), np.asarray(goal, float)])
    checker = (PostureChecker(problem, margin, ends=ends) if built is None
               else built.at_margin(margin, ends))
    chain = checker.chain.arrays()
    touching = [kernel.posture_touching(q, chain, checker.solids) for q in ends]
    return Search(chain, checker.solids, *sampling_box(problem, goal),
                  step=STEP, resolution=RESOLUTION, near=NEAR if any(touching) else 0.0)


def _searched(search: Search, start: np.ndarray, goal: np.ndarray, time_limit: float,
              seed: int, t0: float, taut: Search | None = None,
              max_rounds: int | None = None) -> SampledPath:
    """One seed's RRT-Connect path start → goal over ``search`` (at most ``max_rounds``
    rounds), shortcut node to node and then partially (:data:`PARTIAL_TRIES`) over ``taut``
    (default ``search``): a search at a margin pulls the path taut only where it keeps that
    margin. ``t0``: when the work began, for :attr:`SampledPath.seconds`."""
    ends = np.array([start, goal])
    planned = rrt_connect(search, start, goal, seed, time_limit, max_rounds)
    path = planned.path
    if path is not None:
        path = shortcut(path, lambda a, b: segment_free(search, ends, a, b),
                        np.random.default_rng(seed))
        pull = search if taut is None else taut
        kernel.seed_random(seed)
        path = partial_shortcuts(path, PARTIAL_TRIES, pull.resolution, TAUT_REFINE, pull.chain,
                                 pull.solids, ends, pull.near)
    return SampledPath(path, planned.rounds, time.perf_counter() - t0)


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
        The path, or None in ``path`` when none was found in time.
    """
    t0 = time.perf_counter()
    start, goal = np.asarray(problem.start, float), np.asarray(goal, float)
    return _searched(search_for(problem, goal, margin), start, goal, time_limit, seed, t0)


def sampled_starts(problem: Problem, goal: np.ndarray, count: int, time_limit: float,
                   seed: int = 0, deadline: float | None = None, margin: float = CLEARANCE,
                   built: PostureChecker | None = None
                   ) -> Iterator[tuple[np.ndarray, SampledPath]]:
    """(path, its search) of up to ``count`` sampled paths start → goal, searched one at a
    time as the caller asks (a multi-start asks for the next only when the start before
    failed), with seeds ``seed``, ``seed + 1`` …; each search gets ``time_limit`` seconds, and
    none runs into the last :data:`SOLVE_RESERVE` seconds before ``deadline`` (a
    ``time.perf_counter()`` value). A search that finds nothing, or only the straight segment,
    yields nothing.

    Each search first looks for a path that keeps ``margin`` [m] from everything not closer
    at the start or goal (the checker's ``ends``), for :data:`CLEARANCE_ROUNDS` rounds,
    then for one that only does not touch: the optimizer's margins start nearly met where
    there is room, and narrow ways (the Fetch's shelves) are still found. Either path is
    pulled taut (:mod:`casplan.sampling.taut`) only where it keeps ``margin``: pulled against
    the shelves, the Fetch's paths through them left the optimizer no room to keep its own.
    One checker serves both searches: ``built`` (at a margin no smaller than ``margin``), else
    one built at the first search."""
    start, goal = np.asarray(problem.start, float), np.asarray(goal, float)
    searches: dict[float, Search] = {}
    checker: list[PostureChecker] = [] if built is None else [built]

    def search(m: float) -> Search:
        if m not in searches:
            if not checker:
                checker.append(PostureChecker(problem, max(margin, 0.0)))
            searches[m] = search_for(problem, goal, m, checker[0])
        return searches[m]

    for k in range(count):
        t0 = time.perf_counter()
        seconds = time_limit if deadline is None else min(
            time_limit, deadline - t0 - SOLVE_RESERVE)
        if seconds <= 0:
            return
        tries: list[tuple[float, int | None]] = [(0.0, None)]  # None: no round limit
        if margin > 0.0:
            tries.insert(0, (margin, CLEARANCE_ROUNDS))
        for m, rounds in tries:
            left = seconds - (time.perf_counter() - t0)
            found = _searched(search(m), start, goal, left, seed + k, t0, search(margin),
                              rounds)
            if found.path is not None:
                break
        if found.path is not None and len(found.path) >= 3:
            yield found.path, found


def blocked(problem: Problem, rows: np.ndarray) -> bool:
    """Whether a trajectory's rows (n_steps, n_dof) are *blocked* in the problem's collision
    model: more than :data:`BLOCKED_SHARE` of them have a penetrating pair, or one of them has
    a penetrating pair of the robot's own links of which one does not move with the DOFs (FCL:
    ~0.5 ms a row, no compiled check to build — ~0.4 s against the kitchen's 1000-odd pieces).

    A straight line through the robot's own still body (the Fetch's arm through its base or
    torso) is one a local optimizer seldom untangles: of the Fetch dev set's straight lines
    below the share, 35 do so and 20 % of them solved as the first start (of the others
    51 %); led by a taut sampled path their median fell 0.72 → 0.51 s. Two moving links
    folding into each other (the UR5's forearm and wrist, 32 of its straight lines, 78 % solved
    first) do not block: led by a path their median rose 0.29 → 0.54 s."""
    moving = set(problem.collision.moving_links())
    penetrating = problem.collision.penetrating_rows(rows)
    still_body = any(c.is_self and not {c.link_a, c.name_b} <= moving
                     for row in penetrating for c in row)
    return float(np.mean([bool(row) for row in penetrating])) > BLOCKED_SHARE or still_body


@dataclass
class PlannedStarts:
    """The sampled starts of one solve (:func:`planned_starts`): ``lead`` — the first seed's
    path, searched at once, to try before the first init (empty unless that init is
    :func:`blocked` and the search found a path) — and the ``rest``, searched one at a time
    as the caller asks."""

    lead: list[tuple[np.ndarray, SampledPath]]
    rest: Iterator[tuple[np.ndarray, SampledPath]]


def planned_starts(problem: Problem, first: np.ndarray, count: int, time_limit: float,
                   seed: int = 0, deadline: float | None = None) -> PlannedStarts:
    """Up to ``count`` sampled paths from the start to the last posture of the first init
    ``first`` (n_steps, n_dof), seeds ``seed`` … (:func:`sampled_starts`, one checker for
    all, built at the first search). When the first init is :func:`blocked`, the first
    seed's search runs now and its path leads: a blocked straight line of the Fetch's fails
    seven times in eight, ~0.7 s each, and a sampled path is found in a fraction of that."""
    first = np.asarray(first, float)
    goal = first[-1]
    if count == 0 or not blocked(problem, first):
        return PlannedStarts([], sampled_starts(problem, goal, count, time_limit, seed,
                                                deadline))
    checker = PostureChecker(problem, CLEARANCE)
    lead = list(sampled_starts(problem, goal, 1, time_limit, seed, deadline, built=checker))
    return PlannedStarts(lead, sampled_starts(problem, goal, count - 1, time_limit, seed + 1,
                                              deadline, built=checker))
