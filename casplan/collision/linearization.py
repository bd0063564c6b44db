"""The collision term's rows: signed distances linearized at each iterate, in fixed slots.

Each row is the hinge residual r = d_safe − d (a cost coeff·max(0, r), or a constraint r ≤ 0)
with d linearized at the current trajectory:

- discrete, link a vs obstacle:   ∂r/∂q_t = nᵀ J_a(p_a)                    (n from a to b)
- discrete, link a vs link b:     ∂r/∂q_t = nᵀ (J_a(p_a) − J_b(p_b))
- swept over (t, t+gap):          ∂r/∂q_t = (1 − α) nᵀ J_a,t(p₀)
                                  ∂r/∂q_{t+gap} = α nᵀ J_a,t+gap(p₁)
- swept self pair (a in b's frame, :mod:`casplan.collision.swept_self`):
                                  ∂r/∂q_t = (1 − α) nᵀ (J_a,t(p₀) − J_b,t(p₀)), likewise at t+gap

Rows live in slots of fixed size (``max_contacts`` per step or segment: the closest contacts,
ordered by pair so a row keeps its pair while the set is unchanged), so the Jacobian pattern
never changes; an unused slot has r = −1 m and a zero gradient.
Discrete rows at fixed waypoints are skipped, and a swept segment next to a fixed endpoint has
its margin clipped to that endpoint's own clearance (it cannot do better there).

With ``sagitta_margin`` (off by default) a swept row's margin is widened by its link's sagitta
on its piece at the point evaluated (:mod:`casplan.collision.sagitta`), with that term's exact
gradient.
A segment swept in pieces (``max_sweep_step``, see :mod:`casplan.collision.segments`) has its
piece count taken from a per-solve reference trajectory (:class:`~casplan.blocks.EvalOptions`),
not from the point evaluated: the rows are then one function of x for the whole solve, without
jumps where the count would change.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from types import SimpleNamespace
from typing import TYPE_CHECKING

import numpy as np

from casplan.blocks import DEFAULT_OPTIONS, BlockSource, EvalOptions
from casplan.collision.gradients import RowGradients
from casplan.collision.kinematics import LinkJacobians
from casplan.collision.pairs import Contact, link_boxes
from casplan.collision.sagitta import PieceSagittas
from casplan.collision.segments import (
    SegmentPoses,
    arc_pieces,
    sagittas,
    shape_corners,
)
from casplan.collision.swept import SweptContact
from casplan.collision.swept_self import SweptSelfContact

if TYPE_CHECKING:
    from casplan.collision.context import CollisionContext
    from casplan.collision.world import CollisionWorld
    from casplan.sqp.model import RowKind

DEFAULT_SELF_MARGIN = 0.01
"""Self-collision margin cap [m]: fixed start/goal postures often have links ~2 cm apart."""

SELF_QUERY_EXTRA = 0.03
"""Self pairs farther than their margin plus this [m] are not reported (the obstacles' query
reaches 4 cm past their margin): self pairs sit close, and most are far from mattering.
Measured: see :mod:`casplan.bench.settings`."""
SELF_NEAR_SLACK = 1e-9
"""[m] added to the self query when the waypoints' self pairs are bounded all at once (their
box centres computed in another order than the query's, so a pair at the bound by rounding is
not missed): a waypoint none of whose pairs is within it skips its query, which would find
none."""
UNUSED = -1.0
"""Residual of an unused slot [m]: far from active, so its hinge stays at zero."""


@dataclass(frozen=True)
class Slots:
    """A run of slots: ``count`` rows for one waypoint (discrete) or one segment (swept)."""

    kind: str  # "obstacle", "self" (discrete), "swept" or "self_swept" (segments)
    step: int
    step1: int  # the segment's second waypoint (== step for discrete)
    margin: float
    count: int
    first_row: int
    fixed0: bool = False
    fixed1: bool = False

    @property
    def swept(self) -> bool:
        """Whether the run's rows belong to a segment (two waypoints) rather than a waypoint."""
        return self.kind in SWEPT_KINDS


SWEPT_KINDS = ("swept", "self_swept")


