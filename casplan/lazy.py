"""Names of a package resolved on first use (PEP 562), so that importing it stays cheap."""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from typing import Any


class LazyNames:
    """A package's lazily imported names: ``exports`` (name → module that defines it) and
    ``modules`` (name → submodule returned as is).

    Args:
        package: The package's name (for the error message).
        namespace: Its ``globals()``; a resolved export is stored there, so it resolves once.
        exports: Name → module defining it.
        modules: Name → module returned for it.
    """

    def __init__(self, package: str, namespace: dict[str, Any], exports: Mapping[str, str],
                 modules: Mapping[str, str] | None = None) -> None:
        self.package, self.namespace = package, namespace
        self.exports, self.modules = dict(exports), dict(modules or {})

    def resolve(self, name: str) -> Any:
        """The value of ``name`` (the package's ``__getattr__``).

        Raises:
            AttributeError: A name the package does not have.
        """
        if name in self.modules:
            return importlib.import_module(self.modules[name])
        module = self.exports.get(name)
        if module is None:
            raise AttributeError(f"module '{self.package}' has no attribute '{name}'")
        value = getattr(importlib.import_module(module), name)
        self.namespace[name] = value
        return value

    def names(self) -> list[str]:
        """Every name of the package, resolved or not (its ``__dir__``)."""
        return sorted([*self.namespace, *self.exports, *self.modules])
