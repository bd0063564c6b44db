"""Mass properties and the balance terms (zmp, foot_height) on Talos with a floating base."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
import yourdfpy
from scipy.spatial.transform import Rotation

import casplan
from casplan.errors import SpecError
from casplan.terms import BuildContext
from casplan.terms.balance import (
    TALOS_SOLE,
    planted_polygon,
    polygon_from_parameter,
    polygon_parameter,
    support_polygon,
    zmp_rows,
)

from .conftest import FEET

MANIP = "floating_base+all_legs"
MARGIN = 0.02


@pytest.fixture(scope="module")
def reference(talos_model: casplan.Robot) -> yourdfpy.URDF:
    """yourdfpy's Talos with a scene graph (its own FK), meshes not loaded."""
    return yourdfpy.URDF.load(
        str(talos_model.urdf_path),
        build_scene_graph=True,
        load_meshes=False,
        build_collision_scene_graph=False,
        load_collision_meshes=False,
        filename_handler=talos_model.filename_handler,
    )


def _base(robot: casplan.Robot) -> np.ndarray:
    x, y, z, yaw, pitch, roll = robot.base_pose
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_matrix()
    T[:3, 3] = [x, y, z]
    return T


def _world(robot: casplan.Robot, ref: yourdfpy.URDF, link: str) -> np.ndarray:
    """yourdfpy's world pose of a link at the robot's state (the base premultiplied)."""
    ref.update_cfg(dict(zip(robot.joint_names, robot.joint_values(), strict=True)))
    return _base(robot) @ ref.get_transform(link, ref.base_link)


def _numeric_com(robot: casplan.Robot, ref: yourdfpy.URDF) -> np.ndarray:
    """Σ m_L · (world position of L's inertial origin) / Σ m_L, by yourdfpy's FK."""
    ref.update_cfg(dict(zip(robot.joint_names, robot.joint_values(), strict=True)))
    base, total, weighted = _base(robot), 0.0, np.zeros(3)
    for link in ref.robot.links:
        if link.inertial is None or not link.inertial.mass:
            continue
        origin = np.eye(4) if link.inertial.origin is None else link.inertial.origin
        T = base @ ref.get_transform(link.name, ref.base_link) @ origin
        total += link.inertial.mass
        weighted += link.inertial.mass * T[:3, 3]
    return weighted / total


def _randomize(robot: casplan.Robot, rng: np.random.Generator) -> None:
    lower, upper = robot.dof_limits(robot.joint_names)
    robot.set_joint_values(rng.uniform(np.clip(lower, -3, 3), np.clip(upper, -3, 3)))
    robot.base_pose = [*rng.uniform(-1, 1, 3), *rng.uniform(-0.8, 0.8, 3)]


# ---------------------------------------------------------------- centre of mass


def test_total_mass_is_the_sum_of_the_urdf_masses(talos, reference) -> None:
    masses = [link.inertial.mass for link in reference.robot.links if link.inertial is not None]
    assert talos.total_mass == pytest.approx(sum(masses)) and talos.total_mass > 90


@pytest.mark.parametrize("group", [MANIP, "floating_base+all", "r_leg"])
def test_com_matches_the_numeric_sum(talos, reference, group: str) -> None:
    kin = talos.kinematics(group)
    rng = np.random.default_rng(11)
    for _ in range(4):
        _randomize(talos, rng)
        got = np.asarray(kin.com_function()(talos.joint_values(kin.dofs), kin.parameter_values()))
        np.testing.assert_allclose(got.ravel(), _numeric_com(talos, reference), atol=1e-10)


def test_com_jacobian_matches_finite_differences(talos) -> None:
    kin = talos.kinematics(MANIP)
    f, p = kin.com_function(jacobian=True), kin.parameter_values()
    rng = np.random.default_rng(5)
    for _ in range(3):
        _randomize(talos, rng)
        q = talos.joint_values(kin.dofs)
        J = np.asarray(f(q, p)[1])
        eps = 1e-6
        fd = np.column_stack(
            [
                (np.asarray(f(q + eps * e, p)[0]) - np.asarray(f(q - eps * e, p)[0])).ravel()
                / (2 * eps)
                for e in np.eye(q.size)
            ]
        )
        np.testing.assert_allclose(J, fd, atol=1e-8)


