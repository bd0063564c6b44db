"""Mass properties from the URDF inertials: link masses, total mass, whole-body centre of mass.

The centre of mass is a CasADi expression of a group's DOFs (the other DOFs are parameters, as
for link poses):

.. math::

    c(q, p) = \\frac{1}{M} \\sum_L m_L\\, T_{world,L}(q, p)\\, \\bar c_L, \\qquad M = \\sum_L m_L,

where :math:`\\bar c_L` is the origin of link L's ``<inertial>`` frame in the link frame
(homogeneous) and :math:`m_L` its mass [kg]. Its Jacobian is CasADi's exact one.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import casadi as ca
import numpy as np

from casplan.errors import RobotModelError


class LinkPoses(Protocol):
    """What the centre of mass needs of a group's kinematics: symbolic link poses."""

    def link_pose(self, link: str) -> ca.SX: ...




@dataclass(frozen=True)
class LinkMass:
    """One link's mass and the position of its centre of mass.

    Attributes:
        link: Link name.
        mass: Mass [kg], positive.
        com: (3,) origin of the ``<inertial>`` frame in the link frame [m].
    """

    link: str
    mass: float
    com: np.ndarray


def total_mass(masses: list[LinkMass]) -> float:
    """Σ m_L [kg]."""
    return float(sum(m.mass for m in masses))


def com_expression(kin: LinkPoses, masses: list[LinkMass], robot_name: str) -> ca.SX:
    """The (3, 1) world centre of mass [m] as an SX expression of ``kin.q`` and ``kin.p``.

    Raises:
        RobotModelError: If no link has a mass.
    """
    total = total_mass(masses)
    if not total > 0.0:
        raise RobotModelError(
            f"robot {robot_name} has no link with a positive <inertial> mass: "
            "its centre of mass is undefined"
        )
    weighted = ca.SX.zeros(3, 1)
    for m in masses:
        T = kin.link_pose(m.link)
        weighted += m.mass * (T[:3, 3] + ca.mtimes(T[:3, :3], ca.DM(m.com)))
    return weighted / total
