"""Balance terms for legged robots: ``zmp`` (static stability) and ``foot_height`` (clearance).

``zmp`` keeps the ground projection of the whole-body centre of mass c (:mod:`casplan.mass`)
inside the support polygon, the convex hull of the planted feet's sole rectangles. Each edge i of
the polygon is a half-plane with outward unit normal aᵢ and offset cᵢ, and the rows are

.. math::

    a_i \\cdot (c_x, c_y) + c_i + \\mathrm{margin} \\le 0,

zero on the edge (margin 0), negative inside; ``margin`` [m] moves every edge inward. The feet's
rectangles are placed by their full world poses (rotated by their yaw, unlike the original, which
only translated them). The polygon is computed from the robot's state when the term is built.

**A polygon per solve** (``parameter``): the half-planes themselves are a term parameter, a
fixed number of edges ``max_edges`` with (aᵢ, cᵢ) per edge and unused edges padded with the
inactive row (0, 0, −1) (value −1 + margin, never active; ``max_edges`` 8 covers the hull of two
rectangles). The alternative — the feet's poses as parameters and the edges computed
symbolically from them — fits one foot (4 edges, each a smooth function of x, y, yaw) but not
two: which corners make up the hull of two rectangles changes with their placement (side by
side: 4 edges through 4 corners; staggered: 6), a combinatorial choice a smooth expression cannot
make. So the caller computes the hull numerically (:func:`polygon_parameter`, Qhull) and passes
its rows; the rows stay linear in the COM and smooth in x, and a constraint on a term parameter
stays a smooth (penalized) row of the problem, never a hard linear one.

``sole_pose`` holds a sole flat on the ground at a per-solve (x, y, yaw): the planted feet and
the swing foot's landing of a walk (:mod:`casplan.humanoid`), built once and re-solved.

``foot_height`` keeps the four corners of a sole rectangle at or above a clearance:
``clearance − z_k ≤ 0`` for each corner k (constraining the corners, not the sole centre, keeps
a tilted foot out of the ground).
"""

from __future__ import annotations

from collections.abc import Sequence
from types import SimpleNamespace

import casadi as ca
import numpy as np

from casplan.errors import RobotModelError, SpecError
from casplan.robot import Robot
from casplan.sym import matrix_to_quat
from casplan.terms.base import BuildContext, Residual, TermOutput, resolve_timesteps
from casplan.terms.registry import register

TALOS_SOLE = (-0.108, 0.097, -0.062, 0.062)
"""Talos's sole rectangle (x_min, x_max, y_min, y_max) [m] in ``left_sole_link`` /
``right_sole_link``: the bounding box, rounded to the millimetre, of the vertices of the ankle's
collision mesh (``talos_data/meshes/v2/ankle_X_collision.stl`` on ``leg_*_6_link``, the sole
frame 0.107 m below it) that lie within 2 mm of the sole plane. The contact face's convex hull
covers 97.5 % of this rectangle (its corners are bevelled); a ``margin`` covers the rest."""

SOLE_RECTANGLES: dict[str, dict[str, tuple[float, float, float, float]]] = {
    "talos": {"left_sole_link": TALOS_SOLE, "right_sole_link": TALOS_SOLE},
}
"""Robot name → sole link → rectangle (x_min, x_max, y_min, y_max) [m] in the sole frame, whose
z = 0 plane is the ground contact. A spec's ``sole`` field overrides it (or gives one for other
robots)."""


def sole_rectangle(
    robot_name: str, link: str, given: Sequence[float] | None, path: str
) -> np.ndarray:
    """The (4,) rectangle (x_min, x_max, y_min, y_max) [m] of a sole link: given or tabled.

    Raises:
        SpecError: No rectangle known for the link, or an empty rectangle.
    """
    if given is None:
        table = SOLE_RECTANGLES.get(robot_name, {})
        if link not in table:
            known = ", ".join(f"{r}: {', '.join(t)}" for r, t in SOLE_RECTANGLES.items())
            raise SpecError(
                f"{path}.sole",
                f"no sole rectangle for link '{link}' of robot '{robot_name}'; give "
                f"sole: [x_min, x_max, y_min, y_max] in the link frame [m] (known: {known})",
            )
        given = table[link]
    rect = np.asarray(given, dtype=float)
    if not (rect[0] < rect[1] and rect[2] < rect[3]):
        raise SpecError(
            f"{path}.sole", f"expected x_min < x_max and y_min < y_max, got {rect.tolist()}"
        )
    return rect


