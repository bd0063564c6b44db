"""A robot's joint chains as plain arrays, for forward kinematics inside compiled loops.

The CasADi kinematics (:class:`casplan.kinematics.Kinematics`) is the reference; this is the
same chain unrolled for numba: every joint on the way from the root to the requested links, in
order (a parent before its children), with its origin, axis, type and where its value comes from
— a DOF ``q[k]`` (times a mimic's multiplier, plus its offset) or a constant (a joint outside
the group, read from the parameters when the chain is built). When the group holds a DOF of the
virtual base, the base comes first as its elementary motions
(:attr:`casplan.virtual_base.VirtualBase.motions`: a planar base is a prismatic x, a prismatic y
and a revolute z joint from the world) and moves the chain like any joint; otherwise the root's
world pose is a constant of the chain.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from casplan.kinematics import JointModel, Kinematics

FIXED, REVOLUTE, PRISMATIC = 0, 1, 2


@dataclass(frozen=True)
class Chain:
    """Joints j = 0 … J−1; frame 0 is the root, frame j + 1 the child of joint j.

    Attributes:
        parent: (J,) frame index of each joint's parent link.
        origin: (J, 4, 4) T_parent_joint [m].
        axis: (J, 3) unit axis in the joint frame.
        kind: (J,) FIXED, REVOLUTE (or continuous) or PRISMATIC.
        dof: (J,) the DOF index driving the joint, or −1 for a constant.
        mult, offset: (J,) value = mult · q[dof] + offset (offset alone when dof = −1).
        root: (4, 4) world pose of frame 0: the URDF root's, or the identity when the base's
            motions are the first joints.
        frames: (L,) frame index of each requested link.
    """

    parent: np.ndarray
    origin: np.ndarray
    axis: np.ndarray
    kind: np.ndarray
    dof: np.ndarray
    mult: np.ndarray
    offset: np.ndarray
    root: np.ndarray
    frames: np.ndarray

    def arrays(self) -> tuple[np.ndarray, ...]:
        """The arrays in the order the compiled kernels take them (C-contiguous: numba
        compiles one version per memory layout)."""
        return tuple(np.ascontiguousarray(a) for a in (
            self.parent, self.origin, self.axis, self.kind, self.dof, self.mult, self.offset,
            self.root, self.frames))


def _value(joint: JointModel, dofs: dict[str, int], constants: dict[str, float]
           ) -> tuple[int, float, float]:
    """(dof index or −1, multiplier, offset) of a movable joint's value, ``dofs`` the group's
    DOF indices and ``constants`` the other DOFs' values."""

    def of(name: str) -> tuple[int, float]:
        if name in dofs:
            return dofs[name], 0.0
        return -1, constants.get(name, 0.0)

    if joint.mimic is None:
        k, const = of(joint.name)
        return k, 1.0, const
    master, mult, offset = joint.mimic
    if master is None:
        return -1, 0.0, float(offset)
    k, const = of(master)
    return (k, float(mult), float(offset)) if k >= 0 else (-1, 0.0, mult * const + offset)


def _base_rows(kin: Kinematics, dofs: dict[str, int], constants: dict[str, float]
               ) -> list[tuple]:
    """The virtual base's motions as chain rows from the world (frame 0) to the URDF root."""
    rows: list[tuple] = []
    for name, motion, axis in kin.base.motions:
        kind = PRISMATIC if motion == "prismatic" else REVOLUTE
        k = dofs.get(name, -1)
        rows.append((len(rows), np.eye(4), axis, kind, k, 1.0 if k >= 0 else 0.0,
                     0.0 if k >= 0 else constants.get(name, 0.0)))
    return rows


def unroll(kin: Kinematics, links: list[str], p: np.ndarray) -> Chain:
    """The chain of ``links`` at parameter values ``p`` (the base's motions first when the
    group moves the base)."""
    tree = kin.tree
    dofs = {name: k for k, name in enumerate(kin.dofs)}
    constants = {name: float(v) for name, v in zip(kin.parameter_names, p, strict=True)}
    if set(kin.base.dofs) & set(dofs):
        rows, root = _base_rows(kin, dofs, constants), np.eye(4)
    else:
        rows, root = [], kin.link_transform_numeric(tree.root, np.zeros(kin.n_dof), p)
    frame = {tree.root: len(rows)}
    for link in links:
        for joint in tree.path(link):
            if joint.child in frame:
                continue
            kind = FIXED if not joint.movable else (
                PRISMATIC if joint.type == "prismatic" else REVOLUTE)
            k, mult, offset = _value(joint, dofs, constants) if kind != FIXED else (-1, 0.0, 0.0)
            rows.append((frame[joint.parent], joint.origin, joint.axis, kind, k, mult, offset))
            frame[joint.child] = len(rows)
    columns = list(zip(*rows, strict=True)) if rows else [()] * 7
    return Chain(np.array(columns[0], dtype=np.int64),
                 np.array(columns[1], float).reshape(-1, 4, 4),
                 np.array(columns[2], float).reshape(-1, 3),
                 np.array(columns[3], dtype=np.int64), np.array(columns[4], dtype=np.int64),
                 np.array(columns[5], float), np.array(columns[6], float),
                 np.asarray(root, float), np.array([frame[k] for k in links], dtype=np.int64))


def driven_joints(chain: Chain) -> list[frozenset[int]]:
    """Per frame, the chain's joints driven by a DOF on the way from frame 0 to it. Two frames
    with the same set keep their relative pose whatever the DOFs (the joints between them,
    through their common ancestor, are the sets' symmetric difference)."""
    sets: list[frozenset[int]] = [frozenset()]
    for j, (parent, dof) in enumerate(zip(chain.parent, chain.dof, strict=True)):
        sets.append(sets[parent] | {j} if dof >= 0 else sets[parent])
    return sets
