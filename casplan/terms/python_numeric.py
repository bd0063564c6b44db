"""Costs and constraints written in Python: numeric row blocks over (timestep, dof) variables.

A user term is a function f of a few trajectory variables, chosen as a list of ``(t, dof)``
pairs; f receives their values as a 1-D array in that order (the original's ``var_ijs``).

- **Error functions** (``add_constraint``, ``add_err_cost``): f returns m values r(v). Each row
  enters the merit as a constraint (r = 0 or r ≤ 0, penalty μ·|r| or μ·max(0, r)) or as a cost
  coeff·r², coeff·|r| or coeff·max(0, r). Its Jacobian ∂r/∂v is the user's ``jac`` or central
  differences (:func:`central_jacobian`).
- **Scalar costs** (``add_cost``): f returns c(v). The row is ``linear`` (its value is the cost);
  the gradient is ``grad`` or central differences, and the curvature is the diagonal of the
  Hessian, clipped at 0 (the original's choice: the model stays convex), as model-only squared
  rows (see :mod:`casplan.sqp.model`).

The Jacobian pattern is dense over the chosen variables and fixed for the problem's life. Symbolic
user terms (CasADi) join the compiled CasADi block instead (:mod:`casplan.terms.python_symbolic`).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence

import numpy as np

from casplan.blocks import DEFAULT_OPTIONS, BlockSource, EvalOptions
from casplan.errors import CasplanError
from casplan.sqp.model import RowKind

FD_STEP = float(np.finfo(float).eps) ** (1 / 3)
"""Relative step of central first differences, ε^(1/3) ≈ 6.1e-6: the truncation error
(∝ h²) and the round-off error (∝ ε/h) are then both about 1e-11 relative."""
FD_STEP_CURVATURE = float(np.finfo(float).eps) ** (1 / 4)
"""Relative step of the central second difference of a scalar cost, ε^(1/4) ≈ 1.2e-4."""


class UserFunctionError(CasplanError):
    """A user function raised, returned the wrong number of values, or returned NaN/inf."""


class JacobianMismatchWarning(UserWarning):
    """A user Jacobian disagrees with central differences (``check_jacobian=True``)."""


def describe_steps(steps: Sequence[int]) -> str:
    """``t=3`` or ``t=3..5`` or ``t=1,4`` for the timesteps of a term (for messages)."""
    uniq = sorted(set(int(t) for t in steps))
    if len(uniq) == 1:
        return f"t={uniq[0]}"
    if uniq == list(range(uniq[0], uniq[-1] + 1)):
        return f"t={uniq[0]}..{uniq[-1]}"
    return "t=" + ",".join(map(str, uniq))


def parse_vars(vars: Sequence, n_steps: int, dofs: Sequence[str], name: str) -> np.ndarray:
    """Columns x[t * n_dof + j] of a list of (timestep, dof) pairs; dof is an index or a name.

    Raises:
        CasplanError: An empty list, a malformed pair, a timestep or DOF out of range, or a
            variable listed twice — naming the term and the entry.
    """
    n_dof = len(dofs)
    if len(vars) == 0:
        raise CasplanError(f"term '{name}': vars is empty; give (timestep, dof) pairs")
    cols = []
    for k, pair in enumerate(vars):
        try:
            t, j = pair
        except (TypeError, ValueError):
            raise CasplanError(f"term '{name}': vars[{k}] = {pair!r} is not a (timestep, dof) "
                               "pair") from None
        if isinstance(j, str):
            if j not in dofs:
                raise CasplanError(f"term '{name}': vars[{k}]: unknown DOF '{j}'; the "
                                   f"problem's DOFs are {list(dofs)}")
            j = list(dofs).index(j)
        if not (isinstance(t, (int, np.integer)) and 0 <= t < n_steps):
            raise CasplanError(f"term '{name}': vars[{k}]: timestep {t!r} out of range: "
                               f"expected 0..{n_steps - 1} (n_steps = {n_steps})")
        if not (isinstance(j, (int, np.integer)) and 0 <= j < n_dof):
            raise CasplanError(f"term '{name}': vars[{k}]: DOF index {j!r} out of range: "
                               f"expected 0..{n_dof - 1} ({n_dof} DOFs)")
        cols.append(int(t) * n_dof + int(j))
    if len(set(cols)) != len(cols):
        raise CasplanError(f"term '{name}': vars lists a (timestep, dof) pair twice")
    return np.asarray(cols, dtype=np.int64)


class UserFunction:
    """A user function bound to its term name and timesteps: calls it and checks what it gives.

    Args:
        f: The function, v (k,) → values.
        name: The term's name, for messages.
        steps: The timestep of every variable.
    """

    def __init__(self, f: Callable, name: str, steps: Sequence[int]) -> None:
        self.f, self.name, self.where = f, name, describe_steps(steps)

    def fail(self, what: str) -> UserFunctionError:
        return UserFunctionError(f"term '{self.name}' ({self.where}): {what}")

    def sibling(self, f: Callable) -> UserFunction:
        """Another function of the same term (its jac or grad), for the same messages."""
        other = UserFunction(f, self.name, [0])
        other.where = self.where
        return other

    def values(self, v: np.ndarray, m: int | None, label: str = "f") -> np.ndarray:
        """f(v) as a 1-D float array of m finite values (any length when m is None)."""
        try:
            out = self.f(v.copy())
        except CasplanError:
            raise
        except Exception as err:
            raise self.fail(f"{label} raised {type(err).__name__}: {err} (at {v.tolist()})"
                            ) from err
        try:
            arr = np.asarray(out, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise self.fail(f"{label} returned {out!r}, not numbers") from None
        if m is not None and arr.size != m:
            raise self.fail(f"{label} returned {arr.size} values {arr.tolist()}, expected {m}")
        if not np.all(np.isfinite(arr)):
            raise self.fail(f"{label} returned non-finite values {arr.tolist()} at {v.tolist()}")
        return arr

    def matrix(self, v: np.ndarray, shape: tuple[int, int], label: str = "jac") -> np.ndarray:
        """A user Jacobian as an (m, k) array (a (k,) array is accepted when m = 1)."""
        arr = self.values(v, None, label)
        if arr.size != shape[0] * shape[1]:
            raise self.fail(f"{label} returned {arr.size} values {arr.tolist()}, expected an "
                            f"{shape} array: {shape[0]} values of f × {shape[1]} variables")
        return arr.reshape(shape)


def fd_steps(v: np.ndarray, relative: float = FD_STEP) -> np.ndarray:
    """Per-variable steps h = relative · max(1, |v|)."""
    return relative * np.maximum(1.0, np.abs(v))


def central_jacobian(fn: Callable[[np.ndarray], np.ndarray], v: np.ndarray) -> np.ndarray:
    """∂f/∂v (m, k) by central differences: (f(v + hₖeₖ) − f(v − hₖeₖ)) / 2hₖ, h = :data:`FD_STEP`
    · max(1, |vₖ|). 2k calls of f; the points may lie up to ~6e-6 rad outside joint limits."""
    h = fd_steps(v)
    cols = []
    for k in range(v.size):
        e = np.zeros_like(v)
        e[k] = h[k]
        cols.append((fn(v + e) - fn(v - e)) / (2 * h[k]))
    return np.stack(cols, axis=1)


def curvature_diagonal(fn: Callable[[np.ndarray], np.ndarray], v: np.ndarray, c0: float
                       ) -> tuple[np.ndarray, np.ndarray]:
    """(gradient, Hessian diagonal) of a scalar function by central differences with step
    h = :data:`FD_STEP_CURVATURE` · max(1, |v|): gₖ = (c₊ − c₋)/2h, hₖₖ = (c₊ − 2c₀ + c₋)/h²."""
    h = fd_steps(v, FD_STEP_CURVATURE)
    grad, diag = np.empty(v.size), np.empty(v.size)
    for k in range(v.size):
        e = np.zeros_like(v)
        e[k] = h[k]
        cp, cm = float(fn(v + e)[0]), float(fn(v - e)[0])
        grad[k] = (cp - cm) / (2 * h[k])
        diag[k] = (cp - 2 * c0 + cm) / (h[k] * h[k])
    return grad, diag


def check_jacobian(given: np.ndarray, numeric: np.ndarray, name: str, where: str,
                   vars: Sequence[Sequence[object]], rtol: float = 1e-4) -> float:
    """Warn (:class:`JacobianMismatchWarning`) when |given − numeric| > rtol·(1 + |numeric|)
    anywhere; returns the largest difference."""
    diff = np.abs(given - numeric)
    worst = float(diff.max(initial=0.0))
    bad = diff > rtol * (1.0 + np.abs(numeric))
    if bad.any():
        i, k = (int(v) for v in np.unravel_index(int(np.argmax(np.where(bad, diff, -1))),
                                                  diff.shape))
        warnings.warn(
            f"term '{name}' ({where}): the given Jacobian differs from central differences by "
            f"up to {worst:.3g} (row {i}, var {tuple(vars[k])}: given {given[i, k]:.6g}, "
            f"numeric {numeric[i, k]:.6g})", JacobianMismatchWarning, stacklevel=4)
    return worst


class NumericBlock:
    """Rows of one user error function (see the module docstring).

    Args:
        fn: The bound user function.
        cols: (k,) trajectory columns of its variables.
        n_rows: m, the number of values it returns.
        kind: RowKind of every row; weights: (m,) coefficients; group: the term's group id.
        jac: The user's Jacobian function v → (m, k), or None for central differences.
    """

    source = BlockSource.PYTHON

    def __init__(self, fn: UserFunction, cols: np.ndarray, n_rows: int, kind: RowKind,
                 weights: np.ndarray, group: int, jac: Callable | None = None) -> None:
        self.fn, self.cols = fn, cols
        self.jac = None if jac is None else fn.sibling(jac)
        k = cols.size
        self.n_rows = n_rows
        self.kinds = np.full(n_rows, int(kind), dtype=np.int64)
        self.weights = np.asarray(weights, float)
        self.groups = np.full(n_rows, group, dtype=np.int64)
        self.labels = tuple(f"{fn.where} {i}" for i in range(n_rows))
        self.jac_rows = np.repeat(np.arange(n_rows, dtype=np.int64), k)
        self.jac_cols = np.tile(cols, n_rows)

    def _f(self, v: np.ndarray) -> np.ndarray:
        return self.fn.values(v, self.n_rows)

    def jacobian(self, v: np.ndarray) -> np.ndarray:
        """(m, k) Jacobian at the variables v: the user's, or central differences."""
        if self.jac is None:
            return central_jacobian(self._f, v)
        return self.jac.matrix(v, (self.n_rows, v.size), "jac")

    def evaluate(self, x: np.ndarray, options: EvalOptions = DEFAULT_OPTIONS
                 ) -> tuple[np.ndarray, np.ndarray]:
        """Values (m,) and Jacobian entries (row-major over (row, var)) at the trajectory x."""
        v = np.asarray(x, float)[self.cols]
        return self._f(v), self.jacobian(v).reshape(-1)


