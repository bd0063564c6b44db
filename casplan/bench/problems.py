"""Benchmark problems: one record per (set, scene, index), robot-independent plain data.

A :class:`BenchProblem` is turned into a casplan spec by :func:`problem_spec` with the run's
settings; loaders for MotionBenchMaker files (:mod:`casplan.bench.mbm`) and for TrajOpt's PR2
scenes (:mod:`casplan.bench.pr2`) produce them.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from casplan.bench.settings import BenchSettings


@dataclass(frozen=True)
class BenchProblem:
    """A joint-space planning problem among obstacles.

    Attributes:
        set: Name of the problem set (``mbm_panda``, ``trajopt_pr2``).
        scene: Scene name.
        index: Index within the scene (the set's own numbering).
        robot: ``{"model": name}`` or ``{"urdf": path}`` (+ optional ``srdf``).
        manip: The planning DOFs (a manip string).
        joint_values: Other joints' fixed values.
        start: Start values of the manip DOFs.
        goal: Goal values of the manip DOFs.
        obstacles: Scene obstacles as spec entries (world frame, wxyz).
        waypoints: The set's default waypoint postures for the multi-start.
    """

    set: str
    scene: str
    index: int
    robot: dict
    manip: str
    joint_values: dict[str, float]
    start: list[float]
    goal: list[float]
    obstacles: list[dict]
    waypoints: list[list[float]] = field(default_factory=list)

    @property
    def key(self) -> str:
        return f"{self.set}/{self.scene}/{self.index}"

    def to_dict(self) -> dict:
        return asdict(self)


def waypoint_variants(problem: BenchProblem, settings: BenchSettings) -> list[list[float]]:
    """The waypoint postures of the multi-start, with the first-joint variants, in order."""
    base = settings.waypoints if settings.waypoints is not None else problem.waypoints
    start, goal = np.asarray(problem.start), np.asarray(problem.goal)
    first = {"mean": (start[0] + goal[0]) / 2, "goal": goal[0], "start": start[0]}
    out: list[list[float]] = []
    for wp in base:
        for rule in settings.waypoint_first_joint or ["keep"]:
            q = list(map(float, wp))
            if rule != "keep":
                q[0] = float(first[rule])
            if q not in out:
                out.append(q)
    return out


def problem_spec(problem: BenchProblem, settings: BenchSettings) -> dict:
    """The casplan spec of a problem under the run's settings."""
    collision = {"coeffs": [settings.coeff], "dist_pen": [settings.dist_pen],
                 "continuous": settings.continuous, "self_collision": settings.self_collision,
                 "max_contacts": settings.max_contacts}
    if settings.self_dist_pen is not None:
        collision["self_dist_pen"] = settings.self_dist_pen
    collision.update(settings.collision_params)
    waypoints = waypoint_variants(problem, settings) if settings.multi_init else []
    return {
        "robot": {**problem.robot, "joint_values": dict(problem.joint_values),
                  "start": list(problem.start)},
        "scene": {"obstacles": problem.obstacles},
        "basic_info": {"n_steps": settings.n_steps, "manip": problem.manip},
        "costs": [{"type": "joint_vel", "params": {"coeffs": [1]}}, *(
            [{"type": "collision", "params": collision}]
            if settings.collision_role == "cost" else [])],
        "constraints": [{"type": "joint", "params": {"vals": list(problem.goal)}}, *(
            [{"type": "collision", "params": collision}]
            if settings.collision_role == "constraint" else [])],
        "init_info": {"type": "straight_line", "endpoint": list(problem.goal),
                      "waypoints": waypoints},
        "solver": {"qp": settings.qp, "params": {**settings.sqp,
                                                 "max_time": settings.time_limit}},
    }
