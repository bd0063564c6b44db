"""Clarabel 0.11 backend: interior point, no warm start, a full setup on every solve.

Clarabel solves min ½xᵀPx + qᵀx s.t. Ãx + s = b, s ∈ K. The rows of l ≤ Ax ≤ u map to

.. math::

    \\begin{bmatrix} A_E \\\\ A_U \\\\ -A_L \\end{bmatrix} x + s =
    \\begin{bmatrix} u_E \\\\ u_U \\\\ -l_L \\end{bmatrix},
    \\quad s \\in \\{0\\}^{|E|} \\times \\mathbb{R}_+^{|U| + |L|}

where E are the equality rows (l = u, finite), U the rows with a finite upper bound and L the
rows with a finite lower bound (infinite sides are dropped). Clarabel's duals z satisfy
Px + q + Ãᵀz = 0, so OSQP's convention (Px + q + Aᵀy = 0) is recovered row by row as
``y = z_E`` on equalities and ``y = z_U − z_L`` otherwise.
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass
from typing import Any

import clarabel
import numpy as np
import scipy.sparse as sp

from casplan.errors import QPSolverError
from casplan.qp.problem import QP, QPSolution, make_solution

_DEFAULTS: dict[str, Any] = {
    "tol_gap_abs": 1e-8,
    "tol_gap_rel": 1e-8,
    "tol_feas": 1e-8,
    "iterative_refinement_enable": False,
    "verbose": False,
}
"""Clarabel's settings unless the spec's ``solver.qp_settings.clarabel`` overrides them.

Iterative refinement is off: on the SQP's models (a few hundred variables, one KKT factor per
interior-point iteration) a refinement step costs as much as the two triangular solves it
refines — 28 % of Clarabel's time on the drive-and-reach's 28 QPs (106 → 76 ms), with the same
iteration counts within one and every QP solved. The termination test is on the true residuals
(gap and feasibility at ``tol_*``), not on the KKT solves, so a solution it accepts meets the
same tolerances either way; it differs from the refined one by at most 1.3e-4 in x on those QPs,
within the interior point's own accuracy on their degenerate faces."""

_C = clarabel.SolverStatus
_STATUS = {
    _C.Solved: "solved",
    _C.AlmostSolved: "solved_inaccurate",
    _C.PrimalInfeasible: "primal_infeasible",
    _C.AlmostPrimalInfeasible: "primal_infeasible",
    _C.DualInfeasible: "dual_infeasible",
    _C.AlmostDualInfeasible: "dual_infeasible",
    _C.MaxIterations: "max_iter",
    _C.MaxTime: "time_limit",
}
"""Clarabel status → casplan status; anything else (numerical error, ...) is "failed"."""

_NO_PRIMAL = frozenset({"primal_infeasible", "dual_infeasible", "failed"})
"""Statuses whose Clarabel ``x`` is a certificate or garbage, not a point."""


@functools.cache
def clarabel_setting_names() -> tuple[str, ...]:
    """Every field of ``clarabel.DefaultSettings`` (read from the installed Clarabel)."""
    st = clarabel.DefaultSettings()
    names = (k for k in dir(st) if not k.startswith("_") and not callable(getattr(st, k)))
    return tuple(sorted(names))


def _make_settings(settings: dict[str, Any]) -> clarabel.DefaultSettings:
    """Build Clarabel settings from the defaults and ``settings``.

    Raises:
        ValueError: Naming an unknown setting (and listing Clarabel's) or a value of wrong type.
    """
    known = clarabel_setting_names()
    st = clarabel.DefaultSettings()
    for key, value in {**_DEFAULTS, **settings}.items():
        if key not in known:
            raise ValueError(
                f"unknown Clarabel setting '{key}'; Clarabel's settings are: {', '.join(known)}"
            )
        try:
            setattr(st, key, value)
        except (TypeError, OverflowError) as err:
            raise ValueError(f"bad value {value!r} for Clarabel setting '{key}': {err}") from err
    return st


