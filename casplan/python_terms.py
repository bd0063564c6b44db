"""Terms written in Python, added to a problem while it is built (``ProblemBuilder.add_*``).

Three ways to write f, all over a list of ``(timestep, dof)`` variables:

1. **numerical** — a Python function of a numpy vector; casplan differentiates it by central
   differences (:data:`casplan.terms.python_numeric.FD_STEP`).
2. **analytic** — the same with ``jac`` (or ``grad``): casplan uses it, and
   ``check_jacobian=True`` compares it with central differences at the initial trajectory.
3. **symbolic** — ``symbolic=True`` (or f a ``casadi.Function``): f is called once with a CasADi
   SX vector (:mod:`casplan.terms.python_symbolic`); the rows join the compiled CasADi block.

Each term is named (default: f's name) and listed in results and violations under that name,
with the caller's file and line as its path.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np

from casplan.assembly import RowsBuilder, TermInfo
from casplan.blocks import RowBlock
from casplan.errors import CasplanError
from casplan.sqp.model import RowKind
from casplan.terms.python_numeric import (
    NumericBlock,
    ScalarCostBlock,
    UserFunction,
    central_jacobian,
    check_jacobian,
    parse_vars,
)
from casplan.terms.python_symbolic import CurvatureBlock, symbolic_function

CONSTRAINT_KINDS = {"eq": RowKind.EQ, "ineq": RowKind.INEQ}
PENALTIES = {"squared": RowKind.SQUARED, "abs": RowKind.ABS, "hinge": RowKind.HINGE}


@dataclass(frozen=True)
class PythonTerm:
    """What the user asked for: f over ``vars``, its role, row kind and options."""

    f: Callable | ca.Function
    vars: Sequence
    role: str
    kind: RowKind
    coeff: float | Sequence[float] = 1.0
    jac: Callable | None = None
    name: str | None = None
    symbolic: bool = False
    check: bool = False


@dataclass(frozen=True)
class BuildTarget:
    """Where a Python term's rows go, and what it is checked against."""

    rows: RowsBuilder
    x_init: np.ndarray
    """(n_steps, n_dof) initial trajectory: f is evaluated there once, to check it."""
    dofs: tuple[str, ...]
    robot_p: np.ndarray
    """Values of the robot parameters (joints outside the group)."""
    robot_p_symbol: ca.SX


def choice(value: str, table: dict[str, RowKind], what: str) -> RowKind:
    """The RowKind named ``value`` (case-insensitive), or a CasplanError listing the options."""
    kind = table.get(str(value).lower())
    if kind is None:
        raise CasplanError(f"{what} must be one of {', '.join(table)}, got {value!r}")
    return kind


def caller_path() -> str:
    """``python:<file>:<line>`` of the first frame outside the casplan package."""
    root = os.path.dirname(os.path.abspath(__file__)) + os.sep  # the casplan package
    frame = sys._getframe(1)
    while frame is not None and frame.f_code.co_filename.startswith(root):
        frame = frame.f_back  # type: ignore[assignment]
    if frame is None:
        return "python"
    path = frame.f_code.co_filename
    try:
        rel = os.path.relpath(path)
        path = rel if not rel.startswith("..") else path
    except ValueError:
        pass
    return f"python:{path}:{frame.f_lineno}"


def row_weights(coeff: float | Sequence[float], m: int, name: str) -> np.ndarray:
    """One coefficient per value of f (one value expands), finite and ≥ 0."""
    w = np.asarray(coeff, dtype=float).reshape(-1)
    if w.size == 1:
        w = np.full(m, w[0])
    if w.size != m or not np.all(np.isfinite(w)) or np.any(w < 0):
        raise CasplanError(f"term '{name}': coeff must be one or {m} finite values ≥ 0 (one per "
                           f"value of f), got {np.asarray(coeff).tolist()}")
    return w


def unique_name(name: str | None, f: object, taken: set[str]) -> str:
    """The term's name: the given one (which must be new), else f's name made unique."""
    if name is not None:
        if name in taken:
            raise CasplanError(f"a term named '{name}' already exists; names must be unique "
                               "(results list terms by name)")
        return str(name)
    base = f.name() if isinstance(f, ca.Function) else getattr(f, "__name__", "user")
    base = "user" if base == "<lambda>" else base
    out, k = base, 2
    while out in taken:
        out, k = f"{base}_{k}", k + 1
    return out