def test_the_talos_sole_rectangle_is_the_collision_mesh_footprint(talos) -> None:
    """TALOS_SOLE is the box of the ankle collision mesh's vertices within 2 mm of the sole."""
    import trimesh

    for foot in FEET:
        joint = talos.tree.parent_joint[foot]
        geometry = talos.urdf.link_map[joint.parent].collisions[0].geometry
        mesh = trimesh.load(talos.filename_handler(geometry.mesh.filename), force="mesh")
        local = (np.c_[mesh.vertices, np.ones(len(mesh.vertices))] @ np.linalg.inv(joint.origin).T)
        bottom = local[local[:, 2] < local[:, 2].min() + 0.002]
        box = [bottom[:, 0].min(), bottom[:, 0].max(), bottom[:, 1].min(), bottom[:, 1].max()]
        np.testing.assert_allclose(TALOS_SOLE, box, atol=6e-4)
        assert abs(local[:, 2].min()) < 1e-3  # the sole frame's z = 0 is the contact plane


# ---------------------------------------------------------------- support polygon


def _rows_at(A, c, point, margin=0.0) -> np.ndarray:
    xy = ca.SX.sym("xy", 2)
    return np.asarray(ca.Function("f", [xy], [zmp_rows(xy, A, c, margin)])(point)).ravel()


def test_zmp_rows_are_zero_on_the_edge_and_negative_inside() -> None:
    square = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0.5], [1, 1]], float)
    A, c = support_polygon(square, "here")
    assert A.shape == (4, 2)
    for edge in ([0.5, 0], [1, 0.3], [0.2, 1], [0, 0.9]):
        rows = _rows_at(A, c, edge)
        assert rows.max() == pytest.approx(0, abs=1e-12) and np.sort(rows)[-2] < -0.05
    np.testing.assert_allclose(_rows_at(A, c, [0.5, 0.5]), -0.5, atol=1e-12)
    np.testing.assert_allclose(_rows_at(A, c, [0.5, 0.5], margin=0.1), -0.4, atol=1e-12)
    assert _rows_at(A, c, [1.2, 0.5]).max() == pytest.approx(0.2)


def test_support_polygon_errors() -> None:
    with pytest.raises(SpecError, match="here: support polygon has 2 distinct points"):
        support_polygon(np.array([[0, 0], [1, 0], [1, 0], [0, 0]], float), "here")
    with pytest.raises(SpecError, match="collinear"):
        support_polygon(np.array([[0, 0], [1, 1], [2, 2], [3, 3]], float), "here")


def _context(robot: casplan.Robot, n_steps: int = 1) -> BuildContext:
    from casplan.collision.context import CollisionContext
    from casplan.scene import Scene

    kin = robot.kinematics(MANIP)
    x = ca.SX.sym("x", n_steps * kin.n_dof)
    scene = Scene()
    return BuildContext(x, kin.p, n_steps, tuple(kin.dofs), kin, "constraints[0]", robot, scene,
                        CollisionContext(robot, scene, kin, n_steps))


def test_polygon_follows_the_foot_yaw(talos, reference) -> None:
    talos.set_joint_values([0.6, 0.3], ["base_yaw", "base_x"])
    A, c = planted_polygon(_context(talos), ["right_sole_link"], None)
    T = _world(talos, reference, "right_sole_link")
    x0, x1, y0, y1 = TALOS_SOLE
    for corner in ([x0, y0], [x1, y0], [x1, y1], [x0, y1]):
        point = (T @ [*corner, 0, 1])[:2]
        assert _rows_at(A, c, point).max() == pytest.approx(0, abs=1e-9)
    centre = (T @ [(x0 + x1) / 2, (y0 + y1) / 2, 0, 1])[:2]
    half = sorted([(x1 - x0) / 2] * 2 + [(y1 - y0) / 2] * 2)
    np.testing.assert_allclose(np.sort(-_rows_at(A, c, centre)), half, atol=1e-6)


def _hold(robot: casplan.Robot, link: str, timestep) -> dict:
    """A pose constraint holding ``link`` at its current world pose."""
    T = robot.kinematics(MANIP).link_transform_numeric(link, robot.joint_values(
        robot.resolve_group(MANIP)))
    x, y, z, w = Rotation.from_matrix(T[:3, :3]).as_quat()
    params = {"link": link, "xyz": T[:3, 3].tolist(), "wxyz": [w, x, y, z], "timestep": timestep}
    return {"type": "pose", "params": params}


