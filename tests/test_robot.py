"""Tests of casplan.robot and casplan.kinematics: loading, groups, limits, state and FK."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
import yourdfpy
from scipy.spatial.transform import Rotation

from casplan.errors import RobotModelError
from casplan.kinematics import Kinematics
from casplan.robot import KNOWN_ROBOTS, PackageResolver, Robot, erd_robots_dir

NAMES = ["pr2", "panda", "talos", "ur5"]
RIGHTARM = [
    "r_shoulder_pan_joint",
    "r_shoulder_lift_joint",
    "r_upper_arm_roll_joint",
    "r_elbow_flex_joint",
    "r_forearm_roll_joint",
    "r_wrist_flex_joint",
    "r_wrist_roll_joint",
]
BASE = ["base_x", "base_y", "base_yaw"]
FLOATING = ["base_x", "base_y", "base_z", "base_yaw", "base_pitch", "base_roll"]


@pytest.fixture(scope="module")
def robots() -> dict[str, Robot]:
    return {name: Robot.load(name) for name in NAMES}


@pytest.fixture(scope="module")
def references(robots: dict[str, Robot]) -> dict[str, yourdfpy.URDF]:
    """yourdfpy models with a scene graph (for get_transform), meshes not loaded."""
    return {
        name: yourdfpy.URDF.load(
            str(robot.urdf_path),
            build_scene_graph=True,
            load_meshes=False,
            build_collision_scene_graph=False,
            load_collision_meshes=False,
            filename_handler=robot.filename_handler,
        )
        for name, robot in robots.items()
    }


@pytest.fixture()
def pr2(robots: dict[str, Robot]):
    """The shared PR2, restored to its initial state after the test."""
    robot = robots["pr2"]
    saved = robot.joint_values(robot.dof_names)
    active = list(robot.active_dofs)
    yield robot
    robot.set_joint_values(saved, robot.dof_names)
    robot.set_active_dofs(active)


def _random_config(robot: Robot, rng: np.random.Generator) -> np.ndarray:
    lower, upper = robot.dof_limits(robot.joint_names)
    return rng.uniform(np.clip(lower, -math.pi, math.pi), np.clip(upper, -math.pi, math.pi))


def _planar(x: float, y: float, yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0, x], [s, c, 0, y], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def _base_matrix(robot: Robot) -> np.ndarray:
    """World pose of the URDF root from the base DOFs, computed independently (scipy)."""
    if robot.base.kind == "planar":
        return _planar(*robot.base_pose)
    x, y, z, yaw, pitch, roll = robot.base_pose
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_matrix()
    T[:3, 3] = [x, y, z]
    return T


def _check_all_links(robot: Robot, ref: yourdfpy.URDF, kin: Kinematics) -> None:
    """Every link's casplan world pose equals yourdfpy's, premultiplied by the planar base."""
    ref.update_cfg({n: v for n, v in zip(robot.joint_names, robot.joint_values(), strict=True)})
    q, p = robot.joint_values(kin.dofs), kin.parameter_values()
    base = _base_matrix(robot)
    for link in robot.link_names:
        got = np.asarray(kin.link_transform(link)(q, p))
        want = base @ ref.get_transform(link, robot.root_link)
        np.testing.assert_allclose(got, want, atol=1e-9, rtol=0, err_msg=link)


# ---------------------------------------------------------------- loading


@pytest.mark.parametrize("name", NAMES)
def test_load_by_name(robots: dict[str, Robot], name: str) -> None:
    robot = robots[name]
    assert robot.name == name
    assert robot.srdf_path is not None and robot.srdf_path.is_file()
    assert robot.unresolved_uris == []
    assert robot.root_link in robot.link_names
    assert robot.active_dofs == robot.joint_names
    base = FLOATING if name == "talos" else BASE
    assert robot.dof_names == [*robot.joint_names, *base]
    assert robot.base.kind == ("floating" if name == "talos" else "planar")
    assert robot.groups["base"] == BASE


def test_model_sizes(robots: dict[str, Robot]) -> None:
    assert len(robots["pr2"].joint_names) == 20 and len(robots["pr2"].mimic_joints) == 10
    assert len(robots["panda"].joint_names) == 8
    assert len(robots["ur5"].joint_names) == 6
    assert robots["pr2"].root_link == "base_footprint"
    assert len(robots["pr2"].disabled_collision_pairs) > 1000
    assert frozenset(("base_link", "torso_lift_link")) in robots["pr2"].disabled_collision_pairs
    assert robots["talos"].named_states["half_sitting"]["leg_left_4_joint"] == pytest.approx(
        0.859395
    )
    assert "root_joint" not in robots["talos"].named_states["half_sitting"]


def test_load_by_path_finds_srdf_beside(tmp_path: Path) -> None:
    urdf_rel, srdf_rel = KNOWN_ROBOTS["panda"]
    shutil.copy(erd_robots_dir() / urdf_rel, tmp_path / "mypanda.urdf")
    shutil.copy(erd_robots_dir() / srdf_rel, tmp_path / "mypanda.srdf")
    robot = Robot.load(tmp_path / "mypanda.urdf")
    assert robot.name == "panda"
    assert robot.srdf_path == tmp_path / "mypanda.srdf"
    assert "arm_and_hand" in robot.groups
    assert robot.unresolved_uris == []  # package://example-robot-data/... still resolves


def test_load_by_path_with_srdf_argument(tmp_path: Path) -> None:
    urdf_rel, srdf_rel = KNOWN_ROBOTS["panda"]
    shutil.copy(erd_robots_dir() / urdf_rel, tmp_path / "p.urdf")
    bare = Robot.load(tmp_path / "p.urdf")
    assert bare.srdf_path is None and "hand" not in bare.groups and "arm" in bare.groups
    robot = Robot.load(str(tmp_path / "p.urdf"), srdf=erd_robots_dir() / srdf_rel)
    assert robot.groups["hand"] == ["panda_finger_joint1"]
    assert robot.named_states["default"]["panda_joint4"] == pytest.approx(-2.35619)


def test_load_errors(tmp_path: Path) -> None:
    with pytest.raises(RobotModelError, match=r"did you mean 'pr2'.*panda"):
        Robot.load("pr3")
    with pytest.raises(RobotModelError, match="no URDF file"):
        Robot.load(tmp_path / "missing.urdf")
    with pytest.raises(RobotModelError, match="SRDF file not found"):
        Robot.load("panda", srdf=tmp_path / "missing.srdf")


def test_package_resolver(tmp_path: Path) -> None:
    mesh = tmp_path / "ws" / "mypkg" / "meshes" / "a.stl"
    mesh.parent.mkdir(parents=True)
    mesh.write_text("solid a\nendsolid a\n")
    urdf_dir = tmp_path / "ws" / "mypkg" / "urdf"
    urdf_dir.mkdir()
    resolver = PackageResolver(urdf_dir)
    assert resolver("package://mypkg/meshes/a.stl") == str(mesh)
    assert resolver("../meshes/a.stl") == str(urdf_dir / "../meshes/a.stl")
    erd = "package://example-robot-data/robots/panda_description/meshes/collision/link0.stl"
    assert Path(resolver(erd)).is_file()
    assert resolver("package://nopkg/x.stl") == "package://nopkg/x.stl"
    assert resolver.unresolved == ["package://nopkg/x.stl"]


# ---------------------------------------------------------------- groups


def test_groups_pr2(pr2: Robot) -> None:
    assert pr2.resolve_group("rightarm") == RIGHTARM
    assert pr2.groups["right_arm"] == RIGHTARM  # SRDF chain torso_lift_link → r_wrist_roll_link
    assert pr2.resolve_group("rightarm+torso") == [*RIGHTARM, "torso_lift_joint"]
    assert pr2.resolve_group("rightarm+base") == [*RIGHTARM, *BASE]
    assert pr2.resolve_group("base+rightarm") == [*RIGHTARM, *BASE]
    assert pr2.resolve_group("base_yaw+torso_lift_joint+base_x") == [
        "torso_lift_joint",
        "base_x",
        "base_yaw",
    ]
    assert pr2.resolve_group("torso+r_wrist_roll_joint+torso") == [
        "torso_lift_joint",
        "r_wrist_roll_joint",
    ]
    assert pr2.resolve_group("whole_body")[-3:] == BASE  # SRDF planar virtual joint → base
    assert pr2.resolve_group("active") == pr2.joint_names
    pr2.set_active_dofs(["head_pan_joint", "base_x"])
    assert pr2.resolve_group("active") == ["head_pan_joint", "base_x"]
    pr2.set_active_dofs("leftarm+base")
    assert pr2.active_dofs[-3:] == BASE and len(pr2.active_dofs) == 10


def test_groups_srdf_panda_and_talos(robots: dict[str, Robot]) -> None:
    panda = robots["panda"]
    assert panda.groups["arm"] == [f"panda_joint{i}" for i in range(1, 8)]
    assert panda.resolve_group("arm_and_hand") == [*panda.groups["arm"], "panda_finger_joint1"]
    talos = robots["talos"]
    assert talos.groups["r_leg"] == [f"leg_right_{i}_joint" for i in range(1, 7)]
    assert talos.groups["r_arm_torso"] == [
        *[f"arm_right_{i}_joint" for i in range(1, 8)],
        "torso_1_joint",
        "torso_2_joint",
    ]


def test_group_errors(pr2: Robot) -> None:
    with pytest.raises(
        RobotModelError,
        match=r"unknown group or joint 'rightarn' of pr2 "
        r"\(did you mean 'rightarm'\?\); groups: .*, or a joint name",
    ):
        pr2.resolve_group("rightarn+base")
    with pytest.raises(RobotModelError, match=r"mimic.*r_gripper_l_finger_joint"):
        pr2.resolve_group("r_gripper_r_finger_joint")
    with pytest.raises(RobotModelError, match="unknown DOF 'base_z'"):
        pr2.set_active_dofs(["base_z"])
    with pytest.raises(RobotModelError, match="repeated"):
        pr2.set_active_dofs(["base_x", "base_x"])


# ---------------------------------------------------------------- limits and state


def test_limits(pr2: Robot) -> None:
    lower, upper = pr2.dof_limits(
        ["r_wrist_flex_joint", "r_forearm_roll_joint", "torso_lift_joint", *BASE]
    )
    assert lower[0] == pytest.approx(-2.094, abs=1e-3) and upper[0] == pytest.approx(0.0)
    assert lower[1] == -math.inf and upper[1] == math.inf  # continuous
    assert (lower[2], upper[2]) == pytest.approx((0.0, 0.31))
    assert np.all(np.isinf(lower[3:])) and np.all(np.isinf(upper[3:]))


def test_initial_values_are_zero_clipped(robots: dict[str, Robot]) -> None:
    for robot in robots.values():
        lower, upper = robot.dof_limits(robot.joint_names)
        np.testing.assert_array_equal(robot.joint_values(), np.clip(0.0, lower, upper))
        np.testing.assert_array_equal(robot.base_pose, np.zeros(len(robot.base.dofs)))


def test_set_joint_values(pr2: Robot) -> None:
    pr2.set_joint_values([0.1, -0.2, 0.3], "base")
    np.testing.assert_allclose(pr2.base_pose, [0.1, -0.2, 0.3])
    pr2.base_pose = [1.0, 2.0, 0.5]
    np.testing.assert_allclose(pr2.joint_values(BASE), [1.0, 2.0, 0.5])
    pr2.set_joint_values({"torso_lift_joint": 0.2, "r_wrist_flex_joint": -0.5})
    assert pr2.joint_values(["torso_lift_joint", "r_wrist_flex_joint"]).tolist() == [0.2, -0.5]
    pr2.set_joint_values(np.arange(7) * 0.1, RIGHTARM)
    np.testing.assert_allclose(pr2.joint_values(RIGHTARM), np.arange(7) * 0.1)
    with pytest.raises(RobotModelError, match="got 6 values for 7 DOFs"):
        pr2.set_joint_values(np.zeros(6), "rightarm")
    with pytest.raises(RobotModelError, match="got 3 values for 20 DOFs"):
        pr2.set_joint_values([0.0, 0.0, 0.0])
    with pytest.raises(RobotModelError, match="finite"):
        pr2.set_joint_values([0.0, math.nan, 0.0], "base")


def test_mimic_follows_master(pr2: Robot) -> None:
    pr2.set_joint_values([0.4], ["r_gripper_l_finger_joint"])
    mimics = ["r_gripper_r_finger_joint", "r_gripper_r_parallel_root_joint"]
    np.testing.assert_allclose(pr2.joint_values(mimics), [0.4, -0.4])
    with pytest.raises(RobotModelError, match="derived from 'r_gripper_l_finger_joint'"):
        pr2.set_joint_values([0.1], ["r_gripper_r_finger_joint"])
    with pytest.raises(RobotModelError, match="fixed"):
        pr2.set_joint_values([0.1], ["r_gripper_palm_joint"])


# ---------------------------------------------------------------- kinematics


@pytest.mark.parametrize("name", NAMES)
def test_fk_matches_yourdfpy(robots, references, name: str) -> None:
    robot, ref = robots[name], references[name]
    saved = robot.joint_values()
    kin = robot.kinematics(robot.joint_names)
    rng = np.random.default_rng(7)
    try:
        for _ in range(5):
            robot.set_joint_values(_random_config(robot, rng))
            _check_all_links(robot, ref, kin)
    finally:
        robot.set_joint_values(saved)


@pytest.mark.parametrize(
    ("name", "group"),
    [("pr2", "rightarm"), ("talos", "l_arm+base"), ("talos", "floating_base+all_legs")],
)
def test_fk_group_with_parameters_and_base(robots, references, name: str, group: str) -> None:
    robot, ref = robots[name], references[name]
    saved = robot.joint_values(robot.dof_names)
    kin = robot.kinematics(group)
    rng = np.random.default_rng(3)
    try:
        for yaw in (0.0, 0.9):
            robot.set_joint_values(_random_config(robot, rng))
            robot.set_joint_values([0.7, -1.2, yaw], BASE)
            if robot.base.kind == "floating":
                robot.set_joint_values([0.9, 0.3, -0.2], ["base_z", "base_pitch", "base_roll"])
            if name == "pr2":
                robot.set_joint_values([0.25], ["torso_lift_joint"])
                assert "torso_lift_joint" in kin.parameter_names
            _check_all_links(robot, ref, kin)
    finally:
        robot.set_joint_values(saved, robot.dof_names)


def test_kinematics_interface(pr2: Robot) -> None:
    kin = pr2.kinematics("rightarm")
    assert kin is pr2.kinematics(RIGHTARM)
    assert kin.dofs == RIGHTARM and kin.n_dof == 7
    assert kin.parameter_names == [n for n in pr2.dof_names if n not in RIGHTARM]
    assert len(kin.parameter_names) == 13 + 3
    np.testing.assert_array_equal(kin.lower, pr2.dof_limits(RIGHTARM)[0])
    f = kin.link_transform("r_gripper_tool_frame")
    assert f is kin.link_transform("r_gripper_tool_frame")
    assert f.name() == "T_world_r_gripper_tool_frame"
    assert f.name_in() == ["q", "p"] and f.size_in(0) == (7, 1) and f.size_in(1) == (16, 1)
    pr2.set_joint_values([0.3], ["torso_lift_joint"])
    assert kin.parameter_values()[kin.parameter_names.index("torso_lift_joint")] == 0.3
    before = kin.link_transform_numeric("r_gripper_tool_frame", np.zeros(7))
    pr2.set_joint_values([0.1], ["torso_lift_joint"])
    after = kin.link_transform_numeric("r_gripper_tool_frame", np.zeros(7))
    assert before[2, 3] - after[2, 3] == pytest.approx(0.2)
    moving = kin.moving_links()
    assert "r_gripper_tool_frame" in moving and "r_shoulder_pan_link" in moving
    assert "base_link" not in moving and "l_gripper_tool_frame" not in moving
    assert len(pr2.kinematics("rightarm+base").moving_links()) == len(pr2.link_names)


def test_jacobian_sparsity(pr2: Robot) -> None:
    kin = pr2.kinematics("rightarm")
    pose = ca.reshape(kin.link_pose("r_shoulder_pan_link"), 16, 1)
    assert ca.jacobian(pose, kin.q).nnz() == 4  # rotation about z: only R[0:2, 0:2] moves
    tool = ca.reshape(kin.link_pose("r_gripper_tool_frame"), 16, 1)
    assert ca.jacobian(tool, kin.q).nnz() <= 12 * 7


def test_unknown_link(pr2: Robot) -> None:
    kin = pr2.kinematics("rightarm")
    with pytest.raises(RobotModelError, match=r"did you mean 'r_gripper_tool_frame'.*link_names"):
        kin.link_transform("r_gripper_tool_fram")


SMALL_URDF = """<robot name="small">
  <link name="a"/><link name="b"/><link name="c"/><link name="d"/><link name="e"/>
  <joint name="j1" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 1 1"/>
    <limit lower="0.5" upper="1.5" effort="1" velocity="1"/></joint>
  <joint name="j2" type="revolute"><parent link="b"/><child link="c"/>
    <origin xyz="0 0 1" rpy="1.5707963267948966 0 0"/>
    <mimic joint="j1" multiplier="2" offset="0.1"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="j3" type="revolute"><parent link="c"/><child link="d"/>
    <mimic joint="j2" multiplier="-1" offset="0.5"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="j4" type="prismatic"><parent link="d"/><child link="e"/><axis xyz="1 0 0"/>
    <limit lower="-0.2" upper="-0.1" effort="1" velocity="1"/></joint>
