"""A YAML loader for plain data: JSON types only, bounded in depth and expanded size.

PyYAML's safe constructor and resolver over libyaml's event parser when PyYAML has it (else its
pure-Python parser, 3–4 times slower), composed in Python (PyYAML's C composer recurses without
a depth guard), with:

- only JSON types: the constructors of ``!!binary``, ``!!timestamp``, ``!!omap``, ``!!pairs`` and
  ``!!set`` are removed (so is the implicit timestamp: ``2024-01-01`` is a string), and
  ``!!python/…`` was never in the safe loader; an exponent without a dot (``1e-5``) is a float,
  as in YAML 1.2 and JSON, not the string of YAML 1.1;
- while composing: each node counts 1 and each alias the size of the subtree it names, against
  ``max_nodes``; aliases are counted against ``max_aliases``; an alias inside the collection it
  names (a cycle) is refused; nesting deeper than ``max_depth`` is refused before the composer's
  recursion gets near Python's limit;
- while constructing: a repeated key in a mapping (not the ``<<`` merge key), a key that is a
  collection and a mapping of more than ``max_keys`` keys are refused; a value Python cannot
  hold (an int of 5000 digits) is a YAML error.

Problems at a place raise :class:`DocumentProblem` (path parts and a message with the line); a
document that cannot be parsed raises :class:`UnreadableDocument` with line and column. No
message quotes the document.
"""

from __future__ import annotations

import re
from typing import Any, Protocol

import yaml
from yaml.composer import Composer
from yaml.constructor import SafeConstructor
from yaml.nodes import MappingNode, ScalarNode
from yaml.parser import Parser
from yaml.reader import Reader
from yaml.resolver import Resolver
from yaml.scanner import Scanner

try:
    from yaml.cyaml import CParser  # type: ignore[attr-defined]
except ImportError:  # PyYAML built without libyaml
    CParser = None  # type: ignore[assignment,misc]

from casplan.errors import brief


class DocumentProblem(Exception):
    """A problem at a place inside a document (raised inside the parsers, turned into SpecError).

    Args:
        place: Path parts of the place (``("basic_info", "n_steps")``).
        message: What is wrong.
    """

    def __init__(self, place: tuple[object, ...], message: str) -> None:
        super().__init__(message)
        self.place, self.message = place, message


class YamlLimits(Protocol):
    """The bounds the loader applies (:class:`casplan.spec.reader.Limits` has them)."""

    @property
    def max_depth(self) -> int: ...
    @property
    def max_nodes(self) -> int: ...
    @property
    def max_aliases(self) -> int: ...
    @property
    def max_keys(self) -> int: ...


class UnreadableDocument(Exception):
    """The document as a whole cannot be parsed (the message names it, line and column)."""


_TIMESTAMP = "tag:yaml.org,2002:timestamp"
_NOT_PLAIN_DATA = ("binary", "timestamp", "omap", "pairs", "set")
_MERGE = "tag:yaml.org,2002:merge"


class PlainData(Composer, SafeConstructor, Resolver):
    """The composer and constructor of a plain-data loader (see the module docstring); the
    parser (events) comes from a subclass."""

    yaml_constructors = {
        tag: fn
        for tag, fn in yaml.SafeLoader.yaml_constructors.items()
        if tag is None or tag.rsplit(":", 1)[-1] not in _NOT_PLAIN_DATA
    }
    yaml_implicit_resolvers = {
        first: [(tag, regexp) for tag, regexp in resolvers if tag != _TIMESTAMP]
        for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()
    }

    def _setup(self, limits: YamlLimits) -> None:
        Composer.__init__(self)
        SafeConstructor.__init__(self)
        Resolver.__init__(self)
        self.max_depth, self.max_nodes = limits.max_depth, limits.max_nodes
        self.max_aliases, self.max_keys = limits.max_aliases, limits.max_keys
        self._place: list[object] = []
        self._nodes = 0
        self._aliases = 0
        self._sizes: dict[str, int] = {}
        self._places: dict[int, tuple[object, ...]] = {}

    def _problem(self, message: str, mark: Any) -> DocumentProblem:
        return DocumentProblem(tuple(self._place[1:]), f"{message} (line {mark.line + 1})")

    def _count(self, n: int, mark: Any) -> None:
        self._nodes += n
        if self._nodes > self.max_nodes:
            raise self._problem(
                f"more than {self.max_nodes} values once aliases are expanded", mark
            )

    def compose_node(self, parent: Any, index: Any) -> Any:
        """Compose one node, counting expanded values, aliases and depth, recording places."""
        event = self.peek_event()  # type: ignore[attr-defined]
        if isinstance(event, yaml.AliasEvent):
            return self._compose_alias(event, parent, index)
        part = index.value if isinstance(index, ScalarNode) else index
        self._place.append("?" if part is None else part)
        try:
            collection = isinstance(event, (yaml.SequenceStartEvent, yaml.MappingStartEvent))
            if collection and len(self._place) > self.max_depth:
                raise self._problem(
                    f"collections nested deeper than {self.max_depth}", event.start_mark
                )
            start = self._nodes
            self._count(1, event.start_mark)
            node = super().compose_node(parent, index)
            if event.anchor is not None:
                self._sizes[event.anchor] = self._nodes - start
            if isinstance(node, MappingNode):
                self._places[id(node)] = tuple(self._place[1:])
            return node
        finally:
            self._place.pop()

    def _compose_alias(self, event: Any, parent: Any, index: Any) -> Any:
        self._aliases += 1
        if self._aliases > self.max_aliases:
            raise self._problem(f"more than {self.max_aliases} aliases", event.start_mark)
        if event.anchor in self.anchors and event.anchor not in self._sizes:
            raise self._problem("an alias inside the collection it names", event.start_mark)
        self._count(self._sizes.get(event.anchor, 0), event.start_mark)
        return super().compose_node(parent, index)

    def construct_object(self, node: Any, deep: bool = False) -> Any:
        """Construct a node; a value Python cannot hold (a 5000-digit int) is a YAML error."""
        try:
            return super().construct_object(node, deep=deep)
        except (ValueError, OverflowError):
            raise yaml.constructor.ConstructorError(
                None, None, "a value that cannot be converted", node.start_mark
            ) from None

    def construct_mapping(self, node: Any, deep: bool = False) -> dict[Any, Any]:
        """A mapping; a repeated key is an error (merge keys ``<<`` may be overridden)."""
        if isinstance(node, MappingNode):
            if len(node.value) > self.max_keys:
                raise DocumentProblem(
                    self._places.get(id(node), ()), f"more than {self.max_keys} keys in a mapping"
                )
            seen: dict[Any, Any] = {}
            for key_node, _ in node.value:
                if key_node.tag == _MERGE:
                    continue
                if not isinstance(key_node, ScalarNode):
                    raise DocumentProblem(
                        self._places.get(id(node), ()),
                        f"a key that is a list or a mapping (line {key_node.start_mark.line + 1})",
                    )
                key = self.construct_object(key_node)
                if key in seen:
                    raise DocumentProblem(
                        self._places.get(id(node), ()),
                        f"duplicate key {brief(key)} (line {key_node.start_mark.line + 1}; "
                        f"first at line {seen[key].line + 1})",
                    )
                seen[key] = key_node.start_mark
        return super().construct_mapping(node, deep=deep)


