"""A collision world: the robot's link shapes and a scene's obstacles as FCL objects.

Link poses are world poses ``T_world_link`` (4, 4) given by the caller (any FK); obstacle poses
follow :meth:`casplan.scene.Scene.set_pose` without rebuilding anything.

Two broadphases give the same pairs (a test checks it):

- ``"aabb"`` (default): exact world AABBs of every link shape (from a link-frame box around its
  core points, ``|R| h``) and obstacle piece, compared in one vectorized step, then a
  separating-axis test of the oriented boxes (face axes); the FCL objects of link shapes are
  only moved when a candidate pair needs them.
- ``"fcl"``: two ``fcl.DynamicAABBTreeCollisionManager`` (links, obstacles) and a collecting
  callback that never stops and keeps the pruning radius at the margin; callback objects are
  copies, so pairs are mapped back through their geometry objects (each CollisionObject owns its
  own geometry instance). FCL's AABB of a rotated object is the cube around its bounding sphere,
  so many more pairs reach the narrow phase (about 3× slower on the Panda in a bookshelf).

Self pairs (not allowed by the ACM) are enumerated once, pruned by bounds and remembered while
their relative pose does not change: see :mod:`casplan.collision.self_pairs`.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

import fcl
import numpy as np

from casplan.collision.acm import AllowedCollisionMatrix
from casplan.collision.box_gaps import near_box_pairs
from casplan.collision.distance import pair_distance
from casplan.collision.obstacles import ObstacleSet
from casplan.collision.pairs import (
    Contact,
    LinkEntry,
    ObstacleEntry,
    collect,
    fallback_normal,
    link_boxes,
    normal_of,
    obb_gap,
    to_local,
    world_boxes,
)
from casplan.collision.robot_geometry import LinkShape, link_shapes
from casplan.collision.self_pairs import SelfPairs
from casplan.collision.swept import (
    SweptContact,
    SweptState,
    obstacles_near,
    swept_contacts,
    swept_contacts_along,
)
from casplan.collision.swept_self import (
    SelfSweepCache,
    SweptSelfContact,
    swept_self_contacts,
    swept_self_contacts_along,
)
from casplan.errors import CasplanError, RobotModelError, did_you_mean
from casplan.scene import Scene

if TYPE_CHECKING:
    from casplan.robot import Robot

BROADPHASES = ("aabb", "fcl")
Poses = Mapping[str, np.ndarray]
"""Link name → world pose ``T_world_link`` (4, 4)."""


class CollisionWorld:
    """FCL objects for a robot's link shapes and a scene's obstacles.

    Args:
        robot: The robot.
        scene: The obstacles (default: an empty scene); the world subscribes to its changes.
        links: Links to include (default: every link with collision geometry).
        acm: Allowed collision matrix (default: adjacent links and the SRDF's pairs).
        mode: ``hull`` or ``pieces`` for mesh links (see :func:`link_shapes`).
        per_link: Per-link mode overrides.
        urdf: Another URDF supplying the collision elements (e.g. a spherized model).
        broadphase: ``aabb`` (vectorized, default) or ``fcl`` (FCL managers + callback).

    Raises:
        RobotModelError: Unknown links, unusable link meshes.
        SpecError: Unusable obstacle meshes (at the obstacle's spec path).
    """

    def __init__(
        self,
        robot: Robot,
        scene: Scene | None = None,
        links: Sequence[str] | None = None,
        acm: AllowedCollisionMatrix | None = None,
        mode: str = "hull",
        per_link: dict[str, str] | None = None,
        urdf: Any = None,
        broadphase: str = "aabb",
    ) -> None:
        if broadphase not in BROADPHASES:
            raise CasplanError(f"unknown broadphase '{broadphase}'; expected aabb or fcl")
        self.robot, self.broadphase = robot, broadphase
        self.scene = scene if scene is not None else Scene()
        self.acm = acm if acm is not None else AllowedCollisionMatrix(robot)
        shapes = link_shapes(robot, mode, per_link, urdf)
        wanted = self._check_links(links) if links is not None else list(shapes)
        self.shapes: dict[str, list[LinkShape]] = {k: shapes[k] for k in wanted if k in shapes}
        self.links = list(self.shapes)
        self._owner: dict[int, LinkEntry | ObstacleEntry] = {}
        self._build_links()
        self._self = SelfPairs(self)
        self.obstacles = ObstacleSet(self.scene, self._owner)
        """The obstacle pieces: FCL objects, world boxes and frames, a version per change."""
        self.swept = SweptState()
        """The swept queries' caches and counters (see :mod:`casplan.collision.swept`)."""
        self.self_sweeps = SelfSweepCache()
        """Link shapes in their own frames for swept self queries
        (:mod:`casplan.collision.swept_self`)."""
        self._selections: dict[tuple[str, ...], list[str]] = {}
        self._keep: dict[tuple[str, ...], np.ndarray] = {}

    def _build_links(self) -> None:
        """Entries, per-link slices, link-frame boxes and pose arrays of the link shapes."""
        self.entries: list[LinkEntry] = []
        self._slots: dict[str, slice] = {}
        for link, items in self.shapes.items():
            start = len(self.entries)
            for shape in items:
                self._add_link_entry(shape)
            self._slots[link] = slice(start, len(self.entries))
        self._by_link = {k: self.entries[s] for k, s in self._slots.items()}
        self._box_c, self._box_h = link_boxes([e.shape for e in self.entries])
        self.radii = np.array([e.shape.radius for e in self.entries], dtype=float)
        self._T = np.tile(np.eye(4), (len(self.entries), 1, 1))
        self._stale: set[int] = set()
        self._bounds: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._centre: np.ndarray | None = None
        self.link_poses: dict[str, np.ndarray] = {k: np.eye(4) for k in self.links}
        self._unposed = set(self.links)
        self._pose_plans: dict[tuple[str, ...], tuple] = {}
        self._last_plan: tuple | None = None  # the last applied plan and poses' bytes
        self._last_stamp = b""
        self._against_obstacles = np.array([e.shape.role != "self" for e in self.entries],
                                           dtype=bool)
        self._robot_manager = fcl.DynamicAABBTreeCollisionManager()
        self._robot_manager.registerObjects([e.obj for e in self.entries
                                             if e.shape.role != "self"])
        self._robot_manager.setup()

    @property
    def entry_poses(self) -> np.ndarray:
        """(n_shapes, 4, 4) world pose of each link shape's link, in entry order [m]."""
        return self._T

    @property
    def box_half_extents(self) -> np.ndarray:
        """(n_shapes, 3) half extents of each link shape's box in its link frame [m]."""
        return self._box_h

    @property
    def box_centres(self) -> np.ndarray:
        """(n_shapes, 3) centre of each link shape's box in its link frame [m]."""
        return self._box_c

    def link_entries(self, link: str, against: str = "all") -> list[LinkEntry]:
        """The entries (FCL object and shape) of a link's collision shapes: ``all``, or those
        checked ``obstacles`` or ``self`` pairs (a split mesh's hull and pieces,
        :attr:`LinkShape.role`)."""
        entries = self._by_link[link]
        if against == "all":
            return entries
        skip = "self" if against == "obstacles" else "obstacles"
        return [e for e in entries if e.shape.role != skip]

    def selected(self, links: Iterable[str]) -> list[str]:
        """The world's links among ``links`` (validated; cached per tuple of names)."""
        key = tuple(links)
        found = self._selections.get(key)
        if found is None:
            found = [k for k in self._check_links(key) if k in self._slots]
            self._selections[key] = found
        return found

    def _check_links(self, links: Iterable[str]) -> list[str]:
        """Validate link names (RobotModelError with a hint for an unknown one)."""
        names = list(links)
        for link in names:
            if link not in self.robot.link_names:
                raise RobotModelError(
                    f"unknown link '{link}' of {self.robot.name}"
                    f"{did_you_mean(link, self.robot.link_names)}"
                )
        return names

    def _add_link_entry(self, shape: LinkShape) -> None:
        geom = shape.make_geometry()
        obj = fcl.CollisionObject(geom, fcl.Transform())
        offset = not np.array_equal(shape.T_link_shape, np.eye(4))
        entry = LinkEntry(shape, geom, obj, len(self.entries), offset)
        self.entries.append(entry)
        self._owner[id(geom)] = entry

    @property
    def obstacle_entries(self) -> list[ObstacleEntry]:
        """One entry per obstacle piece (FCL object, shape, obstacle)."""
        return self.obstacles.entries

    @property
    def obstacle_lo(self) -> np.ndarray:
        """(m, 3) world AABB lower corners of the obstacle pieces [m]."""
        return self.obstacles.lo

    @property
    def obstacle_hi(self) -> np.ndarray:
        """(m, 3) world AABB upper corners of the obstacle pieces [m]."""
        return self.obstacles.hi

    @property
    def obstacle_version(self) -> int:
        """Bumped by every obstacle change (pose, addition, removal); caches key on it."""
        return self.obstacles.version

    def sync_obstacles(self) -> None:
        """Re-read every obstacle's ``T_world`` (after changing it without ``set_pose``)."""
        self.obstacles.sync()

    # ----------------------------------------------------------------------------- robot

    def set_link_poses(self, poses: Poses) -> None:
        """Place links at world poses ``T_world_link`` (4, 4); other links keep theirs.

        Links of the robot without collision geometry (or not in this world) are ignored.
        The FCL objects move lazily, when a query needs them; setting the same poses again
        (equal values) keeps the bounds and moved objects.

        Raises:
            RobotModelError: For a name that is not a link of the robot.
        """
        plan = self._pose_plan(poses)
        names, rows, source, row_list = plan
        if not names:
            return
        new = np.array([poses[k] for k in names], dtype=float)
        if new.shape != (len(names), 4, 4):
            raise CasplanError(f"set_link_poses: poses must be 4x4, got {new.shape[1:]}")
        stamp = new.tobytes()
        if plan is self._last_plan and stamp == self._last_stamp:
            return  # the same poses again: bounds and FCL objects stay valid
        self.link_poses.update(zip(names, new, strict=True))
        self._T[rows] = new if source is None else new[source]
        self._stale.update(row_list)
        if self._unposed:
            self._unposed.difference_update(names)
        self._bounds = self._centre = None
        self._last_plan, self._last_stamp = plan, stamp

    def _pose_plan(self, poses: Iterable[str]) -> tuple:
        """(world links among the names of ``poses`` — a pose map's keys or the names —, their
        shapes' rows, each row's link index or None, the rows as a list), cached per tuple of
        names.

        Raises:
            RobotModelError: For a name that is not a link of the robot.
        """
        key = tuple(poses)
        plan = self._pose_plans.get(key)
        if plan is not None:
            return plan
        names = [k for k in key if k in self._slots]
        self._check_links([k for k in key if k not in self._slots])
        rows: list[int] = []
        source: list[int] = []
        for i, link in enumerate(names):
            slots = self._slots[link]
            rows += range(slots.start, slots.stop)
            source += [i] * (slots.stop - slots.start)
        index = np.array(source, dtype=np.int64)
        plan = (
            names,
            np.array(rows, dtype=np.int64),
            None if len(rows) == len(names) else index,
            rows,
        )
        self._pose_plans[key] = plan
        return plan

    def poses_at(
        self, q: Sequence[float] | np.ndarray, dofs: Sequence[str] | str | None = None
    ) -> dict[str, np.ndarray]:
        """World poses of this world's links at DOF values ``q`` (other DOFs: robot state).

        Args:
            q: Values of ``dofs`` [rad or m].
            dofs: A DOF list or manip string (default: ``robot.active_dofs``).
        """
        kin = self.robot.kinematics(self.robot.active_dofs if dofs is None else dofs)
        return {link: kin.link_transform_numeric(link, q) for link in self.links}

    def push(self, entry: LinkEntry) -> None:
        """Move a link shape's FCL object to its current pose, if it is stale."""
        if entry.slot in self._stale:
            T = self._T[entry.slot]
            Tw = T @ entry.shape.T_link_shape if entry.offset else T
            entry.obj.setRotation(Tw[:3, :3])
            entry.obj.setTranslation(Tw[:3, 3])
            self._stale.discard(entry.slot)

    def _check_posed(self, links: Iterable[str]) -> None:
        missing = sorted(set(links) & self._unposed)
        if missing:
            raise CasplanError(f"link poses were never set for {missing}; call set_link_poses")

    def self_pairs_near(self, poses: np.ndarray, links: Sequence[str], margin: float,
                        selected: Sequence[str] | None = None, within: bool = False
                        ) -> np.ndarray:
        """(n,) True where :meth:`contacts` (self pairs only, ``links=selected``) could find a
        self pair closer than ``margin`` with ``links`` at ``poses[t]`` (n, len(links), 4, 4)
        and the other links where they are: its bounds at n poses at once, no pose changed."""
        key = tuple(links)
        names, rows, source, _ = self._pose_plan(key)
        T = np.broadcast_to(self._T, (len(poses), *self._T.shape)).copy()
        if names:
            position = {k: i for i, k in enumerate(key)}
            at = np.array([position[k] for k in names], dtype=np.int64)
            T[:, rows] = poses[:, at if source is None else at[source]]
        chosen = None if selected is None else frozenset(self.selected(selected))
        return self._self.near_any(T, margin, chosen, within)

    def centres(self) -> np.ndarray:
        """(n_shapes, 3) world centres of the link shapes' boxes (their bounding spheres')."""
        if self._bounds is not None:
            return self._bounds[2]
        if self._centre is None:
            T = self._T
            self._centre = (T[:, :3, :3] @ self._box_c[:, :, None])[:, :, 0] + T[:, :3, 3]
        return self._centre

    def link_bounds(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """World (lo, hi, centre) (n_shapes, 3) of every link shape's box at the current poses."""
        if self._bounds is None:
            self._bounds = world_boxes(self._T, self._box_c, self._box_h)
        return self._bounds

    # ----------------------------------------------------------------------------- queries

    def contacts(
        self,
        max_distance: float,
        self_collision: bool = True,
        obstacles: bool = True,
        links: Sequence[str] | None = None,
        within: bool = False,
    ) -> list[Contact]:
        """Every pair with signed distance below ``max_distance`` [m] at the current poses.

        Args:
            max_distance: The margin [m]; pairs with d < max_distance are returned.
            self_collision: Include link–link pairs not allowed by the ACM.
            obstacles: Include link–obstacle pairs.
            links: Only pairs involving these links (self pairs: at least one of them).
            within: Self pairs only between two of ``links`` (the other links' poses may then
                be stale).

        Returns:
            Contacts, obstacle pairs first, each pair once.
        """
        every = links is None
        chosen = self.links if links is None else self.selected(links)
        self._check_posed(chosen)
        out: list[Contact] = []
        if obstacles and self.obstacle_entries:
            fcl_phase = self.broadphase == "fcl"
            found = (
                self._fcl_pairs(max_distance, chosen, every)
                if fcl_phase
                else self._aabb_pairs(max_distance, chosen)
            )
            out += [self._obstacle_contact(*item) for item in found]
        if self_collision:
            selected = None if links is None else frozenset(chosen)
            out += self._self.contacts(max_distance, selected, within)
        return out

    def self_pairs(self) -> tuple[np.ndarray, np.ndarray]:
        """Entry index pairs (i, j), i < j, of the self pairs not allowed by the ACM (cached;
        :meth:`casplan.collision.self_pairs.SelfPairs.pairs`)."""
        return self._self.pairs()

    def _aabb_pairs(self, margin: float, links: list[str]) -> list[tuple]:
        """Narrow-phase results of the link–obstacle pairs whose AABBs are within ``margin``."""
        lo, hi, c = self.link_bounds()
        rows = self._against_obstacles
        if len(links) != len(self.links):
            keep = self._keep.get(tuple(links))
            if keep is None:
                keep = np.zeros(len(self.entries), dtype=bool)
                for link in links:
                    keep[self._slots[link]] = True
                keep &= self._against_obstacles
                self._keep[tuple(links)] = keep
            rows = keep
        I, J = near_box_pairs(lo, hi, self.obstacle_lo, self.obstacle_hi, rows, margin)
        if I.size > 3:  # the box test costs about two narrow-phase queries
            box = obb_gap(
                self._T[I, :3, :3],
                c[I],
                self._box_h[I],
                self.obstacles.R[J],
                self.obstacles.c[J],
                self.obstacles.h[J],
            )
            near = (box < margin) | (box <= 0.0)
            I, J = I[near], J[near]
        found = []
        for i, j in zip(I.tolist(), J.tolist(), strict=True):
            entry, other = self.entries[i], self.obstacle_entries[j]
            self.push(entry)
            d, p1, p2, g1, g2 = pair_distance(entry.obj, other.obj, entry.geom, other.geom)
            if d < margin:
                found.append((g1, g2, d, p1, p2))
        return found

    def _fcl_pairs(self, margin: float, links: list[str], every: bool) -> list[tuple]:
        """Narrow-phase results of the FCL broadphase (managers and a collecting callback)."""
        for entry in self.entries:
            if entry.shape.role != "self":
                self.push(entry)
        self._robot_manager.update()
        obstacles = self.obstacles.manager_ready()
        found: list[tuple] = []
        if every:
            self._robot_manager.distance(obstacles, (margin, found), collect)
        else:
            for entry in (e for k in links for e in self.link_entries(k, "obstacles")):
                obstacles.distance(entry.obj, (margin, found), collect)
        return found

    def _obstacle_contact(self, g1: Any, g2: Any, d: float, p1: Any, p2: Any) -> Contact:
        first, second = self._owner[id(g1)], self._owner[id(g2)]
        if isinstance(first, ObstacleEntry):
            first, second, p1, p2 = second, first, p2, p1
        assert isinstance(first, LinkEntry) and isinstance(second, ObstacleEntry)
        a, b = first, second
        n = normal_of(d, p1, p2, lambda: fallback_normal(a.obj, b.obj))
        local = to_local(self.link_poses[a.shape.link], p1)
        head = (a.shape.link, b.obstacle.name, False, a.shape.index, b.index)
        return Contact(*head, d, p1, p2, n, local, None)

    def swept_contacts(
        self,
        poses0: Poses,
        poses1: Poses,
        max_distance: float,
        links: Sequence[str] | None = None,
        limit: int | None = None,
        need: tuple[bool, bool] = (True, True),
    ) -> list[SweptContact]:
        """Swept-hull contacts of link shapes moving from ``poses0`` to ``poses1`` vs obstacles
        (the ``limit`` closest, when given; their discrete distances where ``need`` asks).

        See :func:`casplan.collision.swept.swept_contacts` (the world's own link poses are not
        changed).
        """
        return swept_contacts(self, poses0, poses1, max_distance, links, limit, need)

    def swept_contacts_along(
        self,
        poses: np.ndarray,
        segments: Sequence[tuple[int, int]],
        max_distance: float,
        links: Sequence[str],
        limits: Sequence[int | None],
        needs: Sequence[tuple[bool, bool]],
    ) -> list[list[SweptContact]]:
        """:meth:`swept_contacts` of many segments of one stack of poses (n, len(links), 4, 4):
        see :func:`casplan.collision.swept.swept_contacts_along`."""
        return swept_contacts_along(self, poses, segments, max_distance, links, limits, needs)

    def obstacles_near(self, poses: np.ndarray, links: Sequence[str], margin: float
                       ) -> np.ndarray:
        """(n,) False where no shape of ``links`` at ``poses[t]`` (n, len(links), 4, 4) can
        be within ``margin`` [m] of an obstacle (bounds only, no pose changed): see
        :func:`casplan.collision.swept.obstacles_near`."""
        return obstacles_near(self, poses, links, margin)

    def swept_self_contacts(
        self,
        poses0: Poses,
        poses1: Poses,
        max_distance: float,
        links: Sequence[str],
        need: tuple[bool, bool] = (False, False),
        limit: int | None = None,
    ) -> list[SweptSelfContact]:
        """Self pairs whose relative swept hull between two poses is within ``max_distance``.

        See :func:`casplan.collision.swept_self.swept_self_contacts` (the world's poses of the
        links in ``poses0``/``poses1`` are not changed; other links keep theirs).
        """
        return swept_self_contacts(self, self.self_sweeps, poses0, poses1, max_distance,
                                   list(links), need, limit)

    def swept_self_contacts_along(
        self,
        poses: np.ndarray,
        segments: Sequence[tuple[int, int]],
        max_distance: float,
        links: Sequence[str],
        limits: Sequence[int | None],
        needs: Sequence[tuple[bool, bool]],
    ) -> list[list[SweptSelfContact]]:
        """:meth:`swept_self_contacts` of many segments of one stack of poses (n, len(links),
        4, 4): see :func:`casplan.collision.swept_self.swept_self_contacts_along`."""
        return swept_self_contacts_along(self, self.self_sweeps, poses, segments, max_distance,
                                         list(links), limits, needs)

    def first_collision(
        self,
        poses: Poses | None = None,
        threshold: float = 0.0,
        self_collision: bool = True,
        obstacles: bool = True,
    ) -> Contact | None:
        """The deepest pair with d < ``threshold`` [m] (after setting ``poses``), or None."""
        if poses is not None:
            self.set_link_poses(poses)
        found = self.contacts(threshold, self_collision=self_collision, obstacles=obstacles)
        return min(found, key=lambda c: c.distance) if found else None

    def in_collision(
        self, poses: Poses | None = None, threshold: float = 0.0, self_collision: bool = True
    ) -> bool:
        """True when some pair is closer than ``threshold`` [m] (default: penetrating)."""
        return self.first_collision(poses, threshold, self_collision) is not None

    def min_distance(
        self,
        poses: Poses | None = None,
        max_distance: float = math.inf,
        self_collision: bool = True,
        obstacles: bool = True,
    ) -> Contact | None:
        """The closest checked pair within ``max_distance`` [m] (default: all pairs), or None."""
        return self.first_collision(poses, max_distance, self_collision, obstacles)

    def __repr__(self) -> str:
        return (
            f"CollisionWorld({self.robot.name!r}, {len(self.links)} links, "
            f"{len(self.entries)} shapes, {len(self.obstacle_entries)} obstacle pieces)"
        )
