"""The safety certificate: proven clearance between samples, contacts, caps, bad trajectories.

A two-joint planar arm whose shapes are spheres (and one thin box) keeps every distance in
closed form: a link sphere of radius 1 cm at 0.8 m from the shoulder axis sweeps a circle, and a
5 mm pin is placed so that the circle cuts into it 0.2 mm deep *midway between two of the old
check's samples* (every 0.01 rad), where every sample itself is clear.
"""

from __future__ import annotations

import itertools
import json
import math
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import casplan
from casplan.check import TrajectoryError, trajectory_is_safe
from casplan.cli import main

SPEC = Path(__file__).resolve().parent.parent / "specs" / "pr2_arm_to_joint_target_table.yaml"
ROW = [0.0] * 7
R_LINK, R_PIN, REACH, R_TIP = 0.01, 0.005, 0.8, 0.005
"""Radii of the arm's l2 sphere and of the pin [m]; the l2 sphere's distance from j1 [m]; the
radius of the tip sphere on l3, 0.1 m further out [m]."""

ARM = """<robot name="arm2">
<link name="base">{post}</link>
<joint name="j1" type="continuous"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>
</joint>
<link name="l1"><collision><origin xyz="0.25 0 0"/><geometry><box size="0.5 0.02 0.02"/>
</geometry></collision></link>
<joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0.5 0 0.03"/>
<axis xyz="0 0 1"/><limit lower="-3.1" upper="3.1" effort="1" velocity="1"/></joint>
<link name="l2"><collision><origin xyz="0.3 0 0"/><geometry><sphere radius="{r}"/></geometry>
</collision></link>
<joint name="j3" type="revolute"><parent link="l2"/><child link="l3"/><origin xyz="0.3 0 0"/>
<axis xyz="0 0 1"/><limit lower="-3.1" upper="3.1" effort="1" velocity="1"/></joint>
<link name="l3"><collision><origin xyz="0.1 0 0"/><geometry><sphere radius="{r3}"/></geometry>
</collision></link>
</robot>"""


def _arm(tmp_path: Path, post: tuple[float, float, float] | None = None) -> Path:
    """The arm's URDF; ``post``: a pin sphere on the (static) base link at that point."""
    xml = "" if post is None else (
        f'<collision><origin xyz="{post[0]} {post[1]} {post[2]}"/><geometry>'
        f'<sphere radius="{R_PIN}"/></geometry></collision>')
    path = tmp_path / ("arm_post.urdf" if post else "arm.urdf")
    path.write_text(ARM.format(post=xml, r=R_LINK, r3=R_TIP))
    return path


def _problem(urdf: Path, pin: tuple[float, float, float] | None) -> casplan.Problem:
    obstacles = [] if pin is None else [
        {"name": "pin", "type": "sphere", "radius": R_PIN, "pose": {"xyz": list(pin)}}]
    spec = {"robot": {"urdf": str(urdf), "start": [0.0, 0.0, 0.0]},
            "basic_info": {"n_steps": 2, "manip": "j1+j2+j3", "start_fixed": False},
            "scene": {"obstacles": obstacles}, "costs": [], "init_info": {"type": "stationary"}}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return casplan.compile(spec)


def _end(theta: float) -> np.ndarray:
    """World centre of the end sphere with j1 = theta, j2 = j3 = 0."""
    return np.array([REACH * math.cos(theta), REACH * math.sin(theta), 0.03])


def _pin_at(theta: float, depth: float) -> tuple[float, float, float]:
    """A pin the end sphere's circle enters ``depth`` deep at angle theta (radially outside)."""
    rho = REACH + R_LINK + R_PIN - depth
    return (rho * math.cos(theta), rho * math.sin(theta), 0.03)


