"""``casplan.solve``: orchestration of a solve — attempts, escalation, the dense check, the budget.

Every attempt runs the back end the spec chooses (the SQP or Ipopt) on a
:class:`~casplan.problem.ProblemView` of the frozen problem, then the dense check
(:func:`casplan.check.trajectory_is_safe`) whenever the robot can collide with anything. A result
is a success when its constraints hold and — if the problem has a scene or a collision term —
the check proved it collision-free; otherwise the check's finding is a warning in the result.

- **Starts.** With waypoint postures (``init_info.waypoints`` or ``waypoints=``), a failed first
  attempt is followed by start → waypoint → goal starts, as the original benchmark does, until
  one succeeds; then, with ``init_info.sampled_paths``, by starts along sampled paths
  (RRT-Connect, :mod:`casplan.sampling`) — the first of them *before* the first init when that
  init penetrates something at more than half its waypoints
  (:func:`casplan.sampling.seed.blocked`) and the spec has no waypoints of its own. The result
  records every attempt and which one won.
- **Escalation.** A start whose result fails the dense check but lacks little clearance in the
  model (:data:`ESCALATION_MAX_DEFICIT`) is re-solved from that result with the collision
  terms' weights ×10 (a per-group weight factor of the view, as tesseract's
  ``setConstraintMeritCoeff``) and swept segments in pieces of at most 0.25 rad — arguments of
  the attempt, never changes to the problem. A result deep in collision (a local minimum) goes
  to the next start instead — told unsafe by the first waypoint found penetrating
  (:func:`casplan.check.penetrating_waypoint`, milliseconds), not by the certificate's search
  for the earliest contact (a third of a second for the drive-and-reach's straight drive
  through the table), unless it is the result returned.
- **Budget.** ``time_limit`` covers all attempts: each gets what is left, and none starts once
  it is spent.
- **Time split.** Each SQP attempt's record (``result.attempts[i]["split"]``) holds its seconds
  in the collision rows (``collision``), the model QPs (``qp``), the rest of each evaluation —
  the compiled CasADi rows and their assembly (``casadi``) — and the dense check (``check``).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from casplan.errors import SolverNotFound, SpecError, did_you_mean
from casplan.initial import polyline, waypoint_path
from casplan.problem import Problem, ProblemView
from casplan.qp import QP, QPBackend, QPSolution
from casplan.result import Result, SolveOutcome, build_result
from casplan.sqp import SQP, IterationRecord, SQPParams
from casplan.sqp.result import SQPResult
from casplan.status import Status

if TYPE_CHECKING:
    from casplan.check import SafetyReport

SOLVERS = ("sqp", "ipopt")
ESCALATION_FACTOR = 10.0
"""Factor on the collision weights per escalation."""
ESCALATION_SWEEP_STEP = 0.25
"""Largest joint step [rad] of a swept piece once escalated (see casplan.collision.segments)."""
ESCALATION_MAX_DEFICIT = 0.15
"""An unsafe result is escalated only when its collision rows lack at most this much clearance
in all [m] (Σ max(0, margin − d) over the rows of cost terms; the largest violation of
constraint terms). Measured on the MotionBenchMaker Panda, UR5 and Fetch dev sets (3 problems
per scene): escalations succeeded from deficits of 0.04 and 0.10 m, never from 0.19 m or more
(34 tries), and an escalation costs as much as a new start."""

Callback = Callable[[IterationRecord, np.ndarray], "bool | None"]
"""Called after each accepted step with (record, x); returning False stops the solve."""
Runner = Callable[[ProblemView, np.ndarray, float | None], Result]
"""``run(view, x0, seconds_left) -> Result``: one attempt of a back end."""


@dataclass(frozen=True)
class Budget:
    """A wall-clock budget over all attempts [s] (None: unlimited)."""

    limit: float | None
    t0: float

    def left(self) -> float | None:
        if self.limit is None:
            return None
        return max(self.limit - (time.perf_counter() - self.t0), 0.0)

    def spent(self) -> bool:
        left = self.left()
        return left is not None and left <= 0.0


def sqp_outcome(res: SQPResult) -> SolveOutcome:
    """A back-end neutral outcome from an SQP result."""
    return SolveOutcome(res.x, res.status, res.message, res.iterations, res.qp_solves,
                        tuple(res.log), res.solve_time, res.cnt_tolerance, res.values)


class _TimedBackend:
    """A QP backend whose solves are timed (``seconds``); implements ``casplan.qp.QPBackend``."""

    def __init__(self, backend: QPBackend) -> None:
        self.backend, self.name, self.seconds = backend, backend.name, 0.0
        self.fresh_setup = backend.fresh_setup

    def solve(self, qp: QP) -> QPSolution:
        t0 = time.perf_counter()
        try:
            return self.backend.solve(qp)
        finally:
            self.seconds += time.perf_counter() - t0

    def reset(self) -> None:
        self.backend.reset()


class _TimedView:
    """A problem view whose evaluations are timed (``seconds``); implements NLProblem."""

    def __init__(self, view: ProblemView) -> None:
        self.view, self.seconds = view, 0.0
        self.n_vars, self.rows = view.n_vars, view.rows
        self.lower, self.upper = view.lower, view.upper
        self.linear_A, self.linear_l, self.linear_u = view.linear_A, view.linear_l, view.linear_u
        self.jac_rows, self.jac_cols = view.jac_rows, view.jac_cols

    def evaluate(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        t0 = time.perf_counter()
        try:
            return self.view.evaluate(x)
        finally:
            self.seconds += time.perf_counter() - t0


def collision_seconds(problem: Problem) -> float:
    """Seconds the problem's collision blocks have spent evaluating so far."""
    from casplan.collision.linearization import CollisionBlock

    return sum(b.seconds for b in problem.blocks if isinstance(b, CollisionBlock))


