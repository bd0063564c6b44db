"""Summaries of benchmark results: per scene and overall, as a table, JSON and a PNG figure.

A scene's statistics (:func:`summarize`; the keys of ``--json`` and of results.json's summary):
``problems`` (finished), ``valid``, ``invalid``, ``success_first`` and ``success`` (solved from
the first start, from any start), ``first_rate`` and ``success_rate`` (over valid problems),
``median_time`` and ``p95_time`` [s] (over valid problems, failed ones included),
``median_path_length`` [rad] (solved ones), ``timed_out``, ``crashed`` and ``errors`` (valid
problems that did not return: cut at the deadline, their worker died, a Python error), and
``split``: the mean seconds per valid problem in the collision rows, the QPs, the CasADi rows, the
dense check, the sampled paths' stage and the rest (``collision``, ``qp``, ``casadi``, ``check``,
``sampling``, ``other``; rows without a split — lost problems — count as zero),
``median_time_without_sampling`` [s] (the median of each valid problem's time less its
``sampling``: what the solves cost, where one robot needs sampled paths and another does not),
and ``median_cpu_time`` [s] (the worker's CPU time per problem: on a shared machine, a figure
the other processes do not inflate). A statistic without problems is ``null`` in JSON.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

SPLIT = ("collision", "qp", "casadi", "check", "sampling", "other")
"""Parts of the time split (:func:`casplan.bench.runner.time_split`)."""


def _stats(rows: list[dict]) -> dict:
    valid = [r for r in rows if r.get("valid")]
    times = [r["time"] for r in valid]
    solved = [r for r in valid if r["success"]]
    statuses = [r.get("status") for r in valid]
    return {
        "problems": len(rows),
        "valid": len(valid),
        "invalid": len(rows) - len(valid),
        "timed_out": statuses.count("timeout"),
        "crashed": statuses.count("crashed"),
        "errors": statuses.count("error"),
        "success_first": sum(r["first_init_success"] for r in valid),
        "success": len(solved),
        "success_rate": len(solved) / len(valid) if valid else float("nan"),
        "first_rate": sum(r["first_init_success"] for r in valid) / len(valid)
        if valid else float("nan"),
        "median_time": float(np.median(times)) if times else float("nan"),
        "p95_time": float(np.percentile(times, 95)) if times else float("nan"),
        "median_path_length": float(np.median([r["path_length"] for r in solved]))
        if solved else float("nan"),
        "split": {k: float(np.mean([r.get("split", {}).get(k, 0.0) for r in valid]))
                  if valid else float("nan") for k in SPLIT},
        "median_time_without_sampling": float(np.median(
            [r["time"] - r.get("split", {}).get("sampling", 0.0) for r in valid]))
        if valid else float("nan"),
        "median_cpu_time": float(np.median([r["cpu_time"] for r in valid if "cpu_time" in r]))
        if any("cpu_time" in r for r in valid) else float("nan"),
    }


def summarize(rows: list[dict]) -> dict:
    """{"scenes": {scene: stats}, "overall": stats}."""
    scenes: dict[str, list[dict]] = {}
    for row in rows:
        scenes.setdefault(row["scene"], []).append(row)
    return {"scenes": {s: _stats(r) for s, r in scenes.items()}, "overall": _stats(rows)}


def format_table(summary: dict) -> str:
    """The summary as a fixed-width table (``lost``: timed out, crashed or failed by an
    error)."""
    head = (f"{'scene':<18} {'valid':>9} {'first':>7} {'multi':>7} {'median s':>9} "
            f"{'p95 s':>7} {'path':>6} {'lost':>5}")
    lines = [head, "-" * len(head)]
    items = [*summary["scenes"].items(), ("overall", summary["overall"])]
    for name, s in items:
        if name == "overall":
            lines.append("-" * len(head))
        lines.append(
            f"{name:<18} {s['valid']:>4}/{s['problems']:<4} {100 * s['first_rate']:>6.1f}% "
            f"{100 * s['success_rate']:>6.1f}% {s['median_time']:>9.3f} {s['p95_time']:>7.2f} "
            f"{s['median_path_length']:>6.2f} {s['timed_out'] + s['crashed'] + s['errors']:>5}")
    return "\n".join(lines)


def format_split(summary: dict) -> str:
    """The time split per scene: mean seconds per valid problem in each part, and shares; the
    median time without the sampling and the median CPU time."""
    head = (f"{'time split, mean s':<18} " + " ".join(f"{k:>9}" for k in SPLIT)
            + "  median w/o sampling  median cpu s")
    lines = [head, "-" * len(head)]
    items = [*summary["scenes"].items(), ("overall", summary["overall"])]
    for name, s in items:
        split = s.get("split") or {}
        lines.append(f"{name:<18} " + " ".join(f"{split.get(k, math.nan):>9.3f}" for k in SPLIT)
                     + f"  {s.get('median_time_without_sampling', math.nan):>19.3f}"
                     + f"  {s.get('median_cpu_time', math.nan):>12.3f}")
    total = sum(summary["overall"].get("split", {}).get(k, 0.0) for k in SPLIT)
    if total > 0:
        shares = summary["overall"]["split"]
        lines.append(f"{'overall share':<18} " + " ".join(
            f"{100 * shares[k] / total:>8.1f}%" for k in SPLIT))
    return "\n".join(lines)


def json_safe(value: Any) -> Any:
    """``value`` with NaN and infinities as None and numpy scalars and arrays as Python ones,
    so that it is strict JSON."""
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_safe(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def write_json(path: str | Path, data: Any) -> Path:
    """``data`` as strict JSON (see :func:`json_safe`) to ``path``; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(json_safe(data), indent=1, allow_nan=False))
    return path


def write_outputs(rows: list[dict], summary: dict, out_dir: Path, title: str,
                  partial: bool = False, missing: list[str] | None = None) -> list[Path]:
    """results.json (every problem + the summary) and summary.png; returns the paths.

    Args:
        partial: The run was interrupted: results.json says so (``"partial": true``) and lists
            the problems not finished (``missing``).
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    written = [write_json(out_dir / "results.json",
                          {"title": title, "partial": partial, "missing": missing or [],
                           "summary": summary, "problems": rows})]
    figure = plot_summary(summary, out_dir / "summary.png", title) if rows else None
    if figure is not None:
        written.append(figure)
    return written


def plot_summary(summary: dict, path: Path, title: str) -> Path | None:
    """Success (first start and multi-start) and median/p95 time per scene, as a PNG."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    scenes = list(summary["scenes"])
    stats = [summary["scenes"][s] for s in scenes]
    x = np.arange(len(scenes))
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 4.2))
    ax1.bar(x - 0.2, [100 * s["first_rate"] for s in stats], 0.4, label="first start")
    ax1.bar(x + 0.2, [100 * s["success_rate"] for s in stats], 0.4, label="multi-start")
    ax1.set_ylabel("success over valid problems [%]")
    ax1.set_ylim(0, 105)
    ax1.legend(loc="lower left")
    ax2.bar(x - 0.2, [s["median_time"] for s in stats], 0.4, label="median")
    ax2.bar(x + 0.2, [s["p95_time"] for s in stats], 0.4, label="p95")
    ax2.set_ylabel("time per problem [s]")
    ax2.legend()
    for ax in (ax1, ax2):
        ax.set_xticks(x, scenes, rotation=30, ha="right")
        ax.grid(axis="y", alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
