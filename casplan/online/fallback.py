"""The general path of the fast collision rows: pairs no closed form covers, through FCL.

Each function answers one pair the bounds did not rule out, at one run, the way
:class:`casplan.collision.linearization.CollisionBlock` does: discrete and self pairs with
:func:`casplan.collision.pair_distance` on FCL objects kept for the rows' life (placed at the
waypoint's link poses), swept pairs through the world's own swept query of the link
(:meth:`casplan.collision.CollisionWorld.swept_contacts`), gradients from the contact's normal
and point Jacobians (see :mod:`casplan.collision.linearization`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol

import fcl
import numpy as np

from casplan.collision.distance import pair_distance
from casplan.collision.pairs import fallback_normal, link_boxes, normal_of, to_local
from casplan.online.slots import Found

if TYPE_CHECKING:
    from casplan.collision.pairs import ObstacleEntry
    from casplan.collision.robot_geometry import LinkShape
    from casplan.collision.world import CollisionWorld
    from casplan.online.kinematics import TrajectoryPoses
    from casplan.online.slots import SlotFiller


class FallbackRows(Protocol):
    """What the FCL fallbacks read of the fast collision rows
    (:class:`casplan.online.collision.FastCollisionRows` is one)."""

    world: CollisionWorld
    query: float
    links: list[str]
    shapes: Shapes
    poses: TrajectoryPoses
    filler: SlotFiller
    stats: dict[str, int]
    t0: np.ndarray
    t1: np.ndarray
    fixed0: np.ndarray
    fixed1: np.ndarray


class Shapes:
    """The link shapes of the rows: moving ones (with their link's index) and static ones.

    Args:
        world: The collision world; links: the moving links (the rows' link order).
    """

    def __init__(self, world, links: list[str]) -> None:
        moving = set(links)
        self.shapes: list[LinkShape] = [s for k in links for s in world.shapes[k]]
        self.link = np.array([links.index(s.link) for s in self.shapes], np.int64)
        self.static: list[LinkShape] = [s for k in world.links if k not in moving
                                        for s in world.shapes[k]]
        self.static_T = [np.asarray(world.link_poses[s.link], float) for s in self.static]
        self.box_c, self.box_h = link_boxes(self.shapes)
        self._objects: dict[tuple[bool, int], tuple[fcl.CollisionObject, object]] = {}

    def fcl_object(self, static: bool, index: int, T_link: np.ndarray):
        """(object, geometry) of a shape placed at its link's pose ``T_link`` (kept for reuse)."""
        key = (static, index)
        found = self._objects.get(key)
        shape = (self.static if static else self.shapes)[index]
        if found is None:
            geom = shape.make_geometry()
            found = (fcl.CollisionObject(geom, fcl.Transform()), geom)
            self._objects[key] = found
        Tw = T_link @ shape.T_link_shape
        found[0].setRotation(Tw[:3, :3])
        found[0].setTranslation(Tw[:3, 3])
        return found


def discrete_pair(rows: FallbackRows, found: Found, run: int, e: int,
                  piece: ObstacleEntry, T: np.ndarray) -> None:
    """Moving shape ``e`` vs an obstacle piece at the run's waypoint."""
    rows.stats["fcl"] += 1
    shape, t = rows.shapes.shapes[e], int(rows.t0[run])
    T_link = T[t, int(rows.shapes.link[e])]
    obj, geom = rows.shapes.fcl_object(False, e, T_link)
    d, p1, p2, _, _ = pair_distance(obj, piece.obj, geom, piece.geom)
    if d >= rows.query:
        return
    normal = normal_of(d, p1, p2, lambda: fallback_normal(obj, piece.obj))
    grad = normal @ rows.poses.point_jacobian(t, shape.link, to_local(T_link, p1))
    key = (shape.link, shape.index, piece.obstacle.name, piece.index)
    found.add(np.array([run]), np.array([d]), rows.filler.margin[[run]], grad[None],
              np.asarray(p1)[None], np.asarray(p2)[None], key, (shape.link, piece.obstacle.name))


def swept_pair(rows: FallbackRows, found: Found, run: int, e: int, piece: ObstacleEntry,
               T: np.ndarray) -> None:
    """Moving shape ``e`` swept over the run's segment vs an obstacle piece."""
    rows.stats["swept_fcl"] += 1
    shape = rows.shapes.shapes[e]
    t0, t1 = int(rows.t0[run]), int(rows.t1[run])
    poses0 = {link: T[t0, i] for i, link in enumerate(rows.links)}
    poses1 = {link: T[t1, i] for i, link in enumerate(rows.links)}
    need = (bool(rows.fixed0[run]), bool(rows.fixed1[run]))
    for c in rows.world.swept_contacts(poses0, poses1, rows.query, [shape.link], need=need):
        if (c.shape, c.obstacle, c.obstacle_shape) != (shape.index, piece.obstacle.name,
                                                       piece.index):
            continue
        margin = float(rows.filler.margin[run])
        if c.distance0 is not None:  # a fixed first waypoint
            margin = min(margin, c.distance0)
        if c.distance1 is not None:
            margin = min(margin, c.distance1)
        g0 = c.normal @ rows.poses.point_jacobian(t0, c.link, c.p0_local)
        g1 = c.normal @ rows.poses.point_jacobian(t1, c.link, c.p1_local)
        grad = np.concatenate([(1 - c.alpha) * g0, c.alpha * g1])
        key = (c.link, c.shape, c.obstacle, c.obstacle_shape, 0)
        found.add(np.array([run]), np.array([c.distance]), np.array([margin]), grad[None],
                  c.point_link[None], c.point_obstacle[None], key, (c.link, c.obstacle))


def self_pair(rows: FallbackRows, found: Found, run: int, pair: tuple[int, int],
              T: np.ndarray) -> None:
    """A self pair (moving shape a; b moving, or static b − E) at the run's waypoint."""
    rows.stats["fcl"] += 1
    sh, t = rows.shapes, int(rows.t0[run])
    a, b = pair
    shape_a, Ta = sh.shapes[a], T[t, int(sh.link[a])]
    oa, ga = sh.fcl_object(False, a, Ta)
    static = b >= len(sh.shapes)
    if static:
        b -= len(sh.shapes)
        shape_b, Tb = sh.static[b], sh.static_T[b]
    else:
        shape_b, Tb = sh.shapes[b], T[t, int(sh.link[b])]
    ob, gb = sh.fcl_object(static, b, Tb)
    d, p1, p2, _, _ = pair_distance(oa, ob, ga, gb)
    if d >= rows.query:
        return
    normal = normal_of(d, p1, p2, lambda: fallback_normal(oa, ob))
    grad = normal @ rows.poses.point_jacobian(t, shape_a.link, to_local(Ta, p1))
    grad = grad - normal @ rows.poses.point_jacobian(t, shape_b.link, to_local(Tb, p2))
    key = (shape_a.link, shape_a.index, shape_b.link, shape_b.index)
    found.add(np.array([run]), np.array([d]), rows.filler.margin[[run]], grad[None],
              np.asarray(p1)[None], np.asarray(p2)[None], key, (shape_a.link, shape_b.link))
