"""Residual row blocks: the interface every block implements, and the compiled CasADi block.

A block has a fixed number of rows, each with a kind, a weight and a group, and a Jacobian whose
structural pattern never changes. A problem stacks its blocks (the smooth CasADi block first,
then collision and Python-function blocks); the SQP sees the stack as one.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum
from typing import Protocol, runtime_checkable

import casadi as ca
import numpy as np

from casplan.sqp.model import RowKind


class BlockSource(str, Enum):
    """Where a block's rows come from: what a back end may do with them."""

    SMOOTH = "smooth"
    """Compiled CasADi expressions (exact Jacobians and Hessians)."""
    COLLISION = "collision"
    """Signed distances from FCL, linearized at each point."""
    PYTHON = "python"
    """Numeric Python functions (differentiated by the user or by central differences)."""
    MODEL = "model"
    """Rows that shape the SQP's convex model only (a scalar cost's clipped curvature): their
    value is always 0; a back end with exact Hessians ignores them."""


@dataclass(frozen=True, eq=False)
class EvalOptions:
    """Per-solve settings of an evaluation; never stored on the problem.

    Attributes:
        parameters: Values of the problem's term parameters (None: their defaults), see
            :mod:`casplan.parameters`.
        max_sweep_step: Largest joint step of a swept collision piece [rad or m]; overrides
            every collision term's ``max_sweep_step`` when smaller (None: the terms' own).
        sweep_reference: (n_steps, n_dof) trajectory on which swept segments count their
            pieces (None: the point evaluated); a solve fixes it to its initial trajectory so
            that the rows are one smooth function of x during the solve.
    """

    parameters: np.ndarray | None = None
    max_sweep_step: float | None = None
    sweep_reference: np.ndarray | None = None


DEFAULT_OPTIONS = EvalOptions()


@runtime_checkable
class RowBlock(Protocol):
    """Rows of residuals r(x) with a fixed Jacobian pattern.

    Attributes:
        source: Where the rows come from (see :class:`BlockSource`).
        n_rows: Number of rows m.
        kinds: (m,) :class:`~casplan.sqp.RowKind` of each row.
        weights: (m,) non-negative coefficients.
        groups: (m,) index of each row's term.
        labels: One label per row (``t=3 x``).
        jac_rows, jac_cols: Row and column of every structural Jacobian entry (fixed).
    """

    source: BlockSource
    n_rows: int
    kinds: np.ndarray
    weights: np.ndarray
    groups: np.ndarray
    labels: tuple[str, ...]
    jac_rows: np.ndarray
    jac_cols: np.ndarray

    def evaluate(self, x: np.ndarray, options: EvalOptions = DEFAULT_OPTIONS
                 ) -> tuple[np.ndarray, np.ndarray]:
        """Residuals (m,) and Jacobian values aligned with (jac_rows, jac_cols) at x."""
        ...


@dataclass(frozen=True)
class RowGroup:
    """Rows of one named term in a block: an expression and how its rows enter the merit."""

    group: int
    kind: RowKind
    expr: ca.SX
    weights: np.ndarray
    labels: tuple[str, ...]


