"""Robot models: URDF/SRDF loading, DOF groups, limits and the current joint state.

A robot's DOFs are its movable, non-mimic URDF joints plus the three DOFs of a virtual planar base
(``base_x`` [m], ``base_y`` [m], ``base_yaw`` [rad]) that places the URDF root in the world.
Symbolic forward kinematics lives in :mod:`casplan.kinematics`.
"""

from __future__ import annotations

import contextlib
import importlib.util
import math
import os
import sysconfig
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import yourdfpy

from casplan.errors import RobotModelError, did_you_mean
from casplan.kinematics import Kinematics, KinematicTree, PlanarBase

KNOWN_ROBOTS: dict[str, tuple[str, str]] = {
    "pr2": ("pr2_description/urdf/pr2.urdf", "pr2_description/srdf/pr2.srdf"),
    "panda": ("panda_description/urdf/panda.urdf", "panda_description/srdf/panda.srdf"),
    "talos": ("talos_data/robots/talos_reduced.urdf", "talos_data/srdf/talos.srdf"),
    "ur5": ("ur_description/urdf/ur5_robot.urdf", "ur_description/srdf/ur5.srdf"),
}
"""Short names → (URDF, SRDF) paths relative to example-robot-data's ``robots`` folder."""

_ARM = (
    "shoulder_pan",
    "shoulder_lift",
    "upper_arm_roll",
    "elbow_flex",
    "forearm_roll",
    "wrist_flex",
    "wrist_roll",
)
BUILTIN_GROUPS: dict[str, list[str]] = {
    "rightarm": [f"r_{j}_joint" for j in _ARM],
    "leftarm": [f"l_{j}_joint" for j in _ARM],
    "torso": ["torso_lift_joint"],
    "arm": [f"panda_joint{i}" for i in range(1, 8)],
}
"""TrajOpt's group names; each is added when all its joints exist and the SRDF lacks the name."""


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
    raise RobotModelError("example-robot-data is not installed (pip install example-robot-data)")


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

    def _package_roots(self, pkg: str) -> list[Path]:
        roots = []
        for folder in (self.urdf_dir, *self.urdf_dir.parents):
            roots += [folder] if folder.name == pkg else []
            roots += [folder / pkg] if (folder / pkg).is_dir() else []
        with contextlib.suppress(RobotModelError):
            roots.append(erd_robots_dir() / pkg)
        return roots

    def resolve(self, fname: str) -> str | None:
        """The existing file a URI names, or None."""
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


def _mesh_uris(urdf: yourdfpy.URDF) -> list[str]:
    """Every mesh filename of the URDF's visuals and collisions."""
    geoms = [g.geometry for link in urdf.robot.links for g in [*link.visuals, *link.collisions]]
    return [g.mesh.filename for g in geoms if g is not None and g.mesh and g.mesh.filename]


