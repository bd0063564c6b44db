"""The NLP of a problem for Ipopt: smooth rows in the graph, the others by callback or frozen.

The rows enter one NLP over z = [x, t, h] (t, h ≥ 0 are slacks):

    min  Σ_sq w r² + Σ_linear w r + Σ_abs w t + Σ_hinge w h
    s.t. r_eq = 0,  r_ineq ≤ 0,  −t ≤ r_abs ≤ t,  r_hinge ≤ h,  l ≤ A x ≤ u,  lower ≤ x ≤ upper

Where each block's rows come from is said by its :class:`~casplan.blocks.BlockSource`:
``smooth`` rows are the compiled CasADi block, called inside the graph (its parameters are NLP
parameters, so a solve may change term parameters); ``model`` rows (a scalar cost's clipped
curvature, for the SQP's model) are 0 here, since Ipopt has the exact Hessian; ``python`` and
``collision`` rows come by callback or frozen at a point (see :mod:`casplan.nlp`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

from casplan.blocks import BlockSource, BlockStack, CasadiBlock, EvalOptions, RowBlock
from casplan.errors import SpecError
from casplan.nlp.callbacks import ExternalRows
from casplan.sqp.model import RowInfo, RowKind

if TYPE_CHECKING:
    from casplan.problem import Problem

DEFAULT_OPTIONS = {"print_level": 0, "sb": "yes", "tol": 1e-6, "max_iter": 1000}
"""Ipopt options casplan sets unless the spec's ``solver.ipopt`` says otherwise."""
CASPLAN_OPTIONS = {"external": "auto", "step_tol": 1e-4, "max_rounds": 50, "box": 0.2,
                   "common_subexpressions": False}
"""casplan's own keys in ``solver.ipopt`` (not passed to Ipopt): see :mod:`casplan.nlp`."""
EXTERNAL_MODES = ("auto", "callback", "linearize")
Symbolic = Any
"""An SX or an MX expression: the formulation is pure SX when every row is in the graph (or
frozen), MX when callbacks join it — the same code builds both, so it is typed loosely."""


def split_options(options: dict) -> tuple[dict, dict]:
    """(Ipopt options with casplan's defaults, casplan's own keys) from ``solver.ipopt``."""
    ours = {k: options.get(k, v) for k, v in CASPLAN_OPTIONS.items()}
    if ours["external"] not in EXTERNAL_MODES:
        raise SpecError("solver.ipopt.external",
                        f"expected 'auto', 'callback' or 'linearize', got {ours['external']!r}")
    ipopt = {**DEFAULT_OPTIONS, **{k: v for k, v in options.items() if k not in CASPLAN_OPTIONS}}
    if not isinstance(ours["common_subexpressions"], bool):
        raise SpecError("solver.ipopt.common_subexpressions",
                        f"expected true or false, got {ours['common_subexpressions']!r}")
    for key in ("step_tol", "max_rounds", "box"):
        value = ours[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)) or value <= 0:
            raise SpecError(f"solver.ipopt.{key}", f"expected a positive number, got {value!r}")
    return ipopt, ours


def linearized(block: RowBlock, external: str) -> bool:
    """Whether an outside-the-graph block is frozen at a point (else it comes by callback):
    ``auto`` freezes collision rows and calls Python functions back."""
    return external == "linearize" or (external == "auto" and
                                       block.source == BlockSource.COLLISION)


