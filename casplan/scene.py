"""Scenes: named obstacles with world poses, read from ``casplan-scene-v1`` files or a spec.

A scene file (see ``casplan/data/scenes/trajopt/README.md``)::

    format: casplan-scene-v1
    name: table                       # ignored
    source: https://...               # ignored
    robot: {model: pr2, base_pose: {xyz: [0, 0, 0], wxyz: [1, 0, 0, 0]}}   # base_pose kept
    obstacles:
      - {name: table, type: box, size: [1.7, 1.1, 0.02],
         pose: {xyz: [1.1, 0.0, 0.635], wxyz: [1, 0, 0, 0]}}

Sizes are full edge lengths [m]; cylinders and capsules lie along their local z axis with the
full ``length`` [m]; quaternions are (w, x, y, z). Obstacle poses can change at any time through
:meth:`Scene.set_pose`; collision worlds subscribed to the scene follow without rebuilding.
"""

from __future__ import annotations

import inspect
import os
import weakref
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import ValidationError

from casplan.errors import CasplanError, SpecError, brief, did_you_mean
from casplan.spec import models
from casplan.spec.errors import spec_error_from
from casplan.spec.reader import read_document
from casplan.sym import check_transform, pose_matrix

SCENE_FORMAT = "casplan-scene-v1"
OBSTACLE_TYPES = tuple(models.OBSTACLE_FIELDS)
_TOP_KEYS = ("format", "name", "source", "robot", "obstacles")

SceneListener = Callable[[str, "Obstacle"], None]
"""``listener(event, obstacle)`` with event ``"add"``, ``"remove"`` or ``"pose"``."""


@dataclass(eq=False)
class Obstacle:
    """One obstacle.

    Attributes:
        name: Unique name in its scene.
        type: ``box``, ``sphere``, ``cylinder``, ``capsule``, ``mesh`` or ``point_cloud``.
        size: Box: full edge lengths (3,) [m].
        radius: Sphere, cylinder, capsule: radius [m].
        length: Cylinder, capsule: full length along the local z axis [m].
        file: Mesh: the mesh file.
        decomposition: Mesh: ``hull`` (one convex hull) or ``pieces`` (V-HACD convex pieces).
        cloud: Point cloud: a :class:`casplan.cloud.PointCloud` (depth image or N×3 points and
            the representation: boxes, mesh or convex pieces).
        T_world: World pose (4, 4).
        source: Where it was defined (a spec path such as ``scene.obstacles[2]``), for messages.
    """

    name: str
    type: str
    size: np.ndarray | None = None
    radius: float | None = None
    length: float | None = None
    file: Path | None = None
    decomposition: str = "hull"
    cloud: Any = None
    T_world: np.ndarray = field(default_factory=lambda: np.eye(4))
    source: str = ""

    def __post_init__(self) -> None:
        where = self.source or f"obstacle '{self.name}'"
        if self.type not in OBSTACLE_TYPES:
            raise SpecError(
                f"{where}.type",
                f"unknown obstacle type '{self.type}'"
                f"{did_you_mean(self.type, OBSTACLE_TYPES)}; "
                f"known: {', '.join(OBSTACLE_TYPES)}",
            )
        missing = [f for f in models.OBSTACLE_FIELDS[self.type] if getattr(self, f) is None]
        if missing:
            raise SpecError(f"{where}.{missing[0]}", f"a {self.type} needs {', '.join(missing)}")
        if self.size is not None:
            self.size = np.asarray(self.size, dtype=float).reshape(3)
            if not np.all(self.size > 0):
                raise SpecError(f"{where}.size", f"box size must be positive, got {self.size}")
        for key in ("radius", "length"):
            value = getattr(self, key)
            if value is not None and not float(value) > 0:
                raise SpecError(f"{where}.{key}", f"{key} must be positive, got {value}")
        if self.decomposition not in ("hull", "pieces"):
            raise SpecError(
                f"{where}.decomposition", f"expected 'hull' or 'pieces', got '{self.decomposition}'"
            )
        self.file = None if self.file is None else Path(self.file)
        self.T_world = check_transform(self.T_world, f"{where}.pose")

    @classmethod
    def from_model(cls, model: models.Obstacle, base_dir: Path, path: str) -> Obstacle:
        """An obstacle from its validated spec model; mesh paths are relative to ``base_dir``.

        Raises:
            SpecError: Missing or unreadable mesh file, a non-watertight mesh with ``pieces``,
                a zero quaternion (``<path>.file``, ``<path>.decomposition``, ``<path>.pose``).
        """
        try:
            T = pose_matrix(model.pose.xyz, model.pose.wxyz)
        except ValueError as err:
            raise SpecError(f"{path}.pose.wxyz", str(err)) from None
        file = None
        if model.file is not None:
            file = Path(os.path.expanduser(model.file))
            file = file if file.is_absolute() else Path(base_dir) / file
            _check_mesh_file(file, model.decomposition, path)
        cloud = None if model.cloud is None else _point_cloud(model.cloud, base_dir,
                                                               f"{path}.cloud")
        return cls(
            model.name,
            model.type,
            size=None if model.size is None else np.asarray(model.size, float),
            radius=model.radius,
            length=model.length,
            file=file,
            decomposition=model.decomposition,
            cloud=cloud,
            T_world=T,
            source=path,
        )


