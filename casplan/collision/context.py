"""The collision side of one problem: its world, the moving links' FK, and the options.

Every problem has a :class:`CollisionContext`, whether or not it has a collision term: the dense
safety check, the start-in-collision warning and the viewer's contacts use it. Its world is built
on first use (loading link geometry costs time a problem without collision may never spend).

Obstacle poses are the one thing that may change after a problem is built: move them through
:meth:`CollisionContext.move_obstacle` (or add and remove obstacles), which bumps
:attr:`CollisionContext.version`; the world's caches key on it, so the next evaluation sees the
new scene without rebuilding anything.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from casplan.collision.acm import AllowedCollisionMatrix
from casplan.collision.kinematics import LinkJacobians, link_jacobians
from casplan.collision.pairs import Contact
from casplan.collision.world import CollisionWorld
from casplan.scene import Obstacle, Scene

if TYPE_CHECKING:
    from casplan.kinematics import Kinematics
    from casplan.robot import Robot

TOUCH_SLACK = 1e-9
"""[m]: a row of :meth:`CollisionContext.penetrating_rows` is queried unless the bounds keep
every pair this far apart (their sums in another order than the query's: rounding must not
hide a touching pair)."""


@dataclass(frozen=True)
class CollisionOptions:
    """How a problem's collision world is built (from the spec's ``robot`` section).

    Attributes:
        acm: Allowed collision matrix (None: adjacent links and the SRDF's pairs).
        mode: ``hull`` or ``pieces`` for mesh links.
        per_link: Per-link mode overrides.
        urdf: Another URDF supplying the collision elements (e.g. a sphere model).
    """

    acm: AllowedCollisionMatrix | None = None
    mode: str = "hull"
    per_link: Mapping[str, str] | None = None
    urdf: Path | None = None


class CollisionContext:
    """World, link Jacobians and options of one problem (see the module docstring).

    Args:
        robot: The robot.
        scene: The obstacles.
        kinematics: FK of the problem's DOFs (other joints fixed at their build-time values).
        n_steps: Waypoints of the problem (the Jacobians are mapped over them).
        options: How the world is built.
    """

    def __init__(self, robot: Robot, scene: Scene, kinematics: Kinematics, n_steps: int,
                 options: CollisionOptions | None = None) -> None:
        self.robot, self.scene, self.kinematics = robot, scene, kinematics
        self.n_steps = n_steps
        self.options = options or CollisionOptions()
        self.params = kinematics.parameter_values()
        """Values of the kinematic parameters (joints outside the group)."""
        self._world: CollisionWorld | None = None
        self._jacobians: LinkJacobians | None = None
        self._poser: LinkJacobians | None = None
        self._subsets: dict[tuple[str, ...], LinkJacobians] = {}

    @property
    def world(self) -> CollisionWorld:
        """The FCL world (built on first use; links that do not move are placed once)."""
        if self._world is None:
            o = self.options
            world = CollisionWorld(self.robot, self.scene, acm=o.acm, mode=o.mode,
                                   per_link=dict(o.per_link) if o.per_link else None, urdf=o.urdf)
            moving = set(self.moving_links(world))
            q0 = np.zeros(self.kinematics.n_dof)
            static = [k for k in world.links if k not in moving]
            world.set_link_poses(self.kinematics.link_transforms_numeric(static, q0, self.params))
            self._world = world
        return self._world

    @property
    def built(self) -> bool:
        """Whether the world has been built (nothing collision-related ran yet when not)."""
        return self._world is not None

    def moving_links(self, world: CollisionWorld | None = None) -> list[str]:
        """The world's links that move with the problem's DOFs."""
        world = world or self.world
        return [link for link in self.kinematics.moving_links() if link in world.links]

    @property
    def jacobians(self) -> LinkJacobians:
        """Poses and pose derivatives of the moving links, mapped over the waypoints."""
        if self._jacobians is None:
            self._jacobians = link_jacobians(self.kinematics, self.moving_links(), self.n_steps)
        return self._jacobians

    def jacobians_of(self, links: tuple[str, ...]) -> LinkJacobians:
        """Like :attr:`jacobians`, for the moving links among ``links`` only (built once per
        selection: a collision term restricted to some links)."""
        found = self._subsets.get(links)
        if found is None:
            chosen = [k for k in self.moving_links() if k in set(links)]
            found = self._subsets[links] = link_jacobians(self.kinematics, chosen, self.n_steps)
        return found

    @property
    def poser(self) -> LinkJacobians:
        """Poses of the moving links at any number of configurations (the dense check's)."""
        if self._poser is None:
            self._poser = link_jacobians(self.kinematics, self.moving_links(), 1)
        return self._poser

    def link_poses(self, q: np.ndarray) -> dict[str, np.ndarray]:
        """World poses ``T_world_link`` of the moving links at one configuration q (n_dof,)."""
        T = self.poser.poses_many(np.asarray(q, float).reshape(1, -1), self.params)[0]
        return {link: T[k] for k, link in enumerate(self.poser.links)}

    def contacts_at(self, q: np.ndarray, max_distance: float, self_collision: bool = True
                    ) -> list[Contact]:
        """Every checked pair closer than ``max_distance`` [m] at configuration q."""
        self.world.set_link_poses(self.link_poses(q))
        return self.world.contacts(max_distance, self_collision=self_collision,
                                   links=self.poser.links)

    def penetrating(self, q: np.ndarray) -> list[Contact]:
        """Every checked pair that penetrates (signed distance < 0) at configuration q."""
        return [c for c in self.contacts_at(q, 0.0) if c.distance < 0.0]

    def penetrating_rows(self, Q: np.ndarray) -> list[list[Contact]]:
        """:meth:`penetrating` at each row of Q (n, n_dof); a row where the bounds rule out
        every pair (obstacles and self, at :data:`TOUCH_SLACK`) is not queried — the world's
        link poses are left at the last row all the same."""
        Q = np.asarray(Q, float).reshape(-1, self.kinematics.n_dof)
        links = self.poser.links
        T = self.poser.poses_many(Q, self.params)
        world = self.world
        may = (world.obstacles_near(T, links, TOUCH_SLACK)
               | world.self_pairs_near(T, links, TOUCH_SLACK, links))
        found = [self.penetrating(q) if near else [] for q, near in zip(Q, may, strict=True)]
        if len(Q) and not may[-1]:
            world.set_link_poses(dict(zip(links, T[-1], strict=True)))
        return found

    def first_collision(self, q: np.ndarray) -> Contact | None:
        """The deepest penetrating pair at configuration q, or None."""
        found = self.penetrating(q)
        return min(found, key=lambda c: c.distance) if found else None

    # ------------------------------------------------------------------ the scene may change

    @property
    def version(self) -> int:
        """Bumped by every obstacle change; the world's caches key on it."""
        return self.world.obstacle_version

    def move_obstacle(self, name: str, T_world: Any) -> None:
        """Move obstacle ``name`` to the world pose ``T_world`` (4, 4); nothing is rebuilt.

        Raises:
            CasplanError: An unknown obstacle (with a hint) or a pose that is not a finite
                rigid transform.
        """
        self.world  # noqa: B018 -- a world built later would read the new pose anyway
        self.scene.set_pose(name, T_world)

    def add_obstacle(self, obstacle: Obstacle) -> None:
        """Add an obstacle to the scene (its FCL pieces are built once, now)."""
        self.world  # noqa: B018
        self.scene.add(obstacle)

    def remove_obstacle(self, name: str) -> Obstacle:
        """Remove obstacle ``name`` from the scene and return it."""
        self.world  # noqa: B018
        return self.scene.remove(name)
