"""Compiled pieces of the fast collision rows: shape bounds, self-pair bounds, cylinder pairs.

Numpy on arrays of a dozen entries costs 1–7 µs per operation on this machine, so the
arithmetic done for every pair at every waypoint is compiled into CasADi SX Functions, evaluated
through buffers:

- :func:`bounds_extra`: outputs of the trajectory's pose Function
  (:class:`casplan.online.kinematics.TrajectoryPoses`) — a box around each shape's bounding
  spheres over each obstacle run, and the self pairs' distance lower bound, the larger of
  ``|c_a − c_b| − r_a − r_b`` and the gap of their world AABBs (``R c + t ± |R| h``);
- :class:`CylinderPair`: the closed form of :mod:`casplan.online.cylinders` for one cylinder on a
  translating link against a cylinder obstacle given as an input, at every obstacle run, with
  its distances at both ends and the rows' gradients [(1 − f) nᵀ J_t, f nᵀ J_t1].
"""

from __future__ import annotations

from collections.abc import Sequence

import casadi as ca
import numpy as np

from casplan.collision.pairs import link_boxes
from casplan.online.buffered import Buffered, sx_function
from casplan.online.cylinders import sx_swept_parallel_cylinders
from casplan.online.kinematics import Extra


def _world_box(T: ca.SX, c: np.ndarray, h: np.ndarray) -> tuple[ca.SX, ca.SX]:
    R, t = T[:3, :3], T[:3, 3]
    centre = ca.mtimes(R, ca.DM(c)) + t
    ext = ca.mtimes(ca.fabs(R), ca.DM(h))
    return centre - ext, centre + ext


def bounds_extra(shapes: Sequence, link_of: np.ndarray, static: Sequence,
                 static_T: Sequence[np.ndarray], pairs: Sequence[tuple[int, int]],
                 steps: Sequence[int], t0: Sequence[int], t1: Sequence[int]) -> Extra:
    """Output: lo and hi (R, E, 3) of a box around every moving shape over each obstacle run
    (t0, t1) — the box around its bounding spheres at both ends —, then the (len(steps), P)
    lower bounds of the self pairs at ``steps`` (pair (a, b): b ≥ E is static shape b − E):
    ``max(|c_a − c_b| − r_a − r_b, gap of the shapes' world AABBs)``, the AABBs from the
    link-frame boxes ``R c + t ± |R| h``."""
    c, h = link_boxes(list(shapes))
    cs, hs = link_boxes(list(static))
    radius = [float(s.radius) for s in shapes] + [float(s.radius) for s in static]
    fixed = []
    for k, shape in enumerate(static):
        T = ca.SX(ca.DM(static_T[k]))
        fixed.append((*_world_box(T, cs[k], hs[k]),
                      ca.mtimes(T[:3, :3], ca.DM(shape.center)) + T[:3, 3]))

    def extra(poses: list[list[ca.SX]]) -> ca.SX:
        centres: dict[tuple[int, int], ca.SX] = {}
        boxes: dict[tuple[int, int], tuple] = {}

        def centre(t: int, e: int) -> ca.SX:
            if (t, e) not in centres:
                T = poses[t][int(link_of[e])]
                centres[t, e] = ca.mtimes(T[:3, :3], ca.DM(shapes[e].center)) + T[:3, 3]
            return centres[t, e]

        def body(t: int, e: int) -> tuple:
            if e >= len(shapes):
                return fixed[e - len(shapes)]
            if (t, e) not in boxes:
                boxes[t, e] = (*_world_box(poses[t][int(link_of[e])], c[e], h[e]),
                               centre(t, e))
            return boxes[t, e]

        lo, hi = [], []
        for a, b in zip(t0, t1, strict=True):
            for e in range(len(shapes)):
                ca_, cb_ = centre(a, e), centre(b, e)
                lo.append(ca.fmin(ca_, cb_) - radius[e])
                hi.append(ca.fmax(ca_, cb_) + radius[e])
        bounds = []
        for t in steps:
            for a, b in pairs:
                (lo_a, hi_a, c_a), (lo_b, hi_b, c_b) = body(t, a), body(t, b)
                gap = ca.fmax(ca.fmax(lo_b - hi_a, lo_a - hi_b), 0)
                sphere = ca.norm_2(c_a - c_b) - radius[a] - radius[b]
                bounds.append(ca.fmax(sphere, ca.norm_2(gap)))
        return ca.vertcat(*lo, *hi, *bounds)

    return extra


