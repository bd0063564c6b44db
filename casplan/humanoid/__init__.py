"""Humanoid walking: static footstep phases with the centre of mass over the support polygon.

:func:`plan_walk` chains the phases of a walk — per step, shift the weight onto the stance
foot, then swing the other foot — each phase one of three casplan problems written as specs
(casplan's Talos phases: ``talos_shift_weight.yaml``, ``talos_swing_left.yaml`` and
``talos_swing_right.yaml`` in ``casplan/data/humanoid/``), compiled once and re-solved with new
term parameters for every step. ``casplan walk SPEC`` runs it from a walk file, ``casplan bench
humanoid`` times it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from casplan.lazy import LazyNames

_EXPORTS = {
    "Step": "casplan.humanoid.footsteps",
    "plan_footsteps": "casplan.humanoid.footsteps",
    "PhaseSpecs": "casplan.humanoid.phases",
    "WalkProblems": "casplan.humanoid.phases",
    "PhaseReport": "casplan.humanoid.result",
    "WalkResult": "casplan.humanoid.result",
    "com_path": "casplan.humanoid.walk",
    "plan_walk": "casplan.humanoid.walk",
}
"""Names resolved on first use: ``casplan walk --help`` and the CLI's parser load none of the
planning modules (they import the term registry, CasADi and scipy)."""

if TYPE_CHECKING:
    from casplan.humanoid.footsteps import Step, plan_footsteps
    from casplan.humanoid.phases import PhaseSpecs, WalkProblems
    from casplan.humanoid.result import PhaseReport, WalkResult
    from casplan.humanoid.walk import com_path, plan_walk


_LAZY = LazyNames("casplan.humanoid", globals(), _EXPORTS)


def __getattr__(name: str) -> Any:
    return _LAZY.resolve(name)


def __dir__() -> list[str]:
    return _LAZY.names()


__all__ = [
    "PhaseReport",
    "PhaseSpecs",
    "Step",
    "WalkProblems",
    "WalkResult",
    "com_path",
    "plan_footsteps",
    "plan_walk",
]
