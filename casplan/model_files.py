"""Where robot models come from: example-robot-data's folder, short names, ``package://`` URIs.

:func:`load_urdf_model` reads a URDF with yourdfpy (no meshes) and a :class:`PackageResolver`
that maps its mesh URIs to files; :data:`KNOWN_ROBOTS` names the installed models.
"""

from __future__ import annotations

import contextlib
import importlib.util
import os
import sysconfig
from pathlib import Path
from typing import TYPE_CHECKING

from casplan.errors import RobotModelError, did_you_mean

if TYPE_CHECKING:
    import yourdfpy

KNOWN_ROBOTS: dict[str, tuple[str, str]] = {
    "pr2": ("pr2_description/urdf/pr2.urdf", "pr2_description/srdf/pr2.srdf"),
    "panda": ("panda_description/urdf/panda.urdf", "panda_description/srdf/panda.srdf"),
    "talos": ("talos_data/robots/talos_reduced.urdf", "talos_data/srdf/talos.srdf"),
    "ur5": ("ur_description/urdf/ur5_robot.urdf", "ur_description/srdf/ur5.srdf"),
}
"""Short names → (URDF, SRDF) paths relative to example-robot-data's ``robots`` folder."""


def erd_robots_dir() -> Path:
    """example-robot-data's ``robots`` folder: ``<site-packages>/cmeel.prefix/share/...``."""
    candidates = []
    spec = importlib.util.find_spec("cmeel")
    if spec is not None and spec.origin is not None:
        candidates.append(Path(spec.origin).resolve().parent.parent)
    candidates.append(Path(sysconfig.get_paths()["purelib"]))
    for site in candidates:
        folder = site / "cmeel.prefix" / "share" / "example-robot-data" / "robots"
        if folder.is_dir():
            return folder
    raise RobotModelError(
        f"example-robot-data, the source of the models {', '.join(KNOWN_ROBOTS)}, is not "
        'installed: pip install "casplan[models]"'
    )


class PackageResolver:
    """yourdfpy filename handler: maps ``package://`` and relative URIs to files.

    ``package://example-robot-data/robots/<rest>`` → ERD's robots folder; ``package://<pkg>/<rest>``
    → a folder named ``<pkg>`` found upward from the URDF's folder (itself or a child of an
    ancestor), or in ERD's robots folder. Unresolvable URIs are returned unchanged and recorded
    in :attr:`unresolved`.
    """

    def __init__(self, urdf_dir: Path) -> None:
        self.urdf_dir = urdf_dir
        self.unresolved: list[str] = []
        self._found: dict[str, str | None] = {}  # URI → file, resolved once per model

    def _package_roots(self, pkg: str) -> list[Path]:
        roots = []
        for folder in (self.urdf_dir, *self.urdf_dir.parents):
            roots += [folder] if folder.name == pkg else []
            roots += [folder / pkg] if (folder / pkg).is_dir() else []
        with contextlib.suppress(RobotModelError):
            roots.append(erd_robots_dir() / pkg)
        return roots

    def resolve(self, fname: str) -> str | None:
        """The existing file a URI names, or None (remembered: a model resolves each URI once)."""
        if fname not in self._found:
            self._found[fname] = self._search(fname)
        return self._found[fname]

    def _search(self, fname: str) -> str | None:
        if fname.startswith("package://"):
            pkg, _, rest = fname[len("package://") :].partition("/")
            if pkg == "example-robot-data" and rest.startswith("robots/"):
                candidates = [erd_robots_dir() / rest[len("robots/") :]]
            else:
                candidates = [root / rest for root in self._package_roots(pkg)]
        else:
            path = Path(fname.removeprefix("file://"))
            candidates = [path if path.is_absolute() else self.urdf_dir / path]
        return next((str(c) for c in candidates if c.is_file()), None)

    def __call__(self, fname: str) -> str:
        found = self.resolve(fname)
        if found is None:
            if fname not in self.unresolved:
                self.unresolved.append(fname)
            return fname
        return found


def locate_model(
    name_or_path: str | os.PathLike, srdf: str | os.PathLike | None
) -> tuple[str | None, Path, Path | None]:
    """(name or None, URDF path, SRDF path or None) for a short name or a URDF path."""
    key = os.fspath(name_or_path)
    if key.lower() in KNOWN_ROBOTS:  # short names, in any case
        key = key.lower()
        urdf_rel, srdf_rel = KNOWN_ROBOTS[key]
        robots = erd_robots_dir()
        srdf_path = Path(srdf) if srdf is not None else robots / srdf_rel
        return key, robots / urdf_rel, srdf_path
    path = Path(key).expanduser()
    if path.is_dir():
        raise RobotModelError(f"{path} is a folder; give a URDF file or a known robot name")
    if path.is_file() and path.suffix.lower() not in (".urdf", ".xml"):
        raise RobotModelError(f"{path} is a {path.suffix or 'suffix-less'} file; give a .urdf file")
    if not path.is_file() and not path.is_absolute():
        with contextlib.suppress(RobotModelError):  # an ERD-relative path needs ERD
            path = erd_robots_dir() / path if (erd_robots_dir() / path).is_file() else path
    if not path.is_file():
        if not isinstance(name_or_path, str) or path.suffix or os.sep in key:  # a path
            raise RobotModelError(f"URDF file not found: no URDF file at {path}")
        known = ", ".join(KNOWN_ROBOTS)
        raise RobotModelError(
            f"unknown robot {key[:60]!r}{did_you_mean(key, list(KNOWN_ROBOTS))}: not a known "
            f"name ({known}) and no URDF file at {path}"
        )
    if srdf is not None:
        return None, path, Path(srdf)
    beside = [path.with_suffix(".srdf"), path.parent.parent / "srdf" / f"{path.stem}.srdf"]
    return None, path, next((p for p in beside if p.is_file()), None)


def load_urdf_model(path: Path, what: str = "URDF") -> tuple[yourdfpy.URDF, PackageResolver]:
    """The yourdfpy model of a URDF (no meshes loaded) and its ``package://`` resolver.

    Raises:
        RobotModelError: A file yourdfpy cannot read (named with ``what``).
    """
    import yourdfpy  # trimesh comes with it: imported only when a URDF is parsed

    resolver = PackageResolver(Path(path).parent)
    try:
        model = yourdfpy.URDF.load(
            str(path),
            build_scene_graph=False,
            load_meshes=False,
            build_collision_scene_graph=False,
            load_collision_meshes=False,
            filename_handler=resolver,
        )
    except Exception as err:  # yourdfpy raises many types on malformed XML
        raise RobotModelError(f"cannot load {what} {path}: {err}") from err
    return model, resolver