class CylinderPair:
    """The closed-form rows of one cylinder shape on a translating link, at every obstacle run,
    against a cylinder obstacle passed as ``(c_B, u_B, r_B, h_B)`` (see the module docstring).

    Args:
        kinematics: The problem's kinematics; shape: the link's cylinder (a LinkShape).
        t0, t1: (R,) the runs' first and second waypoints (equal for discrete runs).
        n_steps: Waypoints of the trajectory; p: the kinematic parameters' values.
    """

    def __init__(self, kinematics, shape, t0: np.ndarray, t1: np.ndarray, n_steps: int,
                 p: np.ndarray, ends: bool = False) -> None:
        n_dof = kinematics.n_dof
        X, psym = ca.SX.sym("X", n_dof, n_steps), kinematics.p
        obstacle = ca.SX.sym("obstacle", 8)
        cB, uB, rB, hB = obstacle[0:3], obstacle[3:6], obstacle[6], obstacle[7]
        pose = ca.Function("pose", [kinematics.q, psym],
                           [ca.mtimes(kinematics.link_pose(shape.link), ca.DM(shape.T_link_shape))])
        steps = sorted(set(t0.tolist()) | set(t1.tolist()))
        Tw = {t: pose(X[:, t], psym) for t in steps}
        centre = {t: Tw[t][:3, 3] for t in steps}
        jac = {t: ca.jacobian(centre[t], X[:, t]) for t in steps}
        r, h = float(shape.shape.dims[0]), float(shape.shape.dims[1]) / 2
        uA = Tw[steps[0]][:3, 2]
        swept = bool(np.any(t0 != t1))
        cols: dict[str, list[ca.SX]] = {k: [] for k in ("d", "n", "pa", "grad", "along", "d0",
                                                         "d1")}
        sin = ca.SX(0)
        for a, b in zip(t0.tolist(), t1.tolist(), strict=True):
            d, f, nrm, pa, along, sin = sx_swept_parallel_cylinders(
                centre[a], centre[b], uA, r, h, cB, uB, rB, hB)
            grad = [(1 - f) * ca.mtimes(nrm.T, jac[a]), f * ca.mtimes(nrm.T, jac[b])] if swept \
                else [ca.mtimes(nrm.T, jac[a])]
            for key, value in (("d", d), ("n", nrm), ("pa", pa), ("along", along),
                               ("grad", ca.horzcat(*grad).T)):
                cols[key].append(value)
            if ends:  # the distances at both ends (a margin clipped next to a fixed waypoint)
                for key, c in (("d0", centre[a]), ("d1", centre[b])):
                    cols[key].append(sx_swept_parallel_cylinders(c, c, uA, r, h, cB, uB, rB,
                                                                 hB)[0])
        d, n = ca.vertcat(*cols["d"]), ca.vertcat(*cols["n"])
        pa = ca.vertcat(*cols["pa"])
        pb = pa + ca.vec(ca.repmat(d.T, 3, 1)) * n
        check = ca.vertcat(sin, ca.mmax(ca.fabs(ca.vertcat(*cols["along"]))))
        self.keys = ("d", "grad", "pa", "pb", "check") + (("d0", "d1") if ends else ())
        outs = [d, ca.vertcat(*cols["grad"]), pa, pb, check]
        outs += [ca.vertcat(*cols["d0"]), ca.vertcat(*cols["d1"])] if ends else []
        self._fn = Buffered(sx_function("cylinder_pair", [X, psym, obstacle], outs))
        self._fn.inputs[1][:] = np.asarray(p, float)
        R, w = len(t0), n_dof * (2 if swept else 1)
        self._shapes = {"grad": (R, w), "pa": (R, 3), "pb": (R, 3), "check": (2,)}
        self.runs, self.width = R, w

    def __call__(self, x: np.ndarray, obstacle: np.ndarray) -> dict[str, np.ndarray]:
        """The closed form at trajectory x against the obstacle (c_B, u_B, r_B, h_B) (8,):
        ``d`` (R,), ``grad`` (R, width), witness points ``pa``, ``pb`` (R, 3), ``check`` =
        (sin θ, largest |motion along the axis|), and with ``ends`` ``d0``, ``d1`` (R,)
        (views, overwritten by the next call)."""
        out = self._fn(x, None, obstacle)
        return {k: out[i].reshape(self._shapes.get(k, (self.runs,)))
                for i, k in enumerate(self.keys)}
