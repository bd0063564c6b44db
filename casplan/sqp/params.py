"""Parameters of the trust-region SQP (the sco algorithm), with casplan's defaults.

The defaults are the original's ``OptimizeProblem`` overrides (improve ratio 0.2, 40 iterations per
penalty round, μ₀ = 20, model-improvement fraction 1e-3). The optimizer never mutates this object;
per-solve state lives in :class:`casplan.sqp.solver.SQPState`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields


@dataclass(frozen=True)
class SQPParams:
    """Knobs of :func:`casplan.sqp.solve_sqp`."""

    improve_ratio_threshold: float = 0.2
    """Accept a step when exact / model merit improvement ≥ this."""
    min_trust_box_size: float = 1e-4
    """A trust box half-width below this ends the round as converged [rad or m]."""
    min_approx_improve: float = 1e-4
    """A model improvement below this ends the round as converged [merit units]."""
    min_approx_improve_frac: float = 1e-3
    """A model improvement below this fraction of the merit ends the round as converged."""
    max_iter: int = 40
    """Accepted steps per penalty round; reaching it ends the round (then the penalty check)."""
    trust_shrink_ratio: float = 0.1
    """Trust box factor on a rejected step."""
    trust_expand_ratio: float = 1.5
    """Trust box factor on an accepted step."""
    cnt_tolerance: float = 1e-4
    """Largest constraint violation [m or rad] counted as satisfied."""
    max_merit_coeff_increases: int = 5
    """Penalty rounds before giving up with ``penalty_iteration_limit``."""
    merit_coeff_increase_ratio: float = 10.0
    """Factor applied to the penalty μ of each still-violated constraint term per round."""
    merit_error_coeff: float = 20.0
    """Initial penalty μ₀ of every constraint term."""
    trust_box_size: float = 0.1
    """Initial trust box half-width Δ₀ for every variable, reset at each penalty round."""
    max_time: float = math.inf
    """Wall-clock limit of one solve [s]; reaching it gives status ``time_limit``."""
    max_qp_solves: int = 10_000
    """Safety cap on QP solves in one solve."""
    stall_iterations: int = 0
    """Abandon a solve (status ``stalled``) when the exact merit fell by less than
    ``stall_improve_frac`` over this many accepted steps, or when a penalty round did not lower
    the largest violation by 10 %; 0 turns it off. For multi-start runs: a stalled start gives
    way to the next one instead of running to the iteration cap."""
    stall_improve_frac: float = 0.01
    """Relative merit decrease over ``stall_iterations`` steps below which a solve is stalled."""
    penalty_patience: int = 3
    """End a penalty round early, and raise μ of those terms only, when a constraint term's
    violation has *stood*: in the model of each of this many accepted steps (what the QP
    chose to leave, not what the constraint's curvature added) above 10 × ``cnt_tolerance``
    (:data:`casplan.sqp.solver.STANDING`), and at the last not below what it was this many
    steps before (the round's start counts); never in the last round; 0 turns it off (the
    original's rounds, which end only when converged or at ``max_iter``). A μ too small for
    a constraint's multiplier — a reach pose within the collision cost's distance of the
    counter it reaches over, pushed off it at 20 per metre — leaves the violation standing
    while the round spends its 40 steps on the costs: the 11-DOF drive-and-reach's second
    start took 45 steps, 40 of them at a violation near 1 cm, where 10× μ met the pose in 5.
    Casplan's addition to the sco algorithm."""

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, float) and math.isnan(value):
                raise ValueError(f"SQPParams.{f.name} is NaN")
        if self.trust_box_size <= 0 or self.min_trust_box_size <= 0:
            raise ValueError("SQPParams trust box sizes must be positive")
        if not 0 < self.trust_shrink_ratio < 1 or self.trust_expand_ratio < 1:
            raise ValueError("SQPParams needs 0 < trust_shrink_ratio < 1 ≤ trust_expand_ratio")
        if self.max_iter < 1 or self.max_merit_coeff_increases < 1:
            raise ValueError("SQPParams.max_iter and max_merit_coeff_increases must be ≥ 1")
        if self.penalty_patience < 0:
            raise ValueError("SQPParams.penalty_patience must be ≥ 0")


def sqp_param_names() -> list[str]:
    """Names of the SQPParams fields."""
    return [f.name for f in fields(SQPParams)]