def sole_corners(rect: np.ndarray) -> np.ndarray:
    """(4, 4) homogeneous corners (columns) of a rectangle in the sole plane z = 0."""
    x0, x1, y0, y1 = rect
    return np.array([[x0, x1, x1, x0], [y0, y0, y1, y1], [0.0] * 4, [1.0] * 4])


def support_polygon(points: np.ndarray, path: str) -> tuple[np.ndarray, np.ndarray]:
    """Half-planes (A, c) of the convex hull of 2-D points: A·p + c ≤ 0 inside, A's rows unit
    outward normals (scipy's Qhull).

    Raises:
        SpecError: Fewer than 3 distinct points, or all on one line.
    """
    distinct = np.unique(np.round(np.asarray(points, float), 9), axis=0)
    n = distinct.shape[0]
    if n < 3:
        raise SpecError(path, f"support polygon has {n} distinct point{'s' if n != 1 else ''}; "
                              "needs at least 3 (a sole rectangle of zero size?)")
    from scipy.spatial import ConvexHull, QhullError  # scipy.spatial costs ~0.3 s to import

    try:
        hull = ConvexHull(distinct)
    except QhullError as err:
        raise SpecError(path, "support polygon points are collinear (no area)") from err
    return hull.equations[:, :2].copy(), hull.equations[:, 2].copy()


def zmp_rows(com_xy: ca.SX, A: np.ndarray | ca.SX, c: np.ndarray | ca.SX, margin: float) -> ca.SX:
    """A·com_xy + c + margin: one row per polygon edge (A, c numeric or symbolic)."""
    A_, c_ = (ca.DM(A), ca.DM(c)) if isinstance(A, np.ndarray) else (A, c)
    return ca.mtimes(A_, com_xy) + c_ + margin


INACTIVE_EDGE = (0.0, 0.0, -1.0)
"""(a_x, a_y, c) of a padding row of a polygon parameter: a·p + c = −1 everywhere."""


def polygon_parameter(A: np.ndarray, c: np.ndarray, max_edges: int, path: str) -> np.ndarray:
    """The values of a ``zmp`` polygon parameter: (a_x, a_y, c) per edge, padded to
    ``max_edges`` rows with :data:`INACTIVE_EDGE`, flattened row by row (3 · max_edges,).

    Raises:
        SpecError: More edges than ``max_edges``.
    """
    n = A.shape[0]
    if n > max_edges:
        raise SpecError(path, f"support polygon has {n} edges; max_edges is {max_edges}")
    rows = np.tile(INACTIVE_EDGE, (max_edges, 1))
    rows[:n, :2], rows[:n, 2] = A, c
    return rows.ravel()


