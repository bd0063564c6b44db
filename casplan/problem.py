"""Compile a spec, a robot and a scene into a :class:`Problem` the SQP can solve.

The trajectory is one vector x of n_steps × n_dof values, row-major (x[t * n_dof + j]). Every
smooth term becomes residual rows in one CasADi Function over the whole trajectory; affine
constraints (joint targets, joint_vel_limits, dofs_fixed) become hard linear rows; joint limits and
a fixed start become variable bounds.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np
import scipy.sparse as sp

from casplan import init as init_module
from casplan.assembly import (
    LinearGroup,
    RowsBuilder,
    TermInfo,
    build_term,
    dofs_fixed_residual,
    fixed_steps,
    unique_names,
    variable_bounds,
)
from casplan.blocks import BlockStack, CasadiBlock, RowGroup
from casplan.errors import CasplanError, RobotModelError, SpecError
from casplan.robot import Robot
from casplan.scene import Scene
from casplan.spec import ProblemSpec, load_spec
from casplan.sqp.model import RowInfo
from casplan.terms import BuildContext
from casplan.terms.user import UserTermsMixin


class StartOutsideLimitsWarning(UserWarning):
    """The start state lies outside a joint's limits; the start stays, later waypoints obey."""


class StartInCollisionWarning(UserWarning):
    """The start state is in collision; the solve still runs and its check says if it got out."""


