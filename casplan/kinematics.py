"""Kinematic tree and CasADi forward kinematics.

The tree is built from a URDF's joints (:mod:`casplan.urdf_model`); :class:`Kinematics` then
builds symbolic (``casadi.SX``) world poses of links for one DOF group, every other DOF
entering as a parameter.

Chain math, for the path root → … → link:

.. math::

    T_{world,link} = B(b) \\prod_k T^{origin}_k M_k(q_k),

where :math:`B` is the virtual base (planar: :math:`\\mathrm{Trans}(x, y, 0) R_z(\\psi)`; floating:
:math:`\\mathrm{Trans}(x, y, z) R_z(\\psi) R_y(\\theta) R_x(\\phi)`) and
:math:`M_k` is a rotation by :math:`q_k` about the joint axis (revolute, continuous), a translation
:math:`q_k a` (prismatic) or the identity (fixed). A mimic joint uses
:math:`q = m\\, q_{master} + o`.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Protocol

import casadi as ca
import numpy as np

from casplan.errors import RobotModelError, did_you_mean

if TYPE_CHECKING:
    import yourdfpy

    from casplan.mass import LinkMass
    from casplan.virtual_base import VirtualBase


class RobotModel(Protocol):
    """What a group's kinematics needs of its robot (:class:`casplan.Robot` is one)."""

    name: str
    tree: KinematicTree
    masses: list[LinkMass]

    @property
    def base(self) -> VirtualBase: ...

    @property
    def dof_names(self) -> list[str]: ...

    def check_dofs(self, dofs: Sequence[str]) -> list[str]: ...

    def dof_limits(self, dofs: Sequence[str]) -> tuple[np.ndarray, np.ndarray]: ...

    def joint_values(self, dofs: Sequence[str] | None = None) -> np.ndarray: ...

MOVABLE_TYPES = ("revolute", "continuous", "prismatic")
_SNAP = 1e-14  # |entries| of joint origins below this are exact zeros (cos(pi/2) noise)


@dataclass(frozen=True)
class JointModel:
    """One URDF joint, reduced to what kinematics needs.

    Attributes:
        name: Joint name.
        type: URDF type (revolute, continuous, prismatic or fixed).
        parent: Parent link.
        child: Child link.
        origin: T_parent_joint, 4x4 numpy array [m].
        axis: Unit joint axis in the joint frame.
        lower: Lower limit [rad or m]; -inf when unbounded (continuous).
        upper: Upper limit [rad or m]; +inf when unbounded.
        mimic: ``(master, multiplier, offset)`` with the master resolved to a non-mimic movable
            joint (``None`` when the master is not movable: the value is then the offset), or
            ``None`` when the joint is not a mimic.
    """

    name: str
    type: str
    parent: str
    child: str
    origin: np.ndarray
    axis: np.ndarray
    lower: float
    upper: float
    mimic: tuple[str | None, float, float] | None = None

    @property
    def movable(self) -> bool:
        """True for revolute, continuous and prismatic joints (mimic or not)."""
        return self.type in MOVABLE_TYPES


def _limits(joint: yourdfpy.Joint) -> tuple[float, float]:
    """Position limits of a URDF joint from ``<limit>`` (missing attribute → 0, as in URDF)."""
    if joint.type == "continuous" or joint.type not in MOVABLE_TYPES or joint.limit is None:
        return -math.inf, math.inf
    lower = 0.0 if joint.limit.lower is None else float(joint.limit.lower)
    upper = 0.0 if joint.limit.upper is None else float(joint.limit.upper)
    return lower, upper