def _shift_spec(robot: casplan.Robot, n_steps: int) -> dict:
    """Both feet held, the COM over both feet, then (last step) over the right foot."""
    last, middle = n_steps - 1, list(range(1, n_steps - 1))
    held = list(range(n_steps)) if n_steps == 1 else list(range(1, n_steps))  # t=0 is fixed
    constraints = [_hold(robot, foot, held) for foot in FEET]
    constraints.append(
        {"type": "zmp", "params": {"planted_links": ["right_sole_link"], "timestep": last,
                                   "margin": MARGIN}}
    )
    if middle:
        constraints.append(
            {"type": "zmp", "params": {"planted_links": list(FEET), "timestep": middle}}
        )
    q0 = robot.joint_values(robot.resolve_group(MANIP)).tolist()
    cost = (
        {"type": "joint_vel", "params": {"coeffs": [1]}}
        if n_steps > 1
        else {"type": "joint_pos", "params": {"vals": q0, "coeffs": [1]}}
    )
    return {
        "basic_info": {"n_steps": n_steps, "manip": MANIP, "start_fixed": n_steps > 1},
        "costs": [cost],
        "constraints": constraints,
        "init_info": {"type": "stationary"},
    }


def test_zmp_rows_at_the_start_match_the_numeric_com(talos, reference) -> None:
    problem = casplan.compile(_shift_spec(talos, 1), talos)
    rows = np.asarray(problem.evaluate(problem.x_init.ravel())[0])
    groups = problem.rows.groups
    zmp = rows[groups == [t.type for t in problem.terms].index("zmp")]
    com = _numeric_com(talos, reference)
    foot = _world(talos, reference, "right_sole_link")[:2, 3]
    x0, x1, y0, y1 = TALOS_SOLE
    want = [foot[0] + x0 - com[0], com[0] - foot[0] - x1, foot[1] + y0 - com[1],
            com[1] - foot[1] - y1]
    np.testing.assert_allclose(np.sort(zmp), np.sort(want) + MARGIN, atol=1e-5)
    assert zmp.max() > 0  # at half-sitting the COM is between the feet, not over the right one


# ---------------------------------------------------------------- solving


@pytest.mark.parametrize("solver", ["sqp", "ipopt"])
def test_one_step_moves_the_com_over_the_right_foot(talos, reference, solver) -> None:
    feet_before = [_world(talos, reference, foot) for foot in FEET]
    problem = casplan.compile(_shift_spec(talos, 1), talos)
    result = casplan.solve(problem, solver=solver)
    assert result.converged and result.max_violation < 1e-5, result.summary()
    talos.set_joint_values(result.trajectory[0], list(problem.dofs))
    for foot, before in zip(FEET, feet_before, strict=True):
        np.testing.assert_allclose(_world(talos, reference, foot), before, atol=1e-5)
    T = _world(talos, reference, "right_sole_link")
    local = np.linalg.solve(T, [*_numeric_com(talos, reference), 1])[:2]
    x0, x1, y0, y1 = TALOS_SOLE
    assert x0 + MARGIN - 1e-6 <= local[0] <= x1 - MARGIN + 1e-6
    assert y0 + MARGIN - 1e-6 <= local[1] <= y1 - MARGIN + 1e-6


def test_ten_step_weight_shift(talos, reference) -> None:
    problem = casplan.compile(_shift_spec(talos, 10), talos)
    result = casplan.solve(problem)
    assert result.converged and result.max_violation < 1e-5, result.summary()
    kin = talos.kinematics(MANIP)
    com_y = [float(kin.com_function()(q, kin.parameter_values())[1]) for q in result.trajectory]
    right_y = _world(talos, reference, "right_sole_link")[1, 3]
    assert com_y[0] > right_y + TALOS_SOLE[3]  # starts between the feet
    assert com_y[-1] <= right_y + TALOS_SOLE[3] - MARGIN + 1e-6  # ends over the right foot
    assert np.all(np.diff(com_y) < 1e-4)  # the joint velocity cost spreads the shift


# ---------------------------------------------------------------- foot_height, pose lists, errors


def test_foot_height_rows_are_clearance_minus_corner_heights(talos, reference) -> None:
    talos.set_joint_values([0.3, 0.1], ["base_z", "base_roll"])
    spec = {
        "basic_info": {"n_steps": 2, "manip": MANIP, "start_fixed": False},
        "constraints": [{"type": "foot_height",
                         "params": {"link": "left_sole_link", "clearance": 0.05, "timestep": 1}}],
        "init_info": {"type": "stationary"},
    }
    problem = casplan.compile(spec, talos)
    rows = problem.evaluate(problem.x_init.ravel())[0]
    T = _world(talos, reference, "left_sole_link")
    x0, x1, y0, y1 = TALOS_SOLE
    z = [(T @ [x, y, 0, 1])[2] for x, y in ((x0, y0), (x1, y0), (x1, y1), (x0, y1))]
    np.testing.assert_allclose(rows, 0.05 - np.array(z), atol=1e-12)
    assert problem.stack.labels[:4] == tuple(f"t=1 corner{k}" for k in range(4))


