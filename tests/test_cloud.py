"""Obstacles from sensor data: simulated depth images, the three representations, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import ConvexHull

import casplan
from casplan.cloud import PointCloud, build_pieces, cloud_pieces
from casplan.cloud import geometry as g
from casplan.cloud.camera import Intrinsics, back_project
from casplan.cloud.simulate import SensorNoise, depth_image
from casplan.collision.world import CollisionWorld
from casplan.errors import SpecError
from casplan.scene import Obstacle, Scene

SMALL = Intrinsics(64, 48, 52.5, 52.5, 31.5, 23.5)
LOOK_X = np.array([[0, 0, 1, 0], [-1, 0, 0, 0], [0, -1, 0, 1.0], [0, 0, 0, 1]], float)
"""A camera at (0, 0, 1) looking along +x (optical z = world x, x right = -y, y down = -z)."""


def wall_scene() -> Scene:
    return Scene([Obstacle("wall", "box", size=[0.1, 3.0, 2.0],
                           T_world=np.array([[1, 0, 0, 2.05], [0, 1, 0, 0], [0, 0, 1, 1.0],
                                             [0, 0, 0, 1]], float))])


def test_simulated_depth_sees_the_wall_with_seeded_noise():
    exact = depth_image(wall_scene(), LOOK_X, SMALL, noise=None, floor=None)
    assert exact.shape == (48, 64)
    np.testing.assert_allclose(exact[np.isfinite(exact)], 2.0, atol=1e-9)
    a = depth_image(wall_scene(), LOOK_X, SMALL, seed=5, floor=None)
    b = depth_image(wall_scene(), LOOK_X, SMALL, seed=5, floor=None)
    c = depth_image(wall_scene(), LOOK_X, SMALL, seed=6, floor=None)
    np.testing.assert_array_equal(np.nan_to_num(a), np.nan_to_num(b))
    assert not np.array_equal(np.nan_to_num(a), np.nan_to_num(c))
    sigma = SensorNoise().sigma0 + SensorNoise().sigma2 * 1.6**2
    assert abs(np.nanstd(a - exact) - sigma) < 0.3 * sigma
    points = back_project(exact, SMALL, LOOK_X).reshape(-1, 3)
    np.testing.assert_allclose(points[np.isfinite(points[:, 0]), 0], 2.0, atol=1e-9)


def test_merged_voxels_cover_exactly_the_occupied_cells():
    rng = np.random.default_rng(0)
    grid = rng.random((7, 6, 5)) < 0.4
    grid[1:5, 1:4, 2] = True
    boxes = g.merge_voxels(grid)
    cover = np.zeros(grid.shape, int)
    for lo, hi in boxes:
        cover[lo[0]:hi[0], lo[1]:hi[1], lo[2]:hi[2]] += 1
    np.testing.assert_array_equal(cover, grid.astype(int))  # exact, and no overlap
    assert len(boxes) < grid.sum()


def test_merged_voxels_grow_along_every_axis():
    """A solid block is one box. A 2 × 2 × 2 cube with one more cell beside its top layer is
    two: the cube, then the cell — growing a layer's rectangle only into an equal one above
    made three (the bottom layer, then the top one in two)."""
    (lo, hi), = g.merge_voxels(np.ones((3, 4, 5), bool))
    np.testing.assert_array_equal(np.concatenate([lo, hi]), [0, 0, 0, 3, 4, 5])
    grid = np.zeros((3, 2, 2), bool)
    grid[:2] = True
    grid[2, 0, 1] = True
    boxes = sorted(np.concatenate(b).tolist() for b in g.merge_voxels(grid))
    assert boxes == [[0, 0, 0, 2, 2, 2], [2, 0, 1, 3, 1, 2]]
    with pytest.raises(casplan.CasplanError, match="3-D grid"):
        g.merge_voxels(np.ones((2, 2), bool))


def test_a_plane_of_points_becomes_few_boxes_containing_every_point():
    u, v = np.meshgrid(np.linspace(0, 1, 40), np.linspace(0, 0.5, 20))
    points = np.column_stack([u.ravel(), v.ravel(), np.full(u.size, 0.7)])
    shapes = g.voxel_boxes(points, 0.05)
    assert len(shapes) <= 3
    lo = np.array([V.min(axis=0) for V, _ in shapes])
    hi = np.array([V.max(axis=0) for V, _ in shapes])
    inside = ((points[:, None] >= lo - 1e-12) & (points[:, None] <= hi + 1e-12)).all(-1)
    assert inside.any(axis=1).all()


def test_fitted_boxes_hold_their_points_and_no_more_than_padding_beyond():
    """``fit``: each merged box shrinks to its points: a noisy table top in 5 cm voxels is
    a few boxes no thicker than its points plus the padding (the voxels were up to 10 cm),
    every point inside, and every box inside its voxel box grown by the padding."""
    rng = np.random.default_rng(3)
    u, v = np.meshgrid(np.linspace(0.013, 1.013, 60), np.linspace(0.021, 0.52, 30))
    points = np.column_stack([u.ravel(), v.ravel(), 0.731 + rng.normal(0, 0.002, u.size)])
    voxels = g.voxel_boxes(points, 0.05, padding=0.01)
    fitted = g.voxel_boxes(points, 0.05, padding=0.01, fit=True)
    assert len(fitted) == len(voxels) <= 4
    for (V, _), (W, _) in zip(fitted, voxels, strict=True):
        assert (V.min(axis=0) >= W.min(axis=0) - 1e-12).all()
        assert (V.max(axis=0) <= W.max(axis=0) + 1e-12).all()
    lo = np.array([V.min(axis=0) for V, _ in fitted])
    hi = np.array([V.max(axis=0) for V, _ in fitted])
    inside = ((points[:, None] >= lo + 0.01 - 1e-12) & (points[:, None] <= hi - 0.01 + 1e-12))
    assert inside.all(-1).any(axis=1).all()  # inside even without the padding
    thickness = hi[:, 2] - lo[:, 2]
    assert thickness.max() <= np.ptp(points[:, 2]) + 0.02 + 1e-12 < 0.05
    single = g.voxel_boxes(np.array([[0.3, 0.3, 0.3]]), 0.05, fit=True)
    np.testing.assert_allclose(np.ptp(single[0][0], axis=0), g.MIN_EXTENT)


def test_organized_mesh_drops_depth_discontinuities():
    depth = np.full((10, 12), 2.0)
    depth[:, 6:] = 3.0  # a step of 1 m
    K = Intrinsics(12, 10, 10.0, 10.0, 5.5, 4.5)
    V, F = g.organized_mesh(back_project(depth, K, LOOK_X), max_edge=0.5)
    assert len(F) == 2 * 9 * 5 + 2 * 9 * 5  # both flat halves, not the 9 quads across the step
    edges = np.linalg.norm(V[F] - np.roll(V[F], 1, axis=1), axis=2)
    assert edges.max() <= 0.5


def _inside(point: np.ndarray, piece) -> bool:
    equations = ConvexHull(piece[0]).equations
    return bool((equations[:, :3] @ point + equations[:, 3] <= 1e-9).all())


def test_a_grown_piece_holds_every_point_within_padding_and_faces_outward():
    rng = np.random.default_rng(0)
    prism = g.extrude(rng.normal(size=(3, 3)), np.array([[0, 1, 2]]), np.zeros(3), 0.05)[0]
    V, F = g.grown((prism, g.PRISM_FACES), 0.02)
    u = rng.normal(size=(200, 3))
    u *= rng.uniform(0.0, 0.0199, (200, 1)) / np.linalg.norm(u, axis=1, keepdims=True)
    assert all(_inside(p, (V, F)) for p in prism[rng.integers(0, 6, 200)] + u)
    assert not _inside(prism.mean(axis=0) + np.array([10.0, 0, 0]), (V, F))
    normals = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    assert (np.einsum("ij,ij->i", normals, V[F].mean(axis=1) - V.mean(axis=0)) > 0).all()


def test_mesh_pieces_hold_every_seen_point_and_the_solid_behind_it():
    """Decimation pulls a surface's boundary in; the pieces still hold every point the mesh
    was made of, and its copy ``thickness`` behind (here without padding)."""
    depth = depth_image(wall_scene(), LOOK_X, SMALL, noise=None, floor=None)
    cloud = PointCloud(depth=depth, intrinsics=SMALL, camera_pose=LOOK_X, representation="mesh",
                       max_faces=40, thickness=0.05, padding=0.0, floor_height=-1)
    shapes = build_pieces(cloud)
    seen, _ = g.organized_mesh(cloud.organized(smooth=True), cloud.max_edge)
    ray = seen - LOOK_X[:3, 3]
    points = np.vstack([seen, seen + 0.05 * ray / np.linalg.norm(ray, axis=1, keepdims=True)])
    held = np.zeros(len(points), bool)
    for V, _ in shapes:
        planes = ConvexHull(V).equations
        held |= (points @ planes[:, :3].T + planes[:, 3]).max(axis=1) <= 1e-9
    assert held.all()
    xs = np.concatenate([V[:, 0] for V, _ in shapes])
    assert xs.min() > 2.0 - 0.05 - 1e-6 and xs.max() < 2.0 + 0.05 + 0.06  # voxel-sized at most


def test_padded_mesh_pieces_reach_the_true_edges_of_a_surface():
    """The mesh stops at the last pixel on a surface; padding covers the pixel to its true
    edge: the wall's pieces span its whole seen extent."""
    wall = Scene([Obstacle("wall", "box", size=[0.1, 1.0, 0.6],
                           T_world=np.array([[1, 0, 0, 2.05], [0, 1, 0, 0.1], [0, 0, 1, 1.0],
                                             [0, 0, 0, 1]], float))])
    depth = depth_image(wall, LOOK_X, SMALL, noise=None, floor=None)
    cloud = PointCloud(depth=depth, intrinsics=SMALL, camera_pose=LOOK_X, representation="mesh",
                       max_faces=40, thickness=0.05, padding=0.02, floor_height=-1)
    V = np.vstack([V for V, _ in build_pieces(cloud)])
    assert V[:, 1].min() <= 0.1 - 0.5 and V[:, 1].max() >= 0.1 + 0.5
    assert V[:, 2].min() <= 1.0 - 0.3 and V[:, 2].max() >= 1.0 + 0.3


