"""``casplan.builder`` and ``casplan.compile``: a ProblemBuilder with casplan's IK, and its
problem.

The :class:`~casplan.building.ProblemBuilder` resolves an ``ik`` init through the solver it is
given; these entry points give it casplan's own (:func:`casplan.ik.init_endpoint`), so that the
builder itself never imports the solver.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from casplan.building import ProblemBuilder
from casplan.ik import init_endpoint
from casplan.problem import Problem
from casplan.robot import Robot
from casplan.scene import Scene


def builder(spec: Any, robot: Robot | None = None, scene: Scene | None = None, *,
            x_init: np.ndarray | None = None) -> ProblemBuilder:
    """A :class:`~casplan.building.ProblemBuilder` for ``spec`` (Python terms are added to it,
    then :meth:`~casplan.building.ProblemBuilder.build` gives the frozen problem).

    Args:
        spec: A :class:`~casplan.spec.ProblemSpec`, a path to a JSON/YAML spec, JSON/YAML text
            or a dict.
        robot: The robot (default: from the spec); its current state is the start state.
        scene: Obstacles (default: the spec's ``scene`` section).
        x_init: (n_steps, n_dof) initial trajectory instead of the spec's ``init_info``.
    """
    return ProblemBuilder(spec, robot, scene, ik=init_endpoint, x_init=x_init)


def compile(spec: Any, robot: Robot | None = None, scene: Scene | None = None) -> Problem:
    """Build the frozen problem of a spec (no Python terms); see :func:`builder`.

    Raises:
        SpecError: Anything in the spec that does not fit the robot, with the spec path.
    """
    return builder(spec, robot, scene).build()
