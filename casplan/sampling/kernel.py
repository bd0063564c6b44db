"""The compiled loops of the sampling seeds (numba): kinematics, pair tests, segments, RRT-Connect.

Everything stops as soon as its answer is known: a pair is clear at the first test that
separates it (bounding sphere against the DOP, then an axis of the 26 in either shape's frame),
a posture collides at its first touching pair, a segment's check stops at its first colliding
posture. The tests and their bounds are :mod:`casplan.sampling.checker`'s; the kinematics is
:mod:`casplan.sampling.chain`'s; the search is :mod:`casplan.sampling.rrt`'s.

``chain`` is :meth:`Chain.arrays` and ``solids`` the checker's arrays: (solid link, solid frame,
pair a, pair b, centre, radius, inflate, offsets, points, start, count, directions, margins,
block end, block side a, block side b, block margin): the pairs in consecutive blocks, each
block's margin the largest of its pairs'.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from casplan.sampling.descent import descent_gap


@njit(cache=True)
def _mul(A: np.ndarray, B: np.ndarray, out: np.ndarray) -> None:
    """out = A @ B for 4 × 4 rigid transforms (bottom row 0 0 0 1)."""
    for r in range(3):
        for c in range(4):
            out[r, c] = A[r, 0] * B[0, c] + A[r, 1] * B[1, c] + A[r, 2] * B[2, c]
        out[r, 3] += A[r, 3]
    out[3, 0] = out[3, 1] = out[3, 2] = 0.0
    out[3, 3] = 1.0


@njit(cache=True)
def _motion(kind: int, axis: np.ndarray, value: float, out: np.ndarray) -> None:
    """M(value) of a joint: Rodrigues rotation about ``axis`` or translation along it."""
    for r in range(4):
        for c in range(4):
            out[r, c] = 1.0 if r == c else 0.0
    if kind == 2:
        for r in range(3):
            out[r, 3] = axis[r] * value
        return
    c, s = np.cos(value), np.sin(value)
    x, y, z = axis[0], axis[1], axis[2]
    v = 1.0 - c
    out[0, 0], out[0, 1], out[0, 2] = c + x * x * v, x * y * v - z * s, x * z * v + y * s
    out[1, 0], out[1, 1], out[1, 2] = y * x * v + z * s, c + y * y * v, y * z * v - x * s
    out[2, 0], out[2, 1], out[2, 2] = z * x * v - y * s, z * y * v + x * s, c + z * z * v


@njit(cache=True)
def link_poses(q: np.ndarray, chain: tuple) -> np.ndarray:
    """(L, 4, 4) world poses of the chain's links at DOF values q."""
    parent, origin, axis, kind, dof, mult, offset, root, frames = chain
    J = parent.shape[0]
    F = np.empty((J + 1, 4, 4))
    F[0] = root
    local, motion, joint = np.empty((4, 4)), np.empty((4, 4)), np.empty((4, 4))
    for j in range(J):
        if kind[j] == 0:
            _mul(F[parent[j]], origin[j], F[j + 1])
            continue
        value = offset[j] + (mult[j] * q[dof[j]] if dof[j] >= 0 else 0.0)
        _motion(kind[j], axis[j], value, motion)
        _mul(origin[j], motion, local)
        _mul(F[parent[j]], local, joint)
        F[j + 1] = joint
    out = np.empty((frames.shape[0], 4, 4))
    for k in range(frames.shape[0]):
        out[k] = F[frames[k]]
    return out


