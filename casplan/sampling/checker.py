"""Fast approximate posture checks against obstacles and the robot's own links.

:class:`PostureChecker` gathers every checked pair of a problem — a moving link shape against an
obstacle piece, or against another link shape the ACM does not allow it to touch — as solids in
their own frames, and tests a posture's pairs in compiled loops (:mod:`casplan.sampling.kernel`),
each pair by the first of these tests that clears it:

1. **Spheres.** The two bounding spheres in the world are at least ``margin`` apart.
2. **Sphere against DOP.** A's bounding sphere against B's 26-DOP (:mod:`casplan.sampling.bodies`):
   ``max_f (u_f · c − h_f) − r ≥ margin``.
3. **Separating axes.** Each shape is its core points (hull vertices, box corners, a cylinder's
   prism, a sphere's or capsule's core) grown by its radius. Along a unit axis u, the gap
   ``min_A u · x − max_B u · x`` bounds the distance from below; the axes tried are the 26
   directions in each shape's frame (the other shape's points projected, its own extent its
   support values h_f). The pair is clear when a tried axis's gap is at least ``margin``.
4. **Descent.** Where no fixed axis separates them, the axes of a few steps of
   Gilbert–Johnson–Keerthi's distance iteration on the two cores: the last axis's gap is, when
   the steps converge, the cores' distance to 0.1 mm. (A hull of the UR5's arm and a box of the
   scene, 31 mm apart at its home posture, seemed touching to the 26 axes, which closed every
   path out of it.)

A pair found clear is clear (every test is a lower bound of the distance); a pair found touching
may be a fraction of a millimetre apart, so the check errs toward "not free" — except for link
pairs, which may seem to overlap by :data:`SELF_TOLERANCE`. About 10–20
µs a posture (Fetch, UR5, Panda in the MotionBenchMaker scenes), against ~0.5 ms for FCL's
distances from Python. It seeds a planner; nothing it says is a safety claim.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from casplan.sampling import kernel, taut
from casplan.sampling.blocks import Layout, Spheres, enclosing, lay_link_pairs, lay_obstacle_pairs
from casplan.sampling.bodies import DIRECTIONS, dop_offsets
from casplan.sampling.chain import Chain, driven_joints, unroll

if TYPE_CHECKING:
    from casplan.collision.shapes import Shape
    from casplan.problem import Problem

BATCH = 512
"""Postures per pass (bounds the arrays of frame poses)."""
SELF_TOLERANCE = 0.01
"""How far the link pairs may seem to overlap [m]: the tried axes leave the gap of two link
hulls a few millimetres short where they nearly touch (the Fetch's tucked arm, 5 mm from its
torso, seemed 3 mm inside it), which closed the way out of such postures."""


def block_margins(margins: np.ndarray, block_end: np.ndarray) -> np.ndarray:
    """(blocks,) the largest margin of each block's pairs (block k: pairs ``block_end[k − 1]``
    to ``block_end[k] − 1``) [m]."""
    ends = np.asarray(block_end, np.int64)
    firsts = np.concatenate([[0], ends[:-1]]).astype(np.int64)
    return (np.maximum.reduceat(np.asarray(margins, float), firsts) if len(margins)
            else np.zeros(len(ends)))


@dataclass(frozen=True)
class Solids:
    """Convex solids as core points grown by a radius, each in a frame of its own.

    Attributes:
        link: (n,) moving-link index carrying the frame, or −1 for a frame fixed in the world.
        T: (n, 4, 4) the frame's pose: in its link's frame, or in the world when fixed.
        points: (P, 3) the core points of every solid, solid by solid, in its frame [m].
        start, count: (n,) each solid's first point and number of points.
        inflate: (n,) radius around the core [m].
        offsets: (n, 26) support values h_f along the 26 directions, in the frame [m].
        centre: (n, 3) bounding-sphere centre in the frame; ``radius`` (n,) [m].
    """

    link: np.ndarray
    T: np.ndarray
    points: np.ndarray
    start: np.ndarray
    count: np.ndarray
    inflate: np.ndarray
    offsets: np.ndarray
    centre: np.ndarray
    radius: np.ndarray

    def kernel_arrays(self, pair_a: np.ndarray, pair_b: np.ndarray, margins: np.ndarray,
                      blocks: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
                      ) -> tuple[np.ndarray, ...]:
        """The solids and the checked pairs (a, b, margin [m]) in the order the compiled loops
        take them (:mod:`casplan.sampling.kernel`), in ``blocks`` (end, side a, side b:
        :meth:`casplan.sampling.blocks.Layout.arrays`; default one block of every pair, never
        skipped)."""
        if blocks is None:
            blocks = (np.array([len(pair_a)]), np.full(1, -1), np.full(1, -1))
        return tuple(np.ascontiguousarray(a) for a in (
            self.link, self.T, pair_a, pair_b, self.centre, self.radius, self.inflate,
            self.offsets, self.points, self.start, self.count, DIRECTIONS, margins,
            *(np.asarray(b, np.int64) for b in blocks), block_margins(margins, blocks[0])))

    def with_spheres(self, spheres: Spheres) -> Solids:
        """These solids and the bounding spheres after them (no core points; the loops test
        them only as blocks' sides, :mod:`casplan.sampling.blocks`)."""
        n = len(spheres.link)
        return Solids(
            np.concatenate([self.link, np.array(spheres.link, np.int64)]),
            np.concatenate([self.T, np.tile(np.eye(4), (n, 1, 1))]), self.points,
            np.concatenate([self.start, np.full(n, len(self.points), np.int64)]),
            np.concatenate([self.count, np.zeros(n, np.int64)]),
            np.concatenate([self.inflate, np.zeros(n)]),
            np.concatenate([self.offsets, np.full((n, 26), np.inf)]),
            np.concatenate([self.centre, np.array(spheres.centre, float).reshape(-1, 3)]),
            np.concatenate([self.radius, np.array(spheres.radius, float)]))

    def carried_centres(self, index: np.ndarray) -> np.ndarray:
        """(k, 3) bounding-sphere centres of solids ``index`` in their carrier's frame: their
        link's for a moving solid, the world's for a fixed one [m]."""
        T = self.T[np.asarray(index, np.int64)]
        return np.einsum("nij,nj->ni", T[:, :3, :3], self.centre[index]) + T[:, :3, 3]


def pack_solids(items: list[tuple[int, np.ndarray, Shape]]) -> Solids:
    """Solids from (link index or −1, frame pose (4, 4), shape in that frame) triples."""
    count = np.array([len(s.vertices) for _, _, s in items], dtype=np.int64)
    start = np.concatenate([[0], np.cumsum(count)[:-1]]).astype(np.int64)
    points = np.vstack([s.vertices for _, _, s in items]) if items else np.zeros((0, 3))
    boxes = [s.local_box() for _, _, s in items]
    return Solids(
        np.array([k for k, _, _ in items], dtype=np.int64).reshape(-1),
        np.array([T for _, T, _ in items], dtype=float).reshape(-1, 4, 4),
        np.asarray(points, float), start, count,
        np.array([s.inflate for _, _, s in items], dtype=float),
        np.array([dop_offsets(s) for _, _, s in items]).reshape(-1, 26),
        np.array([c for c, _ in boxes], dtype=float).reshape(-1, 3),
        np.array([float(np.linalg.norm(h)) for _, h in boxes], dtype=float))


def varying_pairs(pairs: list[tuple[int, int]], solids: Solids, chain: Chain,
                  start: np.ndarray, margin: float) -> list[tuple[int, int]]:
    """The link pairs to check at every posture: those whose relative pose the DOFs change,
    and those whose pose they do not change that touch at ``start`` (and so everywhere; the
    others are clear everywhere). A base among the DOFs moves every link, but two links
    the base alone moves (the PR2's head and left arm when it plans its right arm and base)
    never move relative to each other."""
    driven = driven_joints(chain)
    frame = {int(k): int(f) for k, f in enumerate(chain.frames)}

    def fixed_together(a: int, b: int) -> bool:
        la, lb = int(solids.link[a]), int(solids.link[b])
        return la >= 0 and lb >= 0 and driven[frame[la]] == driven[frame[lb]]

    still = [p for p in pairs if fixed_together(*p)]
    if not still:
        return pairs
    arr = np.array(still, dtype=np.int64)
    probe = solids.kernel_arrays(arr[:, 0], arr[:, 1], np.full(len(still), margin))
    touching = kernel.pairs_touching(np.array(start, float), chain.arrays(), probe)  # a copy:
    # a frozen problem's read-only start would compile another variant (seconds, cold)
    kept = {p for p, hit in zip(still, touching, strict=True) if hit}
    return [p for p in pairs if p in kept or not fixed_together(*p)]


def link_spheres(solids: Solids, pairs: list[tuple[int, int]], owner: dict[int, str],
                 spheres: Spheres) -> dict[str, int]:
    """``link → sphere index`` for :func:`~casplan.sampling.blocks.lay_link_pairs`: a sphere per
    link holding the bounding spheres of its solids in ``pairs``, carried like them."""
    members: dict[str, set[int]] = {}
    for pair in pairs:
        for s in pair:
            members.setdefault(owner[s], set()).add(s)
    index = {}
    for link, solid_set in members.items():
        chosen = np.array(sorted(solid_set), np.int64)
        centre, radius = enclosing(solids.carried_centres(chosen), solids.radius[chosen])
        index[link] = spheres.add(int(solids.link[chosen[0]]), centre, radius)
    return index


class PostureChecker:
    """Approximate collision checks of a problem's postures (module docstring).

    Args:
        problem: The compiled problem (robot, scene, ACM, DOFs, fixed parameters).
        margin: Clearance every pair must have [m] (link pairs: less
            :data:`SELF_TOLERANCE`).
        self_collision: Check the link pairs too (else obstacles only).
        ends: Postures (k, n_dof) — a path's start and goal — at which a pair may be closer
            than ``margin``: such a pair is held only to touching (``margin`` 0, link pairs
            −:data:`SELF_TOLERANCE`) everywhere, so that a path can leave its ends.
    """

    def __init__(self, problem: Problem, margin: float = 0.0, self_collision: bool = True,
                 ends: np.ndarray | None = None) -> None:
        context = problem.collision
        world = context.world
        world.sync_obstacles()
        self.margin, self._poser, self._params = margin, context.poser, context.params
        moving = {link: k for k, link in enumerate(self._poser.links)}
        placed = world.link_poses  # the links that do not move stand where the world put them
        solids: list[tuple[int, np.ndarray, Shape]] = []
        index: dict[int, int] = {}

        def solid_of(slot: int) -> int:
            if slot not in index:
                entry = world.entries[slot]
                link = moving.get(entry.shape.link, -1)
                T = entry.shape.T_link_shape
                index[slot] = len(solids)
                solids.append((link, T if link >= 0 else placed[entry.shape.link] @ T,
                               entry.shape.shape))
            return index[slot]

        pieces = []
        for piece in world.obstacle_entries:
            pieces.append(len(solids))
            solids.append((-1, piece.obstacle.T_world, piece.shape))
        movers = [solid_of(e.slot) for e in world.entries
                  if e.shape.link in moving and e.shape.role != "self"]
        own: list[tuple[int, int]] = []
        for i, j in zip(*world.self_pairs(), strict=True) if self_collision else ():
            i, j = (int(i), int(j)) if world.entries[int(i)].shape.link in moving else (
                int(j), int(i))
            if world.entries[i].shape.link in moving:
                own.append((solid_of(i), solid_of(j)))
        self.chain = unroll(problem.kinematics, self._poser.links, self._params)
        """The moving links' kinematics for the compiled loops."""
        packed = pack_solids(solids)
        own = varying_pairs(own, packed, self.chain, np.asarray(problem.start, float),
                            margin - SELF_TOLERANCE)
        owner = {s: world.entries[slot].shape.link for slot, s in index.items()}
        layout, spheres = Layout(), Spheres(len(solids))
        lay_obstacle_pairs(layout, spheres, packed.carried_centres(np.array(pieces, np.int64)),
                           packed.radius[pieces], movers, pieces)
        obstacle_pairs = len(layout.pairs)
        lay_link_pairs(layout, own, owner, link_spheres(packed, own, owner, spheres))
        arr = np.array(layout.pairs, dtype=np.int64).reshape(-1, 2)
        self._obstacle_pairs = obstacle_pairs
        self.n_pairs = len(arr)
        """Checked (moving shape, body) pairs."""
        self.solids = packed.with_spheres(spheres).kernel_arrays(
            arr[:, 0], arr[:, 1], self._margins(margin), layout.arrays())
        """The solids and pairs as the compiled loops take them (:mod:`casplan.sampling.kernel`)."""
        if ends is not None and margin > 0.0:
            self._relax(np.atleast_2d(np.asarray(ends, float)))

    def _margins(self, margin: float) -> np.ndarray:
        """(pairs,) ``margin`` for the obstacle pairs, less :data:`SELF_TOLERANCE` for the
        link pairs after them [m]."""
        margins = np.full(self.n_pairs, float(margin))
        margins[self._obstacle_pairs:] = margin - SELF_TOLERANCE
        return margins

    def _relax(self, ends: np.ndarray) -> None:
        """Lower to touching (0, link pairs −:data:`SELF_TOLERANCE`) the margins of the pairs
        closer than theirs at a posture of ``ends`` (the blocks keep their margins: a block
        skipped is still apart)."""
        chain, margins = self.chain.arrays(), self.solids[12]
        near = np.zeros(len(margins), dtype=bool)
        for q in np.array(ends, float):  # a copy, writable (as for varying_pairs' start)
            near |= kernel.pairs_touching(q, chain, self.solids)
        relaxed = np.where(near, np.minimum(margins, self._margins(0.0)), margins)
        self.solids = (*self.solids[:12], relaxed, *self.solids[13:])

    def at_margin(self, margin: float, ends: np.ndarray | None = None) -> PostureChecker:
        """This check at a ``margin`` no larger than its own (and ``ends`` as the
        constructor's), its solids, pairs and blocks reused: only the margins change. (A
        larger one could need link pairs the constructor left out as constant and clear.)"""
        if margin > self.margin:
            raise ValueError(f"margin {margin} above the checker's {self.margin}")
        other = copy.copy(self)
        margins = self._margins(margin)
        other.margin = margin
        other.solids = (*self.solids[:12], margins, *self.solids[13:16],
                        block_margins(margins, self.solids[13]))
        if ends is not None and margin > 0.0:
            other._relax(np.atleast_2d(np.asarray(ends, float)))
        return other

    def _hits(self, Q: np.ndarray, stop: bool) -> np.ndarray:
        """(n,) True where a posture has a pair closer than its margin (``stop``: none marked
        after the first)."""
        return kernel.first_collision(self._poser.poses_many(Q, self._params), self.solids,
                                      stop)

    def free(self, Q: np.ndarray) -> np.ndarray:
        """(n,) True where posture Q[i] (n, n_dof) clears everything by ``margin``."""
        Q = np.atleast_2d(np.asarray(Q, float))
        if not self.n_pairs or not len(Q):
            return np.ones(len(Q), dtype=bool)
        return ~np.concatenate([self._hits(Q[s:s + BATCH], False)
                                for s in range(0, len(Q), BATCH)])

    def free_prefix(self, Q: np.ndarray) -> int:
        """How many postures of Q (n, n_dof), in order, are free before the first that is not
        (n when all are); the check stops there."""
        Q = np.atleast_2d(np.asarray(Q, float))
        for s in range(0, len(Q) if self.n_pairs else 0, BATCH):
            bad = np.flatnonzero(self._hits(Q[s:s + BATCH], True))
            if len(bad):
                return s + int(bad[0])
        return len(Q)


def warm_up() -> None:
    """Compile (or load from numba's disk cache) the compiled loops on a one-joint model of two
    cubes, so that the first real search is not charged for it (some 20 s when the cache is
    cold, ~0.4 s to load)."""
    from casplan.collision.shapes import box_shape

    cube, far = box_shape([0.2, 0.2, 0.2]), np.eye(4)
    far[0, 3] = 5.0
    one = np.ones(1, np.int64)
    solids = pack_solids([(0, np.eye(4), cube), (-1, far, cube)]).kernel_arrays(
        0 * one, one, np.zeros(1))
    chain = Chain(0 * one, np.eye(4)[None], np.array([[0.0, 0.0, 1.0]]), one, 0 * one,
                  np.ones(1), np.zeros(1), np.eye(4), one).arrays()
    kernel.first_collision(np.array([kernel.link_poses(np.zeros(1), chain)]), solids, True)
    nodes = np.zeros((2, 4, 1))
    nodes[1, 0, 0] = 1.0
    kernel.seed_random(0)
    kernel.rrt_rounds(nodes, np.full((2, 4), -1, np.int64), np.ones(2, np.int64),
                      np.array([-1.0]), np.array([1.0]), 0.4, 0.05, 0.5, 0, 1, chain, solids,
                      0.0)
    kernel.segment_prefix(np.zeros(1), np.ones(1), 0.05, chain, solids, np.zeros((2, 1)), 0.0)
    taut.partial_shortcuts(np.array([[0.0], [0.5], [1.0]]), 1, 0.05, 2, chain, solids,
                           np.zeros((2, 1)), 0.0)
    kernel.posture_touching(np.zeros(1), chain, solids)
    kernel.pairs_touching(np.zeros(1), chain, solids)
