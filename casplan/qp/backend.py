"""The interface every QP backend implements, and the fallback policy between two of them."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

from casplan.qp.problem import QP, QPSolution


@runtime_checkable
class QPBackend(Protocol):
    """A QP solver behind casplan's one form (see :class:`casplan.qp.QP`).

    A backend may keep state between solves (OSQP keeps its factorization and warm-starts when
    the sparsity pattern is unchanged); :meth:`reset` forgets it. It never raises on an
    infeasible QP: the status says so.
    """

    name: str
    """The registry name (``osqp``, ``clarabel``, ``osqp+clarabel`` ...)."""

    fresh_setup: bool
    """Whether every solve sets the QP up from scratch (Clarabel): then nothing is lost when
    the sparsity pattern changes from QP to QP, and the SQP leaves idle rows out
    (:meth:`casplan.sqp.convexify.ConvexModel.build`); False for a backend that keeps its
    factorization while the pattern stays (OSQP)."""

    def solve(self, qp: QP) -> QPSolution:
        """Solve one QP."""
        ...

    def reset(self) -> None:
        """Forget warm-start data and cached factorizations."""
        ...


class FallbackBackend:
    """A primary backend and a fallback that gets the same QP once when the primary fails.

    The policy: the primary's solution is used when it is ``found`` (solved, or solved
    inaccurately with a finite x); otherwise — OSQP's iteration cap on a badly scaled QP, a
    primal-infeasible verdict from ADMM's loose tolerances — the fallback solves the same QP,
    and its answer is final. :attr:`fallbacks` counts how often that happened and
    :attr:`last_solves` how many backend solves the last call took (1 or 2).

    Args:
        primary: The backend tried first (typically OSQP: fast, warm-started).
        fallback: The backend tried second (typically Clarabel: an interior point, robust).
    """

    def __init__(self, primary: QPBackend, fallback: QPBackend) -> None:
        self.primary, self.fallback = primary, fallback
        self.name = f"{primary.name}+{fallback.name}"
        self.fresh_setup = primary.fresh_setup and fallback.fresh_setup
        self.fallbacks = 0
        self.last_solves = 0

    def solve(self, qp: QP) -> QPSolution:
        sol = self.primary.solve(qp)
        self.last_solves = 1
        if sol.found:
            return sol
        self.fallbacks += 1
        self.last_solves = 2
        out = self.fallback.solve(qp)
        out.extras["fallback_from"] = {"backend": self.primary.name, "status": sol.status}
        return out

    def reset(self) -> None:
        self.primary.reset()
        self.fallback.reset()
