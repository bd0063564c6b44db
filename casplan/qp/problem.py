"""The one QP form every backend solves, and the solution every backend returns.

.. math::

    \\min_x \\tfrac12 x^\\top P x + q^\\top x \\quad \\text{s.t.} \\quad l \\le A x \\le u

``P`` holds the **upper triangle** only (CSC), ``A`` is CSC. Both may carry explicit zeros: they
are part of a fixed sparsity pattern that a backend can reuse across solves (OSQP updates values
only when the pattern is unchanged), so they are kept, never eliminated.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike

STATUSES = (
    "solved",
    "solved_inaccurate",
    "primal_infeasible",
    "dual_infeasible",
    "max_iter",
    "time_limit",
    "failed",
)
"""Every status a backend may report, in :attr:`QPSolution.status`."""

FOUND_STATUSES = frozenset({"solved", "solved_inaccurate"})
"""Statuses under which a finite ``x`` counts as a solution."""


def _as_csc(name: str, mat: object) -> sp.csc_matrix:
    """Return ``mat`` as a float64 ``csc_matrix`` with sorted indices, keeping explicit zeros.

    Raises:
        ValueError: If ``mat`` is not a scipy sparse matrix or array.
    """
    if not sp.issparse(mat):
        raise ValueError(f"QP.{name} must be a scipy.sparse CSC matrix, got {type(mat).__name__}.")
    out = mat if isinstance(mat, sp.csc_matrix) else sp.csc_matrix(mat)
    if out.dtype != np.float64:
        out = out.astype(np.float64)
    if not out.has_canonical_format:
        # Sorting and summing duplicates keeps explicit zeros; work on a copy (never mutate input).
        out = out.copy()
        out.sum_duplicates()
    return out


def _as_vector(name: str, vec: ArrayLike, size: int, *, allow_inf: str = "") -> np.ndarray:
    """Return ``vec`` as a float64 vector of length ``size``.

    Args:
        name: Field name, for messages.
        vec: The input (array-like).
        size: Expected length.
        allow_inf: ``"-"`` or ``"+"`` to allow -inf or +inf entries, ``""`` for none.

    Raises:
        ValueError: On a wrong shape, NaN, or a forbidden infinity.
    """
    arr = np.asarray(vec, dtype=np.float64).reshape(-1) if np.ndim(vec) <= 1 else None
    if arr is None or arr.shape != (size,):
        raise ValueError(f"QP.{name} must be a vector of length {size}, got shape {np.shape(vec)}.")
    if np.isnan(arr).any():
        index = int(np.flatnonzero(np.isnan(arr))[0])
        raise ValueError(f"QP.{name} contains NaN at index {index}.")
    bad = (np.isposinf(arr) & (allow_inf != "+")) | (np.isneginf(arr) & (allow_inf != "-"))
    if bad.any():
        sign = "+inf" if allow_inf == "-" else ("-inf" if allow_inf == "+" else "an infinity")
        raise ValueError(f"QP.{name} contains {sign} at index {int(np.flatnonzero(bad)[0])}.")
    return arr


@dataclass(frozen=True, eq=False)
class QP:
    """min ½ xᵀPx + qᵀx  s.t.  l ≤ Ax ≤ u  (one form for every backend).

    Attributes:
        P: (n, n) upper triangle of the Hessian, CSC; explicit zeros are part of the pattern.
        q: (n,) linear cost.
        A: (m, n) constraint matrix, CSC; explicit zeros are kept (never eliminated).
        l: (m,) lower bounds, -inf allowed.
        u: (m,) upper bounds, +inf allowed; ``l == u`` is an equality row.

    Inputs are normalized in ``__post_init__`` (float64, ``csc_matrix``, sorted indices; copies
    are made only when needed, explicit zeros always kept) and validated.

    Raises:
        ValueError: On inconsistent shapes, entries below the diagonal of P, NaN, or l > u.
    """

    P: sp.csc_matrix
    q: np.ndarray
    A: sp.csc_matrix
    l: np.ndarray
    u: np.ndarray

    def __post_init__(self) -> None:
        P = _as_csc("P", self.P)
        A = _as_csc("A", self.A)
        n = P.shape[0]
        if P.shape != (n, n):
            raise ValueError(f"QP.P must be square, got shape {P.shape}.")
        if A.shape[1] != n:
            raise ValueError(f"QP.A must have {n} columns (the size of P), got shape {A.shape}.")
        rows = P.indices
        cols = np.repeat(np.arange(n), np.diff(P.indptr))
        if (rows > cols).any():
            raise ValueError(
                "QP.P must hold the upper triangle only (found entries below the "
                "diagonal); pass scipy.sparse.triu(P, format='csc')."
            )
        m = A.shape[0]
        l_ = _as_vector("l", self.l, m, allow_inf="-")
        u_ = _as_vector("u", self.u, m, allow_inf="+")
        if (l_ > u_).any():
            i = int(np.flatnonzero(l_ > u_)[0])
            raise ValueError(f"QP.l must be <= QP.u, but row {i} has l={l_[i]} > u={u_[i]}.")
        for name, value in (
            ("P", P),
            ("A", A),
            ("l", l_),
            ("u", u_),
            ("q", _as_vector("q", self.q, n)),
        ):
            object.__setattr__(self, name, value)

    @property
    def n(self) -> int:
        """Number of variables."""
        return int(self.P.shape[0])

    @property
    def m(self) -> int:
        """Number of constraint rows."""
        return int(self.A.shape[0])

    def objective(self, x: np.ndarray) -> float:
        """½ xᵀPx + qᵀx, with P given by its upper triangle U: xᵀPx = 2 xᵀUx − Σᵢ Uᵢᵢ xᵢ²."""
        ux = self.P @ x
        quad = 2.0 * float(x @ ux) - float(self.P.diagonal() @ (x * x))
        return 0.5 * quad + float(self.q @ x)


@dataclass
class QPSolution:
    """What a backend returns; it never raises on an infeasible QP.

    Attributes:
        x: Primal solution (None when the backend has none, e.g. infeasible or failed).
        y: Duals of the rows l ≤ Ax ≤ u in OSQP's convention: Px + q + Aᵀy = 0, y ≥ 0 where the
            upper bound is active, y ≤ 0 where the lower bound is active.
        status: One of :data:`STATUSES`.
        found: True for ``solved`` and ``solved_inaccurate`` with a finite x.
        iterations: Backend iterations.
        solve_time: Wall time in s around the backend calls, including setup or update.
        setup: True when a full setup (factorization from scratch) happened.
        objective: ½ xᵀPx + qᵀx at x when found, else None.
        extras: Backend-specific information (raw status, residuals, timings, ...).
    """

    x: np.ndarray | None
    y: np.ndarray | None
    status: str
    found: bool
    iterations: int
    solve_time: float
    setup: bool
    objective: float | None
    extras: dict[str, Any] = field(default_factory=dict)


def make_solution(qp: QP, x: ArrayLike | None, y: ArrayLike | None, status: str, *,
                  iterations: int = 0, solve_time: float = 0.0, setup: bool = True,
                  extras: dict[str, Any] | None = None) -> QPSolution:
    """Build a :class:`QPSolution`, deciding ``found`` and ``objective`` the same way everywhere.

    Args:
        qp: The QP that was solved.
        x: Backend primal (any array-like) or None; dropped unless it is finite.
        y: Backend dual or None; dropped unless it is finite.
        status: One of :data:`STATUSES`.
        iterations: Backend iterations.
        solve_time: Wall time of the backend calls [s].
        setup: Whether a full setup happened.
        extras: Backend-specific information.
    """
    if status not in STATUSES:
        raise ValueError(f"unknown QP status {status!r}; expected one of {', '.join(STATUSES)}")
    xa = None if x is None else np.array(x, dtype=np.float64).reshape(-1)
    ya = None if y is None else np.array(y, dtype=np.float64).reshape(-1)
    xa = xa if xa is not None and xa.shape == (qp.n,) and np.isfinite(xa).all() else None
    ya = ya if ya is not None and ya.shape == (qp.m,) and np.isfinite(ya).all() else None
    found = status in FOUND_STATUSES and xa is not None
    return QPSolution(
        x=xa,
        y=ya,
        status=status,
        found=found,
        iterations=int(iterations),
        solve_time=float(solve_time),
        setup=bool(setup),
        objective=qp.objective(xa) if xa is not None and found else None,
        extras=dict(extras or {}),
    )
