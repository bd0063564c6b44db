"""casplan: trajectory optimization from JSON/YAML specs, CasADi Jacobians, trust-region SQP-ℓ1.

The small public API::

    robot = casplan.Robot.load("pr2")
    problem = casplan.compile("specs/pr2_arm_to_joint_target.yaml", robot)
    result = casplan.solve(problem)

Python terms go on a builder before the problem is built::

    builder = casplan.builder("specs/pr2_arm_to_cart_target.yaml", robot)
    builder.add_constraint(f, [(t, j) for j in range(7)], kind="eq")
    result = casplan.solve(builder.build())

Names are imported on first use, so ``import casplan`` (and the command line's ``--help``) stays
fast and ``import casplan.spec`` loads no CasADi.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from casplan.lazy import LazyNames

__version__ = "0.1.0"

_EXPORTS = {
    "CasplanError": "casplan.errors",
    "RobotModelError": "casplan.errors",
    "SolverNotFound": "casplan.errors",
    "SpecError": "casplan.errors",
    "NoCollisionTermWarning": "casplan.problem",
    "Problem": "casplan.problem",
    "StartInCollisionWarning": "casplan.problem",
    "StartOutsideLimitsWarning": "casplan.problem",
    "ProblemBuilder": "casplan.building",
    "builder": "casplan.compiler",
    "compile": "casplan.compiler",
    "Result": "casplan.result",
    "Robot": "casplan.robot",
    "solve": "casplan.solving",
    "ProblemSpec": "casplan.spec",
    "load_spec": "casplan.spec",
    "SQPParams": "casplan.sqp",
    "SQPStatus": "casplan.sqp",
    "Status": "casplan.status",
    "IKFailed": "casplan.ik_search",
    "IKResult": "casplan.ik_search",
}
"""Public name → the module that defines it."""
_MODULES = {"ik": "casplan.ik"}
"""Public modules reached as attributes; ``casplan.ik`` is callable (``casplan.ik(robot, …)``)."""

__all__ = [
    "CasplanError",
    "IKFailed",
    "IKResult",
    "NoCollisionTermWarning",
    "Problem",
    "ProblemBuilder",
    "ProblemSpec",
    "Result",
    "Robot",
    "RobotModelError",
    "SQPParams",
    "SQPStatus",
    "SolverNotFound",
    "SpecError",
    "StartInCollisionWarning",
    "StartOutsideLimitsWarning",
    "Status",
    "builder",
    "compile",
    "ik",
    "load_spec",
    "solve",
]

if TYPE_CHECKING:
    from casplan import ik
    from casplan.building import ProblemBuilder
    from casplan.compiler import builder, compile
    from casplan.errors import CasplanError, RobotModelError, SolverNotFound, SpecError
    from casplan.ik_search import IKFailed, IKResult
    from casplan.problem import (
        NoCollisionTermWarning,
        Problem,
        StartInCollisionWarning,
        StartOutsideLimitsWarning,
    )
    from casplan.result import Result
    from casplan.robot import Robot
    from casplan.solving import solve
    from casplan.spec import ProblemSpec, load_spec
    from casplan.sqp import SQPParams, SQPStatus
    from casplan.status import Status


_LAZY = LazyNames("casplan", globals(), _EXPORTS, _MODULES)


def __getattr__(name: str) -> Any:
    return _LAZY.resolve(name)


def __dir__() -> list[str]:
    return _LAZY.names()
