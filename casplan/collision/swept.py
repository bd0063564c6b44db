"""Continuous collision: the swept hull of each link shape between two poses vs obstacles.

**Compiled pass.** The candidate pairs (step 1 below) are measured first in one compiled call
(:mod:`casplan.collision.swept_compiled`: GJK where the cores are apart, EPA where they
overlap, exact to 1e-9 m). Only the pairs it leaves — cores touching within 0.1 µm, a link
cylinder's prism core — take the FCL path described here, which is also the reference the
compiled pass is tested against (``SweptState.compiled = False``).

For a polyhedral shape with link-frame core points ``V`` the swept hull between poses ``T0`` and
``T1`` is ``conv(T0 V ∪ T1 V)``, queried as a point-cloud ``fcl.Convex`` (no qhull; python-fcl
0.7.0.11's Convex support is a maximum over its vertices). A sphere sweeps the capsule between
its two centres. Intermediate poses are not modelled (TrajOpt §3.3). Obstacles only, no self
pairs.

**Plane bounds.** For convex sets the signed distance (separated or penetrating) is

.. math::

    sd(X, O) = \\max_{|n| = 1} \\big(\\min_{z∈O} n·z - \\max_{p∈X} n·p\\big),

so *any* direction gives a lower bound ``L(n)``, exact at the optimal normal; ``min_O n·z`` is
exact for every obstacle kind (:meth:`Shape.support`). Per pair (swept hull, obstacle piece):

1. **Skip** when a lower bound reaches ``max_distance``: the gap of the world AABBs and of the
   projections on each piece box's axes (for all shapes and pieces at once), then
   ``L(n_k)`` along the discrete normal of the nearer pose k, ``max(d0, d1) - δ`` (``δ`` the
   largest displacement of a core point), and ``L`` along the other pose's normal.
2. **The nearer pose's result**: the hull holds pose k, so ``sd ≤ d_k``; when no point of the
   other pose projects beyond pose k's along ``n_k`` and ``d_k - L(n_k) ≤ 1e-6``, the swept
   distance *is* ``d_k`` (to 1e-6), with pose k's witness points and normal. No swept query.
   This answers most pairs (a link moving along or away from a face).
3. **Reduced clouds** otherwise. Building an ``fcl.Convex`` costs ~0.5 µs per point (a swept
   Panda hull has 2 × 100–260), so the pair is queried with the subset ``W`` of the cloud ``A``
   within 5 mm of the largest projections along the discrete normals. If the result's normal
   ``n`` has ``max_A n·p = max_W n·p`` and its distance is within 1e-6 of ``L(n)``, it is the
   swept distance; a point beyond is added and the query repeated; when FCL stopped short of
   the bound, the whole cloud is asked too, and the smallest of FCL's answers (all from actual
   points, so upper bounds) is kept. Clouds of at most 48 points are queried whole.

Every result is thus exact to 1e-6 where certified (nearly always for polytope obstacles) and
never above the whole cloud's own FCL answer, which libccd's GJK sometimes leaves 1e-4 m long.

**Consecutive segments.** A trajectory's segments share poses: the world points, projection
ranges and discrete results at the last call's second poses are kept and reused when the next
call's first poses are the same (byte for byte, obstacles unchanged).

**Support points and α** (TrajOpt §3.3). ``n`` is the unit normal from the link's swept hull to
the obstacle. The link points most *toward* the obstacle maximise ``n·v``, so the support point
at pose k is the mean of the core points with ``n·v ≥ max n·v − 1e-3`` (plus ``inflate · n`` for
spheres). When one pose alone supports the hull along ``n`` (α = 0 or 1 below), the witness
point lies on that pose's shape and is used instead: the gradient nᵀJ(p) at the minimizing
point is then exact (envelope theorem) — the averaged support point would turn a sphere's
contact in the middle of a face into the face's centre. With ``s_k = n·p_k``: ``α = 0`` if
``s0 − s1 > 0.01`` (pose 0 is the one reaching toward the obstacle), ``α = 1`` if
``s1 − s0 > 0.01``, else ``α = |pc − p0| / (|pc − p0| + |pc − p1|)`` (0.5 when that sum
< 1e-3), ``pc`` the contact point on the hull. The linearization is then
``d ≈ d₀ + (1−α) nᵀ(−J_{t}(p0)) Δx_t + α nᵀ(−J_{t+1}(p1)) Δx_{t+1}``.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Protocol, TypeVar

import fcl
import numpy as np

from casplan.collision.distance import NORMAL_EPS, contact_normal, pair_distance
from casplan.collision.pairs import fallback_normal
from casplan.collision.shapes import convex_geometry
from casplan.collision.swept_bounds import place_cores, swept_candidates
from casplan.collision.swept_compiled import (
    ALPHA_GAP,
    ASK_FCL,
    FIELDS,
    NEAR,
    SUPPORT_TOL,
    PieceCores,
    measure_pairs,
    piece_cores,
)
from casplan.errors import CasplanError

if TYPE_CHECKING:
    from casplan.collision.obstacles import ObstacleSet
    from casplan.collision.pairs import LinkEntry, ObstacleEntry
    from casplan.collision.robot_geometry import LinkShape

REDUCE_MIN = 48
"""Clouds of at most this many points are always queried whole."""
SUPPORT_EXACT = 1e-9
"""A reduced result stands when no point projects beyond the subset by more than this [m]."""
SUPPORT_BAND = 0.005
"""Points within this [m] of a direction's largest projection join a reduced cloud."""
REDUCE_ROUNDS = 4
"""Reduced queries before the whole cloud is used."""
CERTIFY_TOL = 1e-6
"""A reduced result stands when it is within this [m] of the plane bound along its normal."""


