"""MotionBenchMaker problem sets (format ``casplan-mbm-v1``) as casplan specs.

A set holds joint-space start/goal pairs per scene with world-frame boxes and cylinders
(quaternions x, y, z, w), the planning joints and the values of the other joints
(``fixed_joints``; a problem's own ``fixed_joints`` override the file's values of those joints).
casplan ships three sets (:func:`casplan.data.mbm_file`: panda, ur5, fetch) and the models they
were made with. :func:`fit_to_robot` meets real data's quirks with warnings (fixed joints the
model lacks, values a rounding error past a joint limit); :func:`problem_spec` turns one problem
into a casplan spec dict: a joint-velocity cost, swept and self collision, a joint goal and a
straight-line init (the benchmark derives the multi-start's waypoints from the robot and the
scene, :mod:`casplan.waypoints`).
"""

from __future__ import annotations

import json
import warnings
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from casplan.errors import SpecError

FORMAT = "casplan-mbm-v1"

READY = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
"""The Panda's "ready" posture (an SRDF group state; the multi-start now derives its waypoints
from the robot and the scene, :mod:`casplan.waypoints`)."""

LIMIT_TOL = 1e-5
"""Start/goal values at most this far past a joint limit [rad or m] are clipped to it."""


class MBMDataWarning(UserWarning):
    """A problem set's data does not quite fit the robot model (and was adapted)."""


@dataclass(frozen=True)
class MBMProblem:
    """One planning problem: start and goal (joint vectors) among obstacles.

    Attributes:
        fixed_joints: The other joints' values for this problem: the file's ``fixed_joints``
            updated with the problem's own.
    """

    scene: str
    index: int
    start: list[float]
    goal: list[float]
    obstacles: list[dict]
    fixed_joints: dict[str, float] = field(default_factory=dict)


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


def _fixed_joints(raw: object, joints: list[str], where: str) -> dict[str, float]:
    """A ``fixed_joints`` object: joint name → value, none of them a planning joint."""
    if not isinstance(raw, dict):
        raise SpecError(where, f"expected an object joint → value, got {type(raw).__name__}")
    try:
        fixed = {str(k): float(v) for k, v in raw.items()}
    except (TypeError, ValueError) as err:
        raise SpecError(where, f"values must be numbers: {err}") from err
    planned = [k for k in fixed if k in joints]
    if planned:
        raise SpecError(where, f"'{planned[0]}' is a planning joint (in 'joints')")
    return fixed


def _problem(raw: dict, scene: str, where: str, joints: list[str],
             fixed: dict[str, float]) -> MBMProblem:
    own = _fixed_joints(raw["fixed_joints"], joints, f"{where}.fixed_joints") \
        if "fixed_joints" in raw else {}
    problem = MBMProblem(scene, int(raw["index"]), list(map(float, raw["start"])),
                         list(map(float, raw["goal"])),
                         [_obstacle(o, f"{where}.obstacles[{k}]")
                          for k, o in enumerate(raw["obstacles"])], {**fixed, **own})
    if len(problem.start) != len(joints) or len(problem.goal) != len(joints):
        raise SpecError(where, f"start/goal must have {len(joints)} values (the joints)")
    return problem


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
        fixed = _fixed_joints(data.get("fixed_joints", {}), joints, f"{path}: fixed_joints")
        problems = {
            scene: [_problem(p, scene, f"{path}: problems.{scene}[{i}]", joints, fixed)
                    for i, p in enumerate(items)]
            for scene, items in data["problems"].items()}
    except SpecError:
        raise
    except (KeyError, TypeError, ValueError) as err:
        raise SpecError(str(path), f"malformed problem set: missing or bad field {err}") from err
    return MBMSet(data.get("robot", ""), joints, fixed, problems)


