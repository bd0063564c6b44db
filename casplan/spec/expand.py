"""The expansion rules of term parameters, applied in one place.

The original TrajOpt expands a list of one coefficient to one per DOF (``joint_vel``) or one per
timestep (``collision``), and is inconsistent about it (see the reference's quirks). casplan has
one rule per field kind, declared by each params model in its ``expand`` class variable:

- ``dof``: 1 value → one per DOF of the manip; n_dof values kept; anything else is an error.
- ``dof_exact``: exactly n_dof values (targets such as ``vals``).
- ``xyz``: 1 value → 3 (x, y, z); 3 kept.
- ``steps``: 1 value → one per timestep of the term (last_step − first_step + 1); that many kept.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from pydantic import BaseModel

from casplan.errors import SpecError


def expand_values(
    values: Sequence[float], rule: str, n_dof: int, path: str, manip: str, n_terms: int = 1
) -> np.ndarray:
    """Expand one list by a rule.

    Args:
        values: The list from the spec.
        rule: ``dof``, ``dof_exact``, ``xyz`` or ``steps``.
        n_dof: Number of DOFs of the manip.
        path: Spec path of the field, for the error.
        manip: The manip string, for the error.
        n_terms: For ``steps``: the number of timesteps the term covers.

    Returns:
        A float array of the expanded length.

    Raises:
        SpecError: The list has a length the rule does not accept.
    """
    arr = np.asarray(values, dtype=float)
    allowed: tuple[int, ...]
    if rule == "xyz":
        allowed, what = (1, 3), "(x, y, z)"
    elif rule == "dof":
        allowed, what = (1, n_dof), f"(one per DOF of '{manip}')"
    elif rule == "steps":
        allowed, what = (1, n_terms), "(one per timestep of the term)"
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


def expand_params(
    params: BaseModel, path: str, n_dof: int, manip: str, n_steps: int = 1
) -> dict[str, Any]:
    """Apply a params model's ``expand`` rules; returns the fields as a dict of expanded values.

    For ``steps`` the count is ``last_step − first_step + 1`` of the params (``last_step``
    defaulting to n_steps − 1, ``first_step`` to 0).
    """
    rules: dict[str, str] = getattr(type(params), "expand", {})
    out: dict[str, Any] = dict(params)
    first = int(out.get("first_step") or 0)
    last = out.get("last_step")
    n_terms = (n_steps - 1 if last is None else int(last)) - first + 1
    for field_name, rule in rules.items():
        value = out.get(field_name)
        if value is not None:
            out[field_name] = expand_values(
                value, rule, n_dof, f"{path}.{field_name}", manip, max(n_terms, 1))
    return out
