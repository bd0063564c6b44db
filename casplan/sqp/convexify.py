"""The convex model of one SQP iteration, as a QP with a structure fixed for the problem's life.

At the point x₀ every residual row is linearized, a(x) = r₀ + J(x − x₀), and enters the QP by
its kind, through one slack routine (the original's single place for ℓ1 and hinge slacks):

- squared: w·a² goes exactly into P = 2 Jᵀ W J and q;
- abs / eq: a + n − p = 0 with n, p ≥ 0, objective ŵ (n + p);
- hinge / ineq: a − h ≤ 0 with h ≥ 0, objective ŵ h;
- linear (a scalar cost): objective w·a, i.e. w·J into q;

with ŵ = w for costs and μ_g·w for constraint rows. The variables are z = [x, n, p, h]. The rows
of A are [hard linear; abs; hinge; identity (trust box on x, h, n, p ≥ 0)]. The sparsity of P and
A never changes, so a backend can update values and warm-start.

For a backend that sets every QP up anew (Clarabel, :attr:`casplan.qp.QPBackend.fresh_setup`)
the QP is built *reduced*: without the hinge rows that no point of the trust box can activate
— an unused collision slot, a contact farther than its margin by more than the box can move it
— nor their slacks. Their slacks are 0 at every feasible point, so the minimizer in x is the
same; the QP shrinks with the box (a MotionBenchMaker Panda QP: 755 rows → a median 189, a
Fetch QP 776 → 322) and Clarabel's time with it (−70 % on the Panda, −60 % on the Fetch).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from casplan.qp import QP
from casplan.sqp.model import NLProblem, RowKind


def _csc_with_permutation(rows: np.ndarray, cols: np.ndarray, shape: tuple[int, int]
                          ) -> tuple[sp.csc_matrix, np.ndarray]:
    """A CSC pattern of unique (row, col) entries and the COO→CSC order of its data."""
    order = np.arange(1, len(rows) + 1, dtype=float)
    mat = sp.coo_matrix((order, (rows, cols)), shape=shape).tocsc()
    mat.sort_indices()
    perm = mat.data.astype(np.int64) - 1
    return sp.csc_matrix((np.zeros(len(perm)), mat.indices, mat.indptr), shape=shape), perm


def _submatrix(mat: sp.csc_matrix, rows: np.ndarray, cols: np.ndarray) -> sp.csc_matrix:
    """``mat[rows][:, cols]`` of a CSC matrix for increasing ``rows`` and ``cols``, by masks
    over its stored entries — a fraction of SciPy's fancy indexing."""
    entry_col = np.repeat(np.arange(mat.shape[1]), np.diff(mat.indptr))
    row_kept = np.zeros(mat.shape[0], bool)
    row_kept[rows] = True
    col_kept = np.zeros(mat.shape[1], bool)
    col_kept[cols] = True
    kept = row_kept[mat.indices] & col_kept[entry_col]
    new_row = np.cumsum(row_kept) - 1
    counts = np.bincount(entry_col[kept], minlength=mat.shape[1])[cols]
    indptr = np.concatenate([[0], np.cumsum(counts)])
    return sp.csc_matrix((mat.data[kept], new_row[mat.indices[kept]], indptr),
                         shape=(len(rows), len(cols)))


