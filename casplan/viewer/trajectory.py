"""What the viewer shows of a trajectory, computed once per trajectory: link poses, the
end-effector path, the targets and the contacts at every waypoint.

Everything is computed in the caller's thread (the one that solves), so GUI callbacks only move
scene handles and never touch CasADi functions or the collision world.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from casplan.scene import pose_matrix
from casplan.viewer.contacts import ShownContact, contacts_along

TOOL_HINTS = ("tool", "tcp", "ee", "hand", "grasp")
"""Name parts that mark a tool frame among the links rigidly attached to the last joint."""


@dataclass(frozen=True)
class Target:
    """A target pose, shown as a frame: ``T_world`` (4, 4) and the term that asks for it."""

    name: str
    T_world: np.ndarray


@dataclass
class TrajectoryView:
    """A trajectory as the viewer shows it.

    Attributes:
        trajectory: (n_steps, n_dof) DOF values [rad or m].
        links: Names of the links with poses, the order of ``T_world_link``.
        T_world_link: (n_steps, n_links, 4, 4) link poses [m].
        ee_link: The link whose origin traces the path.
        ee_path: (n_steps, 3) positions of ``ee_link`` [m].
        contacts: Per waypoint, the contacts closest first.
    """

    trajectory: np.ndarray
    links: list[str]
    T_world_link: np.ndarray
    ee_link: str
    ee_path: np.ndarray
    contacts: list[list[ShownContact]] = field(default_factory=list)

    @property
    def n_steps(self) -> int:
        return int(self.trajectory.shape[0])


def _deepest_joint(problem):
    tree = problem.robot.tree
    joints = [j for j in tree.joints.values() if j.name in set(problem.dofs)]
    return max(joints, key=lambda j: len(tree.path(j.child)), default=None)


def end_effector(problem) -> str:
    """The link whose path is drawn.

    The link of the first ``pose`` or ``cart_vel`` term; otherwise, among the links fixed to the
    deepest optimized joint's child, the first whose name suggests a tool frame
    (:data:`TOOL_HINTS`), else that child itself; the root link when no joint is optimized.
    """
    for term in problem.spec.terms:
        link = getattr(term.params, "link", None)
        if term.type in ("pose", "cart_vel") and link:
            return link
    tree = problem.robot.tree
    joint = _deepest_joint(problem)
    if joint is None:
        return tree.root
    fixed = [link for link in tree.links if link != joint.child and _fixed_below(tree, link,
                                                                                  joint.child)]
    for hint in TOOL_HINTS:
        hits = [link for link in fixed if hint in link.lower()]
        if hits:
            return hits[0]
    return joint.child


def _fixed_below(tree, link: str, ancestor: str) -> bool:
    """Whether ``link`` hangs from ``ancestor`` through fixed joints only."""
    current = link
    while current != ancestor:
        joint = tree.parent_joint.get(current)
        if joint is None or joint.movable:
            return False
        current = joint.parent
    return True


def targets(problem) -> list[Target]:
    """Pose targets of the spec's ``pose`` terms, and of ``joint`` terms at the end effector.

    A joint target is shown as the end effector's pose at the target values.
    """
    out: list[Target] = []
    kin = problem.robot.kinematics(list(problem.dofs))
    ee = end_effector(problem)
    names = [t.name for t in problem.terms]
    for term, name in zip(problem.spec.terms, names, strict=False):
        params = term.params
        if term.type == "pose":
            out.append(Target(name, pose_matrix(params.xyz, params.wxyz)))
        elif term.type == "joint" and len(getattr(params, "vals", None) or []) == problem.n_dof:
            out.append(Target(name, kin.link_transform_numeric(ee, params.vals)))
    return out


def trajectory_view(problem, trajectory: np.ndarray, links: list[str],
                    with_contacts: bool = True) -> TrajectoryView:
    """Poses of ``links`` and the end effector at every waypoint, and the contacts there.

    Args:
        problem: The compiled problem (robot, DOFs, scene, collision terms).
        trajectory: (n_steps, n_dof) DOF values [rad or m].
        links: The links to pose (those with visuals).
        with_contacts: Query the collision world at every waypoint.
    """
    traj = np.asarray(trajectory, float).reshape(-1, problem.n_dof)
    kin = problem.robot.kinematics(list(problem.dofs))
    p = kin.parameter_values()
    ee = end_effector(problem)
    T = np.array([[kin.link_transform_numeric(link, q, p) for link in links] for q in traj])
    T = T.reshape(len(traj), len(links), 4, 4)
    path = np.array([kin.link_transform_numeric(ee, q, p)[:3, 3] for q in traj])
    contacts = contacts_along(problem, traj) if with_contacts else [[] for _ in traj]
    return TrajectoryView(traj, list(links), T, ee, path, contacts)
