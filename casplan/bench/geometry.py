"""``casplan bench geometry``: obstacles from a depth camera as boxes, mesh or convex pieces.

The measured version of the trajoptpy tutorial's table (construction cost, check speed, normal
quality). The PR2 stands across TrajOpt's kitchen at the start of
``specs/pr2_drive_and_reach_kitchen.yaml``; its head camera (:data:`casplan.cloud.simulate.
HEAD_CAMERA`, a Kinect's 320 × 240 intrinsics and noise) takes a depth image of the true
kitchen by ray casting at each head pan of ``--pans`` (``--seed`` seeds the noise; image k
``seed + k``): by default the spec's pan, toward the counter, and 0.6 rad to the left, where
the table beside the way lies — one 57° image leaves the table's far half unseen, and a plan
that passes it there touched the true table while clear of every representation. Each image
is one ``point_cloud`` obstacle. For each representation of the images:

- ``build_s``: turning the image into convex pieces and their FCL objects [s];
- ``query_ms``: one collision query (every link vs the pieces and self, margin + 4 cm) at a
  waypoint of the solution, the median over its waypoints [ms];
- ``solve_s``: the SQP of the 11-DOF drive-and-reach problem against the representation, the
  start that won [s] (``check_s``: its dense check, ``compile_s``: building it, IK init
  included); ``total_s``: the whole solve, every start tried (``starts``) and the sampled
  paths' searches included [s];
- ``solved``: converged and safe by the dense check against the representation;
- ``safe_against_true_scene``: the same trajectory densely checked against the *true* kitchen
  (a second problem built with the true scene, :func:`casplan.check.trajectory_is_safe`).

``--picture PNG`` renders the three side by side over the true scene (headless Chromium), the
pieces blue, the true boxes brown, the robot at the last waypoint.

``--json FILE``: ``{"benchmark": "geometry", "seed", "pans", "pixels", "representations": {name:
{"build_s", "pieces", "query_ms", "compile_s", "solve_s", "total_s", "starts", "check_s", "solved",
"safe_against_true_scene", "status"}}}``.
"""

from __future__ import annotations

import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from casplan.bench import bench_parser
from casplan.bench.report import write_json
from casplan.check import SafetyReport, trajectory_is_safe
from casplan.cloud import REPRESENTATIONS, PointCloud, clear_cache
from casplan.cloud.geometry import warm_up as warm_up_clouds
from casplan.cloud.simulate import KINECT_QVGA, camera_pose, depth_image
from casplan.compiler import compile as compile_problem
from casplan.errors import CasplanError
from casplan.robot import Robot
from casplan.sampling.checker import warm_up
from casplan.scene import Obstacle, Scene
from casplan.solving import solve
from casplan.solving import warm_up as warm_up_solve
from casplan.spec import load_spec

SPEC = "pr2_drive_and_reach_kitchen.yaml"
SETTINGS: dict[str, dict[str, Any]] = {
    "boxes": {"voxel_size": 0.05},
    "mesh": {"max_faces": 600, "thickness": 0.05},
    "convex": {"max_faces": 600, "thickness": 0.05, "concavity": 4.0, "max_pieces": 64},
}
"""Each representation's settings (:class:`casplan.cloud.PointCloud` fields)."""


def spec_path() -> Path:
    return Path(__file__).resolve().parents[2] / "specs" / SPEC


PANS = (0.15, 0.75)
"""Head pans of the images [rad]: the spec's (toward the counter) and 0.6 rad to the left."""


def camera_images(robot: Robot, spec, seed: int, pans: tuple[float, ...] = PANS
                  ) -> tuple[list[tuple[np.ndarray, np.ndarray]], Scene]:
    """([(depth image, camera pose)] one per head pan, true scene) with the robot at the
    spec's start (its head back at the spec's pan after)."""
    section = spec.raw.robot
    robot.set_joint_values(dict(section.joint_values))
    robot.set_joint_values(section.start, spec.raw.basic_info.manip)
    true_scene = Scene.from_spec(spec.raw.scene, spec.base_dir)
    images = []
    for k, pan in enumerate(pans):
        robot.set_joint_values({"head_pan_joint": pan})
        T = camera_pose(robot)
        images.append((depth_image(true_scene, T, KINECT_QVGA, seed=seed + k), T))
    robot.set_joint_values(dict(section.joint_values))
    return images, true_scene


def cloud_obstacles(name: str, images: list[tuple[np.ndarray, np.ndarray]]) -> list[Obstacle]:
    """The point-cloud obstacles of a representation, one per image."""
    return [Obstacle(f"camera_{name}_{k}", "point_cloud", cloud=PointCloud(
        depth=depth, intrinsics=KINECT_QVGA, camera_pose=T_cam, representation=name,
        source=f"cloud[{name}][{k}]", **SETTINGS[name])) for k, (depth, T_cam) in
        enumerate(images)]


def _query_ms(problem, trajectory: np.ndarray) -> float:
    margin = 0.05 + 0.04
    times = []
    for q in trajectory:
        t0 = time.perf_counter()
        problem.collision.contacts_at(q, margin)
        times.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(times))


