"""Virtual bases: the DOFs that place a robot's URDF root in the world.

Every robot has one: a planar base (x, y, yaw) for wheeled and fixed robots, or a 6-DOF floating
base for legged ones. Its coordinates are DOFs of the robot like joints (``base_x`` …), so terms
and the solver treat them alike; :class:`casplan.kinematics.Kinematics` premultiplies every link
pose by the base's transform.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Protocol

import casadi as ca
import numpy as np

from casplan.errors import RobotModelError


def _rows(rows: Sequence[Sequence[float | ca.SX]]) -> ca.SX:
    """A dense SX matrix from nested rows of floats and SX scalars."""
    return ca.vertcat(*[ca.horzcat(*row) for row in rows])


Motion = tuple[str, str, tuple[float, float, float]]
"""(DOF name, ``prismatic`` or ``revolute``, unit axis): one factor of a base's transform."""

X_AXIS, Y_AXIS, Z_AXIS = (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)


class VirtualBase(Protocol):
    """A virtual base between the world and the URDF root, whose coordinates are DOFs.

    Attributes:
        kind: ``planar`` or ``floating``.
        dofs: The DOF names, in canonical order.
        motions: The transform as elementary motions applied in order from the world, one per
            DOF: (DOF name, ``prismatic`` or ``revolute``, unit axis in the frame so far) —
            ``T_world_root`` is their product (compiled forward kinematics read it).
    """

    kind: str
    dofs: tuple[str, ...]
    motions: tuple[Motion, ...]

    def transform(self, sym: Mapping[str, ca.SX]) -> ca.SX:
        """World pose of the root link (4x4 SX) from the base DOF symbols in ``sym``."""
        ...


PLANAR_DOFS: tuple[str, ...] = ("base_x", "base_y", "base_yaw")
"""The planar subset of a base: x [m], y [m], yaw [rad]; the ``base`` group of every robot."""


class PlanarBase:
    """Virtual planar base between the world and the URDF root: DOFs x [m], y [m], yaw [rad].

    ``T_world_root = Trans(x, y, 0) · Rz(yaw)``.
    """

    kind = "planar"
    dofs: tuple[str, ...] = PLANAR_DOFS
    motions: tuple[Motion, ...] = (("base_x", "prismatic", X_AXIS), ("base_y", "prismatic", Y_AXIS),
                                   ("base_yaw", "revolute", Z_AXIS))

    def transform(self, sym: Mapping[str, ca.SX]) -> ca.SX:
        """World pose of the root link (4x4 SX) from the base DOF symbols in ``sym``."""
        x, y, yaw = (sym[d] for d in self.dofs)
        c, s = ca.cos(yaw), ca.sin(yaw)
        return _rows([[c, -s, 0.0, x], [s, c, 0.0, y], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]])


class FloatingBase:
    """Virtual 6-DOF floating base: x, y, z [m] and ZYX Euler angles yaw, pitch, roll [rad].

    .. math::

        T_{world,root} = \\mathrm{Trans}(x, y, z)\\, R_z(\\psi)\\, R_y(\\theta)\\, R_x(\\phi)

    Why Euler angles and not a quaternion (the original's choice, with a unit-norm constraint):
    each DOF is one unbounded variable like any joint, so the SQP's box trust region bounds the
    base's rotation in radians exactly as it bounds a joint step, ``joint_vel`` costs weigh it
    in rad², and no nonconvex equality ‖q‖ = 1 has to be linearized (a linearized norm
    constraint lets every step leave the unit sphere and adds a row per waypoint). The map is
    smooth and well conditioned near upright; its one singularity (gimbal lock) is at pitch =
    ±π/2, a posture no standing or walking robot reaches. With z = pitch = roll = 0 it is the
    planar base, so ``base`` (x, y, yaw) stays the planar subset and ``floating_base`` names all
    six.
    """

    kind = "floating"
    dofs: tuple[str, ...] = (
        "base_x",
        "base_y",
        "base_z",
        "base_yaw",
        "base_pitch",
        "base_roll",
    )
    motions: tuple[Motion, ...] = (
        ("base_x", "prismatic", X_AXIS),
        ("base_y", "prismatic", Y_AXIS),
        ("base_z", "prismatic", Z_AXIS),
        ("base_yaw", "revolute", Z_AXIS),
        ("base_pitch", "revolute", Y_AXIS),
        ("base_roll", "revolute", X_AXIS),
    )

    def transform(self, sym: Mapping[str, ca.SX]) -> ca.SX:
        """World pose of the root link (4x4 SX) from the base DOF symbols in ``sym``."""
        x, y, z, yaw, pitch, roll = (sym[d] for d in self.dofs)
        cy, sy = ca.cos(yaw), ca.sin(yaw)
        cp, sp = ca.cos(pitch), ca.sin(pitch)
        cr, sr = ca.cos(roll), ca.sin(roll)
        return _rows(
            [
                [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr, x],
                [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr, y],
                [-sp, cp * sr, cp * cr, z],
                [0.0, 0.0, 0.0, 1.0],
            ]
        )

    @staticmethod
    def values(xyz: Sequence[float] | np.ndarray, xyzw: Sequence[float] | np.ndarray) -> np.ndarray:
        """The six DOF values of a pose given as position [m] and quaternion (x, y, z, w)."""
        from scipy.spatial.transform import Rotation

        yaw_pitch_roll = Rotation.from_quat(np.asarray(xyzw, dtype=float)).as_euler("ZYX")
        return np.concatenate([np.asarray(xyz, dtype=float).reshape(3), yaw_pitch_roll])


def make_base(kind: str) -> VirtualBase:
    """The virtual base of a kind (``planar`` or ``floating``).

    Raises:
        RobotModelError: For another kind.
    """
    bases: dict[str, type[PlanarBase] | type[FloatingBase]] = {
        "planar": PlanarBase,
        "floating": FloatingBase,
    }
    if kind not in bases:
        raise RobotModelError(f"unknown base kind '{kind}': expected 'planar' or 'floating'")
    return bases[kind]()