class CasadiBlock:
    """All smooth residuals as one CasADi Function F(x, p) → (r, nonzeros of ∂r/∂x).

    The parameter vector is p = [robot parameters; term parameters]: the robot's joints outside
    the group (fixed for the problem) and the term parameters (per solve, see
    :class:`EvalOptions`).

    Args:
        x: The trajectory symbol (n, 1).
        p: The parameter symbol [robot; term].
        parts: The row groups, stacked in order.
        robot_p: Values of the robot parameters.
        term_p: Default values of the term parameters.
    """

    source = BlockSource.SMOOTH

    def __init__(self, x: ca.SX, p: ca.SX, parts: list[RowGroup], robot_p: np.ndarray,
                 term_p: np.ndarray | None = None) -> None:
        self.parts = tuple(parts)
        exprs = [g.expr for g in parts]
        r = ca.vertcat(*exprs) if exprs else ca.SX(0, 1)
        J = ca.jacobian(r, x) if exprs else ca.SX(0, x.shape[0])
        rows, cols = J.sparsity().get_triplet()
        self.jac_rows = np.asarray(rows, dtype=np.int64)
        self.jac_cols = np.asarray(cols, dtype=np.int64)
        self.function = ca.Function("residuals", [x, p], [r, J.nz[:]], ["x", "p"], ["r", "J"])
        self.n_rows = int(r.shape[0])
        self.kinds = _cat([np.full(g.expr.shape[0], g.kind) for g in parts], np.int64)
        self.weights = _cat([g.weights for g in parts], float)
        self.groups = _cat([np.full(g.expr.shape[0], g.group) for g in parts], np.int64)
        self.labels = tuple(lab for g in parts for lab in g.labels)
        self.robot_p = np.asarray(robot_p, dtype=float)
        term = np.zeros(0) if term_p is None else np.asarray(term_p, dtype=float)
        self.p_value = np.concatenate([self.robot_p, term])

    def parameters(self, options: EvalOptions) -> np.ndarray:
        """The parameter vector p of an evaluation."""
        if options.parameters is None:
            return self.p_value
        return np.concatenate([self.robot_p, options.parameters])

    def evaluate(self, x: np.ndarray, options: EvalOptions = DEFAULT_OPTIONS
                 ) -> tuple[np.ndarray, np.ndarray]:
        """Residuals (n_rows,) and Jacobian nonzeros aligned with (jac_rows, jac_cols)."""
        r, jnz = self.function(x, self.parameters(options))
        return np.asarray(r).ravel(), np.asarray(jnz).ravel()


def linear_rows(x: ca.SX, p: ca.SX, expr: ca.SX, p_value: np.ndarray
                ) -> tuple[object, np.ndarray]:
    """(A, b) of an affine expression r(x) = A x + b, evaluated at the parameters."""
    J = ca.jacobian(expr, x)
    f = ca.Function("affine", [x, p], [J, expr])
    A, b = f(np.zeros(x.shape[0]), p_value)
    return A.sparse(), np.asarray(b).ravel()


def is_affine(expr: ca.SX, x: ca.SX) -> bool:
    """Whether an expression is affine in x (its Jacobian does not depend on x)."""
    return not ca.depends_on(ca.jacobian(expr, x), x)


class BlockStack:
    """Several row blocks seen as one: rows and Jacobian entries concatenated in block order."""

    def __init__(self, blocks: tuple[RowBlock, ...] | list[RowBlock]) -> None:
        self.blocks: tuple[RowBlock, ...] = tuple(blocks)
        offsets = np.cumsum([0] + [b.n_rows for b in self.blocks])
        self.n_rows = int(offsets[-1])
        self.row_offsets = offsets[:-1]
        self.kinds = _cat([b.kinds for b in self.blocks], np.int64)
        self.weights = _cat([b.weights for b in self.blocks], float)
        self.groups = _cat([b.groups for b in self.blocks], np.int64)
        self.labels = tuple(lab for b in self.blocks for lab in b.labels)
        self.jac_rows = _cat([b.jac_rows + off for b, off in zip(self.blocks, self.row_offsets,
                                                                strict=True)], np.int64)
        self.jac_cols = _cat([b.jac_cols for b in self.blocks], np.int64)

    def evaluate(self, x: np.ndarray, options: EvalOptions = DEFAULT_OPTIONS
                 ) -> tuple[np.ndarray, np.ndarray]:
        """Values and Jacobian entries of every block, concatenated."""
        if len(self.blocks) == 1:
            return self.blocks[0].evaluate(x, options)
        out = [b.evaluate(x, options) for b in self.blocks]
        if not out:
            return np.zeros(0), np.zeros(0)
        return np.concatenate([v for v, _ in out]), np.concatenate([j for _, j in out])


def _cat(parts: list[np.ndarray], dtype: type) -> np.ndarray:
    arrays: list[np.ndarray] = [np.asarray(p, dtype=dtype) for p in parts]
    return np.concatenate(arrays) if arrays else np.zeros(0, dtype=dtype)
