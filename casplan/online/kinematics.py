"""Link poses of a whole trajectory in one buffered CasADi call, and Jacobians where needed.

The collision rows need every collision link's world pose at every waypoint (and the exact
cheap bounds built from them, see :mod:`casplan.online.collision`), but Jacobians only of the
links in contact. So the poses of all links at all T waypoints, plus any *extra* outputs built
from them (bounds), are one buffered SX Function — about 20 µs for the gantry's 8 links × 12
waypoints, against 1.3 ms for poses and Jacobians of all of them through
:class:`casplan.collision.kinematics.LinkJacobians`. Links that only translate (their rotation
does not depend on q, e.g. a zone carried by a gantry) get their translation Jacobian ∂t/∂q at
all waypoints in the same call; any other link's point Jacobian is computed on demand, per
waypoint and link, and kept until the next trajectory.

For a point p fixed in link L, J(p) = Σ_c ∂T[:3, c]/∂q · [p; 1]_c (3 × n_dof).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import casadi as ca
import numpy as np

from casplan.online.buffered import Buffered, sx_function

Extra = Callable[[list[list[ca.SX]]], ca.SX]
"""``extra(poses) -> SX column``: an output computed from ``poses[t][k]``, the 4 × 4 SX pose of
link k at waypoint t."""


class TrajectoryPoses:
    """Poses and Jacobians of a fixed list of links over trajectories of ``n_steps`` waypoints.

    Args:
        kinematics: The problem's :class:`casplan.kinematics.Kinematics`.
        links: The links (collision links that move with the group).
        n_steps: Waypoints per trajectory.
        p: Values of the kinematic parameters (joints outside the group).
        extras: More outputs computed from the poses in the same call (:data:`Extra`).

    Attributes:
        translating: Links whose rotation does not depend on q.
        extra: The extra outputs at the last update (flat arrays, overwritten by each update).
    """

    def __init__(self, kinematics, links: Sequence[str], n_steps: int, p: np.ndarray,
                 extras: Sequence[Extra] = ()) -> None:
        self.links, self.n_steps, self.n_dof = list(links), n_steps, kinematics.n_dof
        self.index = {link: i for i, link in enumerate(self.links)}
        self._kinematics, self.p = kinematics, np.asarray(p, float)
        q, psym = kinematics.q, kinematics.p
        self.translating = [link for link in self.links if ca.jacobian(
            ca.vec(kinematics.link_pose(link)[:3, :3]), q).nnz() == 0]
        self._row = {link: k for k, link in enumerate(self.translating)}
        Q = ca.SX.sym("Q", self.n_dof, n_steps)
        pose_fn = ca.Function("poses", [q, psym], [kinematics.link_pose(k) for k in self.links])
        poses = [pose_fn(Q[:, t], psym) for t in range(n_steps)]
        poses = [list(P) if isinstance(P, (list, tuple)) else [P] for P in poses]
        tops = [ca.vec(T[:3, :]) for row in poses for T in row]
        moves = [ca.jacobian(poses[t][self.index[k]][:3, 3], Q[:, t])
                 for t in range(n_steps) for k in self.translating]
        outputs = [ca.vertcat(*tops), ca.vertcat(*moves) if moves else ca.SX(0, 1)]
        outputs += [extra(poses) for extra in extras]
        self._fn = Buffered(sx_function("trajectory", [Q, psym], outputs))
        self._fn.inputs[1][:] = self.p
        self._x = np.zeros(n_steps * self.n_dof)
        self._point_fns: dict[str, Buffered] = {}
        self._cache: dict[tuple[int, str], np.ndarray] = {}
        self._T = np.zeros((n_steps, len(self.links), 4, 4))
        self._T[:, :, 3, 3] = 1.0
        self._shift = np.zeros((n_steps, len(self.translating), 3, self.n_dof))
        self._fresh = False
        self.extra: list[np.ndarray] = []

    def update(self, x: np.ndarray) -> None:
        """Evaluate at the trajectory x (row-major (T, n_dof), flat): :attr:`extra` now, the
        poses and translation Jacobians when first read."""
        self._x[:] = x
        self._cache.clear()
        out = self._fn(self._x)
        self._fresh = False
        self.extra = out[2:]

    def _unpack(self) -> None:
        if self._fresh:
            return
        out = self._fn.outputs
        L, K = len(self.links), len(self.translating)
        self._T[:, :, :3, :] = out[0].reshape(self.n_steps, L, 4, 3).transpose(0, 1, 3, 2)
        if K:
            # (T·K·3, n_dof) column-major: row t·3K + 3k + r of column d at d·T·3K + …
            self._shift[:] = out[1].reshape(self.n_dof, self.n_steps, K, 3).transpose(1, 2, 3,
                                                                                      0)
        self._fresh = True

    @property
    def T(self) -> np.ndarray:
        """(n_steps, n_links, 4, 4) poses at the last :meth:`update`."""
        self._unpack()
        return self._T

    @property
    def shift(self) -> np.ndarray:
        """(n_steps, n_translating, 3, n_dof) translation Jacobians at the last update."""
        self._unpack()
        return self._shift

    def translation_row(self, link: str) -> int | None:
        """The row of ``link`` in :attr:`shift`, or None when its rotation varies."""
        return self._row.get(link)

    def point_jacobian(self, t: int, link: str, local: np.ndarray) -> np.ndarray:
        """(3, n_dof) Jacobian of the point ``local`` (link frame) of ``link`` at waypoint t of
        the last :meth:`update` (zeros for a link that does not move)."""
        row = self._row.get(link)
        if row is not None:
            return self.shift[t, row]
        if link not in self.index:
            return np.zeros((3, self.n_dof))
        dT = self._cache.get((t, link))
        if dT is None:
            fn = self._point_fns.get(link)
            if fn is None:
                k = self._kinematics
                jac = ca.jacobian(ca.vec(k.link_pose(link)[:3, :]), k.q)
                fn = Buffered(sx_function(f"dT_{len(self._point_fns)}", [k.q, k.p], [jac]))
                fn.inputs[1][:] = self.p
                self._point_fns[link] = fn
            n = self.n_dof
            # (12, n_dof) column-major: element (r, d) at d·12 + r, r = 3·col + row
            dT = fn(self._x[t * n:(t + 1) * n])[0].reshape(n, 4, 3).copy()
            self._cache[(t, link)] = dT
        hom = np.append(np.asarray(local, float), 1.0)
        return np.einsum("dcr,c->rd", dT, hom)
