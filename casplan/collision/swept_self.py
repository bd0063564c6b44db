"""Swept self-collision: a link's motion between two poses seen from the other link of a pair.

For a checked pair (link a, link b) moving from poses (A₀, B₀) to (A₁, B₁), a's motion relative
to b is R_k = B_k⁻¹ A_k. The swept hull of a's core points V in b's frame,

    conv(R₀ V ∪ R₁ V),

against b's shape (fixed in its own frame) is the relative-motion version of the original
TrajOpt's cast-cast hulls: exact where the relative motion is a translation, and — unlike two
independent casts — it does not flag a link passing through where the other link *was*. A
sphere core sweeps a capsule. ``n`` is the unit normal from a's hull to b in b's frame, the
support points and TrajOpt's α come from the core points at both poses as for obstacles
(:mod:`casplan.collision.swept`), so the row ``r = margin − d`` linearizes as

    ∂r/∂q_t     = (1 − α) (B₀ n)ᵀ (J_a,t(p₀) − J_b,t(p₀))
    ∂r/∂q_{t+1} = α (B₁ n)ᵀ (J_a,t+1(p₁) − J_b,t+1(p₁))

with p_k the support point at pose k and J_b(p) the Jacobian of the point of b at the same
place (a point of a minus the point of b under it: the relative velocity, seen along n). It is
exact where one pose supports the hull (α ∈ {0, 1}; envelope theorem) and for spheres.

Pairs are the world's self pairs (not allowed by the ACM) with at least one link that moves,
pruned by the bound ``dist(c_b, [c'₀, c'₁]) − r_a − r_b`` of the bounding spheres (c'_k: a's
centre in b's frame at pose k), which holds for the swept hull since it lies in the capsule of
a's bounding sphere, then by the gap between b's link-frame box and the box (in b's frame)
around a's box corners at both poses. A pair that passes is measured in one compiled pass
with the obstacle pairs' GJK and EPA (:func:`casplan.collision.swept_compiled.
measure_self_pairs`) where both cores are exact; the others (touching cores, a cylinder's
prism core) are answered as an obstacle pair is through FCL
(:func:`casplan.collision.swept.pair_result`): by the nearer pose's discrete result when the
plane bound along its normal certifies it, else by a (reduced) point-cloud query; each pair's
discrete result at a pose is reused by the next piece that starts there. The collision rows
ask for every sub-segment of a trajectory at once (:func:`swept_self_contacts_along`): the
pairs and each pose's link stack are laid out once, not per segment.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import fcl
import numpy as np

from casplan.collision.distance import pair_distance
from casplan.collision.pairs import link_boxes
from casplan.collision.swept import (
    Cloud,
    Target,
    completed,
    pair_result,
    support_from,
    swept_alpha,
)
from casplan.collision.swept_bounds import self_candidates
from casplan.collision.swept_compiled import (
    ALPHA_GAP,
    ASK_FCL,
    NEAR,
    SELF_FIELDS,
    measure_self_pairs,
)

if TYPE_CHECKING:
    from casplan.collision.pairs import LinkEntry


class SelfSweptWorld(Protocol):
    """What swept self queries need of a collision world."""

    entries: list[LinkEntry]
    link_poses: dict[str, np.ndarray]

    def self_pairs(self) -> tuple[np.ndarray, np.ndarray]: ...


@dataclass(frozen=True, slots=True)
class SweptSelfContact:
    """Link a's swept hull, in link b's frame, closer than the margin to b's shape.

    Attributes:
        link: Link a (the one swept).
        shape: Index of a's shape.
        other: Link b.
        other_shape: Index of b's shape.
        distance: Signed distance of the swept hull to b's shape [m].
        normal: Unit normal from a's hull to b, in b's frame (3,).
        p0_a: Support point at pose 0 in a's frame (3,) [m]; ``p0_b`` the same point in b's.
        p1_a: Support point at pose 1 in a's frame (3,) [m]; ``p1_b`` the same point in b's.
        alpha: Weight of pose 1 in the gradient.
        distance0: Discrete distance of the pair at pose 0 [m] (None when not asked for).
        distance1: Discrete distance of the pair at pose 1 [m] (None when not asked for).
    """

    link: str
    shape: int
    other: str
    other_shape: int
    distance: float
    normal: np.ndarray
    p0_a: np.ndarray
    p0_b: np.ndarray
    p1_a: np.ndarray
    p1_b: np.ndarray
    alpha: float
    distance0: float | None
    distance1: float | None


class SelfSweepCache:
    """FCL objects of link shapes placed in link frames, and the last discrete results.

    Consecutive pieces share a pose: each pair's discrete result at the second pose of one
    call is kept and reused when the next call's first pose is the same (byte for byte).
    """

    def __init__(self) -> None:
        self._fixed: dict[int, tuple[Target, object]] = {}
        self._moving: dict[int, tuple[fcl.CollisionObject, object]] = {}
        self._last: dict[tuple[int, int], tuple[bytes, tuple]] = {}
        self.table: _PairTable | None = None
        self.stats = {"discrete": 0, "reduced": 0, "retry": 0, "uncertified": 0, "full": 0,
                      "compiled": 0}
        """Counts of the swept answers, as :class:`casplan.collision.swept.SweptState`'s."""
        self.compiled = True
        """Measure the pairs of exact cores in the compiled pass
        (:func:`casplan.collision.swept_compiled.measure_self_pairs`); False: all through FCL."""

    def target(self, entry: LinkEntry) -> tuple[Target, object]:
        """Entry's shape at its pose in its own link frame, as a swept pair's target (and its
        geometry)."""
        found = self._fixed.get(entry.slot)
        if found is None:
            T = entry.shape.T_link_shape
            geom = entry.shape.make_geometry()
            obj = fcl.CollisionObject(geom, fcl.Transform(T[:3, :3], T[:3, 3]))
            shape = entry.shape.shape

            def lowest(n: np.ndarray) -> float:
                return -shape.support(T, -n)

            found = (Target(obj, lowest, self.stats), geom)
            self._fixed[entry.slot] = found
        return found

    def probe(self, a: LinkEntry, b: LinkEntry, rel: np.ndarray) -> tuple:
        """(d, point on a, point on b) in b's frame with a at pose ``rel`` there."""
        key = rel.tobytes()
        last = self._last.get((a.slot, b.slot))
        if last is not None and last[0] == key:
            return last[1]
        found = self._moving.get(a.slot)
        if found is None:
            geom = a.shape.make_geometry()
            found = (fcl.CollisionObject(geom, fcl.Transform()), geom)
            self._moving[a.slot] = found
        obj, geom = found
        Tw = rel @ a.shape.T_link_shape
        obj.setRotation(Tw[:3, :3])
        obj.setTranslation(Tw[:3, 3])
        target, target_geom = self.target(b)
        result = pair_distance(obj, target.obj, geom, target_geom)[:3]
        self._last[(a.slot, b.slot)] = (key, result)
        return result