@dataclass
class Problem(UserTermsMixin):
    """A compiled trajectory optimization problem (implements :class:`casplan.sqp.NLProblem`).

    Attributes:
        spec: The validated spec.
        robot: The robot (its state at compile time is the start).
        dofs: The optimized DOF names (columns of the trajectory).
        n_steps: Number of waypoints T.
        start: (n_dof,) start values.
        x_init: (n_steps, n_dof) initial trajectory.
        terms: One TermInfo per group (index = group id).
        blocks: The residual row blocks (the smooth CasADi block first, then collision and user
            blocks); their rows are stacked in this order.
        symbols: (x, p), the trajectory and parameter symbols of the CasADi block, so symbolic
            user terms (:meth:`add_constraint` …) can join it.
    """

    spec: ProblemSpec
    robot: Robot
    dofs: tuple[str, ...]
    n_steps: int
    start: np.ndarray
    x_init: np.ndarray
    terms: list[TermInfo]
    blocks: list
    lower: np.ndarray
    upper: np.ndarray
    linear_A: sp.csc_matrix
    linear_l: np.ndarray
    linear_u: np.ndarray
    linear_groups: list[LinearGroup]
    compile_time: float = 0.0
    warnings: list[str] = field(default_factory=list)
    scene: Scene | None = None
    shared: dict = field(default_factory=dict)
    symbols: tuple = ()

    @property
    def n_dof(self) -> int:
        return len(self.dofs)

    @property
    def n_vars(self) -> int:
        return self.n_steps * self.n_dof

    def __post_init__(self) -> None:
        self._stack: BlockStack | None = None
        self._rows: RowInfo | None = None
        self._user_parts: list[RowGroup] = []

    @property
    def stack(self) -> BlockStack:
        """The blocks seen as one (rebuilt after :meth:`add_block`)."""
        self._flush_user_parts()
        if self._stack is None:
            self._stack = BlockStack(self.blocks)
        return self._stack

    def add_block(self, block) -> None:
        """Append a row block (collision, user functions); its groups must be registered."""
        self.blocks.append(block)
        self._stack = None

    def scale_weights(self, term_type: str, factor: float) -> None:
        """Multiply the row weights of every term of ``term_type`` (e.g. ``collision``)."""
        groups = [g for g, t in enumerate(self.terms) if t.type == term_type]
        for block in self.blocks:
            mask = np.isin(block.groups, groups)
            block.weights[mask] = block.weights[mask] * factor
        self._stack = None
        self._rows = None

    def add_term(self, info: TermInfo) -> int:
        """Register a named group and return its id."""
        self.terms.append(info)
        self._stack = None
        return len(self.terms) - 1

    @property
    def rows(self) -> RowInfo:
        if self._rows is None or self._stack is None:
            s = self.stack
            is_constraint = np.array([t.role == "constraint" for t in self.terms], dtype=bool)
            self._rows = RowInfo(
                s.kinds, s.weights, s.groups, tuple(t.name for t in self.terms), is_constraint
            )
        return self._rows

    @property
    def jac_rows(self) -> np.ndarray:
        return self.stack.jac_rows

    @property
    def jac_cols(self) -> np.ndarray:
        return self.stack.jac_cols

    def evaluate(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Residuals and Jacobian values at x (see :class:`casplan.sqp.NLProblem`)."""
        return self.stack.evaluate(x)

    @property
    def has_collision(self) -> bool:
        """Whether a collision term is part of the problem."""
        return any(t.type == "collision" for t in self.terms)

    def trajectory(self, x: np.ndarray) -> np.ndarray:
        """The (n_steps, n_dof) view of a variable vector."""
        return np.asarray(x, dtype=float).reshape(self.n_steps, self.n_dof)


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
        return Robot.load(spec.base_dir / section.urdf, srdf=srdf)
    except RobotModelError as err:
        raise SpecError("robot.model" if section.model else "robot.urdf", str(err)) from err


def _apply_robot_state(spec: ProblemSpec, robot: Robot, dofs: list[str]) -> None:
    section = spec.raw.robot
    if section is None:
        return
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


def _check_start(start, lower, upper, dofs, start_fixed: bool) -> list[str]:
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


def _check_start_collision(shared: dict, start: np.ndarray) -> list[str]:
    """Warn (by link names and depth) when the start state is already in collision."""
    world, jac = shared["collision_world"], shared["collision_jacobians"]
    T = jac.poses_many(start[None, :], shared["collision_params"])[0]
    contact = world.first_collision({link: T[k] for k, link in enumerate(jac.links)})
    if contact is None:
        return []
    message = (
        f"the start is in collision: {contact.link_a} vs {contact.name_b}, depth "
        f"{-contact.distance * 1e3:.1f} mm; the solve still runs"
    )
    warnings.warn(message, StartInCollisionWarning, stacklevel=3)
    return [message]


def collision_options(spec: ProblemSpec, robot: Robot) -> dict:
    """CollisionWorld options from the spec's robot section (mode, per-link, URDF, ACM edits)."""
    section = spec.raw.robot
    if section is None:
        return {}
    from casplan.collision.acm import AllowedCollisionMatrix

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
    return {
        "acm": acm,
        "mode": section.collision_mode,
        "per_link": dict(section.collision_per_link) or None,
        "urdf": urdf,
    }


def compile(spec: Any, robot: Robot | None = None, scene: Any = None) -> Problem:
    """Compile a spec into a Problem.

    Args:
        spec: A :class:`ProblemSpec`, a path to a JSON/YAML spec, JSON/YAML text or a dict.
        robot: The robot; default: loaded from the spec's ``robot`` section. Its current state
            (after the spec's ``robot.joint_values`` / ``start``) is the start state.
        scene: Obstacles (used by collision terms).

    Raises:
        SpecError: Anything in the spec that does not fit the robot, with the spec path.
    """
    t0 = time.perf_counter()
    spec = spec if isinstance(spec, ProblemSpec) else load_spec(spec)
    robot = _load_robot(spec, robot)
    info = spec.raw.basic_info
    dofs = _resolve_dofs(spec, robot)
    _apply_robot_state(spec, robot, dofs)
    scene = scene if scene is not None else Scene.from_spec(spec.raw.scene, spec.base_dir)
    shared = {"collision_options": collision_options(spec, robot)}
    kin = robot.kinematics(dofs)
    start = robot.joint_values(dofs)
    messages = _check_start(start, kin.lower, kin.upper, dofs, info.start_fixed)
    n_steps, n_dof = info.n_steps, len(dofs)
    x = ca.SX.sym("x", n_steps * n_dof)
    builder = RowsBuilder(x, kin.p, kin.parameter_values())
    for term, name in zip(spec.terms, unique_names(spec.terms), strict=True):
        ctx = BuildContext(x, kin.p, n_steps, tuple(dofs), kin, term.path, robot, scene, shared)
        builder.add(
            TermInfo(name, term.path, term.role, term.type),
            build_term(term, ctx, info.manip),
            term.penalty,
        )
    ctx = BuildContext(x, kin.p, n_steps, tuple(dofs), kin, "basic_info", robot, scene, shared)
    builder.add(
        TermInfo("dofs_fixed", "basic_info.dofs_fixed", "constraint", "dofs_fixed"),
        dofs_fixed_residual(spec, ctx),
        "squared",
    )
    block = CasadiBlock(x, kin.p, builder.parts, builder.p_value)
    lower, upper = variable_bounds(kin, start, n_steps, info.start_fixed)
    A, l, u = builder.linear(n_steps * n_dof)
    fixed = fixed_steps(lower, upper, A, l, u, n_steps, n_dof)
    blocks = [block] + [
        factory.make_block(group, kind, fixed) for group, kind, factory in builder.pending
    ]
    x_init = _initial(spec, robot, dofs, start, n_steps, scene)
    if "collision_world" in shared:
        messages += _check_start_collision(shared, start)
    return Problem(
        spec,
        robot,
        tuple(dofs),
        n_steps,
        start,
        x_init,
        builder.terms,
        blocks,
        lower,
        upper,
        A,
        l,
        u,
        builder.lin_groups,
        compile_time=time.perf_counter() - t0,
        warnings=messages,
        scene=scene,
        shared=shared,
        symbols=(x, kin.p),
    )


def _initial(spec: ProblemSpec, robot: Robot, dofs, start, n_steps: int, scene) -> np.ndarray:
    init = spec.raw.init_info

    def ik_endpoint() -> np.ndarray:
        from casplan.ik import solve_ik

        return solve_ik(
            robot,
            spec.raw.basic_info.manip,
            init.link,
            init.xyz,
            init.wxyz,
            pos_coeffs=init.pos_coeffs,
            rot_coeffs=init.rot_coeffs,
            seed=start,
            path="init_info",
            scene=scene,
        )

    return init_module.initial_trajectory(
        init, start, n_steps, spec.raw.basic_info.start_fixed, ik_endpoint
    )
