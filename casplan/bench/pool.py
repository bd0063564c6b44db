"""Tasks in worker processes that may die or hang: per-task bookkeeping, replaced workers.

Why not :class:`concurrent.futures.ProcessPoolExecutor`: when one of its workers dies (``kill -9``,
a segfault in a native library, the OOM killer) the executor breaks as a whole — every pending
future fails with ``BrokenProcessPool``, without saying which task the dead worker held — and it
cannot stop one hung task without shutting everything down. Respawning the executor and
resubmitting what was not finished would rerun the culprit forever and still could not cut a hang.
So the scheduler here (:func:`run_tasks`) keeps its own workers, each with one task at a time and
its own channel: it knows which task every worker runs and since when. A worker that dies loses
exactly its task, recorded as ``crashed`` with the reason (the signal or exit code); a task that
runs past the deadline has its worker killed and is recorded as ``timeout``; in both cases a fresh
worker takes the next task. A task that raises is recorded as ``error``. On any exit — done,
Ctrl-C (``KeyboardInterrupt``) or an error — every worker is killed (SIGKILL: they hold no state
worth flushing), so nothing outlives the run.

Two backends implement :class:`Backend`: :class:`ProcessBackend` (local processes, here) and
:class:`casplan.bench.ray_backend.RayBackend` (one Ray actor per worker). Local workers are
forked from a fork server that has casplan imported (fast to replace, no fork of a threaded
parent) and ignore SIGINT: Ctrl-C in a terminal reaches the whole process group, and only this
process decides what stops.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import signal
import time
import traceback
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from multiprocessing.connection import wait as wait_any
from typing import Any, Literal, Protocol

from casplan.errors import CasplanError

Task = Callable[..., dict]
"""A picklable function run in a worker: ``task(*args) -> row`` (plain data)."""

LostCallback = Callable[[int, str, str, float], None]
"""``on_lost(index, status, reason, seconds)`` with status ``crashed``, ``timeout`` or ``error``."""

PRELOAD = ["casplan.bench.runner", "casplan.problem", "casplan.solving", "casplan.check"]
"""Modules the fork server imports once, so that a new worker starts in milliseconds."""

STARTUP_DEATHS = 3
"""Workers that die before they are ready, in a row, before the run gives up."""


class WorkerStartError(CasplanError):
    """No worker process could be started (its initialization failed or it kept dying)."""


@dataclass(frozen=True)
class Event:
    """What a worker reported: ``ready``, ``done`` (value: the row), ``raised`` (value: the
    error, one line), ``failed`` (its initialization raised; value: the error) or ``died``
    (value: why)."""

    kind: Literal["ready", "done", "raised", "failed", "died"]
    worker: Worker
    value: Any = None


class Worker(Protocol):
    """One worker: runs one task at a time."""

    @property
    def name(self) -> str:
        """How to tell it in a message (``pid 1234``, a Ray actor id)."""

    def submit(self, args: tuple) -> None:
        """Start a task (the worker is ready and idle)."""

    def kill(self) -> None:
        """Stop the worker at once, whatever it does."""


class Backend(Protocol):
    """Starts workers and waits for what they report."""

    def spawn(self) -> Worker:
        """A new worker; it reports ``ready`` (or ``failed``/``died``) when it can take tasks."""

    def wait(self, workers: Sequence[Worker], timeout: float | None) -> list[Event]:
        """Events of these workers, waiting at most ``timeout`` seconds for the first."""

    def close(self) -> None:
        """Release the backend (its workers are already killed)."""


@dataclass
class _Slot:
    since: float = field(default_factory=time.monotonic)
    index: int | None = None
    ready: bool = False


def run_tasks(backend: Backend, tasks: Sequence[tuple], workers: int, deadline: float,
              on_done: Callable[[int, dict], None], on_lost: LostCallback,
              startup: float = 600.0) -> None:
    """Run every task on at most ``workers`` workers; report each as it ends.

    Args:
        backend: Where workers run.
        tasks: The tasks' argument tuples.
        workers: Workers at the same time (≥ 1).
        deadline: Seconds a task may run before its worker is killed (``timeout``).
        on_done: Called with (index, row) for a task that returned.
        on_lost: Called with (index, status, reason, seconds) for a task that did not.
        startup: Seconds a new worker may take to become ready.

    Raises:
        WorkerStartError: Workers cannot be started.
        KeyboardInterrupt: Ctrl-C; the workers are killed first.
    """
    run = _Run(backend, tasks, max(1, workers), deadline, startup, on_done, on_lost)
    try:
        run.loop()
    finally:
        for worker in run.slots:
            worker.kill()
        backend.close()


class _Run:
    """The state of one :func:`run_tasks` call."""

    def __init__(self, backend: Backend, tasks: Sequence[tuple], workers: int, deadline: float,
                 startup: float, on_done: Callable[[int, dict], None], on_lost: LostCallback):
        self.backend, self.tasks, self.workers = backend, tasks, workers
        self.deadline, self.startup = deadline, startup
        self.on_done, self.on_lost = on_done, on_lost
        self.pending = deque(range(len(tasks)))
        self.slots: dict[Worker, _Slot] = {}
        self.startup_deaths = 0

    def loop(self) -> None:
        self._top_up()
        while self.slots:
            self._dispatch()
            for event in self.backend.wait(list(self.slots), self._timeout()):
                if event.worker in self.slots:
                    self._handle(event)
            self._cut_overdue()
            self._top_up()

    def _busy(self) -> int:
        return sum(slot.index is not None for slot in self.slots.values())

    def _top_up(self) -> None:
        """As many workers as there is work for (up to ``workers``)."""
        want = min(self.workers, len(self.pending) + self._busy())
        idle = [w for w, s in self.slots.items() if s.index is None]
        while len(self.slots) > want and idle:
            worker = idle.pop()
            worker.kill()
            del self.slots[worker]
        while len(self.slots) < want:
            self.slots[self.backend.spawn()] = _Slot()

    def _dispatch(self) -> None:
        for worker, slot in self.slots.items():
            if slot.ready and slot.index is None and self.pending:
                slot.index, slot.since = self.pending.popleft(), time.monotonic()
                worker.submit(self.tasks[slot.index])

    def _timeout(self) -> float:
        now = time.monotonic()
        ends = [s.since + (self.deadline if s.ready else self.startup) - now
                for s in self.slots.values() if s.index is not None or not s.ready]
        return max(0.0, min(ends, default=1.0))

    def _handle(self, event: Event) -> None:
        slot = self.slots[event.worker]
        if event.kind == "ready":
            slot.ready, slot.since, self.startup_deaths = True, time.monotonic(), 0
        elif event.kind == "failed":
            raise WorkerStartError(f"a benchmark worker could not start: {event.value}")
        elif event.kind in ("done", "raised"):
            index, slot.index = slot.index, None
            if index is not None and event.kind == "done":
                self.on_done(index, event.value)
            elif index is not None:
                self.on_lost(index, "error", str(event.value), time.monotonic() - slot.since)
        else:
            self._lost(event.worker, "crashed",
                       f"its worker ({event.worker.name}) died: {event.value}")

    def _lost(self, worker: Worker, status: str, reason: str) -> None:
        """Drop a worker (dead or killed); its task, if any, is reported lost."""
        slot = self.slots.pop(worker)
        if slot.index is not None:
            self.on_lost(slot.index, status, reason, time.monotonic() - slot.since)
        elif not slot.ready:
            self.startup_deaths += 1
            if self.startup_deaths >= STARTUP_DEATHS:
                raise WorkerStartError(f"benchmark workers keep dying before they start "
                                       f"({reason})")

    def _cut_overdue(self) -> None:
        now = time.monotonic()
        for worker, slot in list(self.slots.items()):
            if not slot.ready and now - slot.since > self.startup:
                raise WorkerStartError(f"a benchmark worker did not start within "
                                       f"{self.startup:g} s")
            if slot.index is not None and now - slot.since > self.deadline:
                worker.kill()
                self._lost(worker, "timeout", f"no result after {now - slot.since:.1f} s "
                                              f"(limit {self.deadline:g} s): its worker "
                                              f"({worker.name}) was killed")


def describe_error(err: BaseException) -> str:
    """``Type: message (at file:line)`` of an exception, for a row's reason."""
    frames = traceback.extract_tb(err.__traceback__)
    where = f" (at {frames[-1].filename}:{frames[-1].lineno})" if frames else ""
    return f"{type(err).__name__}: {err}{where}"


