"""The original ``trajoptpy`` names over casplan, for scripts moving from TrajOpt.

A TrajOpt script changes its imports and the way it loads the robot, and little else::

    import casplan
    from casplan import trajoptpy
    from casplan.scene import Scene

    env = trajoptpy.Environment(casplan.Robot.load("pr2"), Scene.load("table.yaml"))
    robot = env.GetRobots()[0]
    robot.set_joint_values(joint_start, group="rightarm")   # was robot.SetDOFValues(...)
    prob = trajoptpy.ConstructProblem(json.dumps(request), env)
    prob.AddConstraint(f, dfdx, [(t, j) for j in range(7)], "EQ", "up%i" % t)
    result = trajoptpy.OptimizeProblem(prob)
    result.GetTraj(); result.GetCosts(); result.GetConstraints()

As in the original, the robot's current DOF values are the start state. Unlike it, names given
to ``AddCost`` are kept, every constraint term (linear ones too) is in ``GetConstraints``, and the
casplan :class:`~casplan.Result` (status, timings) is ``result.result``. A ``TrajOptProb`` holds a
:class:`casplan.ProblemBuilder` until it is optimized, when the frozen problem is built;
``SetInteractive(True)`` makes ``OptimizeProblem`` pause after each iteration in the viewer.
"""

from __future__ import annotations

import json
import warnings
from collections.abc import Callable, Sequence

import numpy as np

from casplan.building import ProblemBuilder
from casplan.compiler import builder
from casplan.errors import CasplanError
from casplan.problem import Problem
from casplan.result import Result
from casplan.robot import Robot
from casplan.solving import solve

_state = {"interactive": False}


class ViewerMissingWarning(UserWarning):
    """``SetInteractive(True)`` without the viewer (pip install "casplan[viewer]")."""


class Environment:
    """What an OpenRAVE environment was to trajoptpy: a robot and the obstacles around it.

    Args:
        robot: The robot; its current state is the start of every problem built in it.
        scene: Obstacles (a :class:`casplan.scene.Scene`), or None.
    """

    def __init__(self, robot: Robot, scene=None) -> None:
        self.robot, self.scene = robot, scene

    def GetRobots(self) -> list[Robot]:
        return [self.robot]


def SetInteractive(flag: bool) -> None:
    """Plot and pause every iteration of later ``OptimizeProblem`` calls, in the viewer."""
    _state["interactive"] = bool(flag)
    if not flag:
        return
    try:
        from casplan.viewer.server import import_viser

        import_viser()
    except (ImportError, CasplanError) as err:
        warnings.warn(f"SetInteractive(True): the casplan viewer is not available ({err}); "
                      "the flag is stored and ignored", ViewerMissingWarning, stacklevel=2)


def GetInteractive() -> bool:
    """The flag last given to :func:`SetInteractive`."""
    return _state["interactive"]


def _split(args: tuple, default: str, where: str) -> tuple[Callable | None, Sequence, str, str]:
    """(dfdx or None, var_ijs, type, name) of the original's ``([dfdx,] var_ijs, type, name)``."""
    dfdx = args[0] if args and callable(args[0]) else None
    rest = list(args[1:] if dfdx is not None else args)
    if not 1 <= len(rest) <= 3:
        raise CasplanError(f"{where}(f, [dfdx,] var_ijs, type, name): got {len(args) + 1} "
                           "arguments")
    var_ijs, kind, name = [*rest, None, None][:3]
    return dfdx, var_ijs, kind or default, name


