"""The pairs a certificate keeps apart, and lower bounds of their distances at a sample.

Pairs: one per moving link shape against *all* obstacle pieces (obstacles do not move), and one
per pair of link shapes the world checks for self-collision (different links, not allowed by the
ACM) of which at least one moves. Two static shapes never change their distance and are not the
trajectory's business (as in the world's own queries with ``links=``).

Two kinds of bound, both ≤ the true signed distance:

- **cheap**, for every pair at a whole batch of samples in a few numpy operations: the AABB gap
  to the nearest obstacle piece (the world's broadphase bound: link-frame box → world box
  ``c ± |R| h``, obstacle pieces' world boxes) and, for pairs whose AABBs are near, the
  separating-axis gap of the oriented boxes (the world's second stage); for two link shapes also
  their bounding-sphere gap ``|c_a − c_b| − r_a − r_b``;
- **exact**, for chosen pairs at one sample: the cores' distance by GJK, a proven lower bound
  (:mod:`casplan.collision.core_distance`; FCL's own answer can be a few tenths of a
  millimetre long), and FCL's signed distance (:func:`casplan.collision.distance.pair_distance`)
  where that bound is below 0 (touching, or overlapping); an obstacle pair
  takes the pieces in order of their AABB gap and stops when the next gap exceeds the best
  distance found.

The certificate asks for exact distances only where the cheap bound does not close an interval.
The link shapes get FCL objects of their own (the world's objects move lazily with the world's
poses, which this never changes); obstacle pieces are the world's own objects, read only.
"""

from __future__ import annotations

import fcl
import numpy as np

from casplan.certify.motion import ShapePoints
from casplan.certify.samples import PairMotion
from casplan.collision.box_gaps import box_gaps, oriented_box_gaps
from casplan.collision.core_distance import TOUCH_FLAG, core_gap, nearest_piece_by_gaps
from casplan.collision.distance import pair_distance
from casplan.collision.pairs import aabb_gap, link_boxes, obb_gap, world_boxes
from casplan.collision.swept import obstacle_cores
from casplan.collision.world import CollisionWorld

NEAR = 0.02
"""Pairs whose axis-aligned box gap is below this [m] also get the oriented boxes' gap."""
FAR = 0.3
"""Self pairs whose bounding spheres are this far apart [m] keep the spheres' gap as their
bound (the boxes' gap, a few more numpy passes over every pair, is not worth it there)."""


