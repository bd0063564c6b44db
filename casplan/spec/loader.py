"""Reading a spec (file, JSON/YAML text or dict) into a validated :class:`ProblemSpec`.

Loading is pure: no robot is loaded and nothing is compiled. What needs the robot (lengths per
DOF, link and joint names) is checked by :func:`casplan.compile`.
"""

from __future__ import annotations

import dataclasses
import functools
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    ValidationError,
    create_model,
)

from casplan.errors import SpecError, brief, did_you_mean
from casplan.qp import BACKENDS as QP_BACKENDS
from casplan.spec.errors import spec_error_from
from casplan.spec.models import InitInfo, RawSpec, TermEntry
from casplan.spec.numbers import MAX_COEFF, Float, Int, number_only
from casplan.spec.reader import read_document
from casplan.spec.terms import lookup_kind
from casplan.sqp.params import SQPParams, sqp_param_names

INIT_TYPES = ("stationary", "straight_line", "given_traj", "ik")


@dataclass(frozen=True)
class TermSpec:
    """One validated term of the spec.

    Attributes:
        path: Where it stands in the spec (``costs[1]``).
        role: ``cost`` or ``constraint``.
        type: The registry type.
        name: Its name in results (the spec's ``name``, else the type).
        params: The validated params model (not yet expanded to the robot).
        penalty: Costs: the penalty of its equality-sense rows.
    """

    path: str
    role: str
    type: str
    name: str
    params: BaseModel
    penalty: str


@dataclass(frozen=True)
class ProblemSpec:
    """A validated spec: the raw sections plus the validated terms, and where it came from."""

    raw: RawSpec
    terms: tuple[TermSpec, ...]
    sqp_params: SQPParams
    base_dir: Path
    source: str = "<dict>"

    def to_dict(self) -> dict[str, Any]:
        """The spec as plain data (round-trips through :func:`load_spec`)."""
        return self.raw.model_dump(mode="json", exclude_none=True)


SPEC_SUFFIXES = (".yaml", ".yml", ".json")
"""Suffixes of spec files."""


def _names_a_file(text: str) -> bool:
    """Whether a string given as the spec is a file path rather than JSON/YAML text.

    One line that ends with a spec suffix, names an existing file or folder, or looks like a
    path (a separator and no YAML ``key: value``).
    """
    if "\n" in text or not text.strip() or text.lstrip()[:1] in "{[":
        return False
    if text.endswith(SPEC_SUFFIXES):
        return True
    try:
        if os.path.exists(text):
            return True
    except ValueError:  # a NUL in the string: not a path
        return False
    return os.sep in text and ": " not in text


def _read_source(source: Any) -> tuple[Any, Path, str]:
    """(data, base directory, source name) from a path, a JSON/YAML string or a dict."""
    if isinstance(source, dict):
        return source, Path.cwd(), "<dict>"
    if isinstance(source, os.PathLike) or (isinstance(source, str) and _names_a_file(source)):
        path = Path(source)
        data = read_document(path, "spec file", suffixes=SPEC_SUFFIXES)
        return data, path.resolve().parent, str(path)
    if isinstance(source, (str, bytes)):
        return read_document(source, "spec"), Path.cwd(), "<text>"
    raise SpecError(
        "", f"expected a spec file path, JSON/YAML text or dict, got {type(source).__name__}"
    )


def _not_a_mapping(data: Any, source: Any) -> SpecError:
    """The error for a document that is not a mapping, saying what it is instead."""
    expected = "expected a mapping with basic_info, costs, constraints, init_info"
    if data is None:
        return SpecError("", f"{expected}; got an empty document")
    if isinstance(data, str) and isinstance(source, str) and "\n" not in source.strip():
        return SpecError(
            "",
            f"{expected}; got the text {brief(data, 40)}: neither a spec nor an existing "
            f".yaml or .json file",
        )
    kind = {list: "a list", str: "a string", bool: "a boolean"}.get(type(data), "a number")
    return SpecError("", f"{expected}; got {kind}")


def _validate_term(entry: TermEntry, role: str, path: str) -> TermSpec:
    term_type = lookup_kind(entry.type, role, path)  # type: ignore[arg-type]
    try:
        params = term_type.params.model_validate(entry.params)
    except ValidationError as err:
        raise spec_error_from(err, term_type.params, prefix=f"{path}.params") from None
    if entry.penalty is not None and role == "constraint":
        raise SpecError(f"{path}.penalty", "a penalty applies to costs only")
    penalty = entry.penalty or term_type.cost_penalty
    return TermSpec(path, role, entry.type, entry.name or entry.type, params, penalty)


