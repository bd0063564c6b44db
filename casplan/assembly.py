"""Assembling a problem's rows while its terms are built: named groups, smooth residual groups,
hard linear rows, blocks computed outside the graph, bounds and fixed waypoints.

:class:`RowsBuilder` is the one place rows are appended — spec terms and Python terms alike
(through :class:`casplan.building.ProblemBuilder`).
"""

from __future__ import annotations

from dataclasses import dataclass
from types import SimpleNamespace

import casadi as ca
import numpy as np
import scipy.sparse as sp

from casplan.blocks import RowBlock, RowGroup, is_affine, linear_rows
from casplan.errors import SpecError
from casplan.spec import ProblemSpec, TermSpec
from casplan.spec.expand import expand_params
from casplan.sqp.model import RowKind
from casplan.terms import BuildContext, ExternalTerm, Residual, TermOutput, lookup


@dataclass(frozen=True)
class TermInfo:
    """A named group of rows: a spec term or a part the builder adds.

    Attributes:
        name: Its name in results (unique in a problem).
        path: Where it came from: a spec path (``costs[1]``) or ``python:<file>:<line>``.
        role: ``cost`` or ``constraint``.
        type: The spec type, ``python`` / ``casadi`` for Python terms, ``dofs_fixed``.
    """

    name: str
    path: str
    role: str
    type: str


@dataclass(frozen=True)
class LinearGroup:
    """Hard linear rows of one term: rows ``rows`` of the linear constraint matrix."""

    group: int
    rows: slice
    kinds: np.ndarray


@dataclass(frozen=True)
class LinearRows:
    """Hard linear constraints l ≤ A x ≤ u, kept exactly in every QP, by term."""

    A: sp.csc_matrix
    l: np.ndarray
    u: np.ndarray
    groups: tuple[LinearGroup, ...]


def term_kind(role: str, sense: str, penalty: str) -> RowKind:
    """The RowKind of a residual: constraint sense, or the cost's penalty (ineq → hinge)."""
    if role == "constraint":
        return RowKind.EQ if sense == "eq" else RowKind.INEQ
    if sense == "ineq":
        return RowKind.HINGE
    return {"squared": RowKind.SQUARED, "abs": RowKind.ABS, "hinge": RowKind.HINGE}[penalty]


def unique_names(terms: tuple[TermSpec, ...]) -> list[str]:
    """Names of spec terms, with the spec path appended to names that occur twice."""
    seen: dict[str, int] = {}
    for t in terms:
        seen[t.name] = seen.get(t.name, 0) + 1
    return [t.name if seen[t.name] == 1 else f"{t.name} ({t.path})" for t in terms]


