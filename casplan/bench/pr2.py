"""TrajOpt's own PR2 benchmark: tabletop, bookshelves, kitchen_counter (``casplan bench pr2``).

Problems are made as the original ``benchmark.py`` made them (the recipe in
``casplan/data/scenes/trajopt/README.md``): the robot at a fixed posture per scene, a 10 × 10
grid of gripper positions at z = 0.8 m with the tool frame aligned with the world, kept where a
collision-free IK solution exists (casplan's own IK, collision-aware, seeded restarts: the result
is deterministic). The multi-start is the original's: straight line, then start → posture → goal
through four postures (mirrored for the right arm). Generated problems are cached on disk.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import yaml

from casplan.bench.problems import BenchProblem
from casplan.errors import SpecError

LEFT = ["l_shoulder_pan_joint", "l_shoulder_lift_joint", "l_upper_arm_roll_joint",
        "l_elbow_flex_joint", "l_forearm_roll_joint", "l_wrist_flex_joint", "l_wrist_roll_joint"]
RIGHT = [name.replace("l_", "r_", 1) for name in LEFT]

STATES = {
    "tabletop": (0.0, [0.849, 0.78, 1.396, -0.828, 0.688, -1.519, 0.394],
                 [-0.658, 0.889, -1.431, -1.073, -0.705, -1.107, 2.807]),
    "kitchen_counter": (0.21, [1.5, 1.0, 0.005683, -1.4, 0.0007994, -0.7439, 0.0004989],
                        [-1.5, 0.018, -0.005238, -1.4, -0.0004171, -0.7447, -0.001]),
}
STATES["bookshelves"] = STATES["tabletop"]
"""(torso, left arm, right arm) start postures per scene."""

ARM = {"tabletop": "leftarm", "bookshelves": "leftarm", "kitchen_counter": "rightarm"}

POSTURES_LEFT = [
    [-0.243379, 0.103374, -1.6, -2.27679, 3.02165, -2.03223, -1.6209],  # chest fwd
    [-1.68199, -0.088593, -1.6, -2.08996, 3.04403, -0.41007, -1.39646],  # side fwd
    [-0.0428341, -0.489164, -0.6, -1.40856, 2.32152, -0.669566, -2.13699],  # face up
    [0.0397607, 1.18538, -0.8, -0.756239, -2.84594, -1.06418, -2.42207],  # floor down
]


def postures(arm: str) -> list[list[float]]:
    """The four waypoint postures; for the right arm joints 0, 2, 4, 6 are negated."""
    if arm == "leftarm":
        return [list(p) for p in POSTURES_LEFT]
    sign = np.array([-1, 1, -1, 1, -1, 1, -1])
    return [list(np.asarray(p) * sign) for p in POSTURES_LEFT]


def target_grid() -> list[list[float]]:
    """x ∈ {0.35 … 0.80} (outer) × y ∈ {0 … 0.45} (inner), z = 0.8 [m]."""
    return [[round(0.35 + 0.05 * i, 2), round(0.05 * j, 2), 0.8]
            for i in range(10) for j in range(10)]


def _scene_obstacles(path: Path) -> list[dict]:
    data = yaml.safe_load(path.read_text())
    if not isinstance(data, dict) or data.get("format") != "casplan-scene-v1":
        raise SpecError(str(path), "expected a casplan-scene-v1 file")
    return list(data["obstacles"])


def _cache_file(scene_file: Path, scene: str, seed: int, targets: list[int]) -> Path:
    from casplan.cache import cache_dir

    digest = hashlib.sha256(scene_file.read_bytes() + f"{scene}{seed}{targets}v1".encode())
    return cache_dir() / "bench" / f"pr2_{scene}_{digest.hexdigest()[:16]}.json"


def _state(scene: str) -> dict[str, float]:
    torso, left, right = STATES[scene]
    return {"torso_lift_joint": torso, **dict(zip(LEFT, left, strict=True)),
            **dict(zip(RIGHT, right, strict=True))}


def _solve_goals(scene: str, obstacles: list[dict], seed: int, targets: list[int],
                 progress: bool = False) -> list:
    """(grid index, IK goal) for every target with a collision-free IK solution."""
    from casplan.bench.progress import progress_bar
    from casplan.ik import IKFailed, solve_ik
    from casplan.robot import Robot
    from casplan.scene import Scene
    from casplan.spec.models import SceneSpec

    robot = Robot.load("pr2")
    state = _state(scene)
    robot.set_joint_values(list(state.values()), list(state))
    arm = ARM[scene]
    link = f"{arm[0]}_gripper_tool_frame"
    world = Scene.from_spec(SceneSpec.model_validate({"obstacles": obstacles}), Path.cwd())
    goals = []
    grid = target_grid()
    bar = progress_bar(len(targets), f"IK {scene}", unit="target") if progress else None
    for i in targets:
        try:
            q = solve_ik(robot, arm, link, grid[i], [1, 0, 0, 0], scene=world, restarts=8,
                         rng_seed=seed + i)
            goals.append((i, [float(v) for v in q]))
        except IKFailed:
            pass
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    return goals


def _cached_goals(scene_file: Path, scene: str, obstacles: list[dict], seed: int,
                  targets: list[int], announce: bool, progress: bool) -> list:
    """The scene's IK goals from the cache, or generated (and cached)."""
    cache = _cache_file(scene_file, scene, seed, targets)
    if cache.is_file():
        return json.loads(cache.read_text())
    if announce:
        print(f"building the PR2 problems of {scene}: collision-aware IK for {len(targets)} "
              f"targets (once; cached in {cache})", flush=True)
    goals = _solve_goals(scene, obstacles, seed, targets, progress)
    cache.parent.mkdir(parents=True, exist_ok=True)
    cache.write_text(json.dumps(goals))
    return goals


