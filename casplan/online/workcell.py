"""A workcell of casplan's own for online replanning: an arm on a 2-axis gantry, and a person.

The robot is example-robot-data's UR5 (BSD; its URDF, meshes and SRDF), hung upside down from a
gantry composed in memory: ``world → gantry_x`` (prismatic along x) ``→ gantry_y`` (prismatic
along y) ``→ flange`` (fixed, flipped, 1.9 m up) ``→ base_link``, the arm's own fixed
``world_joint`` replaced. The URDF is edited with lxml and loaded by yourdfpy from memory, so no
file is written; the arm's meshes resolve through its own package. The cell holds two tables and
a person (a 0.3 m × 1.8 m cylinder) who walks across the arm's path
(:func:`person_position`); the task moves the tool from above one table to above the other.
"""

from __future__ import annotations

import copy
import io
import math

import numpy as np
import yourdfpy
from lxml import etree

from casplan.model_files import KNOWN_ROBOTS, PackageResolver, erd_robots_dir
from casplan.robot import Robot
from casplan.scene import Obstacle, Scene
from casplan.sym import pose_matrix

ARM = "ur5"
GANTRY = ("gantry_x", "gantry_y")
"""The gantry's joints: travel along world x and y [m]."""
GANTRY_RANGE = ((0.0, 3.0), (0.0, 2.0))
"""Their limits [m]."""
HEIGHT = 1.9
"""Height of the gantry flange above the floor [m]."""
ARM_JOINTS = ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint",
              "wrist_2_joint", "wrist_3_joint")
START = np.array([0.3, 1.0, 0.0, -1.4, 0.5, -0.7, 1.57, 0.0])
"""Start: the tool pointing down 22 cm above the first table (gantry x, y [m], then the arm
[rad])."""
GOAL_Q = np.array([2.7, 1.0, math.pi, -1.4, 0.5, -0.7, 1.57, 0.0])
"""The configuration whose tool0 pose is the goal: the same above the second table."""
PERSON = "person"


def _element(tag: str, **attrs: str) -> etree._Element:
    node = etree.Element(tag)
    for key, value in attrs.items():
        node.set(key, value)
    return node


def _joint(name: str, kind: str, parent: str, child: str, xyz: str = "0 0 0",
           rpy: str = "0 0 0", axis: str = "1 0 0", limits: tuple[float, float] | None = None
           ) -> etree._Element:
    joint = _element("joint", name=name, type=kind)
    joint.append(_element("origin", xyz=xyz, rpy=rpy))
    joint.append(_element("parent", link=parent))
    joint.append(_element("child", link=child))
    if kind != "fixed":
        joint.append(_element("axis", xyz=axis))
    if limits is not None:
        joint.append(_element("limit", lower=str(limits[0]), upper=str(limits[1]), effort="100",
                              velocity="1.0"))
    return joint


def _visual_box(link: etree._Element, size: str, xyz: str) -> None:
    visual = _element("visual")
    visual.append(_element("origin", xyz=xyz, rpy="0 0 0"))
    geometry = _element("geometry")
    geometry.append(_element("box", size=size))
    visual.append(geometry)
    link.append(visual)


def gantry_urdf(arm: str = ARM) -> bytes:
    """The composed URDF (see the module docstring) as bytes."""
    path = erd_robots_dir() / KNOWN_ROBOTS[arm][0]
    root = etree.parse(str(path)).getroot()
    for joint in root.findall("joint"):
        if joint.find("parent").get("link") == "world":
            root.remove(joint)
    (x_range, y_range) = GANTRY_RANGE
    carriage, bridge, flange = (_element("link", name=n) for n in
                                ("gantry_carriage", "gantry_bridge", "gantry_flange"))
    _visual_box(bridge, "0.3 0.3 0.2", "0 0 0")
    _visual_box(carriage, f"0.3 {y_range[1] + 0.6} 0.15", f"0 {y_range[1] / 2} 0.15")
    root.extend([carriage, bridge, flange])
    root.append(_joint(GANTRY[0], "prismatic", "world", "gantry_carriage",
                       xyz=f"0 0 {HEIGHT + 0.2}", axis="1 0 0", limits=x_range))
    root.append(_joint(GANTRY[1], "prismatic", "gantry_carriage", "gantry_bridge",
                       axis="0 1 0", limits=y_range))
    root.append(_joint("gantry_flange_joint", "fixed", "gantry_bridge", "gantry_flange",
                       xyz="0 0 -0.2", rpy=f"{math.pi} 0 0"))
    root.append(_joint("gantry_to_arm", "fixed", "gantry_flange", "base_link"))
    root.set("name", f"{arm}_gantry")
    return etree.tostring(root)