@dataclass(frozen=True)
class _Pair:
    a: LinkEntry
    b: LinkEntry
    rel0: np.ndarray  # pose of a in b's frame at pose 0
    rel1: np.ndarray


class _PairTable:
    """Per-world constants of the self pairs: bounding spheres and link-frame boxes."""

    def __init__(self, entries: list[LinkEntry]) -> None:
        self.links = [e.shape.link for e in entries]
        self.names = list(dict.fromkeys(self.links))
        """The links of the entries, each once; ``owner`` (n,) each entry's index among them."""
        self.owner = np.array([self.names.index(k) for k in self.links], dtype=np.int64)
        self.size = np.array([len(e.shape.vertices) for e in entries], dtype=np.int64)
        self.centre = np.array([e.shape.center for e in entries])
        self.radius = np.array([e.shape.radius for e in entries])
        c, h = link_boxes([e.shape for e in entries])
        signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
        self.corners = c[:, None, :] + signs[None] * h[:, None, :]
        self.lo, self.hi = c - h, c + h
        self.points = np.ascontiguousarray(np.hstack([e.shape.vertices.T for e in entries])
                                           if entries else np.zeros((3, 1)))
        """(3, total) every entry's link-frame core points, stacked (the compiled pass)."""
        self.first = np.concatenate([[0], np.cumsum(self.size)[:-1]]).astype(np.int64)
        self.inflate = np.array([e.shape.inflate for e in entries], dtype=float)
        self.exact = np.array([e.shape.shape.excess == 0.0 for e in entries], dtype=bool)
        self._sides: dict[tuple[frozenset[str], bytes], tuple[np.ndarray, np.ndarray]] = {}

    def sides(self, I: np.ndarray, J: np.ndarray, moving: frozenset[str]
              ) -> tuple[np.ndarray, np.ndarray]:
        """(A, B): of the pairs (I, J) with a moving link, the shape swept (the one with fewer
        core points) and the other; cached per pair list and moving set."""
        key = (moving, I.tobytes() + J.tobytes())
        if key not in self._sides:
            links = self.links
            use = np.array([links[i] in moving or links[j] in moving
                            for i, j in zip(I, J, strict=True)], dtype=bool)
            I, J = I[use], J[use]
            swap = self.size[I] > self.size[J]  # sweep the shape with fewer core points
            self._sides[key] = (np.where(swap, J, I), np.where(swap, I, J))
        return self._sides[key]


