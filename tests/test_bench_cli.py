"""The benchmarks' command lines: listing and help, option checks, --json, resume decisions, and
errors that survive pickling (a worker or a Ray task hands them back)."""

from __future__ import annotations

import importlib
import json
import pickle
import pkgutil

import pytest

import casplan
from casplan.bench import BENCHMARKS
from casplan.bench.journal import run_digest, start
from casplan.cli import main as cli_main
from casplan.errors import CasplanError, SpecError
from casplan.ik_search import IKFailed

from .conftest import SPECS
from .test_bench_faults import FIXED, PANDA, QUICK, mbm_set, problems_of

CONSTRUCTED = {SpecError: ("costs[1].params.coeffs", "expected 7 values, got 3"),
               IKFailed: ("no IK solution for r_gripper_tool_frame", None, ())}
"""Arguments for the CasplanError subclasses whose __init__ is their own."""


def _casplan_error_classes() -> list[type]:
    for info in pkgutil.walk_packages(casplan.__path__, "casplan."):
        if not info.name.endswith("__main__"):
            importlib.import_module(info.name)
    found, stack = [], [CasplanError]
    while stack:
        cls = stack.pop()
        found.append(cls)
        stack.extend(cls.__subclasses__())
    return [c for c in found if c.__module__.startswith("casplan")]


def _own_init(cls: type) -> bool:
    return any("__init__" in vars(k) for k in cls.__mro__ if k.__module__.startswith("casplan"))


def test_every_casplan_error_pickles_with_its_message_and_attributes():
    classes = _casplan_error_classes()
    assert {c.__name__ for c in classes} >= {"SpecError", "MeshError", "IKFailed",
                                             "UserFunctionError", "WorkerStartError"}
    for cls in classes:
        if _own_init(cls):
            assert cls in CONSTRUCTED, f"{cls.__qualname__}: add its arguments to CONSTRUCTED"
            err = cls(*CONSTRUCTED[cls])
        else:
            err = cls(f"{cls.__name__}: something at costs[0]")
        err.extra = [1, 2]
        copy = pickle.loads(pickle.dumps(err))
        assert type(copy) is cls and str(copy) == str(err) and copy.args == err.args
        assert vars(copy) == vars(err), cls
    spec = pickle.loads(pickle.dumps(SpecError("costs[1]", "bad")))
    assert (spec.path, spec.message, str(spec)) == ("costs[1]", "bad", "costs[1]: bad")


def test_bench_without_a_name_lists_the_benchmarks(capsys):
    assert cli_main(["bench"]) == 0
    listed = capsys.readouterr().out
    with pytest.raises(SystemExit) as stop:
        cli_main(["bench", "--help"])
    helped = capsys.readouterr().out
    assert stop.value.code == 0
    for text in (listed, helped):
        lines = [line.split() for line in text.splitlines() if line.startswith("  ")]
        assert {words[0] for words in lines if words[0] in BENCHMARKS} == set(BENCHMARKS)
        assert all(len(words) > 3 for words in lines if words[0] in BENCHMARKS)


@pytest.mark.parametrize("name", list(BENCHMARKS))
def test_benchmark_help_is_plain_text_and_offers_json(name, capsys):
    with pytest.raises(SystemExit) as stop:
        cli_main(["bench", name, "--help"])
    text = capsys.readouterr().out
    assert stop.value.code == 0 and "`" not in text and ":mod:" not in text
    assert "--json FILE" in text and "median" in text  # the keys are described


@pytest.mark.parametrize(("value", "shown"), [("0", "got '0'"), ("-3", "got '-3'"),
                                                ("two", "got 'two'"), ("1.5", "got '1.5'")])
def test_runs_must_be_a_positive_integer(value, shown, capsys):
    with pytest.raises(SystemExit) as stop:
        cli_main(["bench", "core", "--runs", value])
    err = capsys.readouterr().err
    assert stop.value.code == 2 and "--runs: expected a positive integer" in err and shown in err
    assert "Traceback" not in err


def test_bench_core_help_says_what_runs_accepts(capsys):
    with pytest.raises(SystemExit):
        cli_main(["bench", "core", "--help"])
    assert "a positive integer" in capsys.readouterr().out


def test_mbm_json_summary(tmp_path, capsys):
    set_file = tmp_path / "set.json"
    data = mbm_set({"a": 2, "b": 1})
    data["problems"]["b"][0]["start"][1] = 2.5  # outside panda_joint2's limits
    set_file.write_text(json.dumps(data))
    code = cli_main(["bench", "mbm", "--file", str(set_file), "--robot", "panda", "--workers",
                     "1", "--out", str(tmp_path / "out"), "--no-progress",
                     "--json", str(tmp_path / "s.json")])
    assert code == 0, capsys.readouterr()
    summary = json.loads((tmp_path / "s.json").read_text())
    assert (summary["benchmark"], summary["partial"], summary["problems"]) == ("mbm", False, 3)
    a, b = summary["scenes"]["a"], summary["scenes"]["b"]
    assert (a["valid"], a["success_first"], a["success"], a["success_rate"]) == (2, 2, 2, 1.0)
    assert 0 < a["median_time"] <= a["p95_time"]
    assert (b["valid"], b["invalid"], b["median_time"], b["success_rate"]) == (0, 1, None, None)
    assert summary["overall"]["problems"] == 3


