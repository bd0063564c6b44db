"""What an SQP solve returns: status, point, counts and the iteration log."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum

import numpy as np


class SQPStatus(str, Enum):
    """Why a solve ended. Only ``converged`` means a local optimum with constraints satisfied."""

    CONVERGED = "converged"
    ITERATION_LIMIT = "iteration_limit"
    PENALTY_ITERATION_LIMIT = "penalty_iteration_limit"
    TIME_LIMIT = "time_limit"
    QP_FAILED = "qp_failed"
    STOPPED_BY_CALLBACK = "stopped_by_callback"
    STALLED = "stalled"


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