def polygon_from_parameter(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(A, c) of the active edges of a polygon parameter (the inverse of
    :func:`polygon_parameter`)."""
    rows = np.asarray(values, float).reshape(-1, 3)
    active = np.any(rows[:, :2] != 0.0, axis=1)
    return rows[active, :2].copy(), rows[active, 2].copy()


def ground_corners(rect: np.ndarray, x: float, y: float, yaw: float) -> np.ndarray:
    """(4, 2) ground-plane corners of a sole rectangle placed at (x [m], y [m], yaw [rad])."""
    R = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
    return (R @ sole_corners(rect)[:2]).T + np.array([x, y])


def _robot(ctx: BuildContext) -> Robot:
    if not isinstance(ctx.robot, Robot):
        raise SpecError(ctx.path, "balance terms need the robot in the build context")
    return ctx.robot


def _check_link(ctx: BuildContext, link: str, path: str) -> None:
    try:
        ctx.kinematics.link_transform(link)
    except RobotModelError as err:
        raise SpecError(path, f"no sole frame: {err}") from err


def planted_polygon(
    ctx: BuildContext, links: list[str], sole: list[float] | None
) -> tuple[np.ndarray, np.ndarray]:
    """(A, c) of the support polygon of ``links`` at the robot's current state.

    Each sole rectangle's corners are placed by the link's world pose and projected on the
    ground plane; the polygon is their convex hull.
    """
    robot = _robot(ctx)
    q_now = robot.joint_values(ctx.dofs)
    points = []
    for i, link in enumerate(links):
        _check_link(ctx, link, f"{ctx.path}.params.planted_links[{i}]")
        rect = sole_rectangle(robot.name, link, sole, f"{ctx.path}.params")
        T = ctx.kinematics.link_transform_numeric(link, q_now)
        points.append((T @ sole_corners(rect))[:2].T)
    return support_polygon(np.vstack(points), f"{ctx.path}.params.planted_links")


def build_zmp(params: SimpleNamespace, ctx: BuildContext) -> list[TermOutput]:
    steps = resolve_timesteps(params.timestep, ctx, "all")
    A_now, c_now = planted_polygon(ctx, list(params.planted_links), params.sole)
    A: np.ndarray | ca.SX = A_now
    c: np.ndarray | ca.SX = c_now
    if params.parameter is not None:
        default = polygon_parameter(A_now, c_now, params.max_edges,
                                    f"{ctx.path}.params.max_edges")
        M = ca.reshape(ctx.parameter(params.parameter, default), 3, params.max_edges)
        A, c = M[:2, :].T, M[2, :].T
    try:
        com = ctx.kinematics.com_function()
    except RobotModelError as err:
        raise SpecError(ctx.path, str(err)) from err
    rows = [zmp_rows(com(ctx.q(t), ctx.p)[:2], A, c, params.margin) for t in steps]
    labels = tuple(f"t={t} edge{i}" for t in steps for i in range(A.shape[0]))
    return [Residual(ca.vertcat(*rows), np.full(len(labels), params.coeff), "ineq", labels)]


def build_foot_height(params: SimpleNamespace, ctx: BuildContext) -> list[TermOutput]:
    steps = resolve_timesteps(params.timestep, ctx, "all")
    _check_link(ctx, params.link, f"{ctx.path}.params.link")
    rect = sole_rectangle(_robot(ctx).name, params.link, params.sole, f"{ctx.path}.params")
    corners = ca.DM(sole_corners(rect)[:3])
    rows = []
    for t in steps:
        T = ctx.link_pose(params.link, t)
        z = ca.mtimes(T[2, :3], corners) + T[2, 3]
        rows.append(params.clearance - z.T)
    labels = tuple(f"t={t} corner{k}" for t in steps for k in range(4))
    return [Residual(ca.vertcat(*rows), np.full(len(labels), params.coeff), "ineq", labels)]


def ground_target(pose: ca.SX, height: float) -> tuple[ca.SX, ca.SX]:
    """(R, t) of the symbolic target [Rz(yaw) | (x, y, height)] of ``pose`` = (x, y, yaw)."""
    cos, sin = ca.cos(pose[2]), ca.sin(pose[2])
    R = ca.vertcat(ca.horzcat(cos, -sin, 0), ca.horzcat(sin, cos, 0), ca.horzcat(0, 0, 1))
    return R, ca.vertcat(pose[0], pose[1], height)


def ground_pose(T: np.ndarray) -> np.ndarray:
    """(x, y, yaw) of a world pose (4, 4): its position's x, y and the heading of its x axis."""
    return np.array([T[0, 3], T[1, 3], np.arctan2(T[1, 0], T[0, 0])])


def build_sole_pose(params: SimpleNamespace, ctx: BuildContext) -> list[TermOutput]:
    steps = resolve_timesteps(params.timestep, ctx, "last")
    _check_link(ctx, params.link, f"{ctx.path}.params.link")
    default = params.xy_yaw
    if default is None:
        q_now = _robot(ctx).joint_values(ctx.dofs)
        default = ground_pose(ctx.kinematics.link_transform_numeric(params.link, q_now))
    R, t_target = ground_target(ctx.parameter(params.parameter, default), params.height)
    weights = np.concatenate([params.rot_coeffs, params.pos_coeffs])
    keep = np.flatnonzero(weights > 0)
    if keep.size == 0:
        return []
    rows, labels = [], []
    for t in steps:
        pose = ctx.link_pose(params.link, t)
        E_R, E_t = ca.mtimes(R.T, pose[:3, :3]), ca.mtimes(R.T, pose[:3, 3] - t_target)
        err = ca.vertcat(matrix_to_quat(E_R)[1:4], E_t)
        rows += [err[int(i)] for i in keep]
        labels += [f"t={t} {('rx', 'ry', 'rz', 'x', 'y', 'z')[i]}" for i in keep]
    return [Residual(ca.vertcat(*rows), np.tile(weights[keep], len(steps)), "eq", tuple(labels))]


register("zmp", build_zmp)
register("foot_height", build_foot_height)
register("sole_pose", build_sole_pose)