def resolve_robot(mbm_file: str | Path, mbm: MBMSet, robot: str | Path | None = None,
                  srdf: str | Path | None = None) -> dict:
    """The robot source of a set (``{"urdf": path}`` or ``{"model": name}``, + ``srdf``).

    The robot given (a URDF path, or an installed model's name) or else the model the problems
    were made with: ``<set folder>/../robots/<name>/<name>.urdf``, else the model of that name
    casplan ships (:func:`casplan.data.robot_dir`). Never another model silently.

    Raises:
        SpecError: No model of the set's robot beside the set and none shipped (the message
            names what was looked for and how to choose one).
    """
    from casplan import data

    source: dict = {}
    if robot is not None:
        path = Path(robot)
        source = {"urdf": str(path.resolve())} if path.suffix == ".urdf" else {"model": str(robot)}
    else:
        beside = Path(mbm_file).resolve().parent.parent / "robots" / mbm.robot / \
            f"{mbm.robot}.urdf"
        if beside.is_file():
            source = {"urdf": str(beside)}
        elif mbm.robot in data.robot_names():
            source = {"urdf": str(data.robot_urdf(mbm.robot))}
        else:
            raise SpecError(f"{mbm_file}: robot", f"no model of robot '{mbm.robot}': no {beside}, "
                            f"and casplan ships only {', '.join(data.robot_names())}; pass "
                            "--robot URDF (or --robot NAME for an installed model)")
    if srdf is not None:
        source["srdf"] = str(Path(srdf).resolve())
    return source


def _clip_to_limits(q: list[float], lower: np.ndarray, upper: np.ndarray
                    ) -> tuple[list[float], np.ndarray, list[int]]:
    """``q`` with values within :data:`LIMIT_TOL` past a limit clipped; the clipped values'
    excesses [rad or m] and the indices of values farther out (left as they are)."""
    x = np.asarray(q, dtype=float)
    excess = np.maximum(lower - x, x - upper)
    near = (excess > 0) & (excess <= LIMIT_TOL)
    clipped = np.where(near, np.clip(x, lower, upper), x)
    return clipped.tolist(), excess[near], np.flatnonzero(excess > LIMIT_TOL).tolist()


def _fit_problem(p: MBMProblem, robot, lower: np.ndarray, upper: np.ndarray, where: str,
                 notes: dict) -> MBMProblem:
    """One problem fitted to the robot; what was adapted is added to ``notes``."""
    known = set(robot.tree.joints)
    notes["absent"].update(k for k in p.fixed_joints if k not in known)
    fixed = {k: v for k, v in p.fixed_joints.items() if k in robot.dof_names}
    vectors: dict[str, list[float]] = {}
    for key, q in (("start", p.start), ("goal", p.goal)):
        vectors[key], excess, far = _clip_to_limits(q, lower, upper)
        notes["clipped"] += excess.tolist()
        notes["far"] += [f"{where}.{key}[{k}] = {q[k]:.6g}" for k in far]
    return replace(p, fixed_joints=fixed, start=vectors["start"], goal=vectors["goal"])


def _warn_notes(notes: dict, robot, where: str) -> None:
    if notes["absent"]:
        warnings.warn(f"{where}: fixed_joints {', '.join(sorted(notes['absent']))} are not "
                      f"joints of {robot.name} ({robot.urdf_path.name}): ignored",
                      MBMDataWarning, stacklevel=3)
    if notes["clipped"]:
        warnings.warn(f"{where}: {len(notes['clipped'])} start/goal values up to "
                      f"{max(notes['clipped']):.2g} past their joint limits clipped to the "
                      f"limits (tolerance {LIMIT_TOL:g})", MBMDataWarning, stacklevel=3)
    if notes["far"]:
        warnings.warn(f"{where}: {len(notes['far'])} start/goal values more than {LIMIT_TOL:g} "
                      f"past their joint limits, left as they are: {'; '.join(notes['far'][:3])}",
                      MBMDataWarning, stacklevel=3)


def fit_to_robot(mbm: MBMSet, robot, where: str) -> MBMSet:
    """The set fitted to the robot model it will run on.

    Each problem keeps only the fixed joints that are DOFs of the robot (a fixed joint of the
    URDF keeps the URDF's value); start and goal values at most :data:`LIMIT_TOL` past a joint
    limit are clipped to it. Fixed joints the robot does not have, clipped values and values
    farther out are reported as :class:`MBMDataWarning` (one per kind).

    Raises:
        SpecError: A planning joint that is not a DOF of the robot.
    """
    for joint in mbm.joints:
        if joint not in robot.dof_names:
            raise SpecError(f"{where}: joints", f"'{joint}' is not a joint of {robot.name}; "
                                                f"its DOFs: {', '.join(robot.joint_names)}")
    lower, upper = robot.dof_limits(mbm.joints)
    notes: dict = {"absent": set(), "clipped": [], "far": []}
    problems = {scene: [_fit_problem(p, robot, lower, upper, f"{where}: problems.{scene}[{i}]",
                                     notes) for i, p in enumerate(items)]
                for scene, items in mbm.problems.items()}
    _warn_notes(notes, robot, where)
    return replace(mbm, problems=problems)