def test_convex_decomposition_respects_max_pieces_and_holds_what_it_cut():
    depth = depth_image(wall_scene(), LOOK_X, SMALL, noise=None, floor=None)
    cloud = PointCloud(depth=depth, intrinsics=SMALL, camera_pose=LOOK_X,
                       representation="convex", max_faces=60, max_pieces=4, floor_height=-1)
    seen, faces = g.organized_mesh(cloud.organized(smooth=True), cloud.max_edge)
    V, F = g.decimate(seen, faces, cloud.max_faces)
    prisms = g.extrude(V, F, LOOK_X[:3, 3], cloud.thickness)
    decomposed = g.convex_pieces(*g.thick_surface(prisms), cloud.concavity, cloud.max_pieces)
    assert 1 <= len(decomposed) <= 4
    shapes = build_pieces(cloud)  # V-HACD's pieces, grown to hold the seen points, + boxes
    assert len(shapes) >= len(decomposed)
    held = np.zeros(len(seen), bool)
    for V, _ in shapes:
        planes = ConvexHull(V).equations
        held |= (seen @ planes[:, :3].T + planes[:, 3]).max(axis=1) <= 1e-9
    assert held.all()
    xs = np.concatenate([V[:, 0] for V, _ in shapes])
    assert xs.min() > 1.9 and xs.max() < 2.2