class SweptState:
    """What swept queries keep between calls, owned by one collision world.

    Attributes:
        cores: Padded link-frame core points (and entries) per tuple of link names.
        last: The last call's second pose stack (its points, projections and discrete
            results), reused when the next call's first poses are the same.
        stats: Counts: swept pairs answered by a pose's discrete result (``discrete``), by a
            reduced cloud (``reduced``), extra rounds (``retry``), reduced results FCL left
            short of the plane bound (``uncertified``: the whole cloud is asked too), queries of
            the whole cloud (``full``), contacts from the compiled pass (``compiled``).
        compiled: Measure the pairs of exact cores in the compiled pass
            (:mod:`casplan.collision.swept_compiled`); False: every pair through FCL as below
            (the reference the compiled pass is tested against).
        pieces: The obstacle pieces' world cores for the compiled pass (rebuilt when the
            obstacles' version changes).
    """

    def __init__(self) -> None:
        self.cores: dict[tuple[str, ...], tuple] = {}
        self.last: _PoseCache | None = None
        self.stats = {"discrete": 0, "reduced": 0, "retry": 0, "uncertified": 0, "full": 0,
                      "compiled": 0}
        self.compiled = True
        self.pieces: PieceCores | None = None


class SweptWorld(Protocol):
    """What the swept queries need of a collision world."""

    links: list[str]
    obstacles: ObstacleSet
    swept: SweptState

    @property
    def obstacle_entries(self) -> list[ObstacleEntry]: ...

    @property
    def obstacle_lo(self) -> np.ndarray: ...

    @property
    def obstacle_hi(self) -> np.ndarray: ...

    def link_entries(self, link: str, against: str = "all") -> list[LinkEntry]: ...

    def selected(self, links: Iterable[str]) -> list[str]: ...


@dataclass(frozen=True, slots=True)
class SweptContact:
    """A link shape's swept hull closer than the margin to an obstacle piece.

    Attributes:
        link: The robot link.
        shape: Index of the link's shape.
        obstacle: Obstacle name.
        obstacle_shape: Index of the obstacle's piece.
        distance: Signed distance of the swept hull to the obstacle [m].
        point_link: Witness point on the swept hull, world frame (3,) [m].
        point_obstacle: Witness point on the obstacle, world frame (3,) [m].
        normal: Unit normal from the link's hull to the obstacle (3,).
        p0_local: Support point at pose 0, link frame (3,) [m].
        p1_local: Support point at pose 1, link frame (3,) [m].
        alpha: Weight of pose 1 in the gradient (0: all on pose 0).
        distance0: Discrete signed distance at pose 0 [m] (None when not asked for).
        distance1: Discrete signed distance at pose 1 [m] (None when not asked for).
    """

    link: str
    shape: int
    obstacle: str
    obstacle_shape: int
    distance: float
    point_link: np.ndarray
    point_obstacle: np.ndarray
    normal: np.ndarray
    p0_local: np.ndarray
    p1_local: np.ndarray
    alpha: float
    distance0: float | None
    distance1: float | None


