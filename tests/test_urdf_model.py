"""The URDF planning-data cache: a cached model equals a fresh parse, a warm load imports neither
yourdfpy nor trimesh, and a corrupt, stale or failed cache entry never changes what is loaded."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yourdfpy

from casplan import data
from casplan.errors import RobotModelError
from casplan.model_files import load_urdf_model, locate_model
from casplan.robot import Robot
from casplan.urdf_model import UrdfModel, cache_file, from_yourdfpy, read_urdf

NAMES = ["pr2", "panda", "talos", "ur5"]
PANDA_URDF = data.robot_dir("panda") / "panda.urdf"


def _urdf_path(name: str) -> Path:
    return locate_model(name, None)[1]


def _assert_same(a: UrdfModel, b: UrdfModel) -> None:
    assert (a.name, a.links, a.mesh_uris) == (b.name, b.links, b.mesh_uris)
    assert [j.name for j in a.joints] == [j.name for j in b.joints]
    for ja, jb in zip(a.joints, b.joints, strict=True):
        assert (ja.type, ja.parent, ja.child, ja.mimic) == (jb.type, jb.parent, jb.child, jb.mimic)
        assert np.array_equal(ja.origin, jb.origin) and np.array_equal(ja.axis, jb.axis)
        assert (ja.lower, ja.upper) == (jb.lower, jb.upper)
    assert [(m.link, m.mass) for m in a.masses] == [(m.link, m.mass) for m in b.masses]
    assert all(np.array_equal(ma.com, mb.com) for ma, mb in zip(a.masses, b.masses, strict=True))
    assert a.collisions.keys() == b.collisions.keys()
    for link, elements in a.collisions.items():
        for ea, eb in zip(elements, b.collisions[link], strict=True):
            assert (ea.kind, ea.dims, ea.filename, ea.scale) == (eb.kind, eb.dims, eb.filename,
                                                                 eb.scale)
            assert np.array_equal(ea.origin, eb.origin)


@pytest.mark.parametrize("name", NAMES)
def test_the_cached_model_equals_a_fresh_parse(name: str, tmp_path: Path) -> None:
    path = _urdf_path(name)
    fresh = from_yourdfpy(load_urdf_model(path)[0])
    first = read_urdf(path, directory=tmp_path)  # parses and writes the cache
    assert cache_file(path.read_bytes(), tmp_path).is_file()
    second = read_urdf(path, directory=tmp_path)  # reads the cache
    _assert_same(first, fresh)
    _assert_same(second, fresh)


def test_the_model_keeps_every_collision_kind_and_mass() -> None:
    urdf = load_urdf_model(_urdf_path("pr2"))[0]
    model = from_yourdfpy(urdf)
    kinds = {e.kind for elements in model.collisions.values() for e in elements}
    assert {"box", "mesh"} <= kinds
    with_mass = [link.name for link in urdf.robot.links
                 if link.inertial is not None and (link.inertial.mass or 0.0) > 0.0]
    assert [m.link for m in model.masses] == with_mass
    n_collisions = sum(len(link.collisions) for link in urdf.robot.links)
    assert sum(len(e) for e in model.collisions.values()) == n_collisions


def test_a_warm_load_imports_neither_yourdfpy_nor_trimesh(tmp_path: Path) -> None:
    script = (
        "import sys, casplan\n"
        "from casplan.collision import link_shapes\n"
        f"robot = casplan.Robot.load({str(PANDA_URDF)!r})\n"
        "link_shapes(robot)\n"
        "print(sorted(m for m in ('yourdfpy', 'trimesh') if m in sys.modules))\n"
    )
    env = {"CASPLAN_CACHE_DIR": str(tmp_path), "PATH": "/usr/bin:/bin"}

    def run() -> str:
        done = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True,
                              text=True, timeout=300, check=True)
        return done.stdout.strip()

    assert run() == "['trimesh', 'yourdfpy']"  # the cold load parses (and builds the hulls)
    assert run() == "[]"


def test_a_corrupt_cache_file_is_parsed_again_and_replaced(tmp_path: Path) -> None:
    file = cache_file(PANDA_URDF.read_bytes(), tmp_path)
    file.parent.mkdir(parents=True)
    for junk in ["{not json", json.dumps({"format": 1, "links": 3}), json.dumps([1, 2])]:
        file.write_text(junk)
        model = read_urdf(PANDA_URDF, directory=tmp_path)
        _assert_same(model, from_yourdfpy(load_urdf_model(PANDA_URDF)[0]))
        assert json.loads(file.read_text())["format"] == 1  # rewritten


def test_an_edited_urdf_is_not_served_from_the_cache(tmp_path: Path) -> None:
    copy = tmp_path / "panda.urdf"
    text = PANDA_URDF.read_text()
    copy.write_text(text)
    assert read_urdf(copy, directory=tmp_path).name == "panda"
    copy.write_text(text.replace('<robot name="panda"', '<robot name="edited_panda"', 1))
    assert read_urdf(copy, directory=tmp_path).name == "edited_panda"


def test_a_failed_parse_is_not_cached(tmp_path: Path) -> None:
    bad = tmp_path / "bad.urdf"
    bad.write_text('<robot name="r"><link name="a"/><link name="b"/><joint name="j" '
                   'type="floating"><parent link="a"/><child link="b"/></joint></robot>')
    for _ in range(2):
        with pytest.raises(RobotModelError, match="joint 'j' has type 'floating'"):
            read_urdf(bad, directory=tmp_path)
    assert not cache_file(bad.read_bytes(), tmp_path).exists()
    with pytest.raises(RobotModelError, match=r"cannot read URDF .*missing\.urdf"):
        read_urdf(tmp_path / "missing.urdf", directory=tmp_path)


def test_robot_urdf_is_the_yourdfpy_model_on_demand() -> None:
    robot = Robot.load(PANDA_URDF)
    assert isinstance(robot.urdf, yourdfpy.URDF)
    assert robot.urdf is robot.urdf  # parsed once
    assert [link.name for link in robot.urdf.robot.links] == robot.link_names