def test_a_cloud_obstacle_is_seen_by_the_collision_world():
    pr2 = casplan.Robot.load("pr2")
    points = np.column_stack([np.full(50, 0.55), np.linspace(-0.5, 0.5, 50), np.full(50, 0.8)])
    obstacle = Obstacle("cloud", "point_cloud",
                        cloud=PointCloud(points=points, voxel_size=0.05, min_points=1))
    world = CollisionWorld(pr2, Scene([obstacle]))
    assert len(world.obstacle_entries) >= 1
    far = world.poses_at(pr2.joint_values(["base_x"]) - 3.0, ["base_x"])
    near = world.poses_at(pr2.joint_values(["base_x"]), ["base_x"])
    assert world.min_distance(far, self_collision=False).distance > 1.0
    close = world.min_distance(near, self_collision=False)
    assert close is not None and close.name_b == "cloud" and close.distance < 0.6
    assert cloud_pieces(obstacle) is cloud_pieces(obstacle)  # cached by content


def _spec_with_cloud(tmp_path, depth, **cloud):
    np.save(tmp_path / "depth.npy", depth)
    entry = {"depth": "depth.npy", "intrinsics": {"width": 64, "height": 48, "fx": 52.5,
                                                   "fy": 52.5, "cx": 31.5, "cy": 23.5},
             "camera_pose": LOOK_X.tolist(), **cloud}
    return {
        "robot": {"model": "pr2"},
        "scene": {"obstacles": [{"name": "kinect", "type": "point_cloud", "cloud": entry}]},
        "basic_info": {"n_steps": 2, "manip": "rightarm"},
        "costs": [{"type": "collision", "params": {"coeffs": [10], "dist_pen": [0.02]}}],
        "init_info": {"type": "stationary"},
    }


