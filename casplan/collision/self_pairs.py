"""The self pairs of a collision world: enumerated, pruned, queried — and remembered.

Self pairs (link–link pairs not allowed by the ACM) are enumerated once per ACM version and
pruned by the bounding-sphere bound ``|c_a - c_b| - r_a - r_b < margin``, then by the
oriented-box bound, before the narrow phase: a broadphase callback cannot tell links apart
before a narrow-phase query, and adjacent links always overlap. (The box bound matters for long
links side by side, such as a humanoid's legs: their spheres overlap where their boxes are
centimetres apart; on Talos walking it halves the narrow-phase queries.)

Two links moved rigidly by the same DOFs keep their relative pose, hence their distance and
their witness points in their own frames: a walking humanoid's arms, torso and pelvis, all
carried by the floating base with the arm joints fixed, are 12 of the ~27 self pairs in the
narrow phase at each sample of the dense check. A pair's result is stored with its relative
pose ``T_a⁻¹ T_b`` (:class:`PairMemo`); when a later query finds that pose within
:data:`TOLERANCE`, the stored distance is reused and the witness points and normal are carried
along by link a's pose.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol

import numpy as np

from casplan.collision.box_gaps import any_near_self_pair, near_self_pairs
from casplan.collision.distance import pair_distance
from casplan.collision.pairs import (
    Contact,
    fallback_normal,
    normal_of,
    to_local,
)

if TYPE_CHECKING:
    from casplan.collision.acm import AllowedCollisionMatrix
    from casplan.collision.pairs import LinkEntry


class PairWorld(Protocol):
    """What the self pairs need of a collision world (:class:`CollisionWorld` is one)."""

    acm: AllowedCollisionMatrix
    entries: list[LinkEntry]
    radii: np.ndarray
    link_poses: dict[str, np.ndarray]

    @property
    def entry_poses(self) -> np.ndarray: ...

    @property
    def box_half_extents(self) -> np.ndarray: ...

    @property
    def box_centres(self) -> np.ndarray: ...

    def centres(self) -> np.ndarray: ...

    def push(self, entry: LinkEntry) -> None: ...

TOLERANCE = 1e-10
"""Largest change of a relative pose's entries (rotation, translation [m]) that reuses a pair's
result: the distance is then the same to about 1e-10 m."""


def relative_poses(Ta: np.ndarray, Tb: np.ndarray) -> np.ndarray:
    """(K, 12) flattened top rows of T_a⁻¹ T_b for poses (K, 4, 4)."""
    Rt = np.transpose(Ta[:, :3, :3], (0, 2, 1))
    R = Rt @ Tb[:, :3, :3]
    t = np.einsum("kij,kj->ki", Rt, Tb[:, :3, 3] - Ta[:, :3, 3])
    return np.concatenate([R.reshape(-1, 9), t], axis=1)


class PairMemo:
    """Per self pair (an index into the world's pair list): its relative pose and result.

    Args:
        n_pairs: Number of self pairs of the world.
    """

    def __init__(self, n_pairs: int) -> None:
        self.relative = np.full((n_pairs, 12), np.nan)
        self.distance = np.zeros(n_pairs)
        self.local_a = np.zeros((n_pairs, 3))
        """Witness point on link a, in a's frame [m]."""
        self.local_b = np.zeros((n_pairs, 3))
        """Witness point on link b, in b's frame [m]."""
        self.normal_a = np.full((n_pairs, 3), np.nan)
        """Unit normal from a to b in a's frame; NaN when only the distance is known."""

    def unchanged(self, P: np.ndarray, relative: np.ndarray) -> np.ndarray:
        """(K,) whether each pair P has a stored result at this relative pose (K, 12)."""
        return np.all(np.abs(relative - self.relative[P]) < TOLERANCE, axis=1)

    def store(self, p: int, relative: np.ndarray, distance: float,
              local_a: np.ndarray | None = None, local_b: np.ndarray | None = None,
              normal_a: np.ndarray | None = None) -> None:
        """Keep pair p's result at a relative pose (12,): its distance, and its witness points
        and normal when the query needed them (a distance beyond the query's margin does not:
        a later query with a wider margin computes them)."""
        self.relative[p], self.distance[p] = relative, distance
        if normal_a is None:
            self.normal_a[p] = np.nan
            return
        assert local_a is not None and local_b is not None
        self.local_a[p], self.local_b[p], self.normal_a[p] = local_a, local_b, normal_a


class SelfPairs:
    """The self pairs of one world (see the module docstring).

    Args:
        world: The world; its entries, ACM, link poses and shape boxes are read at each query.
    """

    def __init__(self, world: PairWorld) -> None:
        self.world = world
        self.version = -1
        self.I, self.J = np.zeros(0, dtype=int), np.zeros(0, dtype=int)
        self.radius_sums = np.zeros(0)
        self.memo = PairMemo(0)
        self.subsets: dict[tuple, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = {}

    def pairs(self) -> tuple[np.ndarray, np.ndarray]:
        """Entry index pairs (i < j) of different links not allowed by the ACM, among the shapes
        checked against the robot's other links (cached)."""
        w = self.world
        if self.version != w.acm.version:
            links = [e.shape.link for e in w.entries]
            mine = [e.shape.role != "obstacles" for e in w.entries]  # a split mesh's pieces
            pairs = [(i, j) for i in range(len(links)) for j in range(i + 1, len(links))
                     if mine[i] and mine[j] and links[i] != links[j]
                     and not w.acm.is_allowed(links[i], links[j])]
            arr = np.array(pairs, dtype=int).reshape(-1, 2)
            self.I, self.J = arr[:, 0], arr[:, 1]
            self.radius_sums = w.radii[self.I] + w.radii[self.J]
            self.memo, self.subsets = PairMemo(len(arr)), {}
            self.version = w.acm.version
        return self.I, self.J

    def subset(self, links: frozenset[str] | None, within: bool
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(indices into the pair list, their radius sums, their shapes I and J) of the pairs
        with one (``within``: both) link in ``links``, every pair when None (cached per
        selection: a query reads them, it does not gather them)."""
        I, J = self.pairs()
        found = self.subsets.get((links, within))
        if found is None:
            if links is None:
                keep = np.arange(I.size)
            else:
                owner = np.array([e.shape.link in links for e in self.world.entries],
                                 dtype=bool)
                keep = np.flatnonzero(owner[I] & owner[J] if within else owner[I] | owner[J])
            found = self.subsets[(links, within)] = (keep, self.radius_sums[keep], I[keep],
                                                     J[keep])
        return found

    def near(self, margin: float, links: frozenset[str] | None, within: bool) -> np.ndarray:
        """Indices of the pairs that the sphere and oriented-box bounds cannot rule out."""
        w = self.world
        P, radius_sums, I, J = self.subset(links, within)
        return near_self_pairs(P, I, J, radius_sums, w.centres(), w.entry_poses,
                               w.box_half_extents, margin)

    def near_any(self, entry_poses: np.ndarray, margin: float, links: frozenset[str] | None,
                 within: bool) -> np.ndarray:
        """(n,) True where :meth:`near` could find a pair with the entries at ``entry_poses[t]``
        (n, E, 4, 4): the same bounds at n poses at once, the world's poses unchanged.

        The centres are those of :meth:`PairWorld.centres` (the box centres' world positions,
        summed in another order); a caller that skips :meth:`contacts` where this is False
        asks with a margin a little above its own, so that rounding cannot hide a pair.
        """
        P, radius_sums, I, J = self.subset(links, within)
        return any_near_self_pair(P, I, J, radius_sums, self.world.box_centres, entry_poses,
                                  self.world.box_half_extents, margin)

    def contacts(self, margin: float, links: frozenset[str] | None = None,
                 within: bool = False) -> list[Contact]:
        """Pairs closer than ``margin`` at the world's current poses, each pair once."""
        self.pairs()
        P = self.near(margin, links, within)
        if P.size == 0:
            return []
        I, J = self.I[P], self.J[P]
        T = self.world.entry_poses
        relative = relative_poses(T[I], T[J])
        known = self.memo.unchanged(P, relative)
        out = []
        for k, (p, i, j) in enumerate(zip(P.tolist(), I.tolist(), J.tolist(), strict=True)):
            found = self._pair(p, i, j, relative[k], bool(known[k]), margin)
            if found is not None:
                out.append(found)
        return out

    def _pair(self, p: int, i: int, j: int, relative: np.ndarray, known: bool, margin: float
              ) -> Contact | None:
        """Pair p (entries i, j) as a contact if closer than the margin: from the memo when its
        relative pose is known (and its points are, when they are needed), else queried."""
        w, memo = self.world, self.memo
        a, b = w.entries[i], w.entries[j]
        Ta, Tb = w.link_poses[a.shape.link], w.link_poses[b.shape.link]
        if known and (memo.distance[p] >= margin or np.isfinite(memo.normal_a[p, 0])):
            d = float(memo.distance[p])
            if d >= margin:
                return None
            la, lb = memo.local_a[p], memo.local_b[p]
            p1, p2 = Ta[:3, :3] @ la + Ta[:3, 3], Tb[:3, :3] @ lb + Tb[:3, 3]
            n = Ta[:3, :3] @ memo.normal_a[p]
        else:
            w.push(a)
            w.push(b)
            d, p1, p2, _, _ = pair_distance(a.obj, b.obj, a.geom, b.geom)
            if d >= margin:
                memo.store(p, relative, d)
                return None
            n = normal_of(d, p1, p2, lambda: fallback_normal(a.obj, b.obj))
            la, lb = to_local(Ta, p1), to_local(Tb, p2)
            memo.store(p, relative, d, la, lb, n @ Ta[:3, :3])
        head = (a.shape.link, b.shape.link, True, a.shape.index, b.shape.index)
        return Contact(*head, d, p1, p2, n, la, lb)