</robot>
"""


def test_small_model_clipping_and_mimic_chain(tmp_path: Path) -> None:
    path = tmp_path / "small.urdf"
    path.write_text(SMALL_URDF)
    robot = Robot.load(path)
    assert robot.name == "small" and robot.srdf_path is None
    assert robot.joint_names == ["j1", "j4"] and robot.groups == {"base": BASE}
    np.testing.assert_allclose(robot.joint_values(), [0.5, -0.1])  # 0 clipped into the limits
    robot.set_joint_values([1.0, -0.15])
    np.testing.assert_allclose(robot.joint_values(["j2", "j3"]), [2.1, -1.6])
    kin = robot.kinematics(["j1"])
    q = np.array([1.0])
    pose = kin.link_transform_numeric("e", q)
    ref = yourdfpy.URDF.load(
        str(path), load_meshes=False, build_collision_scene_graph=False, load_collision_meshes=False
    )
    ref.update_cfg({"j1": 1.0, "j4": -0.15})
    # yourdfpy ignores mimic-of-mimic (j3 := offset), so compare up to link c only
    np.testing.assert_allclose(
        kin.link_transform_numeric("c", q), ref.get_transform("c", "a"), atol=1e-12
    )
    assert pose.shape == (4, 4) and kin.moving_links() == ["b", "c", "d", "e"]


def test_several_link_poses_in_one_call_match_one_by_one(pr2: Robot) -> None:
    kin = pr2.kinematics("rightarm")
    q = np.linspace(-0.5, 0.5, kin.n_dof)
    links = ["r_wrist_roll_link", "base_link", "head_tilt_link", "r_gripper_tool_frame"]
    many = kin.link_transforms_numeric(links, q)
    assert list(many) == links
    for link in links:
        np.testing.assert_allclose(many[link], kin.link_transform_numeric(link, q), atol=1e-12)
    assert kin.link_transforms_numeric([], q) == {}
    with pytest.raises(RobotModelError, match="expected 7 DOF values"):
        kin.link_transforms_numeric(links, q[:3])
    with pytest.raises(RobotModelError, match="nope"):
        kin.link_transforms_numeric(["nope"], q)
