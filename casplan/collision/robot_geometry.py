"""Collision shapes of a robot's links from the URDF ``<collision>`` elements.

Boxes, spheres and cylinders stay FCL primitives; meshes become one convex hull (``hull``),
convex pieces that cover the mesh (``pieces``), or — ``auto`` — where a hull over-fills a
watertight mesh (:func:`casplan.collision.decompose.needs_pieces`) both: the hull against
obstacles (one shape, as cheap as before) and the pieces against the robot's other links (where
the over-fill makes fixed postures collide), else the hull; per link if asked. A sphere model
(e.g. a spherized Panda) therefore gives sphere shapes. Every shape keeps its core points in the
**link** frame (for swept hulls and the swept prefilter) and a bounding sphere (for the
self-collision prefilter).
"""

from __future__ import annotations

import os
import weakref
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import fcl
import numpy as np

from casplan.collision.shapes import (
    MeshError,
    Shape,
    box_shape,
    cylinder_shape,
    mesh_needs_pieces,
    mesh_shapes,
    sphere_shape,
)
from casplan.errors import RobotModelError, did_you_mean
from casplan.model_files import PackageResolver
from casplan.urdf_model import CollisionElement, read_urdf

if TYPE_CHECKING:
    from casplan.robot import Robot

MODES = ("hull", "pieces", "auto")


@dataclass(frozen=True, eq=False)
class LinkShape:
    """One convex collision shape of a link.

    Attributes:
        link: Link name.
        index: Index among the link's shapes (URDF element order, pieces consecutive).
        kind: ``box``, ``sphere``, ``cylinder`` or ``convex``.
        shape: The shape in its own frame (``shape.make()`` gives a new FCL geometry).
        T_link_shape: Pose of the shape frame in the link frame (4, 4) (the URDF origin).
        vertices: (N, 3) core points in the link frame [m] (hull vertices, box corners, the
            sphere centre, a cylinder's circumscribed prism).
        radius: Bounding-sphere radius about ``center`` [m].
        center: Bounding-sphere centre in the link frame (3,) [m].
        element: Index of the URDF ``<collision>`` element it comes from.
        source: The mesh file, or "" for primitives.
        role: ``both``; or, for a mesh the ``auto`` mode splits, ``obstacles`` (its hull,
            checked against obstacles) and ``self`` (its covering pieces, checked against the
            robot's other links, where a hull's over-fill makes fixed postures collide).
    """

    link: str
    index: int
    kind: str
    shape: Shape
    T_link_shape: np.ndarray
    vertices: np.ndarray
    radius: float
    center: np.ndarray
    element: int = 0
    source: str = ""
    role: str = "both"

    @property
    def inflate(self) -> float:
        """Radius around the core points [m] (sphere radius; 0 for polyhedra)."""
        return self.shape.inflate

    def make_geometry(self) -> fcl.CollisionGeometry:
        """A new FCL geometry instance of this shape (in the shape frame)."""
        return self.shape.make()


def _link_shape(
    link: str, index: int, shape: Shape, T: np.ndarray, element: int, source: str = "",
    role: str = "both",
) -> LinkShape:
    """A LinkShape with link-frame core points and a bounding sphere about their box centre."""
    V = shape.vertices @ T[:3, :3].T + T[:3, 3]
    center = (V.min(axis=0) + V.max(axis=0)) / 2.0
    radius = float(np.linalg.norm(V - center, axis=1).max()) + shape.inflate + shape.excess
    return LinkShape(link, index, shape.kind, shape, T, V, radius, center, element, source, role)


Resolver = Callable[[str], "str | None"]


def _element_shapes(
    owner: str, link: str, element: CollisionElement, mode: str, resolve: Resolver
) -> tuple[list[tuple[Shape, str]], str]:
    """(shape, role) of one ``<collision>`` element (and the mesh file, if any)."""
    if element.kind == "box":
        return [(box_shape(element.dims), "both")], ""
    if element.kind == "sphere":
        return [(sphere_shape(element.dims[0]), "both")], ""
    if element.kind == "cylinder":
        return [(cylinder_shape(element.dims[0], element.dims[1]), "both")], ""
    if element.kind != "mesh" or element.filename is None:
        raise RobotModelError(f"link '{link}' of {owner}: a <collision> has no geometry")
    uri = element.filename
    path = resolve(uri)
    if path is None or not Path(path).is_file():
        raise RobotModelError(f"link '{link}' of {owner}: collision mesh '{uri}' not found")
    if mode == "pieces":
        _require_watertight(owner, link, path)
    scale = element.scale
    try:
        if mode == "auto":
            if not mesh_needs_pieces(path, scale):
                return [(s, "both") for s in mesh_shapes(path, scale, "hull")], str(path)
            return ([(s, "obstacles") for s in mesh_shapes(path, scale, "hull")]
                    + [(s, "self") for s in mesh_shapes(path, scale, "pieces")]), str(path)
        return [(s, "both") for s in mesh_shapes(path, scale, mode)], str(path)
    except MeshError as err:
        raise RobotModelError(f"link '{link}' of {owner}: {err}") from err


