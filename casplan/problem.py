"""A compiled trajectory optimization problem: built once (:mod:`casplan.building`), then frozen.

The trajectory is one vector x of n_steps × n_dof values, row-major (x[t * n_dof + j]). Smooth
terms are rows of one CasADi Function over the whole trajectory; collision and Python-function
terms are row blocks computed outside the graph; affine constraints (joint targets,
joint_vel_limits, dofs_fixed) are hard linear rows; joint limits and a fixed start are bounds.

What may change between solves is an argument of the solve, never the problem: a
:class:`ProblemView` combines the problem with per-solve settings (term parameter values, a
weight factor per term group, a sweep-step override) and is what the SQP sees. The one thing that
changes between ticks of online replanning — obstacle poses — goes through
:meth:`casplan.collision.CollisionContext.move_obstacle`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, Any

import numpy as np
import scipy.sparse as sp

from casplan.assembly import LinearGroup, LinearRows, TermInfo
from casplan.blocks import DEFAULT_OPTIONS, BlockSource, BlockStack, EvalOptions, RowBlock
from casplan.errors import CasplanError
from casplan.parameters import ParameterSet
from casplan.sqp.model import RowInfo

if TYPE_CHECKING:
    from casplan.collision.context import CollisionContext
    from casplan.kinematics import Kinematics
    from casplan.robot import Robot
    from casplan.scene import Scene
    from casplan.spec import ProblemSpec


class StartOutsideLimitsWarning(UserWarning):
    """The start state lies outside a joint's limits; the start stays, later waypoints obey."""


class StartInCollisionWarning(UserWarning):
    """The start state is in collision; the solve still runs and its check says if it got out."""


class NoCollisionTermWarning(UserWarning):
    """The scene has obstacles but the problem has no collision term: nothing keeps the motion
    clear of them (the dense check still runs and decides success)."""


FROZEN = ("a Problem is frozen once built; add Python terms on a ProblemBuilder before "
          "build(): builder = casplan.builder(spec, robot); builder.{}(...); "
          "problem = builder.build()")


def _readonly(a: np.ndarray) -> np.ndarray:
    out = np.array(a, dtype=float)
    out.flags.writeable = False
    return out


