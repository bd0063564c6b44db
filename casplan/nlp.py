"""The Ipopt back end: the same problem through ``casadi.nlpsol("ipopt")`` (MUMPS).

The rows of the problem enter one NLP over z = [x, t, h] (t, h ≥ 0 are slacks):

    min  Σ_sq w r² + Σ_linear w r + Σ_abs w t + Σ_hinge w h
    s.t. r_eq = 0,  r_ineq ≤ 0,  −t ≤ r_abs ≤ t,  r_hinge ≤ h,  l ≤ A x ≤ u,  lower ≤ x ≤ upper

so smooth terms go in as they are, ℓ1 and hinge penalties through slacks, and constraints stay
constraints (no penalty μ). The compiled CasADi block (smooth spec terms and symbolic user terms)
is called inside the graph, with exact Hessians. Rows computed outside the graph enter in one of
two ways:

- **callback**: a :class:`casadi.Callback` evaluates them at every point Ipopt asks for, with
  their Jacobians; their curvature is taken as zero, so squared rows get Gauss-Newton Hessians
  2wJᵀJ, scalar costs their diagonal rows, constraints none. When user constraint, abs or hinge
  rows come this way, Ipopt runs with ``hessian_approximation: limited-memory`` (unless the spec
  says otherwise): with zero curvature for them it does not converge.
- **linearize**: an outer loop freezes them at x_k (r_k + J_k (x − x_k), parameters of one
  pure-SX NLP), solves with Ipopt from x_k inside a box |x − x_k| ≤ Δ (``box``, 0.2), accepts
  the point when an ℓ1 merit (costs + μ·violations, μ ≥ 2·max|λ|) decreases (Δ ← min(2Δ, 1)),
  else Δ ← Δ/4, until the step is below ``step_tol`` (1e-4) or ``max_rounds`` (30).

``solver.ipopt.external`` chooses: ``auto`` (the default) linearizes collision rows and calls
numeric user functions back; ``callback`` or ``linearize`` treat every such block one way.

**Choice, by measurement** (``casplan bench solvers --python-terms``, medians of 5 on a loaded
2-core machine; collision checked densely after the solve in every case):

- cart target + table (collision): callback 176 ms (9 Ipopt iterations, 13 FCL evaluations);
  linearize 103 ms (3 rounds, 26 iterations); the same cost 1.86724.
- joint target + table (collision): callback 194 ms, cost 1.92910; linearize 130 ms
  (8 rounds, 67 iterations), cost 1.92441.
- this_side_up with numeric 'up' constraints: callback 1.55 s, converged (84 L-BFGS
  iterations); linearize stops at 30 rounds unconverged, cost 6 % higher.

For collision the outer loop wins: FCL runs once per round (3–8) instead of once per Ipopt
iterate (9–24) and the NLP stays pure SX (probably also: Ipopt's line search no longer sees
contacts jump between slots); it also reached the lower cost. For nonlinear user equalities it
loses: a frozen linearization without their curvature zig-zags (sequential linear
programming), while the callback lets Ipopt's quasi-Newton model learn it. Hence ``auto``.

Ipopt's return status is mapped onto casplan's statuses (:data:`STATUS`); a point that violates
a constraint by more than ``cnt_tolerance`` is never reported as converged.
"""

from __future__ import annotations

import re
import time

import casadi as ca
import numpy as np

from casplan.blocks import BlockStack
from casplan.errors import SpecError, did_you_mean
from casplan.result import Result, term_report
from casplan.sqp.model import RowKind, row_penalties, row_violations
from casplan.sqp.solver import linear_violation

DEFAULT_OPTIONS = {"print_level": 0, "sb": "yes", "tol": 1e-6, "max_iter": 1000}
"""Ipopt options casplan sets unless the spec's ``solver.ipopt`` says otherwise."""
COMMON_OPTIONS = ("tol", "max_iter", "print_level", "acceptable_tol", "constr_viol_tol",
                  "hessian_approximation", "mu_strategy", "max_wall_time", "max_cpu_time",
                  "linear_solver", "acceptable_iter", "bound_push", "warm_start_init_point")
