"""The certificate's search: subdivide every segment until each interval is proven or fails.

Round 0 samples every waypoint. A round then takes the intervals not yet proven and

1. computes every pair's floor (:func:`~casplan.certify.motion.interval_floor`) from the
   bounds at its two ends; a pair proves the interval when its floor reaches its *target*
   ``min(fraction · min(c_a, c_b), cap)`` (so the certified clearance is a fair share of the
   clearance measured, not just ≥ 0); a pair judged on cheap bounds must reach ``cap``;
2. asks for exact distances only for the pairs that fail on cheap end bounds, and recomputes
   their floors;
3. splits each interval still open into ``m`` equal parts — ``m`` from how far the worst pair's
   end samples reach (:func:`~casplan.certify.motion.reach`), 2 to :data:`MAX_PARTS` — and
   samples the new points of all segments in one batch (one FK call, the cheap bounds
   vectorized).

A pair whose floor on every whole segment, from the waypoints' bounds, already reaches
:data:`SETTLED_FLOOR` is *settled*: it is proven everywhere, whatever the later samples, so the
rounds after the first neither bound it at their new samples nor take its floors (most of a
mobile robot's thousands of self pairs, far apart all along: a fifth of the drive-and-reach's
certificate); the certified clearance takes its least floor.

A *rigid* pair (two links moved by the same DOFs) keeps its distance: it is bounded once, at
the first waypoint (exactly only where its cheap bound is below the cap), and the bounds are kept
by the pair table for later searches with the same kinematic parameters and settings.

An exact distance below 0 is a contact; from then on only the intervals before the earliest
contact are worked on, with as many samples again as were spent (at least :data:`MIN_EXTRA`),
earliest first, skipping those that cannot close within that (the approach to a contact, where
the clearance tends to 0): the contact reported is the earliest found. The search ends when no
interval is open (safe when there is no contact: the smallest floor is the certified
clearance), or when the work would pass ``max_samples`` (counted, or estimated from the
reaches): not proven, with the interval and the pair that need it — a huge joint jump, or a
clearance that tends to 0 (touching), ends there, fast.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from casplan.certify.clearance import PairTable
from casplan.certify.fk import BatchFK
from casplan.certify.motion import interval_floor, reach
from casplan.certify.samples import Configs, PairMotion, Rows

MAX_PARTS = 64
"""Most parts an interval is split into in one round."""
MAX_ROUNDS = 200
"""A guard: every round at least halves the open intervals."""
SETTLED_FLOOR = 0.05
"""[m]: a pair whose floor over every whole segment reaches this after the waypoints are
sampled is *settled*: proven everywhere, it is left out of every later round (its bounds at new
samples are not computed; the certified clearance takes its smallest floor)."""
MIN_EXTRA = 50
"""Samples at least that a search may spend before its first contact, looking for an earlier
one (at most as many as it had spent when it found it, otherwise)."""


@dataclass
class Finding:
    """The outcome of a search (see :class:`casplan.check.SafetyReport`)."""

    samples: int = 0
    contact: dict | None = None
    unproven: dict | None = None
    measured: float = math.inf
    certified: float = math.inf


@dataclass(frozen=True)
class Settings:
    """Tolerance [m] (taken off every exact distance), the sample cap, and the target of a
    proof: ``fraction`` of the smaller end clearance, at most ``cap`` [m]."""

    tolerance: float = 1e-6
    max_samples: int = 5_000
    fraction: float = 0.5
    cap: float = 0.005


class Search:
    """One certificate search over a trajectory (see the module docstring).

    Args:
        table: The pairs (of the problem's world and moving links).
        fk: FK with derivatives of ``table.links``.
        params: Kinematic parameter values.
        settings: Tolerance, cap and proof target.
    """

    def __init__(self, table: PairTable, fk: BatchFK, params: np.ndarray,
                 settings: Settings) -> None:
        self.table, self.fk, self.params, self.settings = table, fk, params, settings
        self.finding = Finding()
        self.static = table.static_poses()
        K = table.n_pairs
        n_obs = table.n_obstacle_pairs
        self.configs = Configs(np.zeros((0, len(table.links), 4, 4)), np.zeros((0, K)),
                               np.zeros((0, K), dtype=bool), np.zeros((0, n_obs), dtype=int),
                               np.zeros(0, dtype=int), np.zeros(0))
        self.rows = Rows(np.zeros(0, dtype=int), np.zeros(0), np.zeros(0, dtype=int),
                         np.zeros((0, K)))
        self.motion: PairMotion | None = None
        self.rigid_c: np.ndarray | None = None
        self.contact_key = math.inf  # segment + fraction of the earliest contact found
        self.budget = settings.max_samples  # lowered once a contact is found
        self.A = np.zeros((0, K))
        self.settled = np.zeros(K, dtype=bool)  # pairs proven on every segment (SETTLED_FLOOR)

    # ------------------------------------------------------------------------- evaluation

    def _evaluate(self, Q: np.ndarray, seg: np.ndarray, f: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:
        """Add configurations Q with their cheap bounds; (their indices, ρ (n, E_m, n_dof))."""
        t = self.table
        T, dT = self.fk(Q, self.params)
        if self.motion is None:
            self.motion = self._pair_motion(T, dT)
            self._kept_rigid()
        changing = (self.motion.changing_self if self.rigid_c is not None and
                    self.motion.skip_rigid else None)
        obstacles = None
        if self.settled.any():  # bound only the pairs still open
            n_obs = t.n_obstacle_pairs
            obstacles = np.flatnonzero(~self.settled[:n_obs])
            open_self = np.flatnonzero(~self.settled[n_obs:])
            changing = open_self if changing is None else np.intersect1d(changing, open_self)
        c, piece = t.cheap(t.entry_poses(T, self.static), changing, obstacles)
        self.finding.samples += len(Q)
        exact = np.zeros(c.shape, dtype=bool)
        if self.rigid_c is not None:
            c[:, self.motion.rigid], exact[:, self.motion.rigid] = self.rigid_c, True
        idx = self.configs.add(Configs(T, c, exact, piece, seg, f))
        if self.rigid_c is None:
            self._rigid(idx[0])
        return idx, t.points.speeds(T, dT, self.motion.omega)

    def _pair_motion(self, T: np.ndarray, dT: np.ndarray) -> PairMotion:
        """The pairs' motion bounds, kept by the table per set of obstacle pairs (the chains
        and the |ω_j| do not depend on the configuration, nor on the trajectory)."""
        t = self.table
        key = t.obstacle_rows.tobytes()
        motion = t.motions.get(key)
        if motion is None:
            motion = t.motions[key] = PairMotion(t.moving, len(t.world.entries), t.self_a,
                                                 t.self_b, t.points.link_of_shape,
                                                 t.obstacle_rows, T, dT)
        return motion

    def _rigid_key(self) -> tuple:
        assert self.motion is not None
        return (self.motion.rigid.tobytes(), np.asarray(self.params, float).tobytes(),
                self.settings.tolerance, self.settings.cap)

    def _kept_rigid(self) -> None:
        """Take the rigid pairs' bounds the table kept from an earlier search, if any (their
        cheap bounds are then not computed at any sample)."""
        kept = self.table.rigid_bounds.get(self._rigid_key())
        if kept is not None:
            self.rigid_c, measured = kept
            self.finding.measured = min(self.finding.measured, measured)

    def _rigid(self, i: int) -> None:
        """Bounds of the rigid pairs at configuration i, then copied to every other.

        A rigid pair's distance is the same at every configuration, so its bound at i is its
        floor everywhere: exact distances are asked only where the cheap bound is below the
        cap (a cheap bound of at least ``cap`` proves every interval). The bounds depend on the
        kinematic parameters alone, so the table keeps them for later searches with the same
        parameters and settings (none kept when a rigid pair touches: that search records the
        contact again)."""
        assert self.motion is not None
        rigid = self.motion.rigid
        near = rigid[self.configs.c[i, rigid] < self.settings.cap]
        self._refine(np.full(len(near), i), near)
        bounds = self.configs.c[i, rigid].copy()
        measured = float(self.configs.c[i, near].min(initial=np.inf))
        if self.finding.contact is None:
            self.table.rigid_bounds[self._rigid_key()] = (bounds,
                                                          measured + self.settings.tolerance)
        self.rigid_c = bounds
        others = np.arange(len(self.configs.seg))
        self.configs.c[np.ix_(others, rigid)] = self.rigid_c
        self.configs.exact[np.ix_(others, rigid)] = True

    def _refine(self, cfg: np.ndarray, pairs: np.ndarray) -> None:
        """Exact distances of ``pairs`` at configurations ``cfg`` (a contact is recorded)."""
        if not len(pairs):
            return
        keep = ~self.configs.exact[cfg, pairs]
        cfg, pairs = cfg[keep], pairs[keep]
        order = np.lexsort((pairs, cfg))
        cfg, pairs = cfg[order], pairs[order]
        cuts = np.flatnonzero(np.diff(cfg)) + 1
        hits: list[tuple[int, float, int, float, int]] = []
        for u, ks in zip(np.split(cfg, cuts), np.split(pairs, cuts), strict=True):
            if not len(u):
                continue
            i = int(u[0])
            ks = np.unique(ks)
            d, piece = self.table.exact(self.configs.T[i], self.static, ks)
            self._store(i, ks, d, piece)
            if d.min() < 0.0:
                k = int(np.argmin(d))
                hits.append((int(self.configs.seg[i]), float(self.configs.f[i]), int(ks[k]),
                             float(d[k]), int(piece[k])))
        if hits:
            t, f, k, dist, nearest = min(hits)
            if self.finding.contact is None:  # go on before it with as many samples again
                done = self.finding.samples
                self.budget = min(self.settings.max_samples, done + max(done, MIN_EXTRA))
            if t + f < self.contact_key:
                link, other = self.table.pair_names(k, nearest)
                self.contact_key = t + f
                self.finding.contact = {"segment": t, "fraction": f, "link": link,
                                        "other": other, "depth": -dist}

    def _store(self, i: int, ks: np.ndarray, d: np.ndarray, piece: np.ndarray) -> None:
        configs = self.configs
        configs.c[i, ks] = d - self.settings.tolerance
        configs.exact[i, ks] = True
        obstacle = ks < self.table.n_obstacle_pairs
        configs.piece[i, ks[obstacle]] = piece[obstacle]
        self.finding.measured = min(self.finding.measured, float(d.min()))

    # -------------------------------------------------------------------------- the search

    def run(self, traj: np.ndarray) -> Finding:
        """Certify the joint-space interpolation of ``traj`` (n, n_dof) (module docstring)."""
        if self.table.n_pairs == 0:
            return self.finding
        n = len(traj)
        wp = np.arange(n)
        seg_w = np.minimum(wp, max(n - 2, 0))
        idx, rho = self._evaluate(traj, seg_w, (wp > seg_w).astype(float))
        if n == 1 or self.contact_key == 0.0:
            return self._single(idx)
        dq = np.abs(np.diff(traj, axis=0))
        assert self.motion is not None
        self.A = self.motion.growth(dq)
        segs = np.arange(n - 1)
        for end in (0, 1):
            lam = self.motion.speeds(rho[segs + end], dq)
            self.rows.add(Rows(segs, np.full(n - 1, float(end)), idx[segs + end], lam))
        ia, ib = segs, segs + (n - 1)
        self._settle(ia, ib)
        for _ in range(MAX_ROUNDS):
            ia, ib = self._close(ia, ib)
            if not len(ia):
                break
            ia, ib = self._split(traj, dq, ia, ib)
        return self.finding

    def _single(self, idx: np.ndarray) -> Finding:
        """A one-waypoint trajectory (or a contact at the start): exact distances of the pairs
        below the target cap at the first waypoint."""
        c = self.configs.c[idx[0]]
        near = np.flatnonzero(c < self.settings.cap)
        self._refine(np.full(len(near), idx[0]), near)
        if self.finding.contact is None:
            self.finding.certified = float(self.configs.c[idx[0]].min())
        return self.finding

    def _settle(self, ia: np.ndarray, ib: np.ndarray) -> None:
        """Mark settled the pairs whose floor on every segment (intervals ia → ib, the whole
        segments) reaches :data:`SETTLED_FLOOR`; the certified clearance takes their least."""
        lowest = self._floors(ia, ib)[0].min(axis=0)  # ia: one interval per segment, ≥ 1
        settled = lowest >= SETTLED_FLOOR
        if settled.any():
            self.finding.certified = min(self.finding.certified, float(lowest[settled].min()))
        self.settled = settled

    def _floors(self, ia: np.ndarray, ib: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(floors, targets) (I, K) of the intervals ia → ib (row indices); a settled pair's
        floor is +inf (proven)."""
        rows, c = self.rows, self.configs.c
        ca, cb = c[rows.cfg[ia]], c[rows.cfg[ib]]
        L = (rows.f[ib] - rows.f[ia])[:, None]
        assert self.motion is not None
        if self.motion.skip_rigid:  # a rigid pair keeps its distance: its bound is its floor
            k, F = self.motion.changing, np.minimum(ca, cb)
        else:
            k, F = np.arange(ca.shape[1]), np.empty(ca.shape)
        F[:, self.settled] = np.inf
        k = k[~self.settled[k]]
        F[:, k] = interval_floor(ca[:, k], cb[:, k], rows.lam[ia][:, k], rows.lam[ib][:, k],
                                 self.A[rows.seg[ia]][:, k], L)
        s = self.settings
        least = np.minimum(ca, cb)
        least[:, self.settled] = 0.0  # their bounds at later samples are not computed
        return F, np.clip(s.fraction * least, 0.0, s.cap)

    def _close(self, ia: np.ndarray, ib: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Refine where cheap bounds fail, drop the proven intervals; the open ones."""
        F, target = self._floors(ia, ib)
        exact = self.configs.exact
        ca, cb = self.rows.cfg[ia], self.rows.cfg[ib]
        known = exact[ca] & exact[cb]
        ask = ~known & ~(self.settings.cap <= F)
        if ask.any():
            ii, kk = np.nonzero(ask)
            self._refine(np.concatenate([ca[ii], cb[ii]]), np.concatenate([kk, kk]))
            redo = np.unique(ii)
            F[redo], target[redo] = self._floors(ia[redo], ib[redo])
        before = self.rows.seg[ia] + self.rows.f[ia] < self.contact_key
        if not before.all():  # past the earliest contact nothing needs proving
            ia, ib, F, target = ia[before], ib[before], F[before], target[before]
        proven = (target <= F).all(axis=1)
        if proven.any():
            self.finding.certified = min(self.finding.certified, float(F[proven].min()))
        return ia[~proven], ib[~proven]

    def _parts(self, ia: np.ndarray, ib: np.ndarray) -> np.ndarray | None:
        """Parts per open interval (0: give it up), or None after recording why the cap stops
        the search."""
        rows, c = self.rows, self.configs.c
        ca, cb = c[rows.cfg[ia]], c[rows.cfg[ib]]
        _, target = self._floors(ia, ib)
        A = self.A[rows.seg[ia]]
        S = reach(ca - target, rows.lam[ia], A) + reach(cb - target, rows.lam[ib], A)
        S[:, self.settled] = np.inf
        worst = S.min(axis=1)
        L = rows.f[ib] - rows.f[ia]
        with np.errstate(divide="ignore", invalid="ignore"):
            need = np.where(worst > 0.0, L / worst, np.inf)  # 0 / 0: touching, never closes
        parts = np.clip(np.ceil(1.25 * np.minimum(need, 1e9)), 2, MAX_PARTS).astype(int)
        samples = self.finding.samples
        if self.finding.contact is not None:
            return self._within_budget(parts, need, rows.seg[ia] + rows.f[ia])
        estimate = samples + float(need.sum())
        if max(estimate, samples + float((parts - 1).sum())) <= self.settings.max_samples:
            return parts
        i = int(np.argmax(need))
        self.finding.unproven = self._why(int(ia[i]), int(ib[i]), int(np.argmin(S[i])),
                                          estimate)
        return None

    def _within_budget(self, parts: np.ndarray, need: np.ndarray, key: np.ndarray
                       ) -> np.ndarray:
        """After a contact: the earliest intervals that fit what is left of the budget (an
        interval approaching the contact, whose clearance tends to 0, never does)."""
        left = self.budget - self.finding.samples
        order = np.argsort(key, kind="stable")
        fits = need[order] <= left
        spend = np.cumsum(np.where(fits, parts[order] - 1, 0))
        keep = np.zeros(len(parts), dtype=bool)
        keep[order] = fits & (spend <= left)
        return np.where(keep, parts, 0)

    def _why(self, a: int, b: int, k: int, estimate: float) -> dict:
        """The record of the interval a → b (rows) that the cap leaves unproven (pair k)."""
        rows, configs = self.rows, self.configs
        ga, gb = int(rows.cfg[a]), int(rows.cfg[b])
        piece = int(configs.piece[ga, k]) if k < self.table.n_obstacle_pairs else -1
        link, other = self.table.pair_names(k, piece)
        clearance = float(min(configs.c[ga, k], configs.c[gb, k]) + self.settings.tolerance)
        motion = float(max(rows.lam[a, k], rows.lam[b, k]))
        t, fa, fb = int(rows.seg[a]), float(rows.f[a]), float(rows.f[b])
        place = f"segment {t} + [{fa:.4g}, {fb:.4g}]"
        if clearance <= 10 * self.settings.tolerance:
            reason = (f"{link} vs {other} touch at {place} (clearance {clearance:.2g} m): "
                      "no sample spacing proves them apart")
        else:
            needed = "more than 1e12" if not estimate < 1e12 else f"about {estimate:.3g}"
            reason = (f"{place}: points move up to {motion:.3g} m per segment against "
                      f"{clearance * 1e3:.3g} mm of clearance ({link} vs {other}); proving it "
                      f"needs {needed} samples, over the cap of {self.settings.max_samples}")
        return {"reason": reason, "segment": t, "fraction": fa, "to_fraction": fb,
                "link": link, "other": other, "clearance": clearance, "motion": motion}

    def _split(self, traj: np.ndarray, dq: np.ndarray, ia: np.ndarray, ib: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
        """Sample the open intervals' inner points; the new intervals' ends."""
        parts = self._parts(ia, ib)
        if parts is None:
            return ia[:0], ib[:0]
        ia, ib, parts = ia[parts > 0], ib[parts > 0], parts[parts > 0]
        if not len(ia):
            return ia, ib
        rows = self.rows
        seg, fa, L = rows.seg[ia], rows.f[ia], rows.f[ib] - rows.f[ia]
        inner = parts - 1
        rep = np.repeat(np.arange(len(ia)), inner)
        k = np.arange(len(rep)) - np.repeat(np.cumsum(inner) - inner, inner) + 1
        f_new, seg_new = fa[rep] + L[rep] * k / parts[rep], seg[rep]
        Q = traj[seg_new] + f_new[:, None] * (traj[seg_new + 1] - traj[seg_new])
        idx, rho = self._evaluate(Q, seg_new, f_new)
        assert self.motion is not None
        new = rows.add(Rows(seg_new, f_new, idx, self.motion.speeds(rho, dq[seg_new])))
        slot = np.repeat(np.arange(len(ia)), parts)
        pos = np.arange(len(slot)) - np.repeat(np.cumsum(parts) - parts, parts)
        mid = new[0] + np.repeat(np.cumsum(inner) - inner, parts) + pos
        left = np.where(pos == 0, ia[slot], mid - 1)
        right = np.where(pos == parts[slot] - 1, ib[slot], mid)
        return left, right
