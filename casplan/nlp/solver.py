"""Ipopt over one problem: one solve, or the outer linearization loop for frozen rows."""

from __future__ import annotations

import re
import time
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

from casplan.blocks import EvalOptions
from casplan.errors import SpecError, did_you_mean
from casplan.nlp.formulation import Formulation, split_options
from casplan.result import SolveOutcome
from casplan.sqp.model import RowInfo, RowKind, row_penalties
from casplan.sqp.result import IterationRecord
from casplan.status import Status

if TYPE_CHECKING:
    from casplan.problem import Problem

COMMON_OPTIONS = ("tol", "max_iter", "print_level", "acceptable_tol", "constr_viol_tol",
                  "hessian_approximation", "mu_strategy", "max_wall_time", "max_cpu_time",
                  "linear_solver", "acceptable_iter", "bound_push", "warm_start_init_point")
"""Ipopt options offered as 'did you mean' hints."""

STATUS = {
    "Solve_Succeeded": Status.CONVERGED,
    "Solved_To_Acceptable_Level": Status.CONVERGED,
    "Feasible_Point_Found": Status.CONVERGED,
    "Maximum_Iterations_Exceeded": Status.ITERATION_LIMIT,
    "Maximum_CpuTime_Exceeded": Status.TIME_LIMIT,
    "Maximum_WallTime_Exceeded": Status.TIME_LIMIT,
    "User_Requested_Stop": Status.STOPPED_BY_CALLBACK,
    "Infeasible_Problem_Detected": Status.INFEASIBLE,
}
"""Ipopt return status → casplan status; any other (restoration failed, search direction too
small, invalid number, …) is ``solver_failed``."""

Callback = Callable[[IterationRecord, np.ndarray], "bool | None"]

IDLE_ROW = 1e-6
"""A frozen inequality row at or below −this is inactive [its units: m for collision]."""
BOX_TOL = 1e-6
"""A variable within this of the linearization box binds it [rad or m]."""


LINEAR_SOLVERS = ("mumps", "spral", "ma27", "ma57", "ma77", "ma86", "ma97", "pardiso")
"""Ipopt's ``linear_solver`` settings casplan can use (``custom`` needs a C++ solver object)."""
_LOADABLE: dict[str, bool] = {}


def linear_solver_loads(name: str) -> bool:
    """Whether this Ipopt can use a linear solver: a one-variable NLP is solved with it once
    (cached). The HSL solvers and Pardiso are loaded from shared libraries at run time; without
    them Ipopt returns ``Invalid_Option`` with no reason given."""
    if name not in _LOADABLE:
        x = ca.SX.sym("x")
        probe = ca.nlpsol("casplan_probe", "ipopt", {"x": x, "f": (x - 1.0) ** 2},
                          {"print_time": 0, "ipopt": {"linear_solver": name, "print_level": 0,
                                                      "sb": "yes"}})
        probe(x0=0.0)
        _LOADABLE[name] = probe.stats()["return_status"] == "Solve_Succeeded"
    return _LOADABLE[name]


def check_linear_solver(options: dict) -> None:
    """Refuse a ``linear_solver`` this Ipopt cannot use, naming the ones it can.

    Raises:
        SpecError: At ``solver.ipopt.linear_solver``.
    """
    name = options.get("linear_solver")
    if name is None:
        return
    if not isinstance(name, str) or name not in LINEAR_SOLVERS:
        raise SpecError("solver.ipopt.linear_solver", f"expected one of "
                        f"{', '.join(LINEAR_SOLVERS)}, got {name!r}"
                        f"{did_you_mean(str(name), LINEAR_SOLVERS)}")
    if not linear_solver_loads(name):
        usable = [n for n in ("mumps", "spral") if linear_solver_loads(n)]
        raise SpecError("solver.ipopt.linear_solver", f"'{name}' cannot be loaded by this "
                        "Ipopt (its shared library — HSL's libhsl or Pardiso's — is not "
                        f"installed); usable here: {', '.join(usable)}")


