"""Faults and bad input in benchmark runs: dead and hung workers, Ctrl-C, resuming, bad problems.

Workers are real processes; the problems are a handmade casplan-mbm-v1 set for the Panda of
example-robot-data (a wall far from the arm: each solves in a few milliseconds). Faults are
injected by :func:`faulty_task`, which a worker runs instead of run_problem for the scenes named
after a fault.
"""

from __future__ import annotations

import json
import os
import signal
import time
from pathlib import Path

import pytest

from casplan.bench.mbm import load_mbm, mbm_problems
from casplan.bench.runner import guarded, run_all, run_problem
from casplan.bench.settings import BenchSettings
from casplan.errors import SpecError

READY = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
PANDA = {"model": "panda"}
FIXED = {"panda_finger_joint1": 0.04}
QUICK = BenchSettings(n_steps=8, time_limit=5, kill_after=10)


def mbm_set(scenes: dict[str, int], start: list[float] | None = None) -> dict:
    """A casplan-mbm-v1 set: ``count`` problems per scene, start READY, goals apart."""
    problems, k = {}, 0
    for scene, count in scenes.items():
        items = []
        for _ in range(count):
            goal = list(READY)
            goal[0], goal[3] = -1.5 + 0.05 * (k % 60), -2.0
            items.append({"index": k, "start": list(start or READY), "goal": goal,
                          "obstacles": [{"name": "wall", "type": "box",
                                         "position": [-0.8, 0.0, 0.5],
                                         "quat_xyzw": [0, 0, 0, 1], "size": [0.05, 1.0, 1.0]}]})
            k += 1
        problems[scene] = items
    return {"format": "casplan-mbm-v1", "robot": "panda",
            "joints": [f"panda_joint{j}" for j in range(1, 8)], "fixed_joints": FIXED,
            "problems": problems}


def problems_of(tmp_path, scenes: dict[str, int], start=None) -> list:
    path = tmp_path / "set.json"
    path.write_text(json.dumps(mbm_set(scenes, start)))
    return mbm_problems(load_mbm(path), PANDA)


def faulty_task(problem_data: dict, settings_data: dict) -> dict:
    """run_problem, but scene ``die`` kills its own worker (as ``kill -9`` would), ``hang``
    never returns, ``raise`` raises a Python error and ``bad`` a SpecError."""
    scene = problem_data["scene"]
    if scene == "die":
        os.kill(os.getpid(), signal.SIGKILL)
    if scene == "hang":
        time.sleep(3600)
    if scene == "raise":
        raise RuntimeError("a bug in the task")
    if scene == "bad":
        raise SpecError("costs[0]", "a bad problem")
    return run_problem(problem_data, settings_data)


def _by_scene(rows: list[dict]) -> dict[str, list[dict]]:
    out: dict[str, list[dict]] = {}
    for row in rows:
        out.setdefault(row["scene"], []).append(row)
    return out


def _pid_in(reason: str) -> int:
    return int(reason.split("pid ")[1].split(")")[0])


def _gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


def test_a_killed_worker_costs_its_problem_only(tmp_path):
    problems = problems_of(tmp_path, {"a": 1, "die": 1, "b": 2})
    partial = tmp_path / "p.jsonl"
    rows = run_all(problems, QUICK, workers=1, out_file=partial, progress=False,
                   task=faulty_task)
    scenes = _by_scene(rows)
    (dead,) = scenes["die"]
    assert dead["status"] == "crashed" and not dead["success"] and dead["valid"]
    assert "killed by SIGKILL" in dead["reason"] and _gone(_pid_in(dead["reason"]))
    # one worker: the problems after the crash ran on its replacement
    assert all(r["success"] for s in ("a", "b") for r in scenes[s]), rows
    assert [json.loads(line)["key"] for line in partial.read_text().splitlines()] \
        == [p.key for p in problems]


def test_a_hung_problem_is_cut_and_its_worker_replaced(tmp_path):
    problems = problems_of(tmp_path, {"hang": 1, "a": 2})
    settings = BenchSettings(n_steps=8, time_limit=1, kill_after=1)
    t0 = time.perf_counter()
    rows = run_all(problems, settings, workers=1, progress=False, task=faulty_task)
    elapsed = time.perf_counter() - t0
    hung, *rest = rows
    assert hung["status"] == "timeout" and hung["valid"] and not hung["success"]
    assert 2.0 <= hung["time"] < 4.0 and "was killed" in hung["reason"]
    assert _gone(_pid_in(hung["reason"]))
    assert all(r["success"] for r in rest), rows
    assert elapsed < 15


