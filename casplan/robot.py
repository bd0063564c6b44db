"""Robot models: URDF/SRDF loading, DOF groups, limits, mass and the current joint state.

A robot's DOFs are its movable, non-mimic URDF joints plus the DOFs of a virtual base that places
the URDF root in the world (:mod:`casplan.virtual_base`): planar (``base_x`` [m], ``base_y`` [m],
``base_yaw`` [rad]) by default, or floating (x, y, z, yaw, pitch, roll) for a legged robot whose
SRDF declares a floating root. Symbolic forward kinematics lives in :mod:`casplan.kinematics`,
mass properties in :mod:`casplan.mass`, SRDF parsing in :mod:`casplan.srdf`.
"""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from casplan.errors import RobotModelError, did_you_mean
from casplan.kinematics import Kinematics, KinematicTree
from casplan.mass import LinkMass, total_mass
from casplan.model_files import KNOWN_ROBOTS as KNOWN_ROBOTS
from casplan.model_files import PackageResolver, load_urdf_model, locate_model
from casplan.model_files import erd_robots_dir as erd_robots_dir
from casplan.srdf import (
    SrdfGroups,
    base_kind,
    disabled_pairs,
    named_states,
    order_dofs,
    read_srdf,
)
from casplan.urdf_model import UrdfModel, from_yourdfpy, read_urdf
from casplan.virtual_base import PLANAR_DOFS, FloatingBase, make_base

if TYPE_CHECKING:
    import yourdfpy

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