def test_pose_holds_a_link_over_a_list_of_timesteps(talos) -> None:
    spec = _shift_spec(talos, 4)
    spec["constraints"] = spec["constraints"][:1]
    problem = casplan.compile(spec, talos)
    pose = problem.rows.groups == problem.rows.group_names.index("pose")
    assert np.sum(pose) == 6 * 3
    labels = [lab for lab, keep in zip(problem.stack.labels, pose, strict=True) if keep]
    assert labels[::6] == ["t=1 rx", "t=2 rx", "t=3 rx"]
    for steps, message in (([1, 1], "repeated timesteps"), ([], "at least one"),
                           ([4], "out of range")):
        spec["constraints"][0]["params"]["timestep"] = steps
        with pytest.raises(SpecError, match=rf"constraints\[0\]\.params\.timestep.*{message}"):
            casplan.compile(spec, talos)


def _single(term: dict) -> dict:
    return {"basic_info": {"n_steps": 1, "manip": "rightarm", "start_fixed": False},
            "constraints": [term], "init_info": {"type": "stationary"}}


def test_errors_name_what_is_missing(pr2) -> None:
    cases = [
        ({"type": "zmp", "params": {"planted_links": ["left_sole_link"]}},
         r"constraints\[0\]\.params\.planted_links\[0\]: no sole frame: unknown link"),
        ({"type": "zmp", "params": {"planted_links": ["r_gripper_tool_frame"]}},
         r"constraints\[0\]\.params\.sole: no sole rectangle for link 'r_gripper_tool_frame' "
         r"of robot 'pr2'"),
        ({"type": "zmp", "params": {"planted_links": ["r_gripper_tool_frame"],
                                    "sole": [0.1, -0.1, -0.05, 0.05]}},
         r"params\.sole: expected x_min < x_max"),
        ({"type": "foot_height", "params": {"link": "l_sole"}},
         r"constraints\[0\]\.params\.link: no sole frame"),
    ]
    for term, message in cases:
        with pytest.raises(SpecError, match=message):
            casplan.compile(_single(term), pr2)


def test_a_given_sole_makes_zmp_work_on_any_robot(pr2) -> None:
    term = {"type": "zmp", "params": {"planted_links": ["base_footprint"],
                                      "sole": [-0.3, 0.3, -0.3, 0.3]}}
    problem = casplan.compile(_single(term), pr2)
    assert problem.rows.n_rows == 4
    assert np.all(problem.evaluate(problem.x_init.ravel())[0] < 0)  # the PR2 stands on its base


# ---------------------------------------------------------------- per-solve parameters


def _parametric_spec(robot: casplan.Robot) -> dict:
    """Two waypoints: t=0 pinned to the parameter 'start', the left sole at 'foot' at t=1, the
    COM over the polygon 'support' at t=1."""
    return {
        "basic_info": {"n_steps": 2, "manip": MANIP, "start_fixed": False},
        "constraints": [
            {"type": "joint", "params": {"timestep": 0, "parameter": "start"}},
            {"type": "sole_pose", "params": {"link": "left_sole_link", "parameter": "foot",
                                             "timestep": 1}},
            {"type": "zmp", "params": {"planted_links": list(FEET), "parameter": "support",
                                       "timestep": 1, "margin": MARGIN, "max_edges": 8}},
        ],
        "init_info": {"type": "stationary"},
    }


def _sole_error(robot: casplan.Robot, pose: np.ndarray) -> np.ndarray:
    """pose's error of the left sole against the flat ground pose (x, y, yaw), numerically:
    E = T⁻¹·T_link → [quaternion vector part (w ≥ 0), E's translation]."""
    T_link = robot.kinematics(MANIP).link_transform_numeric(
        "left_sole_link", robot.joint_values(robot.resolve_group(MANIP)))
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("z", pose[2]).as_matrix()
    T[:2, 3] = pose[:2]
    E = np.linalg.solve(T, T_link)
    x, y, z, w = Rotation.from_matrix(E[:3, :3]).as_quat()
    return np.r_[np.sign(w) * np.array([x, y, z]), E[:3, 3]]


def _groups(problem, x, parameters=None) -> dict[str, np.ndarray]:
    rows = problem.view(parameters).evaluate(x)[0]
    return {t.type: rows[problem.rows.groups == i] for i, t in enumerate(problem.terms)}


