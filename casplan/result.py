"""The result of a solve: trajectory, status, per-term costs and violations, log, timings.

One :func:`build_result` makes it for every back end (SQP and Ipopt) from a
:class:`SolveOutcome`, so the two carry the same fields and judge success the same way.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from casplan.sqp.model import group_max, group_sum, row_penalties, row_violations
from casplan.sqp.result import IterationRecord
from casplan.status import Status

if TYPE_CHECKING:
    from casplan.problem import Problem

FORMAT = "casplan-result-v1"
BOUND_NOISE = 1e-9
"""Bound violations below this are round-off, not reported [rad or m]."""


@dataclass(frozen=True)
class SolveOutcome:
    """What a back end reports of one solve, before it becomes a :class:`Result`.

    Attributes:
        x: (n,) the final point.
        status: Why the solve ended.
        message: The same in a sentence.
        iterations: Accepted SQP steps, or Ipopt iterations.
        qp_solves: Convex subproblems solved (SQP: QPs; Ipopt: NLP solves of its rounds).
        log: The SQP's trust-region records (empty for Ipopt).
        solve_time: Wall time of the solve [s].
        cnt_tolerance: The constraint tolerance the solve used [m or rad].
        values: (m,) residuals at x, when the back end has them (else evaluated here).
    """

    x: np.ndarray
    status: Status
    message: str
    iterations: int
    qp_solves: int
    log: tuple[IterationRecord, ...]
    solve_time: float
    cnt_tolerance: float
    values: np.ndarray | None = None


@dataclass
class Result:
    """What :func:`casplan.solve` returns.

    Attributes:
        trajectory: (n_steps, n_dof) DOF values [rad or m].
        status: Why the solve ended (:class:`casplan.Status`).
        message: Why the solve ended, in a sentence.
        dofs: Column names of the trajectory.
        total_cost: Sum of the cost terms at the trajectory.
        costs: Cost of each cost term, by name.
        violations: Largest violation of each constraint term, by name [m or rad].
        iterations: Accepted SQP steps (or Ipopt iterations); qp_solves counts every QP.
        log: One record per trust-region step.
        timings: Seconds: ``compile``, ``solve``, ``check``, ``total``.
        robot: The robot's name.
        solver: ``sqp/osqp``, ``sqp/clarabel``, ``ipopt`` …
        warnings: What building and checking warned about.
        cnt_tolerance: The constraint tolerance of the solve [m or rad].
        safe: The dense check passed (None when not run).
        safety: The check's report (:class:`casplan.check.SafetyReport` as a dict).
        check_required: Whether success requires the dense check (the problem has a scene or a
            collision term); otherwise its finding is a warning.
        init: Which start produced this result (``straight_line``, ``waypoint 2`` …).
        attempts: Every start tried: init, status, safe, success, iterations, cost, violation,
            time.
        spec_path: The spec file the problem came from ("" for a dict or text spec), so a viewer
            or a checker can rebuild the robot and scene.
    """

    trajectory: np.ndarray
    status: Status
    message: str
    dofs: list[str]
    total_cost: float
    costs: dict[str, float]
    violations: dict[str, float]
    iterations: int = 0
    qp_solves: int = 0
    log: list[IterationRecord] = field(default_factory=list)
    timings: dict[str, float] = field(default_factory=dict)
    robot: str = ""
    solver: str = ""
    warnings: list[str] = field(default_factory=list)
    cnt_tolerance: float = 1e-4
    safe: bool | None = None
    safety: dict | None = None
    check_required: bool = True
    init: str = ""
    attempts: list[dict] = field(default_factory=list)
    spec_path: str = ""

    @property
    def converged(self) -> bool:
        return self.status == Status.CONVERGED

    @property
    def feasible(self) -> bool:
        """Every constraint holds within ``cnt_tolerance`` (and no QP failed)."""
        return self.max_violation <= self.cnt_tolerance and self.status != Status.QP_FAILED

    @property
    def success(self) -> bool:
        """Usable: constraints hold within cnt_tolerance and, when the problem has a scene or a
        collision term, the dense check proved the motion collision-free.

        The status is reported beside it: ``iteration_limit`` with satisfied constraints is a
        success that is not known to be locally optimal.
        """
        if not self.feasible:
            return False
        if self.check_required:
            return self.safe is True
        return True

    @property
    def max_violation(self) -> float:
        return max(self.violations.values(), default=0.0)

    def attempt_summary(self) -> dict:
        """One line of :attr:`attempts` for this result."""
        t = self.timings
        return {"init": self.init, "status": str(self.status), "safe": self.safe,
                "success": self.success, "iterations": self.iterations,
                "cost": self.total_cost, "max_violation": self.max_violation,
                "time": t.get("solve", 0.0) + t.get("check", 0.0), "message": self.message}

    def to_dict(self) -> dict[str, Any]:
        """Plain data (JSON-ready), with ``success`` and ``format``."""
        out = asdict(self)
        out["status"] = str(self.status)
        out["trajectory"] = self.trajectory.tolist()
        out["success"] = self.success
        out["format"] = FORMAT
        return out

    def to_json(self, path: str | Path | None = None) -> str:
        """The result as JSON text; also written to ``path`` when given."""
        text = json.dumps(self.to_dict(), indent=1, allow_nan=True)
        if path is not None:
            Path(path).write_text(text)
        return text

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Result:
        """Inverse of :meth:`to_dict`."""
        data = {k: v for k, v in data.items() if k not in ("format", "success")}
        data["trajectory"] = np.asarray(data["trajectory"], dtype=float)
        data["status"] = Status(data["status"])
        data["log"] = [IterationRecord(**r) for r in data.get("log", [])]
        return cls(**data)

    @classmethod
    def load(cls, path: str | Path) -> Result:
        """Read a result written by :meth:`to_json`."""
        data = json.loads(Path(path).read_text())
        if not isinstance(data, dict) or data.get("format") != FORMAT:
            found = data.get("format") if isinstance(data, dict) else type(data).__name__
            raise ValueError(f"{path}: not a casplan result (format {found!r})")
        return cls.from_dict(data)

    def summary(self) -> str:
        """A readable account of the whole solve: how many starts were tried and how each
        ended, which one won (or that none did), the total time, then the winner's per-term
        costs and violations, the safety check and the warnings."""
        return describe(self)


def _safety_text(result: Result) -> str:
    from casplan.check import SafetyReport

    if result.safety is None:
        return "not checked"
    return SafetyReport.from_dict(result.safety).describe()


def _iterations_text(result: Result) -> str:
    if result.solver.startswith("ipopt"):
        return (f"{result.iterations} Ipopt iterations, {result.qp_solves} NLP solves "
                f"({result.solver})")
    if result.iterations == 0 and result.status == Status.CONVERGED:
        return (f"none needed: the initial trajectory was already optimal, no step improved it "
                f"({result.qp_solves} QPs, {result.solver})")
    return f"{result.iterations} accepted steps, {result.qp_solves} QPs ({result.solver})"


def _attempt_line(k: int, a: dict) -> str:
    safe = {True: "safe", False: "in collision", None: "not checked"}[a.get("safe")]
    verdict = "success" if a["success"] else "failed"
    return (f"  {k}. {a['init']:<28} {verdict:<8} {a['status']:<24} {safe:<12} "
            f"viol {a['max_violation']:.2g}  {a['time']:.3f} s")


def _attempts_lines(result: Result) -> list[str]:
    attempts = result.attempts
    if len(attempts) <= 1:
        return []
    won = [a for a in attempts if a["success"]]
    head = (f"starts      {len(attempts)} tried; {result.init!r} won" if won else
            f"starts      {len(attempts)} tried; none succeeded (the last is shown below)")
    return [head] + [_attempt_line(k + 1, a) for k, a in enumerate(attempts)]


def _time_text(result: Result) -> str:
    t = result.timings
    parts = [f"compile {t.get('compile', 0) * 1e3:.1f} ms",
             f"solve {t.get('solve', 0) * 1e3:.1f} ms"]
    if "check" in t:
        parts.append(f"check {t['check'] * 1e3:.1f} ms")
    if "total" in t:
        parts.append(f"all attempts {t['total']:.3f} s")
    return ", ".join(parts)


def describe(result: Result) -> str:
    """The summary text of a result (see the module docstring)."""
    check = _safety_text(result)
    if result.safety is not None and not result.check_required and result.safe is False:
        check += " — a warning only: the problem has no scene or collision term"
    lines = [f"status      {result.status}  ({result.message})",
             f"success     {result.success}  ({check})"]
    lines += _attempts_lines(result)
    lines += [f"iterations  {_iterations_text(result)}",
              f"time        {_time_text(result)}",
              f"total cost  {result.total_cost:.6g}"]
    width = max([len(n) for n in (*result.costs, *result.violations)] + [4])
    lines += [f"  cost       {name:<{width}}  {value:.6g}" for name, value in result.costs.items()]
    lines += [f"  violation  {name:<{width}}  {value:.3g}"
              for name, value in result.violations.items()]
    lines += [f"warning     {w}" for w in dict.fromkeys(result.warnings)]
    return "\n".join(lines)


def term_report(problem: Problem, x: np.ndarray, values: np.ndarray
                ) -> tuple[dict[str, float], dict[str, float]]:
    """(costs by name, violations by name) of a problem at x with residuals ``values``."""
    rows = problem.rows
    costs_per_group = group_sum(row_penalties(values, rows, np.ones(len(rows.group_names))), rows)
    viol_per_group = group_max(row_violations(values, rows), rows)
    ax = problem.linear_A @ x
    for lin in problem.linear_groups:
        a = ax[lin.rows]
        lo, hi = problem.linear_l[lin.rows], problem.linear_u[lin.rows]
        worst = float(np.max(np.maximum(lo - a, a - hi), initial=0.0))
        viol_per_group[lin.group] = max(viol_per_group[lin.group], worst)
    costs, violations = {}, {}
    for g, term in enumerate(problem.terms):
        if term.role == "cost":
            costs[term.name] = float(costs_per_group[g])
        elif term.type != "dofs_fixed" or problem.spec.raw.basic_info.dofs_fixed:
            violations[term.name] = float(viol_per_group[g])
    bounds = float(max(np.max(problem.lower - x, initial=0.0),
                       np.max(x - problem.upper, initial=0.0)))
    if bounds > BOUND_NOISE:
        violations["joint limits"] = bounds
    return costs, violations


def _spec_path(source: str) -> str:
    """An absolute path for a spec file source, "" for dicts and text."""
    if source.startswith("<"):
        return ""
    return str(Path(source).resolve())


def build_result(problem: Problem, outcome: SolveOutcome, solver: str,
                 values: np.ndarray | None = None) -> Result:
    """The one Result of a solve, for every back end.

    A status never says converged while a constraint is violated: such an outcome becomes
    ``penalty_iteration_limit`` (SQP) or ``infeasible`` (Ipopt).
    """
    x = np.asarray(outcome.x, float)
    if values is None:
        values = outcome.values if outcome.values is not None else problem.evaluate(x)[0]
    costs, violations = term_report(problem, x, values)
    status, message = outcome.status, outcome.message
    worst = max(violations.values(), default=0.0)
    if status == Status.CONVERGED and not worst <= outcome.cnt_tolerance:
        status = Status.INFEASIBLE if solver.startswith("ipopt") else \
            Status.PENALTY_ITERATION_LIMIT
        message = (f"{message}; but a constraint is violated by {worst:.3g} > cnt_tolerance "
                   f"{outcome.cnt_tolerance:g}")
    return Result(
        trajectory=problem.trajectory(x).copy(),
        status=status,
        message=message,
        dofs=list(problem.dofs),
        total_cost=float(sum(costs.values())),
        costs=costs,
        violations=violations,
        iterations=outcome.iterations,
        qp_solves=outcome.qp_solves,
        log=list(outcome.log),
        timings={"compile": problem.compile_time, "solve": outcome.solve_time},
        robot=problem.robot.name,
        solver=solver,
        warnings=list(problem.warnings),
        cnt_tolerance=outcome.cnt_tolerance,
        check_required=problem.needs_check,
        spec_path=_spec_path(problem.spec.source),
    )
