"""Shared pieces of term parameter models."""

from __future__ import annotations

from typing import TYPE_CHECKING, Annotated

from pydantic import BaseModel, ConfigDict, Field

if TYPE_CHECKING:
    from casplan.terms.base import BuildContext

NonNegative = Annotated[float, Field(ge=0)]


class TermParams(BaseModel):
    """Base of every term's ``params`` model: unknown keys and NaN/inf are errors."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)


def resolve_timesteps(
    value: int | list[int] | None, ctx: BuildContext, default: str, name: str = "timestep"
) -> list[int]:
    """The waypoints a ``timestep`` field names: one index, a list, or None for the default.

    Args:
        value: The field's value.
        ctx: The build context (for n_steps and the spec path).
        default: ``all`` (every waypoint) or ``last`` when ``value`` is None.
        name: The field's name, for errors.

    Raises:
        SpecError: An empty list, an index out of range or a repeated index.
    """
    from casplan.errors import SpecError

    if value is None:
        return list(range(ctx.n_steps)) if default == "all" else [ctx.n_steps - 1]
    if isinstance(value, int):
        return [ctx.check_step(value, name)]
    if not value:
        raise SpecError(f"{ctx.path}.params.{name}", "expected at least one timestep, got []")
    steps = [ctx.check_step(t, f"{name}[{i}]") for i, t in enumerate(value)]
    if len(set(steps)) != len(steps):
        raise SpecError(f"{ctx.path}.params.{name}", f"repeated timesteps in {steps}")
    return steps
