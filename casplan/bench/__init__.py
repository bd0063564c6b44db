"""Benchmarks behind ``casplan bench NAME``; module ``casplan.bench.NAME`` has ``main(argv)``.

Every benchmark takes ``--help`` and ``--json FILE`` (a machine-readable summary, its keys in the
benchmark's help).
"""

from __future__ import annotations

import argparse
import importlib
import inspect
import re
from collections.abc import Sequence

from casplan.errors import CasplanError, did_you_mean

BENCHMARKS = {
    "core": "compile and solve times of the tutorial specs, with both QP backends",
    "collision": "collision queries, swept linearization and one MotionBenchMaker solve",
    "mbm": "a MotionBenchMaker problem set in parallel (default: the Panda dev set)",
    "pr2": "TrajOpt's PR2 scenes in parallel, problems made by casplan's IK",
    "solvers": "SQP-OSQP, SQP-Clarabel and Ipopt on every spec in specs/",
    "ik": "casplan.ik on random reachable targets: table (arm) and kitchen counter (base)",
    "geometry": "a depth image as boxes, mesh or convex pieces: build, query, drive-and-reach",
    "humanoid": "Talos walks four steps (eight phase solves of three problems built once)",
    "online": "tesseract's online-planning benchmark: replans against a moving human",
}
"""Benchmark name → one line on what it measures."""


def benchmark_list() -> str:
    """The benchmarks, one line each."""
    width = max(map(len, BENCHMARKS))
    lines = [f"  {name:<{width}}  {line}" for name, line in BENCHMARKS.items()]
    return "benchmarks (casplan bench NAME --help for one's options):\n" + "\n".join(lines)


def run_benchmark(name: str, argv: Sequence[str]) -> int:
    """Run benchmark ``name`` with its own command-line options."""
    if name not in BENCHMARKS:
        raise CasplanError(
            f"unknown benchmark '{name}'{did_you_mean(name, list(BENCHMARKS))}; "
            f"available: {', '.join(BENCHMARKS)}"
        )
    module = importlib.import_module(f"casplan.bench.{name}")
    return int(module.main(list(argv)) or 0)


def describe(doc: str | None) -> str:
    """A docstring as plain help text: dedented, reST markup (double backticks, roles such as
    ``:mod:`x```) reduced to its text."""
    text = inspect.cleandoc(doc or "")
    text = re.sub(r":\w+:`~?([^`]+)`", r"\1", text)
    text = re.sub(r"``([^`]+)``", r"\1", text)
    return re.sub(r"`([^`]+)`", r"\1", text)


def bench_parser(prog: str, doc: str | None) -> argparse.ArgumentParser:
    """An argument parser for a benchmark: its docstring as the description, line breaks kept,
    and ``--json FILE``."""
    parser = argparse.ArgumentParser(prog=prog, description=describe(doc),
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    add_json_argument(parser)
    return parser


def add_json_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", metavar="FILE",
                        help="also write a machine-readable summary to FILE (its keys: in this "
                             "help)")


def positive_int(text: str) -> int:
    """argparse type: an integer ≥ 1 (``--runs``, ``--workers``, ``--limit``)."""
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer (1, 2, 3 …), got '{text}'")
    return value
