"""OSQP kept set up on one fixed sparsity pattern, its values pushed in place (online use).

:class:`~casplan.qp.osqp_backend.OSQPBackend` takes a new :class:`~casplan.qp.QP` per solve and
compares its pattern with the last one (copies, comparisons, validation: about 0.3 ms per solve
on a 130-variable QP). An SQP stepped every control tick knows its pattern never changes, so
:class:`InPlaceOSQP` is set up once from a validated QP and then takes the data arrays alone —
``P`` (upper triangle) and ``A`` in the setup's CSC order, and ``q``, ``l``, ``u`` — pushing only
what changed (a new ``P`` or ``A`` refactorizes the KKT system, vectors do not). OSQP warm-starts
each solve from its previous solution itself (``warm_starting``), except after a failed solve,
when the last solution found is given back explicitly.

The objective is normalized: OSQP sees ½xᵀ(P/s)x + (q/s)ᵀx with s = max(|q|∞, 1e-8) (x is
unchanged, the duals are scaled back by s). An SQP model with ℓ1 slack costs μ·w of 100–1000
against a quadratic of order 1 otherwise takes ADMM hundreds of iterations (median 450 on the
online benchmark's QPs at eps 1e-4); normalized, it takes about 50.

The compiled solver object behind ``osqp.OSQP`` (its ``_solver``: ``update_data_vec``,
``update_data_mat``, ``solve``, ``info``, ``solution``) is called directly: the Python wrapper
builds a namespace of every info field and copies on each call, about 50 µs per solve. Without
that object (another OSQP version) the wrapper's public methods are used.

It is also a :class:`~casplan.qp.QPBackend` (:meth:`InPlaceOSQP.solve` sets up again whenever
the pattern differs), so it can stand wherever a backend is expected.
"""

from __future__ import annotations

import contextlib
import time
from typing import Any, Protocol, runtime_checkable

import numpy as np
import osqp

from casplan.errors import QPSolverError
from casplan.qp.osqp_backend import _DEFAULTS, _STATUS, _normalize_settings, _quiet_stdout
from casplan.qp.problem import QP, QPSolution, make_solution

_NO_PRIMAL = frozenset({"primal_infeasible", "dual_infeasible", "failed"})


@runtime_checkable
class DirectSolver(Protocol):
    """The compiled solver behind ``osqp.OSQP`` (its ``_solver``): value updates and solves
    without the Python wrapper's per-call checks. Used when the installed osqp has it; the
    public API otherwise."""

    def update_data_vec(self, *args: Any) -> Any: ...

    def update_data_mat(self, *args: Any) -> Any: ...

    def solve(self, *args: Any) -> Any: ...

    @property
    def info(self) -> Any: ...

    @property
    def solution(self) -> Any: ...