class Robot:
    """A robot model with groups, limits and a current state (joint values and base pose).

    Attributes:
        name: The short name ("pr2") or the URDF's robot name.
        urdf_path: The URDF file.
        srdf_path: The SRDF file, or None.
        model: The URDF's planning data (:mod:`casplan.urdf_model`: joints, masses, collision
            elements), cached after the first parse.
        urdf: The yourdfpy model (no scene graph, no meshes), parsed when first asked for.
        filename_handler: That handler (:class:`PackageResolver`).
        unresolved_uris: Mesh URIs of the URDF that resolve to no file.
        tree: The kinematic tree.
        base: The virtual base (:mod:`casplan.virtual_base`): planar (base_x [m], base_y [m],
            base_yaw [rad]) or floating (base_x, base_y, base_z [m], base_yaw, base_pitch,
            base_roll [rad], ZYX Euler angles).
        root_link: The URDF root link.
        link_names: All links, URDF order.
        joint_names: The movable, non-mimic joints (revolute, continuous, prismatic), URDF order.
        mimic_joints: Mimic joint → its master joint.
        dof_names: ``joint_names`` followed by the base DOFs.
        groups: Named DOF groups: SRDF groups, TrajOpt's built-ins, ``base`` (x, y, yaw) and,
            with a floating base, ``floating_base`` (its six DOFs).
        disabled_collision_pairs: SRDF ``disable_collisions`` link pairs.
        named_states: SRDF ``group_state`` postures: name → {joint: value}.
        named_root_poses: Postures' floating root poses: name → (7,) ``x y z qx qy qz qw``.
        masses: Links with a positive mass and their centres of mass (:mod:`casplan.mass`).
    """

    def __init__(
        self,
        model: UrdfModel,
        urdf_path: Path,
        srdf_path: Path | None = None,
        name: str | None = None,
        resolver: PackageResolver | None = None,
        base: str | None = None,
    ) -> None:
        self.model, self.urdf_path, self.srdf_path = model, Path(urdf_path), srdf_path
        self._urdf: yourdfpy.URDF | None = None
        self.name = name or model.name
        self.filename_handler = resolver or PackageResolver(self.urdf_path.parent)
        for uri in model.mesh_uris:
            self.filename_handler(uri)
        self.unresolved_uris = self.filename_handler.unresolved
        self.tree = KinematicTree(list(model.links), list(model.joints))
        srdf_root = read_srdf(None if srdf_path is None else str(srdf_path))
        self.base = make_base(base or base_kind(srdf_root, self.tree))
        self.masses: list[LinkMass] = list(model.masses)
        self.root_link, self.link_names = self.tree.root, list(self.tree.links)
        joints = self.tree.joints.values()
        self.joint_names = [j.name for j in joints if j.movable and j.mimic is None]
        self.mimic_joints = {j.name: j.mimic[0] for j in joints if j.mimic is not None}
        self.dof_names = [*self.joint_names, *self.base.dofs]
        self._values = {d: 0.0 for d in self.dof_names}
        for j in joints:
            if j.name in self._values:
                self._values[j.name] = float(np.clip(0.0, j.lower, j.upper))
        self._load_srdf(srdf_root)
        self.active_dofs = list(self.joint_names)
        self._kinematics: dict[tuple[str, ...], Kinematics] = {}

    @classmethod
    def load(
        cls,
        name_or_path: str | os.PathLike,
        srdf: str | os.PathLike | None = None,
        base: str | None = None,
    ) -> Robot:
        """Load a robot by short name (see :data:`KNOWN_ROBOTS`) or URDF path.

        For a path, the SRDF is ``srdf`` or, when present, ``<stem>.srdf`` beside the URDF (or in
        ``../srdf/``, example-robot-data's layout). ``base`` (``planar`` or ``floating``) overrides
        the virtual base the SRDF implies (floating for a floating virtual joint or root pose,
        e.g. Talos; planar otherwise).

        Raises:
            RobotModelError: Unknown name, missing file or malformed model.
        """
        name, urdf_path, srdf_path = locate_model(name_or_path, srdf)
        if srdf_path is not None and not srdf_path.is_file():
            raise RobotModelError(f"SRDF file not found: {srdf_path}")
        model = read_urdf(urdf_path, "URDF")
        return cls(model, urdf_path, srdf_path, name=name, base=base)

    @classmethod
    def from_yourdfpy(
        cls,
        urdf: yourdfpy.URDF,
        urdf_path: Path,
        srdf_path: Path | None = None,
        name: str | None = None,
        resolver: PackageResolver | None = None,
        base: str | None = None,
    ) -> Robot:
        """A robot from a yourdfpy model already parsed (e.g. a URDF edited in memory, whose
        ``urdf_path`` only locates its meshes and names it in messages; not cached).

        Raises:
            RobotModelError: A model casplan cannot plan with (naming the joint or link).
        """
        robot = cls(from_yourdfpy(urdf), urdf_path, srdf_path, name, resolver, base)
        robot._urdf = urdf
        return robot

    @property
    def urdf(self) -> yourdfpy.URDF:
        """The yourdfpy model of :attr:`urdf_path` (parsed on first use; imports yourdfpy)."""
        if self._urdf is None:
            self._urdf, _ = load_urdf_model(self.urdf_path, "URDF")
        return self._urdf

    def _load_srdf(self, root: ET.Element | None) -> None:
        """Groups, disabled collision pairs and named states (SRDF, built-ins, ``base``)."""
        self.groups: dict[str, list[str]] = {}
        self.disabled_collision_pairs: set[frozenset[str]] = set()
        self.named_states: dict[str, dict[str, float]] = {}
        self.named_root_poses: dict[str, np.ndarray] = {}
        if root is not None:
            expander = SrdfGroups(root, self.tree, self.base)
            for group in expander.elements:
                if expander.expand(group):
                    self.groups[group] = expander.groups[group]
            self.disabled_collision_pairs = disabled_pairs(root)
            states = named_states(root, self.tree)
            self.named_states, self.named_root_poses = states.joints, states.root_poses
        movable = set(self.joint_names)
        for group, joints in BUILTIN_GROUPS.items():
            if group not in self.groups and movable.issuperset(joints):
                self.groups[group] = list(joints)
        self.groups["base"] = list(PLANAR_DOFS)
        if self.base.kind == "floating":
            self.groups["floating_base"] = list(self.base.dofs)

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
            master, mult, offset = self.tree.joints[name].mimic or (None, 1.0, 0.0)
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
        """The base DOF values in :attr:`base` order: planar (x [m], y [m], yaw [rad]) or floating
        (x, y, z [m], yaw, pitch, roll [rad])."""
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

    @property
    def total_mass(self) -> float:
        """Σ of the URDF link masses [kg]."""
        return total_mass(self.masses)

    def set_named_state(self, name: str) -> None:
        """Apply an SRDF ``group_state`` posture: its joints and, with a floating base, its root
        pose (the base DOFs from ``x y z qx qy qz qw``).

        Raises:
            RobotModelError: For an unknown posture name.
        """
        if name not in self.named_states:
            raise RobotModelError(
                f"unknown named state '{name}' of {self.name}"
                f"{did_you_mean(name, list(self.named_states))}; SRDF postures: "
                f"{', '.join(sorted(self.named_states)) or 'none'}"
            )
        state = self.named_states[name]
        self.set_joint_values({k: v for k, v in state.items() if k in self._values})
        root = self.named_root_poses.get(name)
        if root is not None and self.base.kind == "floating":
            self.base_pose = FloatingBase.values(root[:3], root[3:])

    def place_on_ground(self, frames: Sequence[str], height: float = 0.0) -> np.ndarray:
        """Shift the floating base vertically so the lowest of ``frames`` is at ``height`` [m].

        Returns:
            (len(frames),) the frames' world z after the shift [m].

        Raises:
            RobotModelError: Without a floating base, or for an unknown link.
        """
        if self.base.kind != "floating":
            raise RobotModelError(
                f"place_on_ground needs a floating base (base_z); {self.name} has a "
                f"{self.base.kind} base (Robot.load(..., base='floating'))"
            )
        kin = self.kinematics(list(self.base.dofs))
        z = np.array([kin.link_transform_numeric(f, self.base_pose)[2, 3] for f in frames])
        self.set_joint_values([self._values["base_z"] + height - z.min()], ["base_z"])
        return z + height - z.min()
