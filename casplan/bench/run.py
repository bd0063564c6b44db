"""The command-line flow shared by ``casplan bench mbm`` and ``casplan bench pr2``.

A run writes into ``--out``: ``partial.jsonl`` (a header, then each problem's row the moment it
finishes), then ``results.json`` (every row and the summary) and ``summary.png``. Ctrl-C stops
the workers at once, keeps what finished (results.json then says ``"partial": true`` and lists
the ``missing`` problems) and exits with 130; running the same command again resumes: the
finished problems are reused, not solved again (``--resume`` insists on it, ``--fresh`` starts
over).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from casplan.bench import add_json_argument, describe, positive_int
from casplan.bench.journal import ResumeMode, run_digest, start
from casplan.bench.problems import BenchProblem
from casplan.bench.report import (
    format_split,
    format_table,
    summarize,
    write_json,
    write_outputs,
)
from casplan.bench.runner import BenchInterrupted, run_all
from casplan.bench.settings import BenchSettings, load_settings

EXIT_INTERRUPTED = 130
LOST = ("timeout", "crashed", "error")
"""Statuses of problems that did not return (see :mod:`casplan.bench.runner`)."""

OUTPUTS = """\
outputs (in --out): partial.jsonl as problems finish, then results.json and summary.png.
Ctrl-C keeps what finished (results.json marked "partial") and exits with 130; the same
command again resumes the run (--fresh: start over).

--json FILE: {"benchmark", "title", "partial", "problems" (of the set), "finished",
"wall_time" [s], "scenes": {scene: stats}, "overall": stats}, where stats are: problems,
valid, invalid, success_first, success (solved from the first start, from any),
first_rate, success_rate (over valid problems), median_time, p95_time [s] (valid
problems), median_path_length [rad] (solved ones), timed_out, crashed, errors (valid
problems that did not return). Statistics without problems are null."""


def common_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of every problem-set benchmark; the parser's description is cleaned of
    markup and its epilog describes the outputs."""
    parser.description = describe(parser.description)
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.epilog = OUTPUTS
    parser.add_argument("--scenes", nargs="+", help="only these scenes")
    parser.add_argument("--limit", type=positive_int, metavar="N",
                        help="at most N problems per scene (a positive integer)")
    parser.add_argument("--workers", type=positive_int, metavar="N",
                        help="worker processes (default: the core count, or the Ray cluster's "
                             "CPUs)")
    parser.add_argument("--settings", help="YAML file of benchmark settings")
    parser.add_argument("--out", default="results/bench", help="folder for the outputs")
    again = parser.add_mutually_exclusive_group()
    again.add_argument("--resume", action="store_true",
                       help="resume the run in --out (an error unless it holds one of the same "
                            "problems and settings); the default when it holds an unfinished "
                            "one")
    again.add_argument("--fresh", action="store_true",
                       help="start afresh even if --out holds an unfinished run")
    parser.add_argument("--ray", metavar="ADDRESS", help="run on a Ray cluster ('local': here)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_json_argument(parser)
    parser.set_defaults(benchmark=parser.prog.split()[-1])


def settings_for(args: argparse.Namespace, defaults: dict) -> BenchSettings:
    """The settings file's values over the benchmark's own defaults."""
    base = load_settings(args.settings) if args.settings else BenchSettings()
    given = base.model_dump(exclude_unset=True)
    return BenchSettings(**{**defaults, **given})


def _mode(args: argparse.Namespace) -> ResumeMode:
    return "resume" if args.resume else "fresh" if args.fresh else "auto"


def execute(problems: list[BenchProblem], settings: BenchSettings, args: argparse.Namespace,
            title: str) -> int:
    """Run (resuming when asked or when --out holds an unfinished run of the same problems),
    print the table, write results.json, summary.png and the --json summary.

    Returns:
        0, or 130 when interrupted (the outputs then hold what finished).
    """
    out_dir = Path(args.out)
    partial = out_dir / "partial.jsonl"
    keys = [p.key for p in problems]
    resumed = start(partial, run_digest(problems, settings), keys, title, _mode(args))
    if resumed.note:
        print(resumed.note, flush=True)
    t0 = time.perf_counter()
    try:
        rows, interrupted = run_all(problems, settings, workers=args.workers, out_file=partial,
                                    ray_address=args.ray, progress=not args.no_progress,
                                    done=resumed.rows), False
    except BenchInterrupted as stop:
        rows, interrupted = stop.rows, True
    wall = time.perf_counter() - t0
    summary = summarize(rows)
    summary["wall_time"] = wall
    summary["settings"] = settings.model_dump()
    _report(rows, summary, title, len(problems), interrupted)
    finished = {r["key"] for r in rows}
    missing = [k for k in keys if k not in finished]
    for path in write_outputs(rows, summary, out_dir, title, interrupted, missing):
        print(f"wrote {path}")
    if args.json:
        data = {"benchmark": args.benchmark, "title": title, "partial": interrupted,
                "problems": len(problems), "finished": len(rows), "wall_time": wall,
                "scenes": summary["scenes"], "overall": summary["overall"]}
        print(f"wrote {write_json(args.json, data)}")
    if interrupted:
        print(f"interrupted: {len(rows)} of {len(problems)} problems finished, kept in "
              f"{partial}; the same command resumes the run")
        return EXIT_INTERRUPTED
    return 0


def _report(rows: list[dict], summary: dict, title: str, total: int, interrupted: bool) -> None:
    """The table, and the problems that were invalid or lost, on stdout."""
    done = f"{len(rows)} of {total}" if interrupted else f"{len(rows)}"
    print(f"{title}: {done} problems in {summary['wall_time']:.1f} s")
    print(format_table(summary))
    print(format_split(summary))
    invalid = [r for r in rows if not r.get("valid")]
    lost = [r for r in rows if r.get("status") in LOST]
    for label, items in (("invalid", invalid), ("lost", lost)):
        for r in items[:10]:
            print(f"invalid {r['key']}: {r['invalid_reason']}" if label == "invalid" else
                  f"{r['status']} {r['key']}: {r['reason']}")
        if len(items) > 10:
            print(f"... and {len(items) - 10} more {label} problems")