class InPlaceOSQP:
    """OSQP on one fixed pattern with values updated in place (see the module docstring).

    Args:
        **settings: OSQP settings over casplan's defaults (eps_abs = eps_rel = 1e-6,
            polishing, max_iter 10000, warm starting); ``polish`` and ``warm_start`` are
            accepted for ``polishing`` and ``warm_starting``.

    Raises:
        ValueError: If a setting is not one of OSQP's.
    """

    name = "osqp"
    fresh_setup = False

    def __init__(self, **settings: Any) -> None:
        self.settings: dict[str, Any] = {**_DEFAULTS, **_normalize_settings(settings)}
        self._noisy = bool(self.settings.get("polishing")) or bool(self.settings.get("verbose"))
        """OSQP prints from its polishing step even when not verbose: only then is C-level
        stdout silenced around a solve (two dup2 calls)."""
        self._inf = float(osqp.constant("OSQP_INFTY"))
        self.reset()

    def reset(self) -> None:
        """Forget the setup: the next :meth:`setup` or :meth:`solve` starts from scratch."""
        self._solver: Any = None
        self._pattern: tuple[Any, ...] | None = None
        self._Px = self._Ax = np.zeros(0)
        self._scale = 1.0
        self._last: tuple[np.ndarray, np.ndarray] | None = None
        self._failed = False
        self._direct: Any = None
        self.setups = 0
        """Full setups so far (a factorization from scratch each)."""

    @property
    def ready(self) -> bool:
        """Whether a setup exists (values can be pushed)."""
        return self._solver is not None

    def setup(self, qp: QP) -> None:
        """Set OSQP up on ``qp``: its pattern is the one :meth:`update` expects from now on.

        Raises:
            QPSolverError: If OSQP rejects the problem.
        """
        solver = osqp.OSQP()
        l, u = np.clip(qp.l, -self._inf, self._inf), np.clip(qp.u, -self._inf, self._inf)
        self._scale = _scale(qp.q)
        try:
            solver.setup(qp.P / self._scale, qp.q / self._scale, qp.A.copy(), l, u,
                         **self.settings)
        except Exception as err:
            self.reset()
            raise QPSolverError(f"OSQP setup failed on a QP with n={qp.n}, m={qp.m}: "
                                f"{err!r}") from err
        self._solver = solver
        direct = getattr(solver, "_solver", None)
        self._direct = direct if isinstance(direct, DirectSolver) else None
        self._pattern = (qp.P.shape, qp.A.shape, qp.P.indptr.copy(), qp.P.indices.copy(),
                         qp.A.indptr.copy(), qp.A.indices.copy())
        self._Px, self._Ax = qp.P.data.copy(), qp.A.data.copy()
        self._n, self._m = qp.n, qp.m
        self._last, self._failed = None, False
        self.setups += 1

    def update(self, P_data: np.ndarray | None, q: np.ndarray, A_data: np.ndarray | None,
               l: np.ndarray, u: np.ndarray) -> None:
        """Push new values in the setup's pattern (P's upper-triangle data and A's data in CSC
        order, or None for unchanged); arrays equal to the current ones are not pushed. ``l``
        and ``u`` are clipped to OSQP's infinity in place.

        Raises:
            QPSolverError: Without a setup, or when OSQP rejects the values.
        """
        if self._solver is None:
            raise QPSolverError("InPlaceOSQP.update before setup")
        scale = _scale(q)
        changes: dict[str, np.ndarray] = {"q": q / scale, "l": np.maximum(l, -self._inf, out=l),
                                          "u": np.minimum(u, self._inf, out=u)}
        if scale != self._scale or (P_data is not None and not np.array_equal(P_data,
                                                                               self._Px)):
            if P_data is not None:
                self._Px = P_data.copy()
            changes["Px"] = self._Px / scale
            self._scale = scale
        if A_data is not None and not np.array_equal(A_data, self._Ax):
            changes["Ax"] = A_data
            self._Ax = A_data.copy()
        try:
            if self._direct is None:
                self._solver.update(**changes)
                return
            self._direct.update_data_vec(q=changes["q"], l=changes["l"], u=changes["u"])
            if "Px" in changes or "Ax" in changes:
                self._direct.update_data_mat(P_x=changes.get("Px"), P_i=None,
                                             A_x=changes.get("Ax"), A_i=None)
        except Exception as err:
            raise QPSolverError(f"OSQP update failed: {err!r}") from err

    def solve_current(self) -> QPSolution:
        """Solve the QP as set up and updated; a failure is a status, never an exception.

        Returns:
            The solution (``objective`` None: not computed on this path; ``setup`` False).
        """
        if self._failed and self._last is not None:
            self._solver.warm_start(x=self._last[0], y=self._last[1])
        start = time.perf_counter()
        with _quiet_stdout() if self._noisy else contextlib.nullcontext():
            if self._direct is None:
                res = self._solver.solve(raise_error=False)
                info, solution = res.info, res
            else:
                self._direct.solve()
                info, solution = self._direct.info, self._direct.solution
        elapsed = time.perf_counter() - start
        status = _STATUS.get(info.status_val, "failed")
        x = None if status in _NO_PRIMAL else np.array(solution.x)
        found = x is not None and status in ("solved", "solved_inaccurate") and bool(
            np.isfinite(x).all())
        self._failed = not found
        if found and x is not None:
            self._last = (x, np.array(solution.y))
        y = self._last[1] * self._scale if found and self._last is not None else None
        return QPSolution(x if found else None, y, status,
                          found, int(info.iter), elapsed, False, None,
                          {"raw_status": info.status})

    def solve(self, qp: QP) -> QPSolution:
        """Solve a whole QP (the :class:`~casplan.qp.QPBackend` interface): values pushed when
        its pattern is the setup's, a new setup otherwise."""
        key = (qp.P.shape, qp.A.shape)
        same = self._pattern is not None and self._pattern[:2] == key and all(
            np.array_equal(a, b) for a, b in zip(self._pattern[2:], (
                qp.P.indptr, qp.P.indices, qp.A.indptr, qp.A.indices), strict=True))
        setup = not same
        if setup:
            self.setup(qp)
        else:
            self.update(qp.P.data, qp.q, qp.A.data, qp.l, qp.u)
        sol = self.solve_current()
        return make_solution(qp, sol.x, sol.y, sol.status, iterations=sol.iterations,
                             solve_time=sol.solve_time, setup=setup, extras=sol.extras)


def _scale(q: np.ndarray) -> float:
    """The objective's normalization s = max(|q|∞, 1e-8)."""
    return max(float(np.abs(q).max(initial=0.0)), 1e-8)