@njit(cache=True)
def _best_gap(R: np.ndarray, t: np.ndarray, points: np.ndarray, first: int, count: int,
              offsets: np.ndarray, directions: np.ndarray, need: float) -> float:
    """Largest gap ``min_x u·(R x + t) − h_u`` over the 26 axes u (``need``: stop when
    reached). R (3, 3), t (3,): the points' frame in the axes' frame."""
    best = -np.inf
    for f in range(directions.shape[0]):
        u0, u1, u2 = directions[f, 0], directions[f, 1], directions[f, 2]
        # u · (R x + t) = (Rᵀ u) · x + u · t
        v0 = R[0, 0] * u0 + R[1, 0] * u1 + R[2, 0] * u2
        v1 = R[0, 1] * u0 + R[1, 1] * u1 + R[2, 1] * u2
        v2 = R[0, 2] * u0 + R[1, 2] * u1 + R[2, 2] * u2
        shift = u0 * t[0] + u1 * t[1] + u2 * t[2] - offsets[f]
        lowest = np.inf
        for p in range(first, first + count):
            value = v0 * points[p, 0] + v1 * points[p, 1] + v2 * points[p, 2]
            if value < lowest:
                lowest = value
                if lowest + shift < best:
                    break
        gap = lowest + shift
        if gap > best:
            best = gap
            if best >= need:
                return best
    return best


@njit(cache=True)
def _pair_clear(W: np.ndarray, A: int, B: int, centre: np.ndarray, radius: np.ndarray,
                inflate: np.ndarray, offsets: np.ndarray, points: np.ndarray, start: np.ndarray,
                count: np.ndarray, directions: np.ndarray, margin: float) -> bool:
    """Whether solids A and B at frame poses W (solids, 4, 4) are at least ``margin`` apart by
    one of the checker's tests."""
    R = np.empty((3, 3))  # A's frame in B's: R = R_Bᵀ R_A, t = R_Bᵀ (t_A − t_B)
    t = np.empty(3)
    for r in range(3):
        for q in range(3):
            R[r, q] = W[B, 0, r] * W[A, 0, q] + W[B, 1, r] * W[A, 1, q] + W[B, 2, r] * W[A, 2, q]
        t[r] = (W[B, 0, r] * (W[A, 0, 3] - W[B, 0, 3]) + W[B, 1, r] * (W[A, 1, 3] - W[B, 1, 3])
                + W[B, 2, r] * (W[A, 2, 3] - W[B, 2, 3]))
    c0 = R[0, 0] * centre[A, 0] + R[0, 1] * centre[A, 1] + R[0, 2] * centre[A, 2] + t[0]
    c1 = R[1, 0] * centre[A, 0] + R[1, 1] * centre[A, 1] + R[1, 2] * centre[A, 2] + t[1]
    c2 = R[2, 0] * centre[A, 0] + R[2, 1] * centre[A, 1] + R[2, 2] * centre[A, 2] + t[2]
    for f in range(directions.shape[0]):
        if (directions[f, 0] * c0 + directions[f, 1] * c1 + directions[f, 2] * c2
                - offsets[B, f] - radius[A] >= margin):
            return True
    need = margin + inflate[A]
    if _best_gap(R, t, points, start[A], count[A], offsets[B], directions, need) >= need:
        return True
    Ri = R.T.copy()  # B's frame in A's
    ti = np.empty(3)
    for r in range(3):
        ti[r] = -(Ri[r, 0] * t[0] + Ri[r, 1] * t[1] + Ri[r, 2] * t[2])
    need = margin + inflate[B]
    if _best_gap(Ri, ti, points, start[B], count[B], offsets[A], directions, need) >= need:
        return True
    need = margin + inflate[A] + inflate[B]
    return descent_gap(R, t, points, start[A], count[A], start[B], count[B],
                        (c0 - centre[B, 0], c1 - centre[B, 1], c2 - centre[B, 2]),
                        need) >= need


