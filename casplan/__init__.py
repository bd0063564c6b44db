"""casplan: trajectory optimization from JSON/YAML specs, CasADi Jacobians, trust-region SQP-ℓ1.

The small public API::

    robot = casplan.Robot.load("pr2")
    problem = casplan.compile("specs/pr2_arm_to_joint_target.yaml", robot)
    result = casplan.solve(problem)

Python terms go on a builder before the problem is built::

    builder = casplan.builder("specs/pr2_arm_to_cart_target.yaml", robot)
    builder.add_constraint(f, [(t, j) for j in range(7)], kind="eq")
    result = casplan.solve(builder.build())
"""

from casplan.builder import ProblemBuilder
from casplan.compiler import builder, compile
from casplan.errors import CasplanError, RobotModelError, SolverNotFound, SpecError
from casplan.problem import (
    NoCollisionTermWarning,
    Problem,
    StartInCollisionWarning,
    StartOutsideLimitsWarning,
)
from casplan.result import Result
from casplan.robot import Robot
from casplan.solve import solve
from casplan.spec import ProblemSpec, load_spec
from casplan.sqp import SQPParams, SQPStatus
from casplan.status import Status

__all__ = [
    "CasplanError",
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
    "load_spec",
    "solve",
]
__version__ = "0.1.0"
