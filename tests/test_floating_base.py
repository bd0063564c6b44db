"""The virtual floating base: detection, groups, named states, placing on the ground, transform."""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from casplan import Robot
from casplan.errors import RobotModelError
from casplan.virtual_base import FloatingBase, make_base

from .conftest import FEET

FLOATING = ["base_x", "base_y", "base_z", "base_yaw", "base_pitch", "base_roll"]
LEGS = [f"leg_{side}_{i}_joint" for side in ("left", "right") for i in range(1, 7)]

URDF = """<robot name="hopper">
  <link name="body"><inertial><mass value="2"/><origin xyz="0 0 0.1"/>
    <inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="foot"/>
  <joint name="knee" type="prismatic"><parent link="body"/><child link="foot"/>
    <axis xyz="0 0 1"/><limit lower="-0.5" upper="0" effort="1" velocity="1"/></joint>
</robot>
"""
SRDF = """<robot name="hopper">
  <virtual_joint name="root_joint" type="floating" parent_frame="world" child_link="body"/>
  <group name="everything"><joint name="root_joint"/><joint name="knee"/></group>
  <group_state name="crouch" group="everything"><joint name="knee" value="-0.2"/></group_state>
</robot>
"""


def test_talos_has_a_floating_base_and_its_groups(talos: Robot) -> None:
    assert talos.base.kind == "floating" and talos.dof_names[-6:] == FLOATING
    assert talos.groups["floating_base"] == FLOATING
    assert talos.groups["base"] == ["base_x", "base_y", "base_yaw"]
    assert talos.resolve_group("floating_base+all_legs") == [*LEGS, *FLOATING]
    assert talos.resolve_group("base_roll+r_leg") == [*LEGS[6:], "base_roll"]
    lower, upper = talos.dof_limits(FLOATING)
    assert np.all(np.isinf(lower)) and np.all(np.isinf(upper))


def test_the_base_kind_can_be_chosen() -> None:
    planar = Robot.load("talos", base="planar")
    assert planar.base.kind == "planar" and "floating_base" not in planar.groups
    assert planar.dof_names[-3:] == ["base_x", "base_y", "base_yaw"]
    floating = Robot.load("ur5", base="floating")
    assert floating.dof_names[-6:] == FLOATING
    with pytest.raises(RobotModelError, match="unknown base kind 'wheels'"):
        make_base("wheels")


def test_srdf_floating_virtual_joint(tmp_path: Path) -> None:
    (tmp_path / "hopper.urdf").write_text(URDF)
    (tmp_path / "hopper.srdf").write_text(SRDF)
    robot = Robot.load(tmp_path / "hopper.urdf")
    assert robot.base.kind == "floating"
    assert robot.groups["everything"] == ["knee", *FLOATING]
    robot.set_named_state("crouch")
    assert robot.joint_values(["knee"])[0] == pytest.approx(-0.2)
    assert robot.total_mass == pytest.approx(2.0)


def test_half_sitting_sets_joints_and_the_root_pose(talos_model: Robot) -> None:
    talos_model.set_named_state("half_sitting")
    assert talos_model.joint_values(["leg_left_4_joint"])[0] == pytest.approx(0.859395)
    np.testing.assert_allclose(talos_model.base_pose, [0, 0, 1.01927, 0, 0, 0])
    with pytest.raises(RobotModelError, match=r"'half_sittin'.*did you mean 'half_sitting'"):
        talos_model.set_named_state("half_sittin")


def test_place_on_ground_puts_both_soles_at_zero(talos: Robot) -> None:
    kin = talos.kinematics("floating_base")
    for foot in FEET:
        T = kin.link_transform_numeric(foot, talos.base_pose)
        assert abs(T[2, 3]) < 1e-9
        assert np.degrees(np.arccos(T[2, 2])) < 0.2  # the soles are flat at half-sitting
    lifted = talos.place_on_ground(FEET, height=0.3)
    np.testing.assert_allclose(lifted, [0.3, 0.3], atol=1e-9)
    with pytest.raises(RobotModelError, match="needs a floating base"):
        Robot.load("ur5").place_on_ground(["tool0"])


def test_floating_transform_is_zyx_euler_and_full_rank_upright() -> None:
    base = FloatingBase()
    sym = {d: ca.SX.sym(d) for d in base.dofs}
    values = ca.vertcat(*sym.values())
    T = ca.Function("T", [values], [base.transform(sym)])
    rng = np.random.default_rng(4)
    for _ in range(10):
        v = rng.uniform(-1.2, 1.2, 6)
        got = np.asarray(T(v))
        np.testing.assert_allclose(got[:3, 3], v[:3], atol=1e-12)
        want = Rotation.from_euler("ZYX", v[3:]).as_matrix()
        np.testing.assert_allclose(got[:3, :3], want, atol=1e-12)
        quat = Rotation.from_matrix(want).as_quat()
        np.testing.assert_allclose(FloatingBase.values(v[:3], quat), v, atol=1e-9)
    # near upright, the angles map to rotations with a well-conditioned derivative
    J = np.asarray(ca.Function("J", [values], [ca.jacobian(base.transform(sym)[:3, :3], values)])(
        [0, 0, 0, 0.1, 0.2, -0.1]
    ))
    singular = np.linalg.svd(J[:, 3:], compute_uv=False)
    assert singular.min() > 0.5 * singular.max()
