"""Scene-tree nodes: the robot, its ghosts, the end-effector path, targets, obstacles, contacts.

Node names (what a test can look up with ``server.scene.get_handle_by_name``)::

    /robot/<link>                  frame at the shown waypoint; /robot/<link>/visual_<i> meshes
    /trajectory/ghosts/<link>/visual_<i>   one instanced mesh per visual, a faint copy per waypoint
    /trajectory/ee_path            the end effector's path (a line through its waypoint positions)
    /trajectory/waypoints          the end effector's waypoint positions (points)
    /targets/<term>                target poses (frames)
    /scene/<obstacle>              obstacles
    /contacts/segments, /contacts/points, /contacts/normals   contacts at the shown waypoint
"""

from __future__ import annotations

import re

import numpy as np
import trimesh

from casplan.errors import CasplanError

GHOST_COLOR, GHOST_OPACITY = (90, 140, 230), 0.15
OBSTACLE_COLOR = (170, 120, 80)
CLOUD_COLOR = (70, 150, 210)
"""Obstacles made from sensor data (``point_cloud``) are drawn in this colour."""
PATH_COLOR = (230, 120, 20)
TARGET_AXES = 0.12
"""Length of a target frame's axes [m]."""
NORMAL_LENGTH = 0.08
"""Length of a drawn contact normal [m]."""


def node(*parts: str) -> str:
    """A scene-tree path from name parts; characters other than ``[A-Za-z0-9_.-]`` become ``_``."""
    return "/" + "/".join(re.sub(r"[^A-Za-z0-9_.\-]", "_", p) for p in parts)