def test_parameters_change_the_rows_without_rebuilding(talos) -> None:
    problem = casplan.compile(_parametric_spec(talos), talos)
    assert problem.parameters.names == ["start", "foot", "support"]
    assert problem.linear_A.shape[0] == 0  # the parametric joint target stays smooth rows
    x = problem.x_init.ravel()
    rows = _groups(problem, x)
    np.testing.assert_allclose(rows["joint"], 0, atol=1e-12)
    default = problem.parameters.by_name["foot"].default
    np.testing.assert_allclose(rows["sole_pose"], _sole_error(talos, default), atol=1e-12)
    assert np.abs(rows["sole_pose"]).max() < 1e-3  # where it stands, flattened (roll 0.0017)
    A, c = planted_polygon(_context(talos), list(FEET), None)
    kin = talos.kinematics(MANIP)
    com = np.asarray(kin.com_function()(x[: problem.n_dof], kin.parameter_values()))[:2].ravel()
    np.testing.assert_allclose(rows["zmp"][: A.shape[0]], _rows_at(A, c, com, MARGIN), atol=1e-12)
    np.testing.assert_allclose(rows["zmp"][A.shape[0]:], -1 + MARGIN)  # padding rows
    foot = problem.parameters.by_name["foot"].default + np.array([0.05, -0.02, 0.3])
    A_far, c_far = support_polygon(np.array([[5, 5], [6, 5], [6, 6], [5, 6]], float), "s")
    moved = _groups(problem, x, {"start": x[: problem.n_dof] + 0.1, "foot": foot,
                                 "support": polygon_parameter(A_far, c_far, 8, "s")})
    np.testing.assert_allclose(moved["joint"], -0.1, atol=1e-12)
    np.testing.assert_allclose(moved["sole_pose"], _sole_error(talos, foot), atol=1e-12)
    assert abs(moved["sole_pose"][2]) == pytest.approx(np.sin(0.15), abs=1e-3)  # yaw/2
    np.testing.assert_allclose(moved["zmp"][:4], _rows_at(A_far, c_far, com, MARGIN), atol=1e-12)
    assert moved["zmp"][:4].max() > 5  # the COM is 5 m from that polygon


def test_polygon_parameter_round_trip_and_errors() -> None:
    A, c = support_polygon(np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float), "p")
    values = polygon_parameter(A, c, 6, "p")
    assert values.shape == (18,) and values[12:].tolist() == [0, 0, -1] * 2
    back = polygon_from_parameter(values)
    np.testing.assert_allclose(back[0], A) and np.testing.assert_allclose(back[1], c)
    with pytest.raises(SpecError, match="p: support polygon has 4 edges; max_edges is 3"):
        polygon_parameter(A, c, 3, "p")


def test_a_joint_target_needs_values_or_a_parameter(talos) -> None:
    spec = _parametric_spec(talos)
    spec["constraints"][0]["params"].pop("parameter")
    with pytest.raises(SpecError, match=r"constraints\[0\]\.params\.vals: expected the target"):
        casplan.compile(spec, talos)


def test_collision_rows_of_some_links_only(talos) -> None:
    legs = [f"leg_{s}_{i}_link" for s in ("left", "right") for i in range(1, 7)]
    term = {"type": "collision", "params": {"coeffs": [1], "dist_pen": [0.005],
                                            "continuous": False, "query_distance": 0.05,
                                            "links": legs}}
    spec = {"basic_info": {"n_steps": 2, "manip": MANIP, "start_fixed": True},
            "constraints": [term], "init_info": {"type": "stationary"}}
    problem = casplan.compile(spec, talos)
    block = next(b for b in problem.blocks if b.source == "collision")
    assert block.jacobians.links == [k for k in problem.collision.moving_links() if k in legs]
    problem.evaluate(problem.x_init.ravel())
    found = [c for run in block.last_contacts for c in run]
    assert found and all(c.link_a in legs and c.name_b in legs for c in found)
    unrestricted = problem.collision.contacts_at(problem.start, 0.05)
    assert any(c.name_b not in legs for c in unrestricted)  # torso–arm pairs, left out above
    for links, message in ((["leg_left_1_lnk"], r"links\[0\]: unknown link 'leg_left_1_lnk'"),
                           (["left_sole_link"], r"links\[0\]: link 'left_sole_link' has no "
                                                r"collision geometry")):
        term["params"]["links"] = links
        with pytest.raises(SpecError, match=message):
            casplan.compile(spec, talos)
