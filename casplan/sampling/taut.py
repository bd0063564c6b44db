"""Partial shortcutting of a sampled path, compiled (numba): the path pulled taut.

An RRT's path, even with its nodes joined where they see each other
(:func:`casplan.sampling.rrt.shortcut`), keeps the detours its nodes make inside a segment's
reach. Partial shortcutting (Geraerts & Overmars, *Creating high-quality paths for motion
planning*, IJRR 2007) draws two postures uniformly along the path's arc length s (Euclidean
[rad or m]), on different segments, and joins them straight where that segment is free,
replacing the path between them. Repeated, it pulls the path taut around the obstacles at the
search's margin — and every solve that starts from the path has less to shorten.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from casplan.sampling.kernel import _scratch, sample_touches, segment_steps


@njit(cache=True)
def _arc(nodes: np.ndarray, size: int, out: np.ndarray) -> None:
    """out[k] = arc length from node 0 to node k of the first ``size`` nodes."""
    out[0] = 0.0
    for k in range(1, size):
        step = 0.0
        for j in range(nodes.shape[1]):
            step += (nodes[k, j] - nodes[k - 1, j]) ** 2
        out[k] = out[k - 1] + np.sqrt(step)


@njit(cache=True)
def _point(nodes: np.ndarray, arc: np.ndarray, size: int, s: float, out: np.ndarray) -> int:
    """The segment k (nodes k → k + 1) holding arc length s, its posture into ``out``."""
    k = 0
    while k < size - 2 and arc[k + 1] <= s:
        k += 1
    length = arc[k + 1] - arc[k]
    t = 0.0 if length <= 0.0 else min(max((s - arc[k]) / length, 0.0), 1.0)
    for j in range(nodes.shape[1]):
        out[j] = nodes[k, j] + t * (nodes[k + 1, j] - nodes[k, j])
    return k


@njit(cache=True)
def _free(a: np.ndarray, b: np.ndarray, resolution: float, refine: int, chain: tuple,
          solids: tuple, ends: np.ndarray, near: float, scratch: tuple) -> bool:
    """Whether the samples a + (k / m)(b − a), k = 1 … m, m = ``refine`` · ⌈|b − a|∞ /
    resolution⌉, are free — every sample of :func:`casplan.sampling.kernel.segment_prefix` at
    ``resolution`` among them. Coarse to fine: the multiples of the largest power of two
    2ʲ ≤ m first, then the odd multiples of 2ʲ⁻¹, … 1 — most shortcuts tried are not free,
    and a coarse sample finds the obstacle first."""
    steps = refine * segment_steps(a, b, resolution)
    q = np.empty(a.shape[0])
    W, c, moving = scratch
    stride = 1
    while 2 * stride <= steps:
        stride *= 2
    for k in range(stride, steps + 1, stride):
        if sample_touches(a, b, k / steps, q, chain, solids, ends, near, W, c, moving):
            return False
    while stride > 1:
        stride //= 2
        for k in range(stride, steps + 1, 2 * stride):
            if sample_touches(a, b, k / steps, q, chain, solids, ends, near, W, c, moving):
                return False
    return True


@njit(cache=True)
def partial_shortcuts(path: np.ndarray, tries: int, resolution: float, refine: int,
                      chain: tuple, solids: tuple, ends: np.ndarray, near: float) -> np.ndarray:
    """``tries`` partial shortcuts of ``path`` (k, n) (module docstring), each new segment
    checked at ``refine`` times the samples of a search's check at ``resolution`` (:func:`_free`:
    a taut path runs along the obstacles, where a search's samples pass between the touching
    ones); the draws from numba's generator (:func:`casplan.sampling.kernel.seed_random`).
    Returns the new nodes, the ends kept."""
    size, n = path.shape
    nodes = np.empty((size + tries + 2, n))
    nodes[:size] = path
    spare = np.empty_like(nodes)
    arc = np.empty(nodes.shape[0])
    a, b = np.empty(n), np.empty(n)
    scratch = _scratch(solids)
    for _ in range(tries):
        if size < 3:
            break
        _arc(nodes, size, arc)
        s_a, s_b = np.random.random() * arc[size - 1], np.random.random() * arc[size - 1]
        if s_b < s_a:
            s_a, s_b = s_b, s_a
        i, j = _point(nodes, arc, size, s_a, a), _point(nodes, arc, size, s_b, b)
        if j <= i:
            continue
        if not _free(a, b, resolution, refine, chain, solids, ends, near, scratch):
            continue
        m = i + 1  # nodes 0 … i, a, b, nodes j + 1 …
        spare[:m] = nodes[:m]
        spare[m, :] = a
        spare[m + 1, :] = b
        spare[m + 2:m + 1 + size - j] = nodes[j + 1:size]
        nodes, spare, size = spare, nodes, m + 1 + size - j
    return nodes[:size].copy()