def _candidates(table: _PairTable, sides: tuple[np.ndarray, np.ndarray], T0: np.ndarray,
                T1: np.ndarray, max_distance: float) -> tuple[np.ndarray, ...]:
    """(a, b, lower bound on the swept distance, rel₀, rel₁) of the self pairs ``sides``
    (:meth:`_PairTable.sides`) that the sphere and box bounds (:func:`casplan.collision.
    swept_bounds.self_candidates`) do not rule out, the links of ``table.names`` at world
    poses T0 and T1 (len(names), 4, 4)."""
    A, B = sides
    if A.size == 0:
        return A, B, np.zeros(0), np.zeros((0, 4, 4)), np.zeros((0, 4, 4))
    keep, low, rel0, rel1 = self_candidates(T0, T1, table.owner, A, B, table.centre,
                                            table.radius, table.corners, table.lo, table.hi,
                                            max_distance)
    return A[keep], B[keep], low, rel0, rel1


def _name_poses(world: SelfSweptWorld, table: _PairTable, poses: Sequence[Mapping[str, np.ndarray]]
                ) -> np.ndarray:
    """(len(poses), len(names), 4, 4): the links of ``table.names`` at each of ``poses``
    (world poses of the moving links; the others at the world's)."""
    placed = world.link_poses
    return np.array([[P[k] if k in P else placed[k] for k in table.names] for P in poses])


def _stack_poses(world: SelfSweptWorld, table: _PairTable, poses: np.ndarray,
                 links: Sequence[str]) -> np.ndarray:
    """(n, len(names), 4, 4): the links of ``table.names`` at each pose of the stack
    ``poses`` (n, len(links), 4, 4) (links not in ``links`` at the world's poses)."""
    position = {k: i for i, k in enumerate(links)}
    out = np.empty((len(poses), len(table.names), 4, 4))
    for i, k in enumerate(table.names):
        out[:, i] = poses[:, position[k]] if k in position else world.link_poses[k]
    return out


def _measured(entries: list[LinkEntry], table: _PairTable, cache: SelfSweepCache,
              candidates: tuple[np.ndarray, ...], max_distance: float,
              need: tuple[bool, bool], limit: int | None
              ) -> tuple[list[SweptSelfContact], np.ndarray]:
    """The contacts of the candidate pairs the compiled pass measures
    (:func:`casplan.collision.swept_compiled.measure_self_pairs`; with a ``limit``, those that
    can be among the ``limit`` closest), and the indices of the others (touching cores, a core
    that is not exact), which FCL measures."""
    A, B, low, rel0, rel1 = candidates
    values, status = np.empty((A.size, SELF_FIELDS)), np.empty(A.size, np.int64)
    measure_self_pairs(np.ascontiguousarray(rel0), np.ascontiguousarray(rel1), A, B,
                       table.points, table.first, table.size, table.inflate, table.exact,
                       float(max_distance), need[0], need[1], low, limit or 0, values, status)
    near = np.flatnonzero(status == NEAR)
    cache.stats["compiled"] += near.size
    found = []
    for p, row in zip(near.tolist(), values[near].tolist(), strict=True):
        a, b, v = entries[int(A[p])].shape, entries[int(B[p])].shape, values[p]
        ends = (row[17] if need[0] else None, row[18] if need[1] else None)
        found.append(SweptSelfContact(a.link, a.index, b.link, b.index, row[0], v[1:4],
                                      v[4:7], v[7:10], v[10:13], v[13:16], row[16], *ends))
    return found, np.flatnonzero(status == ASK_FCL)


