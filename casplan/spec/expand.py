"""The expansion rules of term parameters, applied in one place.

The original TrajOpt expands a list of one coefficient to one per DOF (``joint_vel``) or one per
timestep (``collision``), and is inconsistent about it (see the reference's quirks). casplan has
one rule per field kind, declared by each params model in its ``expand`` class variable:

- ``dof``: 1 value → one per DOF of the manip; n_dof values kept; anything else is an error.
- ``dof_exact``: exactly n_dof values (targets such as ``vals``).
- ``xyz``: 1 value → 3 (x, y, z); 3 kept.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pydantic import BaseModel

from casplan.errors import SpecError


def expand_values(
    values: Sequence[float], rule: str, n_dof: int, path: str, manip: str
) -> np.ndarray:
    """Expand one list by a rule.

    Args:
        values: The list from the spec.
        rule: ``dof``, ``dof_exact`` or ``xyz``.
        n_dof: Number of DOFs of the manip.
        path: Spec path of the field, for the error.
        manip: The manip string, for the error.

    Returns:
        A float array of the expanded length.

    Raises:
        SpecError: The list has a length the rule does not accept.
    """
    arr = np.asarray(values, dtype=float)
    if rule == "xyz":
        allowed, what = (1, 3), "(x, y, z)"
    elif rule == "dof":
        allowed, what = (1, n_dof), f"(one per DOF of '{manip}')"
    elif rule == "dof_exact":
        allowed, what = (n_dof,), f"(one per DOF of '{manip}')"
    else:
        raise ValueError(f"unknown expansion rule '{rule}'")
    if arr.ndim != 1 or arr.size not in allowed:
        options = " or ".join(str(a) for a in sorted(set(allowed)))
        raise SpecError(path, f"expected {options} values {what}, got {arr.size}")
    if arr.size == 1 and rule != "dof_exact":
        arr = np.full(allowed[-1], arr[0])
    return arr


def expand_params(params: BaseModel, path: str, n_dof: int, manip: str) -> dict[str, object]:
    """Apply a params model's ``expand`` rules; returns the fields as a dict of expanded values."""
    rules: dict[str, str] = getattr(type(params), "expand", {})
    out: dict[str, object] = dict(params)
    for field_name, rule in rules.items():
        value = out.get(field_name)
        if value is not None:
            out[field_name] = expand_values(value, rule, n_dof, f"{path}.{field_name}", manip)
    return out
