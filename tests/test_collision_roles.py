"""A split mesh in the ``auto`` collision mode: the hull against obstacles, the covering pieces
against the robot's other links — in the world's queries and in the certificate alike.

The UR5's forearm is concave (its hull over-fills it by 1.4 dm³): with one hull per link, goals of
the MotionBenchMaker UR5 set where the wrist folds back against the forearm read as
self-collisions; with pieces for self pairs they are free, while obstacles still meet the hull.
"""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

import casplan
from casplan import data
from casplan.check import trajectory_is_safe
from casplan.collision.decompose import COVER_EDGE, _outside
from casplan.collision.shapes import DEFAULT_VHACD, convex_sets

FOREARM, WRIST = "forearm_link", "wrist_2_link"


def _goal(scene: str, index: int) -> list[float]:
    problems = json.loads(data.mbm_file("ur5").read_text())["problems"][scene]
    (problem,) = [p for p in problems if p["index"] == index]
    return problem["goal"]


FOLDED = _goal("bookshelf_small", 9)
"""A goal whose wrist sits in the forearm hull's concavity (17 mm deep in the hull)."""


def _compile(q: list[float], mode: str, obstacles: list[dict] | None = None):
    spec = {
        "robot": {"model": str(data.robot_urdf("ur5")), "collision_mode": mode},
        "basic_info": {"n_steps": 2, "manip": "manipulator", "start_fixed": False},
        "costs": [{"type": "joint_vel", "params": {"coeffs": [1]}},
                  {"type": "collision", "params": {"coeffs": [10], "dist_pen": [0.01]}}],
        "init_info": {"type": "given_traj", "data": [q, q]},
        "scene": {"obstacles": obstacles or []},
    }
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return casplan.compile(spec)


@pytest.fixture(scope="module")
def split():
    return _compile(FOLDED, "auto")


def _self_distance(problem, a: str, b: str) -> float:
    world = problem.collision.world
    world.set_link_poses(problem.collision.link_poses(np.asarray(FOLDED)))
    found = [c.distance for c in world.contacts(0.05, obstacles=False)
             if {c.link_a, c.name_b} == {a, b}]
    return min(found, default=np.inf)


def test_auto_splits_the_forearm_into_a_hull_and_pieces(split):
    world = split.collision.world
    roles = [e.shape.role for e in world.link_entries(FOREARM)]
    assert roles.count("obstacles") == 1 and roles.count("self") >= 2
    assert [e.shape.role for e in world.link_entries(FOREARM, "obstacles")] == ["obstacles"]
    assert "obstacles" not in {e.shape.role for e in world.link_entries(FOREARM, "self")}
    assert {e.shape.role for e in world.link_entries(WRIST)} == {"both"}


def test_self_pairs_use_the_pieces(split):
    hull = _compile(FOLDED, "hull")
    assert _self_distance(hull, FOREARM, WRIST) < -0.005  # the hull holds the wrist
    assert _self_distance(split, FOREARM, WRIST) > 0.0
    assert not trajectory_is_safe(np.array([FOLDED, FOLDED]), hull).safe
    assert trajectory_is_safe(np.array([FOLDED, FOLDED]), split).safe


def test_the_forearm_pieces_cover_its_mesh_and_overfill_it_little():
    """Every point of the forearm's (subdivided) surface lies in a piece, the pieces are at most
    DEFAULT_VHACD's count, and their union over-fills the mesh by a few per cent (measured 3 %)
    where the hull over-fills it by half."""
    import trimesh

    path = data.robot_urdf("ur5").parent / "meshes" / "ur5" / "collision" / "forearm.stl"
    mesh = trimesh.load(path, force="mesh")
    hulls = [trimesh.convex.convex_hull(V) for V, _ in convex_sets(path, None, "pieces")]
    assert 2 <= len(hulls) <= DEFAULT_VHACD["maxConvexHulls"]
    V, _ = trimesh.remesh.subdivide_to_size(mesh.vertices, mesh.faces, COVER_EDGE)
    outside = np.min([_outside(h, V) for h in hulls], axis=0)
    assert outside.max() <= 1e-6
    lo, hi = mesh.bounds
    points = np.random.default_rng(0).uniform(lo, hi, size=(100_000, 3))
    in_pieces = np.min([_outside(h, points) for h in hulls], axis=0) <= 0.0
    union = in_pieces.mean() * np.prod(hi - lo)
    assert mesh.volume <= union <= 1.06 * mesh.volume
    assert mesh.convex_hull.volume > 1.5 * mesh.volume


