"""``plan_walk``: a static walk as a chain of phase problems, each built once.

Each step is two phases (the original TrajOpt's Atlas walk, four phases per cycle): **shift**
the centre of mass over the stance foot with both feet planted (its last waypoint over the
stance foot alone), then **swing** the other foot to its landing pose with the COM over the
stance foot throughout. The three phase problems (shift, swing left, swing right; see
:mod:`casplan.humanoid.phases`) are compiled once; every phase of every step re-solves one of
them with new term parameters — its start (the last waypoint of the phase before), the feet's
ground poses and the support polygons — from a stationary initial trajectory at that start.

A phase succeeds when its constraints hold and its motion is certified free of self-collision
(:func:`casplan.check.trajectory_is_safe`). The certificate of a phase needs only its own
trajectory, so with a second core it runs in a worker process while the next phase is solved
(:mod:`casplan.humanoid.certifier`); the walk goes on from a feasible phase and waits for every
certificate at the end. A phase whose certificate fails is solved again here with the check and
its collision escalation (as :func:`casplan.solve` does alone), and the phases after it are
planned again from its new end: the walk is the one the phases certified one by one would give.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable, Mapping

import numpy as np

from casplan.check import SafetyReport
from casplan.errors import CasplanError
from casplan.humanoid.certifier import PhaseCertifier
from casplan.humanoid.footsteps import (
    SIDES,
    Step,
    feet_points,
    hull_vertices,
    plan_footsteps,
    support_values,
)
from casplan.humanoid.phases import PhaseSpecs, SupportTerm, WalkProblems
from casplan.humanoid.result import PhaseReport, WalkResult
from casplan.problem import Problem
from casplan.robot import Robot
from casplan.solving import record_check, solve
from casplan.terms.balance import ground_pose, polygon_from_parameter

GROUND_TOLERANCE = 1e-3
"""A start sole farther than this from the ground z = 0 is not planted [m]."""
FLAT_TOLERANCE = 0.01
"""A start sole tilted more than this is not flat [rad]."""

Observer = Callable[[PhaseReport], None]
"""Called after each phase with its report."""


def plan_walk(robot: Robot, steps: int = 4, step_length: float = 0.1, *, first: str = "left",
              solver: str = "ipopt", qp: str | None = None,
              phases: PhaseSpecs | WalkProblems | None = None,
              feet: tuple[str, str] = ("left_sole_link", "right_sole_link"),
              observer: Observer | None = None, background_checks: bool = True) -> WalkResult:
    """Plan ``steps`` steps forward (see the module docstring and
    :func:`casplan.humanoid.footsteps.plan_footsteps`).

    Args:
        robot: A legged robot with a floating base, both soles flat on the ground (e.g. Talos
            after ``set_named_state("half_sitting")`` and ``place_on_ground``); its state is the
            start and gives the joints the phases do not move.
        steps: Number of steps (two phases each).
        step_length: How far the swing foot lands ahead of the stance foot [m].
        first: The foot that steps first (``left``: the walk starts by shifting onto the right).
        solver: ``ipopt`` or ``sqp``.
        qp: QP backend of the SQP (default: the phase specs').
        phases: Phase specs, or phase problems built before (reused as they are).
        feet: The left and right sole links.
        observer: Called with each phase's report as soon as it is solved and certified, in
            order.
        background_checks: Certify each phase in a worker process while the next is solved
            (where a second core and ``fork`` exist; see the module docstring); False
            certifies each phase before the next starts.

    Returns:
        The walk; a phase that fails ends it (``success`` False, ``message`` names the phase,
        its status and its largest violation).

    Raises:
        CasplanError: A robot without the sole frames or a floating base, soles not flat on the
            ground, a step beyond the legs' reach, or a support polygon with fewer than 3
            points (a degenerate sole).
    """
    t0 = time.perf_counter()
    _check_robot(robot, feet)
    problems = phases if isinstance(phases, WalkProblems) else WalkProblems(robot, phases, feet)
    compile_s = 0.0 if isinstance(phases, WalkProblems) else time.perf_counter() - t0
    q = robot.joint_values(list(problems.dofs))
    plan = plan_footsteps(_start_feet(problems, q), steps, step_length, first)
    _check_reach(robot, problems, plan)
    certifier = problems.certifier() if background_checks else None
    walk = _Walk(problems, solver, qp, observer, certifier)
    walk.plan([(kind, step) for step in plan for kind in ("shift", f"swing_{step.swing}")], q)
    if not isinstance(phases, WalkProblems):
        problems.close()
    total = time.perf_counter() - t0
    timings = {"compile": compile_s, "solve": walk.solve_s, "total": total}
    ok = len(walk.reports) == 2 * steps and all(r.success for r in walk.reports)
    plural = "s" if steps != 1 else ""
    message = f"planned {steps} step{plural} in {2 * steps} phases" if ok else walk.failure()
    return WalkResult(np.vstack(walk.parts), list(problems.dofs), walk.reports, walk.solver_name,
                      timings, ok, message)


def _check_robot(robot: Robot, feet: tuple[str, str]) -> None:
    if robot.base.kind != "floating":
        raise CasplanError(f"plan_walk: {robot.name} has a {robot.base.kind} base; walking needs "
                           "a floating base (Robot.load(..., base='floating'))")
    missing = [link for link in feet if link not in robot.link_names]
    if missing:
        raise CasplanError(f"plan_walk: robot '{robot.name}' has no sole frame "
                           f"{', '.join(repr(m) for m in missing)}; name its left and right sole "
                           f"links with feet=(left, right) (given: {feet})")


def _start_feet(problems: WalkProblems, q: np.ndarray) -> dict[str, np.ndarray]:
    """The feet's ground poses at the start, checked to be flat on the ground."""
    kin = problems.problems["shift"].kinematics
    out = {}
    for side, link in problems.feet.items():
        T = kin.link_transform_numeric(link, q)
        tilt = float(np.arccos(np.clip(T[2, 2], -1.0, 1.0)))
        if abs(T[2, 3]) > GROUND_TOLERANCE or tilt > FLAT_TOLERANCE:
            raise CasplanError(
                f"plan_walk: the walk starts with both soles flat on the ground; {link} is at "
                f"z = {T[2, 3] * 1e3:.1f} mm, tilted {tilt:.3f} rad (robot.place_on_ground("
                f"{list(problems.feet.values())}) puts them there)")
        out[side] = ground_pose(T)
    return out


def leg_reach(robot: Robot, sole: str) -> tuple[np.ndarray, float]:
    """(hip position in the root frame at the zero posture, leg length [m]) of a sole link: the
    hip is the first joint below the root on the sole's chain, the length the distance from it
    to the sole, straightened (the sum of the chain's joint-to-joint distances)."""
    chain = [j for j in robot.tree.path(sole) if j.name not in robot.base.dofs]
    names = list(robot.base.dofs)
    kin = robot.kinematics(names)
    zero = np.zeros(len(names))
    points = [kin.link_transform_numeric(j.child, zero)[:3, 3] for j in chain if j.movable]
    points.append(kin.link_transform_numeric(sole, zero)[:3, 3])
    return points[0], float(np.sum(np.linalg.norm(np.diff(points, axis=0), axis=1)))


def _check_reach(robot: Robot, problems: WalkProblems, plan: list[Step]) -> None:
    """Refuse a step no pair of legs can span: the swing sole's landing farther from the
    stance sole than both legs straightened plus the distance between the hips."""
    hips, lengths = zip(*(leg_reach(robot, problems.feet[s]) for s in SIDES), strict=True)
    reach = float(np.linalg.norm(hips[0] - hips[1])) + sum(lengths)
    for step in plan:
        gap = float(np.linalg.norm(step.target[:2] - step.feet[step.stance][:2]))
        if gap > reach:
            raise CasplanError(
                f"plan_walk: step {step.index} cannot be reached: the {step.swing} sole would "
                f"land {gap:.2f} m from the {step.stance} sole, beyond the legs' reach "
                f"({reach:.2f} m: both legs straightened and the hips' distance)")


Phase = tuple[str, Step]
"""A phase to solve: its kind (``shift``, ``swing_left``, ``swing_right``) and its step."""


class _Walk:
    """The phases solved so far: reports, trajectory parts and the time spent.

    With a certifier, a feasible phase's certificate is queued and the walk goes on;
    :attr:`unsettled` holds the reports whose certificate (or observer call) is still to come.
    """

    def __init__(self, problems: WalkProblems, solver: str, qp: str | None,
                 observer: Observer | None, certifier: PhaseCertifier | None) -> None:
        self.problems, self.solver, self.qp, self.observer = problems, solver, qp, observer
        self.certifier = certifier
        self.rects = problems.sole_rects()
        self.reports: list[PhaseReport] = []
        self.parts: list[np.ndarray] = []
        self.unsettled: deque[PhaseReport] = deque()
        self.solve_s, self.n_waypoints, self.solver_name = 0.0, 0, solver
        self.last = np.zeros(0)

    def plan(self, phases: list[Phase], q0: np.ndarray) -> None:
        """Solve the phases in order from q0 until one fails; then, if a background
        certificate failed, solve from that phase on again with the checks here."""
        self._solve_from(phases, 0, q0)
        if self.certifier is None:
            return
        self._settle(wait=True)
        bad = next((i for i, r in enumerate(self.reports) if not r.success
                    and r.result is not None and r.result.feasible), None)  # its certificate
        if bad is not None:
            self._truncate(bad)
            self.certifier = None
            self._solve_from(phases, bad, q0)

    def _solve_from(self, phases: list[Phase], first: int, q0: np.ndarray) -> None:
        for kind, step in phases[first:]:
            if not self.run(kind, step, self.last if self.parts else q0):
                break

    def run(self, kind: str, step: Step, q: np.ndarray) -> bool:
        """Solve one phase from q; False when it failed (the walk ends there). With a
        certifier, a feasible phase is certified in the background and counts as going on."""
        problem = self.problems.problems[kind]
        parameters, sides, name = phase_setup(kind, step, q, self.rects, self.problems)
        t0 = time.perf_counter()
        result = solve(problem, solver=self.solver, qp=self.qp,
                       x_init=np.tile(q, (problem.n_steps, 1)), parameters=parameters,
                       check=self.certifier is None)
        seconds = time.perf_counter() - t0
        self.solve_s += seconds
        self.solver_name = result.solver
        traj = result.trajectory
        first = max(self.n_waypoints - 1, 0)
        self.parts.append(traj if not self.parts else traj[1:])
        self.n_waypoints = first + problem.n_steps
        worst = max(result.violations, key=lambda k: result.violations[k], default="")
        feet = step.feet if kind == "shift" else step.after
        report = PhaseReport(
            f"step {step.index}: {name}", kind, step.index, str(result.status), result.success,
            result.max_violation, worst if result.violations.get(worst, 0.0) > 0 else "",
            support_margin(problem, self.problems.supports[kind], traj, parameters), first,
            self.n_waypoints - 1, parameters, hull_vertices(feet_points(self.rects, feet, sides)),
            seconds, problem, result)
        self.reports.append(report)
        self.unsettled.append(report)
        self.last = traj[-1].copy()
        if self.certifier is not None and result.feasible:
            self.certifier.submit(kind, traj)
        self._settle(wait=False)
        return result.success if self.certifier is None else result.feasible

    def _settle(self, wait: bool) -> None:
        """Record the certificates that are ready (all of them when ``wait``) and call the
        observer with each report whose outcome is known, in order."""
        while self.unsettled:
            report = self.unsettled[0]
            result = report.result
            if (self.certifier is not None and result is not None and result.safe is None
                    and result.feasible):  # its certificate is queued
                if not wait and not self.certifier.ready():
                    return
                found = self.certifier.take()
                record_check(result, found.report, found.seconds)
                report.success = result.success
            self.unsettled.popleft()
            if self.observer is not None:
                self.observer(report)

    def _truncate(self, count: int) -> None:
        """Keep the first ``count`` phases (the walk goes on from the last of them)."""
        del self.reports[count:], self.parts[count:]
        self.n_waypoints = self.reports[-1].last + 1 if self.reports else 0
        self.last = self.parts[-1][-1].copy() if self.parts else np.zeros(0)

    def failure(self) -> str:
        """Which phase failed, how, and by how much."""
        bad = next((r for r in self.reports if not r.success), None)
        if bad is None:
            return "the walk ended early"
        result = bad.result
        why = bad.status if result is None or result.safe is not False else (
            f"{bad.status} but {SafetyReport.from_dict(result.safety or {}).describe()}")
        where = f" in '{bad.worst_constraint}'" if bad.worst_constraint else ""
        return (f"{bad.name} ({bad.kind} phase) failed: {why}, max violation "
                f"{bad.max_violation:.3g}{where}")


def phase_setup(kind: str, step: Step, q: np.ndarray, rects: dict[str, np.ndarray],
                problems: WalkProblems) -> tuple[dict[str, np.ndarray], tuple[str, ...], str]:
    """(term parameters, feet on the ground, name) of a phase of ``step`` starting at q."""
    edges = {n: t.max_edges for n, t in problems.supports[kind].items()}
    stance, swing = step.stance, step.swing

    def polygon(sides: tuple[str, ...], feet: Mapping[str, np.ndarray], name: str) -> np.ndarray:
        path = f"step {step.index} ({kind}).{name}"
        return support_values(feet_points(rects, feet, sides), edges[name], path)

    if kind == "shift":
        params = {"start": q, "left_sole": step.feet["left"], "right_sole": step.feet["right"],
                  "support": polygon(SIDES, step.feet, "support"),
                  "next_support": polygon((stance,), step.feet, "next_support")}
        return params, SIDES, f"shift onto the {stance} foot"
    params = {"start": q, "stance_sole": step.feet[stance], "swing_target": step.target,
              "support": polygon((stance,), step.feet, "support")}
    return params, (stance,), f"swing the {swing} foot"


def support_margin(problem: Problem, supports: Mapping[str, SupportTerm],
                   trajectory: np.ndarray, parameters: Mapping[str, np.ndarray]) -> float:
    """The smallest distance of the COM's ground projection inside the polygon of any
    polygon-parameter ``zmp`` term (``supports``) at its waypoints [m] (negative: outside)."""
    com = com_path(problem, trajectory)
    margins = [np.inf]
    for name, term in supports.items():
        A, c = polygon_from_parameter(parameters[name])
        margins += [float(-(A @ com[t, :2] + c).max()) for t in term.timesteps]
    return float(min(margins))


def com_path(problem: Problem, trajectory: np.ndarray) -> np.ndarray:
    """(n, 3) centre of mass at each row of a trajectory of the problem's DOFs [m]."""
    traj = np.asarray(trajectory, float).reshape(-1, problem.n_dof)
    f = problem.kinematics.com_function().map(len(traj))
    p = np.repeat(problem.robot_p.reshape(-1, 1), len(traj), axis=1)
    return np.asarray(f(traj.T, p)).T
