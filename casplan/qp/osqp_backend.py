"""OSQP 1.x backend: ADMM, kept set up across solves, values-only updates and warm starts.

OSQP solves the QP form of :class:`~casplan.qp.problem.QP` directly. Its setup factorizes the
KKT matrix of the *pattern*; when the next QP has the same shapes and the same sparsity (CSC
``indptr`` and ``indices`` of P and A), only the values are pushed with
``update(Px=, Ax=, q=, l=, u=)`` and the solve is warm-started from the previous primal/dual
solution. OSQP's infinity is ``±1e30``; infinite bounds are clipped to it.
"""

from __future__ import annotations

import contextlib
import functools
import os
import sys
import time
from collections.abc import Iterator
from typing import Any

import numpy as np
import osqp

from casplan.errors import QPSolverError
from casplan.qp.problem import QP, QPSolution, make_solution

_ALIASES = {"polish": "polishing", "warm_start": "warm_starting"}
"""Older OSQP setting names accepted (and translated, so OSQP does not warn)."""

_DEFAULTS: dict[str, Any] = {
    "eps_abs": 1e-6,
    "eps_rel": 1e-6,
    "polishing": True,
    "max_iter": 10000,
    "verbose": False,
    "warm_starting": True,
}

_S = osqp.SolverStatus
_STATUS = {
    _S.OSQP_SOLVED: "solved",
    _S.OSQP_SOLVED_INACCURATE: "solved_inaccurate",
    _S.OSQP_PRIMAL_INFEASIBLE: "primal_infeasible",
    _S.OSQP_PRIMAL_INFEASIBLE_INACCURATE: "primal_infeasible",
    _S.OSQP_DUAL_INFEASIBLE: "dual_infeasible",
    _S.OSQP_DUAL_INFEASIBLE_INACCURATE: "dual_infeasible",
    _S.OSQP_MAX_ITER_REACHED: "max_iter",
    _S.OSQP_TIME_LIMIT_REACHED: "time_limit",
}
"""OSQP status → casplan status; anything else (non-convex, interrupted, unsolved) is "failed"."""

_NO_PRIMAL = frozenset({"primal_infeasible", "dual_infeasible", "failed"})
"""Statuses whose OSQP ``x`` is not a usable point (OSQP leaves garbage there)."""


@contextlib.contextmanager
def _quiet_stdout() -> Iterator[None]:
    """Silence C-level stdout: OSQP 1.1 prints "Polishing not needed ..." even when not verbose."""
    try:
        sys.stdout.flush()
        saved = os.dup(1)
    except (OSError, ValueError):  # no real stdout (e.g. captured by a test harness)
        yield
        return
    try:
        os.dup2(_devnull(), 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)


@functools.cache
def _devnull() -> int:
    return os.open(os.devnull, os.O_WRONLY)


@functools.cache
def osqp_setting_names() -> tuple[str, ...]:
    """Every setting name OSQP's ``setup`` accepts (read from the installed OSQP)."""
    fields = osqp.OSQP().ext.OSQPSettings.__dict__
    names = {k for k in fields if not k.startswith("_")}
    return tuple(sorted(names | {"solver_type", "cg_preconditioner"}))  # handled by OSQP's wrapper


def _normalize_settings(settings: dict[str, Any]) -> dict[str, Any]:
    """Translate aliases and reject unknown names.

    Raises:
        ValueError: Naming the unknown setting and listing OSQP's settings.
    """
    known = osqp_setting_names()
    out: dict[str, Any] = {}
    for key, value in settings.items():
        name = _ALIASES.get(key, key)
        if name not in known:
            raise ValueError(
                f"unknown OSQP setting '{key}'; OSQP's settings are: "
                f"{', '.join(known)} (aliases: {', '.join(_ALIASES)})"
            )
        out[name] = value
    return out


Pattern = tuple[Any, ...]
"""The structural key of a QP (see :func:`_pattern`)."""


def _pattern(qp: QP) -> Pattern:
    """The structural key of a QP: shapes and the CSC index arrays of P and A (copied)."""
    return (
        qp.P.shape,
        qp.A.shape,
        qp.P.indptr.copy(),
        qp.P.indices.copy(),
        qp.A.indptr.copy(),
        qp.A.indices.copy(),
    )


def _same_pattern(a: Pattern | None, b: Pattern) -> bool:
    """True when two :func:`_pattern` keys are identical."""
    if a is None:
        return False
    return a[:2] == b[:2] and all(np.array_equal(x, y) for x, y in zip(a[2:], b[2:], strict=True))


def _values(qp: QP) -> dict[str, np.ndarray]:
    """Copies of the QP's values as OSQP's ``update`` names them; ±inf → OSQP's ±1e30."""
    inf = osqp.constant("OSQP_INFTY")
    return {
        "Px": qp.P.data.copy(),
        "Ax": qp.A.data.copy(),
        "q": qp.q.copy(),
        "l": np.clip(qp.l, -inf, inf),
        "u": np.clip(qp.u, -inf, inf),
    }