def wxyz_xyz(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(w, x, y, z) quaternion (4,) and translation (3,) of a rigid transform (4, 4)."""
    from viser import transforms as tf

    return tf.SO3.from_matrix(np.asarray(T)[:3, :3]).wxyz, np.asarray(T)[:3, 3].copy()


def add_robot(server, visuals: dict, links: list[str], T_world_link: np.ndarray) -> dict:
    """Link frames (posed at ``T_world_link`` (n_links, 4, 4)) with their visual meshes.

    Returns:
        Link name → frame handle.
    """
    frames = {}
    for link, T in zip(links, T_world_link, strict=True):
        wxyz, xyz = wxyz_xyz(T)
        frames[link] = server.scene.add_frame(node("robot", link), show_axes=False,
                                              wxyz=wxyz, position=xyz)
        for v in visuals.get(link, []):
            server.scene.add_mesh_simple(node("robot", link, v.name), v.vertices, v.faces,
                                         color=v.color)
    return frames


def _batched_poses(T_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N, 4) quaternions and (N, 3) positions of (N, 4, 4) poses."""
    poses = [wxyz_xyz(T) for T in T_world]
    return np.array([p[0] for p in poses]), np.array([p[1] for p in poses])


def add_ghosts(server, visuals: dict, links: list[str], T_world_link: np.ndarray) -> list:
    """Faint instanced copies of the moving links at every waypoint.

    Args:
        T_world_link: (n_steps, n_links, 4, 4) poses of ``links``.

    Returns:
        The batched-mesh handles, link by link and visual by visual.
    """
    handles = []
    for i, link in enumerate(links):
        wxyzs, xyzs = _batched_poses(T_world_link[:, i])
        for v in visuals.get(link, []):
            handles.append(server.scene.add_batched_meshes_simple(
                node("trajectory", "ghosts", link, v.name), v.vertices, v.faces,
                batched_wxyzs=wxyzs, batched_positions=xyzs, batched_colors=GHOST_COLOR,
                opacity=GHOST_OPACITY, lod="off", cast_shadow=False, receive_shadow=False))
    return handles


def move_ghosts(handles: list, visuals: dict, links: list[str], T_world_link: np.ndarray) -> None:
    """Move the ghosts of :func:`add_ghosts` to new poses (n_steps, n_links, 4, 4)."""
    it = iter(handles)
    for i, link in enumerate(links):
        wxyzs, xyzs = _batched_poses(T_world_link[:, i])
        for _ in visuals.get(link, []):
            handle = next(it)
            handle.batched_wxyzs, handle.batched_positions = wxyzs, xyzs


def add_path(server, ee_path: np.ndarray) -> list:
    """The end effector's path (n_steps, 3) [m]: a line and its waypoints."""
    points = np.asarray(ee_path, np.float32)
    handles = [server.scene.add_point_cloud(node("trajectory", "waypoints"), points,
                                            colors=PATH_COLOR, point_size=0.02,
                                            point_shape="circle")]
    if len(points) >= 2:
        segments = np.stack([points[:-1], points[1:]], axis=1)
        handles.append(server.scene.add_line_segments(node("trajectory", "ee_path"), segments,
                                                      colors=PATH_COLOR, thickness=0.006))
    return handles


def add_targets(server, targets: list) -> list:
    """Target poses as frames ``/targets/<term>``."""
    out = []
    for target in targets:
        wxyz, xyz = wxyz_xyz(target.T_world)
        out.append(server.scene.add_frame(node("targets", target.name), axes_length=TARGET_AXES,
                                          axes_radius=0.006, wxyz=wxyz, position=xyz))
    return out


def _mesh_file(obstacle) -> trimesh.Trimesh | None:
    mesh = trimesh.load(str(obstacle.file), force="mesh")
    return mesh if isinstance(mesh, trimesh.Trimesh) else None


def _cloud_mesh(obstacle) -> trimesh.Trimesh:
    """The convex pieces of a point-cloud obstacle as one mesh."""
    from casplan.collision.shapes import obstacle_shapes

    parts = [trimesh.Trimesh(s.vertices, s.faces, process=False)
             for s in obstacle_shapes(obstacle)]
    mesh = trimesh.util.concatenate(parts)
    assert isinstance(mesh, trimesh.Trimesh)
    return mesh


OBSTACLE_MESHES = {
    "box": lambda o: trimesh.creation.box(extents=o.size),
    "sphere": lambda o: trimesh.creation.icosphere(subdivisions=3, radius=o.radius),
    "cylinder": lambda o: trimesh.creation.cylinder(radius=o.radius, height=o.length),
    "capsule": lambda o: trimesh.creation.capsule(height=o.length, radius=o.radius),
    "mesh": _mesh_file,
    "point_cloud": _cloud_mesh,
}
"""Obstacle type (:data:`casplan.spec.models.OBSTACLE_FIELDS`) → the mesh the viewer draws."""


def _obstacle_mesh(obstacle) -> trimesh.Trimesh | None:
    make = OBSTACLE_MESHES.get(obstacle.type)
    if make is None:
        raise CasplanError(f"obstacle '{obstacle.name}': the viewer cannot draw type "
                           f"'{obstacle.type}' (known: {', '.join(OBSTACLE_MESHES)})")
    return make(obstacle)


def add_obstacles(server, scene) -> dict:
    """The scene's obstacles as meshes ``/scene/<name>`` at their world poses."""
    handles = {}
    for obstacle in scene or []:
        mesh = _obstacle_mesh(obstacle)
        if mesh is None:
            continue
        wxyz, xyz = wxyz_xyz(obstacle.T_world)
        handles[obstacle.name] = server.scene.add_mesh_simple(
            node("scene", obstacle.name), np.asarray(mesh.vertices, np.float32),
            np.asarray(mesh.faces, np.uint32),
            color=CLOUD_COLOR if obstacle.type == "point_cloud" else OBSTACLE_COLOR,
            wxyz=wxyz, position=xyz,
            flat_shading=obstacle.type == "box")
    return handles


def contact_arrays(contacts: list) -> dict[str, np.ndarray]:
    """Segments (N, 2, 3), normals (N, 2, 3), points (2N, 3) and colours of contacts."""
    if not contacts:
        empty = np.zeros((0, 2, 3), np.float32)
        return {"segments": empty, "normals": empty, "points": np.zeros((0, 3), np.float32),
                "colors": np.zeros((0, 3), np.uint8)}
    a = np.array([c.point_a for c in contacts], np.float32)
    b = np.array([c.point_b for c in contacts], np.float32)
    n = np.array([c.normal for c in contacts], np.float32)
    colors = np.array([c.color for c in contacts], np.uint8)
    return {"segments": np.stack([a, b], 1), "normals": np.stack([a, a + NORMAL_LENGTH * n], 1),
            "points": np.concatenate([a, b]), "colors": colors}


def show_contacts(server, contacts: list) -> list:
    """Replace the contact nodes with those of ``contacts`` (witness points, segment, normal)."""
    arr = contact_arrays(contacts)
    if len(arr["colors"]) == 0:
        for part in ("segments", "points", "normals"):
            server.scene.remove_by_name(node("contacts", part))
        return []
    seg_colors = np.repeat(arr["colors"][:, None, :], 2, axis=1)
    return [
        server.scene.add_line_segments(node("contacts", "segments"), arr["segments"],
                                       colors=seg_colors, thickness=0.006),
        server.scene.add_point_cloud(node("contacts", "points"), arr["points"],
                                     colors=np.concatenate([arr["colors"], arr["colors"]]),
                                     point_size=0.025, point_shape="circle"),
        server.scene.add_arrows(node("contacts", "normals"), arr["normals"], colors=arr["colors"],
                                shaft_radius=0.004, head_radius=0.010, head_length=0.02),
    ]
