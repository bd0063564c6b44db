"""A sampled collision-free path as a last start: RRT-Connect in joint space.

When every optimizer start ends in a local minimum (a link on the wrong side of a shelf board or
a cage bar), a path found by sampling gives the SQP a start that is already collision-free at
its samples; the SQP then smooths it and restores the margins, and the dense check decides, as
for every start.

- **Checks** (:class:`BatchChecker`): many configurations at once. One FK call gives every
  moving link's pose; the oriented boxes of every link shape and obstacle piece (separating
  axes: the 6 face normals) and the bounding spheres of the checked self pairs rule out most
  pairs in numpy; the pairs left are tested with ``fcl.collide`` (boolean GJK), stopping at
  the first that touches (the ACM's pairs excepted).
- **RRT-Connect** (Kuffner & LaValle 2000): two trees, from the start and from the goal; each
  round extends one toward a uniform sample (steps of at most :data:`STEP` in every joint,
  edges checked every :data:`RESOLUTION`) and then greedily connects the other to the new
  node. Seeded: a problem's search repeats.
- **The path**: random shortcuts (edges checked the same way), then :func:`resample`: n_steps
  waypoints evenly spaced along it in joint space (max norm), the start and goal included.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import fcl
import numpy as np

from casplan.collision.pairs import link_boxes, obb_gap

if TYPE_CHECKING:
    from casplan.problem import Problem

STEP = 0.3
"""Largest joint change of one tree extension [rad or m]."""
RESOLUTION = 0.03
"""Largest joint change between the checked samples of an edge [rad or m]."""
SHORTCUTS = 60
"""Random shortcut tries on a found path."""


class BatchChecker:
    """Whether configurations of a problem's DOFs are collision-free (see the module docstring).

    Args:
        problem: The compiled problem: its moving links, obstacles, self pairs and ACM.
    """

    def __init__(self, problem: Problem) -> None:
        context = problem.collision
        self.context, self.world = context, context.world
        self.links = context.poser.links
        index = {link: k for k, link in enumerate(self.links)}
        entries = [e for link in self.links for e in self.world.link_entries(link)]
        self.against = np.array([e.shape.role != "self" for e in entries], dtype=bool)
        self.owner = np.array([index[e.shape.link] for e in entries], dtype=np.int64)
        self.box_c, self.box_h = link_boxes([e.shape for e in entries])
        obstacles = self.world.obstacles
        self.o_R, self.o_c, self.o_h = obstacles.R, obstacles.c, obstacles.h
        self._self_pairs(entries)
        self.objects = [fcl.CollisionObject(e.shape.make_geometry(), fcl.Transform())
                        for e in entries]
        self.offsets = [e.shape.T_link_shape for e in entries]
        self.obstacle_objects = [e.obj for e in self.world.obstacle_entries]
        self.checks = 0
        """Configurations checked so far."""

    def _self_pairs(self, entries: list) -> None:
        """The checked self pairs among the moving links' shapes (entry rows into ``entries``),
        and pairs with a link that does not move (its box at its fixed world pose)."""
        slot_row = {e.slot: k for k, e in enumerate(entries)}
        I, J = self.world.self_pairs()
        fixed = {e.slot: e for e in self.world.entries if e.slot not in slot_row}
        moving_pairs, static_pairs = [], []
        for i, j in zip(I.tolist(), J.tolist(), strict=True):
            if i in slot_row and j in slot_row:
                moving_pairs.append((slot_row[i], slot_row[j]))
            elif i in slot_row or j in slot_row:
                a, b = (i, j) if i in slot_row else (j, i)
                static_pairs.append((slot_row[a], b))
        self.pairs = np.array(moving_pairs, dtype=np.int64).reshape(-1, 2)
        rows = [r for r, _ in static_pairs]
        self.static_rows = np.array(rows, dtype=np.int64)
        boxes = [self._world_box(fixed[b]) for _, b in static_pairs]
        self.static_objects = [self._placed(fixed[b]) for _, b in static_pairs]
        self.static_R = np.array([b[0] for b in boxes]).reshape(-1, 3, 3)
        self.static_c = np.array([b[1] for b in boxes]).reshape(-1, 3)
        self.static_h = np.array([b[2] for b in boxes]).reshape(-1, 3)

    def _placed(self, entry) -> fcl.CollisionObject:
        T = self.world.link_poses[entry.shape.link] @ entry.shape.T_link_shape
        return fcl.CollisionObject(entry.shape.make_geometry(), fcl.Transform(T[:3, :3], T[:3, 3]))

    def _world_box(self, entry) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        T = self.world.link_poses[entry.shape.link]
        c, h = link_boxes([entry.shape])
        return T[:3, :3], T[:3, :3] @ c[0] + T[:3, 3], h[0]

    def _boxes(self, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(n, E, 3, 3) rotations, (n, E, 3) centres of the link shapes' boxes, and the poses."""
        T = self.context.poser.poses_many(Q, self.context.params)  # (n, L, 4, 4)
        Te = T[:, self.owner]
        R = Te[..., :3, :3]
        c = np.einsum("neij,ej->nei", R, self.box_c) + Te[..., :3, 3]
        return R, c, T

    def _candidates(self, R: np.ndarray, c: np.ndarray) -> list[np.ndarray]:
        """Per pair kind, (n, pairs) masks of the pairs the box bounds do not rule out: link
        shape × obstacle piece, moving × moving shape, moving × fixed shape."""
        n, E = c.shape[:2]
        m = len(self.o_c)
        out = [np.zeros((n, E * m), dtype=bool), np.zeros((n, len(self.pairs)), dtype=bool),
               np.zeros((n, len(self.static_rows)), dtype=bool)]
        if m:
            Ra = np.repeat(R, m, axis=1).reshape(-1, 3, 3)
            ca = np.repeat(c, m, axis=1).reshape(-1, 3)
            ha = np.tile(np.repeat(self.box_h, m, axis=0), (n, 1))
            Rb, cb, hb = (np.tile(x, (n * E,) + (1,) * (x.ndim - 1))
                          for x in (self.o_R, self.o_c, self.o_h))
            out[0] = ((obb_gap(Ra, ca, ha, Rb, cb, hb) <= 0.0).reshape(n, E, m)
                      & self.against[None, :, None]).reshape(n, -1)
        if len(self.pairs):
            A, B = self.pairs[:, 0], self.pairs[:, 1]
            gap = obb_gap(R[:, A].reshape(-1, 3, 3), c[:, A].reshape(-1, 3),
                          np.tile(self.box_h[A], (n, 1)), R[:, B].reshape(-1, 3, 3),
                          c[:, B].reshape(-1, 3), np.tile(self.box_h[B], (n, 1)))
            out[1] = (gap <= 0.0).reshape(n, -1)
        if len(self.static_rows):
            rows = self.static_rows
            gap = obb_gap(R[:, rows].reshape(-1, 3, 3), c[:, rows].reshape(-1, 3),
                          np.tile(self.box_h[rows], (n, 1)), np.tile(self.static_R, (n, 1, 1)),
                          np.tile(self.static_c, (n, 1)), np.tile(self.static_h, (n, 1)))
            out[2] = (gap <= 0.0).reshape(n, -1)
        return out

    def _collides(self, k: int, T: np.ndarray, masks: list[np.ndarray]) -> bool:
        """Whether configuration k (link poses T (L, 4, 4)) has a colliding candidate pair
        (``fcl.collide``, stopping at the first)."""
        placed: set[int] = set()

        def obj(row: int):
            if row not in placed:
                Tw = T[self.owner[row]] @ self.offsets[row]
                self.objects[row].setRotation(Tw[:3, :3])
                self.objects[row].setTranslation(Tw[:3, 3])
                placed.add(row)
            return self.objects[row]

        m = len(self.o_c)
        for flat in np.flatnonzero(masks[0][k]).tolist():
            if _touch(obj(flat // m), self.obstacle_objects[flat % m]):
                return True
        for p in np.flatnonzero(masks[1][k]).tolist():
            a, b = self.pairs[p]
            if _touch(obj(int(a)), obj(int(b))):
                return True
        for p in np.flatnonzero(masks[2][k]).tolist():
            if _touch(obj(int(self.static_rows[p])), self.static_objects[p]):
                return True
        return False

    def free(self, Q: np.ndarray, stop_at_first: bool = False) -> np.ndarray:
        """(n,) True where configuration Q[k] (n_dof,) is collision-free.

        With ``stop_at_first``, the configurations after the first colliding one are reported
        as colliding without being checked (an edge is blocked by its first collision).
        """
        Q = np.atleast_2d(np.asarray(Q, float))
        R, c, T = self._boxes(Q)
        masks = self._candidates(R, c)
        maybe = np.asarray(masks[0].any(axis=1) | masks[1].any(axis=1) | masks[2].any(axis=1))
        out = np.ones(len(Q), dtype=bool)
        for k in range(len(Q)):
            self.checks += 1
            if maybe[k] and self._collides(k, T[k], masks):
                out[k] = False
                if stop_at_first:
                    out[k:] = False
                    break
        return out

    def edge_free(self, a: np.ndarray, b: np.ndarray) -> bool:
        """Whether the straight edge a → b is free at samples at most RESOLUTION apart."""
        steps = max(1, int(np.ceil(float(np.abs(b - a).max()) / RESOLUTION)))
        f = np.linspace(0.0, 1.0, steps + 1)[1:]
        return bool(self.free(a + f[:, None] * (b - a), stop_at_first=True).all())


_REQUEST = fcl.CollisionRequest()


def _touch(a: fcl.CollisionObject, b: fcl.CollisionObject) -> bool:
    """Whether two FCL objects intersect (boolean GJK)."""
    return fcl.collide(a, b, _REQUEST, fcl.CollisionResult()) > 0


class _Tree:
    def __init__(self, root: np.ndarray, capacity: int) -> None:
        self.nodes = np.zeros((capacity, root.size))
        self.nodes[0] = root
        self.parent = np.full(capacity, -1, dtype=np.int64)
        self.size = 1

    def nearest(self, q: np.ndarray) -> int:
        return int(np.abs(self.nodes[: self.size] - q).max(axis=1).argmin())

    def add(self, q: np.ndarray, parent: int) -> int:
        self.nodes[self.size], self.parent[self.size] = q, parent
        self.size += 1
        return self.size - 1

    def path(self, k: int) -> list[np.ndarray]:
        out = []
        while k >= 0:
            out.append(self.nodes[k])
            k = int(self.parent[k])
        return out


def _steer(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    d = float(np.abs(b - a).max())
    return b if d <= STEP else a + (b - a) * (STEP / d)


def _extend(tree: _Tree, q: np.ndarray, checker: BatchChecker) -> tuple[int, bool]:
    """Grow ``tree`` one step toward q: (new node or -1, whether q itself was reached)."""
    near = tree.nearest(q)
    new = _steer(tree.nodes[near], q)
    if not checker.edge_free(tree.nodes[near], new):
        return -1, False
    return tree.add(new, near), bool(np.array_equal(new, q))


def _connect(tree: _Tree, q: np.ndarray, checker: BatchChecker) -> int:
    """Grow ``tree`` toward q until it is reached (its node) or blocked (-1)."""
    while tree.size < len(tree.nodes):
        node, reached = _extend(tree, q, checker)
        if node < 0:
            return -1
        if reached:
            return node
    return -1


def rrt_connect(checker: BatchChecker, start: np.ndarray, goal: np.ndarray, lower: np.ndarray,
                upper: np.ndarray, rng: np.random.Generator, max_time: float,
                max_nodes: int = 4000) -> list[np.ndarray] | None:
    """A collision-free joint-space path start → goal (its nodes), or None within the budget."""
    if not checker.free(np.vstack([start, goal])).all():
        return None
    if checker.edge_free(start, goal):
        return [start, goal]
    trees = (_Tree(start, max_nodes), _Tree(goal, max_nodes))
    t0 = time.perf_counter()
    a, b = 0, 1
    while time.perf_counter() - t0 < max_time and trees[a].size < max_nodes:
        node, _ = _extend(trees[a], rng.uniform(lower, upper), checker)
        if node >= 0:
            other = _connect(trees[b], trees[a].nodes[node], checker)
            if other >= 0:
                first, second = trees[a].path(node)[::-1], trees[b].path(other)[1:]
                path = first + second
                return path if a == 0 else path[::-1]
        a, b = b, a
    return None


def shortcut(path: list[np.ndarray], checker: BatchChecker, rng: np.random.Generator,
             tries: int = SHORTCUTS) -> list[np.ndarray]:
    """The path with random chords i → j replacing its nodes between, where the chord is free."""
    path = list(path)
    for _ in range(tries):
        if len(path) <= 2:
            break
        i, j = sorted(rng.choice(len(path), 2, replace=False).tolist())
        if j - i > 1 and checker.edge_free(path[i], path[j]):
            path = path[: i + 1] + path[j:]
    return path


def resample(path: list[np.ndarray], n_steps: int) -> np.ndarray:
    """(n_steps, n_dof) points evenly spaced along the path (max norm), ends included."""
    P = np.array(path)
    seg = np.abs(np.diff(P, axis=0)).max(axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] <= 0.0:
        return np.repeat(P[:1], n_steps, axis=0)
    at = np.linspace(0.0, s[-1], n_steps)
    return np.column_stack([np.interp(at, s, P[:, j]) for j in range(P.shape[1])])


def sampled_path(problem: Problem, goal: np.ndarray, seed: int = 0, max_time: float = 2.0
                 ) -> np.ndarray | None:
    """An (n_steps, n_dof) initial trajectory along a sampled collision-free path, or None.

    Continuous joints are sampled within ±2π.
    """
    checker = BatchChecker(problem)
    lower = np.clip(problem.kinematics.lower, -2 * np.pi, 2 * np.pi)
    upper = np.clip(problem.kinematics.upper, -2 * np.pi, 2 * np.pi)
    rng = np.random.default_rng(seed)
    start = np.asarray(problem.start, float)
    path = rrt_connect(checker, start, np.asarray(goal, float), lower, upper, rng, max_time)
    if path is None:
        return None
    return resample(shortcut(path, checker, rng), problem.n_steps)
