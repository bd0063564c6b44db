"""Term families; importing this package registers every built-in term type."""

from casplan.terms import balance, cartesian, collision, joint  # noqa: F401  (registration)
from casplan.terms.base import BuildContext, Residual
from casplan.terms.registry import TermType, lookup, register, registered_types

__all__ = ["BuildContext", "Residual", "TermType", "lookup", "register", "registered_types"]
