"""Running benchmark problems on a Ray cluster (optional extra ``casplan[ray]``)."""

from __future__ import annotations

from collections.abc import Callable

from casplan.errors import CasplanError


def run_on_ray(payload: list, address: str, finished: Callable[[int, dict], None]) -> None:
    """Submit every problem as a Ray task; report each as it completes.

    Args:
        payload: (problem dict, settings dict) pairs.
        address: A cluster address, or "local" to start a local instance (all cores).
        finished: Called with (index, result row) as tasks complete.
    """
    try:
        import ray
    except ImportError as err:
        raise CasplanError("--ray needs Ray: pip install 'casplan[ray]'") from err
    from casplan.bench.runner import run_problem

    started = not ray.is_initialized()
    if started:
        kwargs = {"include_dashboard": False, "log_to_driver": False}
        ray.init(**kwargs) if address == "local" else ray.init(address=address, **kwargs)
    remote = ray.remote(run_problem)
    refs = {remote.remote(*args): i for i, args in enumerate(payload)}
    pending = list(refs)
    try:
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                finished(refs[ref], ray.get(ref))
    finally:
        if started:
            ray.shutdown()
