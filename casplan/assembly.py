"""Assembling a problem's rows while its terms are built: named groups, smooth residual groups,
hard linear rows, the collision blocks' deferred construction, bounds and fixed waypoints."""

from __future__ import annotations

from dataclasses import dataclass
from types import SimpleNamespace

import casadi as ca
import numpy as np
import scipy.sparse as sp

from casplan.blocks import RowGroup, is_affine, linear_rows
from casplan.errors import SpecError
from casplan.spec import ProblemSpec, TermSpec
from casplan.spec.expand import expand_params
from casplan.sqp.model import RowKind
from casplan.terms import BuildContext, Residual, lookup


@dataclass(frozen=True)
class TermInfo:
    """A named group of rows: a spec term or a part the compiler adds."""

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


def term_kind(role: str, sense: str, penalty: str) -> RowKind:
    if role == "constraint":
        return RowKind.EQ if sense == "eq" else RowKind.INEQ
    if sense == "ineq":
        return RowKind.HINGE
    return {"squared": RowKind.SQUARED, "abs": RowKind.ABS, "hinge": RowKind.HINGE}[penalty]


def unique_names(terms: tuple[TermSpec, ...]) -> list[str]:
    seen: dict[str, int] = {}
    for t in terms:
        seen[t.name] = seen.get(t.name, 0) + 1
    return [t.name if seen[t.name] == 1 else f"{t.name} ({t.path})" for t in terms]


class RowsBuilder:
    """Collects row groups (smooth) and linear rows while terms are built."""

    def __init__(self, x: ca.SX, p: ca.SX, p_value: np.ndarray) -> None:
        self.x, self.p, self.p_value = x, p, p_value
        self.terms: list[TermInfo] = []
        self.parts: list[RowGroup] = []
        self.lin_A: list[sp.csr_matrix] = []
        self.lin_l: list[np.ndarray] = []
        self.lin_u: list[np.ndarray] = []
        self.lin_groups: list[LinearGroup] = []
        self.n_lin = 0
        self.pending: list[tuple[int, RowKind, object]] = []

    def add(self, info: TermInfo, residuals: list, penalty: str) -> None:
        group = len(self.terms)
        self.terms.append(info)
        for res in residuals:
            if hasattr(res, "make_block"):  # rows computed outside the graph (collision)
                self.pending.append((group, term_kind(info.role, "ineq", penalty), res))
                continue
            kind = term_kind(info.role, res.sense, penalty)
            if info.role == "constraint" and is_affine(res.expr, self.x):
                self._add_linear(group, kind, res)
            else:
                self.parts.append(RowGroup(group, kind, res.expr, res.weights, res.labels))

    def _add_linear(self, group: int, kind: RowKind, res: Residual) -> None:
        A, b = linear_rows(self.x, self.p, res.expr, self.p_value)
        m = A.shape[0]
        self.lin_A.append(sp.csr_matrix(A))
        self.lin_l.append(-b if kind == RowKind.EQ else np.full(m, -np.inf))
        self.lin_u.append(-b)
        self.lin_groups.append(
            LinearGroup(group, slice(self.n_lin, self.n_lin + m), np.full(m, kind))
        )
        self.n_lin += m

    def linear(self, n: int):
        if not self.lin_A:
            return sp.csc_matrix((0, n)), np.zeros(0), np.zeros(0)
        return (
            sp.vstack(self.lin_A, format="csc"),
            np.concatenate(self.lin_l),
            np.concatenate(self.lin_u),
        )


def build_term(term: TermSpec, ctx: BuildContext, manip: str) -> list[Residual]:
    expanded = expand_params(term.params, f"{term.path}.params", ctx.n_dof, manip, ctx.n_steps)
    term_type = lookup(term.type, term.role, term.path)  # type: ignore[arg-type]
    return term_type.build(SimpleNamespace(**expanded), ctx)


def dofs_fixed_residual(spec: ProblemSpec, ctx: BuildContext) -> list[Residual]:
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


def fixed_steps(lower, upper, A, l, u, n_steps: int, n_dof: int) -> frozenset[int]:
    """Waypoints whose every DOF is pinned: by equal bounds or a one-variable linear equality."""
    pinned = lower == upper
    A = sp.csr_matrix(A)
    single = np.diff(A.indptr) == 1
    equal = single & (l == u)
    pinned[A.indices[A.indptr[:-1][equal]]] = True
    per_step = pinned.reshape(n_steps, n_dof).all(axis=1)
    return frozenset(int(t) for t in np.flatnonzero(per_step))


def variable_bounds(kin, start, n_steps: int, start_fixed: bool) -> tuple[np.ndarray, np.ndarray]:
    lower, upper = np.tile(kin.lower, n_steps), np.tile(kin.upper, n_steps)
    if start_fixed:
        n = start.size
        lower[:n] = upper[:n] = start
    return lower, upper
