"""QP backends behind one form: min ½ xᵀPx + qᵀx s.t. l ≤ Ax ≤ u.

Backends are loaded lazily: importing :mod:`casplan.qp` imports no solver. ``make_backend(name)``
imports the backend's module on first use; :func:`available_backends` lists those whose module
imports (i.e. whose solver package is installed).

Example:
    >>> from casplan.qp import QP, make_backend
    >>> sol = make_backend("osqp", eps_abs=1e-8).solve(qp)  # doctest: +SKIP
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from casplan.errors import SolverNotFound, did_you_mean

if TYPE_CHECKING:
    from casplan.qp.backend import FallbackBackend, QPBackend
    from casplan.qp.problem import QP, QPSolution

_LAZY = {"QP": "casplan.qp.problem", "QPSolution": "casplan.qp.problem",
         "QPBackend": "casplan.qp.backend", "FallbackBackend": "casplan.qp.backend"}
"""Names imported on first use (they need scipy; the backend names do not)."""


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'casplan.qp' has no attribute '{name}'")
    return getattr(importlib.import_module(module), name)

__all__ = [
    "BACKENDS",
    "QP",
    "FallbackBackend",
    "QPBackend",
    "QPSolution",
    "available_backends",
    "make_backend",
    "make_with_fallback",
]


def _load_osqp() -> type:
    """Import and return :class:`~casplan.qp.osqp_backend.OSQPBackend`."""
    backend: type = importlib.import_module("casplan.qp.osqp_backend").OSQPBackend
    return backend


def _load_clarabel() -> type:
    """Import and return :class:`~casplan.qp.clarabel_backend.ClarabelBackend`."""
    backend: type = importlib.import_module("casplan.qp.clarabel_backend").ClarabelBackend
    return backend


_LOADERS: dict[str, Callable[[], type]] = {"osqp": _load_osqp, "clarabel": _load_clarabel}
"""Backend name → loader returning the backend class (raises ImportError if not installed)."""

BACKENDS: tuple[str, ...] = tuple(_LOADERS)
"""The one list of QP backend names (the spec, the command line and the benchmarks use it)."""

_PIP_PACKAGES = {"osqp": "osqp", "clarabel": "clarabel"}
"""Backend name → the pip package that installs its solver (also its import name)."""


def _load(name: str) -> type | None:
    """The backend class for ``name``, or None when its solver package is not installed."""
    try:
        return _LOADERS[name]()
    except ModuleNotFoundError as err:
        if err.name != _PIP_PACKAGES[name]:
            raise  # a broken casplan module, not a missing solver: do not hide it
        return None


def available_backends() -> list[str]:
    """Names of the backends whose solver package imports, in preference order."""
    return [name for name in _LOADERS if _load(name) is not None]


def make_backend(name: str, **settings: Any) -> QPBackend:
    """Create the QP backend ``name`` with solver ``settings``.

    Args:
        name: A backend name, e.g. ``"osqp"`` or ``"clarabel"``.
        **settings: Backend settings (the solver's own names); unknown ones raise ValueError.

    Returns:
        A backend instance with ``name``, ``solve(qp) -> QPSolution`` and ``reset()``.

    Raises:
        SolverNotFound: If ``name`` is unknown or its solver package is not installed.
    """
    if name not in _LOADERS:
        raise SolverNotFound(
            f"unknown QP backend '{name}'{did_you_mean(name, list(_LOADERS))}; "
            f"available: {', '.join(available_backends()) or 'none'}"
        )
    cls = _load(name)
    if cls is None:
        raise SolverNotFound(
            f"QP backend '{name}' is not installed (pip install "
            f"{_PIP_PACKAGES[name]}); available: "
            f"{', '.join(available_backends()) or 'none'}"
        )
    backend: QPBackend = cls(**settings)
    return backend


def make_with_fallback(name: str, fallback: str | None = "clarabel",
                       **settings: Any) -> QPBackend:
    """Backend ``name`` (with ``settings``), wrapped in a :class:`FallbackBackend` when a
    different ``fallback`` is given (the fallback gets its default settings)."""
    primary = make_backend(name, **settings)
    if fallback is None or fallback == name:
        return primary
    from casplan.qp.backend import FallbackBackend

    return FallbackBackend(primary, make_backend(fallback))
