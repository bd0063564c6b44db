"""CasADi Functions evaluated through ``Function.buffer()``: no per-call conversions.

A plain call of a CasADi Function from Python converts every argument to a ``DM`` and every
result back (about 16 µs of overhead, and 140 µs for a problem's 100-row residual Function);
a buffer binds numpy arrays as the Function's memory once, and ``eval()`` then runs the
compiled instructions alone. The buffer reads and writes *nonzeros* in CCS order, so the
outputs are densified first (a sparse output bound to a dense array would be scrambled): every
input and output is then a plain column-major array.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import casadi as ca
import numpy as np


class Buffered:
    """A CasADi Function with numpy arrays bound as its inputs and (densified) outputs.

    Args:
        function: The Function; its inputs must be dense (a trajectory, a parameter vector).

    Attributes:
        inputs: One array per input (write the arguments into them, then :meth:`__call__`).
        outputs: One array per output, overwritten by every call (copy what must be kept).
    """

    def __init__(self, function: ca.Function) -> None:
        for i in range(function.n_in()):
            if not function.sparsity_in(i).is_dense():
                raise ValueError(f"Buffered: input {function.name_in(i)} of "
                                 f"{function.name()} is sparse")
        kind = ca.SX if function.is_a("SXFunction") else ca.MX
        symbols: list[Any] = [kind.sym(function.name_in(i), function.sparsity_in(i))
                              for i in range(function.n_in())]
        outs = function.call(symbols)
        self.function = ca.Function(f"{function.name()}_dense", symbols,
                                    [ca.densify(o) for o in outs])
        self.inputs = [np.zeros(self.function.nnz_in(i)) for i in range(self.function.n_in())]
        self.outputs = [np.zeros(self.function.nnz_out(i))
                        for i in range(self.function.n_out())]
        self._buffer, self._eval = self.function.buffer()
        for i, a in enumerate(self.inputs):  # casadi's stubs ask for a size it does not take
            self._buffer.set_arg(i, memoryview(a))  # type: ignore[call-arg, arg-type]
        for i, a in enumerate(self.outputs):
            self._buffer.set_res(i, memoryview(a))  # type: ignore[call-arg, arg-type]

    def __call__(self, *args: np.ndarray | None) -> list[np.ndarray]:
        """Evaluate with ``args`` copied into the inputs (None: keep what is there).

        Each argument is flattened in C order into its input's column-major memory, so a
        (T, n) array fills an (n, T) input column by column (a trajectory, one waypoint per
        column)."""
        for dst, src in zip(self.inputs, args, strict=False):
            if src is not None:
                dst[:] = np.ravel(src)
        self._eval()
        return self.outputs


def sx_function(name: str, inputs: Sequence[ca.SX], outputs: Sequence[ca.SX]) -> ca.Function:
    """An SX Function with every output densified (ready for :class:`Buffered`)."""
    return ca.Function(name, list(inputs), [ca.densify(o) for o in outputs])