class RowsBuilder:
    """Collects named groups, smooth row groups, hard linear rows and row blocks.

    Args:
        x: The trajectory symbol.
        p: The parameter symbol [robot parameters; term parameters].
        p_value: Its default values.
        n_robot_p: How many of p's entries are robot parameters (the rest are term parameters:
            a constraint that depends on them stays a smooth row, so a solve can change them).
    """

    def __init__(self, x: ca.SX, p: ca.SX, p_value: np.ndarray, n_robot_p: int) -> None:
        self.x, self.p, self.p_value = x, p, np.asarray(p_value, float)
        self._term_p = p[n_robot_p:]
        self.terms: list[TermInfo] = []
        self.parts: list[RowGroup] = []
        self.blocks: list[RowBlock] = []
        self.external: list[tuple[int, RowKind, ExternalTerm]] = []
        self._lin_A: list[sp.csr_matrix] = []
        self._lin_l: list[np.ndarray] = []
        self._lin_u: list[np.ndarray] = []
        self._lin_groups: list[LinearGroup] = []
        self._n_lin = 0

    def add_group(self, info: TermInfo) -> int:
        """Register a named group; returns its id."""
        self.terms.append(info)
        return len(self.terms) - 1

    def add_term(self, info: TermInfo, outputs: list[TermOutput], penalty: str) -> int:
        """A term's builder outputs: smooth residuals (linear rows when an affine constraint)
        and external terms (their blocks are made by :meth:`external_blocks`)."""
        group = self.add_group(info)
        for out in outputs:
            if isinstance(out, Residual):
                self.add_residual(group, term_kind(info.role, out.sense, penalty), out.expr,
                                  out.weights, out.labels)
            else:
                self.external.append((group, term_kind(info.role, "ineq", penalty), out))
        return group

    def add_residual(self, group: int, kind: RowKind, expr: ca.SX, weights: np.ndarray,
                     labels: tuple[str, ...]) -> None:
        """Smooth rows of a group; a constraint affine in x (and free of term parameters)
        becomes hard linear rows."""
        constraint = kind in (RowKind.EQ, RowKind.INEQ)
        if constraint and is_affine(expr, self.x) and not ca.depends_on(expr, self._term_p):
            self._add_linear(group, kind, expr)
        else:
            self.parts.append(RowGroup(group, kind, expr, np.asarray(weights, float), labels))

    def add_block(self, block: RowBlock) -> None:
        """A block of rows computed outside the graph (its groups already added)."""
        self.blocks.append(block)

    def _add_linear(self, group: int, kind: RowKind, expr: ca.SX) -> None:
        A, b = linear_rows(self.x, self.p, expr, self.p_value)
        m = int(expr.shape[0])
        self._lin_A.append(sp.csr_matrix(A))
        self._lin_l.append(-b if kind == RowKind.EQ else np.full(m, -np.inf))
        self._lin_u.append(-b)
        self._lin_groups.append(
            LinearGroup(group, slice(self._n_lin, self._n_lin + m), np.full(m, kind))
        )
        self._n_lin += m

    def linear(self, n: int) -> LinearRows:
        """The hard linear rows collected so far."""
        if not self._lin_A:
            return LinearRows(sp.csc_matrix((0, n)), np.zeros(0), np.zeros(0), ())
        return LinearRows(sp.vstack(self._lin_A, format="csc"), np.concatenate(self._lin_l),
                          np.concatenate(self._lin_u), tuple(self._lin_groups))

    def external_blocks(self, fixed: frozenset[int]) -> list[RowBlock]:
        """The blocks of the external terms, now that the fixed waypoints are known."""
        return [ext.make_block(group, kind, fixed) for group, kind, ext in self.external]


def build_term(term: TermSpec, ctx: BuildContext, manip: str) -> list[TermOutput]:
    """A spec term's builder outputs, its parameters expanded to the robot."""
    expanded = expand_params(term.params, f"{term.path}.params", ctx.n_dof, manip, ctx.n_steps)
    term_type = lookup(term.type, term.role, term.path)  # type: ignore[arg-type]
    return term_type.build(SimpleNamespace(**expanded), ctx)


def dofs_fixed_residual(spec: ProblemSpec, ctx: BuildContext) -> list[TermOutput]:
    """``basic_info.dofs_fixed``: x[t, j] − x[0, j] = 0 for t ≥ 1."""
    cols = spec.raw.basic_info.dofs_fixed
    for k, j in enumerate(cols):
        if not 0 <= j < ctx.n_dof:
            raise SpecError(
                f"basic_info.dofs_fixed[{k}]",
                f"DOF index {j} out of range: expected 0..{ctx.n_dof - 1}",
            )
    rows = [ctx.q(t)[j] - ctx.q(0)[j] for t in range(1, ctx.n_steps) for j in cols]
    if not rows:
        return []
    labels = tuple(f"t={t} {ctx.dofs[j]}" for t in range(1, ctx.n_steps) for j in cols)
    return [Residual(ca.vertcat(*rows), np.ones(len(rows)), "eq", labels)]


def fixed_steps(lower: np.ndarray, upper: np.ndarray, linear: LinearRows, n_steps: int,
                n_dof: int) -> frozenset[int]:
    """Waypoints whose every DOF is pinned: by equal bounds or a one-variable linear equality."""
    pinned = lower == upper
    A = sp.csr_matrix(linear.A)
    single = np.diff(A.indptr) == 1
    equal = single & (linear.l == linear.u)
    pinned[A.indices[A.indptr[:-1][equal]]] = True
    per_step = pinned.reshape(n_steps, n_dof).all(axis=1)
    return frozenset(int(t) for t in np.flatnonzero(per_step))


def variable_bounds(lower_dof: np.ndarray, upper_dof: np.ndarray, start: np.ndarray,
                    n_steps: int, start_fixed: bool) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) of every variable: joint limits, the start pinned when fixed."""
    lower, upper = np.tile(lower_dof, n_steps), np.tile(upper_dof, n_steps)
    if start_fixed:
        n = start.size
        lower[:n] = upper[:n] = start
    return lower, upper
