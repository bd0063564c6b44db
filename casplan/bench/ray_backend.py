"""Benchmark workers on a Ray cluster (optional extra ``casplan[ray]``).

Each worker is a Ray actor (one CPU), driven by :func:`casplan.bench.pool.run_tasks` like a local
process: one task at a time, so the scheduler knows which problem each actor holds and since
when. An actor that dies loses its problem (recorded as crashed); one past the deadline is killed
with ``ray.kill`` and replaced (the problem recorded as timed out). Plain Ray tasks would not do:
a queued task's start is not known to the driver, so its deadline could not be kept.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from typing import Any

from casplan.bench.pool import Event, Task, Worker, describe_error
from casplan.errors import CasplanError

WAIT_SLICE = 1.0
"""Longest single ``ray.wait`` [s], so that Ctrl-C is seen promptly."""


def import_ray() -> Any:
    """The ``ray`` module, or a CasplanError saying how to install it."""
    try:
        import ray
    except ImportError as err:
        raise CasplanError("--ray needs Ray: pip install 'casplan[ray]'") from err
    return ray


class _Actor:
    """The body of a worker actor: initialization, then one task per call."""

    def __init__(self, task: Task, init: Callable[[], None] | None) -> None:
        self.task, self.failure = task, None
        try:
            if init is not None:
                init()
        except Exception as err:
            self.failure = describe_error(err)

    def ready(self) -> tuple[str, Any]:
        """``("ready", pid)``, or ``("failed", error)`` when the initialization raised."""
        return ("failed", self.failure) if self.failure else ("ready", os.getpid())

    def run(self, *args: Any) -> tuple[str, Any]:
        try:
            return "done", self.task(*args)
        except Exception as err:
            return "raised", describe_error(err)


class _RayWorker:
    """An actor and the reference of what it is doing (its start, or a task)."""

    def __init__(self, actor: Any) -> None:
        self.actor = actor
        self.ref: Any = actor.ready.remote()
        self.pid: int | None = None

    @property
    def name(self) -> str:
        return "a Ray actor" if self.pid is None else f"a Ray actor, pid {self.pid}"

    def submit(self, args: tuple) -> None:
        self.ref = self.actor.run.remote(*args)

    def kill(self) -> None:
        import ray

        ray.kill(self.actor, no_restart=True)


class RayBackend:
    """Workers as Ray actors (``ray.init`` is the caller's business).

    Args:
        task: What a worker runs per task.
        init: Run once in each new actor (e.g. loading robots).
    """

    def __init__(self, task: Task, init: Callable[[], None] | None = None) -> None:
        ray = import_ray()
        self.task, self.init = task, init
        self.actor_class = ray.remote(num_cpus=1, max_restarts=0)(_Actor)

    def spawn(self) -> _RayWorker:
        return _RayWorker(self.actor_class.remote(self.task, self.init))

    def wait(self, workers: Sequence[Worker], timeout: float | None) -> list[Event]:
        import ray

        owners = {w.ref: w for w in workers if isinstance(w, _RayWorker) and w.ref is not None}
        if not owners:
            return []
        slice_ = WAIT_SLICE if timeout is None else min(timeout, WAIT_SLICE)
        done, _ = ray.wait(list(owners), num_returns=1, timeout=slice_)
        events = []
        for ref in done:
            worker = owners[ref]
            worker.ref = None
            try:
                kind, value = ray.get(ref)
            except (ray.exceptions.RayActorError, ray.exceptions.WorkerCrashedError) as err:
                events.append(Event("died", worker, _first_line(err)))
            else:
                if kind == "ready":
                    worker.pid = value
                events.append(Event(kind, worker, value))
        return events

    def close(self) -> None:
        pass


def _first_line(err: BaseException) -> str:
    text = str(err).strip()
    return text.splitlines()[0] if text else type(err).__name__


def cluster_cpus() -> int:
    """CPUs of the connected cluster (at least 1)."""
    import ray

    return max(1, int(ray.cluster_resources().get("CPU", 1)))


def connect(address: str) -> bool:
    """Connect to ``address`` ("local": start a local instance) unless connected; returns
    whether this call started it (the caller then shuts it down)."""
    ray = import_ray()
    if ray.is_initialized():
        return False
    kwargs = {"include_dashboard": False, "log_to_driver": False}
    if address == "local":
        ray.init(**kwargs)
    else:
        ray.init(address=address, **kwargs)
    return True