def sqp_runner(problem: Problem, qp: str, params: SQPParams, callback: Callback | None
               ) -> Runner:
    """Attempts through the SQP (a new SQP per attempt: its view differs); each result's
    timings get its ``collision``, ``qp`` and ``casadi`` seconds."""
    options = problem.spec.raw.solver.qp_options.get(qp, {})

    def run(view: ProblemView, x0: np.ndarray, left: float | None) -> Result:
        timed = _TimedView(view)
        try:
            sqp = SQP(timed, params, qp=qp, qp_options=options)
        except ValueError as err:
            raise SpecError(f"solver.qp_options.{qp}", str(err)) from err
        sqp.backend = backend = _TimedBackend(sqp.backend)
        before = collision_seconds(problem)
        res = sqp.solve(x0, callback=callback, time_limit=left)
        result = build_result(problem, sqp_outcome(res), f"sqp/{qp}")
        collision = collision_seconds(problem) - before
        result.timings.update(collision=collision, qp=backend.seconds,
                              casadi=max(timed.seconds - collision, 0.0))
        return result

    return run


def ipopt_runner(problem: Problem, callback: Callback | None) -> Runner:
    """Attempts through Ipopt (:mod:`casplan.nlp`), options from the spec's solver.ipopt.

    The built solvers (one NLP per set of row weights) are kept in the problem's
    :attr:`~casplan.problem.Problem.solver_cache`, so later solves of the same problem — new
    term parameters, a new start — reuse them instead of building ``nlpsol`` again.
    """
    from casplan.nlp import IpoptSolver

    options = dict(problem.spec.raw.solver.ipopt)
    solvers: dict[bytes, IpoptSolver] = problem.solver_cache.setdefault("ipopt", {})

    def run(view: ProblemView, x0: np.ndarray, left: float | None) -> Result:
        key = view.rows.weights.tobytes()
        solver = solvers.get(key)
        if solver is None:
            solver = solvers[key] = IpoptSolver(problem, options, view.rows)
        outcome = solver.solve(x0, view.options, time_limit=left, callback=callback)
        return build_result(problem, outcome, "ipopt")

    return run


Waypoints = Sequence[Any] | Callable[[], Iterable[Any]]
"""Waypoint postures (n_dof,) — or paths' via postures (k, n_dof), a start through them in
order (:func:`casplan.initial.polyline`) — or a function that finds them (called only when the
first start fails, and read one at a time: a generator finds each only when the start
before it failed)."""


def first_init(problem: Problem, x_init: np.ndarray | None) -> np.ndarray:
    """The first start (n_steps, n_dof): ``x_init``, else the spec's ``init_info``."""
    first = problem.x_init if x_init is None else np.asarray(x_init, float)
    if first.size != problem.n_vars:
        raise SpecError("x_init", f"expected {problem.n_steps} × {problem.n_dof} values, got "
                        f"shape {first.shape}")
    return first.reshape(problem.n_steps, problem.n_dof)


