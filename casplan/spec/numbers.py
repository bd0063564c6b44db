"""Shared pieces of term parameter models, and the number types of every spec model.

Numbers in a spec are JSON numbers: ``true`` is not 1 and ``"3"`` is not 3. Integers are accepted
where a float is expected (``coeffs: [1]``); an integral float is accepted where an integer is
(``n_steps: 10.0``), a fractional one is not. NaN and ±inf are refused everywhere.

Every value is also bounded, generously but physically, so that a typo such as ``1e308`` is a
spec error with its path instead of an overflow inside a solver:

========================  ===============================  ==========================
kind                      bound                            constant
========================  ===============================  ==========================
coefficients, weights     0 ≤ c ≤ 1e9                      :data:`MAX_COEFF`
positions, lengths [m]    ``|v| ≤ 1e4`` (lengths > 0)       :data:`MAX_LENGTH`
safety margins [m]        ``|d| ≤ 10``                      :data:`MAX_MARGIN`
joint values [rad or m]   ``|q| ≤ 1e4``                     :data:`MAX_JOINT`
waypoints, timesteps      ≤ 10 000                         :data:`MAX_STEPS`
durations [s]             0 < t ≤ 3600                     :data:`MAX_SECONDS`
quaternions (w, x, y, z)  1e-6 ≤ ‖q‖ ≤ 1e4 (normalized)     :data:`MAX_QUAT_NORM`
names / paths             ≤ 256 / 4096 characters          :data:`MAX_NAME`, :data:`MAX_PATH`
========================  ===============================  ==========================
"""

from __future__ import annotations

import math
from typing import Annotated, Any, TypeVar

import numpy as np
from pydantic import (
    AfterValidator,
    AllowInfNan,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
)
from pydantic_core import PydanticCustomError

MAX_COEFF = 1e9
"""Largest coefficient (weight, penalty) of a term or an init [cost per unit]."""
MAX_LENGTH = 1e4
"""Largest position coordinate or length [m] (10 km)."""
MAX_MARGIN = 10.0
"""Largest safety margin (``dist_pen``) in magnitude [m]."""
MAX_JOINT = 1e4
"""Largest joint value or joint step in magnitude [rad or m]."""
MAX_STEPS = 10_000
"""Largest number of waypoints, and so of any timestep index."""
MAX_SECONDS = 3600.0
"""Longest duration a spec may give (a search's time) [s]."""
MIN_QUAT_NORM, MAX_QUAT_NORM = 1e-6, 1e4
"""Range of a quaternion's norm (it is normalized; outside, it is a typo or a zero)."""
MAX_NAME = 256
"""Longest name (link, joint, obstacle, term, type) [characters]."""
MAX_PATH = 4096
"""Longest file path or manip string [characters]."""


def _refuse_non_numbers(value: Any, kind: str) -> Any:
    """Booleans and strings are not numbers (pydantic's lax mode would take ``true`` as 1)."""
    if isinstance(value, (bool, np.bool_, str, bytes)):
        raise PydanticCustomError(f"{kind}_type", f"Input should be a valid {kind}")
    return value


def number_only(value: Any) -> Any:
    """A pydantic before-validator refusing booleans and strings where a number is expected."""
    return _refuse_non_numbers(value, "number")


def _integer(value: Any) -> Any:
    return _refuse_non_numbers(value, "integer")


T = TypeVar("T")
Values = Annotated[list[T], Field(fail_fast=True)]
"""A list validated up to its first bad item (``Values[Joint]``): one error for a list of a
million bad values, not a million (pydantic would collect them all)."""
Float = Annotated[float, BeforeValidator(number_only), AllowInfNan(False)]
"""A finite number (an int is accepted)."""
Int = Annotated[int, BeforeValidator(_integer)]
"""An integer (an integral float is accepted; a bool or a string is not)."""
NonNegative = Annotated[Float, Field(ge=0, le=MAX_COEFF)]
"""A coefficient or weight, 0 ≤ c ≤ :data:`MAX_COEFF`."""
Coeff = NonNegative
Length = Annotated[Float, Field(gt=0, le=MAX_LENGTH)]
"""A positive length [m] ≤ :data:`MAX_LENGTH`."""
Distance = Annotated[Float, Field(ge=0, le=MAX_LENGTH)]
"""A non-negative distance [m] ≤ :data:`MAX_LENGTH`."""
Position = Annotated[Float, Field(ge=-MAX_LENGTH, le=MAX_LENGTH)]
"""A position coordinate [m], ``|x| ≤`` :data:`MAX_LENGTH`."""
Margin = Annotated[Float, Field(ge=-MAX_MARGIN, le=MAX_MARGIN)]
"""A safety margin [m], ``|d| ≤`` :data:`MAX_MARGIN`."""
Joint = Annotated[Float, Field(ge=-MAX_JOINT, le=MAX_JOINT)]
"""A joint value [rad or m], ``|q| ≤`` :data:`MAX_JOINT`."""
JointStep = Annotated[Float, Field(ge=0, le=MAX_JOINT)]
"""A non-negative joint change [rad or m] ≤ :data:`MAX_JOINT`."""
Timestep = Annotated[Int, Field(ge=-MAX_STEPS, le=MAX_STEPS)]
"""A waypoint index, ``|t| ≤`` :data:`MAX_STEPS` (its range 0 … n_steps − 1 is checked at compile,
where n_steps is known)."""
Count = Annotated[Int, Field(ge=0, le=MAX_STEPS)]
"""A count of steps or an index (a DOF column), 0 … :data:`MAX_STEPS`."""
Seconds = Annotated[Float, Field(gt=0, le=MAX_SECONDS)]
"""A duration [s], 0 < t ≤ :data:`MAX_SECONDS`."""
Name = Annotated[str, Field(max_length=MAX_NAME)]
"""A name (link, joint, obstacle, type)."""
PathText = Annotated[str, Field(max_length=MAX_PATH)]
"""A file path, or a long name such as a ``+``-joined manip."""


def _unit_quaternion(wxyz: list[float]) -> list[float]:
    norm = math.sqrt(sum(v * v for v in wxyz))
    if norm < MIN_QUAT_NORM:
        raise PydanticCustomError("quaternion_norm", "Quaternion has zero norm")
    if norm > MAX_QUAT_NORM:
        raise PydanticCustomError(
            "quaternion_norm",
            f"Quaternion norm {norm:.3g} exceeds {MAX_QUAT_NORM:g} (it is normalized; give "
            "about unit values)",
        )
    return wxyz


Quaternion = Annotated[
    Values[Annotated[Float, Field(ge=-MAX_QUAT_NORM, le=MAX_QUAT_NORM)]],
    Field(min_length=4, max_length=4),
    AfterValidator(_unit_quaternion),
]
"""A rotation as a quaternion (w, x, y, z), norm in [MIN_QUAT_NORM, MAX_QUAT_NORM]."""
XYZ = Annotated[Values[Position], Field(min_length=3, max_length=3)]
"""A position (x, y, z) [m]."""


class TermParams(BaseModel):
    """Base of every term's ``params`` model: unknown keys and NaN/inf are errors. A model's
    validator is built when it first validates (a spec builds the few it uses)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True, defer_build=True)
