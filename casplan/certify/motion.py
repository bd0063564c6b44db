r"""Rigorous bounds on how far collision shapes move along a joint-space segment.

**Setting.** A segment is ``q(f) = q0 + f Δq``, ``f ∈ [0, 1]``. On the chain of every link L each
DOF j drives one elementary motion (a URDF joint, possibly a mimic ``m q_j + o``, or an axis of
the virtual base): a rotation about a world axis or a translation along one. A point p fixed in L
is at ``x = R p + t`` and moves with

.. math::

    \frac{dx}{df} = \sum_j Δq_j J_j(p), \qquad J_j(p) = \frac{∂x}{∂q_j} = ω_j × x + v_j,

where ``|J_j(p)| = |m_j| dist(x, axis_j)`` for a rotation and ``|m_j|`` for a translation,
``|ω_j| = |m_j|`` resp. 0.

**Speed.** For a set S fixed in L (a collision shape) let ``ρ_j(f) = sup_{p∈S} |J_j(p)|`` and
``Λ(f) = Σ_j |Δq_j| ρ_j(f)``: every point of S moves at most at speed Λ(f) [m per unit f].
J_j is affine in p and ``S ⊆ conv(V) ⊕ ball(r)`` (V: the shape's core points when at most 8,
else the corners of a box around them; r: its inflation radius), so
``ρ_j ≤ max_{v∈V} |J_j(v)| + |ω_j| r`` (:meth:`ShapePoints.speeds`).

**Growth (Grönwall).** The distance of x from axis j does not change under the motions at or
above joint j (they carry the point and the axis together); the joints below j move x relative
to the axis at ``|Σ_{k below j} Δq_k J_k(p)| ≤ Λ(f)``. So ``|d|J_j(p)|/df| ≤ |ω_j| Λ(f)`` (0 for
a translation); ρ_j, a supremum of such functions, has the same bound on its Dini derivatives,
and ``Λ' ≤ A Λ`` with ``A = Σ_j |Δq_j| |ω_j|``. Grönwall's inequality then gives, for ``t ≥ 0``
in either direction from a sample ``f_s``,

.. math::

    Λ(f_s ± t) ≤ Λ(f_s) e^{A t}, \qquad
    |x(f_s ± t) − x(f_s)| ≤ D(t) = Λ(f_s) \frac{e^{A t} − 1}{A}  \quad (Λ(f_s) t \text{ as } A → 0).

**Pairs.** If every point of S moves at most δ, every point of S(f) is within δ of S(f_s), so a
distance c ≥ 0 to a static obstacle piece at ``f_s`` is at least ``c − D(|f − f_s|)`` at f. Two
link shapes a, b: their distance does not change under a common rigid motion, and the DOFs on
both chains (those above their lowest common link C) move them together; in C's frame a point
of a moves at ``|Σ_{j on a's chain, not b's} Δq_j J_j| `` — so the same bound holds for their
relative displacement with ``Λ_ab = Σ_{j ∉ C_b} |Δq_j| ρ_j(a) + Σ_{j ∉ C_a} |Δq_j| ρ_j(b)``
(C_x: the DOFs on x's chain) and ``A_ab = max(A_a, A_b)`` (the joints below one of a's joints
are on a's chain only).

**An interval** ``[f_a, f_b]`` (length L) between two samples with clearances ``c_a, c_b ≥ 0``:
for any split s, ``d ≥ min(c_a − D_a(s), c_b − D_b(L − s))`` on it; the best split is the crossing
of the two bounds, in closed form (:func:`interval_floor`). A floor ≥ 0 proves the pair apart on
the interval, and is a lower bound of its distance there.

The one assumption — one elementary motion per DOF, one joint that both links of a pair share
when the DOF is on both their chains — is checked by :func:`repeated_drivers` (a DOF driving two
joints, e.g. a gripper's mimic fingers, is refused, never bounded wrongly).
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numba import njit

if TYPE_CHECKING:
    from casplan.collision.robot_geometry import LinkShape
    from casplan.robot import Robot

MAX_EXPONENT = 30.0
"""Intervals with ``A L`` above this are not closed (split further): e^30 still fits a float."""
TINY_SPEED = 1e-12
"""Speeds below this [m per unit f] are raised to it (a bound may always be raised)."""


def repeated_drivers(robot: Robot, dofs: Sequence[str], links: Sequence[str]) -> str | None:
    """Why the motion bound does not apply (a DOF driving two joints, mimic joints), or None.

    The bound counts a DOF on the chains of both links of a pair as moving them together,
    which holds when it drives one joint, above both; a DOF driving two joints (on one chain,
    or one on each, like a gripper's mimic fingers) is refused, never bounded wrongly.
    """
    chosen = set(dofs)
    driven: dict[str, str] = {}
    for link in links:
        for joint in robot.tree.path(link):
            if not joint.movable:
                continue
            driver = str(joint.name if joint.mimic is None else joint.mimic[0])
            if driver not in chosen:
                continue
            first = driven.setdefault(driver, joint.name)
            if first != joint.name:
                return (f"DOF '{driver}' drives two joints, '{first}' and '{joint.name}' "
                        f"(mimic joints, above link '{link}'); the motion bound needs one "
                        "joint per DOF")
    return None


_CORNER_SIDES = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], bool)
"""Which of (lo, hi) each of a box's 8 corners takes along each axis (x slowest)."""


def _box_corners(lo: np.ndarray, hi: np.ndarray, axes: np.ndarray) -> np.ndarray:
    """The 8 corners of the box ``axes @ [lo, hi]`` (axes: columns) in the link frame."""
    return np.where(_CORNER_SIDES, hi, lo) @ axes.T


def bounding_points(vertices: np.ndarray) -> np.ndarray:
    """At most 8 points whose convex hull contains ``vertices`` (k, 3) (read-only).

    The vertices themselves when there are at most 8, else the corners of the smaller of the
    axis-aligned box and the principal-axes box around them. Kept per set of vertices: every
    problem of a robot certifies its same link shapes (an SVD each; 16 ms of a PR2 problem's
    certificate setup).
    """
    V = np.ascontiguousarray(vertices, dtype=float).reshape(-1, 3)
    return _bounding_points(V.tobytes(), len(V))


@functools.lru_cache(maxsize=1024)
def _bounding_points(raw: bytes, count: int) -> np.ndarray:
    """:func:`bounding_points` of the ``count`` vertices in ``raw`` (float64, row-major)."""
    points = _enclosing_points(np.frombuffer(raw, dtype=float).reshape(count, 3))
    points.setflags(write=False)
    return points


def _enclosing_points(V: np.ndarray) -> np.ndarray:
    """:func:`bounding_points` computed (``V`` itself when it has at most 8 rows)."""
    if len(V) <= 8:
        return V
    boxes = []
    for axes in (np.eye(3), np.linalg.svd(V - V.mean(axis=0), full_matrices=False)[2].T):
        local = V @ axes
        lo, hi = local.min(axis=0), local.max(axis=0)
        boxes.append((float(np.prod(hi - lo)), lo, hi, axes))
    _, lo, hi, axes = min(boxes, key=lambda b: b[0])
    return _box_corners(lo, hi, axes)


@dataclass(frozen=True)
class _Bucket:
    """Links of similar bounding-point counts moved by the same DOFs, for one contraction.

    Attributes:
        links: (L,) link indices. points: (L, 4, width) homogeneous points, width the largest
            count among them, each link's padded with its last point (a repeated point leaves a
            maximum unchanged).
        starts: First slot of each run of one shape's points (slots link after link).
        run_shape: The shape of each run.
        dofs: The DOFs that move these links (None: every DOF); ρ_j is 0 for the others.
    """

    links: np.ndarray
    points: np.ndarray
    starts: np.ndarray
    run_shape: np.ndarray
    dofs: np.ndarray | None

    @staticmethod
    def build(links: list[int], owners: list[np.ndarray], points: list[list[np.ndarray]],
              dofs: np.ndarray | None) -> _Bucket:
        """From each link's shape indices and their bounding points (3-D)."""
        width = max(sum(len(p) for p in pts) for pts in points)
        P4 = np.ones((len(links), 4, width))
        slot_shape = np.zeros((len(links), width), dtype=int)
        for row, (mine, pts) in enumerate(zip(owners, points, strict=True)):
            P = np.vstack(pts)
            owner = np.repeat(mine, [len(p) for p in pts])
            pad = width - len(P)
            P4[row, :3] = np.vstack([P, np.repeat(P[-1:], pad, axis=0)]).T
            slot_shape[row] = np.concatenate([owner, np.repeat(owner[-1:], pad)])
        flat = slot_shape.ravel()
        starts = np.flatnonzero(np.diff(flat, prepend=-1))
        return _Bucket(np.array(links, dtype=int), P4, starts, flat[starts], dofs)

    def speeds_into(self, rho: np.ndarray, dT: np.ndarray) -> None:
        """Write ``max_v |J_j(v)|`` of this bucket's shapes into rho (n, n_shapes, n_dof)."""
        if self.dofs is not None and not len(self.dofs):
            return  # links no DOF moves
        D = dT[:, self.links] if self.dofs is None else dT[:, self.links][..., self.dofs]
        n, n_dof = D.shape[0], D.shape[-1]
        J = np.einsum("nlrcj,lcp->nlpjr", D, self.points, optimize=True)
        norms = np.sqrt((J * J).sum(axis=4)).reshape(n, -1, n_dof)  # (n, slots, n_dof)
        top = np.maximum.reduceat(norms, self.starts, axis=1)
        if self.dofs is None:
            rho[:, self.run_shape] = top
        else:
            rho[:, self.run_shape[:, None], self.dofs] = top


def _dof_groups(links: list[int], chains: np.ndarray | None
                ) -> dict[int, tuple[int, ...] | None]:
    """The DOFs each link's speeds are computed for: a superset of its chain's, shared with
    other links (one contraction each). Deepest chains first, a link joins the first group
    whose DOFs contain its own and are fewer than twice as many (the links of one leg share
    the leg's DOFs; the floating base's links are not padded to a leg's). None (every DOF)
    without chains."""
    if chains is None:
        return dict.fromkeys(links)
    groups: list[set[int]] = []
    out: dict[int, tuple[int, ...] | None] = {}
    for link in sorted(links, key=lambda k: -int(chains[k].sum())):
        mine = set(np.flatnonzero(chains[link]).tolist())
        home = next((g for g in groups if mine <= g and 2 * len(mine) > len(g)), None)
        if home is None:
            home = mine
            groups.append(home)
        out[link] = tuple(sorted(home))
    return out


class ShapePoints:
    """The bounding points of link shapes, for the speed bounds ρ_j of the module docstring.

    The points' Jacobian norms are taken link by link in one contraction per *bucket* of links
    whose point counts round up to the same power of two (a link split into 30 pieces does not
    pad every other link to its size) and that the same DOFs move (a humanoid's upper body,
    carried by the floating base alone, is not multiplied by the legs' joints).

    Args:
        shapes: The shapes (world entry order).
        link_index: Link name → index of its pose in the batches given to :meth:`speeds`.
        chains: (n_links, n_dof) True where a DOF moves a link (by link index; the links of a
            bucket then share their DOFs and the others' speeds are not computed); default:
            every DOF moves every link.
    """

    def __init__(self, shapes: Sequence[LinkShape], link_index: dict[str, int],
                 chains: np.ndarray | None = None) -> None:
        self.link_of_shape = np.array([link_index[s.link] for s in shapes], dtype=int)
        self.inflate = np.array([s.inflate for s in shapes], dtype=float)
        grouped: dict[tuple, tuple[list[int], list[np.ndarray], list[list[np.ndarray]]]] = {}
        present = sorted(set(self.link_of_shape.tolist()))
        dof_sets = _dof_groups(present, chains)
        for link in present:
            mine = np.flatnonzero(self.link_of_shape == link)
            pts = [bounding_points(shapes[int(i)].vertices) for i in mine]
            size_class = 1 << max(sum(len(p) for p in pts) - 1, 0).bit_length()
            links, owners, points = grouped.setdefault((size_class, dof_sets[link]), ([], [], []))
            links.append(link)
            owners.append(mine)
            points.append(pts)
        self.buckets = [_Bucket.build(*grouped[key], None if key[1] is None else
                                      np.array(key[1], dtype=int))
                        for key in sorted(grouped, key=lambda k: (k[0], k[1] or ()))]

    def speeds(self, T: np.ndarray, dT: np.ndarray, omega: np.ndarray | None = None
               ) -> np.ndarray:
        """ρ (n, n_shapes, n_dof): ``max_v |J_j(v)| + |ω_j| r`` per shape and DOF [m per rad or m].

        Args:
            T: (n, n_links, 4, 4) link poses.
            dT: (n, n_links, 3, 4, n_dof) their derivatives (rows 0–2 of T).
            omega: (n_shapes, n_dof) bounds of |ω_j| per shape (they do not depend on the
                configuration: :attr:`casplan.certify.samples.PairMotion.omega`); default: from
                T and dT.
        """
        n, n_dof = T.shape[0], dT.shape[-1]
        rho = np.zeros((n, len(self.link_of_shape), n_dof))
        for bucket in self.buckets:
            bucket.speeds_into(rho, dT)
        if omega is None:
            omega = angular_speeds(T, dT)[:, self.link_of_shape]
        return rho + omega * self.inflate[None, :, None]


def angular_speeds(T: np.ndarray, dT: np.ndarray) -> np.ndarray:
    """|ω_j| (n, n_links, n_dof): ``∂R/∂q_j = [ω_j]× R``, so ω_j is the axial part of ∂R Rᵀ."""
    W = np.einsum("nlrkj,nlck->nlrcj", dT[:, :, :, :3, :], T[:, :, :3, :3])
    w = 0.5 * np.stack([W[:, :, 2, 1] - W[:, :, 1, 2], W[:, :, 0, 2] - W[:, :, 2, 0],
                        W[:, :, 1, 0] - W[:, :, 0, 1]], axis=2)
    return np.sqrt((w * w).sum(axis=2))


def chain_masks(dT: np.ndarray) -> np.ndarray:
    """(n_links, n_dof) True where DOF j moves link l (its pose derivative is not zero).

    A DOF off the chain gives an exact zero; one on it never does (``∂R = [ω]× R ≠ 0`` for a
    rotation, ``∂t = a ≠ 0`` for a translation). Counting a DOF as on a chain is always safe.
    """
    return np.any(dT != 0.0, axis=(0, 2, 3))


def reach(c: np.ndarray, speed: np.ndarray, A: np.ndarray) -> np.ndarray:
    """Largest t with ``D(t) ≤ c``: ``log(1 + A c / Λ) / A`` (``c / Λ`` for A → 0); 0 for c ≤ 0."""
    c = np.maximum(c, 0.0)
    speed = np.maximum(speed, TINY_SPEED)
    x = A * c / speed
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.where(x > 1e-9, np.log1p(x) / np.where(A > 0, A, 1.0), c / speed)
    return out


def interval_floor(ca: np.ndarray, cb: np.ndarray, la: np.ndarray, lb: np.ndarray,
                   A: np.ndarray, L: np.ndarray) -> np.ndarray:
    """Lower bound of a pair's distance over an interval of length L between two samples [m].

    ``max_s min(c_a − D_a(s), c_b − D_b(L − s))`` (module docstring). With ``u = e^{As}``,
    ``E = e^{AL}`` the crossing solves ``Λ_a u² − B u − Λ_b E = 0``,
    ``B = A (c_a − c_b) + Λ_a − Λ_b``; for ``AL < 1e-4`` the speeds are raised to their bound
    ``Λ e^{AL}`` and the crossing is linear. ``AL >`` :data:`MAX_EXPONENT` gives −inf (split).
    Broadcasts over its arguments; element by element in a compiled loop (a NumPy expression of
    a dozen temporaries took half of the PR2's certificates).
    """
    arrays = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (ca, cb, la, lb, A, L)))
    a, b, c, d, e, f = (np.ascontiguousarray(v).reshape(-1) for v in arrays)
    out = np.empty(a.size)
    _floors(a, b, c, d, e, f, out)
    return out.reshape(arrays[0].shape)


