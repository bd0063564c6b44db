"""The Ipopt back end: the same problem through ``casadi.nlpsol("ipopt")`` (MUMPS).

- :mod:`casplan.nlp.formulation`: the NLP over z = [x, t, h] — smooth rows in the graph with
  exact Hessians, ℓ1 and hinge penalties through slacks, constraints kept as constraints.
- :mod:`casplan.nlp.callbacks`: rows computed outside the graph, by :class:`casadi.Callback`.
- :mod:`casplan.nlp.solver`: :class:`IpoptSolver`, one solve or the outer linearization loop.

Rows computed outside the graph enter in one of two ways:

- **callback**: a :class:`casadi.Callback` evaluates them at every point Ipopt asks for, with
  their Jacobians; their curvature is taken as zero, so squared rows get Gauss-Newton Hessians
  2wJᵀJ, scalar costs their diagonal rows, constraints none. When user constraint, abs or hinge
  rows come this way, Ipopt runs with ``hessian_approximation: limited-memory`` (unless the spec
  says otherwise): with zero curvature for them it does not converge.
- **linearize**: an outer loop freezes them at x_k (r_k + J_k (x − x_k), parameters of one
  pure-SX NLP), solves with Ipopt from x_k inside a box |x − x_k| ≤ Δ (``box``, 0.2), accepts
  the point when an ℓ1 merit (costs + μ·violations, μ ≥ 2·max|λ|) decreases (Δ ← min(2Δ, 1)),
  else Δ ← Δ/4, until the step is below ``step_tol`` (1e-4) or ``max_rounds`` (50; the PR2
  driving through the kitchen has needed 34) — or until
  an accepted round's frozen rows are all inequalities inactive at its solution (frozen and
  re-evaluated) with the box not binding: that solution is then a KKT point of the problem
  itself, and no round is spent confirming it (a Talos walk phase: one round instead of two).

``solver.ipopt.common_subexpressions: true`` merges the NLP's repeated subexpressions before
Ipopt differentiates it (``casadi.cse``): a Talos walk phase's Jacobian and Hessian graphs lose
12 % and 20 % of their nodes and a solve ~10 % of its time, for ~0.2 s more to build — worth it
for a problem built once and solved many times (the walk's phases), not for one solve.

``solver.ipopt.external`` chooses: ``auto`` (the default) linearizes collision rows and calls
numeric user functions back; ``callback`` or ``linearize`` treat every such block one way.
An iteration callback (the viewer's interactive mode) is called after each Ipopt iteration, or
after each accepted linearization round.

**Choice, by measurement** (``casplan bench solvers --python-terms``, medians of 5 on a loaded
2-core machine; collision checked densely after the solve in every case):

- cart target + table (collision): callback 176 ms (9 Ipopt iterations, 13 FCL evaluations);
  linearize 103 ms (3 rounds, 26 iterations); the same cost 1.86724.
- joint target + table (collision): callback 194 ms, cost 1.92910; linearize 130 ms
  (8 rounds, 67 iterations), cost 1.92441.
- this_side_up with numeric 'up' constraints: callback 1.55 s, converged (84 L-BFGS
  iterations); linearize stops at 30 rounds (the limit then) unconverged, cost 6 % higher.

For collision the outer loop wins: FCL runs once per round (3–8) instead of once per Ipopt
iterate (9–24) and the NLP stays pure SX (probably also: Ipopt's line search no longer sees
contacts jump between slots); it also reached the lower cost. For nonlinear user equalities it
loses: a frozen linearization without their curvature zig-zags (sequential linear
programming), while the callback lets Ipopt's quasi-Newton model learn it. Hence ``auto``.

Ipopt's return status is mapped onto casplan's statuses (:data:`STATUS`); a point that violates
a constraint by more than ``cnt_tolerance`` is never reported as converged.
"""

from casplan.nlp.formulation import CASPLAN_OPTIONS, DEFAULT_OPTIONS, Formulation, split_options
from casplan.nlp.solver import COMMON_OPTIONS, STATUS, IpoptSolver, make_solver

__all__ = [
    "CASPLAN_OPTIONS",
    "COMMON_OPTIONS",
    "DEFAULT_OPTIONS",
    "STATUS",
    "Formulation",
    "IpoptSolver",
    "make_solver",
    "split_options",
]
