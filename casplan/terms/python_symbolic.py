"""Python terms written in CasADi (``symbolic=True``): rows that join the compiled CasADi block.

f is called once with a CasADi SX vector and must build its value with CasADi operations
(:mod:`casplan.sym` gives the link transforms); its rows then get exact sparse Jacobians, and an
affine constraint becomes hard linear rows, as spec constraints do. A scalar cost's curvature
(the diagonal of its Hessian, clipped at 0) enters the SQP's model through
:class:`CurvatureBlock`.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from casplan.blocks import DEFAULT_OPTIONS, BlockSource, EvalOptions
from casplan.errors import CasplanError
from casplan.sqp.model import RowKind
from casplan.terms.python_numeric import UserFunction


def _column(out: object, fn: UserFunction) -> ca.SX:
    """A symbolic user function's value as an SX column."""
    if isinstance(out, (ca.SX, ca.DM, int, float)):
        return ca.vec(ca.SX(out))
    if isinstance(out, ca.MX):
        raise fn.fail("symbolic f returned an MX expression; build it from the SX vector it gets")
    try:
        return ca.vertcat(*[ca.SX(e) for e in np.asarray(out, dtype=object).reshape(-1)])
    except (NotImplementedError, TypeError, ValueError) as err:
        raise fn.fail(f"symbolic f returned {out!r}, not CasADi expressions") from err


def symbolic_function(f: object, k: int, p: ca.SX, fn: UserFunction) -> ca.Function:
    """F(v, p) of a symbolic user function: f called once with v = SX.sym("v", k)."""
    v = ca.SX.sym("v", k)
    if isinstance(f, ca.Function):
        args = [v, p][: f.n_in()]
        out = f(*args)
    elif not callable(f):
        raise fn.fail(f"f must be a function or a casadi.Function, got {type(f).__name__}")
    else:
        try:
            out = f(v)
        except CasplanError:
            raise
        except Exception as err:
            raise fn.fail(
                f"symbolic f raised {type(err).__name__}: {err} when called with a CasADi SX "
                "vector; write it with CasADi operations (casplan.sym gives link poses), or "
                "drop symbolic=True to differentiate it numerically") from err
    expr = _column(out, fn)
    if not ca.depends_on(expr, v):
        raise fn.fail("symbolic f returned a value that does not depend on its argument (a "
                      "number or numpy computation?); write it with CasADi operations "
                      "(casplan.sym gives link poses), or drop symbolic=True")
    try:
        return ca.Function(f"user_{abs(hash(fn.name))}", [v, p], [expr])
    except RuntimeError as err:
        raise fn.fail("symbolic f uses CasADi symbols other than its argument (and the robot "
                      f"parameters): {err}") from err


class CurvatureBlock:
    """Model-only rows of a symbolic scalar cost: value 0, Jacobian √(max(hᵢᵢ, 0)/2) eᵢ.

    Args:
        diag: v, p → diag ∇²c(v) (k,).
        cols: (k,) trajectory columns of the cost's variables.
        group: The cost's group id.
        robot_p: Values of the robot parameters (diag's second input).
    """

    source = BlockSource.MODEL

    def __init__(self, diag: ca.Function, cols: np.ndarray, group: int,
                 robot_p: np.ndarray) -> None:
        self.diag, self.cols = diag, cols
        self.robot_p = np.asarray(robot_p, float)
        k = cols.size
        self.n_rows = k
        self.kinds = np.full(k, int(RowKind.SQUARED), dtype=np.int64)
        self.weights = np.ones(k)
        self.groups = np.full(k, group, dtype=np.int64)
        self.labels = tuple(f"curvature {i}" for i in range(k))
        self.jac_rows = np.arange(k, dtype=np.int64)
        self.jac_cols = cols.copy()

    def evaluate(self, x: np.ndarray, options: EvalOptions = DEFAULT_OPTIONS
                 ) -> tuple[np.ndarray, np.ndarray]:
        d = np.asarray(self.diag(np.asarray(x, float)[self.cols], self.robot_p)).ravel()
        return np.zeros(self.n_rows), np.sqrt(np.maximum(d, 0.0) / 2)
