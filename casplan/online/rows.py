"""A problem's rows as the online replanner evaluates them: same rows, kept compiled and fast.

:class:`OnlineRows` implements :class:`casplan.sqp.NLProblem` for a frozen
:class:`~casplan.problem.Problem`, block for block: the smooth CasADi block through a buffered
copy of its Function (:class:`~casplan.online.buffered.Buffered`), collision blocks through
:class:`~casplan.online.collision.FastCollisionRows` where supported, any other block as it is.
Its term parameters live in one array that :meth:`OnlineRows.set_parameter` changes in place
(the start of the trajectory, for a replanner): nothing is rebuilt.
"""

from __future__ import annotations

import time
from typing import Any

import casadi as ca
import numpy as np

from casplan.blocks import BlockSource, CasadiBlock, EvalOptions, RowBlock
from casplan.errors import CasplanError, did_you_mean
from casplan.online.buffered import Buffered
from casplan.online.collision import FastCollisionRows
from casplan.problem import Problem


class _Smooth:
    """A CasadiBlock evaluated through a buffer; its term parameters in a shared array."""

    def __init__(self, block: CasadiBlock, term_p: np.ndarray) -> None:
        self.block, self.n_rows = block, block.n_rows
        x = ca.SX.sym("x", block.function.sparsity_in(0))
        p = ca.SX.sym("p", block.function.sparsity_in(1))
        outputs = list(block.function(x, p))
        self._fn = Buffered(ca.Function("rows", [x, p], outputs))
        self._n_robot = block.robot_p.size
        self._fn.inputs[1][: self._n_robot] = block.robot_p
        self._term_p = term_p
        self._done = False

    def evaluate(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Residuals and Jacobian nonzeros (the buffer's arrays: copy to keep them); the same
        x and parameters as the last call return the last outputs without evaluating."""
        inputs = self._fn.inputs
        if np.array_equal(inputs[0], x) and np.array_equal(inputs[1][self._n_robot:],
                                                           self._term_p) and self._done:
            return self._fn.outputs[0], self._fn.outputs[1]
        inputs[1][self._n_robot:] = self._term_p
        r, jac = self._fn(x)
        self._done = True
        return r, jac


class OnlineRows:
    """The rows of a problem for online use (see the module docstring; an NLProblem).

    Args:
        problem: The frozen problem.

    Attributes:
        collision: The fast collision rows (one per collision block that supports them).
        seconds: Time in evaluations [s] by part: ``casadi`` (smooth rows), ``collision``,
            ``other`` (accumulated; the replanner reads differences per tick).
    """

    def __init__(self, problem: Problem) -> None:
        self.problem = problem
        self.n_vars = problem.n_vars
        self.lower, self.upper = problem.lower.copy(), problem.upper.copy()
        n = problem.n_dof
        self.start_pinned = bool(np.all(self.lower[:n] == self.upper[:n]))
        """Whether bounds pin the first waypoint (``start_fixed``): :meth:`pin_start` moves it."""
        self.linear_A, self.linear_l, self.linear_u = (problem.linear_A, problem.linear_l,
                                                       problem.linear_u)
        self.rows, self.jac_rows, self.jac_cols = problem.rows, problem.jac_rows, problem.jac_cols
        self.term_p = np.array(problem.parameters.defaults, dtype=float)
        self.collision: list[FastCollisionRows] = []
        self._parts: list[tuple[str, Any]] = []
        for block in problem.blocks:
            self._parts.append(self._part(block))
        self.values = np.zeros(problem.rows.n_rows)
        self.jac = np.zeros(len(problem.jac_rows))
        offsets = np.cumsum([0] + [b.n_rows for b in problem.blocks])
        entries = np.cumsum([0] + [len(b.jac_rows) for b in problem.blocks])
        self._slices = [(slice(offsets[i], offsets[i + 1]), slice(entries[i], entries[i + 1]))
                        for i in range(len(problem.blocks))]
        self.seconds = {"casadi": 0.0, "collision": 0.0, "other": 0.0}
        self.evaluations = 0

    def _part(self, block: RowBlock) -> tuple[str, Any]:
        if isinstance(block, CasadiBlock):
            return "casadi", _Smooth(block, self.term_p)
        if block.source == BlockSource.COLLISION and FastCollisionRows.supports(block):
            fast = FastCollisionRows(block, self.problem.kinematics)  # type: ignore[arg-type]
            self.collision.append(fast)
            return "collision", fast
        return "other", block

    def set_parameter(self, name: str, value: Any) -> None:
        """Set the term parameter ``name`` (its next evaluations see it; nothing is rebuilt).

        Raises:
            CasplanError: An unknown name, a wrong size or a non-finite value.
        """
        entry = self.problem.parameters.by_name.get(name)
        if entry is None:
            names = self.problem.parameters.names
            raise CasplanError(f"parameter '{name}': unknown{did_you_mean(name, names)}; the "
                               f"problem has: {', '.join(names) or 'none'}")
        values = np.asarray(value, dtype=float).reshape(-1)
        if values.size != entry.size or not np.all(np.isfinite(values)):
            self.problem.parameters.values({name: value})  # raises, naming what is wrong
        self.term_p[entry.offset:entry.offset + entry.size] = values

    def pin_start(self, q: np.ndarray) -> None:
        """Pin the first waypoint at q by its bounds (a problem whose start is fixed)."""
        n = self.problem.n_dof
        self.lower[:n] = self.upper[:n] = q

    def parameter(self, name: str) -> np.ndarray:
        """The current values of term parameter ``name`` (a copy)."""
        entry = self.problem.parameters.by_name[name]
        return self.term_p[entry.offset:entry.offset + entry.size].copy()

    def evaluate(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Residuals and Jacobian values at x (fresh arrays; see :class:`casplan.sqp.NLProblem`)."""
        x = np.asarray(x, float)
        values, jac = np.empty_like(self.values), np.empty_like(self.jac)
        options = None
        for (kind, part), (rows, entries) in zip(self._parts, self._slices, strict=True):
            start = time.perf_counter()
            if kind == "other":
                options = options or EvalOptions(self.term_p.copy())
                v, j = part.evaluate(x, options)
            else:
                v, j = part.evaluate(x)
            values[rows], jac[entries] = v, j
            self.seconds[kind] += time.perf_counter() - start
        self.evaluations += 1
        return values, jac