class Formulation:
    """The NLP of a problem (see the module docstring) with its bounds, built once.

    Args:
        problem: The problem.
        rows: Its rows' kinds and weights (a view's: weights may be scaled per group).
        external: ``auto``, ``callback`` or ``linearize`` (see :func:`linearized`).
        common_subexpressions: Merge the repeated subexpressions of the objective and the
            constraints (``casadi.cse``: the same link poses of one waypoint in several terms)
            before Ipopt differentiates them — slower to build, faster to evaluate (a pure-SX
            NLP; one with callbacks is kept as it is).
    """

    def __init__(self, problem: Problem, rows: RowInfo, external: str,
                 common_subexpressions: bool = False) -> None:
        self.common_subexpressions = common_subexpressions
        self.problem = problem
        stack = problem.stack
        smooth = stack.blocks[0]
        if not isinstance(smooth, CasadiBlock):
            raise TypeError("the first block of a problem must be its CasADi block")
        self.smooth = smooth
        outside = [b for b in stack.blocks[1:] if b.source in (BlockSource.PYTHON,
                                                               BlockSource.COLLISION)]
        self.cb_blocks = [b for b in outside if not linearized(b, external)]
        self.lin_blocks = [b for b in outside if linearized(b, external)]
        self.symbolic = not self.cb_blocks
        X: Any = ca.SX if self.symbolic else ca.MX  # see Symbolic
        self.n = problem.n_vars
        self.x: Symbolic = X.sym("x", self.n)
        self.p_smooth: Symbolic = X.sym("p", smooth.p_value.size)
        self.lin_param: Symbolic = X.sym("lin", 0)
        r_cb = self._callback_rows() if self.cb_blocks else None
        r_lin = self._linearized_rows(X, stack) if self.lin_blocks else None
        parts, offsets = [self._smooth_rows()], {True: 0, False: 0}
        for block in stack.blocks[1:]:
            if block.source == BlockSource.MODEL:
                parts.append(X.zeros(block.n_rows, 1))
                continue
            lin = linearized(block, external)
            source = r_lin if lin else r_cb
            assert source is not None
            parts.append(source[offsets[lin] : offsets[lin] + block.n_rows])
            offsets[lin] += block.n_rows
        self._rows(ca.vertcat(*parts), rows)

    def _smooth_rows(self) -> Symbolic:
        """r(x) of the CasADi block: inlined (SX), or one SX Function of r alone (MX), so that
        CasADi does not differentiate the block's Jacobian output too."""
        if self.symbolic:
            return self.smooth.function(self.x, self.p_smooth)[0]
        xs, ps = ca.SX.sym("x", self.n), ca.SX.sym("p", self.smooth.p_value.size)
        rows = ca.Function("smooth_rows", [xs, ps], [self.smooth.function(xs, ps)[0]])
        return rows(self.x, self.p_smooth)

    def _callback_rows(self) -> Symbolic:
        self.callback = ExternalRows(BlockStack(self.cb_blocks), self.n)
        return self.callback(self.x)

    def _linearized_rows(self, X: Any, stack: BlockStack) -> Symbolic:
        """c + J x with c and J's nonzeros as NLP parameters; index maps into the stack."""
        ext = self.ext = BlockStack(self.lin_blocks)
        pattern = ca.Sparsity.triplet(ext.n_rows, self.n, ext.jac_rows.tolist(),
                                      ext.jac_cols.tolist())
        self.perm = np.lexsort((ext.jac_rows, ext.jac_cols))
        rows, entries, entry = [], [], 0
        for block, offset in zip(stack.blocks, stack.row_offsets, strict=True):
            if any(block is b for b in self.lin_blocks):
                rows.append(np.arange(offset, offset + block.n_rows))
                entries.append(np.arange(entry, entry + block.jac_rows.size))
            entry += block.jac_rows.size
        self.lin_rows, self.lin_entries = np.concatenate(rows), np.concatenate(entries)
        c, jnz = X.sym("c", ext.n_rows), X.sym("j", pattern.nnz())
        self.lin_param = ca.vertcat(c, jnz)
        return c + ca.mtimes(X(pattern, jnz), self.x)

    def needs_quasi_newton(self) -> bool:
        """Whether Python rows by callback lack curvature that matters: constraint, abs or
        hinge rows (squared rows get Gauss-Newton, scalar costs their diagonal)."""
        kinds = (RowKind.EQ, RowKind.INEQ, RowKind.ABS, RowKind.HINGE)
        return any(b.source == BlockSource.PYTHON and np.isin(b.kinds, kinds).any()
                   for b in self.cb_blocks)

    def _rows(self, r: Symbolic, rows: RowInfo) -> None:
        kinds, w = rows.kinds, rows.weights

        def pick(*ks: RowKind) -> list[int]:
            return [int(i) for i in np.flatnonzero(np.isin(kinds, ks))]

        sq, lin, ab, hi = (pick(k) for k in (RowKind.SQUARED, RowKind.LINEAR, RowKind.ABS,
                                             RowKind.HINGE))
        eq, ineq = pick(RowKind.EQ), pick(RowKind.INEQ)
        self.abs_rows, self.hinge_rows = np.array(ab, int), np.array(hi, int)
        X: Any = type(self.x)
        t, h = X.sym("t", len(ab)), X.sym("h", len(hi))
        self.z = ca.vertcat(self.x, t, h)
        f = ca.dot(ca.DM(w[sq]), r[sq] ** 2) if sq else 0
        f = f + (ca.dot(ca.DM(w[lin]), r[lin]) if lin else 0)
        f = f + (ca.dot(ca.DM(w[ab]), t) if ab else 0) + (ca.dot(ca.DM(w[hi]), h) if hi else 0)
        p = self.problem
        g = [r[eq], r[ineq], r[ab] - t, -r[ab] - t, r[hi] - h, ca.mtimes(ca.DM(p.linear_A), self.x)]
        inf = np.inf
        self.lbg = np.concatenate([np.zeros(len(eq)), np.full(len(ineq) + 2 * len(ab) + len(hi),
                                                               -inf), p.linear_l])
        self.ubg = np.concatenate([np.zeros(len(eq) + len(ineq) + 2 * len(ab) + len(hi)),
                                   p.linear_u])
        self.nlp_parameters = ca.vertcat(self.p_smooth, self.lin_param)
        constraints = ca.vertcat(*g)
        if self.common_subexpressions and self.symbolic:
            f, constraints = ca.cse(ca.SX(f)), ca.cse(constraints)
        self.nlp = {"x": self.z, "f": f, "g": constraints, "p": self.nlp_parameters}
        self.lbz = np.concatenate([p.lower, np.zeros(len(ab) + len(hi))])
        self.ubz = np.concatenate([p.upper, np.full(len(ab) + len(hi), inf)])
        self.eq_rows = len(eq)

    def start(self, x: np.ndarray, values: np.ndarray) -> np.ndarray:
        """z₀ = [x, |r_abs(x)|, max(r_hinge(x), 0)] from the rows' values at x."""
        return np.concatenate([x, np.abs(values[self.abs_rows]),
                               np.maximum(values[self.hinge_rows], 0.0)])

    def parameters(self, options: EvalOptions, linearization: np.ndarray | None = None
                   ) -> np.ndarray:
        """The NLP's parameter vector: the CasADi block's p, then the frozen rows' (if any)."""
        lin = np.zeros(0) if linearization is None else linearization
        return np.concatenate([self.smooth.parameters(options), lin])

    def linearization(self, x: np.ndarray, values: np.ndarray, jac: np.ndarray) -> np.ndarray:
        """Parameters [c, J nonzeros] of the external rows frozen at x (linearize mode), from
        the problem's values and Jacobian entries at x."""
        ext = self.ext
        values, jac = values[self.lin_rows], jac[self.lin_entries]
        jx = np.bincount(ext.jac_rows, weights=jac * x[ext.jac_cols], minlength=ext.n_rows)
        return np.concatenate([values - jx, jac[self.perm]])
