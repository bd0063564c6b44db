"""The phase problems of a walk: three specs, each compiled once and re-solved per step.

A phase spec is an ordinary casplan spec whose per-step quantities are term parameters (see
casplan's Talos phases, ``casplan/data/humanoid/talos_*.yaml``); :class:`WalkProblems`
compiles the three of them with the walking robot and says which parameters a phase sets:

- ``shift`` (both feet planted, the weight moves onto the next stance foot): ``start``,
  ``left_sole``, ``right_sole`` (x, y, yaw), ``support`` (both feet's polygon),
  ``next_support`` (the stance foot's polygon, at the last waypoint);
- ``swing_left`` / ``swing_right`` (standing on the other foot): ``start``, ``stance_sole``,
  ``swing_target`` (x, y, yaw) and ``support`` (the stance foot's polygon).

A phase spec's ``robot`` section may set a posture (so that it solves alone, with
``casplan solve``); the walk drops those fields and starts from the walking robot's own state.
"""

from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass

import numpy as np

from casplan.compiler import compile as compile_problem
from casplan.errors import CasplanError
from casplan.humanoid.certifier import BackgroundCertifier, PhaseCertifier, background_available
from casplan.problem import Problem
from casplan.robot import Robot
from casplan.spec import ProblemSpec, load_spec
from casplan.spec.terms import ZmpParams
from casplan.terms.balance import sole_rectangle

KINDS = ("shift", "swing_left", "swing_right")
PARAMETERS = {
    "shift": ("start", "left_sole", "right_sole", "support", "next_support"),
    "swing_left": ("start", "stance_sole", "swing_target", "support"),
    "swing_right": ("start", "stance_sole", "swing_target", "support"),
}
"""The term parameters each phase kind must have (the walk sets them for every step)."""
STATE_FIELDS = ("named_state", "joint_values", "start", "base_pose", "place_on_ground")
"""Fields of a spec's ``robot`` section that set the robot's state (dropped for a walk)."""


@dataclass(frozen=True)
class PhaseSpecs:
    """The spec of each phase kind: a path, a dict or a loaded spec."""

    shift: object = None
    swing_left: object = None
    swing_right: object = None

    @classmethod
    def talos(cls) -> PhaseSpecs:
        """casplan's Talos phases (``casplan/data/humanoid/talos_*.yaml``, package data)."""
        from casplan import data

        d = data.data_path("humanoid")
        return cls(d / "talos_shift_weight.yaml", d / "talos_swing_left.yaml",
                   d / "talos_swing_right.yaml")


@dataclass(frozen=True)
class SupportTerm:
    """A ``zmp`` term of a phase whose polygon is a parameter."""

    parameter: str
    timesteps: tuple[int, ...]
    margin: float
    max_edges: int
    sole: tuple[float, float, float, float] | None


def stateless(spec: ProblemSpec) -> ProblemSpec:
    """The spec without the robot-state fields of its ``robot`` section (:data:`STATE_FIELDS`)."""
    section = spec.raw.robot
    if section is None:
        return spec
    cleared = section.model_copy(update={k: type(section).model_fields[k].get_default(
        call_default_factory=True) for k in STATE_FIELDS})
    return dataclasses.replace(spec, raw=spec.raw.model_copy(update={"robot": cleared}))


def support_terms(problem: Problem) -> dict[str, SupportTerm]:
    """The phase's ``zmp`` terms with a polygon parameter, by parameter name."""
    out = {}
    for term in problem.spec.terms:
        p = term.params
        if not isinstance(p, ZmpParams) or p.parameter is None:
            continue
        steps = range(problem.n_steps) if p.timestep is None else (
            [p.timestep] if isinstance(p.timestep, int) else p.timestep)
        sole = None if p.sole is None else (p.sole[0], p.sole[1], p.sole[2], p.sole[3])
        out[p.parameter] = SupportTerm(p.parameter, tuple(steps), p.margin, p.max_edges, sole)
    return out


class WalkProblems:
    """The compiled phase problems of a walk (one per kind, built once).

    Args:
        robot: The walking robot, in its start state (the phases' fixed joints come from it).
        specs: The phase specs (default: :meth:`PhaseSpecs.talos`).
        feet: The left and right sole links.

    Raises:
        CasplanError: A phase spec without one of its parameters (:data:`PARAMETERS`), or with
            different DOFs than another phase; SpecError: a spec that does not fit the robot.
    """

    def __init__(self, robot: Robot, specs: PhaseSpecs | None = None,
                 feet: tuple[str, str] = ("left_sole_link", "right_sole_link")) -> None:
        specs = specs or PhaseSpecs.talos()
        self.robot, self.feet = robot, {"left": feet[0], "right": feet[1]}
        self.problems: dict[str, Problem] = {}
        for kind in KINDS:
            given = getattr(specs, kind)
            if given is None:
                given = getattr(PhaseSpecs.talos(), kind)
            spec = stateless(given if isinstance(given, ProblemSpec) else load_spec(given))
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # the start's own warnings: said by plan_walk
                self.problems[kind] = compile_problem(spec, robot)
            self._check(kind, self.problems[kind])
        self.supports = {k: support_terms(p) for k, p in self.problems.items()}
        self._certifier: BackgroundCertifier | None = None

    def certifier(self) -> PhaseCertifier | None:
        """The worker that certifies these problems' phases beside the solves (forked on first
        use and kept, so its caches stay warm across walks), or None where it cannot run
        (:func:`casplan.humanoid.certifier.background_available`)."""
        if self._certifier is None and background_available():
            self._certifier = BackgroundCertifier(self.problems)
        return self._certifier

    def close(self) -> None:
        """Stop the certifying worker, if one runs (it also stops with the problems)."""
        if self._certifier is not None:
            self._certifier.close()
            self._certifier = None

    def _check(self, kind: str, problem: Problem) -> None:
        missing = [n for n in PARAMETERS[kind] if n not in problem.parameters.by_name]
        if missing:
            raise CasplanError(
                f"{problem.spec.source}: the {kind} phase needs the term parameters "
                f"{', '.join(PARAMETERS[kind])}; missing: {', '.join(missing)} (has: "
                f"{', '.join(problem.parameters.names) or 'none'})")
        first = next(iter(self.problems.values()))
        if problem.dofs != first.dofs:
            raise CasplanError(f"{problem.spec.source}: the {kind} phase optimizes "
                               f"{list(problem.dofs)}, the shift phase {list(first.dofs)}; every "
                               "phase of a walk must have the same DOFs")
        for name in ("support", "next_support"):
            if name in PARAMETERS[kind] and name not in support_terms(problem):
                raise CasplanError(f"{problem.spec.source}: parameter '{name}' of the {kind} "
                                   "phase must be the polygon parameter of a zmp term")

    @property
    def dofs(self) -> tuple[str, ...]:
        return self.problems["shift"].dofs

    def sole_rects(self) -> dict[str, np.ndarray]:
        """Sole rectangle (x_min, x_max, y_min, y_max) [m] of each foot (the shift phase's
        ``support`` term's ``sole``, else the robot's table)."""
        given = self.supports["shift"]["support"].sole
        return {side: sole_rectangle(self.robot.name, link, given, f"feet.{side}")
                for side, link in self.feet.items()}