@njit(cache=True)
def _floors(ca: np.ndarray, cb: np.ndarray, la: np.ndarray, lb: np.ndarray, A: np.ndarray,
            L: np.ndarray, out: np.ndarray) -> None:
    """:func:`interval_floor` of flat arrays of one length, into ``out``."""
    for i in range(out.size):
        x = A[i] * L[i]
        if x > MAX_EXPONENT:
            out[i] = -np.inf
            continue
        a, b = max(la[i], TINY_SPEED), max(lb[i], TINY_SPEED)
        E = np.exp(x)
        if x < 1e-4:  # the speeds at their bound Λ e^{AL}: a linear crossing
            ga, gb = a * E, b * E
            s = min(max((ca[i] - cb[i] + gb * L[i]) / (ga + gb), 0.0), L[i])
            out[i] = min(ca[i] - ga * s, cb[i] - gb * (L[i] - s))
            continue
        B = A[i] * (ca[i] - cb[i]) + a - b
        root = np.sqrt(B * B + 4.0 * a * b * E)
        u = (B + root) / (2.0 * a) if B >= 0 else 2.0 * b * E / (root - B)
        u = min(max(u, 1.0), E)
        out[i] = min(ca[i] - a * (u - 1.0) / A[i], cb[i] - b * (E / u - 1.0) / A[i])


def warm_up() -> None:
    """Compile (or load from numba's disk cache) the interval floor's loop, so that no check
    is charged for it."""
    one = np.ones(1)
    interval_floor(one, one, one, one, one, one)