def test_core_json_rows(tmp_path, capsys):
    code = cli_main(["bench", "core", "--runs", "1", "--json", str(tmp_path / "c.json")])
    assert code == 0
    data = json.loads((tmp_path / "c.json").read_text())
    assert data["benchmark"] == "core" and data["runs"] == 1
    assert {(r["spec"], r["qp"]) for r in data["rows"]} == {
        (s, q) for s in ("pr2_arm_to_joint_target.yaml", "pr2_arm_to_cart_target.yaml")
        for q in ("osqp", "clarabel")}
    assert all(r["solve_ms"] > 0 and r["status"] == "converged" for r in data["rows"])


def test_solvers_json_rows(tmp_path, capsys):
    (tmp_path / "s.yaml").write_text((SPECS / "pr2_arm_to_joint_target.yaml").read_text())
    code = cli_main(["bench", "solvers", "--runs", "1", "--specs", str(tmp_path), "--solvers",
                     "sqp/osqp", "--json", str(tmp_path / "v.json")])
    assert code == 0
    (row,) = json.loads((tmp_path / "v.json").read_text())["rows"]
    # the dense check runs on every solve and its finding is in the row: with one hull per
    # link the tutorial's own joint target grazes the base (r_elbow_flex_link, 0.4 mm); the
    # auto collision mode's covering pieces of the concave base clear it
    assert (row["spec"], row["solver"], row["status"], row["safe"]) == (
        "s.yaml", "sqp/osqp", "converged", True)
    assert "trajectory" not in row and row["cost_gap"] == 0


def test_collision_json_rows(tmp_path, capsys):
    code = cli_main(["bench", "collision", "--runs", "1", "--json", str(tmp_path / "x.json")])
    assert code == 0
    rows = json.loads((tmp_path / "x.json").read_text())["rows"]
    assert len(rows) == 4 and all(r["valid"] and r["median_ms"] > 0 for r in rows)
    assert all(r["ok"] == (r["median_ms"] <= r["target_ms"]) for r in rows)
    assert "check_ms" in rows[0]


def test_pr2_json_summary(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("CASPLAN_CACHE_DIR", str(tmp_path / "cache"))
    code = cli_main(["bench", "pr2", "--scenes", "tabletop", "--targets", "55", "--workers",
                     "1", "--out", str(tmp_path / "out"), "--no-progress",
                     "--json", str(tmp_path / "p.json")])
    assert code == 0
    summary = json.loads((tmp_path / "p.json").read_text())
    assert summary["benchmark"] == "pr2" and summary["scenes"]["tabletop"]["success"] == 1


def test_resume_decisions(tmp_path):
    problems = problems_of(tmp_path, {"a": 3})
    keys = [p.key for p in problems]
    digest = run_digest(problems, QUICK)
    path = tmp_path / "out" / "partial.jsonl"
    with pytest.raises(CasplanError, match=r"cannot resume .*no partial run"):
        start(path, digest, keys, "t", "resume")
    assert start(path, digest, keys, "t").rows == {}  # afresh: the header written
    with path.open("a") as f:
        f.write(json.dumps({"key": keys[0], "status": "converged"}) + "\n")
        f.write(json.dumps({"key": keys[1], "status": "crashed"}) + "\n")
        f.write('{"key": "cut by a ki')
    resumed = start(path, digest, keys, "t")
    assert set(resumed.rows) == {keys[0]} and "1 of 3 problems reused" in resumed.note
    assert start(path, digest, keys, "t", "fresh").rows == {}
    other = run_digest(problems, QUICK.model_copy(update={"n_steps": 9}))
    with path.open("a") as f:
        f.write(json.dumps({"key": keys[0], "status": "converged"}) + "\n")
    with pytest.raises(CasplanError, match="another problem set or other settings"):
        start(path, other, keys, "t", "resume")
    moved = start(path, other, keys, "t")
    assert moved.rows == {} and "partial.jsonl.prev" in moved.note
    assert (path.parent / "partial.jsonl.prev").is_file()
    for p in problems:  # a finished run is started afresh by default, resumed on request
        with path.open("a") as f:
            f.write(json.dumps({"key": p.key, "status": "converged"}) + "\n")
    assert len(start(path, other, keys, "t", "resume").rows) == 3
    assert start(path, other, keys, "t").rows == {}
    assert PANDA and FIXED  # the set's robot (shared with the faults tests)


def test_top_level_help_is_plain_text(capsys):
    with pytest.raises(SystemExit):
        cli_main(["--help"])
    text = capsys.readouterr().out
    assert "`" not in text and "bench" in text and "core, collision" in text