class TrajOptProb:
    """A constructed problem (the original ``TrajOptProb``): a casplan builder until it is
    optimized; :attr:`problem` builds (once) and returns the frozen problem."""

    def __init__(self, builder: ProblemBuilder) -> None:
        self.builder = builder
        self._problem: Problem | None = None

    @property
    def problem(self) -> Problem:
        """The frozen problem (built on first use; Python terms cannot be added after)."""
        if self._problem is None:
            self._problem = self.builder.build()
        return self._problem

    def AddConstraint(self, f: Callable, *args) -> None:
        """``AddConstraint(f, [dfdx,] var_ijs, "EQ"|"INEQ", name)``; see
        :meth:`casplan.Problem.add_constraint` (central differences without dfdx)."""
        dfdx, var_ijs, kind, name = _split(args, "EQ", "AddConstraint")
        self.builder.add_constraint(f, var_ijs, str(kind).lower(), jac=dfdx, name=name)

    def AddErrorCost(self, f: Callable, *args) -> None:
        """``AddErrorCost(f, [dfdx,] var_ijs, "SQUARED"|"ABS"|"HINGE", name)``, coefficient 1."""
        dfdx, var_ijs, penalty, name = _split(args, "SQUARED", "AddErrorCost")
        self.builder.add_err_cost(f, var_ijs, str(penalty).lower(), jac=dfdx, name=name)

    AddErrCost = AddErrorCost
    """The spelling of the original's docs."""

    def AddCost(self, f: Callable, var_ijs: Sequence, name: str | None = None) -> None:
        """``AddCost(f, var_ijs, name)``: a scalar cost (numerical gradient, diagonal Hessian)."""
        self.builder.add_cost(f, var_ijs, name=name)

    def GetDOFIndices(self) -> list[int]:
        """Indices of the problem's DOFs among the robot's DOFs."""
        names = list(self.builder.robot.dof_names)
        return [names.index(d) for d in self.builder.dofs]

    def SetRobotActiveDOFs(self) -> None:
        """Make the problem's DOFs the robot's active DOFs."""
        self.builder.robot.set_active_dofs(list(self.builder.dofs))

    def GetNumSteps(self) -> int:
        return self.builder.n_steps


def ConstructProblem(json_string: str | dict, env: Environment | Robot | tuple) -> TrajOptProb:
    """Compile a TrajOpt request (JSON text or a dict) in an environment.

    Args:
        json_string: The request: ``basic_info``, ``costs``, ``constraints``, ``init_info``.
        env: An :class:`Environment`, a Robot, or a (robot, scene) pair.
    """
    request = json.loads(json_string) if isinstance(json_string, str) else json_string
    if isinstance(env, Environment):
        robot, scene = env.robot, env.scene
    elif isinstance(env, Robot):
        robot, scene = env, None
    else:
        robot, scene = env
    return TrajOptProb(builder(request, robot, scene))


class TrajOptResult:
    """The original ``TrajOptResult``; ``result`` is casplan's :class:`~casplan.Result`."""

    def __init__(self, result: Result) -> None:
        self.result = result

    def GetTraj(self) -> np.ndarray:
        """(n_steps, n_dof) trajectory."""
        return self.result.trajectory.copy()

    def GetCosts(self) -> list[tuple[str, float]]:
        """(name, value) of every cost term."""
        return list(self.result.costs.items())

    def GetConstraints(self) -> list[tuple[str, float]]:
        """(name, largest violation) of every constraint term."""
        return list(self.result.violations.items())

    def __str__(self) -> str:
        return self.result.summary()


def OptimizeProblem(prob: TrajOptProb) -> TrajOptResult:
    """Solve with casplan's defaults (the original's OptimizeProblem settings); the robot's
    state is restored afterwards, as in the original."""
    problem = prob.problem
    robot = problem.robot
    saved = robot.joint_values(robot.dof_names)
    callback = None
    if _state["interactive"]:
        from casplan.viewer.interactive import interactive

        callback = interactive(problem)
    try:
        return TrajOptResult(solve(problem, callback=callback))
    finally:
        robot.set_joint_values(saved, list(robot.dof_names))


def traj_is_safe(traj: np.ndarray, prob: TrajOptProb) -> bool:
    """``trajoptpy.check_traj.traj_is_safe``: the dense collision check of a trajectory (given
    the problem rather than the robot, whose scene and DOFs it needs)."""
    from casplan.check import trajectory_is_safe

    return trajectory_is_safe(np.asarray(traj, float), prob.problem).safe