class ConvexModel:
    """QP assembly for one problem: index arrays computed once, values filled per iteration."""

    def __init__(self, problem: NLProblem) -> None:
        self.problem = problem
        rows = problem.rows
        kinds = rows.kinds
        self.n = n = problem.n_vars
        self.abs_rows = np.flatnonzero(np.isin(kinds, (RowKind.ABS, RowKind.EQ)))
        self.hinge_rows = np.flatnonzero(np.isin(kinds, (RowKind.HINGE, RowKind.INEQ)))
        self.sq_rows = np.flatnonzero(kinds == RowKind.SQUARED)
        self._lin_entries = np.flatnonzero(kinds[problem.jac_rows] == RowKind.LINEAR)
        na, nh = len(self.abs_rows), len(self.hinge_rows)
        self.n_z = n + 2 * na + nh
        self.n_lin = problem.linear_A.shape[0]
        self._build_A(na, nh)
        self._build_P()
        hinge_pos = np.full(rows.n_rows, -1)
        hinge_pos[self.hinge_rows] = np.arange(nh)
        self._hinge_entries = np.flatnonzero(hinge_pos[problem.jac_rows] >= 0)
        self._hinge_of_entry = hinge_pos[problem.jac_rows[self._hinge_entries]]
        self._hinge_cols = problem.jac_cols[self._hinge_entries]

    def _build_A(self, na: int, nh: int) -> None:
        p, n, k = self.problem, self.n, self.n_lin
        lin = p.linear_A.tocoo()
        pos = np.full(p.rows.n_rows, -1)
        pos[self.abs_rows] = k + np.arange(na)
        pos[self.hinge_rows] = k + na + np.arange(nh)
        self.jac_in_A = np.flatnonzero(pos[p.jac_rows] >= 0)
        ia, ih, iz = np.arange(na), np.arange(nh), np.arange(self.n_z)
        r = [lin.row, pos[p.jac_rows[self.jac_in_A]], k + ia, k + ia, k + na + ih, k + na + nh + iz]
        c = [lin.col, p.jac_cols[self.jac_in_A], n + ia, n + na + ia, n + 2 * na + ih, iz]
        self._A_const = np.concatenate(
            [lin.data, np.ones(na), -np.ones(na), -np.ones(nh), np.ones(self.n_z)]
        )
        self.n_A_rows = k + na + nh + self.n_z
        self.A, self._A_perm = _csc_with_permutation(
            np.concatenate(r), np.concatenate(c), (self.n_A_rows, self.n_z)
        )
        self._A_coo = np.empty(len(self._A_perm))
        self._n_lin_nz = lin.nnz

    def _build_P(self) -> None:
        """Pairs of Jacobian entries in the same squared row → entries of the upper triangle."""
        p = self.problem
        is_sq = np.zeros(p.rows.n_rows, dtype=bool)
        is_sq[self.sq_rows] = True
        entries = np.flatnonzero(is_sq[p.jac_rows])
        first, second = [], []
        by_row: dict[int, list[int]] = {}
        for e in entries:
            by_row.setdefault(int(p.jac_rows[e]), []).append(int(e))
        for group in by_row.values():
            for i, e1 in enumerate(group):
                for e2 in group[i:]:
                    first.append(e1)
                    second.append(e2)
        self._pair_a = np.array(first, dtype=np.int64)
        self._pair_b = np.array(second, dtype=np.int64)
        ca, cb = p.jac_cols[self._pair_a], p.jac_cols[self._pair_b]
        lo, hi = np.minimum(ca, cb), np.maximum(ca, cb)
        key = lo * self.n_z + hi
        uniq, self._pair_slot = np.unique(key, return_inverse=True)
        self.P, perm = _csc_with_permutation(uniq // self.n_z, uniq % self.n_z, (self.n_z,) * 2)
        self._P_slot = np.argsort(perm)[self._pair_slot] if len(perm) else self._pair_slot
        self._pair_w = 2.0 * p.rows.weights[p.jac_rows[self._pair_a]]
        self._sq_entries = entries

    def build(self, x0: np.ndarray, values: np.ndarray, jac: np.ndarray, mu: np.ndarray,
              box: float, reduced: bool = False) -> QP:
        """The QP of the model at x0 with trust box half-width ``box``.

        Args:
            x0: (n,) current point.
            values: (m,) residuals at x0.
            jac: Jacobian values at x0, aligned with the problem's pattern.
            mu: (n_groups,) penalty of each group (ignored for cost groups).
            box: Trust box half-width Δ [rad or m].
            reduced: Leave out the hinge rows that cannot become active inside the box
                (:meth:`without_idle_hinges`): a smaller QP with the same minimizer in x, but
                a sparsity pattern that changes from QP to QP — for a backend that sets up
                every solve anyway (Clarabel), not one that keeps its factorization (OSQP).
        """
        c = self.constants(x0, values, jac)
        self._A_coo[: self._n_lin_nz] = self._A_const[: self._n_lin_nz]
        n_j = len(self.jac_in_A)
        self._A_coo[self._n_lin_nz : self._n_lin_nz + n_j] = jac[self.jac_in_A]
        self._A_coo[self._n_lin_nz + n_j :] = self._A_const[self._n_lin_nz :]
        A = sp.csc_matrix((self._A_coo[self._A_perm], self.A.indices, self.A.indptr), self.A.shape)
        pvals = self._pair_w * jac[self._pair_a] * jac[self._pair_b]
        P_data = np.bincount(self._P_slot, weights=pvals, minlength=self.P.nnz)
        P = sp.csc_matrix((P_data, self.P.indices, self.P.indptr), self.P.shape)
        qp = QP(P, self._linear_cost(c, jac, mu), A, *self._bounds(x0, c, box))
        return self.without_idle_hinges(qp, c, jac) if reduced else qp

    def constants(self, x0: np.ndarray, values: np.ndarray, jac: np.ndarray) -> np.ndarray:
        """(m,) c of each row's linearization at x0, a(x) = J x + c = r₀ + J (x − x₀)."""
        p = self.problem
        return values - np.bincount(p.jac_rows, weights=jac * x0[p.jac_cols],
                                    minlength=p.rows.n_rows)

    def idle_hinges(self, c: np.ndarray, jac: np.ndarray, lo: np.ndarray, hi: np.ndarray
                    ) -> np.ndarray:
        """(n_hinge,) which hinge rows stay inactive over the box lo ≤ x ≤ hi: a(x) = J x + c
        ≤ 0 there, i.e. :math:`c_g + \\sum_j \\max(J_{gj} lo_j, J_{gj} hi_j) ≤ 0` (an unused
        collision slot, J = 0 and c < 0, always). Their slack h_g = max(0, a_g(x)) is 0 at
        every point of the QP's feasible set."""
        J, cols = jac[self._hinge_entries], self._hinge_cols
        top = np.maximum(J * lo[cols], J * hi[cols])
        most = c[self.hinge_rows] + np.bincount(self._hinge_of_entry, weights=top,
                                                minlength=len(self.hinge_rows))
        return most <= 0.0

    def without_idle_hinges(self, qp: QP, c: np.ndarray, jac: np.ndarray) -> QP:
        """``qp`` (the model with linearization constants ``c`` (:meth:`constants`) and
        Jacobian values ``jac``) without its idle hinge rows (:meth:`idle_hinges`), their slack
        variables and the slacks' bound rows: the same minimizer in x (each dropped slack is 0
        at every feasible point, its cost term with it), with x still the first n variables."""
        n, na, k = self.n, len(self.abs_rows), self.n_lin
        nh = len(self.hinge_rows)
        box_rows = k + na + nh + np.arange(n)
        idle = self.idle_hinges(c, jac, qp.l[box_rows], qp.u[box_rows])
        if not idle.any():
            return qp
        kept = np.flatnonzero(~idle)
        cols = np.concatenate([np.arange(n + 2 * na), n + 2 * na + kept])
        rows = np.concatenate([np.arange(k + na), k + na + kept, k + na + nh + cols])
        return QP(_submatrix(qp.P, cols, cols), qp.q[cols], _submatrix(qp.A, rows, cols),
                  qp.l[rows], qp.u[rows])

    def _linear_cost(self, c: np.ndarray, jac: np.ndarray, mu: np.ndarray) -> np.ndarray:
        p, rows = self.problem, self.problem.rows
        w_eff = rows.weights * np.where(
            np.isin(rows.kinds, (RowKind.EQ, RowKind.INEQ)), mu[rows.groups], 1.0
        )
        q = np.zeros(self.n_z)
        e = self._sq_entries
        r = p.jac_rows[e]
        q[: self.n] = np.bincount(
            p.jac_cols[e], weights=2 * rows.weights[r] * c[r] * jac[e], minlength=self.n
        )
        e = self._lin_entries
        q[: self.n] += np.bincount(
            p.jac_cols[e], weights=rows.weights[p.jac_rows[e]] * jac[e], minlength=self.n
        )
        na = len(self.abs_rows)
        q[self.n : self.n + na] = w_eff[self.abs_rows]
        q[self.n + na : self.n + 2 * na] = w_eff[self.abs_rows]
        q[self.n + 2 * na :] = w_eff[self.hinge_rows]
        return q

    def _bounds(self, x0: np.ndarray, c: np.ndarray, box: float
                ) -> tuple[np.ndarray, np.ndarray]:
        p = self.problem
        lo = np.minimum(np.maximum(x0 - box, p.lower), p.upper)
        hi = np.maximum(np.minimum(x0 + box, p.upper), p.lower)
        slack = self.n_z - self.n
        l = np.concatenate(
            [
                p.linear_l,
                -c[self.abs_rows],
                np.full(len(self.hinge_rows), -np.inf),
                lo,
                np.zeros(slack),
            ]
        )
        u = np.concatenate(
            [p.linear_u, -c[self.abs_rows], -c[self.hinge_rows], hi, np.full(slack, np.inf)]
        )
        return l, u
