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


def resolve_robot(mbm_file: str | Path, mbm: MBMSet, robot: str | Path | None) -> dict:
    """The robot of a set: the one given, else ``<set folder>/../robots/<name>/<name>.urdf``
    when it exists (the model the problems were made with), else the installed short name."""
    if robot is not None:
        path = Path(robot)
        return {"urdf": str(path.resolve())} if path.suffix == ".urdf" else {"model": str(robot)}
    guess = Path(mbm_file).resolve().parent.parent / "robots" / mbm.robot / f"{mbm.robot}.urdf"
    if guess.is_file():
        return {"urdf": str(guess)}
    return {"model": mbm.robot}


def check_robot(mbm: MBMSet, robot, where: str) -> dict[str, float]:
    """Check the set's joints against the robot; returns the fixed joints that are its DOFs.

    Raises:
        SpecError: A planning joint that is not a DOF, or a fixed joint the robot lacks.
    """
    for joint in mbm.joints:
        if joint not in robot.dof_names:
            raise SpecError(f"{where}: joints", f"'{joint}' is not a joint of {robot.name}; "
                                                f"its DOFs: {', '.join(robot.joint_names)}")
    known = set(robot.tree.joints)
    for joint in mbm.fixed_joints:
        if joint not in known:
            raise SpecError(f"{where}: fixed_joints", f"'{joint}' is not a joint of {robot.name}")
    return {k: v for k, v in mbm.fixed_joints.items() if k in robot.dof_names}


def mbm_problems(mbm: MBMSet, robot_source: dict, fixed: dict[str, float],
                 scenes: list[str] | None = None, limit: int | None = None) -> list:
    """The set's problems as BenchProblems (``limit`` per scene)."""
    from casplan.bench.problems import BenchProblem

    unknown = [s for s in scenes or [] if s not in mbm.problems]
    if unknown:
        raise SpecError("--scenes", f"unknown scene '{unknown[0]}'; the set has: "
                                    f"{', '.join(mbm.problems)}")
    out = []
    for scene in scenes or list(mbm.problems):
        for p in mbm.problems[scene][:limit]:
            out.append(BenchProblem(f"mbm_{mbm.robot}", scene, p.index, robot_source,
                                    "+".join(mbm.joints), fixed, p.start, p.goal, p.obstacles,
                                    [READY] if mbm.robot == "panda" else []))
    return out


def problem_spec(problem: MBMProblem, mbm: MBMSet, urdf: str | Path, robot=None,
                 n_steps: int = 20, coeff: float = 20.0, dist_pen: float = 0.03) -> dict:
    """A casplan spec for one problem with the default benchmark settings (see
    :class:`casplan.bench.settings.BenchSettings`) but for the given size and collision weights."""
    from casplan.bench.problems import BenchProblem
    from casplan.bench.problems import problem_spec as bench_spec
    from casplan.bench.settings import BenchSettings

    fixed = {k: v for k, v in mbm.fixed_joints.items()
             if robot is None or k in robot.dof_names}
    bench = BenchProblem(f"mbm_{mbm.robot}", problem.scene, problem.index,
                         {"urdf": str(Path(urdf).resolve())}, "+".join(mbm.joints), fixed,
                         problem.start, problem.goal, problem.obstacles, [READY])
    settings = BenchSettings(n_steps=n_steps, coeff=coeff, dist_pen=dist_pen)
    return bench_spec(bench, settings)


def main(argv: list[str]) -> int:
    """``casplan bench mbm``: a MotionBenchMaker set, in parallel, with a table and a figure."""
    import argparse

    from casplan.bench.run import SHARED, common_arguments, execute, settings_for
    from casplan.robot import Robot

    parser = argparse.ArgumentParser(prog="casplan bench mbm", description=main.__doc__)
    parser.add_argument("--file", default=str(SHARED / "bench" / "mbm" / "mbm_panda_dev.json"),
                        help="a casplan-mbm-v1 problem set")
    parser.add_argument("--robot", help="URDF or model name (default: inferred from the file)")
    common_arguments(parser)
    args = parser.parse_args(argv)
    mbm = load_mbm(args.file)
    source = resolve_robot(args.file, mbm, args.robot)
    robot = Robot.load(source.get("urdf") or source["model"])
    fixed = check_robot(mbm, robot, args.file)
    _check_meshes(robot)
    problems = mbm_problems(mbm, source, fixed, args.scenes, args.limit)
    settings = settings_for(args, {})
    title = f"MotionBenchMaker {mbm.robot} ({Path(args.file).name})"
    return execute(problems, settings, args, title)


def _check_meshes(robot) -> None:
    """A missing collision mesh is an error before any worker starts."""
    from casplan.collision import link_shapes

    link_shapes(robot)
