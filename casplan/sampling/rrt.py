"""RRT-Connect in joint space over the compiled posture check, and shortcutting of its path.

RRT-Connect (Kuffner & LaValle 2000) grows a tree from the start and one from the goal; each
round one tree *extends* a step of at most ``step`` (max norm) toward a target posture and the
other *connects* toward the new node as far as the straight segment stays free (sampled every
``resolution``). The tree that extends is the one with fewer nodes (balanced:
:func:`casplan.sampling.kernel.extending_tree`): a goal with the gripper in a shelf of the
Fetch's keeps its tree small until it finds the way out, and that is where the search spends
its rounds. On five Fetch shelf problems whose searches had all failed in the benchmark,
three seeds each, 5 of 15 searches found a path within 3 s with the trees in turn (median
5.1 s), 14 of 15 balanced (median 0.7 s).

A target is uniform in the sampling box, or — in a share :data:`LOCAL` of the rounds — a
Gaussian step (σ = ``step``) from a random node of the growing tree, which lets a tree rooted
in a narrow pocket (a tucked arm beside its torso, a gripper inside a shelf) grow out of it.
The rounds run compiled (:func:`casplan.sampling.kernel.rrt_rounds`) in chunks, between which
the time limit is checked.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from casplan.sampling import kernel

LOCAL = 0.5
"""Share of the rounds that grow a tree toward a posture near one of its own nodes."""
CHUNK = 200
"""Rounds per compiled call (the time limit is checked between calls)."""
CAPACITY = 40_000
"""Nodes per tree at most."""

SegmentCheck = Callable[[np.ndarray, np.ndarray], bool]
"""``free(a, b)``: whether the straight segment a → b is free."""


@dataclass(frozen=True)
class Planned:
    """An RRT-Connect outcome: the path (k, n_dof) or None, and the rounds it took."""

    path: np.ndarray | None
    rounds: int


@dataclass(frozen=True)
class Search:
    """What the search needs: the compiled model and its parameters.

    Attributes:
        chain: :meth:`casplan.sampling.chain.Chain.arrays`.
        solids: :attr:`casplan.sampling.checker.PostureChecker.solids`.
        lower, upper: (n_dof,) the sampling box [rad or m].
        step: Longest extension [rad or m, max norm].
        resolution: Segment sampling [rad or m, max norm].
        near: Postures within this of the start or goal count as free [rad or m, max norm].
    """

    chain: tuple
    solids: tuple
    lower: np.ndarray
    upper: np.ndarray
    step: float = 0.4
    resolution: float = 0.05
    near: float = 0.0


def _branch(nodes: np.ndarray, parent: np.ndarray, i: int) -> list[np.ndarray]:
    """The nodes from node i back to the tree's root."""
    out = []
    while i >= 0:
        out.append(nodes[i].copy())
        i = int(parent[i])
    return out


def rrt_connect(search: Search, start: np.ndarray, goal: np.ndarray, seed: int,
                time_limit: float = 2.0, max_rounds: int | None = None) -> Planned:
    """A free path start → goal by RRT-Connect (module docstring), or None when the time
    or the rounds run out.

    Args:
        search: The model and the search's parameters.
        start, goal: (n_dof,) the path's ends.
        seed: Seed of the random targets.
        time_limit: Seconds at most (checked every :data:`CHUNK` rounds).
        max_rounds: Rounds at most (default: no limit). A search that the rounds, not the
            time, end gives the same answer on any machine at any load.
    """
    t0 = time.perf_counter()
    start, goal = np.asarray(start, float), np.asarray(goal, float)
    ends = np.array([start, goal])
    if segment_free(search, ends, start, goal):
        return Planned(ends, 0)
    nodes = np.zeros((2, CAPACITY, len(start)))
    nodes[0, 0], nodes[1, 0] = start, goal
    parent = np.full((2, CAPACITY), -1, dtype=np.int64)
    sizes = np.ones(2, dtype=np.int64)
    kernel.seed_random(seed)
    rounds, most = 0, 2**62 if max_rounds is None else max_rounds
    while (time.perf_counter() - t0 < time_limit and sizes.max() < CAPACITY
           and rounds < most):
        done, a, b = kernel.rrt_rounds(nodes, parent, sizes, search.lower, search.upper,
                                       search.step, search.resolution, LOCAL, rounds,
                                       min(CHUNK, most - rounds), search.chain, search.solids,
                                       search.near)
        rounds += done
        if a >= 0:
            path = _branch(nodes[0], parent[0], a)[::-1] + _branch(nodes[1], parent[1], b)
            return Planned(np.array(path), rounds)
    return Planned(None, rounds)


def segment_free(search: Search, ends: np.ndarray, a: np.ndarray, b: np.ndarray) -> bool:
    """Whether the segment a → b is free (postures within ``near`` of a row of ``ends``
    count as free)."""
    # copies: a read-only array (a frozen problem's start) would compile another variant
    free, steps = kernel.segment_prefix(np.array(a, float), np.array(b, float),
                                        search.resolution, search.chain, search.solids,
                                        np.array(ends, float), search.near)
    return bool(free == steps)


def shortcut(path: np.ndarray, free: SegmentCheck, rng: np.random.Generator,
             tries: int = 100) -> np.ndarray:
    """A shorter path: random pairs of nodes joined straight where the segment is free, then
    each node joined to the farthest later node it sees (greedy)."""
    nodes = [np.asarray(q, float) for q in path]
    for _ in range(tries):
        if len(nodes) < 3:
            break
        i, j = sorted(int(k) for k in rng.choice(len(nodes), 2, replace=False))
        if j - i > 1 and free(nodes[i], nodes[j]):
            nodes = nodes[:i + 1] + nodes[j:]
    out, i = [nodes[0]], 0
    while i < len(nodes) - 1:
        j = len(nodes) - 1
        while j > i + 1 and not free(nodes[i], nodes[j]):
            j -= 1
        out.append(nodes[j])
        i = j
    return np.array(out)