def _frame_along(u: np.ndarray) -> np.ndarray:
    """A rotation whose z column is the unit vector ``u``."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(u[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(helper, u)
    e1 /= np.linalg.norm(e1)
    return np.column_stack([e1, np.cross(u, e1), u])


def swept_object(
    V0: np.ndarray, V1: np.ndarray, inflate: float
) -> tuple[fcl.CollisionObject, float]:
    """The swept hull of core points ``V0 → V1`` (world) and the radius still to subtract.

    Polyhedra: a point-cloud Convex (radius 0). A sphere (one core point): the capsule (or
    sphere) it sweeps (radius 0). Other inflated cores: the point cloud, radius ``inflate``.
    """
    if inflate > 0.0 and len(V0) == 1:
        c0, c1 = V0[0], V1[0]
        length = float(np.linalg.norm(c1 - c0))
        if length < 1e-9:
            return fcl.CollisionObject(fcl.Sphere(inflate), fcl.Transform(c0)), 0.0
        R = _frame_along((c1 - c0) / length)
        return fcl.CollisionObject(
            fcl.Capsule(inflate, length), fcl.Transform(R, (c0 + c1) / 2.0)
        ), 0.0
    cloud = convex_geometry(np.vstack([V0, V1]), None)
    return fcl.CollisionObject(cloud, fcl.Transform()), inflate


def support_point(V: np.ndarray, n: np.ndarray, inflate: float) -> np.ndarray:
    """Mean of the core points (N, 3) maximising ``n·v`` within SUPPORT_TOL, plus ``inflate n``."""
    s = V @ n
    return V[s >= s.max() - SUPPORT_TOL].mean(axis=0) + inflate * n


def swept_alpha(p0: np.ndarray, p1: np.ndarray, pc: np.ndarray, n: np.ndarray) -> float:
    """TrajOpt's α from the support points, the contact point ``pc`` and the normal."""
    s0, s1 = float(n @ p0), float(n @ p1)
    if s0 - s1 > ALPHA_GAP:
        return 0.0
    if s1 - s0 > ALPHA_GAP:
        return 1.0
    u, v = pc - p0, pc - p1
    a, b = math.sqrt(float(u @ u)), math.sqrt(float(v @ v))
    return 0.5 if a + b < 1e-3 else a / (a + b)


@dataclass(eq=False, slots=True)
class _Cores:
    """Link-frame core points of a list of link shapes as one (E, 3, N_max) array.

    Shorter point sets are padded with copies of their first point (which changes no bound).
    """

    points: np.ndarray
    counts: list[int]
    reach: np.ndarray  # (E, 1): inflation radius + core excess
    counts_array: np.ndarray  # (E,) the counts, for the compiled pass
    inflate: np.ndarray  # (E,) inflation radii [m]
    exact: np.ndarray  # (E,) False where the core is not exact (cylinders)


def _selection(world: SweptWorld, links: list[str]) -> tuple:
    """(entries, their links, the entry slots' bytes, padded cores) of ``links`` (cached)."""
    key = tuple(links)
    found = world.swept.cores.get(key)
    if found is None:
        entries = [e for k in links for e in world.link_entries(k, "obstacles")]
        names = [e.shape.link for e in entries]
        tag = bytes(np.array([e.slot for e in entries], dtype=np.int64))
        found = (entries, names, tag, _cores(entries) if entries else None)
        world.swept.cores[key] = found
    return found


def _cores(entries: list[LinkEntry]) -> _Cores:
    """The padded link-frame core points of ``entries``."""
    counts = [len(e.shape.vertices) for e in entries]
    points = np.empty((len(entries), 3, max(counts)))
    for k, e in enumerate(entries):
        points[k] = e.shape.vertices[0][:, None]
        points[k, :, : counts[k]] = e.shape.vertices.T
    reach = np.array([[e.shape.inflate + e.shape.shape.excess] for e in entries])
    inflate = np.array([e.shape.inflate for e in entries], dtype=float)
    exact = np.array([e.shape.shape.excess == 0.0 for e in entries])
    return _Cores(points, counts, reach, np.array(counts, dtype=np.int64), inflate, exact)


