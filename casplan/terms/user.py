"""``Problem.add_constraint / add_err_cost / add_cost``: terms written in Python or in CasADi.

Three ways to write f, all over a list of ``(timestep, dof)`` variables:

1. **numerical** — a Python function of a numpy vector; casplan differentiates it by central
   differences (:data:`casplan.terms.custom.FD_STEP`).
2. **analytic** — the same with ``jac`` (or ``grad``): casplan uses it, and
   ``check_jacobian=True`` compares it with central differences at the initial trajectory.
3. **symbolic** — ``symbolic=True`` (or f a ``casadi.Function``): f is called once with a CasADi
   SX vector and must build its value with CasADi operations (:mod:`casplan.sym` gives the link
   transforms). The rows join the compiled CasADi block and get exact sparse Jacobians; an
   affine symbolic constraint becomes hard linear rows, as spec constraints do.

Each term is named (default: f's name) and listed in results and violations under that name,
with the caller's file and line as its path.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Sequence

import casadi as ca
import numpy as np

from casplan.blocks import CasadiBlock, RowGroup, is_affine, linear_rows
from casplan.errors import CasplanError
from casplan.sqp.model import RowKind
from casplan.terms.custom import (
    NumericBlock,
    ScalarCostBlock,
    UserFunction,
    UserFunctionError,
    central_jacobian,
    check_jacobian,
    describe_steps,
    parse_vars,
)

_CONSTRAINT_KINDS = {"eq": RowKind.EQ, "ineq": RowKind.INEQ}
_PENALTIES = {"squared": RowKind.SQUARED, "abs": RowKind.ABS, "hinge": RowKind.HINGE}


def _caller() -> str:
    """``python:<file>:<line>`` of the first frame outside the casplan package."""
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))  # the casplan package
    frame = sys._getframe(1)
    while frame is not None and frame.f_code.co_filename.startswith(root):
        frame = frame.f_back
    if frame is None:
        return "python"
    path = frame.f_code.co_filename
    try:
        rel = os.path.relpath(path)
        path = rel if not rel.startswith("..") else path
    except ValueError:
        pass
    return f"python:{path}:{frame.f_lineno}"


def _choice(value: str, table: dict, what: str) -> RowKind:
    kind = table.get(str(value).lower())
    if kind is None:
        raise CasplanError(f"{what} must be one of {', '.join(table)}, got {value!r}")
    return kind


def _weights(coeff, m: int, name: str) -> np.ndarray:
    w = np.asarray(coeff, dtype=float).reshape(-1)
    if w.size == 1:
        w = np.full(m, w[0])
    if w.size != m or not np.all(np.isfinite(w)) or np.any(w < 0):
        raise CasplanError(f"term '{name}': coeff must be one or {m} finite values ≥ 0 (one per "
                           f"value of f), got {np.asarray(coeff).tolist()}")
    return w


def _column(out, fn: UserFunction) -> ca.SX:
    """A symbolic user function's value as an SX column."""
    if isinstance(out, (ca.SX, ca.DM, int, float)):
        return ca.vec(ca.SX(out))
    if isinstance(out, ca.MX):
        raise fn.fail("symbolic f returned an MX expression; build it from the SX vector it gets")
    try:
        return ca.vertcat(*[ca.SX(e) for e in np.asarray(out, dtype=object).reshape(-1)])
    except (NotImplementedError, TypeError, ValueError) as err:
        raise fn.fail(f"symbolic f returned {out!r}, not CasADi expressions") from err


def symbolic_function(f, k: int, p: ca.SX, fn: UserFunction) -> ca.Function:
    """F(v, p) of a symbolic user function: f called once with v = SX.sym("v", k)."""
    v = ca.SX.sym("v", k)
    if isinstance(f, ca.Function):
        args = [v, p][: f.n_in()]
        out = f(*args)
    else:
        try:
            out = f(v)
        except CasplanError:
            raise
        except Exception as err:
            raise fn.fail(
                f"symbolic f raised {type(err).__name__}: {err} when called with a CasADi SX "
                "vector; write it with CasADi operations (casplan.sym gives link poses), or "
                "drop symbolic=True to differentiate it numerically") from err
    expr = _column(out, fn)
    if not ca.depends_on(expr, v):
        raise fn.fail("symbolic f returned a value that does not depend on its argument (a "
                      "number or numpy computation?); write it with CasADi operations "
                      "(casplan.sym gives link poses), or drop symbolic=True")
    try:
        return ca.Function(f"user_{abs(hash(fn.name))}", [v, p], [expr])
    except RuntimeError as err:
        raise fn.fail("symbolic f uses CasADi symbols other than its argument (and the robot "
                      f"parameters): {err}") from err


