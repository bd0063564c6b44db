"""The phases' collision certificates, computed beside the solves.

A walk's phases are solved one after the other (each starts where the last ended), but the
certificate of phase k (:func:`casplan.check.trajectory_is_safe`, its proof of no
self-collision between samples) needs only phase k's trajectory: it can run while phase k + 1
is solved. :class:`BackgroundCertifier` does that in a worker process forked from the walking
one: it shares the compiled phase problems as they are (nothing is pickled but trajectories and
reports) and runs the same function on them, so its reports are the ones the walking process
would compute. Where no second core or no ``fork`` is available (:func:`background_available`)
the walk certifies each phase itself, as :func:`casplan.solve` does.

The worker is a snapshot of the problems at the time of the fork: when a problem's collision
world changes afterwards (an obstacle added, moved or removed, the ACM edited), the next
submission forks a fresh worker, so no certificate is ever computed against a stale world.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import time
import weakref
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass
from multiprocessing.connection import Connection
from typing import Protocol

import numpy as np

from casplan.check import SafetyReport, trajectory_is_safe
from casplan.problem import Problem

ANSWER_TIMEOUT = 60.0
"""Seconds to wait for the worker's answer before certifying here instead (a certificate takes
milliseconds to a second; a worker that is silent that long is stuck and is stopped)."""


@dataclass(frozen=True)
class Certificate:
    """One phase's dense check: its report and the seconds it took (in the worker or here)."""

    report: SafetyReport
    seconds: float


class PhaseCertifier(Protocol):
    """Certifies phase trajectories beside the solves, answering in submission order."""

    def submit(self, kind: str, trajectory: np.ndarray) -> None:
        """Queue the certificate of a trajectory of the phase problem ``kind``."""

    def ready(self) -> bool:
        """Whether :meth:`take` would return without waiting."""

    def take(self) -> Certificate:
        """The oldest certificate not taken yet (waits for it)."""


def certify(problem: Problem, trajectory: np.ndarray) -> Certificate:
    """The certificate of one trajectory, timed."""
    t0 = time.perf_counter()
    report = trajectory_is_safe(trajectory, problem)
    return Certificate(report, time.perf_counter() - t0)


def _fingerprint(problems: Mapping[str, Problem]) -> tuple[tuple[int, int], ...]:
    """What a certificate depends on that can change after a problem is built: each collision
    world's obstacle and ACM versions."""
    worlds = (p.collision.world for p in problems.values())
    return tuple((w.obstacle_version, w.acm.version) for w in worlds)


def _serve(problems: Mapping[str, Problem], conn: Connection) -> None:
    """The worker: certify (kind, trajectory) jobs until told to stop (None) or orphaned."""
    while True:
        try:
            job = conn.recv()
        except (EOFError, OSError):
            return
        if job is None:
            return
        kind, trajectory = job
        try:
            found = certify(problems[kind], trajectory)
            conn.send((found.report.to_dict(), found.seconds))
        except Exception as err:  # the parent certifies it again, where it raises
            conn.send((None, f"{type(err).__name__}: {err}"))


def background_available() -> bool:
    """A second core to run on and the ``fork`` start method to share the problems with."""
    return (os.cpu_count() or 1) >= 2 and "fork" in multiprocessing.get_all_start_methods()


class BackgroundCertifier:
    """Certifies in a forked worker process, one trajectory at a time, in order.

    When the worker cannot answer (it died, or a check raised there), the parent certifies the
    trajectory itself, so a certificate is never lost and an error is raised where it belongs.

    Args:
        problems: The phase problems by kind (shared with the worker by the fork).
    """

    def __init__(self, problems: Mapping[str, Problem]) -> None:
        self.problems = problems
        self._jobs: deque[tuple[str, np.ndarray]] = deque()
        self._answers: deque[tuple[dict | None, float | str]] = deque()
        self._conn: Connection | None = None
        self._process: multiprocessing.process.BaseProcess | None = None
        self._snapshot: tuple[tuple[int, int], ...] = ()
        self._finalizer: weakref.finalize | None = None

    def _start(self) -> None:
        """Fork a worker holding the problems as they are now (after the old one answered)."""
        self.close()
        context = multiprocessing.get_context("fork")
        parent, child = context.Pipe()
        self._process = context.Process(target=_serve, args=(self.problems, child),
                                        name="casplan-certifier", daemon=True)
        self._process.start()
        child.close()
        self._conn, self._snapshot = parent, _fingerprint(self.problems)
        self._finalizer = weakref.finalize(self, _stop, self._process, parent)

    def submit(self, kind: str, trajectory: np.ndarray) -> None:
        """Queue the certificate of a trajectory of the phase problem ``kind`` (a fresh worker
        when the problems' worlds changed since the last fork)."""
        trajectory = np.array(trajectory, dtype=float)
        if self._conn is None or _fingerprint(self.problems) != self._snapshot:
            self._start()
        self._jobs.append((kind, trajectory))
        try:
            assert self._conn is not None
            self._conn.send((kind, trajectory))
        except (OSError, ValueError):
            self._lost()

    def pending(self) -> int:
        """Certificates submitted and not yet taken."""
        return len(self._jobs)

    @property
    def worker(self) -> multiprocessing.process.BaseProcess | None:
        """The worker process (None before the first submission or once it is gone)."""
        return self._process

    def ready(self) -> bool:
        """Whether :meth:`take` would return without waiting for the worker."""
        if self._answers or not self._jobs:
            return bool(self._answers)
        try:
            return self._conn is None or self._conn.poll()
        except (OSError, ValueError):
            self._lost()
            return True

    def take(self) -> Certificate:
        """The oldest certificate not taken yet (waits for the worker; certified here when the
        worker is gone or its check raised)."""
        if not self._answers:
            self._receive()
        kind, trajectory = self._jobs.popleft()
        report, seconds = self._answers.popleft()
        if report is None or isinstance(seconds, str):
            return certify(self.problems[kind], trajectory)
        return Certificate(SafetyReport.from_dict(report), float(seconds))

    def _receive(self) -> None:
        """One answer from the worker (or a blank one, certified here, when it is gone)."""
        answer: tuple[dict | None, float | str] = (None, "no worker")
        if self._conn is not None:
            try:
                if self._conn.poll(ANSWER_TIMEOUT):
                    answer = self._conn.recv()
                else:
                    self._lost()
            except (EOFError, OSError, ValueError):
                self._lost()
        self._answers.append(answer)

    def _lost(self) -> None:
        """Drop the worker; the jobs it has not answered are certified here when taken."""
        if self._finalizer is not None:
            self._finalizer.detach()
        if self._process is not None:
            _stop(self._process, self._conn)
        self._conn, self._process = None, None

    def close(self) -> None:
        """Collect the worker's outstanding answers, then stop it."""
        while self._conn is not None and len(self._answers) < len(self._jobs):
            self._receive()
        if self._conn is not None:
            with contextlib.suppress(OSError, ValueError):  # the worker is gone already
                self._conn.send(None)
        if self._process is not None:
            self._process.join(timeout=1.0)
        self._lost()


def _stop(process: multiprocessing.process.BaseProcess, conn: Connection | None) -> None:
    """End a worker and close its pipe (also when its certifier is garbage collected)."""
    if process.is_alive():
        process.terminate()
        process.join(timeout=1.0)
    if conn is not None:
        conn.close()
