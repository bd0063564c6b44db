"""The robot's visual meshes (URDF ``<visual>`` elements), grouped by link, in link frames.

:class:`casplan.Robot` loads its URDF without meshes (the optimizer needs none); the viewer loads
a second copy with meshes once per URDF file and keeps it for the life of the process.
"""

from __future__ import annotations

import logging
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh
import yourdfpy

_CACHE: dict[str, dict[str, list[LinkVisual]]] = {}
MAX_BRIGHTNESS = 215
"""Mesh colours are scaled down to this channel maximum, so white links show on white."""


class MissingMeshWarning(UserWarning):
    """A visual mesh file of the robot could not be found; the link is shown without it."""


@dataclass(frozen=True)
class LinkVisual:
    """One visual of a link.

    Attributes:
        link: The link's name.
        name: A scene-tree-safe name of the visual (``visual_0`` …).
        vertices: (V, 3) vertices in the link frame [m].
        faces: (F, 3) vertex indices.
        color: RGB 0–255.
    """

    link: str
    name: str
    vertices: np.ndarray
    faces: np.ndarray
    color: tuple[int, int, int]


def _color(mesh: trimesh.Trimesh) -> tuple[int, int, int]:
    rgb = np.asarray(getattr(mesh.visual, "main_color", (200, 200, 200)), float)[:3]
    scale = min(1.0, MAX_BRIGHTNESS / max(float(rgb.max()), 1.0))
    r, g, b = (int(c * scale) for c in rgb)
    return r, g, b


def missing_meshes(urdf: yourdfpy.URDF, handler) -> list[str]:
    """``link: uri`` of every visual mesh whose file cannot be found."""
    missing = []
    for link in urdf.link_map.values():
        for visual in link.visuals:
            mesh = visual.geometry.mesh if visual.geometry is not None else None
            if mesh is None:
                continue
            try:
                found = Path(handler(mesh.filename)).is_file()
            except Exception:  # a handler that cannot resolve the URI at all
                found = False
            if not found:
                missing.append(f"{link.name}: {mesh.filename}")
    return missing


def _load(urdf_path: Path, handler) -> yourdfpy.URDF:
    logger = logging.getLogger("yourdfpy")
    level = logger.level
    logger.setLevel(logging.CRITICAL)  # missing files are reported by missing_meshes
    try:
        return yourdfpy.URDF.load(
            str(urdf_path), filename_handler=handler, load_meshes=True, build_scene_graph=True,
            build_collision_scene_graph=False, load_collision_meshes=False,
        )
    finally:
        logger.setLevel(level)


def link_visuals(robot) -> dict[str, list[LinkVisual]]:
    """The visuals of every link of ``robot`` (a :class:`casplan.Robot`), cached per URDF.

    Missing mesh files raise a :class:`MissingMeshWarning` that names them; the rest is shown.
    """
    key = str(Path(robot.urdf_path).resolve())
    if key not in _CACHE:
        urdf = _load(Path(robot.urdf_path), robot.filename_handler)
        missing = missing_meshes(urdf, robot.filename_handler)
        if missing:
            more = f" (and {len(missing) - 5} more)" if len(missing) > 5 else ""
            shown = "; ".join(missing[:5]) + more
            warnings.warn(f"{robot.name}: mesh files not found, shown without them: {shown}",
                          MissingMeshWarning, stacklevel=2)
        _CACHE[key] = _group(urdf)
    return _CACHE[key]


def _group(urdf: yourdfpy.URDF) -> dict[str, list[LinkVisual]]:
    graph = urdf.scene.graph
    out: dict[str, list[LinkVisual]] = {}
    for geom_name, mesh in urdf.scene.geometry.items():
        if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
            continue
        link = graph.transforms.parents[geom_name]
        T_link_geom = graph.get(frame_to=geom_name, frame_from=link)[0]
        moved = mesh.copy()
        moved.apply_transform(T_link_geom)
        items = out.setdefault(link, [])
        items.append(LinkVisual(link, f"visual_{len(items)}",
                                np.asarray(moved.vertices, np.float32),
                                np.asarray(moved.faces, np.uint32), _color(mesh)))
    return out
