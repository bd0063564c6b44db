"""The command-line flow shared by ``casplan bench mbm`` and ``casplan bench pr2``."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from casplan.bench.problems import BenchProblem
from casplan.bench.report import format_table, summarize, write_outputs
from casplan.bench.runner import run_all
from casplan.bench.settings import BenchSettings, load_settings


def common_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenes", nargs="+", help="only these scenes")
    parser.add_argument("--limit", type=int, help="at most this many problems per scene")
    parser.add_argument("--workers", type=int, help="worker processes (default: core count)")
    parser.add_argument("--settings", help="YAML file of benchmark settings")
    parser.add_argument("--out", default="results/bench", help="folder for the outputs")
    parser.add_argument("--ray", metavar="ADDRESS", help="run on a Ray cluster ('local': here)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def settings_for(args: argparse.Namespace, defaults: dict) -> BenchSettings:
    """The settings file's values over the benchmark's own defaults."""
    base = load_settings(args.settings) if args.settings else BenchSettings()
    given = base.model_dump(exclude_unset=True)
    return BenchSettings(**{**defaults, **given})


def execute(problems: list[BenchProblem], settings: BenchSettings, args: argparse.Namespace,
            title: str) -> int:
    """Run, print the table, write results.json and summary.png; partial rows as they finish."""
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    partial = out_dir / "partial.jsonl"
    partial.write_text("")
    t0 = time.perf_counter()
    rows = run_all(problems, settings, workers=args.workers, out_file=partial,
                   ray_address=args.ray, progress=not args.no_progress)
    wall = time.perf_counter() - t0
    summary = summarize(rows)
    summary["wall_time"] = wall
    summary["settings"] = settings.model_dump()
    print(f"{title}: {len(rows)} problems in {wall:.1f} s")
    print(format_table(summary))
    invalid = [r for r in rows if not r.get("valid")]
    for r in invalid[:10]:
        print(f"invalid {r['key']}: {r['invalid_reason']}")
    if len(invalid) > 10:
        print(f"... and {len(invalid) - 10} more invalid problems")
    for path in write_outputs(rows, summary, out_dir, title):
        print(f"wrote {path}")
    return 0