def starts(problem: Problem, x_init: np.ndarray | None, waypoints: Waypoints,
           lead: Sequence[Any] = ()) -> Iterator[tuple[str, np.ndarray]]:
    """(label, initial trajectory) of every attempt, in order: the ``lead`` starts (as
    waypoints), the first init, then the waypoints (a callable is called only then)."""
    first = first_init(problem, x_init)
    for i, wp in enumerate(lead):
        yield _through(problem, first, wp, i)
    yield (problem.spec.raw.init_info.type if x_init is None else "given", first)
    for i, wp in enumerate(waypoints() if callable(waypoints) else waypoints):
        yield _through(problem, first, wp, len(lead) + i)


def _through(problem: Problem, first: np.ndarray, wp: Any, i: int) -> tuple[str, np.ndarray]:
    """(label, start) from the first init's ends through waypoint ``i``: a posture, or a
    path's via postures (k, n_dof)."""
    wp = np.asarray(wp, float)
    if wp.ndim == 2 and wp.shape[1] == problem.n_dof:  # a path's via postures
        return f"path {i}", polyline(np.vstack([first[0], wp, first[-1]]), problem.n_steps)
    if wp.shape != (problem.n_dof,):
        raise SpecError(f"init_info.waypoints[{i}]",
                        f"expected {problem.n_dof} values (one per DOF), got {wp.size}")
    return f"waypoint {i}", waypoint_path(first[0], wp, first[-1], problem.n_steps)


def spec_starts(problem: Problem, x_init: np.ndarray | None, budget: Budget
                ) -> tuple[list[np.ndarray], Waypoints]:
    """(lead, waypoints): the spec's starts besides the first init — ``init_info.waypoints``,
    then, with ``init_info.sampled_paths``, that many sampled paths from the start to the first
    init's last posture (:func:`casplan.sampling.seed.planned_starts`, seeds 0, 1 …), each
    searched only when the start before failed and never into the budget's last second. A
    spec without waypoints whose first init is blocked (:func:`casplan.sampling.seed.blocked`)
    has the first path searched at once, to lead."""
    info = problem.spec.raw.init_info
    if not info.sampled_paths:
        return [], info.waypoints
    from casplan.sampling.seed import planned_starts, sampled_starts

    deadline = None if budget.limit is None else budget.t0 + budget.limit
    first = first_init(problem, x_init)
    if info.waypoints:
        def more() -> Iterator[Any]:
            yield from info.waypoints
            for path, _ in sampled_starts(problem, first[-1], info.sampled_paths,
                                          info.sampled_path_time, deadline=deadline):
                yield path[1:-1]

        return [], more
    planned = planned_starts(problem, first, info.sampled_paths, info.sampled_path_time,
                             deadline=deadline)
    return ([path[1:-1] for path, _ in planned.lead],
            lambda: (path[1:-1] for path, _ in planned.rest))


def collision_deficit(problem: Problem, result: Result) -> float:
    """The clearance a result's collision rows lack [m]: per collision cost term its cost over
    its largest row weight (Σ max(0, margin − d)), per constraint term its largest violation."""
    rows, total = problem.rows, 0.0
    for g, term in enumerate(problem.terms):
        if term.type != "collision":
            continue
        if term.role == "cost":
            weight = float(rows.weights[rows.groups == g].max(initial=0.0))
            total += result.costs.get(term.name, 0.0) / weight if weight > 0 else 0.0
        else:
            total += result.violations.get(term.name, 0.0)
    return total


def check_result(problem: Problem, result: Result, waypoints_first: bool = False) -> Result:
    """Run the dense check on a result and record it (a warning when success does not need it).
    With ``waypoints_first``, a waypoint found penetrating
    (:func:`casplan.check.penetrating_waypoint`) is the report, without the search."""
    from casplan.check import penetrating_waypoint, trajectory_is_safe

    t0 = time.perf_counter()
    report = penetrating_waypoint(result.trajectory, problem) if waypoints_first else None
    if report is None:
        report = trajectory_is_safe(result.trajectory, problem)
    return record_check(result, report, time.perf_counter() - t0)


def record_check(result: Result, report: SafetyReport, seconds: float) -> Result:
    """Record a dense check of ``result.trajectory`` made ``seconds`` long: ``safe``,
    ``safety``, ``timings["check"]`` and the last attempt's summary (a warning when success does
    not need it)."""
    result.safe, result.safety = report.safe, report.to_dict()
    result.timings["check"] = seconds
    if result.attempts:
        result.attempts[-1].update(safe=result.safe, success=result.success)
        result.attempts[-1].setdefault("split", {})["check"] = seconds
    if not report.safe and not result.check_required:
        result.warnings.append(f"the dense check found: {report.describe()} (success does not "
                               "require it: the problem has no scene or collision term)")
    return result


