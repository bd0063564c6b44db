"""casplan's own data: found as package data, complete, named in errors; nothing reads a data
folder outside the repository; the README's collision snippet runs on a shipped scene."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
import yaml

import casplan
from casplan import data
from casplan.errors import DataNotFoundError, RobotModelError

from .conftest import EXAMPLES, JOINT_START, ROOT, SPECS, TUTORIAL_REQUEST

OUTSIDE = re.compile(r"(\.\./|/work/)shared\b|[\"']shared[\"']")
"""A path into the data folder beside the checkout: ``<up>/shared``, or a ``"shared"`` path part."""
THIS = Path(__file__).resolve()


def _sources() -> list:
    files = [*(ROOT / "casplan").rglob("*.py"), *(ROOT / "tests").rglob("*.py"),
             *EXAMPLES.rglob("*.py"), *SPECS.rglob("*.*"), ROOT / ".ci" / "run"]
    return [f for f in files if f.is_file() and f != THIS]  # this file shows such paths


def test_nothing_reads_a_data_folder_outside_the_repository():
    offenders = [f"{f.relative_to(ROOT)}:{n}: {line.strip()}"
                 for f in _sources()
                 for n, line in enumerate(f.read_text().splitlines(), 1) if OUTSIDE.search(line)]
    assert len(_sources()) > 50
    assert offenders == []


def test_the_pattern_finds_such_paths():
    up = ".."
    for line in (f'SHARED = "{up}/shared/bench"', 'ROOT.parent / "shared" / "bench"',
                 "Path('/work/shared')"):
        assert OUTSIDE.search(line), line
    assert not OUTSIDE.search('problem.shared["collision_world"]')


def test_every_shipped_set_robot_and_scene_is_there():
    assert data.mbm_sets() == ["fetch", "panda", "ur5"]
    for name in data.mbm_sets():
        assert data.mbm_file(name).stat().st_size > 100_000
        robot = casplan.Robot.load(data.robot_urdf(name))
        assert robot.srdf_path == data.robot_dir(name) / f"{name}.srdf"
        assert robot.disabled_collision_pairs
    assert data.scene_names() == ["bookshelves", "kitchen", "kitchen_counter", "table",
                                  "tabletop"]
    online = data.data_path("scenes/tesseract_online_planning/urdf/online_planning_example.urdf")
    assert online.is_file()


def test_each_source_has_its_licence_beside_it():
    root = data.data_root()
    for folder, licences in {
        "mbm": ["LICENSE-motion_bench_maker-BSD-3.txt", "LICENSE-vamp-Apache-2.0.txt"],
        "robots": ["LICENSE-robowflex_resources-MIT.txt", "LICENSE-vamp-Apache-2.0.txt"],
        "scenes/trajopt": ["LICENSE-trajopt-BSD-2.txt"],
        "scenes/tesseract_online_planning": ["LICENSE-Apache-2.0"],
    }.items():
        for name in licences:
            assert (root / folder / name).stat().st_size > 1000, f"{folder}/{name}"
    assert "BSD 3-Clause" in (ROOT / "LICENSE").read_text()


def test_missing_data_names_what_is_missing():
    with pytest.raises(DataNotFoundError, match=r"no robot model named 'pandas'.*'panda'"):
        data.robot_dir("pandas")
    with pytest.raises(DataNotFoundError, match=r"no ur5_colvis\.urdf; it has: ur5\.urdf"):
        data.robot_urdf("ur5", "_colvis")
    with pytest.raises(DataNotFoundError, match=r"'mbm/nope\.json' not found in .*casplan/data"):
        data.data_path("mbm/nope.json")
    with pytest.raises(DataNotFoundError, match="no MotionBenchMaker set named 'pr2'"):
        data.mbm_file("pr2")


def test_scene_file_names_a_shipped_scene_or_a_file(tmp_path, pr2):
    """A bare name is a scene casplan ships; a name with its suffix is a file beside the spec."""
    spec = {**TUTORIAL_REQUEST, "scene": {"file": "tabletop"}}
    (tmp_path / "tabletop.yaml").write_text(
        "format: casplan-scene-v1\nobstacles:\n"
        "  - {name: mine, type: sphere, radius: 0.1, pose: {xyz: [2, 0, 0]}}\n")
    path = tmp_path / "spec.yaml"
    path.write_text(yaml.safe_dump(spec))
    (slab,) = casplan.compile(path, pr2).scene
    np.testing.assert_allclose(slab.T_world[:3, 3], [0.7, 0, 0.7])  # the shipped slab
    path.write_text(yaml.safe_dump({**spec, "scene": {"file": "tabletop.yaml"}}))
    assert [o.name for o in casplan.compile(path, pr2).scene] == ["mine"]
    with pytest.raises(casplan.SpecError, match=r"scene\.file: .*tabeltop.*table\.yaml"):
        casplan.compile({**spec, "scene": {"file": "tabeltop"}}, pr2)


def _readme_collision_snippet() -> dict:
    text = (ROOT / "README.md").read_text()
    section = text[text.index("## Collision"):]
    return yaml.safe_load(section[section.index("```yaml") + 7:section.index("```\n")])


def test_the_readme_collision_snippet_solves_on_the_shipped_table():
    snippet = _readme_collision_snippet()
    assert snippet["scene"]["file"] == "table"
    spec = {**TUTORIAL_REQUEST, **snippet,
            "robot": {"model": "pr2", "joint_values": {"torso_lift_joint": 0.3},
                      "start": JOINT_START},
            "costs": [*TUTORIAL_REQUEST["costs"], *snippet["costs"]]}
    problem = casplan.compile(spec)
    assert [o.name for o in problem.scene] == ["table", "post"]
    result = casplan.solve(problem)
    assert result.success, result.safety
    np.testing.assert_allclose(result.trajectory[-1], spec["init_info"]["endpoint"], atol=1e-3)


def test_the_installed_models_name_their_extra(monkeypatch):
    import casplan.model_files as robot_module

    monkeypatch.setattr(robot_module.importlib.util, "find_spec", lambda name: None)
    monkeypatch.setattr(robot_module.sysconfig, "get_paths", lambda: {"purelib": "/nonexistent"})
    with pytest.raises(RobotModelError, match=r'pip install "casplan\[models\]"'):
        casplan.Robot.load("pr2")
    with pytest.raises(RobotModelError, match=r"no URDF file at nope\.urdf"):
        casplan.Robot.load("nope.urdf")
    assert casplan.Robot.load(data.robot_urdf("panda")).name == "panda"  # needs no ERD
