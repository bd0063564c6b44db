"""tesseract's online-planning benchmark: the gantry workcell, its human, and the problem.

The scene (URDF + SRDF + IRB2400 meshes, Apache-2.0, Southwest Research Institute /
ROS-Industrial) is tesseract's ``online_planning_example``: an underslung 2-axis gantry carrying
an upside-down ABB IRB2400 (group ``manipulator``, 8 DOF) and a "human" cylinder (r = 0.5 m,
2 m tall) on two prismatic joints outside the group. casplan loads the URDF **without** the
human and its joints (and the unused ``target_*`` links): the human becomes a scene obstacle at
its joints' zero pose, moved through
:meth:`casplan.collision.CollisionContext.move_obstacle` like any obstacle. One difference from
tesseract's ACM follows: an obstacle is checked against every robot link, where tesseract's SRDF
pairs the human with ``robot_estop_zone`` only (the zone's r = 2 m cylinder holds the arm, so
the estop pair stays the closest).

``package://tesseract/support/<x>`` resolves to ``<scene dir>/<x>``. :func:`scene_dir` is the one
place the scene is looked up.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

import numpy as np
import yourdfpy
from lxml import etree
from scipy.spatial.transform import Rotation

from casplan.errors import RobotModelError
from casplan.model_files import PackageResolver
from casplan.robot import Robot
from casplan.scene import Obstacle, Scene

SCENE_NAME = "tesseract_online_planning"
URDF_FILE = "urdf/online_planning_example.urdf"
SRDF_FILE = "urdf/online_planning_example.srdf"
HUMAN_LINKS = ("human_x", "human_y", "human_estop_zone")
"""The human's links in the URDF: two prismatic carriers and the zone cylinder."""
UNUSED_LINKS = ("target_x", "target_y", "target_z")
"""Links of the URDF with no geometry and no role in the benchmark."""
HUMAN = "human"
"""The human obstacle's name in the scene."""
GROUP = "manipulator"
START = np.zeros(8)
"""The start configuration [m, m, rad × 6]."""
TARGET_Q = np.array([5.5, 3.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
"""The joint values whose tool0 pose is the target (only the pose is constrained)."""
MODES = ("discrete", "continuous", "none")
"""Collision modes of the benchmark problem: per waypoint, swept per segment, none."""


def scene_dir() -> Path:
    """The benchmark scene's folder, shipped with casplan (``casplan/data/scenes/…``).

    Raises:
        DataNotFoundError: When the packaged copy is missing (the message names the path).
    """
    from casplan import data

    return data.data_path(f"scenes/{SCENE_NAME}")


class SupportResolver(PackageResolver):
    """``package://tesseract/support/<x>`` → ``<scene dir>/<x>``; other URIs as usual."""

    PREFIX = "package://tesseract/support/"

    def __init__(self, root: Path) -> None:
        super().__init__(root / "urdf")
        self.root = root

    def resolve(self, fname: str) -> str | None:
        if fname.startswith(self.PREFIX):
            path = self.root / fname[len(self.PREFIX):]
            return str(path) if path.is_file() else None
        return super().resolve(fname)


def _without(root: Any, links: tuple[str, ...]) -> None:
    """Remove ``links`` and every joint whose child is one of them from a URDF element tree."""
    for element in list(root):
        child = element.find("child")
        if (element.tag == "link" and element.get("name") in links) or (
                element.tag == "joint" and child is not None and child.get("link") in links):
            root.remove(element)


def _human_geometry(root: Any) -> tuple[float, float, np.ndarray]:
    """(radius, length, axis centre at the joints' zero) of the human zone, from the URDF."""
    link = root.find("link[@name='human_estop_zone']")
    cylinder = None if link is None else link.find("collision/geometry/cylinder")
    if cylinder is None:
        raise RobotModelError(f"{URDF_FILE}: no collision cylinder on link human_estop_zone")
    centre = np.zeros(3)
    for joint in ("human_x_joint", "human_y_joint", "human_estop_zone"):
        origin = root.find(f"joint[@name='{joint}']/origin")
        centre += np.array([float(v) for v in origin.get("xyz", "0 0 0").split()])
    origin = link.find("collision/origin")
    if origin is not None:
        centre += np.array([float(v) for v in origin.get("xyz", "0 0 0").split()])
    return float(cylinder.get("radius")), float(cylinder.get("length")), centre


def load_workcell(folder: Path | None = None) -> tuple[Robot, Obstacle]:
    """The gantry robot (URDF without the human, SRDF groups and ACM) and the human obstacle.

    Args:
        folder: The scene folder (default :func:`scene_dir`).

    Raises:
        RobotModelError: Missing or malformed scene files.
    """
    root_dir = folder or scene_dir()
    tree = etree.parse(str(root_dir / URDF_FILE))
    root = tree.getroot()
    radius, length, centre = _human_geometry(root)
    _without(root, HUMAN_LINKS + UNUSED_LINKS)
    resolver = SupportResolver(root_dir)
    model = yourdfpy.URDF.load(io.BytesIO(etree.tostring(root)), build_scene_graph=False,
                               load_meshes=False, build_collision_scene_graph=False,
                               load_collision_meshes=False, filename_handler=resolver)
    robot = Robot.from_yourdfpy(model, root_dir / URDF_FILE, root_dir / SRDF_FILE,
                                resolver=resolver)
    if robot.unresolved_uris:
        raise RobotModelError(f"{URDF_FILE}: unresolved meshes {robot.unresolved_uris[:3]}")
    human = Obstacle(HUMAN, "cylinder", radius=radius, length=length,
                     T_world=translation(centre), source="tesseract human_estop_zone")
    return robot, human


def translation(xyz: Any) -> np.ndarray:
    """The 4 × 4 pose of a pure translation [m]."""
    T = np.eye(4)
    T[:3, 3] = np.asarray(xyz, float).reshape(3)
    return T


def target_pose(robot: Robot) -> tuple[list[float], list[float]]:
    """(xyz, wxyz) of tool0 at :data:`TARGET_Q`: the benchmark's goal."""
    T = robot.kinematics(GROUP).link_transform_numeric("tool0", TARGET_Q)
    qx, qy, qz, qw = Rotation.from_matrix(T[:3, :3]).as_quat()
    return T[:3, 3].tolist(), [float(qw), float(qx), float(qy), float(qz)]


def benchmark_spec(robot: Robot, mode: str = "continuous", n_steps: int = 12, stride: int = 1,
                   margin: float = 0.1, buffer: float = 0.1) -> dict:
    """The reference problem (online_planning_reference.md §4) as a casplan spec.

    Start equality on waypoint 0 (coefficient 5, a term parameter ``start`` so a replanner can
    move it), tool0 pose equality on the last waypoint, squared joint-velocity cost (coefficient
    1), and — unless ``mode`` is ``none`` — a collision constraint (coefficient 10, margin
    ``margin``, contacts within margin + ``buffer``, one contact per waypoint or segment,
    self pairs with the same margin): per waypoint 1 … T−1 (``discrete``) or swept per segment
    (``continuous``). Straight-line initialization to :data:`TARGET_Q`.
    """
    if mode not in MODES:
        raise ValueError(f"mode: expected one of {', '.join(MODES)}, got {mode!r}")
    xyz, wxyz = target_pose(robot)
    constraints: list[dict] = [
        {"name": "home_position", "type": "joint_pos",
         "params": {"vals": START.tolist(), "coeffs": [5], "timestep": 0, "parameter": "start"}},
        {"name": "target_pose", "type": "pose",
         "params": {"link": "tool0", "xyz": xyz, "wxyz": wxyz, "timestep": n_steps - 1}},
    ]
    if mode != "none":
        constraints.append({"name": "collision", "type": "collision", "params": {
            "coeffs": [10], "dist_pen": [margin], "continuous": mode == "continuous",
            "first_step": 0 if mode == "continuous" else 1, "query_distance": margin + buffer,
            "max_contacts": 1, "self_dist_pen": margin, "stride": stride}})
    return {"basic_info": {"n_steps": n_steps, "manip": GROUP, "start_fixed": False},
            "costs": [{"name": "joint_velocity", "type": "joint_vel", "params": {"coeffs": [1]}}],
            "constraints": constraints,
            "init_info": {"type": "straight_line", "endpoint": TARGET_Q.tolist()},
            "solver": {"type": "sqp", "qp": "osqp"}}


def benchmark_problem(mode: str = "continuous", n_steps: int = 12, stride: int = 1,
                      workcell: tuple[Robot, Obstacle] | None = None, **spec_args: float):
    """The compiled reference problem with the human at its joints' zero (world (3, 4)).

    Args:
        mode: ``discrete``, ``continuous`` or ``none`` (see :func:`benchmark_spec`).
        n_steps: Waypoints (12 in the reference).
        stride: Collision on every stride-th waypoint or segment only.
        workcell: A loaded (robot, human) pair to reuse (default: :func:`load_workcell`).
        **spec_args: ``margin`` and ``buffer`` of :func:`benchmark_spec` [m].
    """
    import copy

    from casplan.compiler import compile as compile_problem

    robot, human = workcell if workcell is not None else load_workcell()
    robot.set_joint_values(START, GROUP)
    scene = Scene([copy.deepcopy(human)])
    return compile_problem(benchmark_spec(robot, mode, n_steps, stride, **spec_args), robot,
                           scene)
