"""Collision geometry and signed distances: FCL shapes, robot link shapes, the ACM, worlds.

Typical use::

    world = CollisionWorld(robot, Scene.load("table.yaml"))
    world.set_link_poses(world.poses_at(q, "rightarm"))
    for c in world.contacts(max_distance=0.05):
        ...  # c.distance, c.normal (from c.link_a to c.name_b), c.point_a_local
"""

from casplan.collision.acm import AllowedCollisionMatrix, adjacent_pairs, rigid_groups
from casplan.collision.closed_form import point_box, point_cylinder, sphere_capsule, sphere_sphere
from casplan.collision.distance import (
    collide_normal,
    contact_normal,
    pair_distance,
    signed_distance,
)
from casplan.collision.pairs import Contact
from casplan.collision.robot_geometry import LinkShape, link_shapes
from casplan.collision.shapes import (
    MeshError,
    Shape,
    box_shape,
    cache_dir,
    capsule_shape,
    clear_memory_cache,
    convex_geometry,
    convex_sets,
    convex_shape,
    cylinder_shape,
    mesh_shapes,
    obstacle_shapes,
    sphere_shape,
)
from casplan.collision.swept import SweptContact, support_point, swept_alpha, swept_object
from casplan.collision.world import CollisionWorld

__all__ = [
    "AllowedCollisionMatrix",
    "CollisionWorld",
    "Contact",
    "LinkShape",
    "MeshError",
    "Shape",
    "SweptContact",
    "adjacent_pairs",
    "box_shape",
    "cache_dir",
    "capsule_shape",
    "clear_memory_cache",
    "collide_normal",
    "contact_normal",
    "convex_geometry",
    "convex_sets",
    "convex_shape",
    "cylinder_shape",
    "link_shapes",
    "mesh_shapes",
    "obstacle_shapes",
    "pair_distance",
    "point_box",
    "point_cylinder",
    "rigid_groups",
    "signed_distance",
    "sphere_capsule",
    "sphere_shape",
    "sphere_sphere",
    "support_point",
    "swept_alpha",
    "swept_object",
]