def joint_model(joint: yourdfpy.Joint) -> JointModel:
    """Convert a yourdfpy joint (without mimic resolution).

    Raises:
        RobotModelError: An unsupported joint type or a zero axis (naming the joint).
    """
    if joint.type not in (*MOVABLE_TYPES, "fixed"):
        raise RobotModelError(
            f"joint '{joint.name}' has type '{joint.type}', which casplan does not support "
            "(supported: revolute, continuous, prismatic, fixed; the mobile base is virtual)"
        )
    origin = np.eye(4) if joint.origin is None else np.array(joint.origin, dtype=float)
    origin[np.abs(origin) < _SNAP] = 0.0
    axis = np.array([1.0, 0.0, 0.0] if joint.axis is None else joint.axis, dtype=float)
    norm = float(np.linalg.norm(axis))
    if norm == 0.0 and joint.type in MOVABLE_TYPES:
        raise RobotModelError(f"joint '{joint.name}' has a zero axis")
    axis = axis / norm if norm > 0.0 else np.array([1.0, 0.0, 0.0])
    axis[np.abs(axis) < _SNAP] = 0.0
    lower, upper = _limits(joint)
    mimic = (
        None
        if joint.mimic is None
        else (joint.mimic.joint, joint.mimic.multiplier, joint.mimic.offset)
    )
    return JointModel(
        joint.name, joint.type, joint.parent, joint.child, origin, axis, lower, upper, mimic
    )


class KinematicTree:
    """The link/joint tree of a URDF, rooted at the one link that is no joint's child.

    Attributes:
        root: Root link name.
        links: Link names in URDF order.
        joints: Joint models by name, URDF order.
        parent_joint: The joint whose child is a given link (every link but the root).
    """

    def __init__(self, links: list[str], joints: list[JointModel]) -> None:
        self.links = links
        self.joints = {j.name: j for j in joints}
        self.parent_joint = {j.child: j for j in joints}
        roots = [link for link in links if link not in self.parent_joint]
        if len(roots) != 1:
            raise RobotModelError(f"the URDF must have exactly one root link, found {roots}")
        self.root = roots[0]
        self._resolve_mimics()

    def _resolve_mimics(self) -> None:
        """Compose mimic chains so that every mimic refers to a non-mimic movable master."""
        for name, joint in list(self.joints.items()):
            if joint.mimic is None:
                continue
            master, mult, offset = joint.mimic
            seen = {name}
            while master in self.joints and self.joints[master].mimic is not None:
                if master in seen:
                    raise RobotModelError(f"mimic joints form a cycle through '{master}'")
                seen.add(master)
                m2, mult2, off2 = self.joints[master].mimic or (None, 1.0, 0.0)
                master, mult, offset = m2, mult * mult2, mult * off2 + offset
            if master not in self.joints or not self.joints[master].movable:
                master, mult = None, 0.0
            resolved = replace(joint, mimic=(master, mult, offset))
            self.joints[name] = resolved
            self.parent_joint[joint.child] = resolved

    def path(self, link: str, base: str | None = None) -> list[JointModel]:
        """Joints from ``base`` (default: the root) down to ``link``, in order.

        Raises:
            RobotModelError: If ``base`` is not an ancestor of ``link``.
        """
        chain: list[JointModel] = []
        current = link
        while current != (base or self.root):
            if current not in self.parent_joint:
                raise RobotModelError(f"link '{base}' is not an ancestor of link '{link}'")
            chain.append(self.parent_joint[current])
            current = chain[-1].parent
        return chain[::-1]


def _rows(rows: Sequence[Sequence[float | ca.SX]]) -> ca.SX:
    """A dense SX matrix from nested rows of floats and SX scalars."""
    return ca.vertcat(*[ca.horzcat(*row) for row in rows])


def _combine(terms: Sequence[tuple[float | ca.SX, ca.SX | float | None]]) -> float | ca.SX:
    """Sum of ``coef * expr`` (``expr=None`` means 1), skipping zero coefficients exactly."""
    out: float | ca.SX = 0.0
    for coef, expr in terms:
        if coef == 0.0:
            continue
        term = coef if expr is None else (expr if coef == 1.0 else coef * expr)
        out = term if isinstance(out, float) and out == 0.0 else out + term
    return out


def _motion(joint: JointModel, q: float | ca.SX) -> ca.SX:
    """M(q) of a movable joint: Rodrigues rotation about the numeric unit axis, or translation.

    Rotation: :math:`R_{ij} = \\cos q\\,(\\delta_{ij} - a_i a_j) + \\sin q\\,[a]_{\\times,ij}
    + a_i a_j`, written term by term so that zero coefficients stay structural zeros.
    """
    a = joint.axis
    if joint.type == "prismatic":
        t = [_combine([(a[i], q)]) for i in range(3)]
        return _rows(
            [
                [1.0, 0.0, 0.0, t[0]],
                [0.0, 1.0, 0.0, t[1]],
                [0.0, 0.0, 1.0, t[2]],
                [0.0, 0.0, 0.0, 1.0],
            ]
        )
    c, s = ca.cos(q), ca.sin(q)
    skew = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    outer = np.outer(a, a)
    rot = [
        [
            _combine([(float(i == j) - outer[i, j], c), (skew[i, j], s), (outer[i, j], None)])
            for j in range(3)
        ]
        for i in range(3)
    ]
    return _rows([[*rot[0], 0.0], [*rot[1], 0.0], [*rot[2], 0.0], [0.0, 0.0, 0.0, 1.0]])