def _old_samples(q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """The configurations the old dense check sampled: no joint moves more than 0.01 rad (and
    here no point more than 1 cm: the farthest point is 0.905 m from the only moving axis)."""
    n = max(1, math.ceil(float(np.abs(q1 - q0).max()) / 0.01))
    assert REACH + 0.1 + R_TIP < 1.0  # 0.01 rad moves no point more than 1 cm
    f = np.linspace(0.0, 1.0, n + 1)
    return q0 + f[:, None] * (q1 - q0)


def _sweep(theta_mid: float) -> np.ndarray:
    """j1 through 0.2 rad (j2 = j3 = 0): 20 old samples, theta_mid midway between the 10th and
    the 11th (at fraction 0.525)."""
    return np.array([[theta_mid - 0.105, 0, 0], [theta_mid + 0.095, 0, 0]])


@pytest.mark.parametrize("kind", ["obstacle", "self"])
def test_a_graze_between_samples_is_found(tmp_path: Path, kind: str) -> None:
    theta = 0.3
    pin = _pin_at(theta, 2e-4)
    if kind == "obstacle":
        problem, other = _problem(_arm(tmp_path), pin), "pin"
    else:
        problem, other = _problem(_arm(tmp_path, post=pin), None), "base"
    traj = _sweep(theta)
    # every sample of the old check is clear (0.3 mm), so it called this path safe ...
    samples = _old_samples(traj[0], traj[1])
    assert len(samples) in (21, 22) and np.abs(samples[:, 0] - theta).min() > 0.004
    clear = [problem.collision.contacts_at(q, 1.0) for q in samples]
    assert min(c.distance for found in clear for c in found) > 2e-4
    # ... while the motion between them enters the pin 0.2 mm deep
    mid = problem.collision.first_collision(np.array([theta, 0, 0]))
    assert mid is not None and mid.distance == pytest.approx(-2e-4, abs=1e-9)
    report = trajectory_is_safe(traj, problem)
    assert not report.safe and report.unproven is None
    hit = report.first_collision
    assert (hit["link"], hit["other"], hit["segment"]) == ("l2", other, 0)
    assert 0.0 < hit["depth"] <= 2e-4 + 1e-9
    assert abs(hit["fraction"] - 0.525) < 0.025  # within the 0.005 rad around the pin's angle


def test_a_clear_path_is_certified_with_its_clearance(tmp_path: Path) -> None:
    gap = 0.02
    problem = _problem(_arm(tmp_path), _pin_at(0.3, -gap))
    traj = np.array([[0.0, 0.0, 0.0], [0.3, 0.0, 0.0], [0.6, 0.0, 0.0]])
    report = trajectory_is_safe(traj, problem)
    assert report.safe and report.first_collision is None and report.unproven is None
    # a lower bound of the true closest approach (2 cm, at the middle waypoint) ...
    assert report.certified_clearance <= gap + 1e-9
    # ... and not a trivial one: at least the target min(half the clearance, 5 mm)
    assert report.certified_clearance >= 0.005 - 1e-6
    assert report.samples < 60
    assert "proven safe" in report.describe()


def test_common_motion_of_a_self_pair_costs_nothing(tmp_path: Path) -> None:
    """Folded back (j2 = 3 rad), the tip sphere on l3 hovers about 4.6 cm off l1's box: a self
    pair of two moving links. Swinging j1 through 3 rad moves both together, so the pair's
    relative motion is 0 and the waypoints alone prove it (a bound on each link's own motion
    would need about 100 samples: the tip travels 0.3 m)."""
    problem = _problem(_arm(tmp_path), None)
    traj = np.array([[0.0, 3.0, 0.0], [3.0, 3.0, 0.0]])
    (pair,) = [c for c in problem.collision.contacts_at(traj[0], 1.0)
               if {c.link_a, c.name_b} == {"l1", "l3"}]
    report = trajectory_is_safe(traj, problem)
    assert report.safe and report.samples == 2
    assert 0.005 <= report.certified_clearance <= pair.distance + 1e-9
    moved = trajectory_is_safe(traj + np.array([[0, 0, 0], [0, 0, 1.0]]), problem)  # j3 turns
    assert moved.safe and moved.samples > 2
    assert 0.005 - 1e-6 <= moved.certified_clearance <= pair.distance


def test_a_ten_thousand_radian_jump_is_capped_fast(tmp_path: Path) -> None:
    problem = _problem(_arm(tmp_path), _pin_at(0.0, -0.05))
    t0 = time.perf_counter()
    report = trajectory_is_safe(np.array([[0.0, 0, 0], [1e4, 0, 0]]), problem)
    assert time.perf_counter() - t0 < 2.0
    assert not report.safe and report.first_collision is None
    assert report.samples <= 5_000
    assert "over the cap of 5000" in report.unproven["reason"]
    assert report.describe().startswith("not proven safe")


def test_touching_is_not_proven(tmp_path: Path) -> None:
    """A clearance that tends to 0 between samples (1e-8 m at the closest approach)."""
    theta = 0.105
    problem = _problem(_arm(tmp_path), _pin_at(theta, -1e-8))
    report = trajectory_is_safe(_sweep(theta), problem, max_samples=2000)
    assert not report.safe and report.first_collision is None
    assert report.unproven is not None and report.unproven["other"] == "pin"
    assert report.samples <= 2000


def test_exact_touching_is_no_contact(tmp_path: Path) -> None:
    """The end sphere resting on the pin (a distance of ~1e-17 m in floating point): the
    cores' lower bound is 1e-9 m below 0 (GJK's tolerance), which proves no contact — FCL's
    distance decides, and the report is no contact (found by hypothesis below)."""
    pin = (REACH - R_LINK - R_PIN, 0.0, 0.03)  # the end sphere's centre is at x = REACH
    report = trajectory_is_safe(np.zeros((2, 3)), _problem(_arm(tmp_path), pin))
    assert report.first_collision is None or report.first_collision["depth"] <= 1e-12


def test_certificate_parameters_are_respected(tmp_path: Path) -> None:
    problem = _problem(_arm(tmp_path), _pin_at(0.3, -0.02))
    traj = np.array([[0.0, 0.0, 0.0], [0.6, 0.0, 0.0]])
    loose = trajectory_is_safe(traj, problem, proven_fraction=0.0, proven_cap=0.0)
    tight = trajectory_is_safe(traj, problem)
    assert loose.safe and tight.safe
    assert 0.0 <= loose.certified_clearance <= tight.certified_clearance <= 0.02 + 1e-9
    assert loose.samples <= tight.samples


@settings(max_examples=25, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(q0=st.lists(st.floats(-1.5, 1.5), min_size=3, max_size=3),
       q1=st.lists(st.floats(-1.5, 1.5), min_size=3, max_size=3),
       pin_angle=st.floats(-2.0, 2.0), pin_radius=st.floats(0.62, 1.0))
def test_the_certificate_agrees_with_the_closed_form(tmp_path: Path, q0, q1, pin_angle,
                                                      pin_radius) -> None:
    """Random three-joint motions against a pin beyond l1's reach: the l2 and tip spheres'
    distances to it in closed form at 20 001 points. Proven safe ⇒ the dense minimum is ≥ the
    certified clearance; a contact with the pin ⇒ the dense minimum is < 0 and no shallower
    than the depth reported (l1–l3 self contacts are possible too, not in closed form)."""
    pin = (pin_radius * math.cos(pin_angle), pin_radius * math.sin(pin_angle), 0.03)
    problem = _problem(_arm(tmp_path), pin)
    traj = np.array([q0, q1], dtype=float)
    report = trajectory_is_safe(traj, problem)
    f = np.linspace(0.0, 1.0, 20_001)[:, None]
    q = traj[0] + f * (traj[1] - traj[0])
    def ray(angle: np.ndarray) -> np.ndarray:
        return np.stack([np.cos(angle), np.sin(angle)], axis=1)

    end = 0.5 * ray(q[:, 0]) + 0.3 * ray(q[:, 0] + q[:, 1])
    tip = end + 0.1 * ray(q[:, 0] + q[:, 1] + q[:, 2])
    centre = np.array(pin[:2])
    dense = np.minimum(np.linalg.norm(end - centre, axis=1) - R_LINK - R_PIN,
                       np.linalg.norm(tip - centre, axis=1) - R_TIP - R_PIN)
    if report.safe:
        assert dense.min() >= report.certified_clearance - 1e-9
    elif report.first_collision is not None and report.first_collision["other"] == "pin":
        assert dense.min() < 0.0
        assert report.first_collision["depth"] <= -dense.min() + 1e-6
    elif report.first_collision is None:
        assert dense.min() < 1e-3  # only a near graze may be left unproven


@settings(max_examples=25, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(waypoints=st.lists(st.lists(st.floats(-1.5, 1.5), min_size=3, max_size=3), min_size=2,
                          max_size=6),
       pin_angle=st.floats(-2.0, 2.0), pin_radius=st.floats(0.62, 1.0))
def test_settled_pairs_change_no_verdict(tmp_path: Path, monkeypatch, waypoints, pin_angle,
                                         pin_radius) -> None:
    """Motions of a few waypoints against a pin (the same 25 each run): leaving out of the
    later rounds the pairs proven on every segment (the l1 and self pairs far from everything,
    the pin's where it is far) gives the verdict, the contact and — below the settling floor —
    the certified clearance of the search that keeps every pair. (Not a theorem: the rounds
    split by the worst pair left, so a contact could be met at another sample; 300 random
    motions of this arm showed no difference.)"""
    import casplan.certify.search as search

    pin = (pin_radius * math.cos(pin_angle), pin_radius * math.sin(pin_angle), 0.03)
    problem = _problem(_arm(tmp_path), pin)
    traj = np.array(waypoints, dtype=float)
    settled = trajectory_is_safe(traj, problem)
    with monkeypatch.context() as patch:
        patch.setattr(search, "SETTLED_FLOOR", math.inf)
        every = trajectory_is_safe(traj, problem)
    assert (settled.safe, settled.first_collision) == (every.safe, every.first_collision)
    if every.safe and every.certified_clearance < search.SETTLED_FLOOR - 1e-12:
        assert settled.certified_clearance == every.certified_clearance
    elif every.safe:
        assert settled.certified_clearance >= search.SETTLED_FLOOR
    if settled.safe:  # what it certifies holds at every point (every pair, exact, dense)
        f = np.linspace(0.0, 1.0, 400)[:, None]
        dense = min(c.distance for a, b in itertools.pairwise(traj) for q in a + f * (b - a)
                    for c in problem.collision.contacts_at(q, 10.0))
        assert dense >= settled.certified_clearance - 1e-9


@pytest.mark.parametrize(
    ("trajectory", "words"),
    [
        ([[float("nan"), 0, 0]], "trajectory[0][0]: nan"),
        ([[0, 0, 0], [0, float("inf"), 0]], "trajectory[1][1]: inf"),
        ([[1e308, 0, 0]], "1e+308 is not a joint value"),
        ([], "empty"),
        ([[0, 0]], "expected rows of 3 values"),
        ([[0, 0, 0], [0, 0]], "rows of different lengths"),
        ("zero", "not an array of numbers"),
    ],
)
def test_bad_trajectories_are_clean_errors(tmp_path: Path, trajectory, words) -> None:
    problem = _problem(_arm(tmp_path), None)
    with pytest.raises(TrajectoryError) as err:
        trajectory_is_safe(trajectory, problem)
    assert words in str(err.value)
    assert isinstance(err.value, casplan.CasplanError)


@pytest.fixture(scope="module")
def result_data() -> dict:
    """A solved result of the tutorial with the table, as plain data."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return casplan.solve(casplan.compile(SPEC)).to_dict()


def _result_file(tmp_path: Path, data: dict, trajectory) -> Path:
    out = tmp_path / "r.json"
    out.write_text(json.dumps({**data, "trajectory": trajectory}, allow_nan=True))
    return out


def _one_error_line(err: str) -> str:
    """The error line of a command's stderr (warnings may come first); it must be alone."""
    lines = [line for line in err.strip().splitlines() if not line.startswith("warning: ")]
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith("error: ")
    return lines[0]




@pytest.mark.parametrize(
    ("trajectory", "words"),
    [
        ([[float("nan")] * 7], "trajectory[0][0]: nan"),
        ([ROW, [float("inf")] * 7], "trajectory[1][0]: inf"),
        ([[1e308] * 7], "1e+308"),
        ([], "empty"),
        ([ROW, [0.0] * 6], "rows of different lengths"),
        ([[0.0] * 6], "expected rows of 7 values"),
    ],
)
def test_check_traj_refuses_bad_trajectories_in_one_line(tmp_path, capsys, result_data,
                                                          trajectory, words):
    out = _result_file(tmp_path, result_data, trajectory)
    capsys.readouterr()
    assert main(["check", str(SPEC), "--traj", str(out)]) == 1
    assert words in _one_error_line(capsys.readouterr().err)


def test_check_traj_refuses_a_top_level_list(tmp_path, capsys):
    out = tmp_path / "r.json"
    out.write_text(json.dumps([[0.0] * 7, [0.1] * 7]))
    assert main(["check", str(SPEC), "--traj", str(out)]) == 1
    assert "not a casplan result" in _one_error_line(capsys.readouterr().err)


def test_check_traj_caps_a_huge_jump(tmp_path, capsys, result_data):
    """The PR2's forearm roll is continuous: 10 000 rad in one step is not proven, quickly."""
    start = result_data["trajectory"][0]
    out = _result_file(tmp_path, result_data, [start, [*start[:4], 1e4, *start[5:]]])
    capsys.readouterr()
    t0 = time.perf_counter()
    assert main(["check", str(SPEC), "--traj", str(out)]) == 3
    assert time.perf_counter() - t0 < 10.0
    assert "not proven safe" in capsys.readouterr().out


def test_rigid_pairs_are_measured_once_per_problem(tmp_path: Path, monkeypatch) -> None:
    """With j1 the only DOF (j2 = 3 rad: l3 folded back over l1) every pair moves together and
    keeps its distance: the first certificate measures l1–l3 once, a second one of the same
    problem asks no exact distance at all and reports the same; with the default 5 mm cap the
    cheap bound alone proves it."""
    from casplan.certify.clearance import PairTable

    spec = {"robot": {"urdf": str(_arm(tmp_path)), "joint_values": {"j2": 3.0}, "start": [0.0]},
            "basic_info": {"n_steps": 2, "manip": "j1", "start_fixed": False}, "costs": [],
            "init_info": {"type": "given_traj", "data": [[0.0], [3.0]]}}
    problem = casplan.compile(spec)
    asked: list[int] = []
    exact = PairTable.exact

    def counting(self, T, static, pairs):
        asked.extend(pairs.tolist())
        return exact(self, T, static, pairs)

    monkeypatch.setattr(PairTable, "exact", counting)
    first = trajectory_is_safe(problem.x_init, problem, proven_cap=0.05)  # cap > the 4.6 cm
    assert first.safe and len(asked) == 1
    asked.clear()
    second = trajectory_is_safe(problem.x_init, problem, proven_cap=0.05)
    assert asked == [] and first.to_dict() == second.to_dict()
    other = trajectory_is_safe(problem.x_init, problem, proven_cap=0.06)  # another setting
    assert len(asked) == 1 and other.safe
    asked.clear()
    assert trajectory_is_safe(problem.x_init, problem).safe  # the cheap bound reaches 5 mm
    assert asked == []


def test_a_rigid_pair_in_contact_is_reported_every_time(tmp_path: Path) -> None:
    """A fat l3 sphere (6 cm) folded back onto l1 touches it at every j1: each certificate of
    the problem finds the contact (rigid bounds are not kept from a search that found one)."""
    urdf = tmp_path / "fat.urdf"
    urdf.write_text(ARM.format(post="", r=R_LINK, r3=0.06))
    spec = {"robot": {"urdf": str(urdf), "joint_values": {"j2": 3.0}, "start": [0.0]},
            "basic_info": {"n_steps": 2, "manip": "j1", "start_fixed": False}, "costs": [],
            "init_info": {"type": "given_traj", "data": [[0.0], [1.0]]}}
    problem = casplan.compile(spec)
    first = trajectory_is_safe(problem.x_init, problem)
    second = trajectory_is_safe(problem.x_init, problem)
    for report in (first, second):
        contact = report.first_collision
        assert not report.safe and contact is not None
        assert {contact["link"], contact["other"]} == {"l1", "l3"} and contact["depth"] > 0.005
