"""``casplan bench ik``: success rate and time of ``casplan.ik`` on random reachable targets.

Two scenes, 100 targets each (``--targets``):

- ``table``: the PR2 at the origin with the tutorial's table, right arm (7 DOF); gripper
  positions above the table, the gripper horizontal or tilted down up to 60°, yawed ±45°.
- ``kitchen``: TrajOpt's kitchen, right arm + torso + base (11 DOF), the robot standing in the
  middle of the kitchen; gripper positions over the counter (in front of the fridge, the
  counter top and the sink), the gripper facing the counter, tilted down up to 60°, yawed ±30°.

Whether a target is reachable is decided by a generous *reference* solve, not by the answer
under test: the same restarts and local solve with 400 restarts, three times looser
tolerances (3 mm, 0.03 rad), another random stream and no time limit. A target it cannot
reach collision-free is drawn again; it does not count. The solve under test is
``casplan.ik`` with its defaults (1 mm, 0.01 rad, 50 restarts), collision-checked against the
scene and the robot itself, and each target is timed from the call to the answer (its
solver, CasADi functions and collision world are built once per scene, before timing).

``--json FILE``: ``{"benchmark": "ik", "success_rate", "median_ms", "scenes": {name:
{"success_rate", "median_ms", "cpu_median_ms", "p95_ms", "mean_restarts", "targets", "drawn",
"dofs"}}}``, the top-level figures over every target of both scenes. Times are wall-clock
[ms]; ``cpu_median_ms`` is the process CPU time, the figure that does not grow when other jobs
share the cores.
"""

from __future__ import annotations

import math
import statistics
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from casplan.bench import bench_parser, positive_int
from casplan.bench.report import write_json
from casplan.ik_local import IKOptions
from casplan.ik_search import IKFailed, IKSolver, solver_for
from casplan.robot import Robot
from casplan.scene import Scene

REFERENCE = IKOptions(pos_tol=3e-3, rot_tol=3e-2)
"""The reference solve's tolerances (three times casplan's defaults)."""
REFERENCE_RESTARTS = 400
ARM_AT_SIDE = [-1.832, -0.332, -1.011, -1.437, -1.1, -1.9, 3.074]
"""The right arm folded at the side (the tutorial's start, wrist within its limits)."""
LEFT_AT_SIDE = [1.832, -0.332, 1.011, -1.437, 1.1, -1.9, -3.074]
"""The left arm folded at the side (mirrored)."""


@dataclass(frozen=True)
class Setup:
    """A scene of the benchmark: what moves and where targets are drawn.

    Attributes:
        name: ``table`` or ``kitchen``.
        scene: The packaged scene's name.
        group: The DOFs of the IK.
        base: The robot's base pose (x, y, yaw) [m, m, rad].
        torso: torso_lift_joint [m].
        lo, hi: Corners of the box of target positions [m].
        facing: The yaw the gripper points along before the random yaw [rad].
        yaw: Largest random yaw about z [rad]; pitch: largest downward tilt [rad].
    """

    name: str
    scene: str
    group: str
    base: tuple[float, float, float]
    torso: float
    lo: tuple[float, float, float]
    hi: tuple[float, float, float]
    facing: float
    yaw: float
    pitch: float


SETUPS = {
    "table": Setup("table", "table", "rightarm", (0.0, 0.0, 0.0), 0.3, (0.45, -0.6, 0.7),
                   (0.85, 0.1, 1.0), 0.0, math.radians(45), math.radians(60)),
    "kitchen": Setup("kitchen", "kitchen", "rightarm+torso+base", (1.3, 1.2, math.pi), 0.0,
                     (0.25, 0.3, 0.8), (0.55, 1.85, 1.05), math.pi, math.radians(30),
                     math.radians(60)),
}


def robot_for(setup: Setup, robot: Robot) -> Robot:
    """The robot posed for a setup: arms at the sides, the torso, the base."""
    robot.set_joint_values(ARM_AT_SIDE, "rightarm")
    robot.set_joint_values(LEFT_AT_SIDE, "leftarm")
    robot.set_joint_values([setup.torso], ["torso_lift_joint"])
    robot.base_pose = list(setup.base)
    return robot