def _array_file(value: str, base_dir: Path, where: str) -> np.ndarray:
    """A ``.npy`` array file of a point-cloud obstacle (relative to ``base_dir``)."""
    file = Path(os.path.expanduser(value))
    file = file if file.is_absolute() else Path(base_dir) / file
    if not file.is_file():
        raise SpecError(where, f"array file not found: {file}")
    try:
        return np.load(file, allow_pickle=False)
    except (OSError, ValueError) as err:
        raise SpecError(where, f"cannot read {file} as a .npy array ({type(err).__name__})"
                        ) from None


def _point_cloud(model: models.CloudSpec, base_dir: Path, where: str) -> Any:
    """The :class:`casplan.cloud.PointCloud` of a spec's ``cloud`` section."""
    from casplan.cloud import PointCloud
    from casplan.cloud.camera import Intrinsics

    pose: Any = model.camera_pose
    if isinstance(pose, models.Pose):
        try:
            pose = pose_matrix(pose.xyz, pose.wxyz)
        except ValueError as err:
            raise SpecError(f"{where}.camera_pose.wxyz", str(err)) from None
    intrinsics = None if model.intrinsics is None else Intrinsics(**dict(model.intrinsics))
    depth = None if model.depth is None else _array_file(model.depth, base_dir,
                                                         f"{where}.depth")
    points = None if model.points is None else _array_file(model.points, base_dir,
                                                           f"{where}.points")
    settings = model.model_dump(exclude={"depth", "points", "intrinsics", "camera_pose"})
    return PointCloud(depth=depth, intrinsics=intrinsics, camera_pose=pose, points=points,
                      source=where, **settings)


def _check_mesh_file(file: Path, decomposition: str, path: str) -> None:
    """A mesh file exists, and is watertight when ``pieces`` are asked for."""
    if not file.is_file():
        raise SpecError(f"{path}.file", f"mesh file not found: {file}")
    if decomposition != "pieces":
        return
    import trimesh

    try:
        mesh = trimesh.load(str(file), force="mesh")
    except Exception as err:  # trimesh raises many types on unreadable files
        # its message may quote the file: name the exception type only
        raise SpecError(
            f"{path}.file", f"cannot read mesh file {file} ({type(err).__name__})"
        ) from err
    if not getattr(mesh, "is_watertight", False):
        raise SpecError(
            f"{path}.decomposition",
            f"mesh file {file} is not watertight, so it "
            "cannot be decomposed into convex pieces; use decomposition: hull",
        )


