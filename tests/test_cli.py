"""The casplan command: exit codes, one-line errors, outputs."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from casplan.cli import main

from .conftest import SPECS

JOINT_SPEC = str(SPECS / "pr2_arm_to_joint_target.yaml")


def test_solve_prints_a_summary_and_writes_the_result(tmp_path, capsys):
    out = tmp_path / "r.json"
    assert main(["solve", JOINT_SPEC, "--out", str(out), "--qp", "clarabel"]) == 0
    printed = capsys.readouterr()
    assert "converged" in printed.out and "joint_vel" in printed.out
    # the start-outside-limits warning, said once
    assert (printed.out + printed.err).count("start value of r_wrist_flex_joint") == 1
    assert json.loads(out.read_text())["solver"] == "sqp/clarabel"


def test_check_validates_without_solving(capsys):
    assert main(["check", JOINT_SPEC]) == 0
    assert "10 steps × 7 DOFs" in capsys.readouterr().out


def test_schema_is_json(capsys):
    assert main(["schema"]) == 0
    assert "casplan problem spec" in json.loads(capsys.readouterr().out)["title"]


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ("basic_info: {n_steps: 3, manip: rightarm}\ninit_info: {type: stationary}\n", "robot"),
        ("basic_info: {n_steps: 3, manip: rightarm, foo: 1}\n", "unknown key 'foo'"),
        ("basic_info: [\n", "not valid YAML"),
    ],
)
def test_bad_specs_exit_non_zero_with_one_line(tmp_path, capsys, text, words):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    assert main(["check", str(path)]) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and words in err and "\n" not in err


def test_console_script_runs_as_a_process(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text("{}")
    proc = subprocess.run(
        [sys.executable, "-m", "casplan.cli", "solve", str(bad)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 1
    assert "Traceback" not in proc.stderr and proc.stderr.startswith("error: ")


def test_unknown_benchmark(capsys):
    assert main(["bench", "cor"]) == 1
    assert "did you mean 'core'" in capsys.readouterr().err


def test_check_traj_runs_the_dense_check(tmp_path, capsys):
    table = str(SPECS / "pr2_arm_to_joint_target_table.yaml")
    out = tmp_path / "r.json"
    assert main(["solve", table, "--out", str(out)]) == 0
    capsys.readouterr()
    assert main(["check", table, "--traj", str(out)]) == 0
    assert "safe (" in capsys.readouterr().out
    data = json.loads(out.read_text())
    data["trajectory"] = [data["trajectory"][0], data["trajectory"][-1]]
    data["trajectory"][1][3] = -0.2  # swing the elbow through the body
    out.write_text(json.dumps(data))
    code = main(["check", table, "--traj", str(out)])
    printed = capsys.readouterr().out
    assert code == 3 and "in collision" in printed


def test_check_traj_rejects_another_robots_result(tmp_path, capsys):
    out = tmp_path / "r.json"
    assert main(["solve", JOINT_SPEC, "--out", str(out)]) == 0
    data = json.loads(out.read_text())
    data["robot"] = "panda"
    out.write_text(json.dumps(data))
    capsys.readouterr()
    assert main(["check", JOINT_SPEC, "--traj", str(out)]) == 1
    assert "the result is for panda" in capsys.readouterr().err


def test_out_into_a_missing_folder_or_onto_a_folder_fails_before_solving(tmp_path, capsys):
    t0 = time.perf_counter()
    assert main(["solve", JOINT_SPEC, "--out", str(tmp_path / "no" / "r.json")]) == 1
    assert "does not exist" in capsys.readouterr().err
    assert main(["solve", JOINT_SPEC, "--out", str(tmp_path)]) == 1
    assert "is a folder" in capsys.readouterr().err
    assert time.perf_counter() - t0 < 5.0  # no solve ran


@pytest.mark.parametrize(("solver", "message"), [
    ({"qp_options": {"osqp": {"max_iters": 3}}}, "solver.qp_options.osqp"),
    ({"type": "ipopt", "ipopt": {"tolerance": 1e-6}}, "solver.ipopt.tolerance"),
])
def test_check_catches_what_solve_catches(tmp_path, capsys, solver, message):
    spec = yaml.safe_load(Path(JOINT_SPEC).read_text())
    spec["solver"] = solver
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(spec))
    assert main(["check", str(path)]) == 1
    assert message in capsys.readouterr().err


def test_check_catches_waypoint_lengths(tmp_path, capsys):
    spec = yaml.safe_load(Path(JOINT_SPEC).read_text())
    spec["init_info"]["waypoints"] = [[0.0, 0.0]]
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(spec))
    assert main(["check", str(path)]) == 1
    assert "init_info.waypoints[0]: expected 7 values" in capsys.readouterr().err


def test_solve_exits_by_success_not_by_status(tmp_path, capsys):
    """A scene with an obstacle in the way and no collision term: the solve converges, the
    dense check finds the collision, so it is no success — exit 3 — and result.json says so."""
    from .test_collision import _midway_box

    spec = yaml.safe_load(Path(JOINT_SPEC).read_text())
    spec["scene"] = {"obstacles": [_midway_box()]}
    spec["robot"]["joint_values"] = {"torso_lift_joint": 0.3}
    path, out = tmp_path / "s.yaml", tmp_path / "r.json"
    path.write_text(yaml.safe_dump(spec))
    assert main(["solve", str(path), "--out", str(out)]) == 3
    printed = capsys.readouterr()
    assert "status      converged" in printed.out and "success     False" in printed.out
    assert "no collision term" in printed.out + printed.err
    saved = json.loads(out.read_text())
    assert saved["status"] == "converged" and saved["success"] is False
