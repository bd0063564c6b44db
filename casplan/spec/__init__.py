"""Problem specs: pydantic models, loading from JSON/YAML, expansion rules, JSON Schema."""

from casplan.spec.loader import ProblemSpec, TermSpec, load_spec
from casplan.spec.models import BasicInfo, InitInfo, RawSpec, RobotSpec, SceneSpec, SolverSpec

__all__ = [
    "BasicInfo",
    "InitInfo",
    "ProblemSpec",
    "RawSpec",
    "RobotSpec",
    "SceneSpec",
    "SolverSpec",
    "TermSpec",
    "load_spec",
]
