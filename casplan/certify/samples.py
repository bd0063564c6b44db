"""The samples of a certificate search: configurations (poses, bounds) and their rows per segment.

A configuration is evaluated once (its poses, every pair's cheap bound, exact distances added
when asked); a waypoint is a row of two segments (the end of one, the start of the next), each
row with its own pair speeds Λ (they depend on the segment's joint steps).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from casplan.certify.motion import angular_speeds, chain_masks

RIGID_SHARE = 1 / 3
"""Share of rigid pairs from which the search skips them (:attr:`PairMotion.skip_rigid`),
measured: the Talos walk's certificate (54 % rigid) 1.5× faster, the PR2's arm (few)
15–25 % slower when its columns are gathered."""


def _join(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.concatenate([a, b]) if len(a) else b.copy()


def _append(table: Configs | Rows, other: Configs | Rows) -> np.ndarray:
    """Append every array field of ``other`` to ``table``'s (the same dataclass); the indices
    of ``other``'s rows in ``table``."""
    start = len(table.seg)
    for field in fields(table):
        setattr(table, field.name, _join(getattr(table, field.name), getattr(other, field.name)))
    return np.arange(start, start + len(other.seg))


@dataclass
class Configs:
    """Evaluated configurations.

    Attributes:
        T: (N, n_links, 4, 4) moving-link poses.
        c: (N, K) lower bounds of every pair's signed distance [m] (−inf: unknown).
        exact: (N, K) True where c is an exact distance.
        piece: (N, K_obs) nearest obstacle piece of each obstacle pair (-1: none known).
        seg: (N,) segment of the configuration (its first, for a waypoint).
        f: (N,) fraction along it.
    """

    T: np.ndarray
    c: np.ndarray
    exact: np.ndarray
    piece: np.ndarray
    seg: np.ndarray
    f: np.ndarray

    def add(self, other: Configs) -> np.ndarray:
        """Append ``other``; its indices here."""
        return _append(self, other)


@dataclass
class Rows:
    """Samples of segments: ``seg``, ``f``, configuration ``cfg`` (indices), pair speeds ``lam``
    (N, K) [m per unit f]."""

    seg: np.ndarray
    f: np.ndarray
    cfg: np.ndarray
    lam: np.ndarray

    def add(self, other: Rows) -> np.ndarray:
        """Append ``other``; its indices here."""
        return _append(self, other)


def _distinct_rows(masks: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(distinct rows of ``masks[rows]`` as floats (M, n_dof), each row's index among them)."""
    distinct, inverse = np.unique(rows, return_inverse=True)
    found, where = np.unique(masks[distinct], axis=0, return_inverse=True)
    return found.astype(float), where.ravel()[inverse.ravel()]


class PairMotion:
    """Speeds Λ and growth rates A of every pair (see :mod:`casplan.certify.motion`).

    Args:
        moving: World entry indices of the moving shapes (E_m,).
        n_entries: Entries of the world.
        self_a: First entries of the self pairs (K_self,); ``self_b`` the second.
        link_of_shape: Link index of every moving shape.
        obstacle_rows: Rows among the moving shapes of those paired with the obstacles (one
            obstacle pair each, in that order; empty without obstacles).
        T: (n, n_links, 4, 4), dT: (n, n_links, 3, 4, n_dof) at some configurations (|ω_j| and
            the chains do not depend on the configuration).
    """

    def __init__(self, moving: np.ndarray, n_entries: int, self_a: np.ndarray,
                 self_b: np.ndarray, link_of_shape: np.ndarray, obstacle_rows: np.ndarray,
                 T: np.ndarray, dT: np.ndarray) -> None:
        self.omega = angular_speeds(T, dT).max(axis=0)[link_of_shape] * (1.0 + 1e-9)
        chain = chain_masks(dT)[link_of_shape]
        pos = np.full(n_entries, len(moving))  # the extra row: a static shape
        pos[moving] = np.arange(len(moving))
        self.pos_a, self.pos_b = pos[self_a], pos[self_b]
        full = np.vstack([chain, np.zeros((1, chain.shape[1]), dtype=bool)])
        # DOFs that move a but not b: one row per chain of b, kept once each
        self.off_b, self.off_b_row = _distinct_rows(~full, self.pos_b)
        self.off_a, self.off_a_row = _distinct_rows(~full, self.pos_a)
        self.obstacle_rows = np.asarray(obstacle_rows, dtype=int)
        same = (full[self.pos_a] == full[self.pos_b]).all(axis=1)
        self.rigid = len(self.obstacle_rows) + np.flatnonzero(same)
        """Self pairs on the same chains: their distance never changes (pair indices)."""
        n_obs, n_pairs = len(self.obstacle_rows), len(self.obstacle_rows) + len(self_a)
        self.changing_self = np.flatnonzero(~same)
        """The other self pairs, as indices among the self pairs."""
        self.changing = np.concatenate([np.arange(n_obs), n_obs + self.changing_self])
        """The pairs whose distance may change along a segment (the obstacle pairs and
        :attr:`changing_self`; pair indices)."""
        self.skip_rigid = len(self.rigid) >= RIGID_SHARE * max(n_pairs, 1)
        """Whether bounds and floors are computed for the changing pairs alone: gathering
        their columns costs more than it saves unless the rigid pairs are many (a humanoid's
        upper body: 54 %; an arm on a mobile base: few)."""

    def speeds(self, rho: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """(n, K) Λ per pair from ρ (n, E_m, n_dof) and joint steps |Δq| (n, n_dof)."""
        parts = [np.einsum("nej,nj->ne", rho[:, self.obstacle_rows], dq)]
        full = np.concatenate([rho, np.zeros((rho.shape[0], 1, rho.shape[2]))], axis=1)
        # per shape and distinct row m: Σ_j ρ_ej |Δq_j| off_mj, then one value per pair
        by_b = np.einsum("nej,nj,mj->nme", full, dq, self.off_b, optimize=True)
        by_a = np.einsum("nej,nj,mj->nme", full, dq, self.off_a, optimize=True)
        own_a = by_b[:, self.off_b_row, self.pos_a]
        own_b = by_a[:, self.off_a_row, self.pos_b]
        parts.append(own_a + own_b)
        return np.concatenate(parts, axis=1)

    def growth(self, dq: np.ndarray) -> np.ndarray:
        """(S, K) A per pair for segment steps |Δq| (S, n_dof)."""
        A = dq @ self.omega.T
        full = np.concatenate([A, np.zeros((len(dq), 1))], axis=1)
        own = np.maximum(full[:, self.pos_a], full[:, self.pos_b])
        return np.concatenate([A[:, self.obstacle_rows], own], axis=1)