class Scene:
    """Named obstacles with world poses.

    Attributes:
        obstacles: The obstacles, in insertion order (change them through :meth:`add`,
            :meth:`remove` and :meth:`set_pose`).
        robot_base_pose: The scene file's ``robot.base_pose`` (4, 4), or None when absent.
        name: The scene file's ``name`` ("" when none).
    """

    def __init__(
        self,
        obstacles: list[Obstacle] | None = None,
        robot_base_pose: np.ndarray | None = None,
        name: str = "",
    ) -> None:
        self.obstacles: list[Obstacle] = []
        self._by_name: dict[str, Obstacle] = {}
        self._listeners: list[weakref.ref | Callable[[], Any]] = []
        self.robot_base_pose = robot_base_pose
        self.name = name
        for obstacle in obstacles or []:
            self.add(obstacle)

    def __len__(self) -> int:
        return len(self.obstacles)

    def __iter__(self) -> Iterator[Obstacle]:
        return iter(list(self.obstacles))

    def __contains__(self, name: object) -> bool:
        return name in self._by_name

    def __getitem__(self, name: str) -> Obstacle:
        if name not in self._by_name:
            raise CasplanError(
                f"unknown obstacle '{name}'{did_you_mean(name, self.names)}; "
                f"the scene has: {', '.join(self.names) or 'none'}"
            )
        return self._by_name[name]

    def __repr__(self) -> str:
        return f"Scene({self.name!r}, {len(self)} obstacles)"

    @property
    def names(self) -> list[str]:
        """Obstacle names, in order."""
        return [o.name for o in self.obstacles]

    def add(self, obstacle: Obstacle, path: str = "") -> None:
        """Add an obstacle.

        Raises:
            SpecError: If its name is taken (at ``path``, default the obstacle's source).
        """
        if obstacle.name in self._by_name:
            where = path or (f"{obstacle.source}.name" if obstacle.source else "scene")
            raise SpecError(where, f"duplicate obstacle name '{obstacle.name}'")
        self.obstacles.append(obstacle)
        self._by_name[obstacle.name] = obstacle
        self._notify("add", obstacle)

    def remove(self, name: str) -> Obstacle:
        """Remove and return the obstacle ``name``."""
        obstacle = self[name]
        self.obstacles.remove(obstacle)
        del self._by_name[name]
        self._notify("remove", obstacle)
        return obstacle

    def set_pose(self, name: str, T_world: Any) -> None:
        """Move obstacle ``name`` to the world pose ``T_world`` (4, 4); subscribers follow."""
        obstacle = self[name]
        obstacle.T_world = check_transform(T_world, f"obstacle '{name}' pose")
        self._notify("pose", obstacle)

    def subscribe(self, listener: SceneListener) -> None:
        """Call ``listener(event, obstacle)`` on add, remove and pose changes.

        Bound methods are held weakly, so a discarded subscriber stops listening.
        """
        if inspect.ismethod(listener):
            self._listeners.append(weakref.WeakMethod(listener))
        else:
            self._listeners.append(lambda: listener)

    def _notify(self, event: str, obstacle: Obstacle) -> None:
        alive = []
        for ref in self._listeners:
            listener = ref()
            if listener is not None:
                listener(event, obstacle)
                alive.append(ref)
        self._listeners = alive

    @classmethod
    def load(cls, path: str | os.PathLike, origin: str = "") -> Scene:
        """Read a ``casplan-scene-v1`` YAML file; mesh paths are relative to its folder.

        The file is read by :func:`casplan.spec.reader.read_document` (size, depth and alias
        limits, plain data, no duplicate keys). Until its ``format`` says it is a scene file,
        no error quotes it: a wrong path (``scene.file: /etc/shadow``) says which kind of file
        was expected, never what the file holds.

        Args:
            path: The scene file.
            origin: Where the path came from (``"scene.file"``): the error path of problems
                with the file as a whole; default the file itself.

        Raises:
            SpecError: With a path such as ``"<file>: obstacles[3].size"``.
        """
        file = Path(os.path.expanduser(path))
        where = origin or str(file)
        data = read_document(file, "scene file", where=where, prefix=str(file))
        _check_scene_document(data, file, origin)
        return cls._from_data(data, str(file), file.resolve().parent)

    @classmethod
    def _from_data(cls, data: dict, where: str, base_dir: Path) -> Scene:
        """A scene from a scene-file mapping whose format is checked (``where`` prefixes
        error paths)."""
        for key in data:
            if key not in _TOP_KEYS:
                raise SpecError(
                    where,
                    f"unknown key {brief(str(key), 40)}{did_you_mean(str(key), _TOP_KEYS)}"
                    f"; allowed: {', '.join(_TOP_KEYS)}",
                )
        entries = data.get("obstacles") or []
        if not isinstance(entries, list):
            raise SpecError(f"{where}: obstacles", "expected a list of obstacles")
        scene = cls(
            robot_base_pose=_robot_base_pose(data.get("robot"), where),
            name=str(data.get("name") or ""),
        )
        for i, entry in enumerate(entries):
            prefix = f"{where}: obstacles[{i}]"
            try:
                model = models.Obstacle.model_validate(entry)
            except ValidationError as err:
                raise spec_error_from(err, models.Obstacle, prefix=prefix) from None
            scene.add(Obstacle.from_model(model, base_dir, prefix), path=f"{prefix}.name")
        return scene

    @classmethod
    def from_spec(cls, section: models.SceneSpec | None, base_dir: str | os.PathLike) -> Scene:
        """The scene of a spec's ``scene`` section: its ``file`` plus inline ``obstacles``.

        Args:
            section: The validated section, or None for an empty scene.
            base_dir: The spec file's folder; ``file`` and mesh paths are relative to it
                (``file`` may also name a packaged scene, see :func:`scene_file_path`).

        Raises:
            SpecError: ``scene.file`` (missing file), ``scene.obstacles[2].name`` (duplicate),
                or the scene file's own paths.
        """
        base = Path(base_dir)
        if section is None:
            return cls()
        scene = cls()
        if section.file is not None:
            scene = cls.load(scene_file_path(section.file, base), origin="scene.file")
        for i, model in enumerate(section.obstacles):
            path = f"scene.obstacles[{i}]"
            scene.add(Obstacle.from_model(model, base, path), path=f"{path}.name")
        return scene