def add_python_term(target: BuildTarget, term: PythonTerm, path: str) -> TermInfo:
    """Add a Python term's rows to ``target`` (see the module docstring).

    Raises:
        CasplanError: Bad vars, kind, coeff or name. UserFunctionError: f raises, returns NaN
            or the wrong number of values at the initial trajectory.
    """
    rows = target.rows
    name = unique_name(term.name, term.f, {t.name for t in rows.terms})
    n_steps, n_dof = target.x_init.shape
    cols = parse_vars(term.vars, n_steps, target.dofs, name)
    fn = UserFunction(term.f, name, cols // n_dof)
    symbolic = term.symbolic or isinstance(term.f, ca.Function)
    info = TermInfo(name, path, term.role, "casadi" if symbolic else "python")
    if symbolic:
        _check_symbolic_rows(target, term, cols, fn)
        group = rows.add_group(info)
        _add_symbolic_rows(target, term, cols, fn, group)
    else:
        block = _numeric_block(target, term, cols, fn, len(rows.terms))
        rows.add_group(info)
        rows.add_block(block)
    return info


def _numeric_block(target: BuildTarget, term: PythonTerm, cols: np.ndarray, fn: UserFunction,
                   group: int) -> RowBlock:
    v0 = target.x_init.reshape(-1)[cols].astype(float)
    scalar = term.kind == RowKind.LINEAR
    y0 = fn.values(v0, 1 if scalar else None)
    if y0.size == 0:
        raise fn.fail("f returned no values")
    block: RowBlock
    if scalar:
        block = ScalarCostBlock(fn, cols, group, term.jac)
        if term.jac is not None:
            given = fn.sibling(term.jac).values(v0, v0.size, "grad")[None, :]
            if term.check:
                numeric = central_jacobian(lambda v: fn.values(v, 1), v0)
                check_jacobian(given, numeric, fn.name, fn.where, list(term.vars))
        return block
    weights = row_weights(term.coeff, y0.size, fn.name)
    numeric_block = NumericBlock(fn, cols, y0.size, term.kind, weights, group, term.jac)
    if term.jac is not None:
        given = numeric_block.jacobian(v0)
        if term.check:
            numeric = central_jacobian(lambda v: fn.values(v, y0.size), v0)
            check_jacobian(given, numeric, fn.name, fn.where, list(term.vars))
    return numeric_block


def _symbolic_expr(target: BuildTarget, term: PythonTerm, cols: np.ndarray, fn: UserFunction
                   ) -> tuple[ca.Function, ca.SX]:
    p = target.robot_p_symbol
    F = symbolic_function(term.f, cols.size, p, fn)
    return F, F(target.rows.x[[int(c) for c in cols]], p)


def _check_symbolic_rows(target: BuildTarget, term: PythonTerm, cols: np.ndarray,
                         fn: UserFunction) -> None:
    x, p = target.rows.x, target.robot_p_symbol
    _, expr = _symbolic_expr(target, term, cols, fn)
    m = int(expr.shape[0])
    if m == 0 or (term.kind == RowKind.LINEAR and m != 1):
        raise fn.fail(f"symbolic f returned {m} values, expected {1 if m else 'some'}")
    y0 = np.asarray(ca.Function("check", [x, p], [expr])(target.x_init.reshape(-1),
                                                          target.robot_p))
    if not np.all(np.isfinite(y0)):
        raise fn.fail(f"symbolic f is not finite at the initial trajectory: {y0.ravel()}")


def _add_symbolic_rows(target: BuildTarget, term: PythonTerm, cols: np.ndarray,
                       fn: UserFunction, group: int) -> None:
    F, expr = _symbolic_expr(target, term, cols, fn)
    m = int(expr.shape[0])
    labels = tuple(f"{fn.where} {i}" for i in range(m))
    target.rows.add_residual(group, term.kind, expr, row_weights(term.coeff, m, fn.name), labels)
    if term.kind == RowKind.LINEAR:
        v = ca.SX.sym("v", cols.size)
        c = F(v, target.robot_p_symbol)
        diag = ca.Function("curvature", [v, target.robot_p_symbol],
                           [ca.diag(ca.hessian(c, v)[0])])
        target.rows.add_block(CurvatureBlock(diag, cols, group, target.robot_p))