def _locate(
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
    if not path.is_file() and not path.is_absolute() and (erd_robots_dir() / path).is_file():
        path = erd_robots_dir() / path
    if path.is_dir():
        raise RobotModelError(f"{path} is a folder; give a URDF file or a known robot name")
    if path.is_file() and path.suffix.lower() not in (".urdf", ".xml"):
        raise RobotModelError(f"{path} is a {path.suffix or 'suffix-less'} file; give a .urdf file")
    if not path.is_file():
        known = ", ".join(KNOWN_ROBOTS)
        if not isinstance(name_or_path, str) or path.suffix or os.sep in key:  # a path
            raise RobotModelError(f"URDF file not found: no URDF file at {path}")
        raise RobotModelError(
            f"unknown robot {key[:60]!r}{did_you_mean(key, list(KNOWN_ROBOTS))}: not a known "
            f"name ({known}) and no URDF file at {path}"
        )
    if srdf is not None:
        return None, path, Path(srdf)
    beside = [path.with_suffix(".srdf"), path.parent.parent / "srdf" / f"{path.stem}.srdf"]
    return None, path, next((p for p in beside if p.is_file()), None)


def order_dofs(dofs: Sequence[str], base_dofs: Sequence[str]) -> list[str]:
    """Joint DOFs in the given order, then the base DOFs present (canonical order), no repeats."""
    joints = list(dict.fromkeys(d for d in dofs if d not in base_dofs))
    return joints + [d for d in base_dofs if d in dofs]


class _SrdfGroups:
    """Expands SRDF ``<group>`` elements into DOF lists (``<link>`` entries are ignored)."""

    def __init__(self, root: ET.Element, tree: KinematicTree, base: PlanarBase) -> None:
        self.tree = tree
        self.base = base
        self.elements = {g.get("name", ""): g for g in root.findall("group")}
        self.planar = {
            v.get("name") for v in root.findall("virtual_joint") if v.get("type") == "planar"
        }
        self.groups: dict[str, list[str]] = {}

    def _joint(self, name: str) -> list[str]:
        if name in self.planar:
            return list(self.base.dofs)
        joint = self.tree.joints.get(name)
        return [name] if joint is not None and joint.movable and joint.mimic is None else []

    def _chain(self, group: str, base: str, tip: str) -> list[str]:
        try:
            path = self.tree.path(tip, base)
        except RobotModelError as err:
            raise RobotModelError(f"SRDF group '{group}': chain {base} → {tip}: {err}") from err
        return [j.name for j in path if j.movable and j.mimic is None]

    def expand(self, name: str, stack: tuple[str, ...] = ()) -> list[str]:
        """DOFs of group ``name`` (joint DOFs in listed order, base DOFs last)."""
        if name in self.groups:
            return self.groups[name]
        if name in stack or name not in self.elements:
            why = "cyclic reference" if name in stack else "undefined group"
            raise RobotModelError(f"SRDF group '{name}': {why} (via {' → '.join(stack)})")
        dofs: list[str] = []
        for entry in self.elements[name]:
            ref = entry.get("name", "")
            if entry.tag == "joint":
                dofs += self._joint(ref)
            elif entry.tag == "chain":
                dofs += self._chain(name, entry.get("base_link", ""), entry.get("tip_link", ""))
            elif entry.tag == "group":
                dofs += self.expand(ref, (*stack, name))
        self.groups[name] = order_dofs(dofs, self.base.dofs)
        return self.groups[name]


def _named_states(root: ET.Element) -> dict[str, dict[str, float]]:
    """SRDF ``<group_state>`` postures; multi-valued (floating) joints are skipped."""
    states: dict[str, dict[str, float]] = {}
    for state in root.findall("group_state"):
        values = states.setdefault(state.get("name", ""), {})
        for joint in state.findall("joint"):
            parts = joint.get("value", "").split()
            if len(parts) == 1:
                values[joint.get("name", "")] = float(parts[0])
    return states


def _disabled_pairs(root: ET.Element) -> set[frozenset[str]]:
    """SRDF ``<disable_collisions link1 link2>`` pairs."""
    return {
        frozenset((d.get("link1", ""), d.get("link2", "")))
        for d in root.findall("disable_collisions")
    }


def load_urdf_model(path: Path, what: str = "URDF") -> tuple[yourdfpy.URDF, PackageResolver]:
    """The yourdfpy model of a URDF (no meshes loaded) and its ``package://`` resolver.

    Raises:
        RobotModelError: A file yourdfpy cannot read (named with ``what``).
    """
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


class Robot:
    """A robot model with groups, limits and a current state (joint values and base pose).

    Attributes:
        name: The short name ("pr2") or the URDF's robot name.
        urdf_path: The URDF file.
        srdf_path: The SRDF file, or None.
        urdf: The yourdfpy model (no scene graph, no meshes); its filename handler resolves
            ``package://`` URIs.
        filename_handler: That handler (:class:`PackageResolver`).
        unresolved_uris: Mesh URIs of the URDF that resolve to no file.
        tree: The kinematic tree.
        base: The virtual base (planar: base_x [m], base_y [m], base_yaw [rad]).
        root_link: The URDF root link.
        link_names: All links, URDF order.
        joint_names: The movable, non-mimic joints (revolute, continuous, prismatic), URDF order.
        mimic_joints: Mimic joint → its master joint.
        dof_names: ``joint_names`` followed by the base DOFs.
        groups: Named DOF groups: SRDF groups, TrajOpt's built-ins and ``base``.
        disabled_collision_pairs: SRDF ``disable_collisions`` link pairs.
        named_states: SRDF ``group_state`` postures: name → {joint: value}.
    """

    def __init__(
        self,
        urdf: yourdfpy.URDF,
        urdf_path: Path,
        srdf_path: Path | None = None,
        name: str | None = None,
        resolver: PackageResolver | None = None,
    ) -> None:
        self.urdf, self.urdf_path, self.srdf_path = urdf, Path(urdf_path), srdf_path
        self.name = name or urdf.robot.name
        self.filename_handler = resolver or PackageResolver(self.urdf_path.parent)
        for uri in _mesh_uris(urdf):
            self.filename_handler(uri)
        self.unresolved_uris = self.filename_handler.unresolved
        self.tree = KinematicTree.from_urdf(urdf)
        self.base = PlanarBase()
        self.root_link, self.link_names = self.tree.root, list(self.tree.links)
        joints = self.tree.joints.values()
        self.joint_names = [j.name for j in joints if j.movable and j.mimic is None]
        self.mimic_joints = {j.name: j.mimic[0] for j in joints if j.mimic is not None}
        self.dof_names = [*self.joint_names, *self.base.dofs]
        self._values = {d: 0.0 for d in self.dof_names}
        for j in joints:
            if j.name in self._values:
                self._values[j.name] = float(np.clip(0.0, j.lower, j.upper))
        self._load_srdf()
        self.active_dofs = list(self.joint_names)
        self._kinematics: dict[tuple[str, ...], Kinematics] = {}

    @classmethod
    def load(cls, name_or_path: str | os.PathLike, srdf: str | os.PathLike | None = None) -> Robot:
        """Load a robot by short name (see :data:`KNOWN_ROBOTS`) or URDF path.

        For a path, the SRDF is ``srdf`` or, when present, ``<stem>.srdf`` beside the URDF (or in
        ``../srdf/``, example-robot-data's layout).

        Raises:
            RobotModelError: Unknown name, missing file or malformed model.
        """
        name, urdf_path, srdf_path = _locate(name_or_path, srdf)
        if srdf_path is not None and not srdf_path.is_file():
            raise RobotModelError(f"SRDF file not found: {srdf_path}")
        urdf, resolver = load_urdf_model(urdf_path, "URDF")
        return cls(urdf, urdf_path, srdf_path, name=name, resolver=resolver)

    def _load_srdf(self) -> None:
        """Groups, disabled collision pairs and named states (SRDF, built-ins, ``base``)."""
        self.groups: dict[str, list[str]] = {}
        self.disabled_collision_pairs: set[frozenset[str]] = set()
        self.named_states: dict[str, dict[str, float]] = {}
        if self.srdf_path is not None:
            try:
                root = ET.parse(self.srdf_path).getroot()
            except (OSError, ET.ParseError) as err:
                raise RobotModelError(f"cannot read SRDF {self.srdf_path}: {err}") from err
            expander = _SrdfGroups(root, self.tree, self.base)
            for group in expander.elements:
                if expander.expand(group):
                    self.groups[group] = expander.groups[group]
            self.disabled_collision_pairs = _disabled_pairs(root)
            self.named_states = _named_states(root)
        movable = set(self.joint_names)
        for group, joints in BUILTIN_GROUPS.items():
            if group not in self.groups and movable.issuperset(joints):
                self.groups[group] = list(joints)
        self.groups["base"] = list(self.base.dofs)

    def __repr__(self) -> str:
        return (
            f"Robot({self.name!r}, {len(self.joint_names)} joints, "
            f"{len(self.link_names)} links, groups={sorted(self.groups)})"
        )

    def _dof_error(self, name: str) -> RobotModelError:
        """The error for a name that is not a settable DOF."""
        if name in self.mimic_joints:
            return RobotModelError(
                f"joint '{name}' of {self.name} is a mimic joint, derived from "
                f"'{self.mimic_joints[name]}'; set '{self.mimic_joints[name]}' instead"
            )
        if name in self.tree.joints:
            return RobotModelError(f"joint '{name}' of {self.name} is fixed, not a DOF")
        return RobotModelError(
            f"unknown DOF '{name}' of {self.name}{did_you_mean(name, self.dof_names)}; "
            "robot.dof_names lists them"
        )

    def check_dofs(self, dofs: Sequence[str]) -> list[str]:
        """Validate a list of DOF names (joints or base DOFs, no repeats) and return a copy.

        Raises:
            RobotModelError: For a string instead of a list, an unknown, fixed or mimic name, or
                a repeated name.
        """
        if isinstance(dofs, str):
            raise RobotModelError(
                f"expected a list of DOF names, got the string '{dofs}' "
                "(use robot.resolve_group for a group name)"
            )
        known = set(self.dof_names)
        for name in dofs:
            if name not in known:
                raise self._dof_error(name)
        if len(set(dofs)) != len(dofs):
            raise RobotModelError(f"repeated DOF names in {list(dofs)}")
        return list(dofs)

    def _group_part(self, part: str) -> list[str]:
        """DOFs of one ``+``-separated part of a manip string."""
        if part == "active":
            return list(self.active_dofs)
        if part in self.groups:
            return list(self.groups[part])
        if part in self._values:
            return [part]
        if part in self.mimic_joints or part in self.tree.joints:
            raise self._dof_error(part)
        choices = [*self.groups, *self.joint_names, "active"]
        raise RobotModelError(
            f"unknown group or joint '{part}' of {self.name}{did_you_mean(part, choices)}; "
            f"groups: {', '.join(sorted(self.groups))}, or a joint name"
        )

    def resolve_group(self, manip: str) -> list[str]:
        """DOF names of a manip string such as ``"rightarm+torso+base"``.

        ``"active"`` gives :attr:`active_dofs`; otherwise each ``+`` part is a group, ``base`` or
        a DOF name. Joint DOFs keep the order listed; base DOFs come last (x, y, yaw); repeats
        are dropped.

        Raises:
            RobotModelError: For an unknown part (with a did-you-mean hint).
        """
        if manip.strip() == "active":
            return list(self.active_dofs)
        dofs: list[str] = []
        for part in manip.split("+"):
            dofs += self._group_part(part.strip())
        return order_dofs(dofs, self.base.dofs)

    def set_active_dofs(self, dofs: Sequence[str] | str) -> None:
        """Set :attr:`active_dofs` from a list of DOF names (validated) or a manip string."""
        self.active_dofs = (
            self.resolve_group(dofs) if isinstance(dofs, str) else self.check_dofs(dofs)
        )

    def _names(self, group: str | Sequence[str] | None) -> list[str]:
        if group is None:
            return list(self.joint_names)
        return self.resolve_group(group) if isinstance(group, str) else self.check_dofs(group)

    def dof_limits(self, dofs: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper position limits [rad or m] of ``dofs`` from the URDF ``<limit>``.

        Continuous joints and base DOFs are unbounded (-inf, +inf).
        """
        lower, upper = [], []
        for name in self.check_dofs(dofs):
            joint = self.tree.joints.get(name)
            lower.append(-math.inf if joint is None else joint.lower)
            upper.append(math.inf if joint is None else joint.upper)
        return np.array(lower, dtype=float), np.array(upper, dtype=float)

    def _value(self, name: str) -> float:
        """Current value of a DOF or (derived) mimic joint: ``m * q_master + o``."""
        if name in self._values:
            return self._values[name]
        if name in self.mimic_joints:
            master, mult, offset = self.tree.joints[name].mimic
            return mult * (0.0 if master is None else self._values[master]) + offset
        raise self._dof_error(name)

    def joint_values(self, dofs: Sequence[str] | None = None) -> np.ndarray:
        """Current values of ``dofs`` (default :attr:`joint_names`); mimic names are allowed."""
        names = self.joint_names if dofs is None else dofs
        return np.array([self._value(n) for n in names], dtype=float)

    def set_joint_values(
        self,
        values: Sequence[float] | np.ndarray | Mapping[str, float],
        group: str | Sequence[str] | None = None,
    ) -> None:
        """Set current DOF values.

        Args:
            values: One value per DOF [rad or m], or a mapping DOF name → value.
            group: A manip string (see :meth:`resolve_group`), a list of DOF names, or None for
                :attr:`joint_names` (or the mapping's keys).

        Raises:
            RobotModelError: On a length mismatch, a non-finite value or a bad name.
        """
        if isinstance(values, Mapping):
            names = self._names(list(values) if group is None else group)
            missing = [n for n in names if n not in values]
            if missing:
                raise RobotModelError(f"set_joint_values: no value given for {missing}")
            values = [values[n] for n in names]
        else:
            names = self._names(group)
        try:
            vals = np.asarray(values, dtype=float).reshape(-1)
        except (TypeError, ValueError) as err:
            raise RobotModelError(f"joint values must be numbers, got {values!r}") from err
        if vals.size != len(names):
            raise RobotModelError(
                f"set_joint_values got {vals.size} values for {len(names)} DOFs ({names})"
            )
        bad = [n for n, v in zip(names, vals, strict=True) if not np.isfinite(v)]
        if bad:
            raise RobotModelError(f"joint values must be finite; got {vals} for {bad}")
        self._values.update(zip(names, vals.tolist(), strict=True))

    @property
    def base_pose(self) -> np.ndarray:
        """The planar base pose (x [m], y [m], yaw [rad]): the ``base_*`` DOFs."""
        return self.joint_values(self.base.dofs)

    @base_pose.setter
    def base_pose(self, pose: Sequence[float] | np.ndarray) -> None:
        self.set_joint_values(pose, list(self.base.dofs))

    def kinematics(self, dofs: Sequence[str] | str) -> Kinematics:
        """Symbolic forward kinematics over ``dofs`` (a DOF list or a manip string); cached."""
        names = tuple(self._names(dofs))
        if names not in self._kinematics:
            self._kinematics[names] = Kinematics(self, names)
        return self._kinematics[names]