@dataclass(frozen=True)
class _ConeForm:
    """A QP in Clarabel's form, plus the row sets to map duals back."""

    A: sp.csc_matrix
    b: np.ndarray
    cones: list[Any]
    eq: np.ndarray
    up: np.ndarray
    lo: np.ndarray

    def osqp_duals(self, z: np.ndarray, m: int) -> np.ndarray:
        """y (OSQP convention, length m) from Clarabel's z: y_E = z_E, y = z_U − z_L."""
        ne, nu = len(self.eq), len(self.up)
        y = np.zeros(m)
        y[self.eq] = z[:ne]
        y[self.up] += z[ne : ne + nu]
        y[self.lo] -= z[ne + nu :]
        return y


def to_cone_form(qp: QP) -> _ConeForm:
    """Map l ≤ Ax ≤ u to [A_E; A_U; −A_L] x + s = [u_E; u_U; −l_L], s ∈ {0} × ℝ₊."""
    fin_l, fin_u = np.isfinite(qp.l), np.isfinite(qp.u)
    is_eq = fin_l & fin_u & (qp.l == qp.u)
    eq = np.flatnonzero(is_eq)
    up = np.flatnonzero(fin_u & ~is_eq)
    lo = np.flatnonzero(fin_l & ~is_eq)
    A = qp.A.tocsr()[np.concatenate([eq, up, lo])]  # one row selection, rows in order
    A.data[A.indptr[len(eq) + len(up)]:] *= -1.0  # the rows of A_L negated
    A_c = A.tocsc()
    b = np.concatenate([qp.u[eq], qp.u[up], -qp.l[lo]])
    cones: list[Any] = []
    if len(eq):
        cones.append(clarabel.ZeroConeT(len(eq)))
    if len(up) + len(lo):
        cones.append(clarabel.NonnegativeConeT(len(up) + len(lo)))
    return _ConeForm(A=A_c, b=b, cones=cones, eq=eq, up=up, lo=lo)


class ClarabelBackend:
    """QP backend on Clarabel (interior point): robust fallback, sets up on every solve.

    Args:
        **settings: ``clarabel.DefaultSettings`` fields overriding the defaults
            (tol_gap_abs = tol_gap_rel = tol_feas = 1e-8, no iterative refinement,
            verbose=False: :data:`_DEFAULTS`).

    Raises:
        ValueError: If a setting is not one of Clarabel's or has a wrong type.
    """

    name = "clarabel"
    fresh_setup = True

    def __init__(self, **settings: Any) -> None:
        self.settings: dict[str, Any] = {**_DEFAULTS, **settings}
        self._settings = _make_settings(settings)

    def reset(self) -> None:
        """No state is kept between solves; present for interface symmetry with OSQP."""

    def solve(self, qp: QP) -> QPSolution:
        """Solve ``qp`` from scratch (``setup`` is always True).

        Raises:
            QPSolverError: If Clarabel raises (bad data, internal error).
        """
        start = time.perf_counter()
        try:
            form = to_cone_form(qp)
            solver = clarabel.DefaultSolver(qp.P, qp.q, form.A, form.b, form.cones, self._settings)
            res = solver.solve()
        except Exception as err:
            raise QPSolverError(
                f"Clarabel failed on a QP with n={qp.n}, m={qp.m}: {err!r}"
            ) from err
        elapsed = time.perf_counter() - start
        status = _STATUS.get(res.status, "failed")
        usable = status not in _NO_PRIMAL
        y = form.osqp_duals(np.asarray(res.z, dtype=np.float64), qp.m) if usable else None
        return make_solution(
            qp,
            res.x if usable else None,
            y,
            status,
            iterations=res.iterations,
            solve_time=elapsed,
            setup=True,
            extras={
                "raw_status": str(res.status),
                "r_prim": res.r_prim,
                "r_dual": res.r_dual,
                "obj_val_dual": res.obj_val_dual,
                "clarabel_solve_time": res.solve_time,
            },
        )
