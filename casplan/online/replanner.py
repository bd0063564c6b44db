"""Online replanning: one problem built once, stepped every control tick as obstacles move.

A :class:`Replanner` keeps everything a solve builds alive between ticks: the compiled CasADi
Functions (buffered, :class:`~casplan.online.rows.OnlineRows`), the FCL objects of the collision
world, the convex model's index arrays and one OSQP setup whose values are updated in place and
warm-started (:class:`~casplan.sqp.incremental.IncrementalSQP` with
:class:`~casplan.qp.inplace.InPlaceOSQP`). Obstacles move through the problem's
:class:`~casplan.collision.CollisionContext` (:meth:`Replanner.update_obstacle`), the one way the
scene changes after building; nothing is rebuilt.

The first :meth:`Replanner.step` solves to convergence. Every later one re-evaluates the rows at
the last plan (the obstacles moved), resets the trust box and runs ``iterations`` SQP iterations
— more while a constraint is violated beyond ``tolerance``, within ``max_iterations`` and the
time budget; a warm start violating a constraint by more than ``resolve_above`` (an obstacle that
jumped) is solved to convergence again. A tick whose plan is already feasible solves one damped
model (a proximal term, ``prox``) and carries its trust box over to the next quiet tick. With
``shift`` the plan is time-shifted first (receding horizon). When clearance and the goal
conflict, safety wins (:mod:`casplan.online.policy`): clearance still violated after the
iterations relaxes the goal's penalties towards a cost (``goal_relax``) before any collision
penalty is raised, the tick goes on until clearance holds and says ``blocked``. Converged full
solves are kept as anchors to return to (:mod:`casplan.online.anchors`). Bad input raises
:class:`~casplan.online.settings.OnlineInputError`; the replanner keeps its last good
trajectory and says so in :attr:`Replanner.status`.
"""

from __future__ import annotations

import math
import time
from typing import Any, NoReturn

import numpy as np

from casplan.errors import CasplanError
from casplan.online.anchors import Anchors
from casplan.online.policy import Penalties, term_masks
from casplan.online.rows import OnlineRows
from casplan.online.settings import OnlineInputError, OnlineSettings, Tick
from casplan.problem import Problem
from casplan.qp import make_backend
from casplan.qp.inplace import InPlaceOSQP
from casplan.scene import Obstacle
from casplan.sqp.incremental import IncrementalSQP, StepOutcome
from casplan.status import Status


