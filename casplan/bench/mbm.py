"""MotionBenchMaker problem sets (format ``casplan-mbm-v1``) as casplan specs.

A set holds joint-space start/goal pairs per scene with world-frame boxes and cylinders
(quaternions x, y, z, w). :func:`problem_spec` turns one problem into a casplan spec dict: a
joint-velocity cost, swept and self collision, a joint goal, a straight-line init and waypoint
postures for further starts.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from casplan.errors import SpecError

FORMAT = "casplan-mbm-v1"

READY = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
"""The Panda's "ready" posture, the first waypoint of the multi-start."""


@dataclass(frozen=True)
class MBMProblem:
    """One planning problem: start and goal (joint vectors) among obstacles."""

    scene: str
    index: int
    start: list[float]
    goal: list[float]
    obstacles: list[dict]


@dataclass(frozen=True)
class MBMSet:
    """A problem set: the robot's planning joints, its fixed joints, problems per scene."""

    robot: str
    joints: list[str]
    fixed_joints: dict[str, float]
    problems: dict[str, list[MBMProblem]] = field(default_factory=dict)


def _obstacle(raw: dict, where: str) -> dict:
    x, y, z, w = raw["quat_xyzw"]
    out = {"name": raw["name"], "type": raw["type"],
           "pose": {"xyz": list(raw["position"]), "wxyz": [w, x, y, z]}}
    for key in ("size", "radius", "length"):
        if key in raw:
            out[key] = raw[key]
    if raw["type"] not in ("box", "cylinder", "sphere", "capsule"):
        raise SpecError(f"{where}.type", f"unsupported obstacle type '{raw['type']}'")
    return out


def load_mbm(path: str | Path) -> MBMSet:
    """Read a ``casplan-mbm-v1`` file.

    Raises:
        SpecError: Wrong format, missing fields or malformed problems (with the JSON path).
    """
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise SpecError(str(path), f"cannot read the problem set: {err}") from err
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        found = data.get("format") if isinstance(data, dict) else type(data).__name__
        raise SpecError(f"{path}: format", f"expected '{FORMAT}', got {found!r}")
    try:
        joints = list(data["joints"])
        problems = {
            scene: [MBMProblem(scene, int(p["index"]), list(map(float, p["start"])),
                               list(map(float, p["goal"])),
                               [_obstacle(o, f"{path}: problems.{scene}[{i}].obstacles[{k}]")
                                for k, o in enumerate(p["obstacles"])])
                    for i, p in enumerate(items)]
            for scene, items in data["problems"].items()}
    except (KeyError, TypeError, ValueError) as err:
        raise SpecError(str(path), f"malformed problem set: missing or bad field {err}") from err
    for scene, items in problems.items():
        for i, p in enumerate(items):
            if len(p.start) != len(joints) or len(p.goal) != len(joints):
                raise SpecError(f"{path}: problems.{scene}[{i}]",
                                f"start/goal must have {len(joints)} values (the joints)")
    return MBMSet(data.get("robot", ""), joints, dict(data.get("fixed_joints", {})), problems)


def problem_spec(problem: MBMProblem, mbm: MBMSet, urdf: str | Path, robot=None,
                 n_steps: int = 20, coeff: float = 20.0, dist_pen: float = 0.03,
                 waypoints: list[list[float]] | None = None) -> dict:
    """A casplan spec for one problem (the robot's URDF path given).

    Fixed joints of the set are set only where the model has them as DOFs (a URDF may already
    hold the fingers fixed at the set's opening).
    """
    fixed = {k: v for k, v in mbm.fixed_joints.items()
             if robot is None or k in robot.dof_names}
    return {
        "robot": {"urdf": str(Path(urdf).resolve()), "joint_values": fixed,
                  "start": problem.start},
        "scene": {"obstacles": problem.obstacles},
        "basic_info": {"n_steps": n_steps, "manip": "+".join(mbm.joints)},
        "costs": [{"type": "joint_vel", "params": {"coeffs": [1]}},
                  {"type": "collision", "params": {"coeffs": [coeff], "dist_pen": [dist_pen]}}],
        "constraints": [{"type": "joint", "params": {"vals": problem.goal}}],
        "init_info": {"type": "straight_line", "endpoint": problem.goal,
                      "waypoints": [READY] if waypoints is None else waypoints},
    }
