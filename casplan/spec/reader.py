"""Safe reading of JSON and YAML documents: specs, scene files, benchmark problem sets.

Every document a user hands to casplan is read here, so every reader gets the same defences:

- **files**: only regular files with an expected suffix; a folder, a device or a ``.txt`` file is
  told so in a sentence. At most ``limits.max_bytes`` are read (the size is checked before), and
  a YAML document has at most ``limits.max_yaml_bytes`` (YAML reads ~50 times slower than JSON).
- **encoding**: UTF-8 text (a BOM is dropped); a binary file (NUL bytes, invalid UTF-8) or a str
  holding a lone surrogate is refused.
- **plain data only**: the YAML loader (:mod:`casplan.spec.plain_yaml`: PyYAML's safe
  constructor on libyaml's events) builds JSON types only (mappings, lists, strings, numbers,
  booleans, null): ``!!python/…``, ``!!binary``, ``!!set`` and timestamps are refused; ``1e-5``
  reads as a number as in YAML 1.2 and JSON.
- **bounded size**: anchors and aliases are allowed, but each alias counts its whole subtree
  against ``limits.max_nodes`` (so a "billion laughs" stops after that many nodes, in
  milliseconds), at most ``limits.max_aliases`` aliases are used, and an alias inside the
  collection it names is refused.
- **bounded depth**: collections nested deeper than ``limits.max_depth`` are refused (JSON and
  YAML) before Python's recursion limit is reached.
- **no duplicate keys**: a repeated key is an error naming the key and its place (YAML also gives
  both lines), where JSON and YAML would let the last one win; a mapping has at most
  ``limits.max_keys`` keys, and the spec models validate lists up to their first bad item, so a
  hostile document cannot make pydantic collect millions of errors.
- **no echo**: messages give the file, the line and column and what was expected, never the
  document's text (a wrong ``scene.file`` must not print someone's ``/etc/shadow``).

Every error is a :class:`~casplan.errors.SpecError` whose path is ``where`` for the document as a
whole (not found, not text, not parseable) and ``prefix: place`` for a place inside it.

Usage::

    data = read_document(Path("spec.yaml"), "spec file")            # format from the suffix
    data = read_document('{"basic_info": {}}', "spec")              # text: JSON, else YAML
    data = read_document(path, "scene file", where="scene.file", prefix=str(path))
    data = read_document(path, "problem set", suffixes=(".json",), limits=Limits(max_bytes=2**24))

The MBM problem-set loader (:mod:`casplan.bench.mbm`) can switch to the last form; its errors
then gain the same guarantees (it reads JSON with ``json.loads`` today).
"""

from __future__ import annotations

import codecs
import json
import os
import stat
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from casplan.errors import SpecError, brief, format_path
from casplan.spec.plain_yaml import DocumentProblem, UnreadableDocument, parse_yaml

DOCUMENT_SUFFIXES = (".yaml", ".yml", ".json")
"""Suffixes of the documents casplan reads (JSON for ``.json``, YAML otherwise)."""


@dataclass(frozen=True)
class Limits:
    """Bounds on one document.

    Attributes:
        max_bytes: Largest file or text [bytes]; 16 MiB holds a 10 000-step trajectory of 40 DOFs
            four times over (JSON reads in about 0.5 s per MiB).
        max_yaml_bytes: Largest YAML document [bytes]: YAML reads in about 3 s per MiB with
            libyaml (12 s without), so 4 MiB bounds reading to about 12 s (50 s); larger
            documents can be given as JSON.
        max_depth: Deepest nesting of collections (a spec needs 6, an MBM set 7).
        max_nodes: Most values once every YAML alias is expanded (a JSON document cannot
            expand; it is bounded by ``max_bytes``).
        max_aliases: Most YAML aliases (``*name``) in one document.
        max_keys: Most keys in one mapping (a model given a million unknown keys would
            report a million errors).
    """

    max_bytes: int = 16 * 2**20
    max_yaml_bytes: int = 4 * 2**20
    max_depth: int = 64
    max_nodes: int = 2_000_000
    max_aliases: int = 10_000
    max_keys: int = 10_000


LIMITS = Limits()
"""The default limits."""