@dataclass(frozen=True)
class Piece:
    """A swept contact (obstacle or self pair) of sub-segment j (fractions f0 → f1)."""

    contact: SweptContact | SweptSelfContact
    j: int
    f0: float
    f1: float
    last: bool

    @property
    def distance(self) -> float:
        return self.contact.distance


Found = Piece | Contact
"""What fills a slot: a swept piece's contact or a discrete contact."""


@dataclass
class _Discrete:
    """The discrete slots' state through one evaluation.

    Attributes:
        seen: Contacts per (kind, count, configuration bytes): a configuration queried once.
        near: Per waypoint, whether a self pair may be within the self query (None: no self
            slots, every self slot queries).
        left_at: The waypoint of the last query skipped since the last one run: the world's
            link poses are set to it at the end, as that query would have left them.
    """

    seen: dict[tuple[str, int, bytes], list[Contact]]
    near: np.ndarray | None
    left_at: int | None = None


def _margin(s: Slots, found: Found, extra: float = 0.0) -> float:
    """The slot's margin (+ ``extra``, the piece's sagitta), clipped next to a fixed endpoint
    to that endpoint's clearance."""
    margin = s.margin + extra
    if isinstance(found, Piece):
        d0, d1 = found.contact.distance0, found.contact.distance1
        if s.fixed0 and found.j == 0 and d0 is not None:
            margin = min(margin, d0)
        if s.fixed1 and found.last and d1 is not None:
            margin = min(margin, d1)
    return margin


def _pair_key(c: Found) -> tuple:
    """A stable order of contacts by pair, so a row keeps its pair while the set is unchanged."""
    if isinstance(c, Piece):
        x = c.contact
        if isinstance(x, SweptSelfContact):
            return (x.link, x.shape, x.other, x.other_shape, c.j)
        return (x.link, x.shape, x.obstacle, x.obstacle_shape, c.j)
    return (c.link_a, c.shape_a, c.name_b, c.shape_b)


def _keep(found: list, count: int) -> list:  # list[Piece] or list[Contact]
    """The ``count`` closest contacts, ordered by pair."""
    if len(found) > count:
        found = sorted(found, key=lambda c: c.distance)[:count]
    return sorted(found, key=_pair_key)