def make_solver(form: Formulation, options: dict, iteration_callback: ca.Function | None = None
                ) -> ca.Function:
    """``nlpsol("ipopt")`` of a formulation; a bad option becomes a SpecError naming it."""
    check_linear_solver(options)
    opts: dict[str, Any] = {"print_time": 0, "ipopt": dict(options)}
    if iteration_callback is not None:
        opts["iteration_callback"] = iteration_callback
    try:
        nlp: dict[str, Any] = form.nlp
        return ca.nlpsol("casplan_ipopt", "ipopt", nlp, opts)
    except RuntimeError as err:
        text = str(err)
        unknown = re.search(r"No such IPOPT option: (\w+)", text)
        if unknown:
            name = unknown.group(1)
            raise SpecError(f"solver.ipopt.{name}", f"unknown Ipopt option "
                            f"'{name}'{did_you_mean(name, COMMON_OPTIONS)}") from err
        raise SpecError("solver.ipopt", f"Ipopt rejected the options {options}: "
                        f"{text.strip().splitlines()[-1]}") from err


class IterationRelay(ca.Callback):
    """Ipopt's ``iteration_callback``: turns each iterate into an :class:`IterationRecord` for
    a casplan callback; a callback returning False stops Ipopt (``stopped_by_callback``)."""

    def __init__(self, form: Formulation) -> None:
        ca.Callback.__init__(self)
        self.form = form
        self.sizes = {"x": form.z.shape[0], "f": 1, "g": form.lbg.size,
                      "lam_x": form.z.shape[0], "lam_g": form.lbg.size,
                      "lam_p": int(form.nlp_parameters.shape[0])}
        self.callback: Callback | None = None
        self.t0, self.count = 0.0, 0
        self.construct("casplan_iterations", {})

    def get_n_in(self) -> int:
        return ca.nlpsol_n_out()

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return ca.nlpsol_out(i)

    def get_name_out(self, i: int) -> str:
        return "ret"

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(self.sizes[ca.nlpsol_out(i)], 1)

    def eval(self, arg: Sequence[Any]) -> list[Any]:
        if self.callback is None:
            return [0]
        z = np.asarray(arg[0], float).ravel()
        g = np.asarray(arg[2], float).ravel()
        viol = float(np.max(np.maximum(self.form.lbg - g, g - self.form.ubg), initial=0.0))
        record = IterationRecord(round=0, iteration=self.count, merit=float(arg[1]),
                                 approx_improve=0.0, exact_improve=0.0, trust_box=np.inf,
                                 max_penalty=0.0, max_violation=max(viol, 0.0),
                                 outcome="accepted", time=time.perf_counter() - self.t0)
        self.count += 1
        stop = self.callback(record, z[: self.form.n].copy()) is False
        return [1 if stop else 0]


