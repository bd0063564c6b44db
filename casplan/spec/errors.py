"""Turning pydantic validation errors into :class:`SpecError` with spec paths."""

from __future__ import annotations

import typing
from collections.abc import Mapping
from typing import Any

from pydantic import BaseModel, ValidationError

from casplan.errors import SpecError, brief, did_you_mean, format_path


def _submodel(annotation: object) -> type[BaseModel] | None:
    """The BaseModel inside an annotation (``X``, ``X | None``, ``list[X]``), if any."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    for arg in typing.get_args(annotation):
        found = _submodel(arg)
        if found is not None:
            return found
    return None


def _model_at(root: type[BaseModel], loc: tuple[object, ...]) -> type[BaseModel] | None:
    """Follow a location through nested models; None when it leaves the models."""
    model: type[BaseModel] | None = root
    for part in loc:
        if isinstance(part, int) or model is None:
            continue
        field = model.model_fields.get(str(part))
        model = _submodel(field.annotation) if field is not None else None
    return model


def _short_loc(loc: tuple[object, ...]) -> tuple[object, ...]:
    """Location parts with long keys (a dict key of the input) cut to 40 characters."""
    return tuple(p if isinstance(p, int) else brief(str(p), 40, quote=False) for p in loc)


def _describe(error: Mapping[str, Any], root: type[BaseModel]) -> tuple[str, str]:
    """(path, sentence) for one pydantic error; the input is shown cut to 60 characters."""
    loc = tuple(error.get("loc", ()))
    kind = error.get("type", "")
    if kind == "extra_forbidden":
        parent, key = loc[:-1], str(loc[-1])
        model = _model_at(root, parent)
        allowed = sorted(model.model_fields) if model is not None else []
        hint = did_you_mean(key, allowed)
        listing = f"; allowed: {', '.join(allowed)}" if allowed else ""
        return format_path(_short_loc(parent)), f"unknown key {brief(key, 40)}{hint}{listing}"
    if kind == "missing":
        return format_path(_short_loc(loc)), "missing required field"
    text = error.get("msg", "invalid value")
    shown = brief(error.get("input"))
    text = f"{text[0].lower()}{text[1:]}"
    found = f"{text}: {shown}" if ", got " in text else f"{text}, got {shown}"
    return format_path(_short_loc(loc)), found


def spec_error_from(err: ValidationError, root: type[BaseModel], prefix: str = "") -> SpecError:
    """The first error of a ValidationError as a SpecError (the count of others is appended).

    ``all_errors`` of the result holds (path, sentence) of the first 20 errors.
    """
    errors = err.errors(include_url=False)
    path, message = _describe(errors[0], root)
    if prefix:
        path = f"{prefix}.{path}" if path else prefix
    if len(errors) > 1:
        message += f" (and {len(errors) - 1} more error{'s' if len(errors) > 2 else ''})"
    out = SpecError(path, message)
    out.all_errors = [_describe(e, root) for e in errors[:20]]
    return out
