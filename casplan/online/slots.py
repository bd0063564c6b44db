"""Filling a collision block's slots from the contacts found, the way the block itself does.

Each slot run (one waypoint, or one segment) has ``count`` rows; its closest ``count``
contacts fill them, ordered by pair (so a row keeps its pair while the set is unchanged), with
the residual r = margin − d and the gradient row of the contact; unused rows keep r = −1 m and a
zero gradient (see :mod:`casplan.collision.linearization`). With one row per run — the online
default — the choice is one vectorized arg-min per run.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from casplan.collision.linearization import UNUSED, Slots


class Found:
    """Contacts found in one evaluation, appended in batches (arrays) or one at a time.

    Args:
        width: Largest gradient width (2 n_dof: a segment's two waypoints).
    """

    __slots__ = ("distance", "grad", "keys", "margin", "names", "point_a", "point_b", "slot",
                 "width")

    def __init__(self, width: int) -> None:
        self.width = width
        self.clear()

    def clear(self) -> None:
        """Forget every contact (the object is reused from one evaluation to the next)."""
        self.slot: list[np.ndarray] = []
        self.distance: list[np.ndarray] = []
        self.margin: list[np.ndarray] = []
        self.grad: list[np.ndarray] = []
        self.point_a: list[np.ndarray] = []
        self.point_b: list[np.ndarray] = []
        self.keys: list[tuple] = []
        self.names: list[tuple[str, str]] = []

    def add(self, slot: np.ndarray, distance: np.ndarray, margin: np.ndarray, grad: np.ndarray,
            point_a: np.ndarray, point_b: np.ndarray, key: tuple, names: tuple[str, str]
            ) -> None:
        """Contacts of one pair at k runs: slot (k,), d (k,), margin (k,), grad (k, w ≤ width),
        witness points (k, 3) on the link and on the other body, the pair's key and names."""
        k = len(slot)
        if k == 0:
            return
        g = grad
        if grad.shape[1] != self.width:
            g = np.zeros((k, self.width))
            g[:, : grad.shape[1]] = grad
        self.slot.append(np.asarray(slot, np.int64))
        self.distance.append(np.asarray(distance, float))
        self.margin.append(np.asarray(margin, float))
        self.grad.append(g)
        self.point_a.append(point_a)
        self.point_b.append(point_b)
        self.keys += [key] * k
        self.names += [names] * k


@dataclass(frozen=True)
class Chosen:
    """The contacts that filled rows at the last evaluation (for reports and the viewer)."""

    slot: np.ndarray
    distance: np.ndarray
    point_a: np.ndarray
    point_b: np.ndarray
    names: tuple[tuple[str, str], ...]


class SlotFiller:
    """Row and Jacobian positions of a block's slot runs, and the filling of them.

    Args:
        slots: The block's slot runs (row order).
        n_dof: DOFs per waypoint.
        n_rows: Rows of the block; n_entries: its Jacobian entries.
    """

    def __init__(self, slots: tuple[Slots, ...], n_dof: int, n_rows: int, n_entries: int) -> None:
        self.slots, self.n_rows, self.n_entries = slots, n_rows, n_entries
        self.first_row = np.array([s.first_row for s in slots], np.int64)
        self.count = np.array([s.count for s in slots], np.int64)
        self.width = np.array([n_dof * (2 if s.kind == "swept" else 1) for s in slots], np.int64)
        self.first_entry = np.concatenate([[0], np.cumsum(self.count * self.width)[:-1]]
                                          ).astype(np.int64) if slots else np.zeros(0, np.int64)
        self.margin = np.array([s.margin for s in slots], float)
        self.single = bool(np.all(self.count == 1))

    def fill(self, found: Found) -> tuple[np.ndarray, np.ndarray, Chosen]:
        """(values, Jacobian entries, the chosen contacts) of the block."""
        values = np.full(self.n_rows, UNUSED)
        jac = np.zeros(self.n_entries)
        if not found.slot:
            empty = np.zeros((0, 3))
            return values, jac, Chosen(np.zeros(0, np.int64), np.zeros(0), empty, empty, ())
        if len(found.slot) == 1:  # one pair (a batch's runs are distinct): no choice to make
            s, d, grad = found.slot[0], found.distance[0], found.grad[0]
            values[self.first_row[s]] = found.margin[0] - d
            w = int(self.width[s[0]])
            jac[self.first_entry[s][:, None] + np.arange(w)] = grad[:, :w]
            return values, jac, Chosen(s, d, found.point_a[0], found.point_b[0],
                                       tuple(found.names))
        slot = np.concatenate(found.slot)
        d = np.concatenate(found.distance)
        direct = self._direct(found, slot)
        if direct is None:
            picks = self._pick(slot, d, found.keys)
            rank = np.zeros(len(picks), np.int64) if self.single else self._rank(slot[picks])
        else:
            picks, rank = direct
        pa, pb = np.concatenate(found.point_a)[picks], np.concatenate(found.point_b)[picks]
        grad, margin = np.concatenate(found.grad)[picks], np.concatenate(found.margin)[picks]
        s, dd = slot[picks], d[picks]
        values[self.first_row[s] + rank] = margin - dd
        for w in np.unique(self.width[s]):
            rows = np.flatnonzero(self.width[s] == w)
            start = self.first_entry[s[rows]] + rank[rows] * w
            jac[start[:, None] + np.arange(w)] = grad[rows, :w]
        names = tuple(found.names[i] for i in picks.tolist())
        return values, jac, Chosen(s, dd, pa, pb, names)

    def _direct(self, found: Found, slot: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """(picks, ranks) without a choice when no run has more contacts than rows and the
        batches were added in pair order (None otherwise)."""
        starts = np.cumsum([0] + [len(s) for s in found.slot])
        batch_keys = [found.keys[i] for i in starts[:-1].tolist()]
        if any(a >= b for a, b in itertools.pairwise(batch_keys)):
            return None
        counts = np.bincount(slot, minlength=len(self.count))
        if np.any(counts > self.count):
            return None
        batch = np.repeat(np.arange(len(found.slot)), np.diff(starts))
        order = np.lexsort((batch, slot))
        ordered = slot[order]
        return order, np.arange(len(order)) - np.searchsorted(ordered, ordered)

    def _pick(self, slot: np.ndarray, d: np.ndarray, keys: list[tuple]) -> np.ndarray:
        """Indices of the contacts kept: per run its ``count`` closest, in pair order."""
        order = np.lexsort((d, slot))
        if self.single:
            first = np.flatnonzero(np.r_[True, slot[order][1:] != slot[order][:-1]])
            return order[first]
        kept: list[int] = []
        sorted_slots = slot[order]
        for run in np.unique(sorted_slots).tolist():
            members = order[sorted_slots == run][: int(self.count[run])]
            kept += sorted(members.tolist(), key=lambda i: keys[i])
        return np.array(kept, np.int64)

    @staticmethod
    def _rank(s: np.ndarray) -> np.ndarray:
        """Position of each kept contact within its run (0, 1, …), runs in kept order."""
        rank = np.zeros(len(s), np.int64)
        for i in range(1, len(s)):
            rank[i] = rank[i - 1] + 1 if s[i] == s[i - 1] else 0
        return rank
