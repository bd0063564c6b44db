"""The result of a solve: trajectory, status, per-term costs and violations, log, timings."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from casplan.sqp.model import group_max, group_sum, row_penalties, row_violations
from casplan.sqp.result import IterationRecord, SQPResult

FORMAT = "casplan-result-v1"


@dataclass
class Result:
    """What :func:`casplan.solve` returns.

    Attributes:
        trajectory: (n_steps, n_dof) DOF values [rad or m].
        status: ``converged``, ``iteration_limit``, ``penalty_iteration_limit``, ``time_limit``,
            ``qp_failed`` or ``stopped_by_callback``.
        message: Why the solve ended, in a sentence.
        dofs: Column names of the trajectory.
        total_cost: Sum of the cost terms at the trajectory.
        costs: Cost of each cost term, by name.
        violations: Largest violation of each constraint term, by name [m or rad].
        iterations: Accepted SQP steps; qp_solves counts every QP.
        log: One record per trust-region step.
        timings: Seconds: ``compile``, ``solve``.
        robot: The robot's name.
        solver: ``sqp/osqp``, ``sqp/clarabel`` ...
    """

    trajectory: np.ndarray
    status: str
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
    """Dense safety check passed (None when not run: no collision term)."""
    safety: dict | None = None
    """The check's report (:class:`casplan.check.SafetyReport` as a dict)."""
    init: str = ""
    """Which start produced this result (``straight_line``, ``waypoint 2`` …)."""
    attempts: list[dict] = field(default_factory=list)
    """Every start tried: init, status, safe, success, iterations, cost, violation, time."""
    spec_path: str = ""
    """The spec file the problem came from ("" for a dict or text spec), so a viewer or a
    checker can rebuild the robot and scene."""

    @property
    def converged(self) -> bool:
        return self.status == "converged"

    @property
    def success(self) -> bool:
        """Usable: constraints hold within cnt_tolerance and the dense check (if run) passed.

        The SQP status is reported beside it: ``iteration_limit`` with satisfied constraints is
        a success that is not known to be locally optimal.
        """
        feasible = self.max_violation <= self.cnt_tolerance and self.status != "qp_failed"
        return feasible and self.safe is not False

    def attempt_summary(self) -> dict:
        t = self.timings
        return {"init": self.init, "status": self.status, "safe": self.safe,
                "success": self.success, "iterations": self.iterations,
                "cost": self.total_cost, "max_violation": self.max_violation,
                "time": t.get("solve", 0.0) + t.get("check", 0.0)}

    @property
    def max_violation(self) -> float:
        return max(self.violations.values(), default=0.0)

    def to_dict(self) -> dict[str, Any]:
        """Plain data (JSON-ready)."""
        out = asdict(self)
        out["trajectory"] = self.trajectory.tolist()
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
        data = {k: v for k, v in data.items() if k != "format"}
        data["trajectory"] = np.asarray(data["trajectory"], dtype=float)
        data["log"] = [IterationRecord(**r) for r in data.get("log", [])]
        return cls(**data)

    @classmethod
    def load(cls, path: str | Path) -> Result:
        """Read a result written by :meth:`to_json`."""
        data = json.loads(Path(path).read_text())
        if data.get("format") != FORMAT:
            raise ValueError(f"{path}: not a casplan result (format {data.get('format')!r})")
        return cls.from_dict(data)

    def _iterations_text(self) -> str:
        if self.solver.startswith("ipopt"):
            return f"{self.iterations} Ipopt iterations ({self.solver})"
        return f"{self.iterations} accepted steps, {self.qp_solves} QPs ({self.solver})"

    def _safety_text(self) -> str:
        from casplan.check import SafetyReport

        return SafetyReport(**self.safety).describe()

    def summary(self) -> str:
        """A readable table of status, costs and violations."""
        lines = [
            f"status      {self.status}  ({self.message})",
            f"success     {self.success}" + (f"  ({self._safety_text()})" if self.safety else ""),
            f"iterations  {self._iterations_text()}",
            f"time        compile {self.timings.get('compile', 0) * 1e3:.1f} ms, "
            f"solve {self.timings.get('solve', 0) * 1e3:.1f} ms",
            f"total cost  {self.total_cost:.6g}",
        ]
        width = max([len(n) for n in (*self.costs, *self.violations)] + [4])
        for name, value in self.costs.items():
            lines.append(f"  cost       {name:<{width}}  {value:.6g}")
        for name, value in self.violations.items():
            lines.append(f"  violation  {name:<{width}}  {value:.3g}")
        return "\n".join(lines)


def term_report(problem, x: np.ndarray, values: np.ndarray) -> tuple[dict, dict]:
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
    return costs, violations


def _spec_path(source: str) -> str:
    """An absolute path for a spec file source, "" for dicts and text."""
    if source.startswith("<"):
        return ""
    return str(Path(source).resolve())


def make_result(problem, sqp: SQPResult, solver: str) -> Result:
    """A Result from an SQP result."""
    costs, violations = term_report(problem, sqp.x, sqp.values)
    return Result(
        trajectory=problem.trajectory(sqp.x).copy(),
        status=sqp.status.value,
        message=sqp.message,
        dofs=list(problem.dofs),
        total_cost=float(sum(costs.values())),
        costs=costs,
        violations=violations,
        iterations=sqp.iterations,
        qp_solves=sqp.qp_solves,
        log=list(sqp.log),
        timings={"compile": problem.compile_time, "solve": sqp.solve_time},
        robot=problem.robot.name,
        solver=solver,
        warnings=list(problem.warnings),
        cnt_tolerance=problem.spec.sqp_params.cnt_tolerance,
        spec_path=_spec_path(problem.spec.source),
    )
