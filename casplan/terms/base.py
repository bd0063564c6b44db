"""What a term builder receives (:class:`BuildContext`) and returns (:data:`TermOutput`).

A builder returns a list of :class:`Residual` (smooth rows, compiled into the problem's CasADi
block) and :class:`ExternalTerm` (rows computed outside the graph, such as collision, whose block
is made once the problem's fixed waypoints are known).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal, Protocol

import casadi as ca
import numpy as np

from casplan.errors import RobotModelError, SpecError
from casplan.parameters import ParameterRegistry

if TYPE_CHECKING:
    from casplan.blocks import RowBlock
    from casplan.collision.context import CollisionContext
    from casplan.kinematics import Kinematics
    from casplan.robot import Robot
    from casplan.scene import Scene
    from casplan.sqp.model import RowKind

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


class ExternalTerm(Protocol):
    """Rows computed outside the CasADi graph (collision): a block made at the end of building,
    when the problem's fixed waypoints are known."""

    def make_block(self, group: int, kind: RowKind, fixed_steps: frozenset[int]) -> RowBlock:
        """The term's row block (group id, RowKind of its rows, waypoints pinned by bounds or
        linear equalities)."""
        ...


TermOutput = Residual | ExternalTerm
"""What a term builder returns a list of."""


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
        scene: The obstacles.
        collision: The problem's collision context (world and link Jacobians, built once).
        parameters: Where term parameters are declared (see :meth:`parameter`).
    """

    x: ca.SX
    p: ca.SX
    n_steps: int
    dofs: tuple[str, ...]
    kinematics: Kinematics
    path: str
    robot: Robot
    scene: Scene
    collision: CollisionContext
    parameters: ParameterRegistry = field(default_factory=ParameterRegistry)

    def parameter(self, name: str, value: object) -> ca.SX:
        """A term parameter (default ``value``) that a solve may change without rebuilding."""
        return self.parameters.add(name, value)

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


def resolve_timesteps(
    value: int | list[int] | None, ctx: BuildContext, default: str, name: str = "timestep"
) -> list[int]:
    """The waypoints a ``timestep`` field names: one index, a list, or None for the default.

    Args:
        value: The field's value.
        ctx: The build context (for n_steps and the spec path).
        default: ``all`` (every waypoint) or ``last`` when ``value`` is None.
        name: The field's name, for errors.

    Raises:
        SpecError: An empty list, an index out of range or a repeated index.
    """
    if value is None:
        return list(range(ctx.n_steps)) if default == "all" else [ctx.n_steps - 1]
    if isinstance(value, int):
        return [ctx.check_step(value, name)]
    if not value:
        raise SpecError(f"{ctx.path}.params.{name}", "expected at least one timestep, got []")
    steps = [ctx.check_step(t, f"{name}[{i}]") for i, t in enumerate(value)]
    if len(set(steps)) != len(steps):
        raise SpecError(f"{ctx.path}.params.{name}", f"repeated timesteps in {steps}")
    return steps
