"""How far each link leaves its chord on a swept piece, at the trajectory being evaluated.

The swept hull of a link between two poses holds the straight chords of its points; the motion
between waypoints follows arcs. Counting pieces on a per-solve reference
(:mod:`casplan.collision.segments`) cannot follow a trajectory that the optimizer stretches
later: a segment the solution turns through 0.5 rad with the arm extended bulges 3 cm off its
chords, more than the margin. So each swept row's margin is widened by the sagitta of its link
on its piece *at the point evaluated*,

    r = margin + s_L(x) − d,     s_L = max_p |T(q_m) p − (T(q_0) p + T(q_1) p) / 2|

(q_0, q_1 the piece's ends, q_m its middle, p over the corners of boxes around the link's
shapes; a self pair adds both links' sagittas). s is a smooth function of x almost everywhere
(the deepest corner changes at ties only), so the rows keep one definition for the whole solve,
and its gradient is exact: with ê the unit deviation at the deepest corner p,

    ∂s/∂q_t     = êᵀ [(1 − f_m) J(q_m) p − ((1 − f_0) J(q_0) p + (1 − f_1) J(q_1) p) / 2]
    ∂s/∂q_{t+1} = êᵀ [f_m J(q_m) p − (f_0 J(q_0) p + f_1 J(q_1) p) / 2]

(f the fractions of the piece's ends and middle). The midpoint's deviation is the sagitta of a
rotation about one axis and close to the largest deviation of the compound motions of an arm.
"""

from __future__ import annotations

import numpy as np

from casplan.collision.kinematics import point_jacobian


class PieceSagittas:
    """Each moving link's sagitta on every piece of the swept segments (see the module docstring).

    Args:
        jacobians: The block's LinkJacobians.
        X: (n_steps, n_dof) trajectory evaluated.
        segments: Its :class:`~casplan.collision.segments.SegmentPoses`.
        pairs: (t, t1) of every segment run.
        p: Kinematic parameters.
        corners: (n_links, m, 3) link-frame points whose deviation bounds the shapes'.
    """

    def __init__(self, jacobians, X: np.ndarray, segments, pairs: list[tuple[int, int]],
                 p: np.ndarray, corners: np.ndarray) -> None:
        items = [(i, j) for i, fs in enumerate(segments.fractions) for j in range(len(fs) - 1)]
        self.index = {item: k for k, item in enumerate(items)}
        self.f0 = np.array([segments.fractions[i][j] for i, j in items])
        self.f1 = np.array([segments.fractions[i][j + 1] for i, j in items])
        self.fm = (self.f0 + self.f1) / 2.0
        t0 = np.array([pairs[i][0] for i, _ in items], dtype=np.int64)
        t1 = np.array([pairs[i][1] for i, _ in items], dtype=np.int64)
        Q = (1.0 - self.fm)[:, None] * X[t0] + self.fm[:, None] * X[t1]
        self.Tm, self.dTm = jacobians.evaluate_many(Q, p)
        ends = [(segments.at(i, j), segments.at(i, j + 1)) for i, j in items]
        self.ends = ends
        T0 = np.array([a[0] for a, _ in ends])
        T1 = np.array([b[0] for _, b in ends])
        M = self.Tm - (T0 + T1) / 2.0
        self.E = np.einsum("klij,lmj->klmi", M[..., :3, :3], corners) + M[..., None, :3, 3]
        norms = np.sqrt((self.E * self.E).sum(axis=3))  # (pieces, links, corners)
        self.arg = norms.argmax(axis=2)
        self.values = np.take_along_axis(norms, self.arg[..., None], axis=2)[..., 0]
        self.corners = corners
        self._gradients: dict[tuple[int, int, int], np.ndarray] = {}

    def value(self, run: int, j: int, link: int | None) -> float:
        """Sagitta [m] of link index ``link`` on piece j of segment run ``run`` (0: no link)."""
        if link is None:
            return 0.0
        return float(self.values[self.index[(run, j)], link])

    def gradient(self, run: int, j: int, link: int | None, n_dof: int) -> np.ndarray:
        """(2 n_dof,) gradient of :meth:`value` on (q_t, q_{t+1})."""
        if link is None:
            return np.zeros(2 * n_dof)
        key = (run, j, link)
        found = self._gradients.get(key)
        if found is None:
            found = self._gradients[key] = self._gradient(run, j, link, n_dof)
        return found

    def _gradient(self, run: int, j: int, link: int, n_dof: int) -> np.ndarray:
        out = np.zeros(2 * n_dof)
        k = self.index[(run, j)]
        c = int(self.arg[k, link])
        e = self.E[k, link, c]
        size = float(np.linalg.norm(e))
        if size < 1e-12:
            return out
        u, point = e / size, self.corners[link, c]
        (_, dT0), (_, dT1) = self.ends[k]
        Jm = u @ point_jacobian(self.dTm[k, link], point)
        J0 = u @ point_jacobian(dT0[link], point)
        J1 = u @ point_jacobian(dT1[link], point)
        fm, f0, f1 = self.fm[k], self.f0[k], self.f1[k]
        out[:n_dof] = (1 - fm) * Jm - ((1 - f0) * J0 + (1 - f1) * J1) / 2.0
        out[n_dof:] = fm * Jm - (f0 * J0 + f1 * J1) / 2.0
        return out