"""Ipopt options offered as 'did you mean' hints."""
CASPLAN_OPTIONS = {"external": "auto", "step_tol": 1e-4, "max_rounds": 30, "box": 0.2}
"""casplan's own keys in ``solver.ipopt`` (not passed to Ipopt): see the module docstring."""

STATUS = {
    "Solve_Succeeded": "converged",
    "Solved_To_Acceptable_Level": "converged",
    "Feasible_Point_Found": "converged",
    "Maximum_Iterations_Exceeded": "iteration_limit",
    "Maximum_CpuTime_Exceeded": "time_limit",
    "Maximum_WallTime_Exceeded": "time_limit",
    "User_Requested_Stop": "stopped_by_callback",
    "Infeasible_Problem_Detected": "infeasible",
}
"""Ipopt return status → casplan status; any other (restoration failed, search direction too
small, invalid number, …) is ``solver_failed``."""


class ExternalRows(ca.Callback):
    """r_ext(x) of the row blocks outside the graph, with a Jacobian callback (zero curvature).

    Values and Jacobian entries are computed together and cached for the last x, since Ipopt
    asks for them separately at the same point.
    """

    def __init__(self, stack: BlockStack, n: int) -> None:
        ca.Callback.__init__(self)
        self.stack, self.n, self.m = stack, n, stack.n_rows
        self.sparsity = ca.Sparsity.triplet(self.m, n, stack.jac_rows.tolist(),
                                            stack.jac_cols.tolist())
        self.perm = np.lexsort((stack.jac_rows, stack.jac_cols))
        self._key: bytes | None = None
        self._cache: tuple[np.ndarray, np.ndarray] = (np.zeros(0), np.zeros(0))
        self.evaluations = 0
        self.construct("external_rows", {})

    def at(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        key = x.tobytes()
        if key != self._key:
            self._cache = self.stack.evaluate(x)
            self._key = key
            self.evaluations += 1
        return self._cache

    def get_n_in(self):
        return 1

    get_n_out = get_n_in

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.n, 1)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(self.m, 1)

    def eval(self, arg):
        return [ca.DM(self.at(np.asarray(arg[0], float).ravel())[0])]

    def has_jacobian(self):
        return True

    def get_jacobian(self, name, inames, onames, opts):
        self._jac = _ExternalJacobian(self)
        x, out = ca.MX.sym("x", self.n), ca.MX.sym("r", self.m)
        return ca.Function(name, [x, out], [self._jac(x)], inames, onames, opts)


class _ExternalJacobian(ca.Callback):
    def __init__(self, rows: ExternalRows) -> None:
        ca.Callback.__init__(self)
        self.rows = rows
        self.construct("external_jacobian", {})

    def get_n_in(self):
        return 1

    get_n_out = get_n_in

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.rows.n, 1)

    def get_sparsity_out(self, i):
        return self.rows.sparsity

    def eval(self, arg):
        jac = self.rows.at(np.asarray(arg[0], float).ravel())[1]
        return [ca.DM(self.rows.sparsity, jac[self.rows.perm])]

    def has_jacobian(self):
        return True

    def get_jacobian(self, name, inames, onames, opts):
        r = self.rows
        x, out = ca.MX.sym("x", r.n), ca.MX.sym("o", r.sparsity)
        return ca.Function(name, [x, out], [ca.MX(r.m * r.n, r.n)], inames, onames, opts)


def split_options(options: dict) -> tuple[dict, dict]:
    """(Ipopt options with casplan's defaults, casplan's own keys) from ``solver.ipopt``."""
    ours = {k: options.get(k, v) for k, v in CASPLAN_OPTIONS.items()}
    if ours["external"] not in ("auto", "callback", "linearize"):
        raise SpecError("solver.ipopt.external",
                        f"expected 'auto', 'callback' or 'linearize', got {ours['external']!r}")
    ipopt = {**DEFAULT_OPTIONS, **{k: v for k, v in options.items() if k not in CASPLAN_OPTIONS}}
    for key in ("step_tol", "max_rounds", "box"):
        if not isinstance(ours[key], (int, float)) or ours[key] <= 0:
            raise SpecError(f"solver.ipopt.{key}", f"expected a positive number, got {ours[key]!r}")
    return ipopt, ours