def _function_name(link: str) -> str:
    """A valid CasADi function name for the world pose of ``link``."""
    return "T_world_" + re.sub(r"\W", "_", link)


class Kinematics:
    """CasADi SX forward kinematics for one DOF group; the other joints enter as parameters.

    Attributes:
        dofs: The group's DOF names (the order of ``q``).
        n_dof: ``len(dofs)``.
        parameter_names: Every other DOF of the robot (movable joints, then the base DOFs), the
            order of ``p``.
        lower: Lower limits of ``dofs`` [rad or m] (-inf when unbounded).
        upper: Upper limits of ``dofs`` [rad or m] (+inf when unbounded).
        q: The (n_dof, 1) SX symbol of the DOFs.
        p: The (n_param, 1) SX symbol of the parameters.
    """

    def __init__(self, robot: RobotModel, dofs: Sequence[str]) -> None:
        self._robot = robot
        self._tree: KinematicTree = robot.tree
        self.dofs = robot.check_dofs(dofs)
        self.n_dof = len(self.dofs)
        chosen = set(self.dofs)
        self.parameter_names = [d for d in robot.dof_names if d not in chosen]
        self.lower, self.upper = robot.dof_limits(self.dofs)
        self.q = ca.SX.sym("q", self.n_dof)
        self.p = ca.SX.sym("p", len(self.parameter_names))
        self._sym: dict[str, ca.SX] = {d: self.q[i] for i, d in enumerate(self.dofs)}
        self._sym.update({d: self.p[i] for i, d in enumerate(self.parameter_names)})
        self._poses: dict[str, ca.SX] = {}
        self._functions: dict[str, ca.Function] = {}
        self._com: ca.SX | None = None
        self._com_functions: dict[bool, ca.Function] = {}
        self._moving: list[str] | None = None
        self._many: dict[tuple[str, ...], ca.Function] = {}

    @property
    def tree(self) -> KinematicTree:
        """The robot's joint tree."""
        return self._tree

    @property
    def base(self) -> VirtualBase:
        """The robot's virtual base (between the world and :attr:`tree`'s root)."""
        return self._robot.base

    def parameter_values(self) -> np.ndarray:
        """The robot's current values of :attr:`parameter_names` (read at call time)."""
        return self._robot.joint_values(self.parameter_names)

    def _check_link(self, link: str) -> None:
        if link not in self._tree.parent_joint and link != self._tree.root:
            raise RobotModelError(
                f"unknown link '{link}' of {self._robot.name}"
                f"{did_you_mean(link, self._tree.links)}; robot.link_names lists them"
            )

    def _joint_value(self, joint: JointModel) -> float | ca.SX:
        """q of a movable joint: its symbol, or ``m * q_master + o`` for a mimic."""
        if joint.mimic is None:
            return self._sym[joint.name]
        master, mult, offset = joint.mimic
        value = _combine([(mult, None if master is None else self._sym[master])])
        return value + offset if offset != 0.0 else value

    def link_pose(self, link: str) -> ca.SX:
        """World pose of ``link`` as a 4x4 SX expression of :attr:`q` and :attr:`p` (memoized)."""
        self._check_link(link)
        if link in self._poses:
            return self._poses[link]
        if link == self._tree.root:
            pose = self._robot.base.transform(self._sym)
        else:
            joint = self._tree.parent_joint[link]
            local = ca.SX(ca.DM(joint.origin))
            if joint.movable:
                local = ca.mtimes(local, _motion(joint, self._joint_value(joint)))
            pose = ca.mtimes(self.link_pose(joint.parent), local)
        self._poses[link] = pose
        return pose

    def link_transform(self, link: str) -> ca.Function:
        """``Function("T_world_<link>", [q, p], [T])``: the 4x4 world pose of ``link``; cached.

        Raises:
            RobotModelError: If ``link`` is not a link of the robot.
        """
        if link not in self._functions:
            self._functions[link] = ca.Function(
                _function_name(link),
                [self.q, self.p],
                [self.link_pose(link)],
                ["q", "p"],
                ["T"],
            )
        return self._functions[link]

    def link_transform_numeric(
        self, link: str, q: Sequence[float] | np.ndarray,
        p: Sequence[float] | np.ndarray | None = None
    ) -> np.ndarray:
        """World pose (4, 4) of ``link`` at ``q``; ``p`` defaults to :meth:`parameter_values`."""
        q_val, p_val = self._numeric(q, p)
        return np.asarray(self.link_transform(link)(q_val, p_val), dtype=float)

    def _numeric(self, q: Sequence[float] | np.ndarray, p: Sequence[float] | np.ndarray | None
                 ) -> tuple[np.ndarray, np.ndarray]:
        """(q, p) as float vectors of the right sizes (p: the current parameters by default).

        Raises:
            RobotModelError: A size that does not match the DOFs or the parameters.
        """
        p_val = self.parameter_values() if p is None else np.asarray(p, dtype=float)
        q_val = np.asarray(q, dtype=float).reshape(-1)
        if q_val.size != self.n_dof or p_val.size != len(self.parameter_names):
            raise RobotModelError(
                f"expected {self.n_dof} DOF values and {len(self.parameter_names)} parameters, "
                f"got {q_val.size} and {p_val.size}"
            )
        return q_val, p_val

    def link_transforms_numeric(
        self, links: Sequence[str], q: Sequence[float] | np.ndarray,
        p: Sequence[float] | np.ndarray | None = None
    ) -> dict[str, np.ndarray]:
        """World poses (4, 4) of several links at ``q`` from one CasADi function (built once per
        tuple of links); ``p`` defaults to :meth:`parameter_values`."""
        names = tuple(links)
        if not names:
            return {}
        function = self._many.get(names)
        if function is None:
            stacked = ca.vertcat(*[self.link_pose(link) for link in names])
            function = self._many[names] = ca.Function("T_world_links", [self.q, self.p],
                                                       [stacked], ["q", "p"], ["T"])
        q_val, p_val = self._numeric(q, p)
        T = np.asarray(function(q_val, p_val), dtype=float).reshape(len(names), 4, 4)
        return dict(zip(names, T, strict=True))

    def com(self) -> ca.SX:
        """The (3, 1) world centre of mass [m] of the whole robot, an SX of :attr:`q` and
        :attr:`p` (memoized; see :mod:`casplan.mass`).

        Raises:
            RobotModelError: If no link of the robot has a mass.
        """
        if self._com is None:
            from casplan.mass import com_expression

            self._com = com_expression(self, self._robot.masses, self._robot.name)
        return self._com

    def com_function(self, jacobian: bool = False) -> ca.Function:
        """``Function("com", [q, p], [c])``: the centre of mass (3,) [m]; with ``jacobian``,
        ``[c, J]`` with its exact Jacobian J = ∂c/∂q (3, n_dof) [m per rad or m]; cached."""
        if jacobian not in self._com_functions:
            c = self.com()
            outputs, names = ([c, ca.jacobian(c, self.q)], ["c", "J"]) if jacobian else ([c], ["c"])
            self._com_functions[jacobian] = ca.Function(
                "com", [self.q, self.p], outputs, ["q", "p"], names
            )
        return self._com_functions[jacobian]

    def moving_links(self) -> list[str]:
        """Links whose world pose depends on :attr:`dofs` (URDF order; found once, a copy)."""
        if self._moving is None:
            self._moving = self._find_moving_links()
        return list(self._moving)

    def _find_moving_links(self) -> list[str]:
        chosen = set(self.dofs)
        if chosen & set(self._robot.base.dofs):
            return list(self._tree.links)
        moving: list[str] = []
        for link in self._tree.links:
            for joint in self._tree.path(link):
                driver = joint.name if joint.mimic is None else joint.mimic[0]
                if joint.movable and driver in chosen:
                    moving.append(link)
                    break
        return moving