def _require_watertight(owner: str, link: str, path: str) -> None:
    """V-HACD needs closed meshes; name the link and suggest a per-link hull otherwise."""
    import trimesh

    try:
        closed = trimesh.load_mesh(path).is_watertight
    except Exception as err:  # trimesh raises many types on unreadable files
        raise RobotModelError(f"link '{link}' of {owner}: cannot read {path}: {err}") from err
    if not closed:
        raise RobotModelError(
            f"link '{link}' of {owner}: collision mesh {path} is not watertight, so it "
            f"cannot be decomposed into pieces; use per_link={{'{link}': 'hull'}}"
        )


def _collision_source(
    robot: Robot, urdf: str | os.PathLike | None
) -> tuple[dict[str, list[CollisionElement]], Resolver]:
    """(link name → its collision elements, URI resolver) of the robot's URDF or of ``urdf``."""
    if urdf is None:
        handler = robot.filename_handler
        return robot.model.collisions, getattr(handler, "resolve", handler)
    path = Path(urdf)
    model = read_urdf(path, "collision URDF")
    unknown = [name for name in model.collisions if name not in robot.link_names]
    if unknown:
        raise RobotModelError(
            f"collision URDF {path}: link '{unknown[0]}' is not a link of "
            f"{robot.name}{did_you_mean(unknown[0], robot.link_names)}"
        )
    return model.collisions, PackageResolver(path.parent).resolve


def _check_modes(robot: Robot, mode: str, per_link: dict[str, str] | None) -> None:
    for name, value in [
        ("mode", mode),
        *[(f"per_link['{k}']", v) for k, v in (per_link or {}).items()],
    ]:
        if value not in MODES:
            raise RobotModelError(
                f"{name}: unknown collision mode '{value}'; expected {' or '.join(MODES)}"
            )
    for link in per_link or {}:
        if link not in robot.link_names:
            raise RobotModelError(
                f"per_link: unknown link '{link}' of {robot.name}"
                f"{did_you_mean(link, robot.link_names)}"
            )


def link_shapes(
    robot: Robot,
    mode: str = "hull",
    per_link: dict[str, str] | None = None,
    urdf: str | os.PathLike | None = None,
) -> dict[str, list[LinkShape]]:
    """Collision shapes of every link with ``<collision>`` elements.

    Args:
        robot: The robot (its ``filename_handler`` resolves ``package://`` URIs).
        mode: ``hull`` (one convex hull per mesh), ``pieces`` (covering V-HACD pieces per
            mesh) or ``auto`` (pieces where the hull over-fills a watertight mesh).
        per_link: Link → mode overrides.
        urdf: Another URDF with the same link names whose collision elements are used instead
            (e.g. a spherized model); its meshes resolve relative to its own folder.

    Returns:
        Link → its shapes, links in URDF order; links without collision geometry are absent.

    Raises:
        RobotModelError: Unknown modes or links, missing or unusable meshes (naming the link).
    """
    _check_modes(robot, mode, per_link)
    key = (mode, tuple(sorted((per_link or {}).items())), None if urdf is None else str(urdf))
    known = _SHAPES.setdefault(robot, {})
    if key not in known:
        known[key] = _read_link_shapes(robot, mode, per_link, urdf)
    return dict(known[key])


_SHAPES: weakref.WeakKeyDictionary[Robot, dict[tuple, dict[str, list[LinkShape]]]] = (
    weakref.WeakKeyDictionary())
"""Link shapes per robot and (mode, per-link modes, URDF): read once (a LinkShape is frozen; each
world makes its own FCL objects from it)."""


def _read_link_shapes(robot: Robot, mode: str, per_link: dict[str, str] | None,
                      urdf: str | os.PathLike | None) -> dict[str, list[LinkShape]]:
    links, resolve = _collision_source(robot, urdf)
    out: dict[str, list[LinkShape]] = {}
    for link in robot.link_names:
        shapes: list[LinkShape] = []
        for element, collision in enumerate(links.get(link, [])):
            T = collision.origin
            geoms, file = _element_shapes(
                robot.name, link, collision, (per_link or {}).get(link, mode), resolve
            )
            shapes += [
                _link_shape(link, len(shapes) + k, s, T, element, file, role)
                for k, (s, role) in enumerate(geoms)
            ]
        if shapes:
            out[link] = shapes
    return out
