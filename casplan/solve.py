"""``casplan.solve``: run the solver the spec chooses on a compiled problem."""

from __future__ import annotations

import numpy as np

from casplan.errors import SolverNotFound, SpecError
from casplan.result import Result, make_result
from casplan.sqp import SQP, SQPParams


def solve(
    problem,
    solver: str | None = None,
    qp: str | None = None,
    params: SQPParams | None = None,
    x_init: np.ndarray | None = None,
    callback=None,
) -> Result:
    """Solve a compiled problem.

    Args:
        problem: From :func:`casplan.compile`.
        solver: ``sqp`` (default: the spec's ``solver.type``).
        qp: QP backend of the SQP, ``osqp`` or ``clarabel`` (default: the spec's ``solver.qp``).
        params: SQP parameters (default: the spec's ``solver.params``).
        x_init: (n_steps, n_dof) initial trajectory (default: the spec's ``init_info``).
        callback: Called after each accepted step with (record, x); returning False stops.

    Returns:
        The result; a failed solve still returns its last trajectory with a status saying why.
    """
    section = problem.spec.raw.solver
    solver = solver or section.type
    if solver != "sqp":
        raise SolverNotFound(f"solver '{solver}' is not available; available: sqp")
    qp = qp or section.qp
    options = section.qp_options.get(qp, {})
    try:
        sqp = SQP(problem, params or problem.spec.sqp_params, qp=qp, qp_options=options)
    except ValueError as err:
        raise SpecError(f"solver.qp_options.{qp}", str(err)) from err
    start = problem.x_init if x_init is None else np.asarray(x_init, dtype=float)
    out = sqp.solve(start.reshape(-1), callback=callback)
    return make_result(problem, out, f"sqp/{qp}")