class ScalarCostBlock:
    """One user scalar cost: a ``linear`` row c(v) and k model-only curvature rows.

    Row 0 has value c and Jacobian ∇c; row 1 + i has value 0 and the single Jacobian entry
    √(max(hᵢᵢ, 0) / 2) at variable i, so the convex model gains ½ Σ max(hᵢᵢ, 0) Δvᵢ² while the
    exact merit gains nothing.

    Args:
        fn: The bound user function (returns one value).
        cols: (k,) trajectory columns of its variables.
        group: The term's group id.
        grad: The user's gradient v → (k,), or None for central differences. With a gradient,
            the Hessian diagonal is the central difference of it (step :data:`FD_STEP`).
    """

    source = BlockSource.PYTHON

    def __init__(self, fn: UserFunction, cols: np.ndarray, group: int,
                 grad: Callable | None = None) -> None:
        self.fn, self.cols = fn, cols
        self.grad = None if grad is None else fn.sibling(grad)
        k = cols.size
        self.n_rows = 1 + k
        self.kinds = np.array([RowKind.LINEAR] + [RowKind.SQUARED] * k, dtype=np.int64)
        self.weights = np.ones(self.n_rows)
        self.groups = np.full(self.n_rows, group, dtype=np.int64)
        self.labels = (f"{fn.where} cost", *(f"{fn.where} curvature {i}" for i in range(k)))
        self.jac_rows = np.concatenate([np.zeros(k, np.int64), np.arange(1, k + 1)])
        self.jac_cols = np.concatenate([cols, cols])

    def _c(self, v: np.ndarray) -> np.ndarray:
        return self.fn.values(v, 1)

    def _g(self, v: np.ndarray) -> np.ndarray:
        if self.grad is None:
            raise self.fn.fail("no gradient function was given")
        return self.grad.values(v, v.size, "grad")

    def derivatives(self, v: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        """(c, ∇c, diag ∇²c) at v."""
        c0 = float(self._c(v)[0])
        if self.grad is None:
            grad, diag = curvature_diagonal(self._c, v, c0)
            return c0, grad, diag
        grad = self._g(v)
        h = fd_steps(v)
        diag = np.empty(v.size)
        for k in range(v.size):
            e = np.zeros_like(v)
            e[k] = h[k]
            diag[k] = (self._g(v + e)[k] - self._g(v - e)[k]) / (2 * h[k])
        return c0, grad, diag

    def evaluate(self, x: np.ndarray, options: EvalOptions = DEFAULT_OPTIONS
                 ) -> tuple[np.ndarray, np.ndarray]:
        """Row 0: c and ∇c; rows 1..k: 0 and the clipped curvature (see the class docstring)."""
        v = np.asarray(x, float)[self.cols]
        c0, grad, diag = self.derivatives(v)
        values = np.zeros(self.n_rows)
        values[0] = c0
        return values, np.concatenate([grad, np.sqrt(np.maximum(diag, 0.0) / 2)])