class Replanner:
    """Replans one problem every tick against moving obstacles (see the module docstring).

    Args:
        problem: The frozen problem (its scene's obstacles are what moves).
        settings: How ticks run (default :class:`OnlineSettings`).

    Attributes:
        trajectory: (n_steps, n_dof) the current plan (the last good one).
        status: The last tick's status, or ``invalid_input`` after a rejected input.
        message: Why, in words.
        ticks: Ticks run so far.
    """

    def __init__(self, problem: Problem, settings: OnlineSettings | None = None) -> None:
        self.problem, self.settings = problem, settings or OnlineSettings()
        self.rows = OnlineRows(problem)
        self.backend = InPlaceOSQP(**self.settings.qp_options)
        self.sqp = IncrementalSQP(self.rows, self.settings.sqp, self.backend,
                                  fallback=make_backend("clarabel"), prox=self.settings.prox)
        self.masks = term_masks(problem, self.settings.start_parameter)
        self.penalties = Penalties(self.sqp, self.masks, self.settings)
        self.anchors = Anchors(self.sqp, self.settings.tolerance)
        self.context = problem.collision
        self.trajectory = np.array(problem.x_init, dtype=float)
        self.status: Status | None = None
        self.message = "not started"
        self.ticks = 0
        self.last: Tick | None = None
        self._carry: float | None = None
        self.sqp.reset(self.trajectory.ravel())

    # ------------------------------------------------------------------------- the scene

    def update_obstacle(self, name: str, pose: Any) -> None:
        """Move obstacle ``name`` to the world pose ``pose`` (4, 4) for the next tick.

        Raises:
            OnlineInputError: An unknown obstacle or a pose that is not a finite rigid
                transform (the plan and the scene stay as they were).
        """
        self._guard(f"update_obstacle('{name}')",
                    lambda: self.context.move_obstacle(name, pose))

    def add_obstacle(self, obstacle: Obstacle) -> None:
        """Add an obstacle to the scene (its FCL pieces are built once, now)."""
        self._guard(f"add_obstacle('{obstacle.name}')",
                    lambda: self.context.add_obstacle(obstacle))

    def remove_obstacle(self, name: str) -> Obstacle:
        """Remove obstacle ``name`` from the scene and return it."""
        out: list[Obstacle] = []
        self._guard(f"remove_obstacle('{name}')",
                    lambda: out.append(self.context.remove_obstacle(name)))
        return out[0]

    def _guard(self, where: str, action) -> None:
        try:
            action()
        except CasplanError as err:
            self._reject(f"{where}: {err}")

    def _reject(self, message: str) -> NoReturn:
        self.status = Status.INVALID_INPUT
        self.message = f"{message}; the replanner keeps its last good trajectory"
        raise OnlineInputError(self.message)

    # ------------------------------------------------------------------------- a tick

    def step(self, current_state: Any = None, budget: float | None = None) -> Tick:
        """One tick: the next plan against the obstacles as they are now.

        Args:
            current_state: (n_dof,) where the robot is: the plan's new start (default: the
                plan's first waypoint).
            budget: Seconds for this tick (default: ``settings.budget``); iterations stop
                once it is spent (at least one model is solved).

        Returns:
            The tick (its ``trajectory`` is also :attr:`trajectory`).

        Raises:
            OnlineInputError: A current state of the wrong size, not finite or outside the
                joint limits (the plan stays as it was).
        """
        start = time.perf_counter()
        state = None if current_state is None else self._check_state(current_state)
        limit = self.settings.budget if budget is None else budget
        deadline = None if limit is None else start + limit
        before = self._counters()
        good = self.trajectory.copy()
        self._prepare(state)
        full = self.ticks == 0 or self._violation() > self.settings.resolve_above
        self.sqp.model.prox = 0.0 if full else self.settings.prox  # full solves: the sco model
        outcome = self._converge(deadline) if full else self._iterate(deadline)
        quiet = outcome.outcome in ("rejected", "converged") and not self.penalties.blocked
        if full and outcome.outcome == "converged" and self._violation() <= self.settings.tolerance:
            self.anchors.add(self.sqp.x)
        elif not full and quiet and self.settings.recall and \
                self._violation() <= self.settings.tolerance:
            self.anchors.recall(slice(0, self.problem.n_dof))
        return self._finish(outcome, full, good, start, before)

    def _check_state(self, state: Any) -> np.ndarray:
        kin = self.problem.kinematics
        try:
            q = np.asarray(state, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            self._reject(f"step(current_state): not numbers: {state!r}")
        if q.size != kin.n_dof or not np.all(np.isfinite(q)):
            self._reject(f"step(current_state): expected {kin.n_dof} finite values, got "
                         f"{q.tolist()}")
        outside = np.flatnonzero((q < kin.lower - 1e-9) | (q > kin.upper + 1e-9))
        if outside.size:
            j = int(outside[0])
            self._reject(f"step(current_state): {self.problem.dofs[j]} = {q[j]:.6g} is outside "
                         f"its limits [{kin.lower[j]:.6g}, {kin.upper[j]:.6g}]")
        return q

    def _prepare(self, state: np.ndarray | None) -> None:
        """The warm start: the plan (time-shifted), its start set, evaluated at the new scene."""
        X = self.trajectory.copy()
        if self.settings.shift and self.ticks > 0:
            X = np.vstack([X[1:], X[-1:]])
        if state is not None:
            X[0] = state
            if self.rows.start_pinned:  # start_fixed: the bounds follow the robot
                self.rows.pin_start(state)
        elif self.rows.start_pinned:
            X[0] = self.rows.lower[: self.problem.n_dof]
        name = self.settings.start_parameter
        if name is not None and name in self.problem.parameters.by_name:
            self.rows.set_parameter(name, X[0])
        self.sqp.move_to(np.clip(X.ravel(), self.rows.lower, self.rows.upper))

    def _iterate(self, deadline: float | None) -> StepOutcome:
        """The ordinary tick: ``iterations`` steps, more while violations exceed tolerance; a
        conflict of clearance and goal blocks the goal and goes on until clearance holds."""
        s = self.settings
        feasible = self._violation() <= s.tolerance
        box = self._carry if feasible and self._carry is not None else s.trust_box
        outcome = self._steps(box, s.max_iterations, s.iterations, deadline)
        self._carry = self._next_box(outcome, box) if feasible else None
        if self._conflict():
            self.penalties.block()
            outcome = self._steps(s.trust_box, s.max_iterations, 1, deadline)
        if outcome.outcome == "converged" and self.penalties.raise_round():
            outcome = self._steps(s.trust_box, s.max_iterations, 1, deadline)
        return outcome

    def _next_box(self, outcome: StepOutcome, box: float) -> float | None:
        """The box the next feasible tick starts from: the trust region carried over quiet
        ticks (shrunk after a rejection, kept after convergence, grown after a step)."""
        s = self.settings
        if outcome.outcome == "rejected":
            shrunk = outcome.trust_box
            return shrunk if shrunk >= s.sqp.min_trust_box_size else None
        if outcome.outcome == "converged":
            return box
        if outcome.outcome == "accepted":
            grown = outcome.trust_box * s.sqp.trust_expand_ratio
            return None if grown >= s.trust_box else grown
        return None

    def _steps(self, box: float, most: int, least: int, deadline: float | None) -> StepOutcome:
        """SQP steps from box Δ: at least ``least`` (unless one fails to move), then on while
        a constraint (the goal excepted while blocked) is violated beyond tolerance. From a
        feasible plan a step solves one model only: a rejected one ends the tick, and the next
        feasible tick goes on from the shrunk box (the trust-region loop spread over quiet
        ticks); a tick whose warm start violates a constraint starts from the full box."""
        s = self.settings
        outcome = StepOutcome("converged", math.nan, 0.0, 0.0, box, 0)
        for k in range(most):
            feasible = self._violation() <= s.tolerance
            outcome = self.sqp.step(box, deadline, 1 if feasible and k + 1 >= least else None)
            if outcome.outcome != "accepted":
                break
            box = min(outcome.trust_box * s.sqp.trust_expand_ratio, s.trust_box)
            if k + 1 >= least and self._violation() <= s.tolerance:
                break
            if deadline is not None and time.perf_counter() > deadline:
                break
        return outcome

    def _converge(self, deadline: float | None) -> StepOutcome:
        """Solve to convergence: penalty rounds of trust-region iterations. Clearance still
        violated after a round blocks the goal (safety first) before any penalty rises."""
        pr = self.settings.sqp
        outcome = StepOutcome("converged", math.nan, 0.0, 0.0, pr.trust_box_size, 0)
        for _ in range(pr.max_merit_coeff_increases + 1):
            box = pr.trust_box_size
            for _ in range(pr.max_iter):
                outcome = self.sqp.step(box, deadline)
                if outcome.outcome != "accepted":
                    break
                box = outcome.trust_box * pr.trust_expand_ratio
            if outcome.outcome in ("time_limit", "qp_failed"):
                break
            if self._conflict():
                self.penalties.block()
            elif not self.penalties.raise_round():
                break
        return outcome

    def _conflict(self) -> bool:
        viol = self.sqp.violations()
        return self.penalties.conflict(float(viol[self.masks.collision].max(initial=0.0)))

    def _violation(self) -> float:
        viol = self.sqp.violations()
        if self.penalties.blocked:
            viol = np.where(self.masks.goal, 0.0, viol)
        return float(viol.max(initial=0.0))

    # ------------------------------------------------------------------------- the result

    def _counters(self) -> dict[str, float]:
        out = dict(self.rows.seconds)
        out["qp"] = self.sqp.qp_seconds
        out["qp_solves"], out["accepted"] = self.sqp.qp_solves, self.sqp.accepted
        return out

    def _finish(self, outcome: StepOutcome, full: bool, good: np.ndarray, start: float,
                before: dict) -> Tick:
        s, m = self.settings, self.masks
        viol = self.sqp.violations()
        goal = float(viol[m.goal].max(initial=0.0))
        collision = float(viol[m.collision].max(initial=0.0))
        worst = float(viol.max(initial=0.0))
        kept = outcome.outcome == "qp_failed"
        if kept:
            self.sqp.move_to(good.ravel())
        self.trajectory = self.sqp.x.reshape(self.trajectory.shape).copy()
        status, message = self._status(outcome, goal, collision, worst, full)
        self.status, self.message = status, message
        seconds = time.perf_counter() - start
        after = self._counters()
        timings = {k: after[k] - before[k] for k in ("casadi", "collision", "other", "qp")}
        timings["rest"] = max(seconds - sum(timings.values()), 0.0)
        tick = Tick(self.ticks, self.trajectory.copy(), status, message, worst <= s.tolerance,
                    kept, full, int(after["accepted"] - before["accepted"]),
                    int(after["qp_solves"] - before["qp_solves"]), seconds, timings, worst, goal,
                    collision)
        self.ticks += 1
        self.last = tick
        return tick

    def _status(self, outcome: StepOutcome, goal: float, collision: float, worst: float,
                full: bool) -> tuple[Status, str]:
        s = self.settings
        if outcome.outcome == "qp_failed":
            return Status.QP_FAILED, f"{outcome.message}; the last good trajectory is kept"
        self.penalties.after_tick(goal, collision, outcome)
        if self.penalties.blocked:
            return Status.BLOCKED, (f"the goal is blocked: clearance kept (collision violation "
                                    f"{collision:.3g}), goal violated by {goal:.3g}")
        if outcome.outcome == "time_limit" and worst > s.tolerance:
            return Status.TIME_LIMIT, f"the budget ran out with a violation of {worst:.3g}"
        if outcome.outcome == "converged" and worst <= s.tolerance:
            return Status.CONVERGED, "converged; constraints within tolerance"
        what = "a full solve" if full else f"{s.iterations} iteration(s)"
        return Status.ITERATION_LIMIT, f"{what}; largest violation {worst:.3g}"