def mbm_problems(mbm: MBMSet, robot_source: dict, scenes: list[str] | None = None,
                 limit: int | None = None) -> list:
    """The set's problems as BenchProblems (``limit`` per scene); fit the set to the robot
    first (:func:`fit_to_robot`)."""
    from casplan.bench.problems import BenchProblem

    unknown = [s for s in scenes or [] if s not in mbm.problems]
    if unknown:
        raise SpecError("--scenes", f"unknown scene '{unknown[0]}'; the set has: "
                                    f"{', '.join(mbm.problems)}")
    out = []
    for scene in scenes or list(mbm.problems):
        for p in mbm.problems[scene][:limit]:
            out.append(BenchProblem(f"mbm_{mbm.robot}", scene, p.index, robot_source,
                                    "+".join(mbm.joints), p.fixed_joints, p.start, p.goal,
                                    p.obstacles, []))
    return out


def problem_spec(problem: MBMProblem, mbm: MBMSet, urdf: str | Path, robot=None,
                 n_steps: int = 20, coeff: float = 20.0, dist_pen: float = 0.03) -> dict:
    """A casplan spec for one problem with the default benchmark settings (see
    :class:`casplan.bench.settings.BenchSettings`) but for the given size and collision weights.

    With ``robot`` given, only the problem's fixed joints that are DOFs of it are set."""
    from casplan.bench.problems import BenchProblem
    from casplan.bench.problems import problem_spec as bench_spec
    from casplan.bench.settings import BenchSettings

    fixed = {k: v for k, v in problem.fixed_joints.items()
             if robot is None or k in robot.dof_names}
    bench = BenchProblem(f"mbm_{mbm.robot}", problem.scene, problem.index,
                         {"urdf": str(Path(urdf).resolve())}, "+".join(mbm.joints), fixed,
                         problem.start, problem.goal, problem.obstacles, [])
    settings = BenchSettings(n_steps=n_steps, coeff=coeff, dist_pen=dist_pen)
    return bench_spec(bench, settings)


def _describe(source: dict) -> str:
    robot = source.get("urdf") or f"installed model '{source['model']}'"
    return robot + (f", SRDF {source['srdf']}" if "srdf" in source else "")


def main(argv: list[str]) -> int:
    """``casplan bench mbm``: a MotionBenchMaker set, in parallel, with a table and a figure."""
    import argparse

    from casplan import data
    from casplan.bench.run import common_arguments, execute, settings_for
    from casplan.robot import Robot

    parser = argparse.ArgumentParser(prog="casplan bench mbm", description=main.__doc__)
    which = parser.add_mutually_exclusive_group()
    which.add_argument("--set", choices=data.mbm_sets(),
                       help="a set casplan ships (default: panda)")
    which.add_argument("--file", help="a casplan-mbm-v1 problem set file")
    parser.add_argument("--robot", help="URDF or installed model name (default: the model the "
                                        "set was made with, beside the set or shipped)")
    parser.add_argument("--srdf", help="the robot's SRDF (default: beside its URDF)")
    common_arguments(parser)
    args = parser.parse_args(argv)
    file = Path(args.file) if args.file else data.mbm_file(args.set or "panda")
    mbm = load_mbm(file)
    source = resolve_robot(file, mbm, args.robot, args.srdf)
    print(f"{file.name}: robot {_describe(source)}")
    robot = Robot.load(source.get("urdf") or source["model"], srdf=source.get("srdf"))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", MBMDataWarning)
        fitted = fit_to_robot(mbm, robot, file.name)
    for warning in caught:
        print(f"warning: {warning.message}")
    _check_meshes(robot)
    problems = mbm_problems(fitted, source, args.scenes, args.limit)
    settings = settings_for(args, {})
    title = f"MotionBenchMaker {mbm.robot} ({file.name})"
    return execute(problems, settings, args, title)


def _check_meshes(robot) -> None:
    """A missing collision mesh is an error before any worker starts."""
    from casplan.collision import link_shapes

    link_shapes(robot)
