"""What an online replanner is told (:class:`OnlineSettings`) and what a tick returns
(:class:`Tick`)."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from casplan.errors import CasplanError
from casplan.sqp.params import SQPParams
from casplan.status import Status

DEFAULT_SQP = SQPParams(trust_box_size=0.1, merit_error_coeff=10.0,
                        improve_ratio_threshold=0.25, min_approx_improve_frac=1e-3)
"""tesseract's trust-region parameters (online_planning_reference.md §4.4), except the trust box:
0.1 instead of 0.01, which is too small to regain clearance against an obstacle moving up to
9 cm per tick."""

DEFAULT_QP = {"eps_abs": 1e-4, "eps_rel": 1e-4, "polishing": False, "check_termination": 5,
              "max_iter": 4000}
"""OSQP settings of a tick: tolerances 1e-4 (tighter ones cost more than they bring), no
polishing (it mostly fails or is not needed on these QPs, at 60 µs), convergence checked every
5 ADMM iterations (a warm-started QP that barely changed stops early)."""


class OnlineInputError(CasplanError, ValueError):
    """A replanner input was rejected (unknown obstacle, a non-finite pose, a current state
    outside the joint limits …); the replanner keeps its last good trajectory."""


@dataclass(frozen=True)
class OnlineSettings:
    """How a :class:`~casplan.online.Replanner` ticks.

    Attributes:
        iterations: SQP iterations per tick (each one convexification and its trust-region
            loop).
        trust_box: Trust box half-width Δ every tick starts from [rad or m] (reset each tick,
            as tesseract's online example resets its box).
        tolerance: A tick goes on past ``iterations`` while a constraint is violated by more
            than this [m or rad], within ``max_iterations`` and the budget.
        resolve_above: A tick whose warm start violates a constraint by more than this
            [m or rad] — an obstacle that jumped — solves to convergence instead (penalty
            rounds, within the budget), as the first call does.
        max_iterations: Cap on SQP iterations of one ordinary tick.
        budget: Seconds per tick when :meth:`~casplan.online.Replanner.step` is given none
            (None: no time limit besides the iteration caps).
        shift: Time-shift every tick (receding horizon): drop the executed first waypoint and
            repeat the last.
        goal_relax: Factor on the goal terms' penalties while the goal is blocked: they become
            a weak, cost-like pull and clearance wins.
        goal_mu_max: Largest penalty μ of a goal term; a goal still violated there (clearance
            kept, no more progress) is blocked.
        recall: Return to the plan of a converged full solve when it is feasible and better
            again (:mod:`casplan.online.anchors`): one extra evaluation on quiet ticks.
        start_parameter: The term parameter holding the trajectory's start (see the ``parameter``
            option of ``joint_pos``); None when the problem has none.
        prox: Proximal weight ρ of the SQP's model in ordinary ticks
            (:class:`casplan.sqp.inplace_model.InPlaceModel`: ½ ρ s ‖x − x₀‖² added to each QP, s
            the largest penalty weight): damped steps that the linear model predicts well, and
            QPs that ADMM solves in far fewer iterations. Full solves use the plain sco model
            (damped steps would need many more iterations there).
        sqp: SQP parameters (trust region, thresholds, μ₀, penalty rounds of full solves).
        qp_options: OSQP settings of the in-place backend.
    """

    iterations: int = 1
    trust_box: float = 0.1
    tolerance: float = 0.01
    resolve_above: float = 0.25
    max_iterations: int = 50
    budget: float | None = None
    shift: bool = False
    goal_relax: float = 0.1
    goal_mu_max: float = 100.0
    recall: bool = True
    prox: float = 0.3
    start_parameter: str | None = "start"
    sqp: SQPParams = DEFAULT_SQP
    qp_options: dict = field(default_factory=lambda: dict(DEFAULT_QP))

    def __post_init__(self) -> None:
        checks = [("iterations", self.iterations >= 1), ("trust_box", self.trust_box > 0),
                  ("tolerance", self.tolerance > 0), ("resolve_above", self.resolve_above > 0),
                  ("max_iterations", self.max_iterations >= self.iterations),
                  ("budget", self.budget is None or self.budget > 0),
                  ("goal_relax", 0 < self.goal_relax <= 1), ("goal_mu_max", self.goal_mu_max > 0),
                  ("prox", self.prox >= 0)]
        for name, ok in checks:
            if not ok:
                raise CasplanError(f"OnlineSettings.{name}: invalid value "
                                   f"{getattr(self, name)!r}")

    def with_(self, **changes: object) -> OnlineSettings:
        """A copy with some fields changed."""
        return replace(self, **changes)  # type: ignore[arg-type]


@dataclass(frozen=True)
class Tick:
    """One :meth:`~casplan.online.Replanner.step`.

    Attributes:
        index: Ticks before this one (0: the first call, a full solve).
        trajectory: (n_steps, n_dof) the plan after the tick (a copy).
        status: ``converged`` (the SQP converged, constraints within tolerance),
            ``iteration_limit`` (the tick's iterations ran; see ``feasible``), ``time_limit``,
            ``blocked`` (clearance kept, goal given up), ``qp_failed`` or ``invalid_input``
            (the last good trajectory kept).
        message: Why, in words.
        feasible: Every constraint holds within the tolerance (the model's view: collision at
            the waypoints and swept segments it checks).
        kept_last: The trajectory is the last good one (nothing new was accepted).
        full_solve: The tick solved to convergence (the first, or after a jump).
        iterations: Accepted SQP steps; qp_solves: QPs solved.
        seconds: Wall time of the tick [s]; timings: by part [s] — ``collision`` and
            ``casadi`` (evaluating the rows), ``other`` (other row blocks), ``qp`` (filling,
            updating and solving the model QPs) and ``rest`` (the SQP's and the tick's own work).
        max_violation: Largest constraint violation [m or rad]; goal_violation: of the goal
            terms; collision_violation: of the collision terms.
    """

    index: int
    trajectory: np.ndarray
    status: Status
    message: str
    feasible: bool
    kept_last: bool
    full_solve: bool
    iterations: int
    qp_solves: int
    seconds: float
    timings: dict
    max_violation: float
    goal_violation: float
    collision_violation: float