def _scene_error(tmp_path, depth, **cloud) -> SpecError:
    spec = casplan.load_spec(_spec_with_cloud(tmp_path, depth, **cloud))
    with pytest.raises(SpecError) as caught:
        Scene.from_spec(spec.raw.scene, tmp_path)
    return caught.value


def test_a_spec_obstacle_from_a_depth_file(tmp_path):
    depth = depth_image(wall_scene(), LOOK_X, SMALL, seed=1, floor=None)
    spec = casplan.load_spec(_spec_with_cloud(tmp_path, depth, voxel_size=0.1))
    scene = Scene.from_spec(spec.raw.scene, tmp_path)
    cloud = scene["kinect"].cloud
    assert cloud.representation == "boxes" and cloud.voxel_size == 0.1
    assert cloud.source == "scene.obstacles[0].cloud"
    assert len(cloud_pieces(scene["kinect"])) >= 1


@pytest.mark.parametrize("depth, cloud, field, words", [
    (np.zeros((0, 64)), {}, "cloud.depth", "empty"),
    (np.full((48, 64), np.nan), {}, "cloud.depth", "no valid pixel"),
    (np.full((48, 60), 2.0), {}, "cloud.intrinsics.width", "does not match"),
    (np.full((48, 64), 2.0), {"voxel_size": 0}, "cloud.voxel_size", "must be > 0"),
    (np.full((48, 64), 2.0), {"camera_pose": (2 * np.eye(4)).tolist()}, "cloud.camera_pose",
     "rotation"),
    (np.full((48, 64), 2.0), {"camera_pose": np.diag([1.0, 1, -1, 1]).tolist()},
     "cloud.camera_pose", "reflection"),
])
def test_bad_cloud_input_names_the_field(tmp_path, depth, cloud, field, words):
    err = _scene_error(tmp_path, depth, **cloud)
    assert err.path == f"scene.obstacles[0].{field}", err
    assert words in err.message


def test_points_need_boxes_and_a_missing_file_is_named(tmp_path):
    with pytest.raises(SpecError, match="representation"):
        PointCloud(points=np.ones((5, 3)), representation="mesh")
    with pytest.raises(SpecError) as caught:
        PointCloud(points=np.full((5, 3), np.nan))
    assert caught.value.path == "cloud.points"
    spec = casplan.load_spec(_spec_with_cloud(tmp_path, np.ones((48, 64))))
    (tmp_path / "depth.npy").unlink()
    with pytest.raises(SpecError) as caught:
        Scene.from_spec(spec.raw.scene, tmp_path)
    assert caught.value.path == "scene.obstacles[0].cloud.depth"
