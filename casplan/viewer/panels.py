"""Text and plot data of the GUI panels: costs and violations by name, contacts, SQP progress."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

VIOLATION_FLOOR = 1e-12
"""Violations are plotted as log10, clipped below at this value [m or rad]."""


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
    """(iteration, merit, log10 of the max violation) after each accepted SQP step.

    Iteration k is the point after k accepted steps. A solve that converged without a step
    gives its one point at iteration 0. Violations are clipped at :data:`VIOLATION_FLOOR`.
    """
    kept = [r for r in log if r.outcome == "accepted"]
    if not kept:
        kept = [r for r in log if r.outcome == "converged"][:1]
    it = np.array([r.iteration + (r.outcome == "accepted") for r in kept], float)
    merit = np.array([r.merit for r in kept], float)
    viol = np.array([r.max_violation for r in kept], float)
    return it, merit, np.log10(np.maximum(viol, VIOLATION_FLOOR))


def uplot_config() -> dict:
    """Series, scales and axes of the progress plot: merit (left), log10 max violation (right)."""
    return {
        "series": (
            {"label": "iteration"},
            {"label": "merit", "stroke": "#1f5fbf", "width": 2, "scale": "merit"},
            {"label": "log10 max violation", "stroke": "#d03030", "width": 2, "scale": "viol"},
        ),
        "scales": {"x": {"time": False, "auto": True}, "merit": {"auto": True},
                   "viol": {"auto": True}},
        "axes": ({}, {"scale": "merit"}, {"scale": "viol", "side": 1, "grid": {"show": False}}),
    }
