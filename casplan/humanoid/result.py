"""What :func:`casplan.humanoid.plan_walk` returns: one trajectory with its phases."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from casplan.problem import Problem
    from casplan.result import Result

FORMAT = "casplan-walk-v1"


@dataclass
class PhaseReport:
    """One phase of a walk.

    Attributes:
        name: What the phase does (``step 1: shift onto the right foot``).
        kind: The phase problem: ``shift``, ``swing_left`` or ``swing_right``.
        step: The step it belongs to (1, 2, …).
        status: The solve's status (``converged`` …).
        success: Converged, constraints within tolerance, proved free of self-collision.
        max_violation: Largest constraint violation [m or rad].
        worst_constraint: The constraint term with that violation ("" when none is violated).
        min_support_margin_m: Smallest distance of the COM's ground projection inside the
            support polygon over the phase's constrained waypoints [m] (negative: outside).
        first, last: Its waypoints in the walk's trajectory (inclusive; ``first`` is the last
            waypoint of the phase before).
        parameters: The term parameters it was solved with.
        support: (k, 2) vertices of the polygon of the feet on the ground [m] (for drawing).
        solve_s: Seconds of the solve, its dense check included when it ran before the next
            phase (a background certificate's seconds are ``result.timings["check"]``).
        problem: The phase problem (the same object for every phase of a kind).
        result: The solve's :class:`casplan.Result`.
    """

    name: str
    kind: str
    step: int
    status: str
    success: bool
    max_violation: float
    worst_constraint: str
    min_support_margin_m: float
    first: int
    last: int
    parameters: dict[str, np.ndarray]
    support: np.ndarray
    solve_s: float
    problem: Problem | None = field(default=None, repr=False)
    result: Result | None = field(default=None, repr=False)

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "kind": self.kind, "step": self.step, "status": self.status,
                "success": self.success, "max_violation": self.max_violation,
                "worst_constraint": self.worst_constraint,
                "min_support_margin_m": self.min_support_margin_m, "first": self.first,
                "last": self.last, "solve_s": self.solve_s,
                "parameters": {k: np.asarray(v).tolist() for k, v in self.parameters.items()},
                "support": np.asarray(self.support).tolist()}


@dataclass
class WalkResult:
    """A planned walk.

    Attributes:
        trajectory: (n, n_dof) DOF values of every waypoint of every phase, in order [rad, m].
        dofs: Its columns.
        phases: One report per phase solved, in order (a failed phase ends the walk).
        solver: ``ipopt``, ``sqp/osqp`` …
        timings: Seconds: ``compile`` (0 when the phases were given built), ``solve`` (every
            phase's solve, with its dense check when it did not run in the background),
            ``total``.
        success: Every phase of every step succeeded.
        message: ``planned N steps`` or which phase failed, how and by how much.
    """

    trajectory: np.ndarray
    dofs: list[str]
    phases: list[PhaseReport]
    solver: str
    timings: dict[str, float]
    success: bool
    message: str

    @property
    def phase_of(self) -> np.ndarray:
        """(n,) index of the phase of each waypoint (a phase's first waypoint is the last of
        the phase before; it counts there)."""
        out = np.zeros(len(self.trajectory), dtype=int)
        for i, phase in enumerate(self.phases):
            out[phase.first + (1 if i else 0) : phase.last + 1] = i
        return out

    def summary(self) -> str:
        """The message, then one line per phase: status, violation, support margin, time."""
        lines = [self.message, f"{'phase':<40} {'status':<12} {'violation':>9} "
                               f"{'margin mm':>9} {'ms':>7}"]
        for p in self.phases:
            lines.append(f"{p.name:<40} {p.status:<12} {p.max_violation:>9.1e} "
                         f"{p.min_support_margin_m * 1e3:>9.1f} {p.solve_s * 1e3:>7.1f}")
        t = self.timings
        lines.append(f"compile {t.get('compile', 0.0):.3f} s, solve {t['solve']:.3f} s, "
                     f"total {t['total']:.3f} s ({self.solver})")
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        return {"format": FORMAT, "success": self.success, "message": self.message,
                "solver": self.solver, "dofs": list(self.dofs),
                "trajectory": np.asarray(self.trajectory).tolist(), "timings": self.timings,
                "phases": [p.to_dict() for p in self.phases]}

    def to_json(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.to_dict(), indent=1))
