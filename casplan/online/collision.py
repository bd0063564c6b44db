"""A collision term's rows for online replanning: the same rows as its CollisionBlock, fast.

:class:`FastCollisionRows` stands in for a :class:`casplan.collision.linearization.CollisionBlock`
(same slots, row metadata and Jacobian pattern) and reads the same collision world, so it sees
every obstacle change made through :meth:`casplan.collision.CollisionContext.move_obstacle`.
What it does differently, per evaluation of a whole trajectory:

1. **Poses** of every collision link at every waypoint in one buffered CasADi call
   (:class:`casplan.online.kinematics.TrajectoryPoses`); Jacobians only where a contact is.
2. **Exact cheap bounds, all pairs at once** (compiled with the poses,
   :func:`casplan.online.closed.bounds_extra`). Each link shape's bounding sphere (around its
   core points) at both ends of a segment lies in one box; its gap to an obstacle piece's exact
   AABB (tested per axis, which the Euclidean gap implies), and for self pairs the larger of
   the bounding-sphere bound ``|c_a − c_b| − r_a − r_b`` and the gap of the shapes' world AABBs,
   are lower bounds of the distance: a pair whose bound reaches the query distance is skipped
   without any FCL object.
3. **Closed forms where shapes allow**: a cylinder on a link that only translates (its rotation
   does not depend on q) against a cylinder obstacle with a parallel axis, moving across it —
   the gantry's estop zone against the human — is exact in closed form, swept or not
   (:mod:`casplan.online.cylinders`; the general path sweeps a cylinder's circumscribed 16-gon
   prism, up to r/cos(π/16) − r farther out).
4. **Everything else** goes to FCL as the block would: swept pairs through
   :meth:`casplan.collision.CollisionWorld.swept_contacts` (the link's own query), discrete and
   self pairs through :func:`casplan.collision.pair_distance` on FCL objects kept for the rows'
   life.

Rows are filled by :class:`casplan.online.slots.SlotFiller` exactly as the block fills them.
Only blocks without subdivided sweeps (``max_sweep_step`` infinite) are supported
(:meth:`FastCollisionRows.supports`).
"""

from __future__ import annotations

import math
import time

import numpy as np

from casplan.blocks import DEFAULT_OPTIONS, BlockSource, EvalOptions
from casplan.collision.linearization import CollisionBlock
from casplan.online import fallback
from casplan.online.closed import CylinderPair, bounds_extra
from casplan.online.cylinders import AXIAL_TOL, PARALLEL_TOL
from casplan.online.kinematics import TrajectoryPoses
from casplan.online.slots import Chosen, Found, SlotFiller


