"""The term registry: every spec ``type`` maps to one :class:`TermType`.

A term is a vector function of a few timesteps' variables. Whether it is a cost or a constraint is
said by the spec list it appears in; the registry records which roles a type supports and the
penalty it takes as a cost. Term modules register themselves at import (see
:mod:`casplan.terms`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

from pydantic import BaseModel

from casplan.errors import SpecError, did_you_mean

if TYPE_CHECKING:
    from casplan.terms.base import BuildContext, Residual

Role = Literal["cost", "constraint"]
Penalty = Literal["squared", "abs", "hinge"]


@dataclass(frozen=True)
class TermType:
    """How one spec ``type`` is validated and built.

    Attributes:
        name: The spec ``type`` string.
        params: Pydantic model of the term's ``params`` (unknown keys rejected).
        roles: The lists the term may appear in.
        cost_penalty: Penalty of its equality-sense residuals when used as a cost.
        build: ``build(params, ctx) -> list[Residual]``; params already expanded.
        summary: One line for ``casplan schema`` and error messages.
    """

    name: str
    params: type[BaseModel]
    roles: frozenset[str]
    cost_penalty: Penalty
    build: Callable[[Any, BuildContext], list[Residual]]
    summary: str


_REGISTRY: dict[str, TermType] = {}


def register(term: TermType) -> TermType:
    """Add a term type to the registry (a second registration of a name is an error)."""
    if term.name in _REGISTRY:
        raise ValueError(f"term type '{term.name}' is registered twice")
    _REGISTRY[term.name] = term
    return term


def registered_types() -> dict[str, TermType]:
    """All registered term types by name (a copy)."""
    return dict(_REGISTRY)


def lookup(type_name: str, role: Role, path: str) -> TermType:
    """The term type for a spec entry, checked against the list it appears in.

    Raises:
        SpecError: Unknown type (with the known ones and a did-you-mean), or a type used in a
            role it does not support.
    """
    term = _REGISTRY.get(type_name)
    if term is None:
        known = ", ".join(sorted(_REGISTRY))
        hint = did_you_mean(type_name, list(_REGISTRY))
        raise SpecError(f"{path}.type", f"unknown term type '{type_name}'{hint}; known: {known}")
    if role not in term.roles:
        other = "constraints" if role == "cost" else "costs"
        raise SpecError(
            f"{path}.type",
            f"'{type_name}' is only usable in {other}, but it is listed in "
            f"{'costs' if role == 'cost' else 'constraints'}",
        )
    return term