def test_errors_in_a_problem_are_recorded_and_the_run_goes_on(tmp_path):
    problems = problems_of(tmp_path, {"raise": 1, "bad": 1, "a": 1})
    rows = run_all(problems, QUICK, workers=2, progress=False, task=faulty_task)
    scenes = _by_scene(rows)
    assert scenes["raise"][0]["status"] == "error"
    assert "RuntimeError: a bug in the task" in scenes["raise"][0]["reason"]
    bad = scenes["bad"][0]
    assert not bad["valid"] and bad["invalid_reason"] == "costs[0]: a bad problem"
    assert scenes["a"][0]["success"]


def test_start_or_goal_outside_the_joint_limits_is_invalid(tmp_path):
    from casplan.bench.report import summarize

    (outside,) = problems_of(tmp_path, {"a": 1}, start=[47.0, *READY[1:]])
    row = guarded(run_problem, outside.to_dict(), QUICK.model_dump())
    assert row["valid"] is False and "success" not in row
    assert row["invalid_reason"].startswith("start outside the joint limits: panda_joint1 = 47")
    data = mbm_set({"a": 1})
    data["problems"]["a"][0]["goal"][0] = 3.5
    (path := tmp_path / "goal.json").write_text(json.dumps(data))
    (far_goal,) = mbm_problems(load_mbm(path), PANDA)
    goal_row = guarded(run_problem, far_goal.to_dict(), QUICK.model_dump())
    assert goal_row["valid"] is False and "panda_joint1" in goal_row["invalid_reason"]
    summary = summarize([row, goal_row])["overall"]
    assert (summary["valid"], summary["invalid"], summary["success"]) == (0, 2, 0)


@pytest.mark.slow
def test_ray_cuts_hung_problems_and_survives_dead_actors(tmp_path, monkeypatch):
    ray = pytest.importorskip("ray")
    monkeypatch.setenv("RAY_USAGE_STATS_ENABLED", "0")
    problems = problems_of(tmp_path, {"a": 1, "die": 1, "hang": 1, "b": 2})
    settings = BenchSettings(n_steps=8, time_limit=1, kill_after=2)
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        rows = run_all(problems, settings, ray_address="local", workers=2, progress=False,
                       task=faulty_task)
    finally:
        ray.shutdown()
    scenes = _by_scene(rows)
    assert scenes["die"][0]["status"] == "crashed"
    hung = scenes["hang"][0]
    assert hung["status"] == "timeout" and 3.0 <= hung["time"] < 6.0
    assert all(r["success"] for s in ("a", "b") for r in scenes[s]), rows


