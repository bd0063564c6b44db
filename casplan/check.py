"""The safety certificate of a finished trajectory: proven collision-free, not sampled.

The motion between waypoints is their linear interpolation in joint space. A sample at signed
distance d ≥ 0 (per pair: a link shape against the obstacles, two link shapes the ACM does not
allow to touch) covers the part of its segment in which no point of those shapes can move more
than d; segments are subdivided until every interval is covered, a real contact (d < 0) is found,
or the work passes a cap — then the trajectory is **not proven safe**, with the reason, never
called safe. The bound on the motion comes from the kinematic chain (rigorous, with its proof, in
:mod:`casplan.certify.motion`); the search is :mod:`casplan.certify.search`. Every waypoint is
also checked against the joint limits (a fixed start outside them excepted: it is the user's, and
warned about when the problem is built); interpolation keeps the path inside the limits' box.

This is the check that decides success, independent of the optimizer's own linearized view
(which only sees waypoints and swept hulls). Signed distances are FCL's (or exact closed forms),
trusted to ``tolerance``.
"""

from __future__ import annotations

import math
import weakref
from dataclasses import asdict, dataclass, fields
from typing import TYPE_CHECKING, Any

import numpy as np

from casplan.certify.clearance import PairTable
from casplan.certify.fk import BatchFK, batch_fk
from casplan.certify.motion import repeated_drivers
from casplan.certify.search import Search, Settings
from casplan.collision.world import CollisionWorld
from casplan.errors import CasplanError
from casplan.spec.numbers import MAX_JOINT

if TYPE_CHECKING:
    from casplan.problem import Problem

LIMIT_TOLERANCE = 1e-6
"""A waypoint beyond a joint limit by more than this is unsafe [rad or m]."""
MAX_SAMPLES = 5_000
"""Default cap on the samples of one trajectory's certificate (each costs 0.1–0.5 ms; the
MotionBenchMaker results need 30–300)."""
DISTANCE_TOLERANCE = 1e-6
"""Signed distances are trusted to this [m]: it is taken off every clearance."""


class TrajectoryError(CasplanError, ValueError):
    """A trajectory that is not an (n, n_dof) array of finite, bounded joint values."""


@dataclass(frozen=True)
class SafetyReport:
    """What the certificate found.

    Attributes:
        safe: Proven collision-free between and at the samples, and within the joint limits.
        samples: Configurations evaluated.
        first_collision: The earliest contact found along the path, or None: ``segment``
            (waypoint index t of the segment t → t+1), ``fraction`` along it, ``link``,
            ``other``, ``depth`` [m] there (the search looks for an earlier one with as many
            samples again as it took to find the first; see :mod:`casplan.certify.search`).
        min_clearance: The smallest distance measured at a sample within the query margin [m]
            (None when nothing came that close); negative in collision.
        joint_limit: The first waypoint beyond a joint limit, or None: ``step``, ``joint``,
            ``value``, ``limit``, ``excess`` [rad or m].
        certified_clearance: A proven lower bound of every checked pair's distance along the
            whole path [m] (None when not proven, or nothing can collide).
        unproven: Why the certificate could not be closed, or None: ``reason`` (a sentence),
            ``segment``, ``fraction``, ``to_fraction``, ``link``, ``other``, ``clearance`` [m],
            ``motion`` [m per segment].
    """

    safe: bool
    samples: int
    first_collision: dict | None
    min_clearance: float | None
    joint_limit: dict | None = None
    certified_clearance: float | None = None
    unproven: dict | None = None
    waypoints_only: bool = False
    """Found by :func:`penetrating_waypoint` at a waypoint, without the search between them:
    ``first_collision`` is a real contact but not necessarily the earliest."""

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> SafetyReport:
        """From :meth:`to_dict` (fields an older report lacks take their defaults)."""
        known = {f.name for f in fields(cls)}
        values = {k: v for k, v in data.items() if k in known}
        values.setdefault("first_collision", None)
        values.setdefault("min_clearance", None)
        return cls(**values)

    def describe(self) -> str:
        if self.joint_limit is not None:
            j = self.joint_limit
            return (f"beyond a joint limit at waypoint {j['step']}: {j['joint']} = "
                    f"{j['value']:.4g}, limit {j['limit']:.4g} (by {j['excess']:.3g})")
        if self.first_collision is not None:
            c = self.first_collision
            return (f"in collision at segment {c['segment']} + {c['fraction']:.2f}: "
                    f"{c['link']} vs {c['other']}, depth {c['depth'] * 1e3:.3g} mm")
        if self.unproven is not None:
            return f"not proven safe: {self.unproven['reason']}"
        if not self.safe:
            return "not proven safe"
        clear = ("nothing to collide with" if self.certified_clearance is None
                 else f"certified clearance {self.certified_clearance * 1e3:.2f} mm")
        return f"proven safe ({self.samples} samples, {clear})"


