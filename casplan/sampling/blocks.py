"""Blocks of checked pairs that one sphere test skips whole.

A scene from a depth camera is a thousand pieces, and a robot whose base moves turns every link
pair the ACM does not allow into a checked pair (the PR2 planning base, torso and right arm:
~10 000). Testing each pair's bounding spheres costs a few nanoseconds, so those alone took
~0.1 ms a posture. The pairs are therefore laid out in consecutive *blocks* whose two sides each
lie inside a bounding sphere:

- a moving link shape against a cluster of at most :data:`CLUSTER_SIZE` fixed obstacle pieces
  (split at the median of their centres along the axis where they spread most), when the scene
  has at least :data:`CLUSTER_FROM` pieces — fewer, and the pairs form one block never skipped;
- the shapes of one link against those of another (self pairs), each link's shapes inside
  a sphere in its own frame.

The compiled loops (:func:`casplan.sampling.kernel._touching`) skip a block when its two
spheres are the pairs' margin apart: every pair in it is then apart by as much, so the answer
is the same as testing each pair, only sooner. The spheres are extra rows of the solids
(:meth:`casplan.sampling.checker.Solids.with_spheres`), placed with their link like any solid
and never tested for themselves.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

CLUSTER_FROM = 64
"""Obstacle pieces from which they are clustered (fewer: one block of all obstacle pairs)."""
CLUSTER_SIZE = 16
"""Most pieces in a cluster."""


def clusters(centre: np.ndarray, radius: np.ndarray, size: int = CLUSTER_SIZE
             ) -> list[np.ndarray]:
    """Indices of spheres (centre (n, 3) [m], radius (n,) [m]) in groups of at most ``size``:
    split at the median along the axis where the centres spread most, recursively."""
    groups, todo = [], [np.arange(len(radius))]
    while todo:
        members = todo.pop()
        if len(members) <= size:
            groups.append(members)
            continue
        spread = np.ptp(centre[members], axis=0)
        order = members[np.argsort(centre[members, int(spread.argmax())], kind="stable")]
        half = len(order) // 2
        todo += [order[:half], order[half:]]
    return groups


def enclosing(centre: np.ndarray, radius: np.ndarray) -> tuple[np.ndarray, float]:
    """A sphere holding every sphere (centre (n, 3), radius (n,)), centred on their box."""
    lo, hi = (centre - radius[:, None]).min(axis=0), (centre + radius[:, None]).max(axis=0)
    middle = (lo + hi) / 2
    return middle, float((np.linalg.norm(centre - middle, axis=1) + radius).max())


@dataclass
class Spheres:
    """Bounding spheres to append to ``first`` solids: each carried by a moving link (index) or
    fixed (−1), its centre in that link's frame (or the world) [m] and its radius [m]."""

    first: int
    link: list[int] = field(default_factory=list)
    centre: list[np.ndarray] = field(default_factory=list)
    radius: list[float] = field(default_factory=list)

    def add(self, link: int, centre: np.ndarray, radius: float) -> int:
        """A new sphere; its solid index."""
        self.link.append(link)
        self.centre.append(np.asarray(centre, float))
        self.radius.append(float(radius))
        return self.first + len(self.link) - 1


@dataclass
class Layout:
    """The checked pairs in blocks: block k holds pairs ``end[k − 1] … end[k] − 1`` (from 0)
    and is skipped when solids ``side_a[k]`` and ``side_b[k]`` are apart by the pairs' margin
    (``side_b[k] = −1``: never skipped)."""

    pairs: list[tuple[int, int]] = field(default_factory=list)
    end: list[int] = field(default_factory=list)
    side_a: list[int] = field(default_factory=list)
    side_b: list[int] = field(default_factory=list)

    def block(self, pairs: list[tuple[int, int]], a: int = -1, b: int = -1) -> None:
        """Append a block of ``pairs`` (nothing when empty) between spheres a and b."""
        if pairs:
            self.pairs += pairs
            self.end.append(len(self.pairs))
            self.side_a.append(a)
            self.side_b.append(b)

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(end, side a, side b) as int64 arrays."""
        return tuple(np.array(v, dtype=np.int64).reshape(-1)  # type: ignore[return-value]
                     for v in (self.end, self.side_a, self.side_b))


def lay_obstacle_pairs(layout: Layout, spheres: Spheres, world_spheres: np.ndarray,
                       radius: np.ndarray, movers: list[int], pieces: list[int]) -> None:
    """Blocks of (moving solid, fixed piece) pairs: one never skipped below
    :data:`CLUSTER_FROM` pieces, else per mover one per cluster of pieces, whose sphere is
    tested against the mover's own (``world_spheres`` (n, 3) and ``radius`` (n,): the
    pieces' bounding spheres in the world [m])."""
    if len(pieces) < CLUSTER_FROM:
        layout.block([(a, b) for b in pieces for a in movers])
        return
    index = np.asarray(pieces)
    groups = clusters(world_spheres, radius)
    around = [spheres.add(-1, *enclosing(world_spheres[g], radius[g])) for g in groups]
    for a in movers:
        for g, sphere in zip(groups, around, strict=True):
            layout.block([(a, int(b)) for b in index[g]], a, sphere)


def lay_link_pairs(layout: Layout, pairs: list[tuple[int, int]], owner: Mapping[int, str],
                   link_sphere: Mapping[str, int]) -> None:
    """Blocks of link pairs, one per pair of owners (``owner[solid]``: its link), between the
    owners' spheres (``link_sphere[link]``: the solid index of a sphere holding each of that
    link's solids)."""
    grouped: dict[tuple[str, str], list[tuple[int, int]]] = {}
    for a, b in pairs:
        grouped.setdefault((owner[a], owner[b]), []).append((a, b))
    for (la, lb), members in grouped.items():
        layout.block(members, link_sphere[la], link_sphere[lb])
