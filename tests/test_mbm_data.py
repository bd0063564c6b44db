"""The MotionBenchMaker loader on real data's quirks, with small handmade sets: a problem's own
fixed joints, ``--srdf``, no silent change of robot model, values a rounding error past a limit,
fixed joints the model lacks."""

from __future__ import annotations

import json
import warnings

import pytest

import casplan
from casplan import SpecError, data
from casplan.bench.mbm import (
    LIMIT_TOL,
    READY,
    MBMDataWarning,
    fit_to_robot,
    load_mbm,
    main,
    mbm_problems,
    resolve_robot,
)
from casplan.bench.problems import problem_spec
from casplan.bench.settings import BenchSettings
from casplan.errors import RobotModelError

ARM = [f"panda_joint{i}" for i in range(1, 8)]
BOX = {"name": "b", "type": "box", "position": [0.6, 0, 0.1], "quat_xyzw": [0, 0, 0, 1],
       "size": [0.1, 0.1, 0.1]}


def _problem(index: int = 1, **extra) -> dict:
    goal = [0.5, *READY[1:]]
    return {"index": index, "start": list(READY), "goal": goal, "obstacles": [BOX], **extra}


def _write_set(folder, problems: list[dict], robot: str = "panda", **top):
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "set.json"
    path.write_text(json.dumps({"format": "casplan-mbm-v1", "robot": robot, "joints": ARM,
                                "fixed_joints": {"panda_finger_joint1": 0.065}, **top,
                                "problems": {"box": problems}}))
    return path


@pytest.fixture(scope="module")
def panda() -> casplan.Robot:
    return casplan.Robot.load(data.robot_urdf("panda"))


def test_a_problems_own_fixed_joints_override_the_files(tmp_path):
    path = _write_set(tmp_path, [_problem(1), _problem(2, fixed_joints={
        "panda_finger_joint1": 0.01, "panda_finger_joint2": 0.02})])
    first, second = load_mbm(path).problems["box"]
    assert first.fixed_joints == {"panda_finger_joint1": 0.065}
    assert second.fixed_joints == {"panda_finger_joint1": 0.01, "panda_finger_joint2": 0.02}


def test_fixed_joints_reach_the_problems(tmp_path):
    """A fixed joint that is a DOF of the robot is set per problem (the PR2 as an MBM robot)."""
    arm = ["r_shoulder_pan_joint", "r_shoulder_lift_joint"]
    path = tmp_path / "pr2.json"
    path.write_text(json.dumps({
        "format": "casplan-mbm-v1", "robot": "pr2", "joints": arm,
        "fixed_joints": {"torso_lift_joint": 0.1},
        "problems": {"box": [
            {"index": 1, "start": [0, 0], "goal": [0.1, 0.1], "obstacles": []},
            {"index": 2, "start": [0, 0], "goal": [0.1, 0.1], "obstacles": [],
             "fixed_joints": {"torso_lift_joint": 0.25, "l_shoulder_pan_joint": 0.5}}]}}))
    mbm = load_mbm(path)
    fitted = fit_to_robot(mbm, casplan.Robot.load("pr2"), "pr2.json")
    one, two = mbm_problems(fitted, {"model": "pr2"})
    assert one.joint_values == {"torso_lift_joint": 0.1}
    assert two.joint_values == {"torso_lift_joint": 0.25, "l_shoulder_pan_joint": 0.5}


@pytest.mark.parametrize(
    ("own", "words"),
    [
        ([0.1], r"problems\.box\[0\]\.fixed_joints: expected an object"),
        ({"panda_finger_joint1": "open"}, "values must be numbers"),
        ({"panda_joint3": 0.0}, "'panda_joint3' is a planning joint"),
    ],
)
def test_bad_fixed_joints_are_rejected_with_their_place(tmp_path, own, words):
    path = _write_set(tmp_path, [_problem(fixed_joints=own)])
    with pytest.raises(SpecError, match=words):
        load_mbm(path)


