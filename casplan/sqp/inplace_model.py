"""The SQP's convex model with its data given in place, and an optional proximal term.

:class:`InPlaceModel` is :class:`casplan.sqp.convexify.ConvexModel` for a QP backend that keeps
its setup (:class:`casplan.sqp.incremental.InPlaceBackend`): the model's data arrays in the
setup's CSC order instead of new matrices, and, with ρ > 0, a damped step.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from casplan.qp import QP
from casplan.sqp.convexify import ConvexModel
from casplan.sqp.model import NLProblem, RowKind


class InPlaceModel(ConvexModel):
    """A :class:`ConvexModel` that gives its QP's data arrays without building matrices, and
    may add a proximal term.

    :meth:`data` returns (P data, q, A data, l, u) in the CSC order of :meth:`build`'s matrices
    (the same QP; a test checks both against :class:`ConvexModel`). P's pattern holds the
    diagonal of every x variable, so that a proximal weight ρ > 0 adds

        ½ ρ s ‖x − x₀‖²,   s = max(1, the largest μ·w of the constraint rows),

    to the QP's objective (P += ρ s I, q −= ρ s x₀ on the x block): a damped (Levenberg–
    Marquardt) step. The model merit that decides acceptance does not contain it. With ℓ1 slack
    costs of 100–1000 against a quadratic of order 1 the QP is nearly an LP, which ADMM solves
    slowly; ρ = 0.1 takes OSQP from about 130 to 40 iterations on the online benchmark.

    Args:
        problem: The problem.
        prox: The proximal weight ρ (0: none; :meth:`data` and :meth:`build` give the sco model).
    """

    def __init__(self, problem: NLProblem, prox: float = 0.0) -> None:
        self.prox = float(prox)
        super().__init__(problem)
        rows = problem.rows
        self._penalized = np.isin(rows.kinds, (RowKind.EQ, RowKind.INEQ))
        self._w = np.asarray(rows.weights, float)
        e = self._sq_entries
        self._sq_cols, self._sq_rows = problem.jac_cols[e], problem.jac_rows[e]
        self._sq_w2 = 2.0 * self._w[self._sq_rows]
        e = self._lin_entries
        self._lin_cols, self._lin_w = problem.jac_cols[e], self._w[problem.jac_rows[e]]
        na, nh = len(self.abs_rows), len(self.hinge_rows)
        k, n = self.n_lin, self.n
        self._l = np.concatenate([problem.linear_l, np.zeros(na), np.full(nh, -np.inf),
                                  np.zeros(n), np.zeros(self.n_z - n)])
        self._u = np.concatenate([problem.linear_u, np.zeros(na + nh + n),
                                  np.full(self.n_z - n, np.inf)])
        self._abs_at, self._hinge_at = slice(k, k + na), slice(k + na, k + na + nh)
        self._box_at = slice(k + na + nh, k + na + nh + n)
        self._n_j = len(self.jac_in_A)
        k0, k1 = self._n_lin_nz, self._n_lin_nz + self._n_j
        coo = self._A_coo
        coo[:k0], coo[k0:k1], coo[k1:] = self._A_const[:k0], 0.0, self._A_const[k0:]
        self._A_base = coo[self._A_perm]  # the constant entries, in CSC order
        where = np.empty(len(self._A_perm), np.int64)
        where[self._A_perm] = np.arange(len(self._A_perm))
        self._A_jac_at = where[k0:k1]  # CSC positions of the Jacobian entries
    def _build_P(self) -> None:
        """:meth:`ConvexModel._build_P` with every x variable's diagonal in the pattern."""
        super()._build_P()
        n = self.n
        ca, cb = self.problem.jac_cols[self._pair_a], self.problem.jac_cols[self._pair_b]
        keys = np.minimum(ca, cb) * self.n_z + np.maximum(ca, cb)
        diag_keys = np.arange(n) * self.n_z + np.arange(n)
        uniq, inverse = np.unique(np.concatenate([keys, diag_keys]), return_inverse=True)
        self.P = sp.csc_matrix((np.zeros(len(uniq)), (uniq // self.n_z, uniq % self.n_z)),
                               shape=(self.n_z, self.n_z))
        self.P.sort_indices()
        order = np.lexsort((uniq // self.n_z, uniq % self.n_z))  # CSC order: by column, row
        position = np.empty(len(uniq), np.int64)
        position[order] = np.arange(len(uniq))
        self._P_slot = position[inverse[: len(keys)]]
        self._P_diag = position[inverse[len(keys):]]

    def weights(self, mu: np.ndarray) -> np.ndarray:
        """ŵ of every row: w, times μ of its group for constraint rows."""
        p = self.problem
        return np.where(self._penalized, self._w * mu[p.rows.groups], self._w)

    def data(self, x0: np.ndarray, values: np.ndarray, jac: np.ndarray, mu: np.ndarray,
             box: float, c: np.ndarray | None = None
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(P data, q, A data, l, u) of the model at x0 (arguments as in :meth:`build`; ``c``:
        the linearization constants, :meth:`constants`, when the caller has them)."""
        p, n = self.problem, self.n
        c = self.constants(x0, values, jac) if c is None else c
        A_data = self._A_base.copy()
        A_data[self._A_jac_at] = jac[self.jac_in_A]
        pvals = self._pair_w * jac[self._pair_a] * jac[self._pair_b]
        P_data = np.bincount(self._P_slot, weights=pvals, minlength=self.P.nnz).astype(float)
        q = np.zeros(self.n_z)
        w_eff = self.weights(mu)
        if self.prox > 0.0:
            rho = self.prox * max(1.0, float(w_eff[self._penalized].max(initial=0.0)))
            P_data[self._P_diag] += rho
            q[:n] -= rho * x0
        e = self._sq_entries
        q[:n] += np.bincount(self._sq_cols, weights=self._sq_w2 * c[self._sq_rows] * jac[e],
                             minlength=n)
        if self._lin_entries.size:
            q[:n] += np.bincount(self._lin_cols, weights=self._lin_w * jac[self._lin_entries],
                                 minlength=n)
        na = len(self.abs_rows)
        q[n : n + na] = q[n + na : n + 2 * na] = w_eff[self.abs_rows]
        q[n + 2 * na :] = w_eff[self.hinge_rows]
        l, u = self._l.copy(), self._u.copy()
        l[self._abs_at] = u[self._abs_at] = -c[self.abs_rows]
        u[self._hinge_at] = -c[self.hinge_rows]
        l[self._box_at] = np.minimum(np.maximum(x0 - box, p.lower), p.upper)
        u[self._box_at] = np.maximum(np.minimum(x0 + box, p.upper), p.lower)
        return P_data, q, A_data, l, u

    def build(self, x0: np.ndarray, values: np.ndarray, jac: np.ndarray, mu: np.ndarray,
              box: float, reduced: bool = False) -> QP:
        """The model QP at x0 (see :meth:`ConvexModel.build`), proximal term included."""
        c = self.constants(x0, values, jac)
        P_data, q, A_data, l, u = self.data(x0, values, jac, mu, box, c)
        P = sp.csc_matrix((P_data, self.P.indices, self.P.indptr), self.P.shape)
        A = sp.csc_matrix((A_data, self.A.indices, self.A.indptr), self.A.shape)
        qp = QP(P, q, A, l, u)
        return self.without_idle_hinges(qp, c, jac) if reduced else qp
