"""The collision rows' Jacobian entries, gathered over one evaluation and computed at once.

Every entry of a collision row is a sum of terms ``c · nᵀ J(p)``: a coefficient times the
normal's projection of the Jacobian of a point p fixed in a link. With the link's pose
derivative ``∂T[:3, :]/∂q`` (3, 4, n_dof) and ``p̂ = (p, 1)``,

.. math::

    nᵀ J(p)_d = \\sum_{i, j} n_i \\, \\frac{∂T_{ij}}{∂q_d} \\, \\hat p_j,

one ``einsum`` over all points of an evaluation; the terms then land in the Jacobian's flat
entry array by one ``bincount``. A swept row on sub-segment fractions (f0, f1) of (q_t,
q_{t+1}) with TrajOpt's α has four terms: ``(1−α)(1−f0) g0 + α(1−f1) g1`` on q_t and ``(1−α)
f0 g0 + α f1 g1`` on q_{t+1}, g_k the point terms at the piece's two poses (the sub-segment's
poses interpolate the waypoints' joint values linearly, so ∂q_f = (1−f) ∂q_t + f ∂q_{t+1}).
"""

from __future__ import annotations

import numpy as np


class RowGradients:
    """Point terms and where they go, for one evaluation.

    Args:
        n_dof: Columns per waypoint block.
    """

    def __init__(self, n_dof: int) -> None:
        self.n_dof = n_dof
        self._normals: list[np.ndarray] = []
        self._derivatives: list[np.ndarray] = []
        self._points: list[np.ndarray] = []
        self._starts: list[int] = []
        self._items: list[int] = []
        self._coefficients: list[float] = []

    def point(self, normal: np.ndarray, dT_link: np.ndarray, point_local: np.ndarray) -> int:
        """Register the term ``nᵀ J(p)`` of a link point (``dT_link`` (3, 4, n_dof) its link's
        pose derivative); returns its index for :meth:`add`."""
        self._normals.append(normal)
        self._derivatives.append(dT_link)
        self._points.append(point_local)
        return len(self._normals) - 1

    def add(self, start: int, item: int, coefficient: float) -> None:
        """Add ``coefficient`` times point term ``item`` to the entries ``start`` … ``start +
        n_dof`` of the flat Jacobian."""
        if coefficient != 0.0:
            self._starts.append(start)
            self._items.append(item)
            self._coefficients.append(coefficient)

    def swept(self, start: int, items: tuple[int | None, int | None], alpha: float,
              f0: float, f1: float, sign: float = 1.0) -> None:
        """The four terms of a swept row (module docstring) from the point terms at its two
        poses (None: a link that does not move, no term), times ``sign``."""
        i0, i1 = items
        a, b = sign * (1.0 - alpha), sign * alpha
        if i0 is not None:
            self.add(start, i0, a * (1.0 - f0))
            self.add(start + self.n_dof, i0, a * f0)
        if i1 is not None:
            self.add(start, i1, b * (1.0 - f1))
            self.add(start + self.n_dof, i1, b * f1)

    def apply(self, jac: np.ndarray) -> None:
        """Add every registered term to the flat Jacobian entries ``jac`` (in place)."""
        if not self._starts:
            return
        N = np.array(self._normals)
        dT = np.array(self._derivatives)
        P = np.ones((len(self._points), 4))
        P[:, :3] = self._points
        G = np.einsum("ki,kijd,kj->kd", N, dT, P, optimize=True)
        terms = G[self._items] * np.array(self._coefficients)[:, None]
        where = np.array(self._starts)[:, None] + np.arange(self.n_dof)
        jac += np.bincount(where.ravel(), weights=terms.ravel(), minlength=jac.size)
