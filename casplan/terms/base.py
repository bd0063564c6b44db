"""What a term builder receives (:class:`BuildContext`) and returns (:class:`Residual`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal

import casadi as ca
import numpy as np

from casplan.errors import RobotModelError, SpecError

if TYPE_CHECKING:
    from casplan.kinematics import Kinematics

Sense = Literal["eq", "ineq"]


@dataclass(frozen=True)
class Residual:
    """A block of residual rows r(x) in natural units (m, rad) with per-row weights.

    Attributes:
        expr: Column SX of the residuals, a function of the trajectory symbol.
        weights: (n_rows,) non-negative coefficients; they scale the penalty, not the residual.
        sense: ``eq`` wants r = 0 (a cost penalizes |r| or r²), ``ineq`` wants r ≤ 0 (hinge).
        labels: One label per row (e.g. ``t=3 x``) for reports.
    """

    expr: ca.SX
    weights: np.ndarray
    sense: Sense
    labels: tuple[str, ...] = field(default=())

    def __post_init__(self) -> None:
        n = self.expr.shape[0]
        if self.weights.shape != (n,):
            raise ValueError(f"residual has {n} rows but {self.weights.shape} weights")


@dataclass(frozen=True)
class BuildContext:
    """The symbols and model a term builder works with.

    Attributes:
        x: (n_steps * n_dof, 1) SX of the whole trajectory, row-major: x[t * n_dof + j].
        p: SX of the robot parameters (joints outside the group), see Kinematics.
        n_steps: Number of waypoints T.
        dofs: Names of the optimized DOFs, in column order.
        kinematics: Forward kinematics of the group.
        path: Spec path of the term being built (``costs[1]``), for error messages.
        robot: The robot.
        scene: The obstacles (a :class:`casplan.scene.Scene`), or None.
        shared: Objects shared by the terms of one problem (e.g. the collision world), so
            FCL objects and compiled functions are built once.
        fixed_steps: Waypoints whose every DOF is fixed (the start when start_fixed, steps pinned
            by a joint target); collision terms skip or clip them.
    """

    x: ca.SX
    p: ca.SX
    n_steps: int
    dofs: tuple[str, ...]
    kinematics: Kinematics
    path: str
    robot: object = None
    scene: object = None
    shared: dict = field(default_factory=dict)
    fixed_steps: frozenset[int] = frozenset()

    @property
    def n_dof(self) -> int:
        return len(self.dofs)

    def q(self, t: int) -> ca.SX:
        """The (n_dof, 1) DOF symbols of waypoint t."""
        n = self.n_dof
        return self.x[t * n : (t + 1) * n]

    def check_step(self, value: int, name: str, last: int | None = None) -> int:
        """Check a timestep field lies in [0, last] (default n_steps - 1) and return it."""
        last = self.n_steps - 1 if last is None else last
        if not 0 <= value <= last:
            raise SpecError(
                f"{self.path}.params.{name}",
                f"timestep {value} out of range: expected 0..{last} (n_steps = {self.n_steps})",
            )
        return value

    def link_pose(self, link: str, t: int) -> ca.SX:
        """The (4, 4) symbolic world pose of ``link`` at waypoint t."""
        try:
            fk = self.kinematics.link_transform(link)
        except RobotModelError as err:
            raise SpecError(f"{self.path}.params.link", str(err)) from err
        return fk(self.q(t), self.p)
