"""Text and plot data of the GUI panels: costs and violations by name, contacts, SQP progress."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

VIOLATION_FLOOR = 1e-12
"""Violations are plotted on a log scale, clipped below at this value [m or rad]."""


def costs_markdown(costs: dict[str, float], violations: dict[str, float],
                   tolerance: float = 1e-4, status: str = "") -> str:
    """A markdown table of per-term costs and constraint violations (violations over the
    tolerance are marked ✗)."""
    lines = [f"**status** `{status}`", ""] if status else []
    lines += ["| term | cost |", "|---|---:|"]
    lines += [f"| {name} | {value:.4g} |" for name, value in costs.items()] or ["| – | – |"]
    lines += ["", "| constraint | max violation |", "|---|---:|"]
    for name, value in violations.items():
        mark = " ✗" if value > tolerance else ""
        lines.append(f"| {name} | {value:.3g}{mark} |")
    if not violations:
        lines.append("| – | – |")
    return "\n".join(lines)


def contacts_markdown(contacts: Sequence, step: int, limit: int = 8) -> str:
    """The contacts of one waypoint, closest first (at most ``limit`` lines)."""
    if not contacts:
        return f"waypoint {step}: no contact within the margin + 4 cm"
    lines = [f"waypoint {step}: {len(contacts)} contact(s)", ""]
    lines += [f"- {c.describe()}" for c in contacts[:limit]]
    if len(contacts) > limit:
        lines.append(f"- … {len(contacts) - limit} more")
    return "\n".join(lines)


def progress_data(log: Sequence) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(iteration, merit, max violation) of the accepted (and converging) SQP steps.

    Iteration k is the point after k accepted steps; violations are clipped at
    :data:`VIOLATION_FLOOR` for the log scale.
    """
    kept = [r for r in log if r.outcome in ("accepted", "converged")]
    if not kept:
        return np.zeros(0), np.zeros(0), np.zeros(0)
    it = np.array([r.iteration + (r.outcome == "accepted") for r in kept], float)
    merit = np.array([r.merit for r in kept], float)
    viol = np.maximum(np.array([r.max_violation for r in kept], float), VIOLATION_FLOOR)
    return it, merit, viol


def uplot_config() -> dict:
    """Series, scales and axes of the progress plot: merit (left), max violation (right, log)."""
    return {
        "series": (
            {"label": "iteration"},
            {"label": "merit", "stroke": "#1f5fbf", "width": 2, "scale": "merit"},
            {"label": "max violation", "stroke": "#d03030", "width": 2, "scale": "viol"},
        ),
        "scales": {"x": {"time": False, "auto": True}, "merit": {"auto": True},
                   "viol": {"auto": True, "distr": 3, "log": 10}},
        "axes": ({}, {"scale": "merit"}, {"scale": "viol", "side": 1}),
    }
