"""Walk files (``casplan walk SPEC``): the robot, the steps and the phase specs of a walk.

A walk file (YAML or JSON, ``format: casplan-walk-v1``)::

    format: casplan-walk-v1
    robot: {model: talos, named_state: half_sitting,
            place_on_ground: [left_sole_link, right_sole_link]}
    steps: 4                 # two phases each
    step_length: 0.1         # [m], the swing foot lands this far ahead of the stance foot
    first: left              # the foot that steps first
    feet: [left_sole_link, right_sole_link]
    phases: {shift: my_shift.yaml}  # optional: phase specs of your own
    solver: ipopt            # or sqp

``robot`` is a spec's robot section (its posture fields give the start); phase paths are
relative to the walk file, and a phase left out is casplan's Talos phase
(``casplan/data/humanoid/``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import Field, ValidationError

from casplan.errors import RobotModelError, SpecError, brief
from casplan.humanoid.phases import PhaseSpecs
from casplan.robot import Robot
from casplan.spec.errors import spec_error_from
from casplan.spec.models import RobotSpec, StrictModel
from casplan.spec.numbers import Distance, Int, Name, PathText
from casplan.spec.reader import read_document

FORMAT = "casplan-walk-v1"


class PhasePaths(StrictModel):
    """The phase spec files, relative to the walk file."""

    shift: PathText | None = None
    swing_left: PathText | None = None
    swing_right: PathText | None = None


class WalkSpec(StrictModel):
    """A walk file (see the module docstring)."""

    format: Literal["casplan-walk-v1"]
    robot: RobotSpec
    steps: Int = Field(default=4, ge=1, le=1000)
    step_length: Distance = 0.1
    first: Literal["left", "right"] = "left"
    feet: tuple[Name, Name] = ("left_sole_link", "right_sole_link")
    phases: PhasePaths = Field(default_factory=PhasePaths)
    solver: Literal["ipopt", "sqp"] = "ipopt"


def load_walk(path: str | Path) -> tuple[WalkSpec, PhaseSpecs]:
    """A walk file and its phase specs' paths.

    Raises:
        SpecError: A missing or malformed file, naming the field.
    """
    path = Path(path)
    data = read_document(path, "walk file", prefix=str(path))
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        found = data.get("format") if isinstance(data, dict) else type(data).__name__
        raise SpecError("format", f"{path}: not a walk file (format {brief(found)}, expected "
                                  f"{FORMAT}); a problem spec is solved with casplan solve")
    try:
        walk = WalkSpec.model_validate(data)
    except ValidationError as err:
        raise spec_error_from(err, WalkSpec) from None
    given = walk.phases.model_dump()
    defaults = PhaseSpecs.talos()
    phases = PhaseSpecs(**{k: (path.parent / v if v else getattr(defaults, k))
                           for k, v in given.items()})
    return walk, phases


def walk_robot(section: RobotSpec, base_dir: Path) -> Robot:
    """The robot of a walk file in its start state (posture fields applied in order:
    ``named_state``, ``joint_values``, ``base_pose``, ``place_on_ground``).

    Raises:
        SpecError: An unknown model, posture or link, naming the field.
    """
    field = "robot.model" if section.model is not None else "robot.urdf"
    source = section.model if section.model is not None else section.urdf
    if source is None:
        raise SpecError("robot", "no robot: give robot.model (e.g. 'talos') or robot.urdf")
    try:
        robot = Robot.load(source if section.model else base_dir / source)
        field = "robot.named_state"
        if section.named_state:
            robot.set_named_state(section.named_state)
        field = "robot.joint_values"
        if section.joint_values:
            robot.set_joint_values(dict(section.joint_values))
        field = "robot.base_pose"
        if section.base_pose is not None:
            robot.base_pose = section.base_pose
        field = "robot.place_on_ground"
        if section.place_on_ground:
            robot.place_on_ground(section.place_on_ground)
    except RobotModelError as err:
        raise SpecError(field, str(err)) from err
    return robot
