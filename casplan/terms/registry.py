"""The term registry: one builder for every term type declared in :mod:`casplan.spec.terms`.

A term is a vector function of a few timesteps' variables. Its parameters, roles and cost
penalty are declared with the spec (pure data); the builder that turns validated parameters
into rows is registered here, by term modules at import (see :mod:`casplan.terms`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from types import SimpleNamespace
from typing import TYPE_CHECKING

from pydantic import BaseModel

from casplan.errors import CasplanError
from casplan.spec.terms import Role, TermKind, lookup_kind, term_kinds

if TYPE_CHECKING:
    from casplan.terms.base import BuildContext, TermOutput

Builder = Callable[[SimpleNamespace, "BuildContext"], "list[TermOutput]"]
"""``build(params, ctx) -> list[Residual | ExternalTerm]``; params already expanded."""


@dataclass(frozen=True)
class TermType:
    """A declared term type with its builder."""

    kind: TermKind
    build: Builder

    @property
    def name(self) -> str:
        return self.kind.name

    @property
    def params(self) -> type[BaseModel]:
        return self.kind.params

    @property
    def roles(self) -> frozenset[str]:
        return self.kind.roles


_BUILDERS: dict[str, Builder] = {}


def register(name: str, build: Builder) -> Builder:
    """Register the builder of declared term type ``name`` (once)."""
    if name not in term_kinds():
        raise ValueError(f"term type '{name}' is not declared in casplan.spec.terms")
    if name in _BUILDERS:
        raise ValueError(f"term type '{name}' has two builders")
    _BUILDERS[name] = build
    return build


def registered_types() -> dict[str, TermType]:
    """Every term type that has a builder, by name."""
    kinds = term_kinds()
    return {name: TermType(kinds[name], build) for name, build in _BUILDERS.items()}


def lookup(type_name: str, role: Role, path: str) -> TermType:
    """The term type of a spec entry, checked against the list it appears in.

    Raises:
        SpecError: Unknown type or wrong role (see :func:`casplan.spec.terms.lookup_kind`).
        CasplanError: A declared type without a builder (a casplan bug).
    """
    kind = lookup_kind(type_name, role, path)
    build = _BUILDERS.get(type_name)
    if build is None:
        raise CasplanError(f"{path}.type: term type '{type_name}' has no builder")
    return TermType(kind, build)
