"""Depth images and point clouds as data: validated, back-projected, floor removed.

A depth image is organized: an (H, W) array of depths [m] along the camera's optical axis, NaN
(or 0, or inf) where the sensor saw nothing. The camera follows the ROS optical convention
(z forward, x right, y down); a pixel (u, v) of depth z back-projects to

.. math::

    p_{cam} = z \\left(\\frac{u - c_x}{f_x},\\ \\frac{v - c_y}{f_y},\\ 1\\right)

and to ``T_cam · p_cam`` in the obstacle's frame (the world, for an obstacle at the identity).
Every check here names the field it is about (``scene.obstacles[2].cloud.intrinsics.width``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from casplan.errors import SpecError
from casplan.sym import check_transform


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics of a depth camera.

    Attributes:
        width, height: Image size [pixels].
        fx, fy: Focal lengths [pixels]; cx, cy: principal point [pixels].
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    @classmethod
    def from_fov(cls, width: int, height: int, fov_x: float) -> Intrinsics:
        """Square pixels, the principal point at the centre, horizontal field of view [rad]."""
        f = 0.5 * width / np.tan(0.5 * fov_x)
        return cls(width, height, f, f, (width - 1) / 2.0, (height - 1) / 2.0)

    def rays(self) -> np.ndarray:
        """(H, W, 3) camera-frame directions with unit z: ((u − cx)/fx, (v − cy)/fy, 1)."""
        u, v = np.meshgrid(np.arange(self.width), np.arange(self.height))
        return np.stack([(u - self.cx) / self.fx, (v - self.cy) / self.fy,
                         np.ones(u.shape)], axis=-1)


def check_depth(depth: object, intrinsics: Intrinsics | None, where: str) -> np.ndarray:
    """A depth image as a float (H, W) array, invalid pixels NaN.

    Raises:
        SpecError: ``<where>.depth`` not 2-D, empty or without a valid pixel;
            ``<where>.intrinsics.width``/``height`` not the image's size.
    """
    try:
        D = np.array(depth, dtype=float)
    except (TypeError, ValueError):
        raise SpecError(f"{where}.depth", "expected an (H, W) array of depths [m]") from None
    if D.ndim != 2:
        raise SpecError(f"{where}.depth", f"expected an (H, W) depth image, got shape {D.shape}")
    if D.size == 0:
        raise SpecError(f"{where}.depth", f"the depth image is empty (shape {D.shape})")
    D[~np.isfinite(D) | (D <= 0)] = np.nan
    if np.isnan(D).all():
        raise SpecError(f"{where}.depth", f"no valid pixel: all {D.size} depths are NaN, 0 or "
                        "inf (the sensor saw nothing)")
    if intrinsics is not None:
        for name, size, axis in (("width", intrinsics.width, 1), ("height", intrinsics.height,
                                                                   0)):
            if size != D.shape[axis]:
                raise SpecError(f"{where}.intrinsics.{name}",
                                f"{name} {size} does not match the depth image "
                                f"({D.shape[0]} rows × {D.shape[1]} columns)")
    return D


def check_points(points: object, where: str) -> np.ndarray:
    """An N×3 cloud as a float array without its non-finite rows.

    Raises:
        SpecError: ``<where>.points`` not N×3, empty, or with no finite point.
    """
    try:
        P = np.array(points, dtype=float)
    except (TypeError, ValueError):
        raise SpecError(f"{where}.points", "expected an N×3 array of points [m]") from None
    if P.ndim != 2 or P.shape[1] != 3:
        raise SpecError(f"{where}.points", f"expected an N×3 array of points, got shape "
                        f"{P.shape}")
    P = P[np.isfinite(P).all(axis=1)]
    if len(P) == 0:
        raise SpecError(f"{where}.points", "no finite point (the cloud is empty or all NaN)")
    return P


def check_camera_pose(T: object, where: str) -> np.ndarray:
    """The camera pose as a rigid (4, 4) transform.

    Raises:
        SpecError: ``<where>.camera_pose``: not 4×4, not finite, or its 3×3 block is not a
            rotation (RᵀR ≠ I or det R ≠ 1).
    """
    M = np.array(T, dtype=float)
    try:
        check_transform(M, "camera_pose")
    except Exception as err:  # check_transform raises CasplanError with its own wording
        detail = str(err).split(": ", 1)[-1]
        raise SpecError(f"{where}.camera_pose", f"{detail} (its 3×3 block must be a rotation: "
                        "RᵀR = I, det R = 1)") from None
    if np.linalg.det(M[:3, :3]) < 0:
        raise SpecError(f"{where}.camera_pose", "the 3×3 block is a reflection (det R = -1), "
                        "not a rotation")
    return M


def back_project(depth: np.ndarray, intrinsics: Intrinsics, T_cam: np.ndarray) -> np.ndarray:
    """(H, W, 3) points of a depth image in the camera pose's frame; NaN where invalid."""
    P = intrinsics.rays() * depth[..., None]
    return P @ T_cam[:3, :3].T + T_cam[:3, 3]


def drop_floor(points: np.ndarray, floor_height: float) -> np.ndarray:
    """Points (…, 3) with z < ``floor_height`` set to NaN (an organized array keeps its shape)."""
    out = np.array(points, dtype=float)
    low = out[..., 2] < floor_height
    out[low] = np.nan
    return out
