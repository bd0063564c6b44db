"""The quality of a plan: its dense clearance to obstacles, its smoothness.

:func:`dense_clearance` is independent of the planner's own view (waypoints, swept hulls,
closed forms): the segments between waypoints are sampled in joint space, finely enough that
no joint moves more than ``max_joint_step`` and no point of a link's collision shapes more than
``max_point_step`` between samples (the bound of :mod:`casplan.check`: a box's corners bound
the displacement of every point inside), and at every sample FCL (GJK/EPA on the actual shapes)
measures the robot–obstacle distances of the pairs their AABBs do not rule out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import fcl
import numpy as np

from casplan.collision.distance import pair_distance
from casplan.collision.pairs import aabb_gap, link_boxes

if TYPE_CHECKING:
    from casplan.problem import Problem


@dataclass(frozen=True)
class Clearance:
    """What :func:`dense_clearance` found.

    Attributes:
        distance: The smallest robot–obstacle distance over all samples [m] (negative when in
            collision); ``query`` when nothing came closer (a lower bound then).
        samples: Configurations checked.
        segment: Waypoint index t of the segment t → t+1 where it occurs (None if none).
        fraction: Where along that segment.
        link, obstacle: The pair.
    """

    distance: float
    samples: int
    segment: int | None = None
    fraction: float = 0.0
    link: str = ""
    obstacle: str = ""


def sum_dq2(trajectory: np.ndarray) -> float:
    """Σₖ ‖q[k+1] − q[k]‖² of a (T, n) trajectory [rad² or m²]."""
    return float((np.diff(np.asarray(trajectory, float), axis=0) ** 2).sum())


def _corners(problem: Problem) -> tuple[np.ndarray, np.ndarray]:
    """Link-frame box corners of every moving link's shapes (M, 3) and their link index."""
    ctx = problem.collision
    world, links = ctx.world, ctx.poser.links
    points, owner = [], []
    for k, link in enumerate(links):
        shapes = world.shapes.get(link, [])
        if not shapes:
            continue
        c, h = link_boxes(shapes)
        signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
        for ci, hi in zip(c, h, strict=True):
            points.append(ci + signs * hi)
            owner.append(np.full(8, k))
    if not points:
        return np.zeros((0, 3)), np.zeros(0, np.int64)
    return np.vstack(points), np.concatenate(owner)


def _samples(problem: Problem, q0: np.ndarray, q1: np.ndarray, corners, joint_step: float,
             point_step: float) -> tuple[np.ndarray, np.ndarray]:
    """(fractions, poses (S, n_links, 4, 4)) of a segment sampled finely enough."""
    ctx = problem.collision
    n = max(1, math.ceil(float(np.max(np.abs(q1 - q0), initial=0.0)) / joint_step))
    v, owner = corners
    while True:
        f = np.linspace(0.0, 1.0, n + 1)
        Q = (1 - f)[:, None] * q0 + f[:, None] * q1
        T = ctx.poser.poses_many(Q, ctx.params)
        if len(v) == 0 or n >= 20_000:
            return f, T
        chosen = T[:, owner]
        world = (chosen[..., :3, :3] @ v[None, :, :, None])[..., 0] + chosen[..., :3, 3]
        worst = float(np.sqrt((np.diff(world, axis=0) ** 2).sum(axis=2)).max())
        if worst <= point_step:
            return f, T
        n = math.ceil(n * worst / point_step * 1.05)


def dense_clearance(problem: Problem, trajectory: np.ndarray, obstacles: list[str] | None = None,
                    max_joint_step: float = 0.01, max_point_step: float = 0.01,
                    query: float = 0.5) -> Clearance:
    """The smallest distance between the robot and the obstacles along a trajectory, densely.

    All samples' link poses come from one FK call; each shape's world AABB at every sample is
    compared with each obstacle piece's (an exact lower bound), and only pairs the bound does
    not rule out are measured with FCL.

    Args:
        problem: The problem (its collision world and the obstacles as they are now).
        trajectory: (T, n_dof) waypoints.
        obstacles: Names of the obstacles to measure (default: all).
        max_joint_step: Largest joint change between samples [rad or m].
        max_point_step: Largest displacement of a collision-shape point between samples [m].
        query: Distances beyond this are not measured [m].
    """
    ctx = problem.collision
    world, links = ctx.world, ctx.poser.links
    traj = np.asarray(trajectory, float).reshape(-1, problem.n_dof)
    corners = _corners(problem)
    where, poses = [], []
    for t in range(max(len(traj) - 1, 1)):
        q0, q1 = traj[t], traj[min(t + 1, len(traj) - 1)]
        fractions, T = _samples(problem, q0, q1, corners, max_joint_step, max_point_step)
        first = 0 if t == 0 else 1
        where += [(t, float(f)) for f in fractions[first:]]
        poses.append(T[first:])
    T = np.concatenate(poses)
    pieces = [(k, e) for k, e in enumerate(world.obstacle_entries)
              if obstacles is None or e.obstacle.name in obstacles]
    best = Clearance(query, len(T))
    shapes = [(links.index(s.link), s) for link in links for s in world.shapes.get(link, [])]
    if not pieces or not shapes:
        return best
    c, h = link_boxes([s for _, s in shapes])
    index = np.array([i for i, _ in shapes])
    Ts = T[:, index]
    cw = np.einsum("seij,ej->sei", Ts[..., :3, :3], c) + Ts[..., :3, 3]
    ext = np.einsum("seij,ej->sei", np.abs(Ts[..., :3, :3]), h)
    rows = [k for k, _ in pieces]
    gap = aabb_gap((cw - ext)[:, :, None], (cw + ext)[:, :, None],
                   world.obstacle_lo[rows][None, None], world.obstacle_hi[rows][None, None])
    for s_idx, e_idx, p_idx in zip(*np.nonzero(gap < query), strict=True):
        shape, piece = shapes[e_idx][1], pieces[p_idx][1]
        obj, geom = _object(shape)
        Tw = Ts[s_idx, e_idx] @ shape.T_link_shape
        obj.setRotation(Tw[:3, :3])
        obj.setTranslation(Tw[:3, 3])
        d = pair_distance(obj, piece.obj, geom, piece.geom)[0]
        if d < best.distance:
            t, f = where[s_idx]
            best = Clearance(float(d), len(T), t, f, shape.link, piece.obstacle.name)
    return best


_OBJECTS: dict[int, tuple] = {}


def _object(shape) -> tuple:
    """An FCL object of a link shape for the check (made once per shape)."""
    key = id(shape)
    if key not in _OBJECTS:
        geom = shape.make_geometry()
        _OBJECTS[key] = (fcl.CollisionObject(geom, fcl.Transform()), geom, shape)
    return _OBJECTS[key][:2]