class CollisionBlock:
    """Rows of one collision term (see the module docstring).

    Args:
        world: The problem's CollisionWorld (shared by every collision term).
        jacobians: Poses and pose derivatives of the moving collision links.
        p_value: The kinematics' parameter values.
        slots: The slot runs, in row order.
        group: The term's group id; kind: its RowKind; weights: one per row.
        n_dof: DOFs per waypoint.
        query_distance: Contacts farther than this are not reported [m].
        max_sweep_step: The term's largest joint step per swept piece [rad or m].
        pair_links: Only pairs of these links (self pairs: both of them); None: every pair of
            a moving link.
        max_sweep_deviation: The term's largest sagitta per swept piece [m] (see
            :mod:`casplan.collision.segments`).
        self_query: Self pairs farther than this are not reported [m] (default: the query).
        sagitta: Widen every swept row's margin by its link's sagitta on its piece at the point
            evaluated (:mod:`casplan.collision.sagitta`).
    """

    source = BlockSource.COLLISION

    def __init__(self, world: CollisionWorld, jacobians: LinkJacobians, p_value: np.ndarray,
                 slots: list[Slots], group: int, kind: int, weights: np.ndarray, n_dof: int,
                 query_distance: float, max_sweep_step: float = math.inf,
                 pair_links: tuple[str, ...] | None = None,
                 max_sweep_deviation: float = math.inf, self_query: float | None = None,
                 sagitta: bool = False) -> None:
        self.world, self.jacobians, self.p_value = world, jacobians, np.asarray(p_value, float)
        self.pair_links = pair_links
        self.slots, self.n_dof, self.query = tuple(slots), n_dof, query_distance
        self.self_query = query_distance if self_query is None else self_query
        self.sagitta = sagitta
        self._corner_cache: np.ndarray | None = None
        self.max_sweep_step, self.max_sweep_deviation = max_sweep_step, max_sweep_deviation
        self._arcs: tuple[bytes, list[int]] | None = None
        self.n_rows = sum(s.count for s in slots)
        self.kinds = np.full(self.n_rows, kind, dtype=np.int64)
        self.groups = np.full(self.n_rows, group, dtype=np.int64)
        self.weights = np.asarray(weights, float)
        self.labels = tuple(
            f"t={s.step}{f'-{s.step1}' if s.swept else ''} {s.kind} {k}"
            for s in slots for k in range(s.count))
        self.jac_rows, self.jac_cols = self._pattern()
        self.last_contacts: list[list] = [[] for _ in slots]
        """The contacts of every slot run at the last evaluation (for reports and the viewer)."""
        self.seconds = 0.0
        """Seconds spent in :meth:`evaluate` so far (the solve's time split reads it)."""

    def _pattern(self) -> tuple[np.ndarray, np.ndarray]:
        n, rows, cols = self.n_dof, [], []
        for s in self.slots:
            steps = [s.step, s.step1] if s.swept else [s.step]
            block_cols = np.concatenate([np.arange(t * n, (t + 1) * n) for t in steps])
            for k in range(s.count):
                rows.append(np.full(block_cols.size, s.first_row + k))
                cols.append(block_cols)
        if not rows:
            return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
        return np.concatenate(rows).astype(np.int64), np.concatenate(cols).astype(np.int64)

    def sweep_step(self, options: EvalOptions) -> float:
        """The largest joint step per swept piece of an evaluation [rad or m]."""
        if options.max_sweep_step is None:
            return self.max_sweep_step
        return min(self.max_sweep_step, options.max_sweep_step)

    def arc_pieces(self, reference: np.ndarray, segments: list[tuple[int, int]]
                   ) -> list[int] | None:
        """The least pieces per segment by the sagitta rule on the reference (cached for it)."""
        if not math.isfinite(self.max_sweep_deviation) or not self.jacobians.links:
            return None
        key = reference.tobytes() + np.array(segments, dtype=np.int64).tobytes()
        if self._arcs is not None and self._arcs[0] == key:
            return self._arcs[1]
        corners = self._corners()
        middle = np.array([(reference[t] + reference[t1]) / 2.0 for t, t1 in segments])
        poses = self.jacobians.poses_many(reference, self.p_value)
        mid_poses = self.jacobians.poses_many(middle, self.p_value)
        pieces = arc_pieces(sagittas(poses, mid_poses, segments, corners),
                            self.max_sweep_deviation)
        self._arcs = (key, pieces)
        return pieces

    def _corners(self) -> np.ndarray:
        """The 8 corners of a box around each moving link's shapes, in its link frame (its
        points' deviation from their chords is largest at one of them)."""
        if self._corner_cache is None:
            boxes = []
            for link in self.jacobians.links:
                c, h = link_boxes(self.world.shapes[link])
                lo, hi = (c - h).min(axis=0), (c + h).max(axis=0)
                boxes.append((((lo + hi) / 2)[None], ((hi - lo) / 2)[None]))
            self._corner_cache = shape_corners(boxes)
        return self._corner_cache

    def evaluate(self, x: np.ndarray, options: EvalOptions = DEFAULT_OPTIONS
                 ) -> tuple[np.ndarray, np.ndarray]:
        """Hinge residuals and their Jacobian entries at the trajectory x."""
        t0 = time.perf_counter()
        try:
            return self._evaluate(x, options)
        finally:
            self.seconds += time.perf_counter() - t0

    def _evaluate(self, x: np.ndarray, options: EvalOptions) -> tuple[np.ndarray, np.ndarray]:
        X = np.asarray(x, float).reshape(-1, self.n_dof)
        T, dT = self.jacobians.evaluate(X, self.p_value)
        pairs = list(dict.fromkeys((s.step, s.step1) for s in self.slots if s.swept))
        run_of = {i: pairs.index((s.step, s.step1)) for i, s in enumerate(self.slots)
                  if s.swept}
        reference = X if options.sweep_reference is None else np.asarray(
            options.sweep_reference, float).reshape(X.shape)
        segments = SegmentPoses(self.jacobians, X, T, dT, pairs, self.p_value,
                                self.sweep_step(options), reference,
                                self.arc_pieces(reference, pairs)) if pairs else None
        bulge = PieceSagittas(self.jacobians, X, segments, pairs, self.p_value,
                              self._corners()) if segments is not None and self.sagitta else None
        values = np.full(self.n_rows, UNUSED)
        jac = np.zeros(self.jac_rows.size)
        rows = RowGradients(self.n_dof)
        entry = 0
        discrete = _Discrete({}, self._self_near(T))
        swept = {} if segments is None else self._swept_pieces(segments, run_of)
        for i, s in enumerate(self.slots):
            width = self.n_dof * (2 if s.swept else 1)
            found: list[Found] = (list(swept[i]) if s.swept
                                  else self._contacts_once(s, T, X, discrete))
            self.last_contacts[i] = found
            for k, contact in enumerate(found):
                extra, links = self._bulge(contact, bulge, run_of.get(i))
                margin = _margin(s, contact, extra)
                values[s.first_row + k] = margin - contact.distance
                start = entry + k * width
                self._request(rows, start, s, contact, dT, segments, run_of.get(i))
                if links and margin == s.margin + extra:  # not clipped to a fixed endpoint
                    assert bulge is not None and isinstance(contact, Piece)
                    run = run_of[i]
                    for link in links:
                        jac[start : start + width] += bulge.gradient(run, contact.j, link,
                                                                     self.n_dof)
            entry += s.count * width
        if discrete.left_at is not None:  # the world's poses as the skipped query leaves them
            self.world.set_link_poses(self._poses(T, discrete.left_at))
        rows.apply(jac)
        return values, jac

    def _self_near(self, T: np.ndarray) -> np.ndarray | None:
        """(n_steps,) False at the waypoints where no self pair can be within the self query
        (:meth:`CollisionWorld.self_pairs_near`, with :data:`SELF_NEAR_SLACK`); None without
        self slots."""
        if not any(s.kind == "self" for s in self.slots):
            return None
        within = self.pair_links is not None
        return self.world.self_pairs_near(T, self.jacobians.links,
                                          self.self_query + SELF_NEAR_SLACK,
                                          self.pair_links if within else self.jacobians.links,
                                          within)

    def _bulge(self, contact: Found, bulge: PieceSagittas | None, run: int | None
               ) -> tuple[float, list[int | None]]:
        """(sagitta added to a swept row's margin [m], the link indices it comes from)."""
        if bulge is None or run is None or not isinstance(contact, Piece):
            return 0.0, []
        x = contact.contact
        names = [x.link, x.other] if isinstance(x, SweptSelfContact) else [x.link]
        links = [self.jacobians.index.get(name) for name in names]
        return sum(bulge.value(run, contact.j, k) for k in links), links

    def _swept_pieces(self, segments: SegmentPoses, run_of: dict[int, int]
                      ) -> dict[int, list[Piece]]:
        """Swept slot → the swept contacts of every sub-segment of its segment: the closest,
        ordered by pair. The sub-segments' poses are stacked once; the obstacle slots
        ("swept") ask :meth:`CollisionWorld.swept_contacts_along` and the self slots
        ("self_swept") :meth:`CollisionWorld.swept_self_contacts_along`, each in one pass."""
        poses: list[np.ndarray] = []
        index: dict[tuple, int] = {}

        def pose(run: int, j: int) -> int:
            fs, (t, t1) = segments.fractions[run], segments.segments[run]
            key = ("step", t) if j == 0 else ("step", t1) if j == len(fs) - 1 else (run, j)
            if key not in index:
                index[key] = len(poses)
                poses.append(segments.at(run, j)[0])
            return index[key]

        asks: dict[str, tuple[list, list, list, list]] = {k: ([], [], [], [])
                                                           for k in SWEPT_KINDS}
        for i, s in enumerate(self.slots):
            if not s.swept:
                continue
            asked, pairs, limits, needs = asks[s.kind]
            fs = segments.fractions[run_of[i]]
            for j in range(len(fs) - 1):
                last = j == len(fs) - 2
                asked.append((i, j, last))
                pairs.append((pose(run_of[i], j), pose(run_of[i], j + 1)))
                limits.append(s.count)
                needs.append((s.fixed0 and j == 0, s.fixed1 and last))
        stack = np.array(poses)
        found: dict[int, list[Piece]] = {}
        for kind, (asked, pairs, limits, needs) in asks.items():
            if not asked:
                continue
            along = (self.world.swept_contacts_along if kind == "swept"
                     else self.world.swept_self_contacts_along)
            query = self.query if kind == "swept" else self.self_query
            results: list[list] = along(stack, pairs, query, self.jacobians.links, limits,
                                        needs)
            for (i, j, last), pieces in zip(asked, results, strict=True):
                fs = segments.fractions[run_of[i]]
                found.setdefault(i, []).extend(Piece(c, j, float(fs[j]), float(fs[j + 1]),
                                                     last) for c in pieces)
        return {i: _keep(found.get(i, []), self.slots[i].count)
                for i, s in enumerate(self.slots) if s.swept}

    def _poses(self, T: np.ndarray, step: int) -> dict[str, np.ndarray]:
        return {link: T[step, i] for i, link in enumerate(self.jacobians.links)}

    def _contacts_once(self, s: Slots, T: np.ndarray, X: np.ndarray,
                       discrete: _Discrete) -> list[Found]:
        """:meth:`_contacts` of a waypoint, reused for a later waypoint at the same
        configuration (a stationary trajectory queries the world once, not once per step);
        none, unqueried, for a self slot at a waypoint whose self pairs are all far."""
        key = (s.kind, s.count, X[s.step].tobytes())
        seen = discrete.seen
        if key not in seen:
            near = discrete.near
            if s.kind == "self" and near is not None and not near[s.step]:
                seen[key], discrete.left_at = [], s.step
            else:
                seen[key], discrete.left_at = self._contacts(s, T), None
        return list(seen[key])

    def _contacts(self, s: Slots, T: np.ndarray) -> list[Contact]:
        """Discrete contacts of a waypoint: obstacle pairs or self pairs, as the slot says."""
        self.world.set_link_poses(self._poses(T, s.step))
        within = self.pair_links is not None
        query = self.self_query if s.kind == "self" else self.query
        found = self.world.contacts(query, self_collision=s.kind == "self",
                                    obstacles=s.kind == "obstacle", within=within,
                                    links=self.pair_links if within else self.jacobians.links)
        return _keep(found, s.count)

    def _point(self, rows: RowGradients, normal: np.ndarray, dT: np.ndarray, link: str,
               point_local: np.ndarray) -> int | None:
        """The point term of a link point at one pose (dT (n_links, 3, 4, n_dof)); None for a
        link that does not move with the group."""
        index = self.jacobians.index.get(link)
        return None if index is None else rows.point(normal, dT[index], point_local)

    def _request(self, rows: RowGradients, start: int, s: Slots, c: Found, dT: np.ndarray,
                 segments: SegmentPoses | None, run: int | None) -> None:
        """Register the terms of one row's gradient (:mod:`casplan.collision.gradients`)."""
        if isinstance(c, Piece):
            assert segments is not None and run is not None
            x = c.contact
            T0, dT0 = segments.at(run, c.j)
            T1, dT1 = segments.at(run, c.j + 1)
            if isinstance(x, SweptSelfContact):  # (B n)ᵀ (J_a(p) − J_b(p)) at each pose
                n0 = self._other_rotation(x, T0) @ x.normal
                n1 = self._other_rotation(x, T1) @ x.normal
                rows.swept(start, (self._point(rows, n0, dT0, x.link, x.p0_a),
                                   self._point(rows, n1, dT1, x.link, x.p1_a)), x.alpha, c.f0,
                           c.f1)
                rows.swept(start, (self._point(rows, n0, dT0, x.other, x.p0_b),
                                   self._point(rows, n1, dT1, x.other, x.p1_b)), x.alpha,
                           c.f0, c.f1, sign=-1.0)
            else:
                rows.swept(start, (self._point(rows, x.normal, dT0, x.link, x.p0_local),
                                   self._point(rows, x.normal, dT1, x.link, x.p1_local)),
                           x.alpha, c.f0, c.f1)
            return
        item = self._point(rows, c.normal, dT[s.step], c.link_a, c.point_a_local)
        if item is not None:
            rows.add(start, item, 1.0)
        if c.is_self:
            assert c.point_b_local is not None  # a self pair's
            item = self._point(rows, c.normal, dT[s.step], c.name_b, c.point_b_local)
            if item is not None:
                rows.add(start, item, -1.0)

    def _other_rotation(self, x: SweptSelfContact, T: np.ndarray) -> np.ndarray:
        """The world rotation of a swept self pair's link b at a pose (T of the moving links;
        a link that does not move keeps the world's pose)."""
        index = self.jacobians.index.get(x.other)
        return (T[index] if index is not None else self.world.link_poses[x.other])[:3, :3]


