"""Shared fixtures: robots loaded once, the tutorial's request, paths."""

from __future__ import annotations

import copy
from pathlib import Path

import pytest

import casplan

ROOT = Path(__file__).resolve().parent.parent
SPECS = ROOT / "specs"
EXAMPLES = ROOT / "examples"

JOINT_START = [-1.832, -0.332, -1.011, -1.437, -1.1, -2.106, 3.074]
JOINT_TARGET = [0.062, 1.287, 0.1, -1.554, -3.011, -0.268, 2.988]

TUTORIAL_REQUEST = {
    "basic_info": {"n_steps": 10, "manip": "rightarm", "start_fixed": True},
    "costs": [{"type": "joint_vel", "params": {"coeffs": [1]}}],
    "constraints": [{"type": "joint", "params": {"vals": JOINT_TARGET}}],
    "init_info": {"type": "straight_line", "endpoint": JOINT_TARGET},
}
"""The tutorial's arm_to_joint_target request, without the collision cost."""


@pytest.fixture(scope="session", autouse=True)
def compiled_collision_loops() -> None:
    """The collision rows' compiled loops are compiled (or loaded from numba's cache) before
    any test, as ``casplan bench`` does: cold, that takes seconds, which would otherwise fall
    inside the first solve's time limit."""
    from casplan.solving import warm_up

    warm_up()


@pytest.fixture(scope="session")
def pr2_model() -> casplan.Robot:
    robot = casplan.Robot.load("pr2")
    robot.initial_values = robot.joint_values(robot.dof_names)  # type: ignore[attr-defined]
    return robot


@pytest.fixture
def pr2(pr2_model: casplan.Robot) -> casplan.Robot:
    """The PR2 with the tutorial's right-arm start (state reset for each test)."""
    pr2_model.set_joint_values(pr2_model.initial_values, pr2_model.dof_names)
    pr2_model.set_joint_values(JOINT_START, group="rightarm")
    return pr2_model


@pytest.fixture
def request_dict() -> dict:
    """A fresh copy of the tutorial request."""
    return copy.deepcopy(TUTORIAL_REQUEST)


FEET = ("left_sole_link", "right_sole_link")


@pytest.fixture(scope="session")
def talos_model() -> casplan.Robot:
    robot = casplan.Robot.load("talos")
    robot.initial_values = robot.joint_values(robot.dof_names)  # type: ignore[attr-defined]
    return robot


@pytest.fixture
def talos(talos_model: casplan.Robot) -> casplan.Robot:
    """Talos (floating base) at the SRDF's half-sitting posture, both soles on the ground."""
    talos_model.set_joint_values(talos_model.initial_values, talos_model.dof_names)
    talos_model.set_named_state("half_sitting")
    talos_model.place_on_ground(FEET)
    return talos_model


def default_sigint() -> None:
    """``preexec_fn`` of a child the test stops with SIGINT: a shell that starts the suite in
    the background (``cmd &``) makes its children ignore SIGINT, which the child would inherit
    (Python then installs no KeyboardInterrupt handler)."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_DFL)
