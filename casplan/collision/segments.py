"""Swept rows with subdivided segments: the arc a joint-space motion draws is not the chord.

Between waypoints the robot moves along q(f) = (1 − f) q_t + f q_{t+1}; a link rotating by θ
about an axis at distance r leaves the convex hull of its two end poses by up to r(1 − cos θ/2)
(6 cm for 1 rad at 0.5 m). A segment whose largest joint step exceeds ``max_sweep_step`` is
split into sub-segments f_j → f_{j+1}, each swept on its own. With the swept contact's weight α
and gradient rows g(f) = nᵀ J(q(f)) at its support points, the row's gradient is

    ∂r/∂q_t     = (1 − α)(1 − f_j) g(f_j) + α (1 − f_{j+1}) g(f_{j+1})
    ∂r/∂q_{t+1} = (1 − α) f_j g(f_j)      + α f_{j+1} g(f_{j+1})

(with no split, f_j = 0 and f_{j+1} = 1: the original's two-pose gradient). The rows of a segment
share its slots, so the pattern does not change with the number of pieces.

**Arcs.** Two rules split a segment, and the larger count wins:

- the joint step: ``ceil(max_j |Δq_j| / max_sweep_step)`` pieces (the collision escalation's);
- the sagitta: with ``s`` the largest distance, over every moving link's shapes, between a
  point's place at the segment's midpoint and the midpoint of its chord,

      s = max_p |T(q_½) p − (T(q_t) p + T(q_{t+1}) p) / 2|,

  ``ceil(sqrt(s / max_sweep_deviation))`` pieces: a piece of a fraction h of the segment has a
  sagitta of about s·h² (exact for a rotation about one axis, where s = r(1 − cos θ/2)). The
  deviation is affine in the point, so its maximum over a link is at a corner of a box around
  its shapes (8 corners per link). This is the midpoint's deviation, not a worst-case bound over the
  whole segment: it refines the optimizer's model; the dense check decides safety.

The number of pieces of a segment is counted on a *reference* trajectory fixed for a solve (its
initial trajectory), not on the point evaluated: counted on x itself it would jump by one
inside a small perturbation and the rows with it.
"""

from __future__ import annotations

import math

import numpy as np


def fractions(q0: np.ndarray, q1: np.ndarray, max_step: float, pieces: int = 1) -> np.ndarray:
    """Sub-segment boundaries 0 = f_0 < … < f_S = 1 with joint steps ≤ max_step and at least
    ``pieces`` pieces."""
    if max_step and math.isfinite(max_step):
        pieces = max(pieces, math.ceil(float(np.max(np.abs(q1 - q0))) / max_step))
    return np.linspace(0.0, 1.0, max(1, pieces) + 1)


def shape_corners(boxes: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """(n_links, 8 k, 3) corners of each link's shape boxes (link frame); ``boxes`` holds, per
    link, the (k, 3) centres and half extents of its shapes' boxes (padded by repetition)."""
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    per_link = [(c[:, None, :] + signs[None] * h[:, None, :]).reshape(-1, 3) for c, h in boxes]
    width = max(len(c) for c in per_link)
    return np.array([np.vstack([c, np.repeat(c[:1], width - len(c), axis=0)])
                     for c in per_link])


def sagittas(poses: np.ndarray, middle: np.ndarray, segments: list[tuple[int, int]],
             corners: np.ndarray) -> np.ndarray:
    """(n_segments,) largest midpoint deviation from the chord [m] (see the module docstring).

    Args:
        poses: (n_steps, n_links, 4, 4) link poses at the waypoints.
        middle: (n_segments, n_links, 4, 4) link poses at the segments' midpoints.
        segments: (t, t1) of every segment.
        corners: (n_links, m, 3) link-frame points whose deviation bounds the shapes'.
    """
    t0 = np.array([t for t, _ in segments], dtype=np.int64)
    t1 = np.array([t for _, t in segments], dtype=np.int64)
    chord = (poses[t0] + poses[t1]) / 2.0
    M = middle - chord  # the deviation is (R_½ − R̄) p + (t_½ − t̄)
    D = np.einsum("slij,lmj->slmi", M[:, :, :3, :3], corners) + M[:, :, None, :3, 3]
    return np.sqrt((D * D).sum(axis=3)).max(axis=(1, 2))


def arc_pieces(sagitta: np.ndarray, max_deviation: float) -> list[int]:
    """Pieces per segment so that each piece's sagitta is at most ``max_deviation`` [m]."""
    if not max_deviation or not math.isfinite(max_deviation):
        return [1] * len(sagitta)
    return [max(1, math.ceil(math.sqrt(max(float(s), 0.0) / max_deviation))) for s in sagitta]


class SegmentPoses:
    """Link poses and derivatives at every sub-segment boundary of the swept segments.

    Args:
        jacobians: The block's LinkJacobians.
        X: (n_steps, n_dof) waypoints; T, dT: their poses and derivatives.
        segments: (t, t1) of every swept slot run.
        p: Kinematic parameters.
        max_step: Largest joint step per sub-segment [rad or m].
        reference: (n_steps, n_dof) trajectory on which the pieces are counted.
        pieces: The least number of pieces per segment (the arcs' count on the reference).
    """

    def __init__(self, jacobians, X, T, dT, segments, p, max_step: float,
                 reference: np.ndarray, pieces: list[int] | None = None) -> None:
        least = pieces or [1] * len(segments)
        self.fractions = [fractions(reference[t], reference[t1], max_step, k)
                          for (t, t1), k in zip(segments, least, strict=True)]
        inner = [(i, f) for i, fs in enumerate(self.fractions) for f in fs[1:-1]]
        Q = np.array([(1 - f) * X[segments[i][0]] + f * X[segments[i][1]] for i, f in inner])
        Ti, dTi = jacobians.evaluate_many(Q.reshape(-1, X.shape[1]), p)
        self._inner = {key: k for k, key in enumerate(inner)}
        self._T, self._dT, self._Ti, self._dTi = T, dT, Ti, dTi
        self.segments = segments
        """(t, t1) of every segment run."""

    def at(self, i: int, j: int) -> tuple[np.ndarray, np.ndarray]:
        """Poses (n_links, 4, 4) and derivatives at boundary j of segment run i."""
        fs, (t, t1) = self.fractions[i], self.segments[i]
        if j == 0:
            return self._T[t], self._dT[t]
        if j == len(fs) - 1:
            return self._T[t1], self._dT[t1]
        k = self._inner[(i, float(fs[j]))]
        return self._Ti[k], self._dTi[k]
