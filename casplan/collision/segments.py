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

The number of pieces of a segment is counted on a *reference* trajectory fixed for a solve (its
initial trajectory), not on the point evaluated: counted on x itself it would jump by one
inside a small perturbation and the rows with it.
"""

from __future__ import annotations

import math

import numpy as np


def fractions(q0: np.ndarray, q1: np.ndarray, max_step: float) -> np.ndarray:
    """Sub-segment boundaries 0 = f_0 < … < f_S = 1 with joint steps ≤ max_step."""
    if not max_step or not math.isfinite(max_step):
        return np.array([0.0, 1.0])
    pieces = max(1, math.ceil(float(np.max(np.abs(q1 - q0))) / max_step))
    return np.linspace(0.0, 1.0, pieces + 1)


class SegmentPoses:
    """Link poses and derivatives at every sub-segment boundary of the swept segments.

    Args:
        jacobians: The block's LinkJacobians.
        X: (n_steps, n_dof) waypoints; T, dT: their poses and derivatives.
        segments: (t, t1) of every swept slot run.
        p: Kinematic parameters.
        max_step: Largest joint step per sub-segment [rad or m].
        reference: (n_steps, n_dof) trajectory on which the pieces are counted.
    """

    def __init__(self, jacobians, X, T, dT, segments, p, max_step: float,
                 reference: np.ndarray) -> None:
        self.fractions = [fractions(reference[t], reference[t1], max_step)
                          for t, t1 in segments]
        inner = [(i, f) for i, fs in enumerate(self.fractions) for f in fs[1:-1]]
        Q = np.array([(1 - f) * X[segments[i][0]] + f * X[segments[i][1]] for i, f in inner])
        Ti, dTi = jacobians.evaluate_many(Q.reshape(-1, X.shape[1]), p)
        self._inner = {key: k for k, key in enumerate(inner)}
        self._T, self._dT, self._Ti, self._dTi = T, dT, Ti, dTi
        self._segments = segments

    def at(self, i: int, j: int) -> tuple[np.ndarray, np.ndarray]:
        """Poses (n_links, 4, 4) and derivatives at boundary j of segment run i."""
        fs, (t, t1) = self.fractions[i], self._segments[i]
        if j == 0:
            return self._T[t], self._dT[t]
        if j == len(fs) - 1:
            return self._T[t1], self._dT[t1]
        k = self._inner[(i, float(fs[j]))]
        return self._Ti[k], self._dTi[k]


def combine_gradient(alpha: float, f0: float, f1: float, g0: np.ndarray,
                     g1: np.ndarray) -> np.ndarray:
    """The row's gradient on (q_t, q_{t+1}) from the sub-segment's two gradient rows."""
    a, b = (1 - alpha) * g0, alpha * g1
    return np.concatenate([a * (1 - f0) + b * (1 - f1), a * f0 + b * f1])
