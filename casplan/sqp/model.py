"""The narrow interface through which the SQP sees a problem.

The SQP knows nothing of robots, terms or collision. A problem is: variable bounds, hard linear
constraints, and residual rows r(x) whose Jacobian has a fixed sparsity pattern. Each row has a
kind (how it enters the merit), a weight, and the index of the named group (term) it belongs to.

Merit of the rows, with μ_g the penalty of constraint group g:

    Σ_squared w r² + Σ_abs w |r| + Σ_hinge w max(0, r) + Σ_eq μ w |r| + Σ_ineq μ w max(0, r)
    + Σ_linear w r

A ``linear`` row is a scalar cost c(x) itself (it may be negative); its model is c₀ + gᵀΔx. Its
curvature, when known, comes as squared rows whose value is always 0 and whose Jacobian row is
√(h/2)·eᵢ: they add ½ h Δxᵢ² to the model and nothing to the exact merit (the original's
diagonal Hessian of a scalar cost, negatives clipped to 0, so the model stays convex).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum
from typing import Protocol

import numpy as np
import scipy.sparse as sp


class RowKind(IntEnum):
    """How a residual row enters the merit."""

    SQUARED = 0
    ABS = 1
    HINGE = 2
    EQ = 3
    INEQ = 4
    LINEAR = 5


@dataclass(frozen=True)
class RowInfo:
    """Per-row metadata of a problem's residuals.

    Attributes:
        kinds: (m,) RowKind values.
        weights: (m,) non-negative coefficients.
        groups: (m,) index into ``group_names`` of each row's term.
        group_names: Name of every group (term), as the user wrote it.
        group_is_constraint: (n_groups,) whether a group is a constraint (has a penalty μ).
        labels: One label per row (``t=3 x``), for messages; may be empty.
    """

    kinds: np.ndarray
    weights: np.ndarray
    groups: np.ndarray
    group_names: tuple[str, ...]
    group_is_constraint: np.ndarray
    labels: tuple[str, ...] = ()

    def describe_row(self, row: int) -> str:
        """``term 'name' (label)`` of a row, for messages."""
        name = self.group_names[int(self.groups[row])]
        label = f" ({self.labels[row]})" if row < len(self.labels) else ""
        return f"term '{name}'{label}"

    @property
    def n_rows(self) -> int:
        return int(self.kinds.shape[0])


class NLProblem(Protocol):
    """What :class:`casplan.sqp.SQP` needs from a problem."""

    n_vars: int
    lower: np.ndarray
    """(n,) variable lower bounds (−inf allowed)."""
    upper: np.ndarray
    """(n,) variable upper bounds (+inf allowed)."""
    linear_A: sp.csc_matrix
    """(k, n) hard linear constraints l ≤ A x ≤ u, kept exactly in every QP."""
    linear_l: np.ndarray
    linear_u: np.ndarray
    rows: RowInfo
    jac_rows: np.ndarray
    """Row index of every structural Jacobian entry (fixed for the problem's life)."""
    jac_cols: np.ndarray
    """Column index of every structural Jacobian entry."""

    def evaluate(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Residuals (m,) and Jacobian values aligned with (jac_rows, jac_cols) at x."""
        ...


def row_penalties(values: np.ndarray, rows: RowInfo, mu: np.ndarray) -> np.ndarray:
    """Each row's contribution to the merit (see the module docstring)."""
    kinds = rows.kinds
    w = rows.weights * np.where(np.isin(kinds, (RowKind.EQ, RowKind.INEQ)), mu[rows.groups], 1.0)
    out = np.abs(values)
    out = np.where(kinds == RowKind.SQUARED, values * values, out)
    out = np.where((kinds == RowKind.HINGE) | (kinds == RowKind.INEQ), np.maximum(values, 0), out)
    out = np.where(kinds == RowKind.LINEAR, values, out)
    return w * out


def row_violations(values: np.ndarray, rows: RowInfo) -> np.ndarray:
    """Constraint violation of each row in natural units (0 for cost rows)."""
    kinds = rows.kinds
    out = np.zeros_like(values)
    out = np.where(kinds == RowKind.EQ, np.abs(values), out)
    return np.where(kinds == RowKind.INEQ, np.maximum(values, 0.0), out)


def group_max(per_row: np.ndarray, rows: RowInfo) -> np.ndarray:
    """Largest value of each group (0 for empty groups)."""
    out = np.zeros(len(rows.group_names))
    np.maximum.at(out, rows.groups, per_row)
    return out


def group_sum(per_row: np.ndarray, rows: RowInfo) -> np.ndarray:
    """Sum of each group."""
    return np.bincount(rows.groups, weights=per_row, minlength=len(rows.group_names))
