"""Primitive collision shapes: the core ``conv(vertices) ⊕ ball(inflate)`` contains the true shape
and reaches at most ``excess`` beyond it, the bounding radius bounds it, ``support`` and ``aabb``
are exact, and ``make`` builds the FCL primitive of the same size. World queries keep their
documented defaults (penetration only; self pairs included)."""

from __future__ import annotations

import math

import fcl
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from casplan import Robot, data
from casplan.collision import CollisionWorld
from casplan.collision.shapes import Shape, box_shape, capsule_shape, cylinder_shape, sphere_shape
from casplan.scene import Obstacle, Scene

ROUND_OFF = 1e-9
PANDA_READY = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]


def _directions(n: int = 400, seed: int = 7) -> np.ndarray:
    """Unit vectors: random ones plus the axes and the cylinder ring's vertex directions."""
    u = np.random.default_rng(seed).normal(size=(n, 3))
    ring = 2.0 * math.pi * (np.arange(32) + 0.5) / 32
    extra = np.vstack([np.eye(3), -np.eye(3), np.column_stack([np.cos(ring), np.sin(ring),
                                                                np.zeros(32)])])
    u = np.vstack([u, extra])
    return u / np.linalg.norm(u, axis=1, keepdims=True)


def _true_support(kind: str, dims: tuple[float, ...], u: np.ndarray) -> np.ndarray:
    """``max u·z`` over the true shape in its own frame, written from the geometry."""
    if kind == "box":
        return 0.5 * np.abs(u) @ np.asarray(dims)
    if kind == "sphere":
        return np.full(len(u), dims[0])
    r, half = dims[0], dims[1] / 2.0
    if kind == "capsule":
        return np.abs(u[:, 2]) * half + r
    return np.abs(u[:, 2]) * half + r * np.sqrt(1.0 - u[:, 2] ** 2)


SHAPES = [
    ("box", box_shape((0.3, 0.1, 0.05)), (0.3, 0.1, 0.05), fcl.Box),
    ("sphere", sphere_shape(0.07), (0.07,), fcl.Sphere),
    ("capsule", capsule_shape(0.04, 0.3), (0.04, 0.3), fcl.Capsule),
    ("cylinder", cylinder_shape(0.05, 0.2), (0.05, 0.2), fcl.Cylinder),
]


@pytest.mark.parametrize(("kind", "shape", "dims", "_fcl_type"), SHAPES, ids=[s[0] for s in SHAPES])
def test_core_contains_the_shape_within_its_excess(
    kind: str, shape: Shape, dims: tuple[float, ...], _fcl_type: type
) -> None:
    assert shape.kind == kind and shape.dims == pytest.approx(dims)
    u = _directions()
    true = _true_support(kind, dims, u)
    core = (shape.vertices @ u.T).max(axis=0) + shape.inflate
    assert np.all(core >= true - ROUND_OFF)  # contains the shape
    assert np.all(core <= true + shape.excess + ROUND_OFF)  # reaches at most `excess` beyond
    assert float(np.max(core - true)) == pytest.approx(shape.excess, abs=1e-6)  # excess is tight


@pytest.mark.parametrize(("kind", "shape", "dims", "_fcl_type"), SHAPES, ids=[s[0] for s in SHAPES])
def test_bounding_radius_bounds_the_core(
    kind: str, shape: Shape, dims: tuple[float, ...], _fcl_type: type
) -> None:
    reach = float(np.linalg.norm(shape.vertices, axis=1).max()) + shape.inflate
    assert shape.radius >= float(_true_support(kind, dims, _directions()).max()) - ROUND_OFF
    assert shape.radius >= reach - ROUND_OFF
    assert shape.radius <= reach + 1e-6  # and no looser than the core


@pytest.mark.parametrize(("kind", "shape", "dims", "_fcl_type"), SHAPES, ids=[s[0] for s in SHAPES])
def test_support_and_aabb_are_exact_at_a_pose(
    kind: str, shape: Shape, dims: tuple[float, ...], _fcl_type: type
) -> None:
    T = np.eye(4)
    T[:3, :3] = Rotation.random(random_state=11).as_matrix()
    T[:3, 3] = [0.2, -0.4, 0.9]
    for u in _directions(60):
        expected = float(u @ T[:3, 3]) + _true_support(kind, dims, (u @ T[:3, :3])[None])[0]
        assert shape.support(T, u) == pytest.approx(expected, abs=ROUND_OFF)
    lo, hi = shape.aabb(T)
    for axis in range(3):
        e = np.eye(3)[axis]
        assert hi[axis] == pytest.approx(shape.support(T, e), abs=ROUND_OFF)
        assert lo[axis] == pytest.approx(-shape.support(T, -e), abs=ROUND_OFF)