def scene_file_path(value: str, base_dir: str | os.PathLike) -> Path:
    """The file a spec's ``scene.file`` names: for a bare name without suffix or folder
    (``table``), the scene of that name casplan ships (:func:`casplan.data.scene_file`);
    otherwise a path, relative to ``base_dir`` (the spec's folder) or absolute.

    Raises:
        SpecError: ``scene.file``: an unknown packaged name (the message lists them), or no
            file at the path.
    """
    from casplan import data

    if Path(value).name == value and not Path(value).suffix:
        try:
            return data.scene_file(value)
        except CasplanError as err:
            raise SpecError("scene.file", f"{err}; a scene file is named with its suffix "
                            "(table.yaml)") from None
    file = Path(os.path.expanduser(value))
    file = file if file.is_absolute() else Path(base_dir) / file
    if file.is_file() or file.exists():
        return file
    raise SpecError("scene.file", f"scene file not found: {file}")


def _check_scene_document(data: Any, file: Path, origin: str) -> None:
    """A scene file's data is a mapping whose ``format`` is ``casplan-scene-v1``.

    The found format is shown only when it is a ``casplan-…`` name (a version mismatch); any
    other content of a file that is not a scene file stays unquoted.
    """
    expected = f"a {SCENE_FORMAT} YAML mapping (format: {SCENE_FORMAT}, obstacles: [...])"
    if not isinstance(data, dict):
        kind = "empty" if data is None else f"a {type(data).__name__}, not a mapping"
        raise SpecError(origin or str(file), f"{file} is not a scene file: it is {kind}; "
                        f"expected {expected}")
    found = data.get("format")
    if found == SCENE_FORMAT:
        return
    if isinstance(found, str) and found.startswith("casplan-") and len(found) <= 40:
        shown = f"got {found!r}"
    else:
        shown = "it has no format key" if found is None else "its format is something else"
    raise SpecError(
        origin or f"{file}: format",
        f"{file} is not a {SCENE_FORMAT} file: expected '{SCENE_FORMAT}', {shown}",
    )


def _robot_base_pose(robot: Any, where: str) -> np.ndarray | None:
    """The ``robot.base_pose`` of a scene file as a 4x4 matrix, or None."""
    if robot is None:
        return None
    if not isinstance(robot, dict):
        raise SpecError(f"{where}: robot", "expected a mapping {model, base_pose}")
    if robot.get("base_pose") is None:
        return None
    try:
        pose = models.Pose.model_validate(robot["base_pose"])
    except ValidationError as err:
        raise spec_error_from(err, models.Pose, prefix=f"{where}: robot.base_pose") from None
    try:
        return pose_matrix(pose.xyz, pose.wxyz)
    except ValueError as err:
        raise SpecError(f"{where}: robot.base_pose.wxyz", str(err)) from None
