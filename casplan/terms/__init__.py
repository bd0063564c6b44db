"""Term families; importing this package registers every built-in term builder."""

from casplan.terms import balance, cartesian, collision, joint  # noqa: F401  (registration)
from casplan.terms.base import BuildContext, ExternalTerm, Residual, TermOutput
from casplan.terms.registry import TermType, lookup, register, registered_types

__all__ = [
    "BuildContext",
    "ExternalTerm",
    "Residual",
    "TermOutput",
    "TermType",
    "lookup",
    "register",
    "registered_types",
]