def _children(pid: int) -> list[int]:
    out = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                stat = Path(f"/proc/{entry}/stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(entry))
    return out


def _workers(pid: int) -> list[int]:
    """The worker processes of a run: the children of its fork server."""
    for child in _children(pid):
        try:
            cmdline = Path(f"/proc/{child}/cmdline").read_text()
        except OSError:
            continue
        if "forkserver" in cmdline:
            return _children(child)
    return []


def _rows(path) -> list[dict]:
    from casplan.bench.runner import read_partial

    return list(read_partial(path)) if path.is_file() else []


def _wait_for(condition, timeout: float, what: str):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        value = condition()
        if value:
            return value
        time.sleep(0.01)
    raise AssertionError(f"timed out waiting for {what}")


def test_kill_9_then_ctrl_c_keeps_the_results_and_a_rerun_resumes(tmp_path):
    """The command line end to end: a worker killed from outside, then SIGINT to the run
    (exit 130, workers gone within a second, partial results kept), then the same command
    again reuses what finished."""
    import subprocess
    import sys

    from .conftest import ROOT, default_sigint

    set_file = tmp_path / "set.json"
    set_file.write_text(json.dumps(mbm_set({"a": 60, "b": 60})))  # never done before the signal
    out = tmp_path / "out"
    command = [sys.executable, "-m", "casplan.cli", "bench", "mbm", "--file", str(set_file),
               "--robot", "panda", "--workers", "2", "--out", str(out), "--no-progress"]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    run = subprocess.Popen(command, env=env, stdout=subprocess.PIPE, text=True,
                           preexec_fn=default_sigint)
    partial = out / "partial.jsonl"
    try:
        _wait_for(lambda: len(_rows(partial)) >= 2, 60, "the first rows")
        victim = _wait_for(lambda: _workers(run.pid), 5, "the workers")[0]
        os.kill(victim, signal.SIGKILL)
        after_kill = len(_rows(partial))
        _wait_for(lambda: len(_rows(partial)) >= after_kill + 3, 20, "rows after the kill")
        workers = _workers(run.pid)
        run.send_signal(signal.SIGINT)
        t0 = time.monotonic()
        _wait_for(lambda: all(_gone(w) or _zombie(w) for w in workers), 5, "workers to stop")
        stopped = time.monotonic() - t0
        stdout, _ = run.communicate(timeout=30)
    finally:
        run.kill()
    assert run.returncode == 130 and stopped < 1.0, (run.returncode, stopped, stdout)
    kept = _rows(partial)
    results = json.loads((out / "results.json").read_text())
    assert results["partial"] is True and 5 <= len(kept) < 120
    assert [r["key"] for r in results["problems"]] == [r["key"] for r in _sorted(kept)]
    assert len(results["missing"]) == 120 - len(kept)
    crashed = [r for r in kept if r["status"] == "crashed"]
    assert len(crashed) <= 1 and all("SIGKILL" in r["reason"] for r in crashed)
    again = subprocess.run(command, env=env, capture_output=True, text=True, timeout=120)
    assert again.returncode == 0, again.stderr
    reused = len(kept) - len(crashed)
    assert f"{reused} of 120 problems reused" in again.stdout
    final = json.loads((out / "results.json").read_text())
    assert final["partial"] is False and final["missing"] == []
    assert len(final["problems"]) == 120 and all(r["success"] for r in final["problems"])
    before = {r["key"]: r for r in kept if r["status"] != "crashed"}
    assert all(r == before[r["key"]] for r in final["problems"] if r["key"] in before)
    assert len(_rows(partial)) == len(kept) + 120 - reused  # each problem solved once more at most


def _zombie(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] == "Z"
    except OSError:
        return True


def _sorted(rows: list[dict]) -> list[dict]:
    return sorted(rows, key=lambda r: r["index"])


def test_a_leading_paths_search_counts_in_the_problems_time_and_budget(tmp_path, monkeypatch):
    """A path searched before the solve (to lead a blocked straight line) is part of the
    problem: its seconds are in ``time`` and come out of the solve's time limit."""
    import time

    import casplan.solving
    from casplan.bench import runner

    def slow_waypoints(*args):
        time.sleep(0.4)
        return [], []

    limits: list[float] = []
    solved: list[float] = []
    real_solve = casplan.solving.solve

    def solve(problem, time_limit=None, **kwargs):
        limits.append(time_limit)
        result = real_solve(problem, time_limit=time_limit, **kwargs)
        solved.append(result.timings["total"])
        return result

    monkeypatch.setattr(runner, "_waypoints", slow_waypoints)
    monkeypatch.setattr(casplan.solving, "solve", solve)
    (problem,) = problems_of(tmp_path, {"a": 1})
    row = run_problem(problem.to_dict(), QUICK.model_dump())
    assert row["success"] and limits[0] <= QUICK.time_limit - 0.4
    assert row["time"] >= solved[0] + 0.4 and row["split"]["other"] >= 0.4


def test_the_sampled_paths_stage_is_its_own_part_of_the_time_split(tmp_path, monkeypatch):
    """The seconds of the sampled paths — the lead's search before the solve, and each later
    path's as the solve asks for it — are ``split["sampling"]``, out of ``other``."""
    import casplan.sampling.seed
    import casplan.solving
    from casplan.sampling.seed import PlannedStarts

    def later_paths():
        time.sleep(0.3)  # a later search that finds nothing
        yield from ()

    def planned_starts(*args, **kwargs):
        time.sleep(0.2)  # the test of the straight line and the lead's search
        return PlannedStarts([], later_paths())

    real_solve = casplan.solving.solve

    def solve(problem, waypoints=None, **kwargs):
        t0 = time.perf_counter()
        asked = list(waypoints())  # all of them, inside the solve, as failed starts would
        result = real_solve(problem, waypoints=asked, **kwargs)
        result.timings["total"] = time.perf_counter() - t0
        return result

    monkeypatch.setattr(casplan.sampling.seed, "planned_starts", planned_starts)
    monkeypatch.setattr(casplan.solving, "solve", solve)
    (problem,) = problems_of(tmp_path, {"a": 1})
    row = run_problem(problem.to_dict(), QUICK.model_dump())
    split = row["split"]
    assert row["success"] and split["sampling"] >= 0.5
    assert sum(split.values()) == pytest.approx(row["time"])  # other: what the rest leaves