def penetrating_waypoint(trajectory: Any, problem: Problem,
                         tolerance: float = DISTANCE_TOLERANCE) -> SafetyReport | None:
    """An unsafe report from the first waypoint where a checked pair (the certificate's: a
    moving link against the obstacles or another link) penetrates deeper than ``tolerance``
    [m] by FCL's signed distance, or None when no waypoint does — then only
    :func:`trajectory_is_safe` can tell. ~1 ms a waypoint against a depth image's 1500 boxes,
    where the certificate takes ~0.3 s to find the earliest contact of a trajectory through a
    table (``first_collision`` here is the waypoint's deepest pair, not necessarily the
    earliest contact: :attr:`SafetyReport.waypoints_only`).

    Raises:
        TrajectoryError: A trajectory that is not finite numbers of the right width.
    """
    traj = as_trajectory(trajectory, len(problem.dofs))
    last = max(len(traj) - 2, 0)
    for t, q in enumerate(traj):
        deepest = problem.collision.first_collision(q)
        if deepest is not None and deepest.distance < -tolerance:
            contact = {"segment": min(t, last), "fraction": 0.0 if t <= last else 1.0,
                       "link": deepest.link_a, "other": deepest.name_b,
                       "depth": -deepest.distance}
            return SafetyReport(False, t + 1, contact, deepest.distance, waypoints_only=True)
    return None


def collision_world(problem: Problem) -> CollisionWorld:
    """The problem's collision world (built on first use)."""
    return problem.collision.world


def as_trajectory(trajectory: Any, n_dof: int, where: str = "trajectory") -> np.ndarray:
    """``trajectory`` as an (n, n_dof) float array of finite values within ±MAX_JOINT.

    A flat array of n·n_dof values (the solver's x) is accepted too.

    Raises:
        TrajectoryError: Not numbers, empty, the wrong width, NaN/inf or beyond ±MAX_JOINT,
            with the place (``trajectory[3][2]``).
    """
    try:
        traj = np.asarray(trajectory, dtype=float)
    except (TypeError, ValueError):
        raise TrajectoryError(f"{where}: not an array of numbers (rows of different lengths, "
                              "or a value that is not a number)") from None
    if traj.size == 0:
        raise TrajectoryError(f"{where}: empty (expected rows of {n_dof} joint values)")
    if traj.ndim == 1 and traj.size % n_dof == 0:
        traj = traj.reshape(-1, n_dof)
    if traj.ndim != 2 or traj.shape[1] != n_dof:
        raise TrajectoryError(f"{where}: expected rows of {n_dof} values (one per DOF), got "
                              f"an array of shape {traj.shape}")
    bad = np.argwhere(~np.isfinite(traj) | (np.abs(traj) > MAX_JOINT))
    if bad.size:
        t, j = (int(v) for v in bad[0])
        raise TrajectoryError(f"{where}[{t}][{j}]: {float(traj[t, j])!r} is not a joint value "
                              f"(finite, |q| ≤ {MAX_JOINT:g})")
    return traj


