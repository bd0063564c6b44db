"""Simulated depth images: ray casting a scene from a camera, with a Kinect's noise.

There is no camera here, so test data is made: every obstacle of a scene (and a floor at z = 0)
becomes a triangle mesh, one ray per pixel is cast from the camera (trimesh, with Embree when
installed), and the depth along the optical axis is perturbed as a first-generation Kinect's:
an axial noise σ(z) = 0.0012 + 0.0019 (z − 0.4)² [m] (Nguyen, Izadi and Lovell, 3DIMPVT 2012),
no return beyond ``max_range`` or below ``min_range``, and a fraction ``dropout`` of pixels lost
at random. The generator and its seed are what is shipped, never the images.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from casplan.cloud.camera import Intrinsics
from casplan.scene import Scene

HEAD_CAMERA = "wide_stereo_optical_frame"
"""The PR2 link used as the head camera (optical convention: z forward, x right, y down); the
model casplan loads has no Kinect link, its wide stereo pair sits on the same head plate."""
KINECT_QVGA = Intrinsics(320, 240, 262.5, 262.5, 159.5, 119.5)
"""A Kinect's depth camera at 320 × 240 (its 640 × 480 intrinsics halved: 57° × 49°)."""


@dataclass(frozen=True)
class SensorNoise:
    """The noise model of :func:`depth_image` (see the module docstring).

    Attributes:
        sigma0, sigma2: σ(z) = sigma0 + sigma2 (z − 0.4)² [m].
        dropout: Fraction of pixels with no return.
        min_range, max_range: Depths outside are no return [m].
    """

    sigma0: float = 0.0012
    sigma2: float = 0.0019
    dropout: float = 0.01
    min_range: float = 0.5
    max_range: float = 6.0


def _obstacle_mesh(obstacle):
    """A triangle mesh of one obstacle at its world pose (None for a point cloud)."""
    import trimesh

    from casplan.collision.shapes import obstacle_shapes

    if obstacle.type == "point_cloud":
        return None
    if obstacle.type == "box":
        mesh = trimesh.creation.box(extents=obstacle.size)
    elif obstacle.type == "sphere":
        mesh = trimesh.creation.icosphere(subdivisions=3, radius=obstacle.radius)
    elif obstacle.type == "cylinder":
        mesh = trimesh.creation.cylinder(radius=obstacle.radius, height=obstacle.length)
    elif obstacle.type == "capsule":
        mesh = trimesh.creation.capsule(height=obstacle.length, radius=obstacle.radius)
    else:
        parts = [trimesh.Trimesh(s.vertices, s.faces) for s in obstacle_shapes(obstacle)]
        mesh = trimesh.util.concatenate(parts)
    mesh.apply_transform(obstacle.T_world)
    return mesh


def scene_mesh(scene: Scene, floor: float | None = 0.0):
    """One trimesh of every obstacle, plus a 20 m floor square at z = ``floor`` (None: none)."""
    import trimesh

    meshes = [m for m in map(_obstacle_mesh, scene) if m is not None]
    if floor is not None:
        slab = trimesh.creation.box(extents=[20.0, 20.0, 0.01])
        slab.apply_translation([0.0, 0.0, floor - 0.005])
        meshes.append(slab)
    return trimesh.util.concatenate(meshes)


def depth_image(scene: Scene, T_cam: np.ndarray, intrinsics: Intrinsics = KINECT_QVGA,
                noise: SensorNoise | None = SensorNoise(), seed: int = 0,
                floor: float | None = 0.0) -> np.ndarray:
    """The (H, W) depth image [m] a camera at ``T_cam`` (optical frame, world) sees of
    ``scene`` and the floor; NaN where there is no return.

    Args:
        scene: The true scene.
        T_cam: (4, 4) world pose of the optical frame (z forward, x right, y down).
        intrinsics: The camera.
        noise: The sensor model (None: exact depths).
        seed: Seed of the noise (the same seed gives the same image).
        floor: Height of the floor plane [m], None for none.
    """
    mesh = scene_mesh(scene, floor)
    rays = intrinsics.rays().reshape(-1, 3)
    R, origin = T_cam[:3, :3], T_cam[:3, 3]
    directions = rays @ R.T
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    origins = np.repeat(origin[None], len(directions), axis=0)
    hits, index_ray, _ = mesh.ray.intersects_location(origins, directions,
                                                      multiple_hits=False)
    depth = np.full(len(directions), np.nan)
    depth[index_ray] = (hits - origin) @ R[:, 2]
    rng = np.random.default_rng(seed)
    if noise is not None:
        sigma = noise.sigma0 + noise.sigma2 * (depth - 0.4) ** 2
        depth = depth + rng.standard_normal(depth.shape) * np.nan_to_num(sigma)
        with np.errstate(invalid="ignore"):
            lost = (depth < noise.min_range) | (depth > noise.max_range)
        lost |= rng.random(depth.shape) < noise.dropout
        depth[lost] = np.nan
    return depth.reshape(intrinsics.height, intrinsics.width)


def camera_pose(robot, link: str = HEAD_CAMERA) -> np.ndarray:
    """World pose (4, 4) of a robot's camera link at its current state (base included)."""
    kin = robot.kinematics(list(robot.base.dofs))
    return kin.link_transform_numeric(link, robot.base_pose)
