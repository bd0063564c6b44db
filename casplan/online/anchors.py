"""Plans worth returning to: the converged full solves of a replanner.

An obstacle that passes and leaves pushes a replanned trajectory into another local optimum
(the gantry, say, parked farther along its rail), and single SQP steps per tick do not bring it
back. A replanner therefore keeps the plans of its converged full solves ("anchors") and, on
every :data:`EVERY`-th quiet tick (the plan feasible, the step finding nothing better),
evaluates one of them in the scene as it is now — one evaluation of the rows, taking turns —:
an anchor with the plan's start, feasible within tolerance and with a merit lower by more than
:data:`GAIN`, replaces the plan.
"""

from __future__ import annotations

import numpy as np

from casplan.sqp.incremental import IncrementalSQP

GAIN = 0.01
"""Relative merit decrease an anchor must bring to replace the plan."""
EVERY = 5
"""Quiet ticks between two anchor evaluations."""
KEEP = 8
"""Anchors kept: a new one replaces the nearest old one once there are this many."""
START_TOL = 1e-4
"""Largest difference of an anchor's start from the plan's [rad or m]."""


class Anchors:
    """The anchors of a replanner (see the module docstring).

    Args:
        sqp: The replanner's stepped SQP (its problem evaluates anchors; its point is moved).
        tolerance: Largest constraint violation of a feasible anchor [m or rad].
    """

    def __init__(self, sqp: IncrementalSQP, tolerance: float) -> None:
        self.sqp, self.tolerance = sqp, tolerance
        self.plans: list[np.ndarray] = []
        self._turn = self._quiet = 0
        self.recalled = 0
        """Times an anchor replaced the plan."""

    def add(self, x: np.ndarray) -> None:
        """Keep the plan x (flat) of a converged full solve."""
        plan = np.array(x, float)
        if len(self.plans) >= KEEP:
            nearest = int(np.argmin([np.abs(p - plan).max() for p in self.plans]))
            self.plans.pop(nearest)
        self.plans.append(plan)

    def recall(self, start: slice) -> bool:
        """Try one anchor (in turn) at the current scene; True when it replaced the plan.

        Args:
            start: The variables of the first waypoint (an anchor must start where the plan
                does).
        """
        self._quiet += 1
        if not self.plans or self._quiet % EVERY:
            return False
        self._turn = (self._turn + 1) % len(self.plans)
        plan = self.plans[self._turn]
        sqp = self.sqp
        if np.abs(plan[start] - sqp.x[start]).max() > START_TOL:
            return False
        values, jac = sqp.problem.evaluate(plan)
        sqp.evaluations += 1
        if sqp.violations(values).max(initial=0.0) > self.tolerance:
            return False
        if sqp.merit(values) >= (1 - GAIN) * sqp.merit():
            return False
        sqp.move_to(plan, values, jac)
        self.recalled += 1
        return True