def _place_text(place: tuple[object, ...], keep: int = 6) -> str:
    """A spec path of a place, its keys shortened and only its first ``keep`` parts."""
    parts = [p if isinstance(p, int) else brief(p, 40, quote=False) for p in place[:keep]]
    text = format_path(parts)
    return f"{text}…" if len(place) > keep else text


def _suffix_list(suffixes: Sequence[str]) -> str:
    return suffixes[0] if len(suffixes) == 1 else f"{', '.join(suffixes[:-1])} or {suffixes[-1]}"


def read_document(
    source: str | bytes | os.PathLike[str],
    what: str,
    *,
    where: str = "",
    prefix: str | None = None,
    suffixes: Sequence[str] = DOCUMENT_SUFFIXES,
    limits: Limits = LIMITS,
) -> Any:
    """Read one JSON or YAML document as plain data, within ``limits``.

    Args:
        source: A path (``os.PathLike``: a file, JSON for ``.json`` and YAML otherwise), or the
            document's text (``str``/``bytes``: JSON when it parses as JSON, else YAML).
        what: What the document is, for messages (``"spec file"``, ``"scene file"``).
        where: Error path of problems with the whole document; say where its path came from
            (``"scene.file"``), "" for a document given directly.
        prefix: Error path prefix of places inside the document (``"<file>: obstacles[2]"``);
            default ``where``.
        suffixes: Accepted file suffixes.
        limits: Size, depth and alias bounds.

    Returns:
        The data: dicts, lists, str, int, float, bool and None (aliases share objects).

    Raises:
        SpecError: Missing or unreadable file, wrong kind of file, binary, too large, too deep,
            not valid JSON/YAML, a duplicate key, a refused tag.
    """
    if isinstance(source, os.PathLike):
        path = Path(source)
        name = str(path)
        text = _decode(_read_file(path, what, where, suffixes, limits), name, what, where)
        fmt = "json" if path.suffix.lower() == ".json" else "yaml"
    else:
        name, fmt = "<text>", "auto"
        _check_size(len(source), name, what, where, limits)  # characters or bytes
        text = _decode(source, name, what, where) if isinstance(source, bytes) else source
        _check_unicode(text, name, what, where)
    inner = where if prefix is None else prefix
    try:
        return _parse(text, fmt, name, limits)
    except DocumentProblem as problem:
        place = _place_text(problem.place)
        path_text = f"{inner}: {place}" if inner and place else inner or place
        raise SpecError(path_text, f"{problem.message} in {name}") from None
    except UnreadableDocument as err:
        raise SpecError(where, f"{err} (expected a {what})") from None


def _check_size(size: int, name: str, what: str, where: str, limits: Limits) -> None:
    if size > limits.max_bytes:
        raise SpecError(
            where, f"{name} is {size} bytes; a {what} may have at most {limits.max_bytes} bytes"
        )


def _read_file(
    path: Path, what: str, where: str, suffixes: Sequence[str], limits: Limits
) -> bytes:
    """The bytes of a regular file with an accepted suffix and size."""
    kinds = f"{_suffix_list(suffixes)} {what}"
    try:
        info = path.stat()
    except FileNotFoundError:
        raise SpecError(where, f"{what} not found: {path}") from None
    except (OSError, ValueError) as err:  # ValueError: a NUL in the path
        reason = getattr(err, "strerror", None) or "not a valid path"
        raise SpecError(where, f"cannot read {what} {brief(str(path), 200)}: {reason}") from None
    if stat.S_ISDIR(info.st_mode):
        raise SpecError(where, f"{path} is a folder; give a {kinds}")
    if not stat.S_ISREG(info.st_mode):
        raise SpecError(where, f"{path} is not a regular file; give a {kinds}")
    if path.suffix.lower() not in suffixes:
        shown = f"a {path.suffix} file" if path.suffix else "a file without a suffix"
        raise SpecError(where, f"{path} is {shown}, not a {what}; give a {kinds}")
    _check_size(info.st_size, str(path), what, where, limits)
    try:
        with path.open("rb") as stream:
            raw = stream.read(limits.max_bytes + 1)
    except OSError as err:
        raise SpecError(where, f"cannot read {what} {path}: {err.strerror or 'error'}") from None
    _check_size(len(raw), str(path), what, where, limits)
    return raw