class FastCollisionRows:
    """The rows of one collision block, evaluated fast (see the module docstring).

    Args:
        block: The problem's collision block (its slots, world and parameters are used).
        kinematics: The problem's kinematics (for the compiled pose and bound Functions).

    Attributes:
        stats: Pair-runs answered in closed form, by FCL (discrete and self pairs) and by swept
            FCL queries (accumulated).
        last: The contacts that filled rows at the last evaluation (:class:`Chosen`).
        seconds: Time spent in :meth:`evaluate` [s] (accumulated).
    """

    source = BlockSource.COLLISION

    def __init__(self, block: CollisionBlock, kinematics) -> None:
        self.block, self.world, self.query = block, block.world, block.query
        self.n_rows, self.kinds, self.weights = block.n_rows, block.kinds, block.weights
        self.groups, self.labels = block.groups, block.labels
        self.jac_rows, self.jac_cols = block.jac_rows, block.jac_cols
        self.n_dof = block.n_dof
        self.links = list(block.jacobians.links)
        n_steps = block.jacobians.n_steps
        self.filler = SlotFiller(block.slots, self.n_dof, self.n_rows, len(self.jac_rows))
        self.shapes = fallback.Shapes(self.world, self.links)
        self._runs(block)
        self._self_pairs()
        sh = self.shapes
        self._self_steps = self.t0[self._self] if self._pairs else np.zeros(0, np.int64)
        obstacle_runs = self._swept if self._swept.size else self._discrete
        self._obstacle_runs = obstacle_runs
        extra = bounds_extra(sh.shapes, sh.link, sh.static, sh.static_T, self._pairs,
                             self._self_steps.tolist(), self.t0[obstacle_runs].tolist(),
                             self.t1[obstacle_runs].tolist())
        self.poses = TrajectoryPoses(kinematics, self.links, n_steps, block.p_value, [extra])
        self._clipped = bool(self.fixed0[obstacle_runs].any() or
                             self.fixed1[obstacle_runs].any())
        self._cylinders = {
            e: CylinderPair(kinematics, shape, self.t0[obstacle_runs], self.t1[obstacle_runs],
                            n_steps, block.p_value, self._clipped)
            for e, shape in enumerate(sh.shapes)
            if shape.kind == "cylinder" and obstacle_runs.size
            and self.poses.translation_row(shape.link) is not None}
        self.stats = {"closed_form": 0, "fcl": 0, "swept_fcl": 0}
        self.last = Chosen(np.zeros(0, np.int64), np.zeros(0), np.zeros((0, 3)),
                           np.zeros((0, 3)), ())
        self.seconds = 0.0
        self._version = -1
        self._found = Found(2 * self.n_dof)

    @staticmethod
    def supports(block: object) -> bool:
        """Whether ``block`` is a collision block these rows can stand in for: one without
        subdivided sweeps and without a ``links`` subset (whose self pairs are only those
        between two listed links; these rows pair a moving link with every other link)."""
        return (isinstance(block, CollisionBlock) and not math.isfinite(block.max_sweep_step)
                and block.pair_links is None)

    def _runs(self, block: CollisionBlock) -> None:
        kinds = [s.kind for s in block.slots]
        self._swept = np.array([i for i, k in enumerate(kinds) if k == "swept"], np.int64)
        self._discrete = np.array([i for i, k in enumerate(kinds) if k == "obstacle"], np.int64)
        self._self = np.array([i for i, k in enumerate(kinds) if k == "self"], np.int64)
        self.t0 = np.array([s.step for s in block.slots], np.int64)
        self.t1 = np.array([s.step1 for s in block.slots], np.int64)
        self.fixed0 = np.array([s.fixed0 for s in block.slots], bool)
        self.fixed1 = np.array([s.fixed1 for s in block.slots], bool)

    def _self_pairs(self) -> None:
        """Shape pairs of different links not allowed by the ACM, the first one moving; the
        second indexes the moving shapes, then the static ones."""
        sh, acm = self.shapes, self.world.acm
        every = sh.shapes + sh.static
        self._pairs = [(a, b) for a in range(len(sh.shapes)) for b in range(a + 1, len(every))
                       if every[a].link != every[b].link
                       and not acm.is_allowed(every[a].link, every[b].link)]

    def _obstacles(self) -> None:
        """Obstacle pieces' bounds and cylinder data, re-read when the scene changed."""
        world = self.world
        if self._version == world.obstacle_version:
            return
        self._pieces = list(world.obstacle_entries)
        q = self.query  # boxes grown by the query distance: an L∞ test, implied by the gap
        self._olo, self._ohi = world.obstacle_lo[None, None] - q, world.obstacle_hi[None, None] + q
        self._cyl: dict[int, np.ndarray] = {}
        for m, entry in enumerate(self._pieces):
            if entry.shape.kind == "cylinder":
                T = entry.obstacle.T_world
                r, length = entry.shape.dims
                self._cyl[m] = np.r_[T[:3, 3], T[:3, 2], r, length / 2]
        self._version = world.obstacle_version

    # ------------------------------------------------------------------------- evaluate

    def evaluate(self, x: np.ndarray, options: EvalOptions = DEFAULT_OPTIONS
                 ) -> tuple[np.ndarray, np.ndarray]:
        """Hinge residuals and their Jacobian entries at the trajectory x (as the block's)."""
        start = time.perf_counter()
        x = np.asarray(x, float)
        self.poses.update(x)
        extra = self.poses.extra[0]
        R, E = len(self._obstacle_runs), len(self.shapes.shapes)
        self._obstacles()
        found = self._found
        found.clear()
        if self._pieces and R:
            boxes = extra[: 6 * R * E].reshape(2, R, E, 3)
            self._obstacle_pairs(found, x, boxes[0], boxes[1])
        if self._self_steps.size:
            bound = extra[6 * R * E:].reshape(len(self._self_steps), len(self._pairs))
            for k, p in zip(*np.nonzero((bound < self.query) | (bound <= 0.0)), strict=True):
                fallback.self_pair(self, found, int(self._self[k]), self._pairs[int(p)],
                                   self.poses.T)
        values, jac, self.last = self.filler.fill(found)
        self.seconds += time.perf_counter() - start
        return values, jac

    def _obstacle_pairs(self, found: Found, x: np.ndarray, lo: np.ndarray, hi: np.ndarray
                        ) -> None:
        """The obstacle runs (swept or discrete; their shapes' boxes lo, hi (R, E, 3)) against
        the obstacle pieces."""
        runs = self._obstacle_runs
        near = np.asarray(((lo[:, :, None] < self._ohi) & (hi[:, :, None] > self._olo))
                          .all(axis=3))
        for e, m in zip(*np.nonzero(near.any(axis=0)), strict=True):
            if not self._closed_form(found, x, int(e), int(m)):
                piece = self._pieces[int(m)]
                pair = fallback.swept_pair if self._swept.size else fallback.discrete_pair
                for k in np.flatnonzero(near[:, e, m]).tolist():
                    pair(self, found, int(runs[k]), int(e), piece, self.poses.T)

    def _closed_form(self, found: Found, x: np.ndarray, e: int, m: int) -> bool:
        """Every obstacle run of shape e vs piece m in closed form; False when the pair does
        not qualify (not two cylinders, axes not parallel, motion along the axis)."""
        pair, obstacle = self._cylinders.get(e), self._cyl.get(m)
        if pair is None or obstacle is None:
            return False
        res = pair(x, obstacle)
        check = res["check"]
        if check[0] > PARALLEL_TOL or check[1] > AXIAL_TOL:
            return False
        self.stats["closed_form"] += pair.runs
        d = res["d"]
        keep = d < self.query
        if not keep.any():
            return True
        runs = self._obstacle_runs[keep]
        margin = self.filler.margin[runs]
        if self._clipped:
            margin = np.where(self.fixed0[runs], np.minimum(margin, res["d0"][keep]), margin)
            margin = np.where(self.fixed1[runs], np.minimum(margin, res["d1"][keep]), margin)
        shape, piece = self.shapes.shapes[e], self._pieces[m]
        key = (shape.link, shape.index, piece.obstacle.name, piece.index, 0)
        found.add(runs, d[keep], margin, res["grad"][keep], res["pa"][keep], res["pb"][keep],
                  key, (shape.link, piece.obstacle.name))
        return True