class CurvatureBlock:
    """Model-only rows of a symbolic scalar cost: value 0, Jacobian √(max(hᵢᵢ, 0)/2) eᵢ."""

    def __init__(self, diag: ca.Function, cols: np.ndarray, group: int, p_value) -> None:
        self.diag, self.cols, self.p_value = diag, cols, np.asarray(p_value, float)
        k = cols.size
        self.n_rows = k
        self.kinds = np.full(k, int(RowKind.SQUARED), dtype=np.int64)
        self.weights = np.ones(k)
        self.groups = np.full(k, group, dtype=np.int64)
        self.labels = tuple(f"curvature {i}" for i in range(k))
        self.jac_rows = np.arange(k, dtype=np.int64)
        self.jac_cols = cols.copy()

    def evaluate(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        d = np.asarray(self.diag(np.asarray(x, float)[self.cols], self.p_value)).ravel()
        return np.zeros(self.n_rows), np.sqrt(np.maximum(d, 0.0) / 2)


class UserTermsMixin:
    """The Python-term methods of :class:`casplan.Problem` (see the module docstring)."""

    def add_constraint(self, f: Callable, vars: Sequence, kind: str = "eq",
                       jac: Callable | None = None, name: str | None = None, *,
                       symbolic: bool = False, check_jacobian: bool = False):
        """Add a constraint h(v) = 0 (``eq``) or g(v) ≤ 0 (``ineq``), in f's own units.

        In the SQP each row is penalized by μ·|h| or μ·max(0, g), μ raised per term until the
        violation is below ``cnt_tolerance``; Ipopt keeps it as a constraint.

        Args:
            f: v (k,) → (m,) values; or, with ``symbolic``, SX (k, 1) → SX (m, 1).
            vars: The k variables as ``(timestep, dof)`` pairs (dof: an index or a DOF name);
                f receives their values in this order.
            kind: ``eq`` or ``ineq``.
            jac: v → (m, k) ∂f/∂v. Default: central differences, step 6.1e-6·max(1, |vᵢ|)
                (2k calls of f per evaluation).
            name: The term's name in results (default: f's name); must be unique.
            symbolic: f is written with CasADi operations: exact Jacobians from the graph.
            check_jacobian: Compare ``jac`` with central differences at the initial trajectory
                and warn (:class:`~casplan.terms.custom.JacobianMismatchWarning`).

        Returns:
            The term's TermInfo (name, path = caller's file and line, role, type).

        Raises:
            CasplanError: Bad vars, kind or name. UserFunctionError: f raises, returns NaN or
                the wrong number of values (now, at the initial trajectory, or during a solve).
        """
        row_kind = _choice(kind, _CONSTRAINT_KINDS, "kind")
        return self._add_user(f, vars, "constraint", row_kind, 1.0, jac, name, symbolic,
                              check_jacobian)

    def add_err_cost(self, f: Callable, vars: Sequence, penalty: str = "squared",
                     coeff: float | Sequence[float] = 1.0, jac: Callable | None = None,
                     name: str | None = None, *, symbolic: bool = False,
                     check_jacobian: bool = False):
        """Add an error cost Σᵢ cᵢ·φ(rᵢ(v)) with φ = r² (``squared``), |r| (``abs``) or
        max(0, r) (``hinge``); c = ``coeff`` (one value or one per row) [cost per unit of r].

        Arguments as in :meth:`add_constraint`. Squared rows enter the QP by Gauss-Newton
        (2 cJᵀJ), abs and hinge rows through slack variables.
        """
        row_kind = _choice(penalty, _PENALTIES, "penalty")
        return self._add_user(f, vars, "cost", row_kind, coeff, jac, name, symbolic,
                              check_jacobian)

    def add_cost(self, f: Callable, vars: Sequence, grad: Callable | None = None,
                 name: str | None = None, *, symbolic: bool = False,
                 check_jacobian: bool = False):
        """Add a scalar cost c(v) (it may be negative).

        The SQP's model is c₀ + ∇cᵀΔv + ½ Σᵢ max(∂²c/∂vᵢ², 0) Δvᵢ² (the original's diagonal
        Hessian, negatives clipped so the model stays convex). Numerically, ∇c and the diagonal
        come from central differences with step 1.2e-4·max(1, |vᵢ|) (2k calls of f); with
        ``grad``, the diagonal is the central difference of grad; symbolically, both are exact.

        Args:
            f: v (k,) → one value; grad: v → (k,) ∇c. Others as in :meth:`add_constraint`.
        """
        return self._add_user(f, vars, "cost", RowKind.LINEAR, 1.0, grad, name, symbolic,
                              check_jacobian)

    # --- building -----------------------------------------------------------------------

    def _user_name(self, name: str | None, f) -> str:
        taken = {t.name for t in self.terms}
        if name is not None:
            if name in taken:
                raise CasplanError(f"a term named '{name}' already exists; names must be "
                                   "unique (results list terms by name)")
            return str(name)
        base = getattr(f, "__name__", None) or getattr(f, "name", lambda: "user")()
        base = "user" if base == "<lambda>" else base
        out, k = base, 2
        while out in taken:
            out, k = f"{base}_{k}", k + 1
        return out

    def _add_user(self, f, vars, role: str, kind: RowKind, coeff, jac, name, symbolic: bool,
                  check: bool):
        from casplan.problem import TermInfo

        name = self._user_name(name, f)
        path = _caller()
        cols = parse_vars(vars, self.n_steps, self.dofs, name)
        fn = UserFunction(f, name, cols // self.n_dof)
        symbolic = symbolic or isinstance(f, ca.Function)
        group = len(self.terms)
        if symbolic:
            self._symbolic_rows(f, cols, fn, role, kind, coeff, group)
        else:
            self.add_block(self._numeric_block(fn, list(vars), cols, kind, coeff, jac, group,
                                               check))
        info = TermInfo(name, path, role, "casadi" if symbolic else "python")
        self.add_term(info)
        return info

    def _numeric_block(self, fn: UserFunction, vars: list, cols: np.ndarray, kind: RowKind,
                       coeff, jac, group: int, check: bool):
        v0 = self.x_init.reshape(-1)[cols].astype(float)
        y0 = fn.values(v0, 1 if kind == RowKind.LINEAR else None)
        if y0.size == 0:
            raise fn.fail("f returned no values")
        if kind == RowKind.LINEAR:
            block = ScalarCostBlock(fn, cols, group, jac)
            if jac is not None:
                given = block.grad.values(v0, v0.size, "grad")[None, :]
                if check:
                    numeric = central_jacobian(lambda v: fn.values(v, 1), v0)
                    check_jacobian(given, numeric, fn.name, fn.where, vars)
            return block
        block = NumericBlock(fn, cols, y0.size, kind, _weights(coeff, y0.size, fn.name), group,
                             jac)
        if jac is not None:
            given = block.jacobian(v0)
            if check:
                numeric = central_jacobian(lambda v: fn.values(v, y0.size), v0)
                check_jacobian(given, numeric, fn.name, fn.where, vars)
        return block

    def _symbols(self) -> tuple[ca.SX, ca.SX]:
        if not self.symbols:
            raise CasplanError("symbolic terms need a Problem built by casplan.compile")
        return self.symbols

    def _symbolic_rows(self, f, cols: np.ndarray, fn: UserFunction, role: str, kind: RowKind,
                       coeff, group: int) -> None:
        x, p = self._symbols()
        p_value = self.blocks[0].p_value
        F = symbolic_function(f, cols.size, p, fn)
        expr = F(x[[int(c) for c in cols]], p)
        m = int(expr.shape[0])
        if m == 0 or (kind == RowKind.LINEAR and m != 1):
            raise fn.fail(f"symbolic f returned {m} values, expected {1 if m else 'some'}")
        y0 = np.asarray(ca.Function("check", [x, p], [expr])(self.x_init.reshape(-1), p_value))
        if not np.all(np.isfinite(y0)):
            raise fn.fail(f"symbolic f is not finite at the initial trajectory: {y0.ravel()}")
        if role == "constraint" and is_affine(expr, x):
            self._add_linear_user(x, p, expr, p_value, kind, group)
            return
        labels = tuple(f"{fn.where} {i}" for i in range(m))
        self._user_parts.append(RowGroup(group, kind, expr, _weights(coeff, m, fn.name), labels))
        if kind == RowKind.LINEAR:
            v = ca.SX.sym("v", cols.size)
            c = F(v, p)
            diag = ca.Function("curvature", [v, p], [ca.diag(ca.hessian(c, v)[0])])
            self.add_block(CurvatureBlock(diag, cols, group, p_value))
        self._stack = None

    def _add_linear_user(self, x, p, expr, p_value, kind: RowKind, group: int) -> None:
        """An affine symbolic constraint: hard rows l ≤ A x ≤ u, like spec constraints."""
        import scipy.sparse as sp

        from casplan.problem import LinearGroup

        A, b = linear_rows(x, p, expr, p_value)
        m, k = A.shape[0], self.linear_A.shape[0]
        self.linear_A = sp.vstack([self.linear_A, sp.csr_matrix(A)], format="csc")
        self.linear_l = np.concatenate([self.linear_l,
                                        -b if kind == RowKind.EQ else np.full(m, -np.inf)])
        self.linear_u = np.concatenate([self.linear_u, -b])
        self.linear_groups.append(LinearGroup(group, slice(k, k + m), np.full(m, kind)))

    def _flush_user_parts(self) -> None:
        """Rebuild the CasADi block with the symbolic user rows added since the last build."""
        parts = getattr(self, "_user_parts", None)
        if not parts:
            return
        x, p = self._symbols()
        old = self.blocks[0]
        self.blocks[0] = CasadiBlock(x, p, list(old.parts) + parts, old.p_value)
        self._user_parts = []
        self._stack = None


__all__ = ["CurvatureBlock", "UserFunctionError", "UserTermsMixin", "describe_steps"]
