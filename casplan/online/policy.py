"""Which terms are the goal, which keep clearance, and how their penalties are managed online.

With ℓ1 penalties a constraint holds exactly once its weight μ·w exceeds its multiplier, and
of two constraints that conflict the one with the larger weight per unit of violation wins. A
replanner raises penalties sparingly — in penalty rounds of a full solve, for violations beyond
a tenth of its tolerance, goal terms up to ``goal_mu_max`` —, since QPs with large weights are
slow and inaccurate for ADMM.

When clearance and the goal conflict, safety wins: iterations (or a penalty round of a full
solve) that end with a collision term still violated beyond tolerance mark the goal *blocked*
before any collision penalty is raised, and so does a tick that converged with the goal violated
at its largest penalty while clearance holds. A blocked goal's penalties get the factor
``goal_relax`` (:attr:`casplan.sqp.incremental.IncrementalSQP.factors`, the weight-factor view of
:class:`casplan.problem.ProblemView` without a new QP): a weak, cost-like pull, so clearance
wins; the tick goes on until clearance holds. The goal is unblocked once it is reached again, and
after every :data:`UNBLOCK_EVERY`-th blocked tick the next tick tries it in full (an ordinary
tick: a conflict blocks it again within that tick).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from casplan.online.settings import OnlineSettings
from casplan.problem import Problem
from casplan.sqp.incremental import IncrementalSQP, StepOutcome

MU_CAP = 1e3
"""Largest penalty μ a replanner reaches (QPs with huge weights solve slowly and badly)."""
UNBLOCK_EVERY = 10
"""Blocked ticks between two tries of the goal's full penalties."""


@dataclass(frozen=True)
class TermMasks:
    """(n_groups,) masks of a problem's terms.

    Attributes:
        goal: Constraint terms that are not collision, the start, or ``dofs_fixed``.
        collision: Collision constraint terms.
        start: The term holding the start parameter.
        constraint: Every constraint term.
    """

    goal: np.ndarray
    collision: np.ndarray
    start: np.ndarray
    constraint: np.ndarray


def term_masks(problem: Problem, start_parameter: str | None) -> TermMasks:
    """The goal, collision and start terms of a problem (see :class:`TermMasks`)."""
    by_path = {t.path: t for t in problem.spec.terms}
    constraint = np.array([t.role == "constraint" for t in problem.terms])
    collision = constraint & np.array([t.type == "collision" for t in problem.terms])
    start = np.array([
        t.path in by_path and start_parameter is not None
        and getattr(by_path[t.path].params, "parameter", None) == start_parameter
        for t in problem.terms])
    other = np.array([t.type == "dofs_fixed" for t in problem.terms])
    return TermMasks(constraint & ~collision & ~start & ~other, collision, start, constraint)


class Penalties:
    """The penalty rules of a replanner (see the module docstring).

    Args:
        sqp: The stepped SQP (its μ and factors are changed in place).
        masks: The problem's term masks.
        settings: The replanner's settings.

    Attributes:
        blocked: Whether the goal is blocked now.
    """

    def __init__(self, sqp: IncrementalSQP, masks: TermMasks, settings: OnlineSettings) -> None:
        self.sqp, self.masks, self.settings = sqp, masks, settings
        self.blocked = False
        self.blocked_ticks = 0

    def raise_round(self) -> bool:
        """One penalty round: μ ← ratio·μ of every constraint term violated beyond a tenth of
        the tolerance (goal terms up to ``goal_mu_max``, none while blocked). False when
        nothing is violated or nothing could be raised."""
        viol = self.sqp.violations()
        violated = self.masks.constraint & (viol > 0.1 * self.settings.tolerance)
        if self.blocked:
            violated &= ~self.masks.goal
        if not violated.any():
            return False
        old = self.sqp.mu.copy()
        caps = np.where(self.masks.goal, self.settings.goal_mu_max, MU_CAP)
        ratio = self.settings.sqp.merit_coeff_increase_ratio
        self.sqp.mu = np.where(violated, np.maximum(np.minimum(old * ratio, caps), old), old)
        return bool(np.any(self.sqp.mu > old))

    def goal_capped(self) -> bool:
        """Whether every goal term's penalty is at ``goal_mu_max`` (or there is none)."""
        m = self.masks.goal
        return bool(np.all(self.sqp.mu[m] >= self.settings.goal_mu_max * (1 - 1e-9)))

    def conflict(self, collision: float) -> bool:
        """Clearance violated beyond tolerance while a goal could be what prevents it."""
        return collision > self.settings.tolerance and bool(self.masks.goal.any()) and \
            not self.blocked

    def after_tick(self, goal: float, collision: float, outcome: StepOutcome) -> None:
        """Update the blocked state after a tick's iterations (see the module docstring)."""
        tol = self.settings.tolerance
        if self.blocked:
            self.blocked_ticks += 1
            if goal <= tol or self.blocked_ticks % UNBLOCK_EVERY == 0:
                self._set(False)  # reached, or try the goal in full again (a conflict blocks)
            return
        stuck = (outcome.outcome == "converged" and goal > tol and collision <= tol
                 and self.goal_capped())
        if self.conflict(collision) or stuck:
            self._set(True)

    def block(self) -> None:
        """Mark the goal blocked now (a conflict found within a tick)."""
        self._set(True)

    def _set(self, blocked: bool) -> None:
        if blocked and not self.blocked:
            self.blocked_ticks = 0
        self.blocked = blocked
        factor = self.settings.goal_relax if blocked else 1.0
        self.sqp.factors = np.where(self.masks.goal, factor, 1.0)