def pr2_problems(scenes_dir: str | Path | None = None, scenes: list[str] | None = None,
                 seed: int = 0, limit: int | None = None, targets: list[int] | None = None,
                 announce: bool = False, progress: bool = False) -> list[BenchProblem]:
    """The benchmark's problems per scene (generated once, then read from the cache).

    Args:
        scenes_dir: Folder of the scene files (default: the TrajOpt scenes casplan ships).
        scenes: Scene names (default all three).
        seed: Seed of the IK restarts.
        limit: At most this many problems per scene (the first valid grid points).
        targets: Grid indices to try (default all 100, x outer, y inner).
        announce: Print a line when a scene's problems are generated (and where they are
            cached).
        progress: Show the progress of that generation.
    """
    from casplan import data

    scenes_dir = data.data_path("scenes/trajopt") if scenes_dir is None else scenes_dir
    scenes = scenes or list(ARM)
    targets = list(range(100)) if targets is None else list(targets)
    out = []
    for scene in scenes:
        if scene not in ARM:
            raise SpecError("--scenes", f"unknown PR2 scene '{scene}'; known: {', '.join(ARM)}")
        scene_file = Path(scenes_dir) / f"{scene}.yaml"
        if not scene_file.is_file():
            raise SpecError(str(scene_file), "scene file not found")
        obstacles = _scene_obstacles(scene_file)
        goals = _cached_goals(scene_file, scene, obstacles, seed, targets, announce, progress)
        arm, state = ARM[scene], _state(scene)
        joints = LEFT if arm == "leftarm" else RIGHT
        start = [state[j] for j in joints]
        fixed = {k: v for k, v in state.items() if k not in joints}
        out += [BenchProblem("trajopt_pr2", scene, i, {"model": "pr2"}, arm, fixed, start, goal,
                             obstacles, postures(arm)) for i, goal in goals[:limit]]
    return out


PR2_DEFAULTS = {"n_steps": 15, "coeff": 10.0, "dist_pen": 0.05, "waypoint_first_joint": ["keep"]}
"""The original benchmark's problem (collision coeff 10, margin 5 cm, the postures as they are)
but with 15 waypoints instead of 11: with 11, segments of over 1 rad let one tabletop problem
(target 31) end 0.2–1.5 mm inside the table between waypoints from every start, even escalated;
with 15 all 193 valid problems are solved (measured)."""


def main(argv: list[str]) -> int:
    """``casplan bench pr2``: TrajOpt's PR2 scenes, problems made by casplan's IK."""
    import argparse

    from casplan.bench.run import common_arguments, execute, settings_for

    parser = argparse.ArgumentParser(prog="casplan bench pr2", description=main.__doc__)
    parser.add_argument("--scenes-dir", help="folder of the scene files (default: the TrajOpt "
                                             "scenes casplan ships)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the IK restarts")
    parser.add_argument("--targets", type=int, nargs="+", help="grid indices (default all 100)")
    common_arguments(parser)
    args = parser.parse_args(argv)
    problems = pr2_problems(args.scenes_dir, args.scenes, args.seed, args.limit, args.targets,
                            announce=True, progress=not args.no_progress)
    settings = settings_for(args, PR2_DEFAULTS)
    return execute(problems, settings, args, "TrajOpt PR2 scenes")
