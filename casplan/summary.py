"""The readable account of a solve (:meth:`casplan.Result.summary`).

It tells the whole solve, not only the winning attempt: how many starts were tried and how each
ended, which one won (or that none did), the total time, then the winner's per-term costs and
violations, the safety check and the warnings.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from casplan.status import Status

if TYPE_CHECKING:
    from casplan.result import Result


def _safety_text(result: Result) -> str:
    from casplan.check import SafetyReport

    if result.safety is None:
        return "not checked"
    return SafetyReport.from_dict(result.safety).describe()


def _iterations_text(result: Result) -> str:
    if result.solver.startswith("ipopt"):
        return (f"{result.iterations} Ipopt iterations, {result.qp_solves} NLP solves "
                f"({result.solver})")
    if result.iterations == 0 and result.status == Status.CONVERGED:
        return (f"none needed: the initial trajectory was already optimal, no step improved it "
                f"({result.qp_solves} QPs, {result.solver})")
    return f"{result.iterations} accepted steps, {result.qp_solves} QPs ({result.solver})"


def _attempt_line(k: int, a: dict) -> str:
    safe = {True: "safe", False: "in collision", None: "not checked"}[a.get("safe")]
    verdict = "success" if a["success"] else "failed"
    return (f"  {k}. {a['init']:<28} {verdict:<8} {a['status']:<24} {safe:<12} "
            f"viol {a['max_violation']:.2g}  {a['time']:.3f} s")


def _attempts_lines(result: Result) -> list[str]:
    attempts = result.attempts
    if len(attempts) <= 1:
        return []
    won = [a for a in attempts if a["success"]]
    head = (f"starts      {len(attempts)} tried; {result.init!r} won" if won else
            f"starts      {len(attempts)} tried; none succeeded (the last is shown below)")
    return [head] + [_attempt_line(k + 1, a) for k, a in enumerate(attempts)]


def _time_text(result: Result) -> str:
    t = result.timings
    parts = [f"compile {t.get('compile', 0) * 1e3:.1f} ms",
             f"solve {t.get('solve', 0) * 1e3:.1f} ms"]
    if "check" in t:
        parts.append(f"check {t['check'] * 1e3:.1f} ms")
    if "total" in t:
        parts.append(f"all attempts {t['total']:.3f} s")
    return ", ".join(parts)


def describe(result: Result) -> str:
    """The summary text of a result (see the module docstring)."""
    check = _safety_text(result)
    if result.safety is not None and not result.check_required and result.safe is False:
        check += " — a warning only: the problem has no scene or collision term"
    lines = [f"status      {result.status}  ({result.message})",
             f"success     {result.success}  ({check})"]
    lines += _attempts_lines(result)
    lines += [f"iterations  {_iterations_text(result)}",
              f"time        {_time_text(result)}",
              f"total cost  {result.total_cost:.6g}"]
    width = max([len(n) for n in (*result.costs, *result.violations)] + [4])
    lines += [f"  cost       {name:<{width}}  {value:.6g}" for name, value in result.costs.items()]
    lines += [f"  violation  {name:<{width}}  {value:.3g}"
              for name, value in result.violations.items()]
    lines += [f"warning     {w}" for w in dict.fromkeys(result.warnings)]
    return "\n".join(lines)
