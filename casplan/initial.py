"""Initial trajectories: ``stationary``, ``straight_line``, ``given_traj`` (and ``ik``).

An initial trajectory is a (n_steps, n_dof) array. Every shape problem is a SpecError naming
``init_info``'s field. ``ik`` solves a one-timestep casplan problem for the endpoint first (see
:mod:`casplan.ik`) and then draws a straight line to it.
"""

from __future__ import annotations

import itertools

import numpy as np

from casplan.errors import SpecError
from casplan.spec.models import InitInfo

START_TOLERANCE = 1e-4
"""Largest difference [rad or m] between given_traj's first row and a fixed start."""


def stationary(start: np.ndarray, n_steps: int) -> np.ndarray:
    """Every waypoint at the start values."""
    return np.tile(start, (n_steps, 1))


def straight_line(start: np.ndarray, endpoint: np.ndarray, n_steps: int) -> np.ndarray:
    """A per-DOF linspace from start to endpoint (n_steps rows; the start alone when T = 1)."""
    if n_steps == 1:
        return endpoint[None, :].copy() if endpoint is not None else start[None, :].copy()
    return np.linspace(start, endpoint, n_steps)


def waypoint_path(
    start: np.ndarray, waypoint: np.ndarray, goal: np.ndarray, n_steps: int, at: int | None = None
) -> np.ndarray:
    """Start → waypoint → goal, piecewise linear, with the waypoint at row ``at`` (default middle).

    The multi-start strategy of the original benchmark: the waypoint sits at (n_steps − 1) // 2.
    """
    at = (n_steps - 1) // 2 if at is None else at
    first = np.linspace(start, waypoint, at + 1)
    second = np.linspace(waypoint, goal, n_steps - at)
    return np.vstack([first, second[1:]])


def _vector(values, n_dof: int, path: str) -> np.ndarray:
    arr = np.asarray(values, dtype=float)
    if arr.shape != (n_dof,):
        raise SpecError(path, f"expected {n_dof} values (one per DOF), got {arr.size}")
    return arr


def given_traj(data, n_steps: int, n_dof: int, start: np.ndarray, start_fixed: bool) -> np.ndarray:
    """The user's trajectory, shape-checked; its first row must be the start when it is fixed."""
    rows = list(data)
    if len(rows) != n_steps:
        raise SpecError("init_info.data", f"expected {n_steps} rows (n_steps), got {len(rows)}")
    for i, row in enumerate(rows):
        if len(row) != n_dof:
            raise SpecError(
                f"init_info.data[{i}]", f"expected {n_dof} values (one per DOF), got {len(row)}"
            )
    traj = np.asarray(rows, dtype=float)
    gap = float(np.max(np.abs(traj[0] - start)))
    if start_fixed and gap > START_TOLERANCE:
        raise SpecError(
            "init_info.data[0]",
            f"the first row must equal the start when start_fixed is true (differs by {gap:.4g})",
        )
    return traj


def initial_trajectory(
    init: InitInfo, start: np.ndarray, n_steps: int, start_fixed: bool, ik_endpoint=None
) -> np.ndarray:
    """The (n_steps, n_dof) initial trajectory of a spec.

    Args:
        init: The ``init_info`` section (its type already validated).
        start: (n_dof,) start values.
        n_steps: Number of waypoints.
        start_fixed: Whether the first waypoint is the start.
        ik_endpoint: For ``ik``: a callable returning the endpoint (n_dof,).
    """
    n_dof = start.size
    if init.type == "stationary":
        return stationary(start, n_steps)
    if init.type == "straight_line":
        return straight_line(start, _vector(init.endpoint, n_dof, "init_info.endpoint"), n_steps)
    if init.type == "given_traj":
        return given_traj(init.data, n_steps, n_dof, start, start_fixed)
    if init.type == "ik":
        return straight_line(start, ik_endpoint(), n_steps)
    raise SpecError("init_info.type", f"unknown init type '{init.type}'")


def polyline(nodes: np.ndarray, n_steps: int) -> np.ndarray:
    """``n_steps`` rows along the piecewise-linear path through ``nodes`` (k, n_dof) [rad or
    m], the first and last row at its ends, evenly spaced by Euclidean arc length — except
    that the path's first and last segments (its ways out of the start and into the goal) are
    kept whole: the nodes at their inner ends are rows too.

    Evenly, because the joint-velocity cost Σₜ ‖qₜ₊₁ − qₜ‖² of rows on a path of length L is
    least, L² / (n_steps − 1), when the n_steps − 1 gaps are equal: the optimizer's answer
    spaces its waypoints so, and a start spaced otherwise spends its first steps moving them
    along the path. Elsewhere the rows need not be the nodes: where the path turns between two
    rows their chord cuts the corner, which the swept collision rows see and the optimizer
    mends where the search left room (a sampled path keeps its clearance where it can). At
    the ends there may be none: a goal inside a shelf is nearer its things than any margin,
    and a chord that cut the corner of the way in left the Fetch's finger 0.01 mm inside a
    can, where no penalty moved it out (``examples/11_sampled_start.py``). (Rows at every
    node, the intervals shared in proportion to the segments' lengths, kept every corner. On
    the Fetch dev set, whose sampled paths have 14–26 nodes for 19 intervals, that took 7 %
    more SQP steps, and 20 fewer of its 343 problems solved at the first start.)

    The intervals are shared among the three parts (way out, middle, way in) in proportion to
    their lengths, at least one each (largest remainders); with fewer intervals than parts,
    the whole path is spaced evenly. Repeated nodes count once.
    """
    nodes = np.asarray(nodes, float)
    nodes = nodes[np.concatenate([[True], np.any(np.diff(nodes, axis=0) != 0.0, axis=1)])]
    if len(nodes) < 2:
        return np.tile(nodes[0], (n_steps, 1))
    cuts = sorted({0, 1, len(nodes) - 2, len(nodes) - 1})
    parts = [nodes[a:b + 1] for a, b in itertools.pairwise(cuts)]
    if n_steps - 1 < len(parts):
        return _evenly(nodes, n_steps)
    lengths = np.array([_arc_lengths(part)[-1] for part in parts])
    counts = _shares(lengths, n_steps - 1)
    rows = [nodes[:1]] + [_evenly(part, m + 1)[1:] for part, m in zip(parts, counts, strict=True)]
    return np.vstack(rows)


def _arc_lengths(nodes: np.ndarray) -> np.ndarray:
    """(k,) Euclidean arc length from the first node to each [rad or m]."""
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(nodes, axis=0), axis=1))])


def _evenly(nodes: np.ndarray, n_steps: int) -> np.ndarray:
    """``n_steps`` rows at equal arc length along the path through ``nodes`` (distinct)."""
    s = _arc_lengths(nodes)
    t = np.linspace(0.0, s[-1], n_steps)
    return np.column_stack([np.interp(t, s, nodes[:, j]) for j in range(nodes.shape[1])])


def _shares(lengths: np.ndarray, intervals: int) -> np.ndarray:
    """Intervals per part: one each, the rest in proportion to ``lengths`` (largest
    remainders); ``intervals`` ≥ the number of parts."""
    share = 1 + (intervals - len(lengths)) * lengths / lengths.sum()
    counts = np.floor(share).astype(int)
    for k in np.argsort(counts - share, kind="stable")[: intervals - counts.sum()]:
        counts[k] += 1
    return counts
