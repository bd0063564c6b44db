"""Symbolic helpers (CasADi SX) shared by terms and user code.

Transforms are 4×4 homogeneous matrices named by frame pair, ``T_world_link``; quaternions are
(w, x, y, z).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, Protocol

import casadi as ca
import numpy as np

from casplan.errors import CasplanError

if TYPE_CHECKING:
    from casplan.kinematics import Kinematics
    from casplan.robot import Robot


def check_transform(T: Any, what: str) -> np.ndarray:
    """``T`` as a float (4, 4) rigid transform; raises CasplanError naming ``what`` otherwise."""
    M = np.array(T, dtype=float)
    if M.shape != (4, 4) or not np.all(np.isfinite(M)):
        raise CasplanError(f"{what}: expected a finite 4x4 transform, got shape {M.shape}")
    R = M[:3, :3]
    if np.abs(R.T @ R - np.eye(3)).max() > 1e-6 or np.abs(M[3] - (0, 0, 0, 1)).max() > 1e-12:
        raise CasplanError(f"{what}: the 4x4 matrix is not a rigid transform")
    return M


def quat_to_matrix(wxyz: Sequence[float]) -> np.ndarray:
    """Rotation matrix (3, 3) of a quaternion (w, x, y, z); it is normalized first.

    Raises:
        ValueError: For a zero quaternion or a wrong length.
    """
    q = np.asarray(wxyz, dtype=float).reshape(4)
    norm = float(np.linalg.norm(q))
    if not norm > 1e-12:
        raise ValueError(f"quaternion {list(q)} has zero norm")
    w, x, y, z = q / norm
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def pose_matrix(xyz: Sequence[float], wxyz: Sequence[float]) -> np.ndarray:
    """Homogeneous transform (4, 4) from a position [m] and a quaternion (w, x, y, z)."""
    T = np.eye(4)
    T[:3, :3] = quat_to_matrix(wxyz)
    T[:3, 3] = np.asarray(xyz, dtype=float).reshape(3)
    return T


def invert_transform(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid transform: [Rᵀ, −Rᵀt]."""
    out = np.eye(4)
    out[:3, :3] = T[:3, :3].T
    out[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return out


def _shepperd_branches(R: ca.SX) -> list[tuple[ca.SX, ...]]:
    """The four (w, x, y, z) formulas of Shepperd's method, one per largest diagonal term."""
    r = [[R[i, j] for j in range(3)] for i in range(3)]
    tr = r[0][0] + r[1][1] + r[2][2]
    s0 = 2 * ca.sqrt(ca.fmax(tr + 1, 1e-12))
    s1 = 2 * ca.sqrt(ca.fmax(1 + r[0][0] - r[1][1] - r[2][2], 1e-12))
    s2 = 2 * ca.sqrt(ca.fmax(1 + r[1][1] - r[0][0] - r[2][2], 1e-12))
    s3 = 2 * ca.sqrt(ca.fmax(1 + r[2][2] - r[0][0] - r[1][1], 1e-12))
    return [
        (s0 / 4, (r[2][1] - r[1][2]) / s0, (r[0][2] - r[2][0]) / s0, (r[1][0] - r[0][1]) / s0),
        ((r[2][1] - r[1][2]) / s1, s1 / 4, (r[0][1] + r[1][0]) / s1, (r[0][2] + r[2][0]) / s1),
        ((r[0][2] - r[2][0]) / s2, (r[0][1] + r[1][0]) / s2, s2 / 4, (r[1][2] + r[2][1]) / s2),
        ((r[1][0] - r[0][1]) / s3, (r[0][2] + r[2][0]) / s3, (r[1][2] + r[2][1]) / s3, s3 / 4),
    ]


def matrix_to_quat(R: ca.SX) -> ca.SX:
    """Unit quaternion (4, 1) = (w, x, y, z) of a symbolic rotation matrix, with w ≥ 0.

    Shepperd's method picks the numerically safe formula by the largest of trace and diagonal;
    the sign is chosen so w ≥ 0, which makes the vector part continuous away from 180°.
    """
    b = _shepperd_branches(R)
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    d0, d1, d2 = R[0, 0], R[1, 1], R[2, 2]
    use1 = ca.logic_and(d0 >= d1, d0 >= d2)
    use2 = d1 >= d2
    q = []
    for k in range(4):
        diag = ca.if_else(use1, b[1][k], ca.if_else(use2, b[2][k], b[3][k]))
        q.append(ca.if_else(tr > 0, b[0][k], diag))
    sign = ca.if_else(q[0] < 0, -1, 1)
    return sign * ca.vertcat(*q)


def pose_error(T_world_link: ca.SX, T_world_target: np.ndarray) -> ca.SX:
    """TrajOpt's pose error (6, 1): E = T_target⁻¹ · T_link → [vec(quat(E)), E.t].

    The first three rows are the quaternion vector part (≈ half the rotation angle times the axis
    [rad/2] for small errors), the last three the link position in the target frame [m].
    """
    E = ca.mtimes(ca.DM(invert_transform(T_world_target)), T_world_link)
    quat = matrix_to_quat(E[:3, :3])
    return ca.vertcat(quat[1:4], E[:3, 3])


# --- The robot's link transforms for user terms (numeric or symbolic, by the type of q) -------


def _is_symbolic(q) -> bool:
    return isinstance(q, (ca.SX, ca.MX))


class HasKinematics(Protocol):
    """What the link helpers need of a problem or a builder: its DOFs and their FK."""

    dofs: tuple[str, ...]
    kinematics: Kinematics
    robot_p: np.ndarray
    robot: Robot

    @property
    def n_dof(self) -> int: ...


def _problem_kinematics(problem: HasKinematics) -> tuple[Kinematics, ca.SX, np.ndarray]:
    """(kinematics, parameter symbol, parameter values) of a problem's DOF group."""
    kin = problem.kinematics
    return kin, kin.p, problem.robot_p


def _check_q(problem, q, what: str) -> None:
    size = int(q.numel()) if _is_symbolic(q) else int(np.asarray(q).size)
    if size != problem.n_dof:
        raise ValueError(
            f"{what} needs the {problem.n_dof} DOF values of one timestep "
            f"({', '.join(problem.dofs)}), got {size}; slice the variables of one timestep"
        )


def link_pose(problem, link: str, q):
    """T_world_link (4, 4) of ``link`` at the DOF values q of one timestep.

    The other joints of the robot take their values at compile time. With q a numpy array
    (n_dof,) the result is a numpy array; with q a CasADi SX/MX (n_dof, 1) it is symbolic, so one
    user function serves numeric and symbolic (exact-Jacobian) terms alike.

    Args:
        problem: A :class:`casplan.Problem` or :class:`casplan.ProblemBuilder` (its DOFs).
        link: A link of the robot.
        q: (n_dof,) DOF values [rad or m], in the order of ``problem.dofs``.

    Raises:
        RobotModelError: Unknown link. ValueError: q is not one timestep's DOFs.
    """
    _check_q(problem, q, "link_pose")
    kin, p_sym, p_value = _problem_kinematics(problem)
    fk = kin.link_transform(link)
    if isinstance(q, ca.SX):
        return fk(q, p_sym)
    if isinstance(q, ca.MX):
        return fk(q, ca.DM(p_value))
    return np.asarray(fk(np.asarray(q, float).reshape(-1), p_value), dtype=float)


def link_position(problem, link: str, q):
    """Position (3,) [m] of ``link``'s origin in the world frame (see :func:`link_pose`)."""
    T = link_pose(problem, link, q)
    return T[:3, 3]


def link_rotation(problem, link: str, q):
    """R_world_link (3, 3) of ``link`` (see :func:`link_pose`)."""
    T = link_pose(problem, link, q)
    return T[:3, :3]


def link_direction(problem, link: str, local: Sequence[float], q):
    """World coordinates (3,) of a direction fixed in ``link``'s frame: R_world_link · local.

    The tutorial's cup: ``link_direction(problem, "r_gripper_tool_frame", [0, 0, 1], q)[:2]``
    is zero when the gripper's z axis points straight up (or down).
    """
    R = link_rotation(problem, link, q)
    vector = np.asarray(local, dtype=float)
    if _is_symbolic(R):
        return ca.mtimes(R, ca.DM(vector))
    return R @ local


def joint_axis(problem, joint: str, q):
    """World direction (3,) of a joint's axis: R_world_child · axis (unit, dimensionless).

    For a revolute DOF j this is the axis ω_j of the tutorial's analytic Jacobian: a direction
    d fixed in a link below the joint turns at ∂d/∂q_j = ω_j × d.
    """
    model = problem.robot.tree.joints.get(joint)
    if model is None:
        from casplan.errors import RobotModelError

        raise RobotModelError(f"unknown joint '{joint}' of {problem.robot.name}")
    R = link_rotation(problem, model.child, q)
    if _is_symbolic(R):
        return ca.mtimes(R, ca.DM(model.axis))
    return R @ model.axis
