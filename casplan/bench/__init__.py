"""Benchmarks behind ``casplan bench NAME``; module ``casplan.bench.NAME`` has ``main(argv)``."""

from __future__ import annotations

import importlib
from collections.abc import Sequence

from casplan.errors import CasplanError, did_you_mean

BENCHMARKS = ("core", "collision", "mbm", "pr2", "solvers")


def run_benchmark(name: str, argv: Sequence[str]) -> int:
    """Run benchmark ``name`` with its own command-line options."""
    if name not in BENCHMARKS:
        raise CasplanError(
            f"unknown benchmark '{name}'{did_you_mean(name, list(BENCHMARKS))}; "
            f"available: {', '.join(BENCHMARKS)}"
        )
    module = importlib.import_module(f"casplan.bench.{name}")
    return int(module.main(list(argv)) or 0)