@dataclass(eq=False, slots=True)
class _PoseCache:
    """World core points and projection ranges of every shape, and discrete results, at one
    stack of link poses (``key``: the poses' and shapes' bytes; ``version``: the obstacles')."""

    key: bytes
    version: int
    points: np.ndarray | None = None  # (E, 3, N_max) world core points
    lo: np.ndarray | None = None  # (E, u) smallest projection on each axis of ``frames()``
    hi: np.ndarray | None = None  # (E, u) largest
    probes: dict[tuple[int, int], tuple[float, np.ndarray, np.ndarray]] = field(
        default_factory=dict
    )

    def place(self, T: np.ndarray, cores: _Cores, axes: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Fill ``points``, ``lo`` and ``hi`` for link poses ``T`` (E, 4, 4), once; returns
        them."""
        if self.points is None or self.lo is None or self.hi is None:
            points, lo, hi = placed_cores(T[None], cores, axes)
            self.points, self.lo, self.hi = points[0], lo[0], hi[0]
        return self.points, self.lo, self.hi


def _probes(
    entry: LinkEntry, T: np.ndarray, rows: list[int], world: SweptWorld, cache: _PoseCache
) -> list[tuple[float, np.ndarray, np.ndarray]]:
    """Discrete (d, point on link, point on obstacle) of a link shape at link pose ``T``."""
    out, posed = [], False
    for row in rows:
        key = (entry.slot, row)
        found = cache.probes.get(key)
        if found is None:
            if entry.probe is None:
                entry.probe_geom = entry.shape.make_geometry()
                entry.probe = fcl.CollisionObject(entry.probe_geom, fcl.Transform())
            if not posed:
                Tw = T @ entry.shape.T_link_shape if entry.offset else T
                entry.probe.setRotation(Tw[:3, :3])
                entry.probe.setTranslation(Tw[:3, 3])
                posed = True
            target = world.obstacle_entries[row]
            found = pair_distance(entry.probe, target.obj, entry.probe_geom, target.geom)[:3]
            cache.probes[key] = found
        out.append(found)
    return out


def _unit(d: float, p_a: np.ndarray, p_b: np.ndarray) -> np.ndarray | None:
    """The unit normal from a to b of a result, None when |d| ≈ 0."""
    if -NORMAL_EPS < d < NORMAL_EPS:
        return None
    n = (p_b - p_a) / d
    nn = float(n @ n)
    if abs(nn - 1.0) < 1e-9:
        return n
    return n / math.sqrt(nn) if nn > 0.25 else None


def _lowest(world: SweptWorld, row: int, n: np.ndarray) -> float:
    """``min n·z`` over obstacle piece ``row`` (exact)."""
    box = world.obstacles.boxes[row]
    if box is not None:
        a, b, c, offset = (n @ box[0]).tolist()
        return offset - (abs(a) * box[1] + abs(b) * box[2] + abs(c) * box[3])
    target = world.obstacle_entries[row]
    return -target.shape.support(target.obstacle.T_world, -n)


class Cloud:
    """The swept core points of one link shape between two poses, and its queries."""

    __slots__ = ("P0", "P1", "_A", "_delta", "_full", "excess", "inflate")

    def __init__(self, P0: np.ndarray, P1: np.ndarray, inflate: float, excess: float) -> None:
        self.P0, self.P1, self.inflate, self.excess = P0, P1, inflate, excess
        self._A: np.ndarray | None = None
        self._delta: float | None = None
        self._full: tuple[fcl.CollisionObject, float] | None = None

    @property
    def A(self) -> np.ndarray:
        """Both poses' points (3, 2N)."""
        if self._A is None:
            self._A = np.concatenate((self.P0, self.P1), axis=1)
        return self._A

    def delta(self) -> float:
        """The largest displacement of a core point between the poses, plus the core excess."""
        if self._delta is None:
            D = self.P1 - self.P0
            self._delta = math.sqrt(float((D * D).sum(axis=0).max())) + self.excess
        return self._delta

    def full(self) -> tuple[fcl.CollisionObject, float]:
        """The whole swept object (see :func:`swept_object`), built once."""
        if self._full is None:
            self._full = swept_object(self.P0.T, self.P1.T, self.inflate)
        return self._full

    def top(self, n: np.ndarray) -> float:
        """``max n·p`` over the cloud."""
        return max(float((n @ self.P0).max()), float((n @ self.P1).max()))

    def _whole(self, target: Target) -> tuple:
        obj, _ = self.full()
        d, pl, po, _, _ = pair_distance(obj, target.obj)
        n = contact_normal(d, pl, po, lambda: fallback_normal(obj, target.obj))
        return d, pl, po, n, None

    def distance(
        self, target: Target, dirs: list[np.ndarray]
    ) -> tuple[float, np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
        """(d, point on the swept core, point on the target, normal, ``n·A`` or None)."""
        if dirs and self.A.shape[1] > REDUCE_MIN and (self.inflate == 0.0 or self.P0.shape[1] > 1):
            found = self._reduced(target, dirs)
            if found is not None:
                return found
        target.stats["full"] += 1
        return self._whole(target)

    def _reduced(self, target: Target, dirs: list[np.ndarray]) -> tuple | None:
        """The query through a reduced cloud (see the module docstring); None to use all."""
        A = self.A
        S = np.array(dirs) @ A
        keep = S[0] >= S[0].max() - SUPPORT_BAND
        for other in S[1:]:
            keep |= other >= other.max() - SUPPORT_BAND
        idx = np.flatnonzero(keep)
        for _ in range(REDUCE_ROUNDS):
            if idx.size < 3:  # the Convex's dummy face needs three points
                idx = np.resize(idx, 3)
            W = np.ascontiguousarray(A[:, idx].T)
            obj = fcl.CollisionObject(convex_geometry(W, None), fcl.Transform())
            d, pl, po, _, _ = pair_distance(obj, target.obj)
            n = _unit(d, pl, po)
            if n is None:
                return None
            s = n @ A
            top = float(s.max())
            if top > float(s[idx].max()) + SUPPORT_EXACT:  # a point beyond: add the new support
                target.stats["retry"] += 1
                idx = np.union1d(idx, np.flatnonzero(s >= top - SUPPORT_BAND))
                continue
            if d - (target.lowest(n) - top) <= CERTIFY_TOL:
                target.stats["reduced"] += 1
                return d, pl, po, n, s
            target.stats["uncertified"] += 1  # FCL stopped short: also ask the whole cloud
            whole = self._whole(target)
            return whole if whole[0] < d else (d, pl, po, n, s)
        return None


def support_from(
    P: np.ndarray, s: np.ndarray, top: float, n: np.ndarray, inflate: float
) -> tuple[np.ndarray, float]:
    """:func:`support_point` of points (3, N) with known projections ``s = n·P`` (largest
    ``top``), and its own projection ``n·p``."""
    w = s >= top - SUPPORT_TOL
    count = int(np.count_nonzero(w))
    if count == 1:
        p, level = P[:, int(s.argmax())], top
    else:
        p = (P @ w) / count
        level = float(n @ p)
    if inflate:
        return p + inflate * n, level + inflate
    return p, level


def _swept_contact(
    shape: LinkShape,
    cloud: Cloud,
    target: ObstacleEntry,
    T: tuple[np.ndarray, np.ndarray],
    result: tuple,
    discrete: tuple[float | None, float | None],
) -> SweptContact:
    """The swept contact of one pair from its (d, p_link, p_obstacle, n, projections)."""
    d, pl, po, n, (s0, s1, top0, top1) = result
    p0, level0 = support_from(cloud.P0, s0, top0, n, shape.inflate)
    p1, level1 = support_from(cloud.P1, s1, top1, n, shape.inflate)
    if level0 - level1 > ALPHA_GAP:  # swept_alpha with the supports' projections known
        alpha, p0 = 0.0, pl  # pose 0 alone supports: the witness lies on it, exactly
    elif level1 - level0 > ALPHA_GAP:
        alpha, p1 = 1.0, pl
    else:
        alpha = swept_alpha(p0, p1, pl, n)
    local0 = (p0 - T[0][:3, 3]) @ T[0][:3, :3]
    local1 = (p1 - T[1][:3, 3]) @ T[1][:3, :3]
    head = (shape.link, shape.index, target.obstacle.name, target.index)
    return SweptContact(*head, d, pl, po, n, local0, local1, alpha, *discrete)


@dataclass(frozen=True, slots=True)
class Target:
    """What a swept pair is measured against: an FCL object, its exact lowest projection
    ``lowest(n) = min n·z`` over it, and the counters to update."""

    obj: fcl.CollisionObject
    lowest: Callable[[np.ndarray], float]
    stats: dict[str, int]


def obstacle_target(world: SweptWorld, row: int) -> Target:
    """Obstacle piece ``row`` as a swept pair's target."""
    return Target(world.obstacle_entries[row].obj, functools.partial(_lowest, world, row),
                  world.swept.stats)


def pair_result(
    target: Target,
    shape: LinkShape,
    cloud: Cloud,
    probes: tuple[tuple, tuple],
    max_distance: float,
) -> tuple | None:
    """(d, p_link, p_obstacle, n, (n·P0, n·P1)) of a swept pair, None when a bound rules it out.

    With ``k`` the pose nearer the piece and ``n`` its discrete normal: when no point of the
    other pose projects beyond pose k's along ``n`` and the plane bound along ``n`` meets
    ``d_k``, the swept distance *is* ``d_k`` (the hull holds pose k, so it is at most ``d_k``),
    with pose k's witness points. Otherwise a (reduced) point-cloud query.
    """
    reach = shape.inflate + shape.shape.excess
    d0, d1 = probes[0][0], probes[1][0]
    k = 0 if d0 <= d1 else 1
    near = probes[k]
    n_near = _unit(*near)
    discrete = None
    if n_near is not None:
        s0, s1 = n_near @ cloud.P0, n_near @ cloud.P1
        top0, top1 = float(s0.max()), float(s1.max())
        top = max(top0, top1)
        low = target.lowest(n_near) - top  # the plane bound on the swept core's distance
        if low - reach >= max_distance:
            return None
        discrete = near[0], near[1], near[2], n_near, (s0, s1, top0, top1)
        if (top0 if k == 0 else top1) + SUPPORT_EXACT >= top and (
            near[0] - (low - shape.inflate) <= CERTIFY_TOL
        ):
            target.stats["discrete"] += 1
            return discrete
    if max(d0, d1) - cloud.delta() >= max_distance:
        return None
    n_far = _unit(*probes[1 - k])
    if (
        n_far is not None
        and min(d0, d1) >= max_distance  # else the hull, holding both poses, is near
        and target.lowest(n_far) - cloud.top(n_far) - reach >= max_distance
    ):
        return None
    dirs = [n for n in (n_near, n_far) if n is not None]
    d, pl, po, n, s = cloud.distance(target, dirs)
    if shape.inflate > 0.0 and cloud.P0.shape[1] > 1:  # an inflated cloud (capsule core)
        d, pl = d - shape.inflate, pl + shape.inflate * n
    if discrete is not None and discrete[0] < d:  # FCL stopped short; pose k is closer
        return discrete
    if s is None:
        s = n @ cloud.A
    size = cloud.P0.shape[1]
    s0, s1 = s[:size], s[size:]
    return d, pl, po, n, (s0, s1, float(s0.max()), float(s1.max()))


def _pair_contact(
    world: SweptWorld,
    entry: LinkEntry,
    cloud: Cloud,
    T: tuple[np.ndarray, np.ndarray],
    caches: tuple[_PoseCache, _PoseCache],
    max_distance: float,
    row: int,
    need: tuple[bool, bool],
) -> SweptContact | None:
    """The swept contact of one link shape (its cloud between poses T) with piece ``row``
    (its discrete distances where ``need`` asks for them)."""
    shape = entry.shape
    (r0,) = _probes(entry, T[0], [row], world, caches[0])
    (r1,) = _probes(entry, T[1], [row], world, caches[1])
    result = pair_result(obstacle_target(world, row), shape, cloud, (r0, r1), max_distance)
    if result is None or result[0] >= max_distance:
        return None
    target = world.obstacle_entries[row]
    ends = (r0[0] if need[0] else None, r1[0] if need[1] else None)
    return _swept_contact(shape, cloud, target, T, result, ends)


class _Measured(Protocol):
    """A measured pair: its (signed) distance [m]."""

    @property
    def distance(self) -> float: ...


P = TypeVar("P")
M = TypeVar("M", bound=_Measured)


def nearest(pairs: Iterable[tuple[float, P]], measure: Callable[[P], M | None],
            limit: int | None) -> list[M]:
    """The ``limit`` closest results of ``measure`` over candidate pairs (lower bound, pair),
    all of them when ``limit`` is None. Candidates are measured in order of their bounds and
    the search stops once ``limit`` results are closer than the next bound: the result is the
    same as measuring every pair and keeping the ``limit`` closest."""
    found: list[M] = []
    for bound, pair in sorted(pairs, key=lambda item: item[0]):
        if limit is not None and len(found) >= limit:
            found.sort(key=lambda c: c.distance)
            del found[limit:]
            if bound >= found[-1].distance:
                break
        result = measure(pair)
        if result is not None:
            found.append(result)
    return found


def _pose_caches(
    world: SweptWorld, T0: np.ndarray, T1: np.ndarray, tag: bytes
) -> tuple[_PoseCache, _PoseCache]:
    """The caches of both pose stacks: the first reuses the last call's second when equal."""
    version = world.obstacles.version
    key0, key1 = T0.tobytes() + tag, T1.tobytes() + tag
    last = world.swept.last
    if last is not None and last.key == key0 and last.version == version:
        first = last
    else:
        first = _PoseCache(key0, version)
    second = first if key1 == key0 else _PoseCache(key1, version)
    world.swept.last = second
    return first, second


def swept_contacts(
    world: SweptWorld,
    poses0: Mapping[str, np.ndarray],
    poses1: Mapping[str, np.ndarray],
    max_distance: float,
    links: Sequence[str] | None = None,
    limit: int | None = None,
    need: tuple[bool, bool] = (True, True),
) -> list[SweptContact]:
    """Every link shape whose swept hull between two poses is within ``max_distance`` [m].

    Args:
        world: The collision world (its link objects and poses are not changed).
        poses0: Link → world pose (4, 4) at the first waypoint.
        poses1: Link → world pose (4, 4) at the second waypoint.
        max_distance: Margin [m]: pairs with swept distance < max_distance are returned.
        links: Links to sweep (default: every world link present in both pose maps).
        limit: Only the ``limit`` closest pairs (found without measuring the pairs whose
            bound shows they cannot be among them; see :func:`nearest`).
        need: Also measure the discrete distances at pose 0 / pose 1 (``distance0``,
            ``distance1``; None where not asked for: a GJK each, per pair).

    Raises:
        CasplanError: When a requested link lacks a pose in either map.
    """
    if links is None:
        chosen = [k for k in world.links if k in poses0 and k in poses1]
    else:
        chosen = world.selected(links)
        missing = [k for k in chosen if k not in poses0 or k not in poses1]
        if missing:
            raise CasplanError(f"swept_contacts: no pose for links {missing} in both pose maps")
    if not world.obstacle_entries:
        return []
    entries, names, tag, cores = _selection(world, chosen)
    if not entries:
        return []
    T0 = np.array([poses0[k] for k in names], dtype=float)
    T1 = np.array([poses1[k] for k in names], dtype=float)
    caches = _pose_caches(world, T0, T1, tag)
    return _segment_contacts(world, entries, cores, caches, (T0, T1), max_distance, limit,
                             need)


def swept_contacts_along(
    world: SweptWorld,
    poses: np.ndarray,
    segments: Sequence[tuple[int, int]],
    max_distance: float,
    links: Sequence[str],
    limits: Sequence[int | None],
    needs: Sequence[tuple[bool, bool]],
) -> list[list[SweptContact]]:
    """:func:`swept_contacts` of many segments of one pose stack: segment k moves ``links``
    from ``poses[a]`` to ``poses[b]`` for ``(a, b) = segments[k]`` (poses: (n, len(links),
    4, 4) world link poses, in the order of ``links``), with ``limits[k]`` and ``needs[k]``.

    Every pose's core points and projection ranges are placed once, in one product, and each
    segment then measured as :func:`swept_contacts` measures it: the contacts are its.
    """
    placed = _placed_stack(world, poses, links)
    if placed is None:
        return [[] for _ in segments]
    entries, cores, T, points, lo, hi = placed
    version = world.obstacles.version
    caches = [_PoseCache(b"", version, points[k], lo[k], hi[k]) for k in range(len(T))]
    return [_segment_contacts(world, entries, cores, (caches[a], caches[b]), (T[a], T[b]),
                              max_distance, limit, need)
            for (a, b), limit, need in zip(segments, limits, needs, strict=True)]


def obstacles_near(world: SweptWorld, poses: np.ndarray, links: Sequence[str],
                   margin: float) -> np.ndarray:
    """(n,) False where no link shape of ``links`` at ``poses[t]`` ((n, len(links), 4, 4)
    world link poses) can be within ``margin`` [m] of an obstacle piece: the swept rows' first
    filter (:func:`casplan.collision.swept_bounds.swept_candidates`) at each pose alone."""
    placed = _placed_stack(world, poses, links)
    if placed is None:
        return np.zeros(len(poses), dtype=bool)
    _, cores, _, _, lo, hi = placed
    _, index, o_lo, o_hi = world.obstacles.frames()
    reach = cores.reach.reshape(-1)
    return np.array([swept_candidates(lo[t], hi[t], world.obstacle_lo, world.obstacle_hi, index,
                                      o_lo, o_hi, reach, float(margin))[0].size > 0
                     for t in range(len(lo))], dtype=bool)


def _placed_stack(world: SweptWorld, poses: np.ndarray, links: Sequence[str]) -> tuple | None:
    """(entries, cores, T (n, E, 4, 4), world core points (n, E, 3, N), their smallest and
    largest projections (n, E, u) on the obstacles' axes) of the link shapes of ``links``
    facing obstacles, at each pose of ``poses`` (n, len(links), 4, 4); None when there are no
    such shapes or no obstacles."""
    if not world.obstacle_entries:
        return None
    entries, names, _, cores = _selection(world, world.selected(links))
    if not entries:
        return None
    position = {k: i for i, k in enumerate(links)}
    T = np.ascontiguousarray(poses[:, [position[k] for k in names]], dtype=float)
    return (entries, cores, T, *placed_cores(T, cores, world.obstacles.frames()[0]))


def placed_cores(T: np.ndarray, cores: _Cores, axes: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(world core points (n, E, 3, N), their smallest and largest projections (n, E, u) on
    ``axes`` (u, 3)) of the link shapes of ``cores`` at the link poses ``T`` (n, E, 4, 4):
    :func:`casplan.collision.swept_bounds.place_cores`."""
    n, (E, _, N), u = len(T), cores.points.shape, len(axes)
    points, lo, hi = np.empty((n, E, 3, N)), np.empty((n, E, u)), np.empty((n, E, u))
    place_cores(np.ascontiguousarray(T, dtype=float), cores.points, cores.counts_array,
                np.ascontiguousarray(axes, dtype=float), points, lo, hi)
    return points, lo, hi


def _segment_contacts(
    world: SweptWorld,
    entries: list[LinkEntry],
    cores: _Cores,
    caches: tuple[_PoseCache, _PoseCache],
    T: tuple[np.ndarray, np.ndarray],
    max_distance: float,
    limit: int | None,
    need: tuple[bool, bool],
) -> list[SweptContact]:
    """The swept contacts of the link shapes ``entries`` between their link poses T (E, 4,
    4 each): see :func:`swept_contacts`."""
    T0, T1 = T
    I, J, low = _candidates(world, (T0, T1), cores, caches, max_distance)
    first, second = caches
    clouds: dict[int, Cloud] = {}
    found: list[SweptContact] = []
    if world.swept.compiled and I.size:
        found, rest = _measured(world, entries, cores, caches, (T0, T1), (I, J, low),
                                max_distance, need, limit)
        I, J, low = I[rest], J[rest], low[rest]

    def measure(pair: tuple[int, int]) -> SweptContact | None:
        i, row = pair
        cloud = clouds.get(i)
        if cloud is None:
            size, shape = cores.counts[i], entries[i].shape
            assert first.points is not None and second.points is not None  # placed above
            cloud = clouds[i] = Cloud(first.points[i, :, :size], second.points[i, :, :size],
                                      shape.inflate, shape.shape.excess)
        return _pair_contact(world, entries[i], cloud, (T0[i], T1[i]), caches, max_distance,
                             row, need)

    pairs = zip(low.tolist(), zip(I.tolist(), J.tolist(), strict=True), strict=True)
    return completed(found, pairs, measure, limit)


def completed(found: list[M], pairs: Iterable[tuple[float, P]],
              measure: Callable[[P], M | None], limit: int | None) -> list[M]:
    """The compiled pass's contacts ``found`` and those ``measure`` gives of the other
    candidate ``pairs`` (lower bound, pair): the ``limit`` closest (all when None), as
    :func:`nearest` over every pair would give them."""
    if not found:
        return nearest(pairs, measure, limit)
    found = found + [m for _, pair in pairs if (m := measure(pair)) is not None]
    if limit is not None and len(found) > limit:
        found = sorted(found, key=lambda c: c.distance)[:limit]
    return found


def obstacle_cores(world: SweptWorld) -> PieceCores:
    """The obstacle pieces' world cores for the compiled passes, rebuilt when the obstacles'
    version changes."""
    pieces = world.swept.pieces
    if pieces is None or pieces.version != world.obstacles.version:
        pieces = world.swept.pieces = piece_cores(world.obstacle_entries,
                                                  world.obstacles.version)
    return pieces


def _measured(
    world: SweptWorld,
    entries: list[LinkEntry],
    cores: _Cores,
    caches: tuple[_PoseCache, _PoseCache],
    T: tuple[np.ndarray, np.ndarray],
    pairs: tuple[np.ndarray, np.ndarray, np.ndarray],
    max_distance: float,
    need: tuple[bool, bool],
    limit: int | None,
) -> tuple[list[SweptContact], np.ndarray]:
    """The contacts of the candidate pairs that the compiled pass measures
    (:func:`casplan.collision.swept_compiled.measure_pairs`; with a ``limit``, those that can
    be among the ``limit`` closest), and the indices of the others (touching cores, a core that
    is not exact), which FCL measures."""
    pieces = obstacle_cores(world)
    I, J, low = pairs
    values, status = np.empty((I.size, FIELDS)), np.empty(I.size, np.int64)
    assert caches[0].points is not None and caches[1].points is not None  # placed
    measure_pairs(caches[0].points, caches[1].points, cores.counts_array, cores.inflate,
                  cores.exact, T[0], T[1], I, J, pieces.kind, pieces.points, pieces.first,
                  pieces.count, pieces.radius, pieces.cylinder, float(max_distance), need[0],
                  need[1], low, limit or 0, values, status)
    near = np.flatnonzero(status == NEAR)
    world.swept.stats["compiled"] += near.size
    found, obstacles = [], world.obstacle_entries
    for i, j, v, row in zip(I[near].tolist(), J[near].tolist(), values[near],
                            values[near].tolist(), strict=True):
        shape, piece = entries[i].shape, obstacles[j]
        ends = (row[17] if need[0] else None, row[18] if need[1] else None)
        found.append(SweptContact(shape.link, shape.index, piece.obstacle.name, piece.index,
                                  row[0], v[1:4], v[4:7], v[7:10], v[10:13], v[13:16], row[16],
                                  *ends))
    return found, np.flatnonzero(status == ASK_FCL)


def _candidates(
    world: SweptWorld,
    T: tuple[np.ndarray, np.ndarray],
    cores: _Cores,
    caches: tuple[_PoseCache, _PoseCache],
    max_distance: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(shapes, pieces, bounds) of the pairs that the exact projection bounds do not rule out,
    shape-major, with the pairs' lower bounds on the swept distance (−inf where the boxes
    overlap).

    For every shape and piece: the gap of the swept core points' world AABB to the piece's,
    and the largest gap of their projections on the piece box's axes
    (:func:`casplan.collision.swept_bounds.swept_candidates`).
    """
    axes, index, o_lo, o_hi = world.obstacles.frames()
    first, second = caches
    _, lo0, hi0 = first.place(T[0], cores, axes)
    _, lo1, hi1 = second.place(T[1], cores, axes)
    return swept_candidates(np.minimum(lo0, lo1), np.maximum(hi0, hi1), world.obstacle_lo,
                            world.obstacle_hi, index, o_lo, o_hi, cores.reach.reshape(-1),
                            float(max_distance))