def _slots(params: SimpleNamespace, fixed: frozenset[int]) -> list[Slots]:
    """The slot runs of a collision term: swept segments or discrete waypoints, then self pairs
    at the free waypoints; with ``stride`` s only every s-th of them from ``first_step``."""
    first, last, K = params.first_step, params.last_step, params.max_contacts
    margins = np.asarray(params.dist_pen, float)
    self_margin = (min(DEFAULT_SELF_MARGIN, float(margins.min()))
                   if params.self_collision and params.self_dist_pen is None
                   else params.self_dist_pen)
    slots: list[Slots] = []

    def add(kind: str, t: int, t1: int, margin: float, **flags: bool) -> None:
        first_row = sum(s.count for s in slots)
        slots.append(Slots(kind, t, t1, float(margin), K, first_row, **flags))

    steps = [t for t in range(first, last + 1, params.stride) if t not in fixed]
    if params.continuous:
        for t in range(first, last - params.gap + 1, params.stride):
            t1 = t + params.gap
            if t in fixed and t1 in fixed:
                continue
            add("swept", t, t1, margins[t - first], fixed0=t in fixed, fixed1=t1 in fixed)
    else:
        for t in steps:
            add("obstacle", t, t, margins[t - first])
    if params.self_collision and params.continuous and params.self_continuous:
        for t in range(first, last - params.gap + 1):
            t1 = t + params.gap
            if t in fixed and t1 in fixed:
                continue
            add("self_swept", t, t1, self_margin, fixed0=t in fixed, fixed1=t1 in fixed)
    elif params.self_collision:
        for t in steps:
            add("self", t, t, self_margin)
    return slots