def run_representation(name: str, robot: Robot, spec, images, true_problem) -> dict:
    """One row of the benchmark (see the module docstring), and the solved problem/result."""
    from casplan.collision.obstacles import ObstacleSet

    clear_cache()
    obstacles = cloud_obstacles(name, images)
    scene = Scene(obstacles)
    t0 = time.perf_counter()
    pieces = len(ObstacleSet(scene, {}).entries)
    build_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    problem = compile_problem(spec, robot, scene)
    compile_s = time.perf_counter() - t0
    result = solve(problem)
    safe = trajectory_is_safe(result.trajectory, true_problem)
    row = {"build_s": build_s, "pieces": pieces, "query_ms": _query_ms(problem, result.trajectory),
           "compile_s": compile_s, "solve_s": result.timings["solve"],
           "total_s": result.timings["total"], "starts": len(result.attempts),
           "check_s": result.timings.get("check", 0.0), "solved": bool(result.success),
           "safe_against_true_scene": bool(safe.safe), "status": str(result.status),
           "check": (SafetyReport.from_dict(result.safety).describe()
                     if result.safety is not None else ""),
           "true_check": safe.describe()}
    return {"row": row, "problem": problem, "result": result, "obstacles": obstacles}


def picture(out: Path, runs: dict, robot: Robot, spec, true_scene: Scene) -> Path:
    """The representations side by side over the true scene (one render each, stitched)."""
    from PIL import Image

    from casplan.viewer.commands import render

    images = []
    for name, run in runs.items():
        scene = Scene([*true_scene, *run["obstacles"]])
        problem = compile_problem(spec, robot, scene)
        file = out.with_name(f"{out.stem}_{name}.png")
        render(run["result"], file, problem=problem, step=run["result"].trajectory.shape[0] - 1,
               size=(700, 560), timeout=120.0)
        images.append(Image.open(file).convert("RGB"))
    width = sum(i.width for i in images)
    sheet = Image.new("RGB", (width, max(i.height for i in images)), "white")
    x = 0
    for image in images:
        sheet.paste(image, (x, 0))
        x += image.width
    sheet.save(out)
    return out


def format_table(rows: dict[str, dict]) -> str:
    head = (f"{'representation':<14} {'pieces':>6} {'build s':>8} {'query ms':>9} "
            f"{'solve s':>8} {'total s':>8} {'starts':>6} {'solved':>7} "
            f"{'safe (true scene)':>18}")
    lines = [head, "-" * len(head)]
    for name, r in rows.items():
        lines.append(f"{name:<14} {r['pieces']:>6} {r['build_s']:>8.3f} {r['query_ms']:>9.2f} "
                     f"{r['solve_s']:>8.3f} {r['total_s']:>8.3f} {r['starts']:>6} "
                     f"{r['solved']!s:>7} "
                     f"{r['safe_against_true_scene']!s:>18}")
    return "\n".join(lines)


def main(argv: list[str]) -> int:
    parser = bench_parser("casplan bench geometry", __doc__)
    parser.add_argument("--seed", type=int, default=0, help="seed of the sensor noise")
    parser.add_argument("--pans", nargs="+", type=float, default=list(PANS), metavar="RAD",
                        help="head pans of the depth images [rad] (default: %(default)s)")
    parser.add_argument("--representations", nargs="+", choices=REPRESENTATIONS,
                        default=list(REPRESENTATIONS))
    parser.add_argument("--picture", type=Path, metavar="PNG",
                        help="also render the representations side by side over the true scene")
    args = parser.parse_args(argv)
    robot = Robot.load("pr2")
    spec = load_spec(spec_path())
    warm_up()  # the compiled loops (~20 s the first time after an install) are not timed
    warm_up_solve()
    warm_up_clouds()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        images, true_scene = camera_images(robot, spec, args.seed, tuple(args.pans))
        true_problem = compile_problem(spec, robot, true_scene)
        runs = {name: run_representation(name, robot, spec, images, true_problem)
                for name in args.representations}
    rows = {name: run["row"] for name, run in runs.items()}
    print(f"casplan bench geometry: {len(images)} {KINECT_QVGA.width}×{KINECT_QVGA.height} depth "
          f"images of the kitchen (head pans {args.pans} rad, seed {args.seed}), the 11-DOF "
          "drive-and-reach against each representation")
    print(format_table(rows))
    if args.json:
        data = {"benchmark": "geometry", "seed": args.seed, "pans": list(args.pans),
                "pixels": int(sum(depth.size for depth, _ in images)), "representations": rows}
        print(f"wrote {write_json(args.json, data)}")
    if args.picture:
        try:
            print(f"wrote {picture(args.picture, runs, robot, spec, true_scene)}")
        except (CasplanError, TimeoutError, OSError) as err:  # Chromium missing or too slow
            print(f"no picture: {type(err).__name__}: {err}")
            return 1
    return 0