def draw_target(setup: Setup, rng: np.random.Generator) -> np.ndarray:
    """A random target pose (4, 4): a position in the setup's box, the gripper's x axis along
    ``facing`` turned by a random yaw and tilted down by a random pitch."""
    T = np.eye(4)
    T[:3, 3] = rng.uniform(setup.lo, setup.hi)
    yaw = setup.facing + rng.uniform(-setup.yaw, setup.yaw)
    pitch = rng.uniform(0.0, setup.pitch)
    T[:3, :3] = Rotation.from_euler("ZY", [yaw, pitch]).as_matrix()
    return T


def reachable(reference: IKSolver, T: np.ndarray, index: int) -> bool:
    """Whether the generous reference solve finds a collision-free answer."""
    try:
        reference.solve(T, restarts=REFERENCE_RESTARTS, seed=1_000_000 + index)
        return True
    except IKFailed:
        return False


def run_setup(setup: Setup, robot: Robot, targets: int, seed: int
              ) -> tuple[dict[str, Any], list[float]]:
    """Success and times of ``casplan.ik`` over ``targets`` reachable targets of a setup, and
    the times [ms]."""
    from casplan import data

    robot_for(setup, robot)
    scene = Scene.load(data.scene_file(setup.scene))
    link = "r_gripper_tool_frame"
    under_test = solver_for(robot, link, setup.group, scene, IKOptions())
    reference = IKSolver(robot, link, setup.group, scene, REFERENCE)
    rng = np.random.default_rng(seed)
    times: list[float] = []
    cpu: list[float] = []
    restarts: list[int] = []
    solved = drawn = 0
    while len(times) < targets:
        T = draw_target(setup, rng)
        drawn += 1
        if not reachable(reference, T, drawn):
            continue
        t0, c0 = time.perf_counter(), time.process_time()
        try:
            result = under_test.solve(T, restarts=50, seed=drawn)
            solved += 1
            restarts.append(result.restarts)
        except IKFailed:
            pass
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    ms = sorted(1e3 * t for t in times)
    summary = {"success_rate": solved / targets, "median_ms": statistics.median(ms),
               "p95_ms": ms[min(len(ms) - 1, math.ceil(0.95 * len(ms)) - 1)],
               "cpu_median_ms": 1e3 * statistics.median(cpu),
               "mean_restarts": float(np.mean(restarts)) if restarts else None,
               "targets": targets, "drawn": drawn, "dofs": len(under_test.dofs)}
    return summary, ms


def format_table(scenes: dict[str, dict]) -> str:
    head = (f"{'scene':<8} {'DOF':>3} {'success':>8} {'median ms':>9} {'CPU ms':>7} "
            f"{'p95 ms':>7} {'restarts':>8} {'drawn':>6}")
    lines = [head, "-" * len(head)]
    for name, r in scenes.items():
        starts = "-" if r["mean_restarts"] is None else f"{r['mean_restarts']:.1f}"
        lines.append(f"{name:<8} {r['dofs']:>3} {100 * r['success_rate']:>7.1f}% "
                     f"{r['median_ms']:>9.1f} {r['cpu_median_ms']:>7.1f} {r['p95_ms']:>7.1f} "
                     f"{starts:>8} {r['drawn']:>6}")
    return "\n".join(lines)


def main(argv: list[str]) -> int:
    parser = bench_parser("casplan bench ik", __doc__)
    parser.add_argument("--targets", type=positive_int, default=100, metavar="N",
                        help="reachable targets per scene (default 100)")
    parser.add_argument("--scenes", nargs="+", choices=list(SETUPS), default=list(SETUPS))
    parser.add_argument("--seed", type=int, default=0, help="seed of the targets")
    args = parser.parse_args(argv)
    robot = Robot.load("pr2")
    scenes, every = {}, []
    for name in args.scenes:
        scenes[name], ms = run_setup(SETUPS[name], robot, args.targets, args.seed)
        every += ms
    total = sum(r["targets"] for r in scenes.values())
    rate = sum(r["success_rate"] * r["targets"] for r in scenes.values()) / total
    median = statistics.median(every)
    print(f"casplan bench ik: {args.targets} reachable targets per scene (reachability by a "
          f"reference solve with {REFERENCE_RESTARTS} restarts, 3 mm / 0.03 rad)")
    print(format_table(scenes))
    print(f"overall: success {100 * rate:.1f}% of {total} targets, median {median:.1f} ms")
    if args.json:
        data = {"benchmark": "ik", "success_rate": rate, "median_ms": median, "scenes": scenes}
        print(f"wrote {write_json(args.json, data)}")
    return 0