def _weights(slots: list[Slots], coeffs: np.ndarray, first: int) -> np.ndarray:
    if not slots:
        return np.zeros(0)
    return np.concatenate([np.full(s.count, coeffs[s.step - first]) for s in slots])


def build_collision_block(params: SimpleNamespace, context: CollisionContext, group: int,
                          kind: RowKind, fixed_steps: frozenset[int]) -> CollisionBlock:
    """The rows of one collision term (see the module docstring).

    Args:
        params: The term's expanded parameters (``coeffs``, ``dist_pen`` per timestep …).
        context: The problem's collision context (world and link Jacobians, built once).
        group: The term's group id; kind: the RowKind of its rows.
        fixed_steps: Waypoints pinned by bounds or linear equalities (skipped or clipped).
    """
    slots = _slots(params, fixed_steps)
    weights = _weights(slots, np.asarray(params.coeffs, float), params.first_step)
    margins = [s.margin for s in slots] or [0.0]
    query = params.query_distance or max(float(np.max(params.dist_pen)) + 0.04, max(margins))
    links = None if params.links is None else tuple(params.links)
    jacobians = context.jacobians if links is None else context.jacobians_of(links)
    selfs = [s.margin for s in slots if s.kind in ("self", "self_swept")]
    self_query = params.query_distance or (max(selfs) + SELF_QUERY_EXTRA if selfs else query)
    return CollisionBlock(context.world, jacobians, context.params, slots, group,
                          int(kind), weights, context.kinematics.n_dof, query,
                          params.max_sweep_step, links, params.max_sweep_deviation, self_query,
                          params.sagitta_margin)
