"""Benchmark loaders, settings and runners on tiny subsets (the full runs are benchmarks)."""

from __future__ import annotations

import copy
import json
import sys
import warnings

import numpy as np
import pytest

import casplan
from casplan import SpecError, data
from casplan.bench.mbm import MBMDataWarning, fit_to_robot, load_mbm, mbm_problems, resolve_robot
from casplan.bench.pr2 import postures, pr2_problems, target_grid
from casplan.bench.problems import problem_spec
from casplan.bench.report import format_split, format_table, summarize, write_outputs
from casplan.bench.runner import read_partial, run_all
from casplan.bench.settings import BenchSettings, load_settings
from casplan.collision.linearization import _pair_key
from casplan.compiler import compile as compile_problem

MBM_FILE = data.mbm_file("panda")


@pytest.fixture(scope="module")
def mbm_data() -> dict:
    return json.loads(MBM_FILE.read_text())


def _write(tmp_path, data, name="set.json"):
    path = tmp_path / name
    path.write_text(json.dumps(data) if not isinstance(data, str) else data)
    return path


def test_mbm_loader_reads_the_dev_set():
    mbm = load_mbm(MBM_FILE)
    assert len(mbm.problems) == 7 and all(len(p) == 50 for p in mbm.problems.values())
    first = mbm.problems["bookshelf_small"][0]
    assert first.index == 1 and len(first.start) == 7
    assert all("wxyz" in o["pose"] for o in first.obstacles)


@pytest.mark.parametrize(
    ("mutate", "words"),
    [
        (lambda d: d.update(format="other"), "expected 'casplan-mbm-v1'"),
        (lambda d: d.pop("joints"), "missing or bad field"),
        (lambda d: d["problems"]["box"][0].update(start=[0.0] * 6), "must have 7 values"),
        (lambda d: d["problems"]["box"][0]["obstacles"][0].update(type="torus"), "unsupported"),
    ],
)
def test_mbm_loader_rejects_broken_files(tmp_path, mbm_data, mutate, words):
    data = copy.deepcopy(mbm_data)
    mutate(data)
    with pytest.raises(SpecError, match=words):
        load_mbm(_write(tmp_path, data))


def test_mbm_loader_rejects_non_json(tmp_path):
    with pytest.raises(SpecError, match="cannot read"):
        load_mbm(_write(tmp_path, "{not json"))


def test_robot_inferred_from_the_file_and_checked(tmp_path, mbm_data):
    mbm = load_mbm(MBM_FILE)
    source = resolve_robot(MBM_FILE, mbm, None)
    assert source["urdf"].endswith("robots/panda/panda.urdf")
    robot = casplan.Robot.load(source["urdf"])
    fitted = fit_to_robot(mbm, robot, "f")
    # the fingers are fixed joints of this URDF: no problem sets them
    assert all(p.fixed_joints == {} for ps in fitted.problems.values() for p in ps)
    with pytest.raises(SpecError, match="not a joint of pr2"):
        fit_to_robot(mbm, casplan.Robot.load("pr2"), "f")
    with pytest.raises(SpecError, match="unknown scene"):
        mbm_problems(fitted, source, ["boxx"])