@njit(cache=True)
def _scratch(solids: tuple) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(W (solids, 4, 4), c (solids, 3), moving solids): world frames and bounding-sphere
    centres with the fixed solids' filled in once, and the indices of those to place per
    posture (:func:`_place`)."""
    link, local, centre = solids[0], solids[1], solids[4]
    m = link.shape[0]
    W, c = np.empty((m, 4, 4)), np.empty((m, 3))
    for s in range(m):
        if link[s] < 0:
            W[s] = local[s]
            _centre(W, centre, s, c)
    return W, c, np.flatnonzero(link >= 0)


@njit(cache=True)
def _centre(W: np.ndarray, centre: np.ndarray, s: int, c: np.ndarray) -> None:
    """c[s] = W[s] · centre[s] (solid s's bounding-sphere centre in the world)."""
    for r in range(3):
        c[s, r] = (W[s, r, 0] * centre[s, 0] + W[s, r, 1] * centre[s, 1]
                   + W[s, r, 2] * centre[s, 2] + W[s, r, 3])


@njit(cache=True)
def _place(T: np.ndarray, solids: tuple, W: np.ndarray, c: np.ndarray, moving: np.ndarray
           ) -> None:
    """W[s] = T[link[s]] @ local[s] and its centre c[s] for the moving solids s at link poses
    T (links, 4, 4)."""
    link, local, centre = solids[0], solids[1], solids[4]
    for s in moving:
        _mul(T[link[s]], local[s], W[s])
        _centre(W, centre, s, c)


@njit(cache=True)
def _touching(W: np.ndarray, c: np.ndarray, solids: tuple) -> bool:
    """Whether some checked pair is closer than its margin at solid frames W (centres c). The
    pairs come in blocks (:mod:`casplan.sampling.blocks`); a block is skipped whole when the
    spheres of its two sides are apart by the margin, and within a block the pairs whose
    bounding spheres are apart skip the finer tests."""
    _, _, pair_a, pair_b, centre, radius, inflate, offsets, points, start, count, \
        directions, margins, block_end, side_a, side_b, block_margin = solids
    first = 0
    for b in range(block_end.shape[0]):
        end = block_end[b]
        A, B = side_a[b], side_b[b]
        if B >= 0:
            reach = radius[A] + radius[B] + block_margin[b]
            d2 = (c[A, 0] - c[B, 0]) ** 2 + (c[A, 1] - c[B, 1]) ** 2 + (c[A, 2] - c[B, 2]) ** 2
            if reach < 0.0 or d2 >= reach * reach:
                first = end
                continue
        for k in range(first, end):
            A, B = pair_a[k], pair_b[k]
            reach = radius[A] + radius[B] + margins[k]
            d2 = (c[A, 0] - c[B, 0]) ** 2 + (c[A, 1] - c[B, 1]) ** 2 + (c[A, 2] - c[B, 2]) ** 2
            if reach < 0.0 or d2 >= reach * reach:
                continue
            if not _pair_clear(W, A, B, centre, radius, inflate, offsets, points, start,
                               count, directions, margins[k]):
                return True
        first = end
    return False


@njit(cache=True)
def first_collision(T: np.ndarray, solids: tuple, stop: bool) -> np.ndarray:
    """(n,) True where the postures with link poses T (n, L, 4, 4) touch; with ``stop`` the
    postures after the first that does are left False."""
    n = T.shape[0]
    hit = np.zeros(n, dtype=np.bool_)
    W, c, moving = _scratch(solids)
    for i in range(n):
        _place(T[i], solids, W, c, moving)
        hit[i] = _touching(W, c, solids)
        if hit[i] and stop:
            return hit
    return hit


@njit(cache=True)
def pairs_touching(q: np.ndarray, chain: tuple, solids: tuple) -> np.ndarray:
    """(pairs,) whether each checked pair is closer than its margin at posture q by the finer
    tests alone (the blocks and the bounding spheres skipped: a pair the spheres would clear
    may come out touching, never the other way)."""
    _, _, pair_a, pair_b, centre, radius, inflate, offsets, points, start, count, \
        directions, margins = solids[:13]
    W, c, moving = _scratch(solids)
    _place(link_poses(q, chain), solids, W, c, moving)
    out = np.zeros(pair_a.shape[0], dtype=np.bool_)
    for k in range(pair_a.shape[0]):
        out[k] = not _pair_clear(W, pair_a[k], pair_b[k], centre, radius, inflate, offsets,
                                 points, start, count, directions, margins[k])
    return out


@njit(cache=True)
def posture_touching(q: np.ndarray, chain: tuple, solids: tuple) -> bool:
    """Whether posture q touches (compiled kinematics)."""
    W, c, moving = _scratch(solids)
    return _posture_touching(q, chain, solids, W, c, moving)


@njit(cache=True)
def _posture_touching(q: np.ndarray, chain: tuple, solids: tuple, W: np.ndarray,
                      c: np.ndarray, moving: np.ndarray) -> bool:
    """:func:`posture_touching` in the frames of a :func:`_scratch`."""
    _place(link_poses(q, chain), solids, W, c, moving)
    return _touching(W, c, solids)


@njit(cache=True)
def _near(q: np.ndarray, ends: np.ndarray, near: float) -> bool:
    for e in range(ends.shape[0]):
        far = 0.0
        for j in range(q.shape[0]):
            far = max(far, abs(q[j] - ends[e, j]))
        if far <= near:
            return True
    return False


@njit(cache=True)
def segment_prefix(a: np.ndarray, b: np.ndarray, resolution: float, chain: tuple,
                   solids: tuple, ends: np.ndarray, near: float) -> tuple[int, int]:
    """(free, steps): the samples a + (k / steps)(b − a), k = 1 … steps (steps = ⌈|b − a|∞ /
    resolution⌉), free in order before the first that touches (postures within ``near`` of a
    row of ``ends`` count as free)."""
    W, c, moving = _scratch(solids)
    return _segment_prefix(a, b, resolution, chain, solids, ends, near, W, c, moving)


@njit(cache=True)
def _segment_prefix(a: np.ndarray, b: np.ndarray, resolution: float, chain: tuple,
                    solids: tuple, ends: np.ndarray, near: float, W: np.ndarray,
                    c: np.ndarray, moving: np.ndarray) -> tuple[int, int]:
    """:func:`segment_prefix` in the frames of a :func:`_scratch`."""
    steps = segment_steps(a, b, resolution)
    q = np.empty(a.shape[0])
    for k in range(1, steps + 1):
        if sample_touches(a, b, k / steps, q, chain, solids, ends, near, W, c, moving):
            return k - 1, steps
    return steps, steps


@njit(cache=True)
def segment_steps(a: np.ndarray, b: np.ndarray, resolution: float) -> int:
    """⌈|b − a|∞ / resolution⌉, at least 1: the samples of a segment's check."""
    gap = 0.0
    for j in range(a.shape[0]):
        gap = max(gap, abs(b[j] - a[j]))
    return max(int(np.ceil(gap / resolution)), 1)


@njit(cache=True)
def sample_touches(a: np.ndarray, b: np.ndarray, t: float, q: np.ndarray, chain: tuple,
                   solids: tuple, ends: np.ndarray, near: float, W: np.ndarray, c: np.ndarray,
                   moving: np.ndarray) -> bool:
    """Whether the posture a + t (b − a) (written to ``q``) touches; within ``near`` of a row
    of ``ends`` (max norm) it counts as free. In the frames of a :func:`_scratch`."""
    for j in range(a.shape[0]):
        q[j] = a[j] + (b[j] - a[j]) * t
    return not _near(q, ends, near) and _posture_touching(q, chain, solids, W, c, moving)


@njit(cache=True)
def seed_random(seed: int) -> None:
    """Seed numba's random generator (the search's samples repeat for a seed)."""
    np.random.seed(seed)


NEAREST_PREFIX = 4
"""DOFs of a node whose gap :func:`_nearest` takes whole before it decides on the rest."""


@njit(cache=True)
def _nearest(nodes: np.ndarray, size: int, q: np.ndarray) -> int:
    """The first of nodes 0 … size − 1 nearest to q in the max norm ``max_j |n_j − q_j|``.

    The gap over the first :data:`NEAREST_PREFIX` DOFs is taken without a branch (a lower
    bound of the whole gap; the loop vectorizes), and only a node it does not already rule
    out has the rest measured: 3–4× faster on trees of a few thousand nodes than deciding
    DOF by DOF, where the search's rounds spent half their time, for the same node."""
    best, best_gap = 0, np.inf
    n = q.shape[0]
    head = min(n, NEAREST_PREFIX)
    for i in range(size):
        gap = 0.0
        for j in range(head):
            gap = max(gap, abs(nodes[i, j] - q[j]))
        if gap >= best_gap:
            continue
        for j in range(head, n):
            gap = max(gap, abs(nodes[i, j] - q[j]))
        if gap < best_gap:
            best, best_gap = i, gap
    return best


@njit(cache=True)
def _grow(nodes: np.ndarray, parent: np.ndarray, sizes: np.ndarray, t: int, target: np.ndarray,
          step: float, whole: bool, resolution: float, chain: tuple, solids: tuple,
          ends: np.ndarray, near: float, scratch: tuple) -> tuple[int, bool]:
    """Grow tree t toward ``target`` — one step, or (``whole``) all the way — as far as the
    segment is free; (last node added or −1, target reached)."""
    i = _nearest(nodes[t], sizes[t], target)
    a = nodes[t, i].copy()
    gap = 0.0
    for j in range(a.shape[0]):
        gap = max(gap, abs(target[j] - a[j]))
    b = target.copy() if (whole or gap <= step) else a + (target - a) * (step / gap)
    W, c, moving = scratch
    free, steps = _segment_prefix(a, b, resolution, chain, solids, ends, near, W, c, moving)
    if free == 0:
        return -1, False
    end = a + (b - a) * (free / steps)
    reach = 0.0
    for j in range(a.shape[0]):
        reach = max(reach, abs(end[j] - a[j]))
    pieces = max(int(np.ceil(reach / step)), 1)
    last = i
    for k in range(1, pieces + 1):
        if sizes[t] == nodes.shape[1]:
            return -1, False
        nodes[t, sizes[t]] = a + (end - a) * (k / pieces)
        parent[t, sizes[t]] = last
        last = sizes[t]
        sizes[t] += 1
    return last, free == steps


@njit(cache=True)
def extending_tree(sizes: np.ndarray, round_number: int) -> int:
    """The tree a round extends toward its random target: the one with fewer nodes, the two
    in turn when their sizes are equal: the balanced bidirectional search of LaValle's
    *Planning Algorithms* (§5.5.4, "new exploration is always performed for the smaller
    tree"). A tree rooted in a narrow pocket (the Fetch's gripper in a shelf) grows slowly;
    with the trees in turn it got half the rounds while the other filled the free space."""
    if sizes[0] == sizes[1]:
        return round_number % 2
    return 0 if sizes[0] < sizes[1] else 1


@njit(cache=True)
def rrt_rounds(nodes: np.ndarray, parent: np.ndarray, sizes: np.ndarray, lower: np.ndarray,
               upper: np.ndarray, step: float, resolution: float, local: float, first: int,
               rounds: int, chain: tuple, solids: tuple, near: float) -> tuple[int, int, int]:
    """``rounds`` rounds of RRT-Connect on the trees in ``nodes`` (2, capacity, n), rooted at
    the start (tree 0) and goal (tree 1); round numbers start at ``first``. Returns (rounds
    done, node of tree 0, node of tree 1) where the trees met, or (rounds, −1, −1)."""
    n = lower.shape[0]
    ends = np.empty((2, n))
    ends[0], ends[1] = nodes[0, 0], nodes[1, 0]
    target = np.empty(n)
    scratch = _scratch(solids)
    for r in range(rounds):
        t = extending_tree(sizes, first + r)
        if np.random.random() < local:
            around = nodes[t, np.random.randint(sizes[t])]
            for j in range(n):
                target[j] = min(max(around[j] + np.random.normal() * step, lower[j]), upper[j])
        else:
            for j in range(n):
                target[j] = lower[j] + np.random.random() * (upper[j] - lower[j])
        new, _ = _grow(nodes, parent, sizes, t, target, step, False, resolution, chain,
                       solids, ends, near, scratch)
        if new < 0:
            continue
        met, reached = _grow(nodes, parent, sizes, 1 - t, nodes[t, new].copy(), step, True,
                             resolution, chain, solids, ends, near, scratch)
        if reached:
            return r + 1, (new if t == 0 else met), (met if t == 0 else new)
        if sizes[0] == nodes.shape[1] or sizes[1] == nodes.shape[1]:
            return r + 1, -1, -1
    return rounds, -1, -1