def _check_init(init: InitInfo) -> None:
    """Per-type fields of init_info (lengths are checked against the robot at compile)."""
    if init.type not in INIT_TYPES:
        hint = did_you_mean(init.type, list(INIT_TYPES))
        raise SpecError(
            "init_info.type",
            f"unknown init type '{init.type}'{hint}; known: {', '.join(INIT_TYPES)}",
        )
    every_type = ("type", "waypoints", "sampled_paths", "sampled_path_time")
    given = {k for k, v in init if v is not None and k not in every_type}
    needed = {
        "stationary": set(),
        "straight_line": {"endpoint"},
        "given_traj": {"data"},
        "ik": {"link", "xyz", "wxyz"},
    }[init.type]
    optional = {"ik": {"pos_coeffs", "rot_coeffs"}}.get(init.type, set())
    if init.type == "given_traj" and "endpoint" in given and "data" not in given:
        raise SpecError(
            "init_info",
            "given_traj needs 'data' (the whole trajectory); for a "
            "straight line to 'endpoint' use type 'straight_line'",
        )
    if missing := sorted(needed - given):
        raise SpecError(f"init_info.{missing[0]}", f"missing required field for '{init.type}'")
    if extra := sorted(given - needed - optional):
        raise SpecError(f"init_info.{extra[0]}", f"not a field of init type '{init.type}'")


def _sqp_params(raw: RawSpec) -> SQPParams:
    names = sqp_param_names()
    for key in raw.solver.params:
        if key not in names:
            hint = did_you_mean(key, names)
            raise SpecError(
                f"solver.params.{brief(key, 40, quote=False)}",
                f"unknown SQP parameter{hint}; known: {', '.join(names)}",
            )
    if raw.solver.qp not in (*QP_BACKENDS, "auto"):
        raise SpecError(
            "solver.qp",
            f"unknown QP backend '{raw.solver.qp}'"
            f"{did_you_mean(raw.solver.qp, list(QP_BACKENDS))}; "
            f"available: {', '.join(QP_BACKENDS)}",
        )
    for key in raw.solver.qp_options:
        if key not in QP_BACKENDS:
            raise SpecError(
                f"solver.qp_options.{brief(key, 40, quote=False)}",
                f"unknown QP backend{did_you_mean(key, list(QP_BACKENDS))}; "
                f"settings are given per backend: {', '.join(QP_BACKENDS)}",
            )
    try:
        values = _sqp_params_model().model_validate(raw.solver.params)
    except ValidationError as err:
        raise spec_error_from(err, _sqp_params_model(), prefix="solver.params") from None
    try:
        return SQPParams(**values.model_dump(exclude_unset=True))
    except (TypeError, ValueError) as err:
        raise SpecError("solver.params", str(err)) from None


@functools.cache
def _sqp_params_model() -> type[BaseModel]:
    """The SQPParams fields as a pydantic model: numbers, not booleans or strings, in
    [0, 1e9]; ``max_time`` [s] may be ``.inf``."""
    fields: dict[str, Any] = {}
    for field in dataclasses.fields(SQPParams):
        if field.type in (int, "int"):
            kind: Any = Annotated[Int, Field(ge=0, le=10**9)]
        elif field.name == "max_time":
            kind = Annotated[float, BeforeValidator(number_only), Field(ge=0)]
        else:
            kind = Annotated[Float, Field(ge=0, le=MAX_COEFF)]
        fields[field.name] = (kind, field.default)
    config = ConfigDict(extra="forbid", frozen=True)
    return create_model("SolverParams", __config__=config, **fields)


def load_spec(source: Any) -> ProblemSpec:
    """Read and validate a spec.

    Args:
        source: A path to a ``.json``/``.yaml`` file, JSON or YAML text, or a dict. Files and
            text are read by :func:`casplan.spec.reader.read_document` (size, depth and alias
            limits, duplicate keys refused, plain data only).

    Returns:
        The validated spec.

    Raises:
        SpecError: Anything wrong, with the spec path of the first problem.
    """
    data, base_dir, name = _read_source(source)
    if not isinstance(data, dict):
        raise _not_a_mapping(data, source)
    try:
        raw = RawSpec.model_validate(data)
    except ValidationError as err:
        raise spec_error_from(err, RawSpec) from None
    terms = [_validate_term(e, "cost", f"costs[{i}]") for i, e in enumerate(raw.costs)]
    terms += [
        _validate_term(e, "constraint", f"constraints[{i}]") for i, e in enumerate(raw.constraints)
    ]
    _check_init(raw.init_info)
    return ProblemSpec(raw, tuple(terms), _sqp_params(raw), base_dir, name)