class OSQPBackend:
    """QP backend on OSQP 1.x that reuses its setup whenever the sparsity pattern is unchanged.

    Args:
        **settings: OSQP settings overriding the defaults (eps_abs=1e-6, eps_rel=1e-6,
            polish=True, max_iter=10000, verbose=False, warm_starting=True). ``polish`` and
            ``warm_start`` are accepted for ``polishing`` and ``warm_starting``.

    Raises:
        ValueError: If a setting is not one of OSQP's.
    """

    name = "osqp"
    fresh_setup = False

    def __init__(self, **settings: Any) -> None:
        self.settings: dict[str, Any] = {**_DEFAULTS, **_normalize_settings(settings)}
        self._solver: osqp.OSQP | None = None
        self._pattern: Pattern | None = None
        self._values: dict[str, np.ndarray] = {}
        self._warm: tuple[np.ndarray, np.ndarray] | None = None

    def reset(self) -> None:
        """Forget the setup and the warm start: the next :meth:`solve` sets up from scratch."""
        self._solver = None
        self._pattern = None
        self._values = {}
        self._warm = None

    def solve(self, qp: QP) -> QPSolution:
        """Solve ``qp``, updating values only if its pattern matches the current setup.

        Returns:
            The solution; ``setup`` tells whether a full setup happened. An infeasible QP is a
            status (found False), not an exception.

        Raises:
            QPSolverError: If OSQP itself raises (the setup is then dropped).
        """
        key = _pattern(qp)
        setup = self._solver is None or not _same_pattern(self._pattern, key)
        start = time.perf_counter()
        try:
            if setup:
                self._setup(qp, key)
            else:
                self._update(qp)
            solver = self._warm_start(qp)
            with _quiet_stdout():
                res = solver.solve(raise_error=False)
        except Exception as err:
            self.reset()
            raise QPSolverError(f"OSQP failed on a QP with n={qp.n}, m={qp.m}: {err!r}") from err
        elapsed = time.perf_counter() - start
        return self._solution(qp, res, setup, elapsed)

    def _setup(self, qp: QP, key: Pattern) -> None:
        """Create and set up a fresh OSQP object (copies, so OSQP never aliases the caller's QP)."""
        values = _values(qp)
        solver = osqp.OSQP()
        solver.setup(
            qp.P.copy(), values["q"], qp.A.copy(), values["l"], values["u"], **self.settings
        )
        self._solver, self._pattern, self._values = solver, key, values

    def _update(self, qp: QP) -> None:
        """Push the changed values into the existing setup (same pattern).

        ``Px`` is the upper-triangle data of P in CSC order, ``Ax`` the data of A. Unchanged
        arrays are skipped: a new ``Px`` or ``Ax`` makes OSQP refactorize, a vector does not.
        """
        values = _values(qp)
        changed = {k: v for k, v in values.items() if not np.array_equal(v, self._values[k])}
        if changed and self._solver is not None:
            self._solver.update(**changed)
        self._values = values

    def _warm_start(self, qp: QP) -> Any:
        """Warm-start from the last found solution when its sizes fit, else from zero; returns
        the (set-up) OSQP object."""
        solver = self._solver
        if solver is None:
            raise QPSolverError("OSQP: solve called before setup")
        if not self.settings.get("warm_starting", True):
            return solver
        warm = self._warm
        if warm is not None and warm[0].shape == (qp.n,) and warm[1].shape == (qp.m,):
            solver.warm_start(x=warm[0], y=warm[1])
        else:
            solver.warm_start(x=np.zeros(qp.n), y=np.zeros(qp.m))
        return solver

    def _solution(self, qp: QP, res: Any, setup: bool, elapsed: float) -> QPSolution:
        """Map OSQP's result to a :class:`QPSolution` and remember it for the next warm start."""
        info = res.info
        status = _STATUS.get(info.status_val, "failed")
        usable = status not in _NO_PRIMAL
        sol = make_solution(
            qp,
            res.x if usable else None,
            res.y if usable else None,
            status,
            iterations=info.iter,
            solve_time=elapsed,
            setup=setup,
            extras={
                "raw_status": info.status,
                "status_val": int(info.status_val),
                "status_polish": int(info.status_polish),
                "prim_res": info.prim_res,
                "dual_res": info.dual_res,
                "osqp_setup_time": info.setup_time,
                "osqp_solve_time": info.solve_time,
                "osqp_update_time": info.update_time,
                "osqp_polish_time": info.polish_time,
                "rho_estimate": info.rho_estimate,
            },
        )
        self._warm = (sol.x, sol.y) if sol.x is not None and sol.y is not None else None
        return sol