def test_the_robot_is_the_sets_own_or_an_error(tmp_path):
    beside = _write_set(tmp_path / "mine" / "mbm", [_problem()])
    urdf = tmp_path / "mine" / "robots" / "panda" / "panda.urdf"
    urdf.parent.mkdir(parents=True)
    urdf.write_text(data.robot_urdf("panda").read_text())
    assert resolve_robot(beside, load_mbm(beside)) == {"urdf": str(urdf)}
    alone = _write_set(tmp_path / "alone", [_problem()])
    assert resolve_robot(alone, load_mbm(alone)) == {"urdf": str(data.robot_urdf("panda"))}
    unknown = _write_set(tmp_path / "kuka", [_problem()], robot="kuka")
    with pytest.raises(SpecError, match=r"no model of robot 'kuka': no .*robots/kuka/kuka\.urdf"):
        resolve_robot(unknown, load_mbm(unknown))
    assert resolve_robot(unknown, load_mbm(unknown), "panda") == {"model": "panda"}


def test_srdf_option_reaches_the_robot(tmp_path, panda):
    srdf = tmp_path / "mine.srdf"
    srdf.write_text('<robot name="panda"><disable_collisions link1="panda_link0" '
                    'link2="panda_link7" reason="test"/></robot>')
    path = _write_set(tmp_path, [_problem()])
    source = resolve_robot(path, load_mbm(path), None, srdf)
    assert source == {"urdf": str(data.robot_urdf("panda")), "srdf": str(srdf)}
    (problem,) = mbm_problems(fit_to_robot(load_mbm(path), panda, "set.json"), source)
    compiled = casplan.compile(problem_spec(problem, BenchSettings(n_steps=4)))
    assert compiled.robot.srdf_path == srdf
    assert compiled.robot.disabled_collision_pairs == {frozenset(("panda_link0", "panda_link7"))}


def test_a_missing_srdf_stops_the_run(tmp_path):
    path = _write_set(tmp_path, [_problem()])
    with pytest.raises(RobotModelError, match=r"SRDF file not found: .*nope\.srdf"):
        main(["--file", str(path), "--srdf", str(tmp_path / "nope.srdf"),
              "--out", str(tmp_path / "out"), "--no-progress"])


def test_values_a_rounding_error_past_a_limit_are_clipped(tmp_path, panda):
    lower, upper = panda.dof_limits(ARM)
    near = _problem(1)
    near["start"][0] = float(upper[0]) + 2.7e-6
    near["goal"][6] = float(lower[6]) - 0.5 * LIMIT_TOL
    far = _problem(2)
    far["goal"][0] = float(upper[0]) + 1e-3
    mbm = load_mbm(_write_set(tmp_path, [near, far]))
    with pytest.warns(MBMDataWarning) as caught:
        fitted = fit_to_robot(mbm, panda, "set.json")
    messages = [str(w.message) for w in caught]
    assert any("2 start/goal values up to 5e-06 past their joint limits clipped" in m
               for m in messages), messages
    assert any("more than 1e-05 past" in m and "problems.box[1].goal[0]" in m
               for m in messages), messages
    one, two = fitted.problems["box"]
    assert one.start[0] == upper[0] and one.goal[6] == lower[6]
    assert one.start[1:] == near["start"][1:]
    assert two.goal[0] == pytest.approx(upper[0] + 1e-3)  # left as it is (and said)


def test_fixed_joints_the_model_lacks_are_a_warning(tmp_path, panda):
    path = _write_set(tmp_path, [_problem()],
                      fixed_joints={"l_wheel_joint": 0, "panda_finger_joint1": 0.065})
    with pytest.warns(MBMDataWarning, match="fixed_joints l_wheel_joint are not joints of panda"):
        fitted = fit_to_robot(load_mbm(path), panda, "set.json")
    assert fitted.problems["box"][0].fixed_joints == {}


def test_a_clean_set_gives_no_warning(tmp_path, panda):
    path = _write_set(tmp_path, [_problem()])
    with warnings.catch_warnings():
        warnings.simplefilter("error", MBMDataWarning)
        fit_to_robot(load_mbm(path), panda, "set.json")


def test_the_shipped_fetch_set_loads_with_its_quirks_reported():
    fetch = casplan.Robot.load(data.robot_urdf("fetch"))
    with pytest.warns(MBMDataWarning) as caught:
        fitted = fit_to_robot(load_mbm(data.mbm_file("fetch")), fetch, "mbm_fetch_dev.json")
    text = " | ".join(str(w.message) for w in caught)
    assert "l_wheel_joint, r_wheel_joint are not joints of fetch" in text
    assert "past their joint limits clipped" in text and "more than" not in text
    lower, upper = fetch.dof_limits(fitted.joints)
    for problems in fitted.problems.values():
        for p in problems:
            for q in (p.start, p.goal):
                assert all(lo <= v <= hi for v, lo, hi in zip(q, lower, upper, strict=True))
