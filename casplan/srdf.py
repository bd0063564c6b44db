"""SRDF reading: DOF groups, disabled collision pairs, named postures and the virtual base.

An SRDF's ``<virtual_joint>`` of type ``planar`` or ``floating`` stands for the robot's virtual
base (:mod:`casplan.virtual_base`); a ``<group_state>`` value of seven numbers for a joint that is
not in the URDF is a floating root pose, ``x y z qx qy qz qw`` (example-robot-data's convention,
e.g. Talos's ``root_joint`` in ``half_sitting``).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from casplan.errors import RobotModelError
from casplan.kinematics import KinematicTree
from casplan.virtual_base import VirtualBase


def order_dofs(dofs: Sequence[str], base_dofs: Sequence[str]) -> list[str]:
    """Joint DOFs in the given order, then the base DOFs present (canonical order), no repeats."""
    joints = list(dict.fromkeys(d for d in dofs if d not in base_dofs))
    return joints + [d for d in base_dofs if d in dofs]


class SrdfGroups:
    """Expands SRDF ``<group>`` elements into DOF lists (``<link>`` entries are ignored)."""

    def __init__(self, root: ET.Element, tree: KinematicTree, base: VirtualBase) -> None:
        self.tree = tree
        self.base = base
        self.elements = {g.get("name", ""): g for g in root.findall("group")}
        self.virtual = {
            v.get("name")
            for v in root.findall("virtual_joint")
            if v.get("type") in ("planar", "floating")
        }
        self.groups: dict[str, list[str]] = {}

    def _joint(self, name: str) -> list[str]:
        if name in self.virtual:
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


@dataclass
class NamedStates:
    """SRDF ``<group_state>`` postures.

    Attributes:
        joints: Posture name → {joint: value [rad or m]} (single-valued joints).
        root_poses: Posture name → (7,) floating root pose ``x y z qx qy qz qw`` [m, -].
    """

    joints: dict[str, dict[str, float]] = field(default_factory=dict)
    root_poses: dict[str, np.ndarray] = field(default_factory=dict)


def named_states(root: ET.Element, tree: KinematicTree) -> NamedStates:
    """The SRDF's postures; a 7-valued entry for a joint outside the URDF is a root pose."""
    states = NamedStates()
    for state in root.findall("group_state"):
        name = state.get("name", "")
        values = states.joints.setdefault(name, {})
        for joint in state.findall("joint"):
            parts = joint.get("value", "").split()
            if len(parts) == 1:
                values[joint.get("name", "")] = float(parts[0])
            elif len(parts) == 7 and joint.get("name", "") not in tree.joints:
                states.root_poses[name] = np.array([float(v) for v in parts])
    return states


def disabled_pairs(root: ET.Element) -> set[frozenset[str]]:
    """SRDF ``<disable_collisions link1 link2>`` pairs."""
    return {
        frozenset((d.get("link1", ""), d.get("link2", "")))
        for d in root.findall("disable_collisions")
    }


def base_kind(root: ET.Element | None, tree: KinematicTree) -> str:
    """``floating`` when the SRDF declares a floating virtual joint or gives a posture a floating
    root pose (seven numbers for a joint outside the URDF), else ``planar``."""
    if root is None:
        return "planar"
    types = {v.get("type") for v in root.findall("virtual_joint")}
    if "floating" in types or named_states(root, tree).root_poses:
        return "floating"
    return "planar"


def read_srdf(path: str | None) -> ET.Element | None:
    """The root element of an SRDF file (None for no file).

    Raises:
        RobotModelError: For an unreadable or malformed file.
    """
    if path is None:
        return None
    try:
        return ET.parse(path).getroot()
    except (OSError, ET.ParseError) as err:
        raise RobotModelError(f"cannot read SRDF {path}: {err}") from err
