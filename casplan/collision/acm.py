"""Allowed collision matrix: which link pairs are never checked.

Allowed (never checked) by default:

- **adjacent links**: the parent and child of any joint. Links joined by fixed joints are one
  rigid body, so every link of a rigid group is adjacent to every other link of the group and
  to every link adjacent to any of them (e.g. Panda ``link7`` – ``link8`` – ``hand`` are one
  body, so ``link7`` – ``hand`` and ``link7`` – fingers are adjacent);
- the SRDF's ``<disable_collisions>`` pairs (``robot.disabled_collision_pairs``).

:meth:`allow` and :meth:`disallow` override both.
"""

from __future__ import annotations

import weakref
from collections.abc import Iterable
from typing import TYPE_CHECKING

from casplan.errors import RobotModelError, did_you_mean

if TYPE_CHECKING:
    from casplan.robot import Robot


def rigid_groups(robot: Robot) -> dict[str, frozenset[str]]:
    """Link → the set of links rigidly attached to it through fixed joints (itself included)."""
    parent = {link: link for link in robot.link_names}

    def find(link: str) -> str:
        while parent[link] != link:
            parent[link] = parent[parent[link]]
            link = parent[link]
        return link

    for joint in robot.tree.joints.values():
        if joint.type == "fixed":
            parent[find(joint.child)] = find(joint.parent)
    members: dict[str, set[str]] = {}
    for link in robot.link_names:
        members.setdefault(find(link), set()).add(link)
    return {link: frozenset(members[find(link)]) for link in robot.link_names}


_ADJACENT: weakref.WeakKeyDictionary[object, frozenset[frozenset[str]]] = (
    weakref.WeakKeyDictionary()
)
"""Kinematic tree → its adjacent pairs (a tree never changes; PR2: 8 ms a computation)."""


def adjacent_pairs(robot: Robot) -> set[frozenset[str]]:
    """Every adjacent link pair (see the module docstring), a new set the caller may edit."""
    known = _ADJACENT.get(robot.tree)
    if known is None:
        known = _ADJACENT[robot.tree] = frozenset(_adjacent_pairs(robot))
    return set(known)


def _adjacent_pairs(robot: Robot) -> set[frozenset[str]]:
    groups = rigid_groups(robot)
    pairs: set[frozenset[str]] = set()
    for group in set(groups.values()):
        pairs |= {frozenset((a, b)) for a in group for b in group if a != b}
    for joint in robot.tree.joints.values():
        for a in groups[joint.parent]:
            pairs |= {frozenset((a, b)) for b in groups[joint.child] if a != b}
    return pairs


class AllowedCollisionMatrix:
    """Link pairs excluded from collision checking.

    Args:
        robot: The robot.
        use_srdf: Also allow the SRDF's disabled pairs (links unknown to the URDF are ignored).
        extra: More pairs to allow.

    Attributes:
        version: Incremented on every change (collision worlds rebuild their pair lists).
    """

    def __init__(
        self, robot: Robot, use_srdf: bool = True, extra: Iterable[tuple[str, str]] = ()
    ) -> None:
        self._robot = robot
        self._links = set(robot.link_names)
        self._allowed = adjacent_pairs(robot)
        if use_srdf:
            self._allowed |= {
                p for p in robot.disabled_collision_pairs if len(p) == 2 and p <= self._links
            }
        self.version = 0
        for a, b in extra:
            self.allow(a, b)

    def _check(self, link: str) -> None:
        if link not in self._links:
            raise RobotModelError(
                f"unknown link '{link}' of {self._robot.name}"
                f"{did_you_mean(link, sorted(self._links))}; "
                "robot.link_names lists them"
            )

    def allow(self, a: str, b: str) -> None:
        """Never check the pair (a, b)."""
        self._check(a)
        self._check(b)
        self._allowed.add(frozenset((a, b)))
        self.version += 1

    def disallow(self, a: str, b: str) -> None:
        """Check the pair (a, b), even when adjacent or disabled in the SRDF.

        Raises:
            RobotModelError: For an unknown link, or a == b.
        """
        self._check(a)
        self._check(b)
        if a == b:
            raise RobotModelError(f"disallow('{a}', '{b}'): a link cannot collide with itself")
        self._allowed.discard(frozenset((a, b)))
        self.version += 1

    def is_allowed(self, a: str, b: str) -> bool:
        """True when the pair (a, b) is never checked (always for a == b)."""
        self._check(a)
        self._check(b)
        return a == b or frozenset((a, b)) in self._allowed

    def allowed_pairs(self) -> set[frozenset[str]]:
        """A copy of the allowed pairs."""
        return set(self._allowed)

    def __repr__(self) -> str:
        return f"AllowedCollisionMatrix({self._robot.name!r}, {len(self._allowed)} pairs)"