def load_gantry_arm(arm: str = ARM) -> Robot:
    """The arm on its gantry as a :class:`casplan.Robot` (the arm's SRDF pairs apply)."""
    path = erd_robots_dir() / KNOWN_ROBOTS[arm][0]
    resolver = PackageResolver(path.parent)
    model = yourdfpy.URDF.load(io.BytesIO(gantry_urdf(arm)), build_scene_graph=False,
                               load_meshes=False, build_collision_scene_graph=False,
                               load_collision_meshes=False, filename_handler=resolver)
    return Robot.from_yourdfpy(model, path, erd_robots_dir() / KNOWN_ROBOTS[arm][1],
                               name=f"{arm}_gantry", resolver=resolver)


def person_position(i: int) -> np.ndarray:
    """Where the person is before tick i: walking back and forth across the cell along y at
    x = 1.5, at 5 cm per tick [m]."""
    y = 1.0 + 1.4 * math.sin(0.05 * i)
    return np.array([1.5, y, 0.9])


def scene() -> Scene:
    """Two tables and the person (at tick 0)."""
    tables = [Obstacle(f"table_{k}", "box", size=np.array([0.6, 1.0, 0.05]),
                       T_world=pose_matrix([x, 1.0, 0.75], [1, 0, 0, 0]))
              for k, x in ((1, 0.7), (2, 2.3))]
    person = Obstacle(PERSON, "cylinder", radius=0.3, length=1.8,
                      T_world=pose_matrix(person_position(0).tolist(), [1, 0, 0, 0]))
    return Scene([*tables, person])


def workcell_spec(robot: Robot, n_steps: int = 12) -> dict:
    """From :data:`START` to the tool0 pose of :data:`GOAL_Q`: the start a term parameter
    (``start``), squared velocity cost, continuous collision (margin 5 cm)."""
    from scipy.spatial.transform import Rotation

    dofs = list(GANTRY) + list(ARM_JOINTS)
    T = robot.kinematics(dofs).link_transform_numeric("tool0", GOAL_Q)
    qx, qy, qz, qw = Rotation.from_matrix(T[:3, :3]).as_quat()
    return {
        "basic_info": {"n_steps": n_steps, "manip": "+".join(dofs), "start_fixed": False},
        "costs": [{"name": "joint_velocity", "type": "joint_vel", "params": {"coeffs": [1]}}],
        "constraints": [
            {"name": "start", "type": "joint_pos", "params": {
                "vals": START.tolist(), "coeffs": [5], "timestep": 0, "parameter": "start"}},
            {"name": "goal", "type": "pose", "params": {
                "link": "tool0", "xyz": T[:3, 3].tolist(), "wxyz": [qw, qx, qy, qz]}},
            {"name": "collision", "type": "collision", "params": {
                "coeffs": [10], "dist_pen": [0.05], "max_contacts": 1, "query_distance": 0.15,
                "self_collision": False}}],
        "init_info": {"type": "straight_line", "endpoint": GOAL_Q.tolist()},
    }


def workcell_problem(robot: Robot | None = None, n_steps: int = 12):
    """The compiled workcell problem (the robot at :data:`START`)."""
    from casplan.compiler import compile as compile_problem

    robot = robot or load_gantry_arm()
    robot.set_joint_values(START, list(GANTRY) + list(ARM_JOINTS))
    return compile_problem(workcell_spec(robot, n_steps), robot, copy.deepcopy(scene()))
