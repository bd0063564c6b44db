"""Building a problem: a spec, a robot and a scene (and Python terms) → a frozen Problem.

:class:`ProblemBuilder` is the only place rows are appended. Creating it reads the spec, loads
the robot and scene, resolves the DOFs, the start and the initial trajectory (the IK of an ``ik``
init is solved then, by the solver it is given), and builds the rows of the spec's terms. Python
terms are added with :meth:`~ProblemBuilder.add_constraint`, :meth:`~ProblemBuilder.add_err_cost`
and :meth:`~ProblemBuilder.add_cost`; :meth:`~ProblemBuilder.build` compiles the CasADi block,
makes the collision blocks and returns the frozen :class:`~casplan.problem.Problem`.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

from casplan import initial
from casplan.assembly import (
    RowsBuilder,
    TermInfo,
    build_term,
    dofs_fixed_residual,
    fixed_steps,
    unique_names,
    variable_bounds,
)
from casplan.blocks import CasadiBlock
from casplan.collision.acm import AllowedCollisionMatrix
from casplan.collision.context import CollisionContext, CollisionOptions
from casplan.errors import CasplanError, RobotModelError, SpecError
from casplan.parameters import ParameterRegistry
from casplan.problem import (
    NoCollisionTermWarning,
    Problem,
    StartInCollisionWarning,
    StartOutsideLimitsWarning,
)
from casplan.python_terms import (
    CONSTRAINT_KINDS,
    PENALTIES,
    BuildTarget,
    PythonTerm,
    add_python_term,
    caller_path,
    choice,
)
from casplan.robot import Robot
from casplan.scene import Scene
from casplan.spec import ProblemSpec, load_spec
from casplan.sqp.model import RowKind
from casplan.terms import BuildContext

if TYPE_CHECKING:
    from casplan.spec.models import InitInfo

EndpointSolver = Callable[["InitInfo", "ProblemBuilder"], np.ndarray]
"""``solve(init_info, builder) -> (n_dof,)``: the IK endpoint of an ``ik`` init (see
:func:`casplan.ik.init_endpoint`)."""


class ProblemBuilder:
    """Builds one :class:`~casplan.problem.Problem` (see the module docstring).

    Args:
        spec: A :class:`ProblemSpec`, a path to a JSON/YAML spec, JSON/YAML text or a dict.
        robot: The robot; default: loaded from the spec's ``robot`` section. Its current state
            (after the spec's ``robot.joint_values`` / ``start``) is the start state.
        scene: Obstacles; default: the spec's ``scene`` section.
        ik: Solves the endpoint of an ``ik`` init (:func:`casplan.builder` passes casplan's IK).
        x_init: (n_steps, n_dof) initial trajectory, instead of the spec's ``init_info``.

    Raises:
        SpecError: Anything in the spec that does not fit the robot, with the spec path.
    """

    def __init__(self, spec: Any, robot: Robot | None = None, scene: Scene | None = None, *,
                 ik: EndpointSolver | None = None, x_init: np.ndarray | None = None) -> None:
        self._t0 = time.perf_counter()
        self.spec = spec if isinstance(spec, ProblemSpec) else load_spec(spec)
        self.robot = _load_robot(self.spec, robot)
        info = self.spec.raw.basic_info
        self.dofs = tuple(_resolve_dofs(self.spec, self.robot))
        _apply_robot_state(self.spec, self.robot, list(self.dofs))
        self.scene = scene if scene is not None else Scene.from_spec(self.spec.raw.scene,
                                                                    self.spec.base_dir)
        self.kinematics = self.robot.kinematics(list(self.dofs))
        self.start = self.robot.joint_values(list(self.dofs))
        self.n_steps = info.n_steps
        self.warnings = _check_start(self.start, self.kinematics.lower, self.kinematics.upper,
                                     self.dofs, info.start_fixed)
        self.robot_p = self.kinematics.parameter_values()
        self.collision = CollisionContext(self.robot, self.scene, self.kinematics, self.n_steps,
                                          collision_options(self.spec, self.robot))
        self.x_init = self._initial(ik) if x_init is None else self._given(x_init)
        self._x = ca.SX.sym("x", self.n_steps * self.n_dof)
        self._parameters = ParameterRegistry()
        self._spec_outputs = [self._build_spec_term(term) for term in self.spec.terms]
        self._rows = self._rows_builder()
        self._built = False

    @property
    def n_dof(self) -> int:
        return len(self.dofs)

    # ------------------------------------------------------------------------- spec terms

    def _context(self, path: str) -> BuildContext:
        return BuildContext(self._x, self.kinematics.p, self.n_steps, self.dofs,
                            self.kinematics, path, self.robot, self.scene, self.collision,
                            self._parameters)

    def _build_spec_term(self, term: Any) -> list:
        return build_term(term, self._context(term.path), self.spec.raw.basic_info.manip)

    def _rows_builder(self) -> RowsBuilder:
        """The rows of the spec's terms (their parameters are all declared by now)."""
        p = ca.vertcat(self.kinematics.p, self._parameters.symbol)
        p_value = np.concatenate([self.robot_p, self._parameters.freeze().defaults])
        rows = RowsBuilder(self._x, p, p_value, int(self.kinematics.p.shape[0]))
        for term, name, outputs in zip(self.spec.terms, unique_names(self.spec.terms),
                                       self._spec_outputs, strict=True):
            rows.add_term(TermInfo(name, term.path, term.role, term.type), outputs, term.penalty)
        rows.add_term(TermInfo("dofs_fixed", "basic_info.dofs_fixed", "constraint",
                               "dofs_fixed"),
                      dofs_fixed_residual(self.spec, self._context("basic_info")), "squared")
        return rows

    # ------------------------------------------------------------------------- initial

    def _initial(self, ik: EndpointSolver | None) -> np.ndarray:
        init = self.spec.raw.init_info

        def ik_endpoint() -> np.ndarray:
            if ik is None:
                raise SpecError("init_info.type", "an 'ik' init needs an IK solver: build with "
                                "casplan.builder(...) or casplan.compile(...)")
            return ik(init, self)

        return initial.initial_trajectory(init, self.start, self.n_steps,
                                          self.spec.raw.basic_info.start_fixed, ik_endpoint)

    def _given(self, x_init: np.ndarray) -> np.ndarray:
        arr = np.asarray(x_init, dtype=float)
        if arr.size != self.n_steps * self.n_dof or not np.all(np.isfinite(arr)):
            raise CasplanError(f"x_init: expected {self.n_steps} × {self.n_dof} finite values, "
                               f"got shape {arr.shape}")
        return arr.reshape(self.n_steps, self.n_dof)

    # ------------------------------------------------------------------------- Python terms

    def add_constraint(self, f: Callable, vars: Sequence, kind: str = "eq",
                       jac: Callable | None = None, name: str | None = None, *,
                       symbolic: bool = False, check_jacobian: bool = False) -> TermInfo:
        """Add a constraint h(v) = 0 (``eq``) or g(v) ≤ 0 (``ineq``), in f's own units.

        In the SQP each row is penalized by μ·|h| or μ·max(0, g), μ raised per term until the
        violation is below ``cnt_tolerance``; Ipopt keeps it as a constraint.

        Args:
            f: v (k,) → (m,) values; or, with ``symbolic``, SX (k, 1) → SX (m, 1).
            vars: The k variables as ``(timestep, dof)`` pairs (dof: an index or a DOF name);
                f receives their values in this order.
            kind: ``eq`` or ``ineq``.
            jac: v → (m, k) ∂f/∂v. Default: central differences, step 6.1e-6·max(1, |vᵢ|)
                (2k calls of f per evaluation).
            name: The term's name in results (default: f's name); must be unique.
            symbolic: f is written with CasADi operations: exact Jacobians from the graph.
            check_jacobian: Compare ``jac`` with central differences at the initial trajectory
                and warn (:class:`~casplan.terms.python_numeric.JacobianMismatchWarning`).

        Returns:
            The term's TermInfo (name, path = caller's file and line, role, type).

        Raises:
            CasplanError: Bad vars, kind or name. UserFunctionError: f raises, returns NaN or
                the wrong number of values (now, at the initial trajectory, or during a solve).
        """
        row_kind = choice(kind, CONSTRAINT_KINDS, "kind")
        return self._add_python(PythonTerm(f, vars, "constraint", row_kind, 1.0, jac, name,
                                           symbolic, check_jacobian))

    def add_err_cost(self, f: Callable, vars: Sequence, penalty: str = "squared",
                     coeff: float | Sequence[float] = 1.0, jac: Callable | None = None,
                     name: str | None = None, *, symbolic: bool = False,
                     check_jacobian: bool = False) -> TermInfo:
        """Add an error cost Σᵢ cᵢ·φ(rᵢ(v)) with φ = r² (``squared``), |r| (``abs``) or
        max(0, r) (``hinge``); c = ``coeff`` (one value or one per row) [cost per unit of r].

        Arguments as in :meth:`add_constraint`. Squared rows enter the QP by Gauss-Newton
        (2 cJᵀJ), abs and hinge rows through slack variables.
        """
        row_kind = choice(penalty, PENALTIES, "penalty")
        return self._add_python(PythonTerm(f, vars, "cost", row_kind, coeff, jac, name,
                                           symbolic, check_jacobian))

    def add_cost(self, f: Callable, vars: Sequence, grad: Callable | None = None,
                 name: str | None = None, *, symbolic: bool = False,
                 check_jacobian: bool = False) -> TermInfo:
        """Add a scalar cost c(v) (it may be negative).

        The SQP's model is c₀ + ∇cᵀΔv + ½ Σᵢ max(∂²c/∂vᵢ², 0) Δvᵢ² (the original's diagonal
        Hessian, negatives clipped so the model stays convex). Numerically, ∇c and the diagonal
        come from central differences with step 1.2e-4·max(1, |vᵢ|) (2k calls of f); with
        ``grad``, the diagonal is the central difference of grad; symbolically, both are exact.

        Args:
            f: v (k,) → one value; grad: v → (k,) ∇c. Others as in :meth:`add_constraint`.
        """
        return self._add_python(PythonTerm(f, vars, "cost", RowKind.LINEAR, 1.0, grad, name,
                                           symbolic, check_jacobian))

    def _add_python(self, term: PythonTerm) -> TermInfo:
        if self._built:
            raise CasplanError("this builder has built its problem; start a new builder to add "
                               "terms")
        target = BuildTarget(self._rows, self.x_init, self.dofs, self.robot_p,
                             self.kinematics.p)
        return add_python_term(target, term, caller_path())

    # ------------------------------------------------------------------------- build

    def build(self) -> Problem:
        """The frozen problem: the CasADi block compiled once, the collision blocks made.

        Raises:
            CasplanError: When called twice (a builder builds one problem).
        """
        if self._built:
            raise CasplanError("this builder has built its problem already; start a new one")
        self._built = True
        rows, info = self._rows, self.spec.raw.basic_info
        parameters = self._parameters.freeze()
        smooth = CasadiBlock(self._x, rows.p, rows.parts, self.robot_p, parameters.defaults)
        lower, upper = variable_bounds(self.kinematics.lower, self.kinematics.upper, self.start,
                                       self.n_steps, info.start_fixed)
        linear = rows.linear(self.n_steps * self.n_dof)
        fixed = fixed_steps(lower, upper, linear, self.n_steps, self.n_dof)
        blocks = (smooth, *rows.external_blocks(fixed), *rows.blocks)
        has_collision = any(t.type == "collision" for t in rows.terms)
        messages = self.warnings + _scene_warnings(self.collision, self.start, has_collision)
        return Problem(self.spec, self.robot, self.dofs, self.n_steps, self.start, self.x_init,
                       tuple(rows.terms), blocks, lower, upper, linear, self.collision,
                       parameters, self.kinematics, self.robot_p, self.scene,
                       time.perf_counter() - self._t0, tuple(messages))


def _scene_warnings(collision: CollisionContext, start: np.ndarray,
                    has_collision: bool) -> list[str]:
    """Warn when obstacles have no collision term to avoid them, or when the start collides."""
    messages = []
    obstacles = len(collision.scene)
    if obstacles and not has_collision:
        message = (f"the scene has {obstacles} obstacle(s) but the problem has no collision "
                   "term: nothing keeps the motion clear of them (the dense check still decides "
                   "success)")
        warnings.warn(message, NoCollisionTermWarning, stacklevel=4)
        messages.append(message)
    if obstacles or has_collision:
        contact = collision.first_collision(start)
        if contact is not None:
            message = (f"the start is in collision: {contact.link_a} vs {contact.name_b}, depth "
                       f"{-contact.distance * 1e3:.1f} mm; the solve still runs")
            warnings.warn(message, StartInCollisionWarning, stacklevel=4)
            messages.append(message)
    return messages


# ----------------------------------------------------------------------------- the spec


def _load_robot(spec: ProblemSpec, robot: Robot | None) -> Robot:
    section = spec.raw.robot
    if robot is not None:
        return robot
    if section is None or (section.model is None and section.urdf is None):
        raise SpecError(
            "robot",
            "no robot: give robot.model (e.g. 'pr2') or robot.urdf in the "
            "spec, or pass a Robot to compile()",
        )
    try:
        if section.model is not None:
            return Robot.load(section.model)
        srdf = str(spec.base_dir / section.srdf) if section.srdf else None
        return Robot.load(spec.base_dir / str(section.urdf), srdf=srdf)
    except RobotModelError as err:
        raise SpecError("robot.model" if section.model else "robot.urdf", str(err)) from err


def _apply_robot_state(spec: ProblemSpec, robot: Robot, dofs: list[str]) -> None:
    section = spec.raw.robot
    if section is None:
        return
    if section.named_state is not None:
        try:
            robot.set_named_state(section.named_state)
        except RobotModelError as err:
            raise SpecError("robot.named_state", str(err)) from err
    for name, value in section.joint_values.items():
        try:
            robot.set_joint_values([value], [name])
        except RobotModelError as err:
            raise SpecError(f"robot.joint_values.{name}", str(err)) from err
    if section.base_pose is not None:
        if len(section.base_pose) != len(robot.base.dofs):
            raise SpecError(
                "robot.base_pose",
                f"expected {len(robot.base.dofs)} values ({', '.join(robot.base.dofs)}), "
                f"got {len(section.base_pose)}",
            )
        robot.base_pose = section.base_pose
    if section.start is not None:
        if len(section.start) != len(dofs):
            manip, got = spec.raw.basic_info.manip, len(section.start)
            raise SpecError(
                "robot.start", f"expected {len(dofs)} values (one per DOF of '{manip}'), got {got}"
            )
        robot.set_joint_values(section.start, dofs)
    if section.place_on_ground:
        try:
            robot.place_on_ground(section.place_on_ground)
        except RobotModelError as err:
            raise SpecError("robot.place_on_ground", str(err)) from err


def _resolve_dofs(spec: ProblemSpec, robot: Robot) -> list[str]:
    info = spec.raw.basic_info
    if info.robot and info.robot != robot.name:
        raise SpecError(
            "basic_info.robot",
            f"the spec names robot '{info.robot}' but the robot is '{robot.name}'",
        )
    try:
        return robot.resolve_group(info.manip)
    except RobotModelError as err:
        raise SpecError("basic_info.manip", str(err)) from err


def _check_start(start: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                 dofs: Sequence[str], start_fixed: bool) -> list[str]:
    messages = []
    for name, v, lo, hi in zip(dofs, start, lower, upper, strict=True):
        if lo <= v <= hi:
            continue
        side, limit = ("below its lower", lo) if v < lo else ("above its upper", hi)
        rest = (
            "the start stays fixed; later waypoints respect the limits"
            if start_fixed
            else "the first waypoint is moved inside the limits"
        )
        messages.append(
            f"start value of {name} ({v:.4g}) is {abs(v - limit):.3g} {side} "
            f"limit {limit:.4g}; {rest}"
        )
    for m in messages:
        warnings.warn(m, StartOutsideLimitsWarning, stacklevel=4)
    return messages


def collision_options(spec: ProblemSpec, robot: Robot) -> CollisionOptions:
    """Collision world options from the spec's robot section (mode, per-link, URDF, ACM edits)."""
    section = spec.raw.robot
    if section is None:
        return CollisionOptions()
    acm = AllowedCollisionMatrix(robot)
    for key, pairs, action in (
        ("allow_collisions", section.allow_collisions, acm.allow),
        ("check_collisions", section.check_collisions, acm.disallow),
    ):
        for i, (a, b) in enumerate(pairs):
            try:
                action(a, b)
            except CasplanError as err:
                raise SpecError(f"robot.{key}[{i}]", str(err)) from err
    urdf = spec.base_dir / section.collision_urdf if section.collision_urdf else None
    return CollisionOptions(acm, section.collision_mode, dict(section.collision_per_link) or None,
                            urdf)
