"""Narrow-phase results of self pairs, kept while a pair's relative pose does not change.

Two links moved rigidly by the same DOFs keep their relative pose, hence their distance and
their witness points in their own frames: a walking humanoid's arms, torso and pelvis, all
carried by the floating base with the arm joints fixed, are 12 of the ~27 self pairs in the
narrow phase at each sample of the dense check. A pair's result is stored with its relative
pose ``T_a⁻¹ T_b``; when a later query finds that pose within :data:`TOLERANCE`, the stored
distance is reused and the witness points and normal are carried along by link a's pose.
"""

from __future__ import annotations

import numpy as np

TOLERANCE = 1e-10
"""Largest change of a relative pose's entries (rotation, translation [m]) that reuses a pair's
result: the distance is then the same to about 1e-10 m."""


def relative_poses(Ta: np.ndarray, Tb: np.ndarray) -> np.ndarray:
    """(K, 12) flattened top rows of T_a⁻¹ T_b for poses (K, 4, 4)."""
    Rt = np.transpose(Ta[:, :3, :3], (0, 2, 1))
    R = Rt @ Tb[:, :3, :3]
    t = np.einsum("kij,kj->ki", Rt, Tb[:, :3, 3] - Ta[:, :3, 3])
    return np.concatenate([R.reshape(-1, 9), t], axis=1)


class PairMemo:
    """Per self pair (an index into the world's pair list): its relative pose and result.

    Args:
        n_pairs: Number of self pairs of the world.
    """

    def __init__(self, n_pairs: int) -> None:
        self.relative = np.full((n_pairs, 12), np.nan)
        self.distance = np.zeros(n_pairs)
        self.local_a = np.zeros((n_pairs, 3))
        """Witness point on link a, in a's frame [m]."""
        self.local_b = np.zeros((n_pairs, 3))
        """Witness point on link b, in b's frame [m]."""
        self.normal_a = np.full((n_pairs, 3), np.nan)
        """Unit normal from a to b in a's frame; NaN when only the distance is known."""

    def unchanged(self, P: np.ndarray, relative: np.ndarray) -> np.ndarray:
        """(K,) whether each pair P has a stored result at this relative pose (K, 12)."""
        return np.all(np.abs(relative - self.relative[P]) < TOLERANCE, axis=1)

    def store(self, p: int, relative: np.ndarray, distance: float,
              local_a: np.ndarray | None = None, local_b: np.ndarray | None = None,
              normal_a: np.ndarray | None = None) -> None:
        """Keep pair p's result at a relative pose (12,): its distance, and its witness points
        and normal when the query needed them (a distance beyond the query's margin does not:
        a later query with a wider margin computes them)."""
        self.relative[p], self.distance[p] = relative, distance
        if normal_a is None:
            self.normal_a[p] = np.nan
            return
        assert local_a is not None and local_b is not None
        self.local_a[p], self.local_b[p], self.normal_a[p] = local_a, local_b, normal_a
