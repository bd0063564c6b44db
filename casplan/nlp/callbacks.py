"""CasADi callbacks that bring rows computed outside the graph into an Ipopt NLP."""

from __future__ import annotations

import casadi as ca
import numpy as np

from casplan.blocks import DEFAULT_OPTIONS, BlockStack, EvalOptions


class ExternalRows(ca.Callback):
    """r_ext(x) of the row blocks outside the graph, with a Jacobian callback (zero curvature).

    Values and Jacobian entries are computed together and cached for the last x, since Ipopt
    asks for them separately at the same point. :attr:`options` are the evaluation settings of
    the current solve (set before each solve).
    """

    def __init__(self, stack: BlockStack, n: int) -> None:
        ca.Callback.__init__(self)
        self.stack, self.n, self.m = stack, n, stack.n_rows
        self.options: EvalOptions = DEFAULT_OPTIONS
        self.sparsity = ca.Sparsity.triplet(self.m, n, stack.jac_rows.tolist(),
                                            stack.jac_cols.tolist())
        self.perm = np.lexsort((stack.jac_rows, stack.jac_cols))
        self._key: bytes | None = None
        self._cache: tuple[np.ndarray, np.ndarray] = (np.zeros(0), np.zeros(0))
        self.evaluations = 0
        self.construct("external_rows", {})

    def use(self, options: EvalOptions) -> None:
        """Evaluate with ``options`` from now on (forgets the cached point)."""
        self.options, self._key = options, None

    def at(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        key = x.tobytes()
        if key != self._key:
            self._cache = self.stack.evaluate(x, self.options)
            self._key = key
            self.evaluations += 1
        return self._cache

    def get_n_in(self):
        return 1

    get_n_out = get_n_in

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.n, 1)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(self.m, 1)

    def eval(self, arg):
        return [ca.DM(self.at(np.asarray(arg[0], float).ravel())[0])]

    def has_jacobian(self):
        return True

    def get_jacobian(self, name, inames, onames, opts):
        self._jac = _ExternalJacobian(self)
        x, out = ca.MX.sym("x", self.n), ca.MX.sym("r", self.m)
        return ca.Function(name, [x, out], [self._jac(x)], inames, onames, opts)


class _ExternalJacobian(ca.Callback):
    def __init__(self, rows: ExternalRows) -> None:
        ca.Callback.__init__(self)
        self.rows = rows
        self.construct("external_jacobian", {})

    def get_n_in(self):
        return 1

    get_n_out = get_n_in

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.rows.n, 1)

    def get_sparsity_out(self, i):
        return self.rows.sparsity

    def eval(self, arg):
        jac = self.rows.at(np.asarray(arg[0], float).ravel())[1]
        return [ca.DM(self.rows.sparsity, jac[self.rows.perm])]

    def has_jacobian(self):
        return True

    def get_jacobian(self, name, inames, onames, opts):
        r = self.rows
        x, out = ca.MX.sym("x", r.n), ca.MX.sym("o", r.sparsity)
        return ca.Function(name, [x, out], [ca.MX(r.m * r.n, r.n)], inames, onames, opts)
