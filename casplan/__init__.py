"""casplan: trajectory optimization from JSON/YAML specs, CasADi Jacobians, trust-region SQP-ℓ1.

The small public API::

    robot = casplan.Robot.load("pr2")
    problem = casplan.compile("specs/pr2_arm_to_joint_target.yaml", robot)
    result = casplan.solve(problem)
"""

from casplan.errors import CasplanError, RobotModelError, SolverNotFound, SpecError
from casplan.problem import Problem, StartInCollisionWarning, StartOutsideLimitsWarning, compile
from casplan.result import Result
from casplan.robot import Robot
from casplan.solve import solve
from casplan.spec import ProblemSpec, load_spec
from casplan.sqp import SQPParams, SQPStatus
from casplan.viewer.interactive import set_interactive

__all__ = [
    "CasplanError",
    "Problem",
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
    "compile",
    "load_spec",
    "set_interactive",
    "solve",
]
__version__ = "0.1.0"
