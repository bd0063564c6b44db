"""Residual row blocks: the compiled CasADi block of all smooth terms.

A block has a fixed number of rows, each with a kind, a weight and a group, and a Jacobian whose
structural pattern never changes. The problem stacks its blocks; collision and user-function
blocks (fixed-size slots) join the same list.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from casplan.sqp.model import RowKind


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

    Args:
        x: The trajectory symbol (n, 1).
        p: The parameter symbol.
        parts: The row groups, stacked in order.
        p_value: Numeric parameter values used at evaluation.
    """

    def __init__(self, x: ca.SX, p: ca.SX, parts: list[RowGroup], p_value: np.ndarray) -> None:
        self.parts = parts
        exprs = [g.expr for g in parts]
        r = ca.vertcat(*exprs) if exprs else ca.SX(0, 1)
        J = ca.jacobian(r, x) if exprs else ca.SX(0, x.shape[0])
        rows, cols = J.sparsity().get_triplet()
        self.jac_rows = np.asarray(rows, dtype=np.int64)
        self.jac_cols = np.asarray(cols, dtype=np.int64)
        self.function = ca.Function("residuals", [x, p], [r, J.nz[:]], ["x", "p"], ["r", "J"])
        self.n_rows = int(r.shape[0])
        self.kinds = np.concatenate([np.full(g.expr.shape[0], g.kind) for g in parts] or [[]])
        self.weights = np.concatenate([g.weights for g in parts] or [[]])
        self.groups = np.concatenate([np.full(g.expr.shape[0], g.group) for g in parts] or [[]])
        self.labels = tuple(lab for g in parts for lab in g.labels)
        self.p_value = np.asarray(p_value, dtype=float)

    def evaluate(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Residuals (n_rows,) and Jacobian nonzeros aligned with (jac_rows, jac_cols)."""
        r, jnz = self.function(x, self.p_value)
        return np.asarray(r).ravel(), np.asarray(jnz).ravel()


def linear_rows(x: ca.SX, p: ca.SX, expr: ca.SX, p_value: np.ndarray):
    """(A, b) of an affine expression r(x) = A x + b, evaluated at the parameters."""
    J = ca.jacobian(expr, x)
    f = ca.Function("affine", [x, p], [J, expr])
    A, b = f(np.zeros(x.shape[0]), p_value)
    return A.sparse(), np.asarray(b).ravel()


def is_affine(expr: ca.SX, x: ca.SX) -> bool:
    """Whether an expression is affine in x (its Jacobian does not depend on x)."""
    return not ca.depends_on(ca.jacobian(expr, x), x)


class BlockStack:
    """Several row blocks seen as one: rows and Jacobian entries concatenated in block order.

    Every block has ``n_rows``, ``kinds``, ``weights``, ``groups``, ``labels``, ``jac_rows``,
    ``jac_cols`` (fixed for its life) and ``evaluate(x) -> (values, jac_values)``.
    """

    def __init__(self, blocks: list) -> None:
        self.blocks = list(blocks)
        offsets = np.cumsum([0] + [b.n_rows for b in self.blocks])
        self.n_rows = int(offsets[-1])
        self.row_offsets = offsets[:-1]

        def cat(name: str, dtype) -> np.ndarray:
            parts = [np.asarray(getattr(b, name), dtype=dtype) for b in self.blocks]
            return np.concatenate(parts) if parts else np.zeros(0, dtype=dtype)

        self.kinds, self.weights, self.groups = (
            cat("kinds", np.int64),
            cat("weights", float),
            cat("groups", np.int64),
        )
        self.labels = tuple(lab for b in self.blocks for lab in b.labels)
        self.jac_rows = np.concatenate(
            [b.jac_rows + off for b, off in zip(self.blocks, self.row_offsets, strict=True)]
            or [np.zeros(0, dtype=np.int64)]
        )
        self.jac_cols = cat("jac_cols", np.int64)

    def evaluate(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Values and Jacobian entries of every block, concatenated."""
        if len(self.blocks) == 1:
            return self.blocks[0].evaluate(x)
        out = [b.evaluate(x) for b in self.blocks]
        if not out:
            return np.zeros(0), np.zeros(0)
        return np.concatenate([v for v, _ in out]), np.concatenate([j for _, j in out])
