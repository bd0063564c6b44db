"""The JSON Schema of a spec, with one entry schema per registered term type."""

from __future__ import annotations

from typing import Any

from casplan.spec.models import RawSpec
from casplan.spec.terms import term_kinds as registered_types


def _term_schema(name: str, role: str) -> dict[str, Any]:
    term = registered_types()[name]
    params = term.params.model_json_schema()
    defs = params.pop("$defs", {})
    entry: dict[str, Any] = {
        "type": "object",
        "description": term.summary,
        "properties": {
            "type": {"const": name},
            "name": {"type": "string"},
            "params": params,
        },
        "required": ["type"],
        "additionalProperties": False,
    }
    if role == "cost":
        entry["properties"]["penalty"] = {"enum": ["squared", "abs", "hinge"]}
    if defs:
        entry["$defs"] = defs
    return entry


def json_schema() -> dict[str, Any]:
    """JSON Schema (draft 2020-12) of a casplan spec."""
    schema = RawSpec.model_json_schema()
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["title"] = "casplan problem spec"
    for section, role in (("costs", "cost"), ("constraints", "constraint")):
        names = [n for n, t in sorted(registered_types().items()) if role in t.roles]
        schema["properties"][section] = {
            "type": "array",
            "items": {"oneOf": [_term_schema(n, role) for n in names]},
        }
    schema.get("$defs", {}).pop("TermEntry", None)
    return schema