@pytest.mark.parametrize(("kind", "shape", "dims", "fcl_type"), SHAPES, ids=[s[0] for s in SHAPES])
def test_make_builds_the_fcl_primitive(
    kind: str, shape: Shape, dims: tuple[float, ...], fcl_type: type
) -> None:
    geometry = shape.make()
    assert isinstance(geometry, fcl_type)
    if kind == "box":
        assert list(geometry.side) == pytest.approx(dims)
    else:
        assert geometry.radius == pytest.approx(dims[0])
    if kind in ("capsule", "cylinder"):
        assert geometry.lz == pytest.approx(dims[1])
    assert shape.make() is not geometry  # a new instance per CollisionObject


# ----------------------------------------------------------------------------- world queries


@pytest.fixture(scope="module")
def panda() -> Robot:
    return Robot.load(data.robot_dir("panda") / "panda.urdf")


def _ball_near_the_hand(panda: Robot, gap: float) -> CollisionWorld:
    """A world with one small ball about ``gap`` [m] beyond the Panda's closest link at ready."""
    probe = CollisionWorld(panda, Scene())
    poses = probe.poses_at(PANDA_READY)
    hand = poses["panda_hand"][:3, 3]
    scene = Scene()
    T = np.eye(4)
    T[:3, 3] = hand + np.array([0.0, 0.0, 0.5])
    scene.add(Obstacle("ball", "sphere", radius=0.02, T_world=T))
    world = CollisionWorld(panda, scene)
    contact = world.min_distance(world.poses_at(PANDA_READY), self_collision=False)
    assert contact is not None
    T[:3, 3] -= np.array([0.0, 0.0, contact.distance - gap])
    moved = Scene()
    moved.add(Obstacle("ball", "sphere", radius=0.02, T_world=T))
    return CollisionWorld(panda, moved)


def test_in_collision_defaults_to_penetration_only(panda: Robot) -> None:
    world = _ball_near_the_hand(panda, gap=0.03)
    poses = world.poses_at(PANDA_READY)
    closest = world.min_distance(poses, self_collision=False)
    assert closest is not None and 0.0 < closest.distance < 0.05
    assert not world.in_collision(poses)
    assert world.in_collision(poses, threshold=0.05)
    assert world.first_collision(poses) is None
    hit = world.first_collision(poses, threshold=0.05, self_collision=False)
    assert hit is not None and hit.name_b == "ball" and not hit.is_self


def _self_colliding_ready(panda: Robot) -> list[float]:
    """A seeded search for a Panda configuration whose links penetrate each other."""
    world = CollisionWorld(panda, Scene())
    rng = np.random.default_rng(3)
    lo, hi = panda.dof_limits(panda.active_dofs)
    for _ in range(400):
        q = list(rng.uniform(lo, hi))
        if world.first_collision(world.poses_at(q)) is not None:
            return q
    raise AssertionError("no self-colliding configuration in 400 samples")


def test_in_collision_includes_self_pairs_by_default(panda: Robot) -> None:
    q = _self_colliding_ready(panda)
    world = CollisionWorld(panda, Scene())
    poses = world.poses_at(q)
    assert world.in_collision(poses)
    assert not world.in_collision(poses, self_collision=False)
    assert world.min_distance(poses) is not None
    assert world.min_distance(poses, self_collision=False) is None  # no obstacles, no pairs


def test_poses_at_defaults_to_the_active_dofs(panda: Robot) -> None:
    world = CollisionWorld(panda, Scene())
    default = world.poses_at(PANDA_READY)
    explicit = world.poses_at(PANDA_READY, panda.active_dofs)
    assert default.keys() == explicit.keys() == set(world.links)
    for link in default:
        assert default[link] == pytest.approx(explicit[link])
    assert not np.allclose(default["panda_hand"], world.poses_at([0.0] * 7)["panda_hand"])