class _Attempts:
    """The attempts of one solve: the runner, the views, the budget and the record."""

    def __init__(self, problem: Problem, run: Runner, parameters: Mapping[str, Any] | None,
                 budget: Budget, escalations: int, check: bool = True) -> None:
        self.problem, self.run, self.budget = problem, run, budget
        self.parameters, self.escalations, self.check = parameters, escalations, check
        self.record: list[dict] = []

    def attempt(self, label: str, start: np.ndarray, reference: np.ndarray, factor: float = 1.0,
                sweep_step: float | None = None) -> Result:
        """One solve from ``start``, swept pieces counted on ``reference``, collision weights
        × ``factor``, then the dense check (unless the caller checks elsewhere)."""
        factors = None if factor == 1.0 else self.problem.group_factors("collision", factor)
        view = self.problem.view(self.parameters, factors, sweep_step, reference)
        result = self.run(view, start.reshape(-1), self.budget.left())
        if self.check:  # a start far in collision is told so at a waypoint (see solve)
            far = collision_deficit(self.problem, result) > ESCALATION_MAX_DEFICIT
            result = check_result(self.problem, result, waypoints_first=far)
        result.init = label
        summary = result.attempt_summary()
        summary["split"] = {k: result.timings.get(k, 0.0)
                            for k in ("collision", "qp", "casadi", "check")}
        summary["costs"] = dict(result.costs)
        self.record.append(summary)
        return result

    def escalate(self, label: str, result: Result, start: np.ndarray) -> Result:
        """Re-solve an unsafe result with heavier collision weights and finer sweeps.

        A trajectory that converged yet fails the dense check usually collides between
        waypoints where the two-pose swept hull misses the arc, or sits where the penalty was
        too cheap: each escalation multiplies the collision weights by 10 and sweeps segments in
        pieces of at most :data:`ESCALATION_SWEEP_STEP`, counted on the attempt's start.
        """
        factor = 1.0
        for _ in range(self.escalations):
            if result.success or result.safe is not False or self.budget.spent():
                break
            if collision_deficit(self.problem, result) > ESCALATION_MAX_DEFICIT:
                break
            factor *= ESCALATION_FACTOR
            result = self.attempt(f"{label} (collision ×{factor:g})", result.trajectory,
                                  result.trajectory, factor, ESCALATION_SWEEP_STEP)
        return result


def solve(problem: Problem, solver: str | None = None, qp: str | None = None,
          params: SQPParams | None = None, x_init: np.ndarray | None = None,
          callback: Callback | None = None, waypoints: Waypoints | None = None,
          time_limit: float | None = None, escalate: int | None = None,
          parameters: Mapping[str, Any] | None = None, check: bool = True,
          lead: Sequence[Any] = ()) -> Result:
    """Solve a built problem (see the module docstring).

    Args:
        problem: From :func:`casplan.compile` or :meth:`casplan.ProblemBuilder.build`.
        solver: ``sqp`` or ``ipopt`` (default: the spec's ``solver.type``); Ipopt options come
            from the spec's ``solver.ipopt`` (:mod:`casplan.nlp`).
        qp: QP backend of the SQP (:data:`casplan.qp.BACKENDS`, or ``auto``: Clarabel when the
            problem has a collision term, else OSQP; default: the spec's ``solver.qp``).
        params: SQP parameters (default: the spec's ``solver.params``).
        x_init: (n_steps, n_dof) initial trajectory (default: the spec's ``init_info``).
        callback: Called after each accepted step with (record, x); returning False stops.
            The viewer's interactive mode is such a callback
            (:func:`casplan.viewer.interactive_callback`).
        waypoints: Postures (n_dof each) for further starts (default: ``init_info.waypoints``
            and ``init_info.sampled_paths``, :func:`spec_starts`), or paths' via postures
            ((k, n_dof) each, e.g. a sampled path's inner nodes,
            :func:`casplan.sampling.sampled_path`), or a function returning them, called only
            if the first start fails.
        lead: Starts as ``waypoints`` tried before the first init (e.g. a sampled path when
            the first init runs through obstacles: :func:`casplan.sampling.seed.blocked`);
            with ``waypoints`` None the spec's (:func:`spec_starts`).
        time_limit: Seconds for all attempts together; each attempt gets what is left, and no
            attempt starts once it is spent.
        escalate: Collision escalations per start (default: ``solver.collision_escalation``).
        parameters: Values of the problem's term parameters (name → values) for this solve.
        check: Run the dense check (:func:`check_result`). False leaves ``safe`` None — so a
            problem that needs the check has ``success`` False until the caller records one
            (:func:`record_check`) — stops at the first feasible start and never escalates:
            for a caller that certifies elsewhere (the walk certifies its phases beside the
            solves, :mod:`casplan.humanoid.certifier`).

    Returns:
        The first successful attempt, or the last one; a failed solve still returns its
        trajectory with a status saying why. ``attempts`` summarizes every attempt.
    """
    solver = solver or problem.spec.raw.solver.type
    if solver not in SOLVERS:
        raise SolverNotFound(f"solver '{solver}' is not available{did_you_mean(solver, SOLVERS)}"
                             f"; available: {', '.join(SOLVERS)}")
    run = _runner(problem, solver, qp, params, callback)
    budget = Budget(time_limit, time.perf_counter())
    escalations = problem.spec.raw.solver.collision_escalation if escalate is None else escalate
    attempts = _Attempts(problem, run, parameters, budget, escalations, check)
    if waypoints is None:
        spec_lead, waypoints = spec_starts(problem, x_init, budget)
        lead = [*lead, *spec_lead]
    result: Result | None = None
    for label, start in starts(problem, x_init, waypoints, lead):
        if result is not None and budget.spent():
            break
        result = attempts.attempt(label, start, start)
        if result.check_required and not result.success and result.safe is False:
            result = attempts.escalate(label, result, start)
        done = result.success if check else result.feasible
        if done or result.status == Status.STOPPED_BY_CALLBACK:
            break
    assert result is not None  # there is always a first start
    result.attempts = attempts.record
    if result.safety is not None and result.safety.get("waypoints_only"):
        result = check_result(problem, result)  # the one returned: its earliest contact
    result.timings["total"] = time.perf_counter() - budget.t0
    return result


