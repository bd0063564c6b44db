"""Why a solve ended: one vocabulary for every back end (SQP, Ipopt) and for results."""

from __future__ import annotations

from enum import Enum


class Status(str, Enum):
    """Why a solve ended. Only ``converged`` means a local optimum with constraints satisfied.

    The SQP reports all but ``infeasible`` and ``solver_failed``, which come from Ipopt.
    """

    CONVERGED = "converged"
    """A local optimum; every constraint holds within ``cnt_tolerance``."""
    ITERATION_LIMIT = "iteration_limit"
    """The iteration cap ended a round (constraints may hold: see the violations)."""
    PENALTY_ITERATION_LIMIT = "penalty_iteration_limit"
    """Constraints still violated after the last penalty increase."""
    TIME_LIMIT = "time_limit"
    """The time budget ran out."""
    QP_FAILED = "qp_failed"
    """A QP subproblem had no solution (bounds and linear constraints infeasible, or the
    backends failed)."""
    STOPPED_BY_CALLBACK = "stopped_by_callback"
    """An iteration callback asked to stop."""
    STALLED = "stalled"
    """Merit or violation stopped falling (stall detection)."""
    EVALUATION_FAILED = "evaluation_failed"
    """A term's value or Jacobian was not finite (NaN, inf); the last finite point is returned
    and the message names the term and its row."""
    INFEASIBLE = "infeasible"
    """Ipopt found the problem locally infeasible, or its point violates a constraint."""
    SOLVER_FAILED = "solver_failed"
    """Ipopt failed otherwise (restoration failed, invalid numbers, …)."""
    BLOCKED = "blocked"
    """Online replanning: clearance could only be kept by giving up the goal constraint."""
    INVALID_INPUT = "invalid_input"
    """Online replanning: an input (obstacle, pose, current state) was rejected; the last good
    trajectory is kept."""

    def __str__(self) -> str:
        return self.value