def _pair_contact(pair: _Pair, cache: SelfSweepCache, max_distance: float,
                  need: tuple[bool, bool]) -> SweptSelfContact | None:
    """The swept contact of one pair, None when farther than ``max_distance``."""
    shape_a = pair.a.shape
    V = shape_a.vertices.T
    P0 = pair.rel0[:3, :3] @ V + pair.rel0[:3, 3:4]
    P1 = pair.rel1[:3, :3] @ V + pair.rel1[:3, 3:4]
    cloud = Cloud(P0, P1, shape_a.inflate, shape_a.shape.excess)
    probes = (cache.probe(pair.a, pair.b, pair.rel0), cache.probe(pair.a, pair.b, pair.rel1))
    result = pair_result(cache.target(pair.b)[0], shape_a, cloud, probes, max_distance)
    if result is None or result[0] >= max_distance:
        return None
    d, pl, _, n, (s0, s1, top0, top1) = result
    p0, level0 = support_from(P0, s0, top0, n, shape_a.inflate)
    p1, level1 = support_from(P1, s1, top1, n, shape_a.inflate)
    if level0 - level1 > ALPHA_GAP:
        alpha, p0 = 0.0, pl
    elif level1 - level0 > ALPHA_GAP:
        alpha, p1 = 1.0, pl
    else:
        alpha = swept_alpha(p0, p1, pl, n)
    local0 = (p0 - pair.rel0[:3, 3]) @ pair.rel0[:3, :3]
    local1 = (p1 - pair.rel1[:3, 3]) @ pair.rel1[:3, :3]
    ends = (float(probes[0][0]) if need[0] else None, float(probes[1][0]) if need[1] else None)
    head = (shape_a.link, shape_a.index, pair.b.shape.link, pair.b.shape.index)
    return SweptSelfContact(*head, float(d), n, local0, p0, local1, p1, alpha, *ends)


def swept_self_contacts(world: SelfSweptWorld, cache: SelfSweepCache,
                        poses0: Mapping[str, np.ndarray], poses1: Mapping[str, np.ndarray],
                        max_distance: float, links: Sequence[str],
                        need: tuple[bool, bool] = (False, False),
                        limit: int | None = None) -> list[SweptSelfContact]:
    """Every checked self pair whose relative swept hull is within ``max_distance`` [m].

    Args:
        world: The collision world (its pairs, entries and the poses of links not given).
        cache: Objects of link shapes in their own frames (one per world).
        poses0: World poses (4, 4) of the moving links at the first pose.
        poses1: The same at the second pose.
        max_distance: Pairs with swept distance below this are returned [m].
        links: The links that move (pairs of two other links are skipped).
        need: Also measure the discrete distances at pose 0 / pose 1 (for margins clipped
            at a fixed endpoint).
        limit: Only the ``limit`` closest pairs (:func:`casplan.collision.swept.nearest`).
    """
    table = _table(world, cache)
    T = _name_poses(world, table, [poses0, poses1])
    return _segment_contacts(world, cache, table.sides(*world.self_pairs(), frozenset(links)),
                             (T[0], T[1]), max_distance, need, limit)


def swept_self_contacts_along(world: SelfSweptWorld, cache: SelfSweepCache, poses: np.ndarray,
                              segments: Sequence[tuple[int, int]], max_distance: float,
                              links: Sequence[str], limits: Sequence[int | None],
                              needs: Sequence[tuple[bool, bool]]
                              ) -> list[list[SweptSelfContact]]:
    """:func:`swept_self_contacts` of many segments of one pose stack: segment k moves
    ``links`` from ``poses[a]`` to ``poses[b]`` for ``(a, b) = segments[k]`` (poses: (n,
    len(links), 4, 4) world link poses, in the order of ``links``), with ``limits[k]`` and
    ``needs[k]``; the pairs and every pose's link stack are laid out once."""
    table = _table(world, cache)
    sides = table.sides(*world.self_pairs(), frozenset(links))
    T = _stack_poses(world, table, poses, links)
    return [_segment_contacts(world, cache, sides, (T[a], T[b]), max_distance, need, limit)
            for (a, b), limit, need in zip(segments, limits, needs, strict=True)]


def _table(world: SelfSweptWorld, cache: SelfSweepCache) -> _PairTable:
    """The world's pair table (built at the first query)."""
    if cache.table is None:
        cache.table = _PairTable(world.entries)
    return cache.table


def _segment_contacts(world: SelfSweptWorld, cache: SelfSweepCache,
                      sides: tuple[np.ndarray, np.ndarray], T: tuple[np.ndarray, np.ndarray],
                      max_distance: float, need: tuple[bool, bool], limit: int | None
                      ) -> list[SweptSelfContact]:
    """The swept contacts of the pairs ``sides`` with the table's links at world poses T
    (two (len(names), 4, 4)): see :func:`swept_self_contacts`."""
    table = _table(world, cache)
    candidates = _candidates(table, sides, T[0], T[1], max_distance)
    found: list[SweptSelfContact] = []
    if cache.compiled and candidates[0].size:
        found, rest = _measured(world.entries, table, cache, candidates, max_distance, need,
                                limit)
        candidates = tuple(x[rest] for x in candidates)
    A, B, low, rel0, rel1 = candidates
    entries = world.entries
    pairs = [(bound, _Pair(entries[A[n]], entries[B[n]], rel0[n], rel1[n]))
             for n, bound in enumerate(low.tolist())]
    return completed(found, pairs, lambda p: _pair_contact(p, cache, max_distance, need),
                     limit)
