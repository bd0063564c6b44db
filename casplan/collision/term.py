"""The collision term's rows: signed distances linearized at each iterate, in fixed slots.

Each row is the hinge residual r = d_safe − d (a cost coeff·max(0, r), or a constraint r ≤ 0)
with d linearized at the current trajectory:

- discrete, link a vs obstacle:   ∂r/∂q_t = nᵀ J_a(p_a)                    (n from a to b)
- discrete, link a vs link b:     ∂r/∂q_t = nᵀ (J_a(p_a) − J_b(p_b))
- swept over (t, t+gap):          ∂r/∂q_t = (1 − α) nᵀ J_a,t(p₀)
                                  ∂r/∂q_{t+gap} = α nᵀ J_a,t+gap(p₁)

Rows live in slots of fixed size (``max_contacts`` per step or segment: the closest contacts,
ordered by pair so a row keeps its pair while the set is unchanged), so the Jacobian pattern
never changes; an unused slot has r = −1 m and a zero gradient.
Discrete rows at fixed waypoints are skipped, and a swept segment next to a fixed endpoint has
its margin clipped to that endpoint's own clearance (it cannot do better there).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from casplan.collision.kinematics import LinkJacobians, point_jacobian
from casplan.collision.sweep import SegmentPoses, combine_gradient

UNUSED = -1.0
"""Residual of an unused slot [m]: far from active, so its hinge stays at zero."""


@dataclass(frozen=True)
class Slots:
    """A run of slots: ``count`` rows for one waypoint (discrete) or one segment (swept)."""

    kind: str  # "obstacle", "self" or "swept"
    step: int
    step1: int  # the segment's second waypoint (== step for discrete)
    margin: float
    count: int
    first_row: int
    fixed0: bool = False
    fixed1: bool = False


@dataclass(frozen=True)
class Piece:
    """A swept contact of sub-segment j (fractions f0 → f1) of a segment."""

    contact: object
    j: int
    f0: float
    f1: float
    last: bool

    @property
    def distance(self) -> float:
        return self.contact.distance


def _margin(s: Slots, found) -> float:
    """The slot's margin, clipped next to a fixed endpoint to that endpoint's clearance."""
    margin = s.margin
    if isinstance(found, Piece):
        if s.fixed0 and found.j == 0:
            margin = min(margin, found.contact.distance0)
        if s.fixed1 and found.last:
            margin = min(margin, found.contact.distance1)
    return margin


def _pair_key(c) -> tuple:
    """A stable order of contacts by pair, so a row keeps its pair while the set is unchanged."""
    if isinstance(c, Piece):
        x = c.contact
        return (x.link, x.shape, x.obstacle, x.obstacle_shape, c.j)
    return (c.link_a, c.shape_a, c.name_b, c.shape_b)


def _keep(found: list, count: int) -> list:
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
    """

    def __init__(self, world, jacobians: LinkJacobians, p_value: np.ndarray, slots: list[Slots],
                 group: int, kind: int, weights: np.ndarray, n_dof: int,
                 query_distance: float, max_sweep_step: float = math.inf) -> None:
        self.world, self.jacobians, self.p_value = world, jacobians, np.asarray(p_value, float)
        self.slots, self.n_dof, self.query = slots, n_dof, query_distance
        self.max_sweep_step = max_sweep_step
        self.n_rows = sum(s.count for s in slots)
        self.kinds = np.full(self.n_rows, kind, dtype=np.int64)
        self.groups = np.full(self.n_rows, group, dtype=np.int64)
        self.weights = np.asarray(weights, float)
        self.labels = tuple(
            f"t={s.step}{'' if s.kind != 'swept' else f'-{s.step1}'} {s.kind} {k}"
            for s in slots for k in range(s.count))
        self.jac_rows, self.jac_cols = self._pattern()
        self.last_contacts: list[list] = [[] for _ in slots]

    def _pattern(self) -> tuple[np.ndarray, np.ndarray]:
        n, rows, cols = self.n_dof, [], []
        for s in self.slots:
            steps = [s.step] if s.kind != "swept" else [s.step, s.step1]
            block_cols = np.concatenate([np.arange(t * n, (t + 1) * n) for t in steps])
            for k in range(s.count):
                rows.append(np.full(block_cols.size, s.first_row + k))
                cols.append(block_cols)
        if not rows:
            return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
        return np.concatenate(rows).astype(np.int64), np.concatenate(cols).astype(np.int64)

    def evaluate(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Hinge residuals and their Jacobian entries at the trajectory x."""
        X = np.asarray(x, float).reshape(-1, self.n_dof)
        T, dT = self.jacobians.evaluate(X, self.p_value)
        runs = [i for i, s in enumerate(self.slots) if s.kind == "swept"]
        segments = SegmentPoses(self.jacobians, X, T, dT,
                                [(self.slots[i].step, self.slots[i].step1) for i in runs],
                                self.p_value, self.max_sweep_step) if runs else None
        run_of = {i: k for k, i in enumerate(runs)}
        values = np.full(self.n_rows, UNUSED)
        jac = np.zeros(self.jac_rows.size)
        entry = 0
        for i, s in enumerate(self.slots):
            width = self.n_dof * (2 if s.kind == "swept" else 1)
            if s.kind == "swept":
                found = self._swept_pieces(s, segments, run_of[i])
            else:
                found = self._contacts(s, T)
            self.last_contacts[i] = found
            for k, contact in enumerate(found):
                values[s.first_row + k] = _margin(s, contact) - contact.distance
                start = entry + k * width
                jac[start : start + width] = self._gradient(s, contact, dT, segments,
                                                            run_of.get(i))
            entry += s.count * width
        return values, jac

    def _swept_pieces(self, s: Slots, segments: SegmentPoses, run: int) -> list[Piece]:
        """Swept contacts of every sub-segment of a segment: the closest, ordered by pair."""
        fs, links, found = segments.fractions[run], self.jacobians.links, []
        for j in range(len(fs) - 1):
            T0, T1 = segments.at(run, j)[0], segments.at(run, j + 1)[0]
            pieces = self.world.swept_contacts(
                {k: T0[n] for n, k in enumerate(links)}, {k: T1[n] for n, k in enumerate(links)},
                self.query, links)
            last = j == len(fs) - 2
            found += [Piece(c, j, float(fs[j]), float(fs[j + 1]), last) for c in pieces]
        return _keep(found, s.count)

    def _poses(self, T: np.ndarray, step: int) -> dict[str, np.ndarray]:
        return {link: T[step, i] for i, link in enumerate(self.jacobians.links)}

    def _contacts(self, s: Slots, T: np.ndarray) -> list:
        links = self.jacobians.links
        if s.kind == "swept":
            found = self.world.swept_contacts(self._poses(T, s.step), self._poses(T, s.step1),
                                              self.query, links)
        else:
            self.world.set_link_poses(self._poses(T, s.step))
            found = self.world.contacts(self.query, self_collision=s.kind == "self",
                                        obstacles=s.kind == "obstacle", links=links)
        return _keep(found, s.count)

    def _link_jacobian(self, dT: np.ndarray, step: int, link: str, point_local) -> np.ndarray:
        index = self.jacobians.index.get(link)
        if index is None:  # a link that does not move with the group
            return np.zeros((3, self.n_dof))
        return point_jacobian(dT[step, index], point_local)

    def _gradient(self, s: Slots, c, dT: np.ndarray, segments, run) -> np.ndarray:
        if s.kind == "swept":
            x = c.contact
            dT0 = segments.at(run, c.j)[1]
            dT1 = segments.at(run, c.j + 1)[1]
            g0 = x.normal @ self._link_jacobian(dT0[None], 0, x.link, x.p0_local)
            g1 = x.normal @ self._link_jacobian(dT1[None], 0, x.link, x.p1_local)
            return combine_gradient(x.alpha, c.f0, c.f1, g0, g1)
        grad = c.normal @ self._link_jacobian(dT, s.step, c.link_a, c.point_a_local)
        if c.is_self:
            grad = grad - c.normal @ self._link_jacobian(dT, s.step, c.name_b, c.point_b_local)
        return grad