def joint_limit_violation(trajectory: np.ndarray, problem: Problem) -> dict | None:
    """The first waypoint beyond a joint limit by more than :data:`LIMIT_TOLERANCE`, or None.

    A fixed start outside a limit is the user's (the robot is there): the limit is widened to
    the start's value, so staying there or moving back inside is allowed, going further is not.
    """
    lower, upper = problem.kinematics.lower, problem.kinematics.upper
    if problem.spec.raw.basic_info.start_fixed:
        lower, upper = np.minimum(lower, problem.start), np.maximum(upper, problem.start)
    excess = np.maximum(lower - trajectory, trajectory - upper)  # (n, n_dof)
    over = np.argwhere(excess > LIMIT_TOLERANCE)
    if not over.size:
        return None
    t, j = (int(v) for v in over[0])
    q = trajectory[t]
    limit = lower[j] if q[j] < lower[j] else upper[j]
    return {"step": t, "joint": problem.dofs[j], "value": float(q[j]),
            "limit": float(limit), "excess": float(excess[t, j])}


_CACHE: weakref.WeakKeyDictionary[Any, tuple[PairTable, BatchFK | None, str | None]] = (
    weakref.WeakKeyDictionary())


def _parts(problem: Problem) -> tuple[PairTable, BatchFK | None, str | None]:
    """(pairs, FK, why the motion bound does not apply or None), cached per collision context;
    the pairs are rebuilt when the ACM changes (the robot's chains and the DOFs do not)."""
    context = problem.collision
    world = context.world
    found = _CACHE.get(context)
    if found is None or found[0].acm_version != world.acm.version:
        links = context.moving_links(world)
        fk = found[1] if found is not None else (
            batch_fk(problem.kinematics, links) if links else None)
        table = PairTable(world, links, None if fk is None else fk.chains)
        found = _CACHE[context] = (table, fk, repeated_drivers(problem.robot, problem.dofs,
                                                                 links))
    return found


def certificate_parts(problem: Problem) -> tuple[PairTable, BatchFK | None]:
    """The problem's certificate pairs and FK (cached per collision context; the pairs are
    rebuilt when the ACM changes). The FK is None when no link with geometry moves."""
    table, fk, _ = _parts(problem)
    return table, fk


def trajectory_is_safe(trajectory: Any, problem: Problem, tolerance: float = DISTANCE_TOLERANCE,
                       max_samples: int = MAX_SAMPLES, proven_fraction: float = 0.5,
                       proven_cap: float = 0.005) -> SafetyReport:
    """Certify a trajectory collision-free (obstacles and self) and within the joint limits.

    Args:
        trajectory: (n_steps, n_dof) waypoints of the problem's DOFs (or n_steps·n_dof values).
        problem: The compiled problem (robot, scene, ACM and collision geometry).
        tolerance: Trust in the distances [m] (see :data:`DISTANCE_TOLERANCE`).
        max_samples: Cap on the configurations evaluated; past it the report is "not proven".
        proven_fraction: An interval counts as proven for a pair when its floor reaches this
            share of the pair's smaller end clearance, or ``proven_cap`` [m]: the certified
            clearance is then a fair lower bound, not just ≥ 0 (0: prove d ≥ 0 only).
        proven_cap: See ``proven_fraction`` [m].

    Raises:
        TrajectoryError: A trajectory that is not finite numbers of the right width.
    """
    traj = as_trajectory(trajectory, len(problem.dofs))
    beyond = joint_limit_violation(traj, problem)
    if beyond is not None:
        return SafetyReport(False, 0, None, None, beyond)
    context = problem.collision
    table, fk, why = _parts(problem)
    if fk is None or table.n_pairs == 0:
        return SafetyReport(True, 0, None, None)  # nothing can collide
    if why is not None:
        unproven = {"reason": why, "segment": 0, "fraction": 0.0, "to_fraction": 1.0,
                    "link": "", "other": "", "clearance": 0.0, "motion": math.inf}
        return SafetyReport(False, 0, None, None, unproven=unproven)
    settings = Settings(tolerance, max_samples, proven_fraction, proven_cap)
    found = Search(table, fk, context.params, settings).run(traj)
    proven = found.contact is None and found.unproven is None
    measured = None if math.isinf(found.measured) else found.measured
    certified = found.certified if proven and math.isfinite(found.certified) else None
    return SafetyReport(proven, found.samples, found.contact, measured, None, certified,
                        found.unproven)