class PurePythonLoader(Reader, Scanner, Parser, PlainData):
    """A plain-data loader on PyYAML's pure-Python reader, scanner and parser."""

    def __init__(self, text: str, limits: YamlLimits) -> None:
        Reader.__init__(self, text)
        Scanner.__init__(self)
        Parser.__init__(self)
        self._setup(limits)


if CParser is not None:

    class LibyamlLoader(PlainData, CParser):
        """A plain-data loader on libyaml's parser (events only; composed in Python)."""

        def __init__(self, text: str, limits: YamlLimits) -> None:
            CParser.__init__(self, text)
            self._setup(limits)


PlainData.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?[0-9][0-9_]*[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)

_QUOTED = re.compile(r"'(?:[^'\\]|\\.)*'|\"(?:[^\"\\]|\\.)*\"")
_SHOWN = 12
"""Quoted fragments of a YAML problem up to this long are shown (a token such as ``','`` or
``'<scalar>'``, one character); longer ones (an alias name, a tag) are cut to "…"."""


def _yaml_reason(err: yaml.YAMLError) -> str:
    """What the YAML error says, without quoting the document."""
    if isinstance(err, yaml.reader.ReaderError):
        return "a control character that YAML does not allow"
    problem = str(getattr(err, "problem", None) or "malformed")
    if "constructor for the tag" in problem:
        return "a tag (!!…) that is not plain data (mappings, lists, strings, numbers)"
    shown = _QUOTED.sub(lambda m: m[0] if len(m[0]) <= _SHOWN else "…", problem)
    return re.sub(r"\s+", " ", shown).strip()


def _yaml_where(err: yaml.YAMLError) -> str:
    mark = getattr(err, "problem_mark", None) or getattr(err, "context_mark", None)
    if mark is not None:
        return f" at line {mark.line + 1}, column {mark.column + 1}"
    position = getattr(err, "position", None)
    return f" at character {position}" if position is not None else ""


def parse_yaml(text: str, name: str, limits: YamlLimits, pure_python: bool = False) -> Any:
    """The plain data of one YAML document (``name`` names it in messages).

    ``pure_python`` uses PyYAML's own parser even when libyaml is there (for tests).

    Raises:
        DocumentProblem: A limit, a duplicate key, a collection as key (with the place).
        UnreadableDocument: Not valid YAML, a refused tag (with line and column).
    """
    kind = PurePythonLoader if CParser is None or pure_python else LibyamlLoader
    loader = kind(text, limits)
    try:
        return loader.get_single_data()
    except yaml.YAMLError as err:
        if "maximum nesting depth" in str(err):  # a libyaml with a depth limit of its own
            raise DocumentProblem((), f"collections nested deeper than {limits.max_depth}"
                                      f"{_yaml_where(err)}") from None
        reason = f"{_yaml_where(err)}: {_yaml_reason(err)}"
        raise UnreadableDocument(f"{name}: not valid YAML{reason}") from None
    except RecursionError:
        raise UnreadableDocument(f"{name}: nested too deeply to read") from None
    finally:
        loader.dispose()
