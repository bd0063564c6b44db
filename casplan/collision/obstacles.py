"""The obstacle side of a collision world: FCL objects that follow a scene.

Each obstacle piece owns one FCL object (and geometry instance), moved in place when the scene
reports a pose change; additions and removals register with, or leave, the obstacle broadphase.
Nothing is rebuilt on a pose change, so a planner can move obstacles every control tick.
"""

from __future__ import annotations

from collections.abc import MutableMapping
from typing import Any

import fcl
import numpy as np

from casplan.collision.distance import fcl_transform
from casplan.collision.pairs import ObstacleEntry
from casplan.collision.shapes import MeshError, obstacle_shapes
from casplan.errors import SpecError
from casplan.scene import Obstacle, Scene


class ObstacleSet:
    """FCL objects and world bounds of a scene's obstacle pieces.

    Args:
        scene: The scene to follow (subscribed to).
        owner: Shared map ``id(geometry) → entry`` (the broadphase identifies pairs with it).

    Attributes:
        entries: One entry per obstacle piece, in scene order.
        lo: (m, 3) world AABB lower corners [m]; ``hi`` the upper corners.
        R: (m, 3, 3) world rotations of the pieces' boxes; ``c`` (m, 3) their world centres,
            ``h`` (m, 3) their half extents [m].
        manager: The obstacle broadphase (``update()`` is called lazily via :meth:`manager_ready`).
        version: Incremented whenever a piece moves or pieces are added or removed (results
            cached against the pieces' poses check it).
        boxes: Per piece, for box pieces ``((R | t) (3, 4), hx, hy, hz)`` of its pose and half
            extents (``min n·z = n·t - Σ |n·R_k| h_k``); None for other kinds.

    Raises:
        SpecError: For an obstacle mesh that cannot be used (at the obstacle's spec path).
    """

    def __init__(self, scene: Scene, owner: MutableMapping[int, Any]) -> None:
        self._owner = owner
        self.version = 0
        self.entries: list[ObstacleEntry] = []
        self.manager = fcl.DynamicAABBTreeCollisionManager()
        objects = []
        for obstacle in scene.obstacles:
            objects += [e.obj for e in self._add(obstacle)]
        self.manager.registerObjects(objects)
        self.manager.setup()
        self._refresh()
        scene.subscribe(self._on_scene_event)

    def _add(self, obstacle: Obstacle) -> list[ObstacleEntry]:
        try:
            shapes = obstacle_shapes(obstacle)
        except MeshError as err:
            where = obstacle.source or f"obstacle '{obstacle.name}'"
            raise SpecError(f"{where}.file", str(err)) from err
        added = []
        for index, shape in enumerate(shapes):
            geom = shape.make()
            obj = fcl.CollisionObject(geom, fcl_transform(obstacle.T_world))
            entry = ObstacleEntry(obstacle, index, shape, geom, obj)
            self._owner[id(geom)] = entry
            added.append(entry)
        self.entries += added
        return added

    def _refresh(self) -> None:
        """World AABBs and oriented boxes of every piece (after adding or removing pieces)."""
        m = len(self.entries)
        self.lo, self.hi, self.c = np.zeros((m, 3)), np.zeros((m, 3)), np.zeros((m, 3))
        self.R, self.h = np.zeros((m, 3, 3)), np.zeros((m, 3))
        self._rows: dict[int, list[int]] = {}
        self._dirty = True
        self._frames: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None
        self.boxes: list[tuple[np.ndarray, float, float, float] | None] = [None] * m
        self.version += 1
        for row, entry in enumerate(self.entries):
            self._rows.setdefault(id(entry.obstacle), []).append(row)
            self._update_row(row)

    def _update_row(self, row: int) -> None:
        """Bounds of one piece at its obstacle's current pose."""
        entry = self.entries[row]
        T = entry.obstacle.T_world
        self.lo[row], self.hi[row] = entry.shape.aabb(T)
        centre, self.h[row] = entry.shape.local_box()
        self.R[row], self.c[row] = T[:3, :3], T[:3, :3] @ centre + T[:3, 3]
        if entry.shape.kind == "box":  # the box itself: (R | t) and its half extents
            self.boxes[row] = (np.ascontiguousarray(T[:3, :], dtype=float), *self.h[row].tolist())
        self._dirty = True
        self._frames = None
        self.version += 1

    def frames(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Axes for projection bounds: the world axes, then the pieces' other box axes (cached).

        Parallel axes (up to sign, nearly) are kept once, so a scene of boxes sharing a yaw needs
        five; each piece's interval is its box's exact extent along the kept axis.

        Returns:
            axes: (u, 3) unit rows, the world axes e_x, e_y, e_z first.
            index: (3m,) for axis k of piece j (entry ``3j + k``), its row in ``axes``.
            lo, hi: (3m,) the piece's box interval along that row [m] (it contains the piece).
        """
        if self._frames is None:
            rows, index = _axis_rows(self.R.transpose(0, 2, 1).reshape(-1, 3))
            along = rows[index].reshape(-1, 3, 3)  # (m, k, 3): the row of each box axis
            centre = np.einsum("mkd,md->mk", along, self.c)
            half = np.einsum("mke,me->mk", np.abs(np.einsum("mkd,mde->mke", along, self.R)),
                             self.h)
            self._frames = (rows, index, (centre - half).reshape(-1),
                            (centre + half).reshape(-1))
        return self._frames

    def _on_scene_event(self, event: str, obstacle: Obstacle) -> None:
        """Follow the scene: add, remove or move an obstacle's objects."""
        if event == "add":
            for entry in self._add(obstacle):
                self.manager.registerObject(entry.obj)
        elif event == "remove":  # one pass: a point cloud may have thousands of pieces
            kept = []
            for entry in self.entries:
                if entry.obstacle is obstacle:
                    self.manager.unregisterObject(entry.obj)
                    del self._owner[id(entry.geom)]
                else:
                    kept.append(entry)
            self.entries = kept
        else:
            for row in self._rows.get(id(obstacle), []):
                self.entries[row].obj.setTransform(fcl_transform(obstacle.T_world))
                self._update_row(row)
            return
        self._refresh()

    def sync(self) -> None:
        """Re-read every obstacle's ``T_world`` (after changing it without ``set_pose``)."""
        for entry in self.entries:
            entry.obj.setTransform(fcl_transform(entry.obstacle.T_world))
        self._refresh()

    def manager_ready(self) -> fcl.DynamicAABBTreeCollisionManager:
        """The broadphase, updated if poses changed since the last call."""
        if self._dirty:
            self.manager.update()
            self._dirty = False
        return self.manager


def _axis_rows(axes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(rows, index): the world axes, then each of ``axes`` (n, 3 unit rows) not parallel (up
    to sign, within 1e-9) to an earlier row, in order; ``index[i]`` the first row parallel to
    ``axes[i]`` — as appending in one pass over ``axes`` would give them, in one round per
    new row."""
    rows = list(np.eye(3))
    index = np.full(len(axes), -1, dtype=np.int64)
    left = np.arange(len(axes))
    while left.size:
        parallel = np.abs(np.abs(axes[left] @ np.array(rows).T) - 1.0) < 1e-9
        found = parallel.any(axis=1)
        index[left[found]] = parallel[found].argmax(axis=1)
        left = left[~found]
        if left.size:
            rows.append(axes[left[0]])
    return np.ascontiguousarray(rows), index