class IpoptSolver:
    """Ipopt over one problem with fixed row weights; reusable across solves.

    Args:
        problem: The problem.
        options: ``solver.ipopt`` of the spec: Ipopt options plus casplan's keys.
        rows: The rows' kinds and weights (default: the problem's).
    """

    def __init__(self, problem: Problem, options: dict | None = None,
                 rows: RowInfo | None = None) -> None:
        ipopt, self.settings = split_options(dict(options or {}))
        self.problem = problem
        self.rows = rows if rows is not None else problem.rows
        self.form = Formulation(problem, self.rows, self.settings["external"],
                                self.settings["common_subexpressions"])
        if self.form.needs_quasi_newton():
            ipopt.setdefault("hessian_approximation", "limited-memory")
        self.ipopt_options = ipopt
        self.linearize = bool(self.form.lin_blocks)
        self.relay = None if self.linearize else IterationRelay(self.form)
        self.solver = make_solver(self.form, ipopt, self.relay)
        self.max_wall_time = float(ipopt.get("max_wall_time", np.inf))
        self.nlp_solves = 0
        self._values = np.zeros(0)  # the rows at the outer loop's current point

    def _solver_for(self, time_limit: float | None) -> ca.Function:
        """The nlpsol, rebuilt with Ipopt's max_wall_time when a budget is tighter."""
        if self.linearize or time_limit is None or time_limit >= self.max_wall_time:
            return self.solver
        options = {**self.ipopt_options, "max_wall_time": max(float(time_limit), 1e-3)}
        return make_solver(self.form, options, self.relay)

    def _call(self, solver: ca.Function, z0: np.ndarray, lbx: np.ndarray, ubx: np.ndarray,
              param: np.ndarray) -> tuple[np.ndarray, dict, dict]:
        f = self.form
        self.nlp_solves += 1
        sol = solver(x0=z0, lbx=lbx, ubx=ubx, lbg=f.lbg, ubg=f.ubg, p=param)
        return np.asarray(sol["x"]).ravel(), sol, solver.stats()

    def solve(self, x_init: np.ndarray, options: EvalOptions | None = None,
              time_limit: float | None = None, callback: Callback | None = None
              ) -> SolveOutcome:
        """Solve from x_init (n_steps × n_dof values) with evaluation ``options``.

        Args:
            x_init: Initial point (clipped into the bounds).
            options: Term parameter values and sweep settings (default: the problem's).
            time_limit: Seconds for this solve.
            callback: Called with (record, x) after each Ipopt iteration (one NLP) or each
                accepted linearization round; returning False stops the solve.
        """
        options = options or EvalOptions()
        t0, self.nlp_solves = time.perf_counter(), 0
        if self.form.symbolic is False:
            self.form.callback.use(options)
        x0 = np.clip(np.asarray(x_init, float).reshape(-1), self.problem.lower, self.problem.upper)
        budget = np.inf if time_limit is None else time_limit
        if self.linearize:
            x, status, iters, note = self._outer_loop(x0, options, min(budget,
                                                                       self.max_wall_time),
                                                      callback)
        else:
            assert self.relay is not None
            self.relay.callback, self.relay.t0, self.relay.count = callback, t0, 0
            z0 = self.form.start(x0, self.problem.evaluate(x0, options)[0])
            z, _, stats = self._call(self._solver_for(time_limit), z0, self.form.lbz,
                                     self.form.ubz, self.form.parameters(options))
            x, status, iters = z[: self.form.n], stats["return_status"], stats["iter_count"]
            note = ""
        values = self._values if self.linearize else self.problem.evaluate(x, options)[0]
        return SolveOutcome(x, STATUS.get(status, Status.SOLVER_FAILED), f"Ipopt: {status}{note}",
                            int(iters), self.nlp_solves, (), time.perf_counter() - t0,
                            self.problem.spec.sqp_params.cnt_tolerance, values)

    def _merit(self, values: np.ndarray, mu: float) -> float:
        """ℓ1 merit of row values: costs + μ·violations, the outer loop's acceptance test."""
        mus = np.where(self.rows.group_is_constraint, mu, 1.0)
        return float(row_penalties(values, self.rows, mus).sum())

    def _outer_loop(self, x: np.ndarray, options: EvalOptions, budget: float,
                    callback: Callback | None) -> tuple[np.ndarray, str, int, str]:
        """Freeze the external rows at x, solve in the box, accept on merit, repeat.

        Returns: (x, Ipopt status of the last round, Ipopt iterations, a note on the rounds)."""
        f, s, p = self.form, self.settings, self.problem
        box, iters, mu, t0 = float(s["box"]), 0, 10.0, time.perf_counter()
        values, jac = p.evaluate(x, options)
        self._values = values
        for k in range(1, int(s["max_rounds"]) + 1):
            lbx = np.concatenate([np.maximum(f.lbz[: f.n], x - box), f.lbz[f.n :]])
            ubx = np.concatenate([np.minimum(f.ubz[: f.n], x + box), f.ubz[f.n :]])
            z, sol, stats = self._call(self.solver, f.start(x, values), lbx, ubx,
                                       f.parameters(options, f.linearization(x, values, jac)))
            iters += stats["iter_count"]
            x_new, status = z[: f.n], stats["return_status"]
            if STATUS.get(status) in (Status.TIME_LIMIT, Status.STOPPED_BY_CALLBACK) or \
                    time.perf_counter() - t0 > budget:
                timed = "Maximum_WallTime_Exceeded" if status == "Solve_Succeeded" else status
                return x, timed, iters, f"; stopped in round {k}"
            mu = max(mu, 2.0 * float(np.abs(np.asarray(sol["lam_g"])).max(initial=0.0)))
            step = float(np.abs(x_new - x).max(initial=0.0))
            values_new, jac_new = p.evaluate(x_new, options)
            merit_new = self._merit(values_new, mu)
            if merit_new <= self._merit(values, mu) + 1e-9:
                x_old, values_old, jac_old, box_k = x, values, jac, box
                x, values, jac, box = x_new, values_new, jac_new, min(2 * box, 1.0)
                self._values = values
                if callback is not None and callback(self._record(k, merit_new, box, values, t0),
                                                     x.copy()) is False:
                    return x, "User_Requested_Stop", iters, f"; stopped in round {k}"
                if step < s["step_tol"]:
                    return x, status, iters, f"; {k} linearization rounds, last step {step:.1e}"
                if STATUS.get(status) == Status.CONVERGED and self._frozen_rows_idle(
                        x, x_old, box_k, values, values_old, jac_old):
                    return x, status, iters, f"; {k} linearization rounds, frozen rows inactive"
            else:
                box *= 0.25
                if box < s["step_tol"]:
                    return x, status, iters, f"; {k} rounds, no lower merit within the box"
        return x, "Maximum_Iterations_Exceeded", iters, (f"; max_rounds = {s['max_rounds']} "
                                                         "linearization rounds reached")

    def _frozen_rows_idle(self, x_new: np.ndarray, x_old: np.ndarray, box: float,
                          values_new: np.ndarray, values_old: np.ndarray,
                          jac_old: np.ndarray) -> bool:
        """Whether the round's solution x_new solves the problem itself, so that no round is
        needed to confirm it: every frozen row is an inequality (constraint or hinge) inactive
        both in its linearization at x_old and at x_new (below −:data:`IDLE_ROW`), and the box
        |x − x_old| ≤ Δ binds nowhere. x_new is then a KKT point of the round's NLP with zero
        multipliers on the frozen rows and the box, hence of the problem: its other rows are
        the NLP's own, and its frozen rows hold and are inactive at x_new."""
        f, p = self.form, self.problem
        if not np.isin(self.rows.kinds[f.lin_rows], (RowKind.INEQ, RowKind.HINGE)).all():
            return False
        ext, jac, dx = f.ext, jac_old[f.lin_entries], x_new - x_old
        frozen = values_old[f.lin_rows] + np.bincount(
            ext.jac_rows, weights=jac * dx[ext.jac_cols], minlength=ext.n_rows)
        if max(frozen.max(initial=-1.0), values_new[f.lin_rows].max(initial=-1.0)) > -IDLE_ROW:
            return False
        low = (dx <= -box + BOX_TOL) & (x_old - box > p.lower)
        high = (dx >= box - BOX_TOL) & (x_old + box < p.upper)
        return not bool(np.any(low | high))

    def _record(self, k: int, merit: float, box: float, values: np.ndarray, t0: float
                ) -> IterationRecord:
        from casplan.sqp.model import row_violations

        viol = float(row_violations(values, self.rows).max(initial=0.0))
        return IterationRecord(round=0, iteration=k - 1, merit=merit, approx_improve=0.0,
                               exact_improve=0.0, trust_box=box, max_penalty=0.0,
                               max_violation=viol, outcome="accepted",
                               time=time.perf_counter() - t0)