def _check_unicode(text: str, name: str, what: str, where: str) -> None:
    """Text given as a str encodes to UTF-8 (a lone surrogate cannot: libyaml would raise)."""
    try:
        text.encode("utf-8")
    except UnicodeEncodeError as err:
        raise SpecError(
            where, f"{name} is not valid Unicode (a lone surrogate at offset {err.start}); "
            f"expected a {what}"
        ) from None


def _decode(raw: bytes, name: str, what: str, where: str) -> str:
    """UTF-8 text (a BOM dropped); a binary document is refused without showing its bytes."""
    if raw.startswith(codecs.BOM_UTF8):
        raw = raw[len(codecs.BOM_UTF8):]
    if b"\x00" in raw:
        raise SpecError(where, f"{name} is a binary file (it holds NUL bytes), not a {what}")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise SpecError(
            where,
            f"{name} is not UTF-8 text (invalid byte at offset {err.start}): "
            f"a binary file is not a {what}",
        ) from None


def _parse(text: str, fmt: str, name: str, limits: Limits) -> Any:
    if fmt == "auto":
        if text.lstrip().startswith(("{", "[")):
            try:
                return _parse_json(text, name, limits)
            except _NotJson:
                pass
        return _parse_yaml(text, name, limits)
    if fmt == "json":
        try:
            return _parse_json(text, name, limits)
        except _NotJson as err:
            raise UnreadableDocument(str(err)) from None
    return _parse_yaml(text, name, limits)


class _NotJson(Exception):
    """The text is not JSON (the message says where)."""


class _DuplicateKeys(dict[str, Any]):
    """A JSON object that repeated a key (the walk of :func:`_check_json` reports it)."""

    duplicate: object = None


def _json_object(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    """``object_pairs_hook``: a dict, marked when a key repeats (JSON lets the last one win)."""
    out = dict(pairs)
    if len(out) == len(pairs):
        return out
    marked = _DuplicateKeys(out)
    seen: set[str] = set()
    for key, _ in pairs:
        if key in seen:
            marked.duplicate = key
            break
        seen.add(key)
    return marked


def _parse_json(text: str, name: str, limits: Limits) -> Any:
    try:
        data = json.loads(text, object_pairs_hook=_json_object)
    except json.JSONDecodeError as err:
        raise _NotJson(
            f"{name}: not valid JSON at line {err.lineno}, column {err.colno}: {err.msg}"
        ) from None
    except RecursionError:
        raise UnreadableDocument(f"{name}: nested deeper than {limits.max_depth} levels") from None
    except ValueError:  # an integer of more than 4300 digits
        raise UnreadableDocument(f"{name}: not valid JSON: a number has too many digits") from None
    _check_json(data, limits)
    return data


def _check_json(data: Any, limits: Limits) -> None:
    """Depth and duplicate keys of parsed JSON (iterative: any depth is safe)."""
    stack: list[tuple[Any, tuple[object, ...]]] = []
    if isinstance(data, (dict, list)):
        stack.append((data, ()))
    while stack:
        node, place = stack.pop()
        if len(place) >= limits.max_depth:
            raise DocumentProblem(place, f"collections nested deeper than {limits.max_depth}")
        if isinstance(node, _DuplicateKeys):
            raise DocumentProblem(place, f"duplicate key {brief(node.duplicate)}")
        if isinstance(node, dict) and len(node) > limits.max_keys:
            raise DocumentProblem(place, f"more than {limits.max_keys} keys in a mapping")
        items = node.items() if isinstance(node, dict) else enumerate(node)
        stack.extend((v, (*place, k)) for k, v in items if isinstance(v, (dict, list)))


def _parse_yaml(text: str, name: str, limits: Limits) -> Any:
    if len(text) > limits.max_yaml_bytes:
        raise UnreadableDocument(
            f"{name} is {len(text)} characters of YAML; a YAML document may have at most "
            f"{limits.max_yaml_bytes} (give a larger one as JSON, up to {limits.max_bytes} bytes)"
        )
    return parse_yaml(text, name, limits)