def _is_user(block) -> bool:
    """A block of numeric user functions (vs. collision rows)."""
    return hasattr(block, "fn")


class Formulation:
    """The NLP of a problem (see the module docstring) with its bounds, built once.

    Args:
        problem: The problem.
        external: ``auto`` (user blocks by callback, collision linearized), ``callback`` or
            ``linearize`` (every block outside the graph one way).
    """

    def __init__(self, problem, external: str) -> None:
        self.problem = problem
        stack = problem.stack
        smooth, rest = stack.blocks[0], stack.blocks[1:]
        self.n = n = problem.n_vars
        linearized = [external == "linearize" or (external == "auto" and not _is_user(b))
                      for b in rest]
        self.cb_blocks = [b for b, lin in zip(rest, linearized, strict=True) if not lin]
        self.lin_blocks = [b for b, lin in zip(rest, linearized, strict=True) if lin]
        self.symbolic = not self.cb_blocks
        X = ca.SX if self.symbolic else ca.MX
        self.x = X.sym("x", n)
        self.param = X.sym("lin", 0)
        r_cb = self._callback_rows() if self.cb_blocks else None
        r_lin = self._linearized_rows(X, stack, linearized) if self.lin_blocks else None
        parts, offsets = [self._smooth_rows(smooth)], {True: 0, False: 0}
        for block, lin in zip(rest, linearized, strict=True):
            source = r_lin if lin else r_cb
            parts.append(source[offsets[lin] : offsets[lin] + block.n_rows])
            offsets[lin] += block.n_rows
        self._rows(ca.vertcat(*parts), problem.rows)

    def _smooth_rows(self, smooth):
        """r(x) of the CasADi block: inlined (SX), or one SX Function of r alone (MX), so that
        CasADi does not differentiate the block's Jacobian output too."""
        if self.symbolic:
            return smooth.function(self.x, smooth.p_value)[0]
        xs = ca.SX.sym("x", self.n)
        rows = ca.Function("smooth_rows", [xs], [smooth.function(xs, smooth.p_value)[0]])
        return rows(self.x)

    def _callback_rows(self):
        self.callback = ExternalRows(BlockStack(self.cb_blocks), self.n)
        return self.callback(self.x)

    def _linearized_rows(self, X, stack: BlockStack, linearized: list[bool]):
        """c + J x with c and J's nonzeros as NLP parameters; index maps into the stack."""
        ext = self.ext = BlockStack(self.lin_blocks)
        pattern = ca.Sparsity.triplet(ext.n_rows, self.n, ext.jac_rows.tolist(),
                                      ext.jac_cols.tolist())
        self.perm = np.lexsort((ext.jac_rows, ext.jac_cols))
        rows, entries, entry = [], [], stack.blocks[0].jac_rows.size
        for block, offset, lin in zip(stack.blocks[1:], stack.row_offsets[1:], linearized,
                                      strict=True):
            if lin:
                rows.append(np.arange(offset, offset + block.n_rows))
                entries.append(np.arange(entry, entry + block.jac_rows.size))
            entry += block.jac_rows.size
        self.lin_rows, self.lin_entries = np.concatenate(rows), np.concatenate(entries)
        c, jnz = X.sym("c", ext.n_rows), X.sym("j", pattern.nnz())
        self.param = ca.vertcat(c, jnz)
        return c + ca.mtimes(X(pattern, jnz), self.x)

    def needs_quasi_newton(self) -> bool:
        """Whether user rows by callback lack curvature that matters: constraint, abs or hinge
        rows (squared rows get Gauss-Newton, scalar costs their diagonal)."""
        kinds = (RowKind.EQ, RowKind.INEQ, RowKind.ABS, RowKind.HINGE)
        return any(_is_user(b) and np.isin(b.kinds, kinds).any() for b in self.cb_blocks)

    def _rows(self, r, rows) -> None:
        kinds, w = rows.kinds, rows.weights

        def pick(*ks):
            return [int(i) for i in np.flatnonzero(np.isin(kinds, ks))]

        sq, lin, ab, hi = (pick(k) for k in (RowKind.SQUARED, RowKind.LINEAR, RowKind.ABS,
                                             RowKind.HINGE))
        eq, ineq = pick(RowKind.EQ), pick(RowKind.INEQ)
        self.abs_rows, self.hinge_rows = np.array(ab, int), np.array(hi, int)
        X = type(self.x)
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
        self.nlp = {"x": self.z, "f": f, "g": ca.vertcat(*g), "p": self.param}
        self.lbz = np.concatenate([p.lower, np.zeros(len(ab) + len(hi))])
        self.ubz = np.concatenate([p.upper, np.full(len(ab) + len(hi), inf)])

    def start(self, x: np.ndarray, values: np.ndarray) -> np.ndarray:
        """z₀ = [x, |r_abs(x)|, max(r_hinge(x), 0)] from the rows' values at x."""
        return np.concatenate([x, np.abs(values[self.abs_rows]),
                               np.maximum(values[self.hinge_rows], 0.0)])

    def linearization(self, x: np.ndarray, values: np.ndarray, jac: np.ndarray) -> np.ndarray:
        """Parameters [c, J nonzeros] of the external rows frozen at x (linearize mode), from
        the problem's values and Jacobian entries at x (the external ones come last)."""
        ext = self.ext
        values, jac = values[self.lin_rows], jac[self.lin_entries]
        jx = np.bincount(ext.jac_rows, weights=jac * x[ext.jac_cols], minlength=ext.n_rows)
        return np.concatenate([values - jx, jac[self.perm]])


