"""Obstacles from sensor data: a depth image (or an N×3 cloud) as collision geometry.

A scene obstacle of type ``point_cloud`` carries a :class:`PointCloud`: an organized depth image
with the camera's intrinsics and pose (or an N×3 cloud), and the representation chosen for it —
``boxes``, ``mesh`` or ``convex`` (:mod:`casplan.cloud.geometry`). In a spec::

    scene:
      obstacles:
        - name: kinect
          type: point_cloud
          cloud:
            depth: depth.npy                  # (H, W) [m], NaN where nothing was seen
            intrinsics: {width: 320, height: 240, fx: 262.5, fy: 262.5, cx: 159.5, cy: 119.5}
            camera_pose: {xyz: [2.8, 1.7, 1.3], wxyz: [...]}   # or a 4x4 matrix
            representation: boxes             # boxes | mesh | convex
            voxel_size: 0.05                  # boxes [m]

The floor (points below ``floor_height`` [m]) is dropped first, in every representation: the
robot stands on it. The depth image can also come from :func:`casplan.cloud.simulate.depth_image`
(ray casting a scene from a camera, with sensor noise).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from casplan.cloud.camera import (
    Intrinsics,
    back_project,
    check_camera_pose,
    check_depth,
    check_points,
    drop_floor,
)
from casplan.errors import SpecError

REPRESENTATIONS = ("boxes", "mesh", "convex")
_MEMORY: dict[str, list] = {}


@dataclass(frozen=True, eq=False)
class PointCloud:
    """A depth image (or N×3 cloud) and how to turn it into collision geometry.

    Attributes:
        depth: (H, W) depths [m] along the optical axis (NaN, 0, inf: no return), or None.
        intrinsics: The camera's :class:`~casplan.cloud.camera.Intrinsics` (with ``depth``).
        camera_pose: (4, 4) pose of the camera's optical frame (z forward, x right, y down) in
            the obstacle's frame (with ``depth``).
        points: (N, 3) points in the obstacle's frame [m], instead of a depth image.
        representation: ``boxes``, ``mesh`` or ``convex``.
        voxel_size: ``boxes``: voxel edge [m]; ``mesh``/``convex``: the edge of the boxes
            holding seen points that no piece is within two voxels of.
        floor_height: Points lower than this (obstacle-frame z) are the floor, dropped [m].
        max_edge: ``mesh``/``convex``: triangles with a longer edge are not made [m] (depth
            discontinuities).
        max_faces: ``mesh``/``convex``: the mesh is decimated to at most this many triangles.
        min_points: ``boxes``: a voxel with fewer points is noise, left empty.
        thickness: ``mesh``/``convex``: depth of the solid assumed behind a seen surface [m].
        padding: Every representation is grown by this on every side [m] (sensor noise, the
            last pixel short of a true edge): boxes by their faces, mesh and convex pieces by
            the Minkowski sum with a cube of this half-edge (after they were grown to hold
            every seen point, :func:`casplan.cloud.geometry.holding`).
        concavity: ``convex``: V-HACD's allowed volume error [percent].
        max_pieces: ``convex``: most V-HACD pieces (boxes for seen points far from them come
            on top).
        source: The spec path, for messages.
    """

    depth: np.ndarray | None = None
    intrinsics: Intrinsics | None = None
    camera_pose: np.ndarray | None = None
    points: np.ndarray | None = None
    representation: str = "boxes"
    voxel_size: float = 0.05
    floor_height: float = 0.05
    max_edge: float = 0.1
    max_faces: int = 600
    min_points: int = 2
    thickness: float = 0.05
    padding: float = 0.02
    concavity: float = 4.0
    max_pieces: int = 64
    source: str = field(default="cloud")

    def __post_init__(self) -> None:
        where = self.source
        if self.representation not in REPRESENTATIONS:
            raise SpecError(f"{where}.representation", f"expected one of "
                            f"{', '.join(REPRESENTATIONS)}, got '{self.representation}'")
        if not float(self.padding) >= 0:
            raise SpecError(f"{where}.padding", f"must be ≥ 0, got {self.padding}")
        for name in ("voxel_size", "max_edge", "thickness", "concavity"):
            value = float(getattr(self, name))
            if not value > 0:
                raise SpecError(f"{where}.{name}", f"must be > 0, got {value}")
        for name in ("max_faces", "min_points"):
            if int(getattr(self, name)) < 1:
                raise SpecError(f"{where}.{name}", f"must be ≥ 1, got {getattr(self, name)}")
        if (self.depth is None) == (self.points is None):
            raise SpecError(where, "give either a depth image (depth, intrinsics, camera_pose) "
                            "or points, not both or neither")
        if self.depth is not None:
            if self.intrinsics is None or self.camera_pose is None:
                missing = "intrinsics" if self.intrinsics is None else "camera_pose"
                raise SpecError(f"{where}.{missing}", "a depth image needs intrinsics and "
                                "camera_pose")
            object.__setattr__(self, "depth", check_depth(self.depth, self.intrinsics, where))
            object.__setattr__(self, "camera_pose", check_camera_pose(self.camera_pose,
                                                                      where))
        else:
            object.__setattr__(self, "points", check_points(self.points, where))
            if self.representation != "boxes":
                raise SpecError(f"{where}.representation", f"'{self.representation}' joins "
                                "neighbouring pixels, so it needs an organized depth image; "
                                "an N×3 cloud can only be 'boxes'")

    def organized(self, smooth: bool = False) -> np.ndarray:
        """(H, W, 3) points in the obstacle frame, NaN where missing or on the floor; with
        ``smooth``, of the 3 × 3 median-filtered depths (:func:`geometry.median_filter`)."""
        from casplan.cloud.geometry import median_filter

        assert self.depth is not None and self.intrinsics is not None
        assert self.camera_pose is not None
        depth = median_filter(self.depth) if smooth else self.depth
        return drop_floor(back_project(depth, self.intrinsics, self.camera_pose),
                          self.floor_height)

    def cloud(self) -> np.ndarray:
        """(N, 3) valid points without the floor."""
        P = self.organized().reshape(-1, 3) if self.points is None else drop_floor(
            self.points, self.floor_height)
        return P[np.isfinite(P).all(axis=1)]

    def key(self) -> str:
        """A digest of the data and settings (the cache key of its shapes)."""
        digest = hashlib.sha256()
        for array in (self.depth, self.camera_pose, self.points):
            digest.update(b"-" if array is None else np.ascontiguousarray(array).tobytes())
        settings = (self.intrinsics, self.representation, self.voxel_size, self.floor_height,
                    self.max_edge, self.max_faces, self.min_points, self.thickness, self.padding,
                    self.concavity, self.max_pieces)
        digest.update(repr(settings).encode())
        return digest.hexdigest()


def build_pieces(cloud: PointCloud) -> list:
    """The convex pieces of a cloud in its representation (uncached)."""
    from casplan.cloud import geometry

    if cloud.representation == "boxes":
        return geometry.voxel_boxes(cloud.cloud(), cloud.voxel_size, cloud.min_points,
                                    cloud.padding, fit=True)
    seen, faces = geometry.organized_mesh(cloud.organized(smooth=True), cloud.max_edge)
    V, F = geometry.decimate(seen, faces, cloud.max_faces)
    assert cloud.camera_pose is not None
    eye = cloud.camera_pose[:3, 3]
    prisms = geometry.extrude(V, F, eye, cloud.thickness)
    if cloud.representation == "mesh":
        pieces = geometry.prism_pieces(prisms)
    else:
        pieces = geometry.convex_pieces(*geometry.thick_surface(prisms), cloud.concavity,
                                        cloud.max_pieces)
    solid = np.vstack([seen, geometry.behind(seen, eye, cloud.thickness)])
    pieces = geometry.holding(pieces, solid, 2.0 * cloud.voxel_size, cloud.voxel_size)
    return [geometry.grown(piece, cloud.padding) for piece in pieces]


def cloud_pieces(obstacle: Any) -> list:
    """The convex pieces (vertices, triangles) of a ``point_cloud`` obstacle (cached in memory
    by content).

    Raises:
        SpecError: The cloud gives no piece (everything was floor or missing), at the
            obstacle's ``cloud`` path.
    """
    cloud: PointCloud = obstacle.cloud
    key = cloud.key()
    shapes = _MEMORY.get(key)
    if shapes is None:
        shapes = build_pieces(cloud)
        if not shapes:
            raise SpecError(cloud.source, "the cloud gives no obstacle: every point is missing "
                            f"or below floor_height ({cloud.floor_height} m)")
        if len(_MEMORY) > 32:
            _MEMORY.clear()
        _MEMORY[key] = shapes
    return shapes


def clear_cache() -> None:
    """Forget the cached pieces of clouds (for timing their construction)."""
    _MEMORY.clear()