@dataclass(frozen=True, eq=False)
class Problem:
    """A compiled problem (implements :class:`casplan.sqp.NLProblem`); never mutated.

    Attributes:
        spec: The validated spec.
        robot: The robot (its state at build time gave the start and the fixed joints).
        dofs: The optimized DOF names (columns of the trajectory).
        n_steps: Number of waypoints T.
        start: (n_dof,) start values.
        x_init: (n_steps, n_dof) initial trajectory.
        terms: One TermInfo per group (index = group id).
        blocks: The residual row blocks (the smooth CasADi block first); their rows are stacked
            in this order.
        lower, upper: (n,) variable bounds.
        linear: Hard linear rows l ≤ A x ≤ u.
        collision: The collision context (world, link Jacobians, options).
        parameters: The term parameters and their defaults.
        kinematics: FK of the DOFs (other joints fixed at ``robot_p``).
        robot_p: Values of the robot parameters (joints outside the DOFs).
        scene: The obstacles.
        compile_time: Seconds spent building [s].
        warnings: What building warned about.
    """

    spec: ProblemSpec
    robot: Robot
    dofs: tuple[str, ...]
    n_steps: int
    start: np.ndarray
    x_init: np.ndarray
    terms: tuple[TermInfo, ...]
    blocks: tuple[RowBlock, ...]
    lower: np.ndarray
    upper: np.ndarray
    linear: LinearRows
    collision: CollisionContext
    parameters: ParameterSet
    kinematics: Kinematics
    robot_p: np.ndarray
    scene: Scene
    compile_time: float = 0.0
    warnings: tuple[str, ...] = ()
    stack: BlockStack = field(init=False, repr=False)
    rows: RowInfo = field(init=False, repr=False)

    def __post_init__(self) -> None:
        for name in ("start", "x_init", "lower", "upper", "robot_p"):
            object.__setattr__(self, name, _readonly(getattr(self, name)))
        stack = BlockStack(self.blocks)
        object.__setattr__(self, "stack", stack)
        is_constraint = np.array([t.role == "constraint" for t in self.terms], dtype=bool)
        rows = RowInfo(stack.kinds, stack.weights, stack.groups,
                       tuple(t.name for t in self.terms), is_constraint, stack.labels)
        object.__setattr__(self, "rows", rows)

    @cached_property
    def solver_cache(self) -> dict[Any, Any]:
        """Back-end objects built for this problem and reused by its later solves (the Ipopt
        solvers of :func:`casplan.solve`, whose ``nlpsol`` takes 0.3–0.8 s to build for a Talos
        walk phase); they live and die with the problem and are no part of its state."""
        return {}

    @property
    def n_dof(self) -> int:
        return len(self.dofs)

    @property
    def n_vars(self) -> int:
        return self.n_steps * self.n_dof

    @property
    def linear_A(self) -> sp.csc_matrix:
        return self.linear.A

    @property
    def linear_l(self) -> np.ndarray:
        return self.linear.l

    @property
    def linear_u(self) -> np.ndarray:
        return self.linear.u

    @property
    def linear_groups(self) -> tuple[LinearGroup, ...]:
        return self.linear.groups

    @property
    def jac_rows(self) -> np.ndarray:
        return self.stack.jac_rows

    @property
    def jac_cols(self) -> np.ndarray:
        return self.stack.jac_cols

    @property
    def has_collision(self) -> bool:
        """Whether a collision term is part of the problem."""
        return any(b.source == BlockSource.COLLISION for b in self.blocks)

    @property
    def needs_check(self) -> bool:
        """Whether success requires the dense collision check: the spec has a scene (obstacles)
        or a collision term."""
        return self.has_collision or len(self.scene) > 0

    def evaluate(self, x: np.ndarray, options: EvalOptions = DEFAULT_OPTIONS
                 ) -> tuple[np.ndarray, np.ndarray]:
        """Residuals and Jacobian values at x (see :class:`casplan.sqp.NLProblem`)."""
        return self.stack.evaluate(x, options)

    def trajectory(self, x: np.ndarray) -> np.ndarray:
        """The (n_steps, n_dof) view of a variable vector."""
        return np.asarray(x, dtype=float).reshape(self.n_steps, self.n_dof)

    def view(self, parameters: Mapping[str, Any] | None = None,
             weight_factors: np.ndarray | None = None, max_sweep_step: float | None = None,
             sweep_reference: np.ndarray | None = None) -> ProblemView:
        """The problem with per-solve settings, as the SQP sees it (see :class:`ProblemView`)."""
        values = None if not parameters else self.parameters.values(parameters)
        options = EvalOptions(values, max_sweep_step, sweep_reference)
        return ProblemView(self, options, weight_factors)

    def group_factors(self, term_type: str, factor: float) -> np.ndarray:
        """(n_groups,) weight factors: ``factor`` on every group of ``term_type``, 1 elsewhere."""
        return np.array([factor if t.type == term_type else 1.0 for t in self.terms])

    def add_constraint(self, *args: object, **kwargs: object) -> None:
        """Not on a built problem: see :meth:`casplan.building.ProblemBuilder.add_constraint`."""
        raise CasplanError(FROZEN.format("add_constraint"))

    def add_err_cost(self, *args: object, **kwargs: object) -> None:
        """Not on a built problem: see :meth:`casplan.building.ProblemBuilder.add_err_cost`."""
        raise CasplanError(FROZEN.format("add_err_cost"))

    def add_cost(self, *args: object, **kwargs: object) -> None:
        """Not on a built problem: see :meth:`casplan.building.ProblemBuilder.add_cost`."""
        raise CasplanError(FROZEN.format("add_cost"))


class ProblemView:
    """A problem with per-solve settings; implements :class:`casplan.sqp.NLProblem`.

    The weight factors are tesseract's ``setConstraintMeritCoeff``: row weights of group g are
    multiplied by ``weight_factors[g]`` (the collision escalation uses it); the evaluation
    options carry term parameter values and the sweep settings (see :class:`EvalOptions`).

    Args:
        problem: The frozen problem.
        options: Evaluation settings.
        weight_factors: (n_groups,) factors on the row weights (None: all 1).
    """

    def __init__(self, problem: Problem, options: EvalOptions = DEFAULT_OPTIONS,
                 weight_factors: np.ndarray | None = None) -> None:
        self.problem, self.options = problem, options
        rows = problem.rows
        if weight_factors is not None:
            factors = np.asarray(weight_factors, float)
            if factors.shape != (len(problem.terms),) or np.any(factors < 0):
                raise CasplanError(f"weight factors: expected {len(problem.terms)} values ≥ 0 "
                                   "(one per term)")
            rows = RowInfo(rows.kinds, rows.weights * factors[rows.groups], rows.groups,
                           rows.group_names, rows.group_is_constraint, rows.labels)
        self.weight_factors = weight_factors
        self.rows = rows
        self.n_vars = problem.n_vars
        self.lower, self.upper = problem.lower, problem.upper
        self.linear_A, self.linear_l, self.linear_u = (problem.linear_A, problem.linear_l,
                                                       problem.linear_u)
        self.jac_rows, self.jac_cols = problem.jac_rows, problem.jac_cols

    def evaluate(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Residuals and Jacobian values at x with this view's settings."""
        return self.problem.evaluate(x, self.options)
