"""The data casplan ships, as package data found with :mod:`importlib.resources`.

Layout (``README.md`` in this folder says where each part came from and under which licence)::

    mbm/mbm_<robot>_dev.json           MotionBenchMaker problem sets (panda, ur5, fetch)
    robots/<robot>/<robot>.urdf        the models those sets were made with (+ .srdf, meshes)
    scenes/trajopt/<name>.yaml         TrajOpt's test scenes (casplan-scene-v1)
    scenes/tesseract_online_planning/  tesseract's online-planning scene (URDF, SRDF, meshes)

Every function returns an existing path or raises :class:`~casplan.errors.DataNotFoundError`
naming what is missing and what there is.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from casplan.errors import DataNotFoundError, did_you_mean

__all__ = ["data_path", "data_root", "mbm_file", "mbm_sets", "robot_dir", "robot_names",
           "robot_urdf", "scene_file", "scene_names"]


def data_root() -> Path:
    """The folder of casplan's data (``casplan/data`` of the installed package).

    Raises:
        DataNotFoundError: casplan is imported from an archive, not from files.
    """
    root = resources.files(__name__)
    if not isinstance(root, Path):
        raise DataNotFoundError(f"casplan's data must be installed as files; found {root!r}")
    return root


def data_path(relative: str) -> Path:
    """The packaged file or folder ``relative`` (e.g. ``"mbm/mbm_panda_dev.json"``).

    Raises:
        DataNotFoundError: Nothing at that path (the message names it and the data folder).
    """
    path = data_root() / relative
    if not path.exists():
        raise DataNotFoundError(f"casplan data '{relative}' not found in {data_root()} "
                                "(a broken installation? reinstall casplan)")
    return path


def _names(folder: str, suffix: str) -> list[str]:
    root = data_root() / folder
    items = root.glob(f"*{suffix}") if suffix else (p for p in root.iterdir() if p.is_dir())
    return sorted(p.name.removesuffix(suffix) for p in items)


def _lookup(kind: str, name: str, relative: str, choices: list[str]) -> Path:
    if name not in choices:
        raise DataNotFoundError(f"casplan ships no {kind} named '{name}'"
                                f"{did_you_mean(name, choices)}; it ships: {', '.join(choices)}")
    return data_path(relative)


def robot_names() -> list[str]:
    """The robots whose models casplan ships (``robots/<name>/``)."""
    return _names("robots", "")


def robot_dir(name: str) -> Path:
    """The folder of a packaged robot model: ``robots/<name>/``."""
    return _lookup("robot model", name, f"robots/{name}", robot_names())


def robot_urdf(name: str, variant: str = "") -> Path:
    """A packaged robot's URDF, ``robots/<name>/<name><variant>.urdf``.

    Args:
        name: ``panda``, ``ur5`` or ``fetch``.
        variant: ``""``, ``"_spherized"``, ``"_colvis"``, ``"_spherized_colvis"`` (where present).
    """
    path = robot_dir(name) / f"{name}{variant}.urdf"
    if not path.is_file():
        there = ", ".join(sorted(p.name for p in path.parent.glob("*.urdf")))
        raise DataNotFoundError(f"casplan's {name} model has no {path.name}; it has: {there}")
    return path


def mbm_sets() -> list[str]:
    """The robots of the packaged MotionBenchMaker sets (``mbm/mbm_<robot>_dev.json``)."""
    return [n.removeprefix("mbm_").removesuffix("_dev") for n in _names("mbm", "_dev.json")]


def mbm_file(robot: str) -> Path:
    """A packaged MotionBenchMaker problem set: ``mbm/mbm_<robot>_dev.json``."""
    return _lookup("MotionBenchMaker set", robot, f"mbm/mbm_{robot}_dev.json", mbm_sets())


def scene_names() -> list[str]:
    """The packaged TrajOpt scenes (``scenes/trajopt/<name>.yaml``)."""
    return _names("scenes/trajopt", ".yaml")


def scene_file(name: str) -> Path:
    """A packaged TrajOpt scene: ``scenes/trajopt/<name>.yaml`` (``table``, ``tabletop`` …)."""
    return _lookup("scene", name, f"scenes/trajopt/{name}.yaml", scene_names())