def warm_up() -> None:
    """Compile (or load from numba's disk cache) the loops a solve runs — the collision rows'
    (:func:`casplan.collision.swept_bounds.warm_up`) and the certificate's
    (:func:`casplan.certify.motion.warm_up`) — and import the installed QP backends, so that
    no solve's time limit is charged for them (cold, seconds; the imports ~5 ms). The sampled
    starts' loops: :func:`casplan.sampling.checker.warm_up`."""
    from casplan.certify.motion import warm_up as warm_up_certificate
    from casplan.collision.swept_bounds import warm_up as warm_up_collision
    from casplan.qp import available_backends

    warm_up_collision()
    warm_up_certificate()
    available_backends()


def solve_unchecked(problem: Problem, x_init: np.ndarray, qp: str = "osqp") -> Result:
    """One SQP attempt from ``x_init`` with the spec's parameters and no dense check, for a
    problem whose success does not need one (no scene, no collision term: the one-timestep IK
    of an init endpoint). ``result.safe`` stays None (not checked).

    Raises:
        ValueError: A problem that needs the check (:attr:`Problem.needs_check`): its success
            is a promise that only :func:`solve` may make.
    """
    if problem.needs_check:
        raise ValueError("solve_unchecked: the problem has a scene or a collision term; "
                         "use solve(), which certifies the result")
    _, first = next(starts(problem, x_init, ()))  # the size check of every start
    run = sqp_runner(problem, qp, problem.spec.sqp_params, None)
    return run(problem.view(), first.reshape(-1), None)


def validate(problem: Problem) -> None:
    """What a solve would refuse, found without solving (``casplan check``): the waypoint
    starts' lengths, every QP backend's options (``solver.qp_options``) and, when the spec uses
    Ipopt or sets its options, the Ipopt options (the NLP is built to ask Ipopt).

    Raises:
        SpecError: The first problem, with its spec path.
    """
    from casplan.qp import make_backend

    list(starts(problem, None, problem.spec.raw.init_info.waypoints))  # checks each posture
    for name, options in problem.spec.raw.solver.qp_options.items():
        try:
            make_backend(name, **options)
        except (ValueError, TypeError) as err:
            raise SpecError(f"solver.qp_options.{name}", str(err)) from err
    if problem.spec.raw.solver.type == "ipopt" or problem.spec.raw.solver.ipopt:
        from casplan.nlp import IpoptSolver

        IpoptSolver(problem, dict(problem.spec.raw.solver.ipopt))


def _runner(problem: Problem, solver: str, qp: str | None, params: SQPParams | None,
            callback: Callback | None) -> Runner:
    if solver == "ipopt":
        return ipopt_runner(problem, callback)
    qp = qp or problem.spec.raw.solver.qp
    if qp == "auto":
        qp = "clarabel" if problem.has_collision else "osqp"
    return sqp_runner(problem, qp, params or problem.spec.sqp_params, callback)