def make_solver(form: Formulation, options: dict) -> ca.Function:
    """``nlpsol("ipopt")`` of a formulation; a bad option becomes a SpecError naming it."""
    opts = {"print_time": 0, "ipopt": dict(options)}
    try:
        return ca.nlpsol("casplan_ipopt", "ipopt", form.nlp, opts)
    except RuntimeError as err:
        text = str(err)
        unknown = re.search(r"No such IPOPT option: (\w+)", text)
        if unknown:
            name = unknown.group(1)
            raise SpecError(f"solver.ipopt.{name}", f"unknown Ipopt option "
                            f"'{name}'{did_you_mean(name, COMMON_OPTIONS)}") from err
        raise SpecError("solver.ipopt", f"Ipopt rejected the options {options}: "
                        f"{text.strip().splitlines()[-1]}") from err


def _merit(problem, values: np.ndarray, mu: float) -> float:
    """ℓ1 merit of row values: costs + μ·violations, the linearize loop's acceptance test."""
    rows = problem.rows
    mus = np.where(rows.group_is_constraint, mu, 1.0)
    return float(row_penalties(values, rows, mus).sum())


class IpoptSolver:
    """Ipopt over one problem; reusable across solves.

    Args:
        problem: From :func:`casplan.compile` (user terms included).
        options: ``solver.ipopt`` of the spec: Ipopt options plus casplan's keys
            (:data:`CASPLAN_OPTIONS`).
    """

    def __init__(self, problem, options: dict | None = None) -> None:
        ipopt, self.settings = split_options(dict(options or {}))
        self.problem = problem
        self.form = Formulation(problem, self.settings["external"])
        if self.form.needs_quasi_newton():
            ipopt.setdefault("hessian_approximation", "limited-memory")
        self.solver = make_solver(self.form, ipopt)
        self.max_wall_time = float(ipopt.get("max_wall_time", np.inf))
        self.linearize = bool(self.form.lin_blocks)

    def _call(self, z0, lbx, ubx, param) -> tuple[np.ndarray, dict, dict]:
        f = self.form
        sol = self.solver(x0=z0, lbx=lbx, ubx=ubx, lbg=f.lbg, ubg=f.ubg, p=param)
        return np.asarray(sol["x"]).ravel(), sol, self.solver.stats()

    def solve(self, x_init: np.ndarray) -> Result:
        """Solve from x_init (n_steps × n_dof values); the result uses the exact rows."""
        t0 = time.perf_counter()
        x0 = np.clip(np.asarray(x_init, float).reshape(-1), self.problem.lower, self.problem.upper)
        if self.linearize:
            x, status, iters, note = self._outer_loop(x0)
        else:
            z0 = self.form.start(x0, self.problem.evaluate(x0)[0])
            z, _, stats = self._call(z0, self.form.lbz, self.form.ubz, [])
            x, status, iters = z[: self.form.n], stats["return_status"], stats["iter_count"]
            note = ""
        return self._result(x, status, iters, time.perf_counter() - t0, note)

    def _outer_loop(self, x: np.ndarray) -> tuple[np.ndarray, str, int, str]:
        """Linearize the external rows at x, solve in the box, accept on merit, repeat.

        Returns: (x, Ipopt status of the last round, Ipopt iterations, a note on the rounds)."""
        f, s, p = self.form, self.settings, self.problem
        box, iters, mu, t0 = float(s["box"]), 0, 10.0, time.perf_counter()
        values, jac = p.evaluate(x)
        for k in range(1, int(s["max_rounds"]) + 1):
            lbx = np.concatenate([np.maximum(f.lbz[: f.n], x - box), f.lbz[f.n :]])
            ubx = np.concatenate([np.minimum(f.ubz[: f.n], x + box), f.ubz[f.n :]])
            z, sol, stats = self._call(f.start(x, values), lbx, ubx,
                                       f.linearization(x, values, jac))
            iters += stats["iter_count"]
            x_new, status = z[: f.n], stats["return_status"]
            if STATUS.get(status) in ("time_limit", "stopped_by_callback") or \
                    time.perf_counter() - t0 > self.max_wall_time:
                return x, "Maximum_WallTime_Exceeded" if status == "Solve_Succeeded" else status, \
                    iters, f"; stopped in round {k}"
            mu = max(mu, 2.0 * float(np.abs(np.asarray(sol["lam_g"])).max(initial=0.0)))
            step = float(np.abs(x_new - x).max(initial=0.0))
            values_new, jac_new = p.evaluate(x_new)
            if _merit(p, values_new, mu) <= _merit(p, values, mu) + 1e-9:
                x, values, jac, box = x_new, values_new, jac_new, min(2 * box, 1.0)
                if step < s["step_tol"]:
                    return x, status, iters, f"; {k} linearization rounds, last step {step:.1e}"
            else:
                box *= 0.25
                if box < s["step_tol"]:
                    return x, status, iters, f"; {k} rounds, no lower merit within the box"
        return x, "Maximum_Iterations_Exceeded", iters, (f"; max_rounds = {s['max_rounds']} "
                                                         "linearization rounds reached")

    def _result(self, x: np.ndarray, ipopt_status: str, iters: int, seconds: float,
                note: str = "") -> Result:
        p = self.problem
        values, _ = p.evaluate(x)
        costs, violations = term_report(p, x, values)
        tol = p.spec.sqp_params.cnt_tolerance
        worst = max(float(row_violations(values, p.rows).max(initial=0.0)),
                    linear_violation(p, x))
        status = STATUS.get(ipopt_status, "solver_failed")
        message = f"Ipopt: {ipopt_status}{note}"
        if status == "converged" and worst > tol:
            status, message = "infeasible", f"{message}, but a constraint is violated by " \
                                             f"{worst:.3g} > cnt_tolerance {tol:g}"
        return Result(trajectory=p.trajectory(x).copy(), status=status, message=message,
                      dofs=list(p.dofs), total_cost=float(sum(costs.values())), costs=costs,
                      violations=violations, iterations=int(iters),
                      timings={"compile": p.compile_time, "solve": seconds},
                      robot=p.robot.name, solver="ipopt", warnings=list(p.warnings),
                      cnt_tolerance=tol)