class PairTable:
    """The pairs of a world for the moving links ``links`` (see the module docstring).

    Args:
        world: The collision world (static links already posed).
        links: The moving links, in the order of the poses given to :meth:`entry_poses`.
        chains: (len(links), n_dof) True where a DOF moves a link
            (:attr:`casplan.certify.fk.BatchFK.chains`), for the speed bounds; default: every
            DOF moves every link.
    """

    def __init__(self, world: CollisionWorld, links: list[str],
                 chains: np.ndarray | None = None) -> None:
        self.world, self.links = world, list(links)
        self.acm_version = world.acm.version
        index = {k: i for i, k in enumerate(self.links)}
        entries = world.entries
        self.moving = np.array([i for i, e in enumerate(entries) if e.shape.link in index],
                               dtype=int)
        self.points = ShapePoints([entries[i].shape for i in self.moving], index, chains)
        self._self_pairs(set(self.links))
        shapes = [e.shape for e in entries]
        self.box_c, self.box_h = link_boxes(shapes)
        self.centre = np.array([s.center for s in shapes]).reshape(-1, 3)
        self.radius = np.array([s.radius for s in shapes], dtype=float)
        self.cores = [np.ascontiguousarray(s.vertices.T) for s in shapes]
        """Each entry's link-frame core points (3, n): they contain the shape but for the
        radius ``inflate`` (:mod:`casplan.collision.core_distance`)."""
        self.inflate = np.array([s.inflate for s in shapes], dtype=float)
        self.link_row = np.array([index.get(e.shape.link, -1) for e in entries], dtype=int)
        self._facing = np.flatnonzero([entries[i].shape.role != "self" for i in self.moving])
        self._objects: dict[int, tuple[fcl.CollisionObject, object]] = {}
        self.motions: dict[bytes, PairMotion] = {}
        """The pairs' motion bounds per set of obstacle rows: kept by :class:`Search`."""
        self.rigid_bounds: dict[tuple, tuple[np.ndarray, float]] = {}
        """Bounds of the rigid pairs and the smallest exact distance among them [m], per
        (pairs, kinematic parameters, tolerance, cap): kept by :class:`Search`."""

    def _self_pairs(self, moving: set[str]) -> None:
        """Entry pairs (a < b) of different links, neither of role ``obstacles`` (a split
        mesh's hull), at least one link moving, and the link pair not allowed by the ACM."""
        entries, acm = self.world.entries, self.world.acm
        names = sorted({e.shape.link for e in entries})
        row = {name: k for k, name in enumerate(names)}
        checked = np.array([[a != b and (a in moving or b in moving) and not acm.is_allowed(a, b)
                             for b in names] for a in names], dtype=bool)
        link = np.array([row[e.shape.link] for e in entries], dtype=int)
        mine = np.array([e.shape.role != "obstacles" for e in entries], dtype=bool)
        a, b = np.triu_indices(len(entries), k=1)
        keep = mine[a] & mine[b] & checked[link[a], link[b]]
        self.self_a, self.self_b = a[keep], b[keep]

    @property
    def obstacle_rows(self) -> np.ndarray:
        """Rows among the moving shapes of those paired with the obstacles: all but a split
        mesh's pieces (:attr:`casplan.collision.robot_geometry.LinkShape.role` ``self``: their
        link's hull stands for them); none while the world has no obstacle (read at each call:
        obstacles may be added later). Obstacle pair k is the moving shape
        ``moving[obstacle_rows[k]]`` against every obstacle piece."""
        return self._facing if self.world.obstacle_entries else self._facing[:0]

    @property
    def n_obstacle_pairs(self) -> int:
        return len(self.obstacle_rows)

    @property
    def n_pairs(self) -> int:
        return self.n_obstacle_pairs + len(self.self_a)

    def pair_names(self, k: int, piece: int) -> tuple[str, str]:
        """(link, other) of pair k (other: an obstacle's name, or the other link; a moving
        link comes first)."""
        entries = self.world.entries
        n_obs = self.n_obstacle_pairs
        if k < n_obs:
            pieces = self.world.obstacle_entries
            name = pieces[piece].obstacle.name if 0 <= piece < len(pieces) else "obstacles"
            return entries[self.moving[self.obstacle_rows[k]]].shape.link, name
        a, b = self.self_a[k - n_obs], self.self_b[k - n_obs]
        if self.link_row[a] < 0:  # a moving link first
            a, b = b, a
        return entries[a].shape.link, entries[b].shape.link

    def entry_poses(self, T: np.ndarray, static: np.ndarray) -> np.ndarray:
        """(n, n_entries, 4, 4) link poses of every world entry: moving ones from T (n, links),
        the others from ``static`` (:meth:`static_poses`)."""
        out = np.broadcast_to(static, (len(T), *static.shape)).copy()
        moving = self.link_row >= 0
        out[:, moving] = T[:, self.link_row[moving]]
        return out

    def _boxes(self, P: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World AABBs (lo, hi) (n, len(rows), 3) of entries ``rows`` at entry poses P (n, E)."""
        n, m = P.shape[0], len(rows)
        lo, hi, _ = world_boxes(P[:, rows].reshape(-1, 4, 4), np.tile(self.box_c[rows], (n, 1)),
                                np.tile(self.box_h[rows], (n, 1)))
        return lo.reshape(n, m, 3), hi.reshape(n, m, 3)

    def cheap(self, P: np.ndarray, self_rows: np.ndarray | None = None,
              obstacle_pairs: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """((n, K) cheap bounds, (n, K_obs) nearest piece by box gap) at entry poses P.

        Args:
            P: (n, n_entries, 4, 4) entry poses (:meth:`entry_poses`).
            self_rows: The self pairs to bound (indices among the self pairs; default: all);
                the others get −inf (nothing known).
            obstacle_pairs: The obstacle pairs to bound (default: all); the others get −inf
                and no nearest piece (−1).
        """
        n = P.shape[0]
        parts, piece = [], np.full((n, 0), -1, dtype=int)
        lo, hi = self._boxes(P, np.arange(P.shape[1]))
        if self.n_obstacle_pairs:
            which = (np.arange(self.n_obstacle_pairs) if obstacle_pairs is None
                     else obstacle_pairs)
            bounds = np.full((n, self.n_obstacle_pairs), -np.inf)
            piece = np.full((n, self.n_obstacle_pairs), -1, dtype=int)
            if which.size:
                gap = self._obstacle_gaps(P, lo, hi, self.obstacle_rows[which])
                piece[:, which] = np.argmin(gap, axis=2)
                bounds[:, which] = _positive(np.min(gap, axis=2))
            parts.append(bounds)
        if self_rows is None:
            parts.append(self._self_bounds(P, lo, hi, self.self_a, self.self_b))
        else:
            bounds = np.full((n, len(self.self_a)), -np.inf)
            bounds[:, self_rows] = self._self_bounds(P, lo, hi, self.self_a[self_rows],
                                                     self.self_b[self_rows])
            parts.append(bounds)
        return np.concatenate(parts, axis=1), piece

    def _self_bounds(self, P: np.ndarray, lo: np.ndarray, hi: np.ndarray, a: np.ndarray,
                     b: np.ndarray) -> np.ndarray:
        """(n, len(a)) bounds of the self pairs of entries a, b: the bounding spheres' gap;
        where it is below :data:`FAR`, the larger of it and the AABB gap (the OBB gap where
        both are near)."""
        centres = np.einsum("neij,ej->nei", P[:, :, :3, :3], self.centre) + P[:, :, :3, 3]
        dc = centres[:, a] - centres[:, b]
        bound = np.sqrt((dc * dc).sum(axis=2)) - self.radius[a] - self.radius[b]
        close = np.nonzero(bound < FAR)
        if not close[0].size:
            return bound
        s, k = close
        sphere = bound[close]
        gap = aabb_gap(lo[s, a[k]], hi[s, a[k]], lo[s, b[k]], hi[s, b[k]])
        near = np.flatnonzero((gap < NEAR) & (sphere < NEAR))
        if near.size:
            sn, ka, kb = s[near], a[k[near]], b[k[near]]
            Pa, Pb = P[sn, ka], P[sn, kb]
            gap[near] = np.maximum(gap[near], obb_gap(
                Pa[:, :3, :3], _centre(Pa, self.box_c[ka]), self.box_h[ka],
                Pb[:, :3, :3], _centre(Pb, self.box_c[kb]), self.box_h[kb]))
        bound[close] = np.maximum(sphere, _positive(gap))
        return bound

    def _obstacle_gaps(self, P: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                       rows: np.ndarray) -> np.ndarray:
        """(n, len(rows), pieces) box gaps of the moving shapes ``rows`` (rows among
        :attr:`moving`): AABB, and the oriented boxes' where the AABBs are near."""
        obstacles = self.world.obstacles
        m = self.moving[rows]
        n, k = lo.shape[0], m.size
        Pe = P[:, m].reshape(n * k, 4, 4)
        box_lo = np.ascontiguousarray(lo[:, m].reshape(n * k, 3))
        box_hi = np.ascontiguousarray(hi[:, m].reshape(n * k, 3))
        gap = oriented_box_gaps(
            box_lo, box_hi, np.ascontiguousarray(Pe[:, :3, :3]),
            _centre(Pe, np.tile(self.box_c[m], (n, 1))), np.tile(self.box_h[m], (n, 1)),
            obstacles.lo, obstacles.hi, obstacles.R, obstacles.c, obstacles.h, NEAR)
        return gap.reshape(n, k, len(obstacles.lo))

    def static_poses(self) -> np.ndarray:
        """(n_entries, 4, 4) the world's current link poses of every entry."""
        return np.array([self.world.link_poses[e.shape.link] for e in self.world.entries])

    def _object(self, entry: int) -> tuple[fcl.CollisionObject, object]:
        """(FCL object, its geometry) of ``entry``, made on first use (objects never share a
        geometry: python-fcl would free it twice)."""
        found = self._objects.get(entry)
        if found is None:
            geom = self.world.entries[entry].shape.make_geometry()
            found = self._objects[entry] = (fcl.CollisionObject(geom, fcl.Transform()), geom)
        return found

    def _place(self, T: np.ndarray, static: np.ndarray, entry: int, placed: set[int]
               ) -> fcl.CollisionObject:
        """This table's FCL object of ``entry`` at its pose (moving links: T, else static)."""
        obj = self._object(entry)[0]
        if entry not in placed:
            row = self.link_row[entry]
            pose = T[row] if row >= 0 else static[entry]
            world_entry = self.world.entries[entry]
            if world_entry.offset:
                pose = pose @ world_entry.shape.T_link_shape
            obj.setTransform(fcl.Transform(pose[:3, :3], pose[:3, 3]))
            placed.add(entry)
        return obj

    def exact(self, T: np.ndarray, static: np.ndarray, pairs: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray]:
        """(signed distances, nearest pieces (-1 for self pairs)) of ``pairs`` at one sample:
        moving-link poses T (links, 4, 4), the other entries at ``static``."""
        d = np.empty(len(pairs))
        piece = np.full(len(pairs), -1, dtype=int)
        n_obs, placed = self.n_obstacle_pairs, set[int]()
        obstacle = np.flatnonzero(pairs < n_obs)
        if obstacle.size:
            entries = self.moving[self.obstacle_rows[pairs[obstacle]]]
            Pm = T[self.link_row[entries]][None]  # (1, k, 4, 4)
            lo, hi = world_boxes(Pm[0], self.box_c[entries], self.box_h[entries])[:2]
            w = self.world
            gaps = box_gaps(lo, hi, w.obstacle_lo, w.obstacle_hi)
            cores = obstacle_cores(w)
            for i, entry, row in zip(obstacle.tolist(), entries.tolist(), gaps, strict=True):
                d[i], piece[i] = nearest_piece_by_gaps(
                    self._core(T, static, entry), self.inflate[entry], row, cores.kind,
                    cores.points, cores.first, cores.count, cores.radius, cores.cylinder)
                if piece[i] == TOUCH_FLAG:  # a bound below 0 proves nothing: FCL tells
                    obj = self._place(T, static, entry, placed)
                    d[i], piece[i] = self._obstacle_distance(obj, entry, row)
        for i in np.flatnonzero(pairs >= n_obs).tolist():
            k = int(pairs[i]) - n_obs
            a, b = int(self.self_a[k]), int(self.self_b[k])
            d[i] = core_gap(self._core(T, static, a), self.inflate[a],
                            self._core(T, static, b), self.inflate[b])
            if np.isnan(d[i]):  # a bound below 0 proves nothing: FCL tells
                d[i] = pair_distance(self._place(T, static, a, placed),
                                     self._place(T, static, b, placed), self._object(a)[1],
                                     self._object(b)[1])[0]
        return d, piece

    def _core(self, T: np.ndarray, static: np.ndarray, entry: int) -> np.ndarray:
        """(3, n) world core points of ``entry`` (moving links at T, else at ``static``)."""
        row = self.link_row[entry]
        pose = T[row] if row >= 0 else static[entry]
        return pose[:3, :3] @ self.cores[entry] + pose[:3, 3:4]

    def _obstacle_distance(self, obj: fcl.CollisionObject, entry: int, gaps: np.ndarray
                           ) -> tuple[float, int]:
        """(distance, piece) of the nearest obstacle piece (by AABB ``gaps``; branch and bound)."""
        pieces, geom = self.world.obstacle_entries, self._object(entry)[1]
        best, nearest = np.inf, -1
        for j in np.argsort(gaps, kind="stable").tolist():
            if gaps[j] > best:
                break
            dist = pair_distance(obj, pieces[j].obj, geom, pieces[j].geom)[0]
            if dist < best:
                best, nearest = dist, j
        return float(best), nearest

def _centre(T: np.ndarray, local: np.ndarray) -> np.ndarray:
    """World points (k, 3) of link-frame points ``local`` (k, 3) under poses T (k, 4, 4)."""
    return np.einsum("kij,kj->ki", T[:, :3, :3], local) + T[:, :3, 3]


def _positive(gap: np.ndarray) -> np.ndarray:
    """A box gap as a signed-distance bound: −inf where the boxes touch (the gap says nothing
    about a penetration depth), the gap elsewhere."""
    return np.where(gap > 0.0, gap, -np.inf)
