"""Projection of a trajectory onto the bounds and hard linear constraints."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from casplan.qp import QP, QPBackend
from casplan.sqp.model import NLProblem


def project_point(problem: NLProblem, x: np.ndarray, backend: QPBackend
                  ) -> tuple[np.ndarray, str]:
    """argmin ‖x' − x‖² s.t. lower ≤ x' ≤ upper, l ≤ A x' ≤ u; returns (x', status), status
    ``solved`` (or ``solved_inaccurate``) when found, else the backend's status.

    The bounds are enforced exactly afterwards by clipping (the QP's tolerance aside).
    """
    n = problem.n_vars
    lower = np.minimum(problem.lower, problem.upper)
    A = sp.vstack([problem.linear_A, sp.identity(n, format="csc")], format="csc")
    l = np.concatenate([problem.linear_l, lower])
    u = np.concatenate([problem.linear_u, problem.upper])
    sol = backend.solve(QP(sp.identity(n, format="csc"), -x, A, l, u))
    if not sol.found or sol.x is None:
        return x, sol.status
    return np.clip(sol.x, problem.lower, problem.upper), sol.status