def _serve(conn: Any, task: Task, init: Callable[[], None] | None) -> None:
    """A local worker's main loop: init, say ready, then run tasks until told to stop."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        if init is not None:
            init()
    except Exception as err:
        conn.send(("failed", describe_error(err)))
        return
    conn.send(("ready", None))
    while True:
        try:
            args = conn.recv()
        except (EOFError, OSError):
            return
        if args is None:
            return
        try:
            reply: tuple[str, Any] = ("done", task(*args))
        except Exception as err:
            reply = ("raised", describe_error(err))
        conn.send(reply)


def exit_reason(code: int | None) -> str:
    """A process's end in words: ``killed by SIGKILL``, ``exit code 1``."""
    if code is None:
        return "it vanished"
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit code {code}"


class _ProcessWorker:
    """A local worker process and the parent's end of its pipe."""

    def __init__(self, ctx: Any, task: Task, init: Callable[[], None] | None) -> None:
        self.conn, child = ctx.Pipe()
        self.process = ctx.Process(target=_serve, args=(child, task, init), daemon=True,
                                   name="casplan-bench-worker")
        self.process.start()
        child.close()

    @property
    def name(self) -> str:
        return f"pid {self.process.pid}"

    def submit(self, args: tuple) -> None:
        with contextlib.suppress(OSError):  # it died: its sentinel reports it
            self.conn.send(args)

    def kill(self) -> None:
        if self.process.is_alive():
            self.process.kill()
        self.process.join(1.0)
        self.conn.close()

    def receive(self) -> Event:
        """The next message, or ``died`` when the pipe is closed."""
        try:
            if self.conn.poll():
                kind, value = self.conn.recv()
                return Event(kind, self, value)
        except (EOFError, OSError):
            pass
        self.process.join(1.0)
        return Event("died", self, exit_reason(self.process.exitcode))


class ProcessBackend:
    """Workers as local processes forked from a fork server.

    Args:
        task: What a worker runs per task (picklable).
        init: Run once in each new worker before it says ready (e.g. loading robots).
    """

    def __init__(self, task: Task, init: Callable[[], None] | None = None) -> None:
        self.task, self.init = task, init
        self.ctx = mp.get_context("forkserver")
        self.ctx.set_forkserver_preload(PRELOAD)

    def spawn(self) -> _ProcessWorker:
        return _ProcessWorker(self.ctx, self.task, self.init)

    def wait(self, workers: Sequence[Worker], timeout: float | None) -> list[Event]:
        owners: dict[Any, _ProcessWorker] = {}
        for worker in workers:
            assert isinstance(worker, _ProcessWorker)
            owners[worker.conn] = owners[worker.process.sentinel] = worker
        events, seen = [], set()
        for handle in wait_any(list(owners), timeout):
            worker = owners[handle]
            if worker not in seen:
                seen.add(worker)
                events.append(worker.receive())
        return events

    def close(self) -> None:
        pass
