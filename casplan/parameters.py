"""Term parameters: named CasADi symbols whose values can change between solves.

A term builder asks for a parameter with a default value (``ctx.parameter("stance", value)``)
and builds its residuals with the symbol it gets. The compiled CasADi block takes every
parameter as an input, so a later solve can use new values (``casplan.solve(problem,
parameters={"stance": value})``) without rebuilding anything — the humanoid phases are built
once and re-solved with new foot placements this way.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import casadi as ca
import numpy as np

from casplan.errors import CasplanError, did_you_mean


@dataclass(frozen=True)
class Parameter:
    """One named parameter: ``size`` values at ``offset`` of the parameter vector."""

    name: str
    size: int
    offset: int
    default: np.ndarray


class ParameterSet:
    """The frozen parameters of a problem (see the module docstring).

    Args:
        entries: The parameters, in vector order.
    """

    def __init__(self, entries: tuple[Parameter, ...] = ()) -> None:
        self.entries = entries
        self.by_name = {p.name: p for p in entries}
        self.size = sum(p.size for p in entries)
        defaults = [p.default for p in entries]
        self.defaults = np.concatenate(defaults) if defaults else np.zeros(0)
        self.defaults.flags.writeable = False

    @property
    def names(self) -> list[str]:
        return list(self.by_name)

    def values(self, overrides: Mapping[str, object] | None = None) -> np.ndarray:
        """The parameter vector with ``overrides`` (name → values) applied over the defaults.

        Raises:
            CasplanError: An unknown name (with a hint), a wrong number of values, or a
                non-finite value.
        """
        out = self.defaults.copy()
        for name, value in (overrides or {}).items():
            entry = self.by_name.get(name)
            if entry is None:
                known = ", ".join(self.names) or "none"
                raise CasplanError(f"parameters.{name}: unknown parameter"
                                   f"{did_you_mean(name, self.names)}; this problem has: {known}")
            arr = np.asarray(value, dtype=float).reshape(-1)
            if arr.size != entry.size:
                raise CasplanError(f"parameters.{name}: expected {entry.size} values, got "
                                   f"{arr.size}")
            if not np.all(np.isfinite(arr)):
                raise CasplanError(f"parameters.{name}: values must be finite, got "
                                   f"{arr.tolist()}")
            out[entry.offset : entry.offset + entry.size] = arr
        return out


class ParameterRegistry:
    """Collects parameters while a problem is built; :meth:`freeze` gives the ParameterSet."""

    def __init__(self) -> None:
        self._entries: list[Parameter] = []
        self._symbols: list[ca.SX] = []

    def add(self, name: str, value: object) -> ca.SX:
        """A new parameter ``name`` with default ``value``; returns its (size, 1) SX symbol.

        Raises:
            CasplanError: A name used twice, or a non-finite default.
        """
        if any(p.name == name for p in self._entries):
            raise CasplanError(f"parameter '{name}' is declared twice; parameter names must be "
                               "unique in a problem")
        default = np.asarray(value, dtype=float).reshape(-1).copy()
        if not np.all(np.isfinite(default)):
            raise CasplanError(f"parameter '{name}': the default must be finite")
        offset = sum(p.size for p in self._entries)
        default.flags.writeable = False
        self._entries.append(Parameter(name, default.size, offset, default))
        symbol = ca.SX.sym(name, default.size)
        self._symbols.append(symbol)
        return symbol

    @property
    def symbol(self) -> ca.SX:
        """Every parameter stacked, (size, 1)."""
        return ca.vertcat(*self._symbols) if self._symbols else ca.SX(0, 1)

    def freeze(self) -> ParameterSet:
        return ParameterSet(tuple(self._entries))
