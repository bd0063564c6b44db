"""Humanoid walking (casplan.humanoid): a planned Talos walk, checked independently of the planner.

The walk is planned once per back end (two steps: four phases, every phase problem used, the
shift problem twice); the checks recompute the robot's feet and centre of mass by forward
kinematics at every waypoint and on a dense interpolation, with support polygons made from the
soles actually on the ground (scipy's hull), not from the planner's parameters.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import itertools
import json
import warnings

import numpy as np
import pytest
import yaml
from scipy.spatial import ConvexHull
from scipy.spatial.transform import Rotation

import casplan
from casplan import data
from casplan.check import trajectory_is_safe
from casplan.cli import main
from casplan.errors import CasplanError, SpecError
from casplan.humanoid import PhaseSpecs, WalkProblems, com_path, plan_footsteps, plan_walk
from casplan.humanoid.footsteps import support_values
from casplan.terms.balance import TALOS_SOLE, sole_corners

from .conftest import FEET, SPECS

SIDE_LINK = {"left": FEET[0], "right": FEET[1]}
MARGIN = 0.02  # the phase specs' zmp margin
TOL = 1e-4  # the phases' constraint tolerance (cnt_tolerance)
STEPS = 2
needs_viser = pytest.mark.skipif(importlib.util.find_spec("viser") is None,
                                 reason="viser is not installed (casplan[viewer])")


@pytest.fixture(scope="module")
def standing(talos_model: casplan.Robot) -> casplan.Robot:
    talos_model.set_joint_values(talos_model.initial_values, talos_model.dof_names)
    talos_model.set_named_state("half_sitting")
    talos_model.place_on_ground(FEET)
    return talos_model


@pytest.fixture(scope="module")
def problems(standing) -> WalkProblems:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return WalkProblems(standing)


@pytest.fixture(scope="module")
def walks(standing, problems) -> dict:
    """The walk planned by each back end (its results are shared by the tests)."""
    return {solver: plan_walk(standing, steps=STEPS, step_length=0.1, solver=solver,
                              phases=problems) for solver in ("sqp", "ipopt")}


@pytest.fixture(params=["sqp", "ipopt"])
def walk(request, walks):
    return walks[request.param]


def _planted(kind: str) -> list[str]:
    return {"shift": ["left", "right"], "swing_left": ["right"], "swing_right": ["left"]}[kind]


def _sole(problems: WalkProblems, side: str, q: np.ndarray) -> np.ndarray:
    return problems.problems["shift"].kinematics.link_transform_numeric(SIDE_LINK[side], q)


def _margin(problems: WalkProblems, sides: list[str], q: np.ndarray, com_xy) -> float:
    """Distance of com_xy inside the hull of the soles of ``sides`` at q (FK, scipy)."""
    points = [(_sole(problems, s, q) @ sole_corners(np.array(TALOS_SOLE)))[:2].T for s in sides]
    hull = ConvexHull(np.vstack(points))
    return float(-(hull.equations[:, :2] @ com_xy + hull.equations[:, 2]).max())


def _dense(trajectory: np.ndarray, per_segment: int = 10) -> np.ndarray:
    f = np.linspace(0, 1, per_segment + 1)[:-1, None]
    parts = [(1 - f) * a + f * b for a, b in itertools.pairwise(trajectory)]
    return np.vstack([*parts, trajectory[-1:]])


def _phase_trajectory(walk, phase) -> np.ndarray:
    return walk.trajectory[phase.first : phase.last + 1]


# ---------------------------------------------------------------- the walk


def test_every_phase_converged_and_the_walk_goes_forward(walk, problems):
    assert walk.success, walk.summary()
    assert [p.kind for p in walk.phases] == ["shift", "swing_left", "shift", "swing_right"]
    assert all(p.status == "converged" and p.max_violation <= TOL for p in walk.phases)
    last = walk.trajectory[-1]
    x = {s: _sole(problems, s, last)[0, 3] - _sole(problems, s, walk.trajectory[0])[0, 3]
         for s in SIDE_LINK}
    np.testing.assert_allclose([x["left"], x["right"]], [0.1, 0.2], atol=1e-3)
    assert walk.phase_of[0] == 0 and walk.phase_of[-1] == len(walk.phases) - 1


def test_phases_reuse_the_three_problems(standing, problems, walk):
    for phase in walk.phases:
        assert phase.problem is problems.problems[phase.kind]
    again = plan_walk(standing, steps=1, solver="sqp", phases=problems)
    assert again.phases[0].problem is walk.phases[0].problem is walk.phases[2].problem
    if walk.solver == "ipopt":  # one nlpsol per problem, built by its first solve, kept
        assert all(len(p.solver_cache["ipopt"]) == 1 for p in problems.problems.values())


def test_com_is_over_the_support_polygon_with_the_margin(walk, problems):
    for phase in walk.phases:
        traj = _phase_trajectory(walk, phase)
        com = com_path(phase.problem, traj)
        for t in range(1, len(traj)):  # waypoint 0 is the phase before's
            final_shift = phase.kind == "shift" and t == len(traj) - 1
            sides = [phase.name.split()[-2]] if final_shift else _planted(phase.kind)
            assert _margin(problems, sides, traj[t], com[t, :2]) >= MARGIN - TOL, (phase.name, t)
        assert phase.min_support_margin_m >= MARGIN - TOL


def test_com_stays_over_the_feet_between_waypoints(walk, problems):
    for phase in walk.phases:
        dense = _dense(_phase_trajectory(walk, phase))
        com = com_path(phase.problem, dense)
        margins = [_margin(problems, _planted(phase.kind), q, c[:2]) for q, c in zip(dense, com,
                                                                                     strict=True)]
        assert min(margins) >= MARGIN - 1e-3, phase.name


def test_planted_feet_do_not_move(walk, problems):
    for phase in walk.phases:
        dense = _dense(_phase_trajectory(walk, phase))
        for side in _planted(phase.kind):
            start = _sole(problems, side, dense[0])
            for q in dense[1:]:
                T = _sole(problems, side, q)
                assert np.linalg.norm(T[:3, 3] - start[:3, 3]) <= 1e-3, (phase.name, side)
                turn = Rotation.from_matrix(start[:3, :3].T @ T[:3, :3]).magnitude()
                assert turn <= 0.01, (phase.name, side)


def test_the_swing_foot_lands_on_its_target_and_clears_the_ground(walk, problems):
    plan = plan_footsteps({s: walk.phases[0].parameters[f"{s}_sole"] for s in SIDE_LINK}, STEPS,
                          0.1)
    for phase in (p for p in walk.phases if p.kind != "shift"):
        side = phase.kind.split("_")[1]
        traj = _phase_trajectory(walk, phase)
        T = _sole(problems, side, traj[-1])
        target = plan[phase.step - 1].target
        np.testing.assert_allclose([T[0, 3], T[1, 3], T[2, 3]], [*target[:2], 0.0], atol=1e-3)
        assert Rotation.from_matrix(T[:3, :3]).magnitude() <= 0.01
        corners = [(_sole(problems, side, q) @ sole_corners(np.array(TALOS_SOLE)))[2]
                   for q in traj]
        assert min(c.min() for c in corners[1:]) >= -1e-6
        assert min(c.min() for c in corners[2:5]) >= 0.03 - 1e-6  # mid-swing clearance


def test_joint_limits_hold_and_no_self_collision(walk, problems):
    kin = problems.problems["shift"].kinematics
    assert np.all(walk.trajectory >= kin.lower - 1e-6)
    assert np.all(walk.trajectory <= kin.upper + 1e-6)
    for phase in walk.phases:
        report = trajectory_is_safe(_phase_trajectory(walk, phase), phase.problem)
        assert report.safe and report.min_clearance > 0.005 - TOL, (phase.name, report)


def test_footsteps_alternate_along_the_heading():
    yaw = 0.3
    feet = {"left": np.array([0.0, 0.1, yaw]), "right": np.array([0.0, -0.1, yaw])}
    feet = {s: np.r_[Rotation.from_euler("z", yaw).apply([*p[:2], 0])[:2], yaw]
            for s, p in feet.items()}
    steps = plan_footsteps(feet, 3, 0.2, first="right")
    assert [s.swing for s in steps] == ["right", "left", "right"]
    d = np.array([np.cos(yaw), np.sin(yaw)])
    assert [round(float(d @ s.target[:2]), 9) for s in steps] == [0.2, 0.4, 0.6]
    assert all(s.target[2] == pytest.approx(yaw) for s in steps)


# ---------------------------------------------------------------- bad input


def test_a_robot_without_sole_frames_or_floating_base(standing, pr2):
    with pytest.raises(CasplanError, match="has no sole frame 'l_sole', 'r_sole'"):
        plan_walk(standing, feet=("l_sole", "r_sole"))
    with pytest.raises(CasplanError, match="pr2 has a planar base; walking needs a floating"):
        plan_walk(pr2)


def test_a_step_that_cannot_be_reached(standing, problems):
    with pytest.raises(CasplanError, match=r"step 1 cannot be reached: the left sole would land "
                                           r"3\.00 m from the right sole, beyond the legs' reach"):
        plan_walk(standing, steps=2, step_length=3.0, phases=problems)


def test_soles_off_the_ground(standing, problems):
    z = standing.joint_values(["base_z"])
    try:
        standing.set_joint_values(z + 0.05, ["base_z"])
        with pytest.raises(CasplanError, match=r"left_sole_link is at z = 50\.0 mm"):
            plan_walk(standing, phases=problems)
    finally:
        standing.set_joint_values(z, ["base_z"])


def test_a_support_polygon_of_one_point():
    corners = np.zeros((8, 2))  # two soles of zero size at one point
    with pytest.raises(SpecError, match=r"step 1 \(shift\)\.support: support polygon has 1 "
                                        r"distinct point; needs at least 3"):
        support_values(corners, 8, "step 1 (shift).support")


def _spec(name: str) -> dict:
    return yaml.safe_load((data.data_path("humanoid") / name).read_text())


def test_an_infeasible_phase_is_named_with_its_violation(standing):
    swing = _spec("talos_swing_left.yaml")
    swing["constraints"][3]["params"]["margin"] = 0.07  # wider than half the sole (6.2 cm)
    problems = WalkProblems(standing, PhaseSpecs(swing_left=swing))
    walk = plan_walk(standing, steps=2, solver="sqp", phases=problems)
    assert not walk.success and len(walk.phases) == 2
    assert walk.message.startswith("step 1: swing the left foot (swing_left phase) failed: ")
    assert f"max violation {walk.phases[1].max_violation:.3g} in 'support'" in walk.message
    assert walk.phases[1].max_violation > 0.005


def test_a_phase_spec_without_its_parameters(standing):
    shift = _spec("talos_shift_weight.yaml")
    shift["constraints"][4]["params"].pop("parameter")
    with pytest.raises(CasplanError, match=r"the shift phase needs the term parameters .* "
                                           r"missing: next_support"):
        WalkProblems(standing, PhaseSpecs(shift=shift))


# ---------------------------------------------------------------- command line, viewer, bench


def test_casplan_walk_writes_the_walk(tmp_path, capsys):
    out = tmp_path / "walk.json"
    code = main(["walk", str(SPECS / "walks" / "talos_four_steps.yaml"), "--steps", "1",
                 "--solver", "sqp", "--out", str(out)])
    text = capsys.readouterr().out
    assert code == 0 and "planned 1 step in 2 phases" in text and "step 1: swing the left" in text
    data = json.loads(out.read_text())
    assert data["format"] == "casplan-walk-v1" and data["success"] and len(data["phases"]) == 2
    assert len(data["trajectory"]) == data["phases"][-1]["last"] + 1


def test_casplan_walk_refuses_a_problem_spec(capsys):
    assert main(["walk", str(data.data_path("humanoid") / "talos_shift_weight.yaml")]) == 1
    assert "not a walk file (format None, expected casplan-walk-v1)" in capsys.readouterr().err


@needs_viser
def test_the_walk_viewer_draws_polygons_com_and_phases(walks):
    from casplan.viewer.walk import WalkViewer

    walk = walks["sqp"]
    viewer = WalkViewer(walk, port=0, out=None)
    try:
        names = set(viewer.node_names())
        assert {f"/walk/support/{i}" for i in range(len(walk.phases))} <= names
        assert {"/walk/com", "/walk/com_path", "/walk/support/current"} <= names
        assert viewer.slider.max == len(walk.trajectory) - 1
        marks = viewer.slider._marks  # viser keeps the slider's marks in a private field
        assert [(m.value, m.label) for m in marks] == [(p.first, str(i + 1))
                                                       for i, p in enumerate(walk.phases)]
        swing = walk.phases[1]
        viewer.set_step(swing.first + 2)
        assert viewer.phase_text.content.startswith(f"**{swing.name}**")
        np.testing.assert_allclose(viewer.com_point.points[0, :2],  # viser keeps float16
                                   viewer.com[swing.first + 2, :2], atol=1e-4)
    finally:
        viewer.close()


def test_bench_humanoid_writes_its_json(tmp_path, capsys):
    from casplan.bench import run_benchmark

    path = tmp_path / "h.json"
    code = run_benchmark("humanoid", ["--runs", "1", "--steps", "1", "--json", str(path)])
    data = json.loads(path.read_text())
    assert code == 0 and set(data["backends"]) == {"ipopt", "sqp"}
    for backend in data["backends"].values():
        assert backend["success"] and backend["same_problems"] and backend["total_s"] > 0
        assert [p["name"] for p in backend["phases"]] == ["step 1: shift onto the right foot",
                                                         "step 1: swing the left foot"]
        assert all(p["min_support_margin_m"] >= MARGIN - TOL for p in backend["phases"])
    assert "all phases converged" in capsys.readouterr().out


def test_background_certificates_are_the_ones_computed_here(standing, problems, walks):
    """Certifying in the worker while the next phase is solved changes nothing: the same
    trajectory and, per phase, the same certificate as certifying each phase before the next."""
    inline = plan_walk(standing, steps=STEPS, step_length=0.1, solver="ipopt", phases=problems,
                       background_checks=False)
    background = walks["ipopt"]
    assert background.success and inline.success
    np.testing.assert_array_equal(background.trajectory, inline.trajectory)
    for ours, theirs in zip(background.phases, inline.phases, strict=True):
        assert ours.result.safety == theirs.result.safety
        assert ours.result.safe is True and ours.result.attempts[-1]["success"] is True
        assert ours.result.timings["check"] > 0.0


class _FailingOnce:
    """A certifier that certifies here, but calls the ``bad``-th submission unsafe."""

    def __init__(self, problems: WalkProblems, bad: int) -> None:
        from casplan.humanoid.certifier import certify

        self.certify, self.problems, self.bad = certify, problems.problems, bad
        self.done: list = []
        self.submitted = 0

    def submit(self, kind, trajectory) -> None:
        found = self.certify(self.problems[kind], trajectory)
        self.submitted += 1
        if self.submitted == self.bad + 1:
            unsafe = dataclasses.replace(found.report, safe=False, certified_clearance=None,
                                         first_collision={"segment": 0, "fraction": 0.5,
                                                          "link": "a", "other": "b",
                                                          "depth": 1e-3})
            found = dataclasses.replace(found, report=unsafe)
        self.done.append(found)

    def ready(self) -> bool:
        return bool(self.done)

    def take(self):
        return self.done.pop(0)


def test_a_failed_background_certificate_is_solved_again_here(standing, problems, monkeypatch):
    """A phase whose background certificate fails is solved again with the check here, and the
    phases after it are planned again from its end; the observer hears every report."""
    fake = _FailingOnce(problems, bad=2)
    monkeypatch.setattr(problems, "certifier", lambda: fake)
    heard: list = []
    walk = plan_walk(standing, steps=STEPS, step_length=0.1, solver="ipopt", phases=problems,
                     observer=lambda report: heard.append((report.name, report.success)))
    inline = plan_walk(standing, steps=STEPS, step_length=0.1, solver="ipopt", phases=problems,
                       background_checks=False)
    assert walk.success and len(walk.phases) == 2 * STEPS
    np.testing.assert_array_equal(walk.trajectory, inline.trajectory)
    names = [p.name for p in inline.phases]
    assert heard == [(n, i != 2) for i, n in enumerate(names)] + [(n, True) for n in names[2:]]
    assert walk.phases[2].result.safety == inline.phases[2].result.safety
    assert fake.submitted == 2 * STEPS and walk.phases[2].result.safe is True