def test_settings_file_errors_name_the_key(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text("n_step: 20\n")
    with pytest.raises(SpecError, match="did you mean 'n_steps'"):
        load_settings(path)
    path.write_text("n_steps: 12\nqp: osqp\n")
    assert load_settings(path).n_steps == 12


def _tiny_mbm():
    mbm = load_mbm(MBM_FILE)
    source = resolve_robot(MBM_FILE, mbm, None)
    fitted = fit_to_robot(mbm, casplan.Robot.load(source["urdf"]), "f")
    return mbm_problems(fitted, source, ["box", "table_pick"], limit=1)


def _comparable(rows):
    keep = ("key", "valid", "success", "first_init_success", "init", "status", "iterations")
    return [{k: r.get(k) for k in keep} for r in rows]


def test_mbm_subset_runs_in_workers_with_partial_results(tmp_path, monkeypatch, capsys):
    problems = _tiny_mbm()
    settings = BenchSettings(n_steps=12, time_limit=20)
    rows = run_all(problems, settings, workers=2, out_file=tmp_path / "p.jsonl", progress=False)
    assert [r["key"] for r in rows] == [p.key for p in problems]
    assert {r["key"] for r in read_partial(tmp_path / "p.jsonl")} == {p.key for p in problems}
    assert all(r["valid"] and r["success"] for r in rows), rows
    for r in rows:  # each row carries its trajectory, with a proven clearance
        assert np.shape(r["trajectory"]) == (12, len(r["dofs"]))
        assert r["certified_clearance"] > 0
    summary = summarize(rows)
    assert summary["overall"]["success"] == 2
    assert "box" in format_table(summary)
    written = write_outputs(rows, summary, tmp_path / "out", "tiny")
    assert {p.name for p in written} == {"results.json", "summary.png"}
    monkeypatch.setitem(sys.modules, "tqdm", None)  # tqdm (the bench extra) not installed
    serial = run_all(problems, settings, workers=1, progress=True)
    assert _comparable(serial) == _comparable(rows)
    assert "solving: 2/2" in capsys.readouterr().err  # a plain line instead of the bar


def test_ray_gives_the_same_results():
    ray = pytest.importorskip("ray")
    problems = _tiny_mbm()
    settings = BenchSettings(n_steps=12, time_limit=20)
    local = run_all(problems, settings, workers=1, progress=False)
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        remote = run_all(problems, settings, ray_address="local", progress=False)
    finally:
        ray.shutdown()
    assert _comparable(remote) == _comparable(local)


def test_pr2_problems_follow_the_original_recipe(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("CASPLAN_CACHE_DIR", str(tmp_path))
    grid = target_grid()
    assert len(grid) == 100 and grid[0] == [0.35, 0.0, 0.8] and grid[1] == [0.35, 0.05, 0.8]
    assert postures("rightarm")[0][0] == pytest.approx(0.243379)
    problems = pr2_problems(scenes=["tabletop"], seed=0, targets=[0, 55, 77], announce=True)
    assert [p.index for p in problems] == [55, 77]  # (0.35, 0, 0.8) has no IK solution
    assert all(p.manip == "leftarm" for p in problems)
    said = capsys.readouterr().out
    assert "building the PR2 problems of tabletop" in said and str(tmp_path) in said
    scenes = data.data_path("scenes/trajopt")
    again = pr2_problems(scenes, ["tabletop"], seed=0, targets=[0, 55, 77], announce=True)
    assert [p.goal for p in again] == [p.goal for p in problems]
    assert capsys.readouterr().out == ""  # read from the cache
    rows = run_all(problems[:1], BenchSettings(n_steps=11, coeff=10, dist_pen=0.05,
                                               waypoint_first_joint=["keep"]), workers=1,
                   progress=False)
    assert rows[0]["valid"] and rows[0]["success"], rows
    with pytest.raises(SpecError, match="unknown PR2 scene"):
        pr2_problems(scenes, ["kitchen"])


def test_a_missing_mesh_stops_the_run_before_any_worker(tmp_path):
    from casplan.bench.mbm import main
    from casplan.errors import CasplanError

    urdf = data.robot_urdf("panda")
    copy_ = tmp_path / "panda.urdf"
    copy_.write_text(urdf.read_text())  # its meshes/ folder is not beside the copy
    with pytest.raises(CasplanError, match=r"mesh|\.obj"):
        main(["--robot", str(copy_), "--scenes", "box", "--limit", "1",
              "--out", str(tmp_path / "out"), "--no-progress"])
    assert not (tmp_path / "out" / "partial.jsonl").exists()


def test_a_stopwatch_times_each_item_and_the_search_for_one_more(monkeypatch):
    from casplan.bench import runner

    clock = [0.0]
    monkeypatch.setattr(runner.time, "perf_counter", lambda: clock[0])

    def slow(n):
        for k in range(n):
            clock[0] += 1.0  # finding item k
            yield k
        clock[0] += 4.0  # finding there is no more

    watch = runner.Stopwatch()
    items = runner.timed(slow(2), watch)
    assert next(items) == 0 and watch.seconds == 1.0
    clock[0] += 10.0  # the caller's own time between items is not counted
    assert list(items) == [1] and watch.seconds == 6.0
    with pytest.raises(ValueError), watch.running():
        clock[0] += 2.0
        raise ValueError
    assert watch.seconds == 8.0


def test_the_summary_takes_the_sampling_out_of_the_median():
    rows = [{"scene": "s", "valid": True, "success": True, "first_init_success": True,
             "time": t, "path_length": 1.0, "split": {"sampling": s}}
            for t, s in [(1.0, 0.9), (0.5, 0.0), (0.4, 0.0)]]
    overall = summarize(rows)["overall"]
    assert overall["median_time"] == 0.5 and overall["median_time_without_sampling"] == 0.4
    assert overall["split"]["sampling"] == pytest.approx(0.3)
    table = format_split(summarize(rows)).splitlines()
    assert "median w/o sampling" in table[0]
    assert "0.400" in next(line for line in table if line.startswith("overall "))


def _fetch_problem(scene: str, index: int):
    """A problem of the Fetch dev set, fitted to its robot."""
    path = data.mbm_file("fetch")
    mbm = load_mbm(path)
    source = resolve_robot(path, mbm, None)
    robot = casplan.Robot.load(source.get("urdf") or source["model"], srdf=source.get("srdf"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MBMDataWarning)  # the set's known quirks (its README)
        fitted = fit_to_robot(mbm, robot, path.name)
    return next(p for p in mbm_problems(fitted, source, [scene]) if p.index == index), robot


def _within_margin(problem, margin: float) -> list[set]:
    """Per slot run of the collision term at the initial trajectory: the pairs (and pieces)
    closer than ``margin`` that its rows hold."""
    problem.evaluate(np.ravel(problem.x_init))
    block = next(b for b in problem.blocks if b.source == "collision")
    return [{_pair_key(c) for c in found if c.distance < margin}
            for found in block.last_contacts]


def test_the_benchmark_rows_hold_every_contact_within_the_margin_among_shelves():
    """Fetch, bookshelf_small #8, at its straight line: 13 links among the shelves, more
    contacts within the 3 cm margin per segment than 8 slots hold. The benchmark's default
    holds as many as slots without a limit do; 8 slots leave some out (the model then cannot
    see them)."""
    bench, robot = _fetch_problem("bookshelf_small", 8)
    margin = BenchSettings().dist_pen

    def held(**settings) -> list[set]:
        spec = problem_spec(bench, BenchSettings(**settings))
        return _within_margin(compile_problem(spec, robot), margin)

    every = held(max_contacts=1000)
    assert held() == every
    eight = held(max_contacts=8)
    assert all(a <= b for a, b in zip(eight, every, strict=True)) and eight != every