def _inside_hull_outside_pieces(problem) -> np.ndarray:
    """A world point in the forearm's hull, 1 cm or more outside every piece (at FOLDED)."""
    import trimesh

    world = problem.collision.world
    T = problem.collision.link_poses(np.asarray(FOLDED))[FOREARM]
    (hull,) = [e.shape for e in world.link_entries(FOREARM, "obstacles")]
    pieces = [e.shape for e in world.link_entries(FOREARM, "self")]
    hull_mesh = trimesh.convex.convex_hull(hull.vertices)
    rng = np.random.default_rng(0)
    lo, hi = hull.vertices.min(axis=0), hull.vertices.max(axis=0)
    points = rng.uniform(lo, hi, size=(20000, 3))
    inside = _outside(hull_mesh, points) < -0.012
    outside = np.min([_outside(trimesh.convex.convex_hull(p.vertices), points) for p in pieces],
                     axis=0) > 0.012
    candidates = points[inside & outside]
    assert len(candidates), "the hull has no concavity 1 cm from its pieces"
    local = candidates[0]
    return T[:3, :3] @ local + T[:3, 3]


def test_obstacles_meet_the_hull(split):
    """A 5 mm ball in the hull's concavity, clear of every piece: the world reports the contact
    and the certificate refuses the trajectory."""
    centre = _inside_hull_outside_pieces(split)
    ball = {"name": "ball", "type": "sphere", "radius": 0.005,
            "pose": {"xyz": centre.tolist()}}
    problem = _compile(FOLDED, "auto", [ball])
    world = problem.collision.world
    world.set_link_poses(problem.collision.link_poses(np.asarray(FOLDED)))
    hits = [c for c in world.contacts(0.0, self_collision=False) if c.link_a == FOREARM]
    assert hits and min(c.distance for c in hits) < 0.0
    report = trajectory_is_safe(np.array([FOLDED, FOLDED]), problem)
    assert not report.safe and report.first_collision is not None
    assert report.first_collision["link"] == FOREARM


def test_certificate_pairs_are_their_definition(split):
    """Entry pairs of two links, neither entry a split mesh's hull, one link moving, the link
    pair not allowed by the ACM — each once, in (a < b) order."""
    from casplan.check import certificate_parts

    table, _ = certificate_parts(split)
    entries, acm, moving = table.world.entries, table.world.acm, set(table.links)
    expected = [(i, j) for i in range(len(entries)) for j in range(i + 1, len(entries))
                if "obstacles" not in (entries[i].shape.role, entries[j].shape.role)
                and (a := entries[i].shape.link) != (b := entries[j].shape.link)
                and (a in moving or b in moving) and not acm.is_allowed(a, b)]
    assert expected
    assert list(zip(table.self_a.tolist(), table.self_b.tolist(), strict=True)) == expected


def test_a_query_of_some_links_meets_obstacles_with_the_hull_only(split):
    """Asked for the forearm alone, the world meets a ball at one of its covering pieces with
    the hull, as a query of every link does — never with the pieces, which are checked against
    the robot's other links only."""
    world = split.collision.world
    world.set_link_poses(split.collision.link_poses(np.asarray(FOLDED)))
    piece = next(e for e in world.entries if e.shape.link == FOREARM and e.shape.role == "self")
    T = world.link_poses[FOREARM] @ piece.shape.T_link_shape
    centre = T[:3, :3] @ piece.shape.vertices.mean(axis=0) + T[:3, 3]
    ball = {"name": "ball", "type": "sphere", "radius": 0.02, "pose": {"xyz": centre.tolist()}}
    problem = _compile(FOLDED, "auto", [ball])
    world = problem.collision.world
    world.set_link_poses(problem.collision.link_poses(np.asarray(FOLDED)))
    roles = {e.shape.index: e.shape.role for e in world.entries if e.shape.link == FOREARM}
    alone = [c for c in world.contacts(0.01, self_collision=False, links=[FOREARM])]
    every = [c for c in world.contacts(0.01, self_collision=False) if c.link_a == FOREARM]
    assert alone and {roles[c.shape_a] for c in alone} == {"obstacles"}
    assert sorted(c.shape_a for c in alone) == sorted(c.shape_a for c in every)
