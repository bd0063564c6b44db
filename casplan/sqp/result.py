"""What an SQP solve returns: status, point, counts and the iteration log."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from casplan.status import Status

SQPStatus = Status
"""The SQP's statuses are casplan's one vocabulary (:class:`casplan.status.Status`)."""


@dataclass(frozen=True)
class IterationRecord:
    """One trust-region step (accepted, rejected, or the converging model)."""

    round: int
    """Penalty round (0-based)."""
    iteration: int
    """Accepted steps before this one."""
    merit: float
    """Exact merit at the point after this record (the new point when accepted)."""
    approx_improve: float
    """Model merit improvement predicted by the QP."""
    exact_improve: float
    """Exact merit improvement realized (0 on the converging record)."""
    trust_box: float
    """Trust box half-width Δ of this QP."""
    max_penalty: float
    """Largest constraint penalty μ."""
    max_violation: float
    """Largest constraint violation at the current point [m or rad]."""
    outcome: str
    """``accepted``, ``rejected`` or ``converged``."""
    time: float
    """Seconds since the solve started."""


@dataclass
class SQPResult:
    """The outcome of :meth:`casplan.sqp.SQP.solve`."""

    x: np.ndarray
    status: SQPStatus
    message: str
    values: np.ndarray
    """Residuals at x."""
    mu: np.ndarray
    """Final penalty per group."""
    merit: float
    max_violation: float
    """Largest violation of any constraint (nonlinear, linear or bound) [m or rad]."""
    iterations: int
    qp_solves: int
    evaluations: int
    log: list[IterationRecord] = field(default_factory=list)
    solve_time: float = 0.0
    cnt_tolerance: float = 1e-4
    """The constraint tolerance of the parameters this solve used [m or rad]."""
