"""Load a YAML (or JSON) file into plain Python data while remembering where every node came from.

PyYAML's composer gives a node tree with start marks; this module builds the data from it itself so
that each value (and each mapping key) keeps its 1-based line and column. It also turns the usual
ways a new user breaks a YAML file (missing file, binary file, empty file, tabs, syntax errors,
duplicate keys, a top level that is not a mapping) into located diagnostics instead of tracebacks.

Plain (unquoted) scalars are read as the YAML 1.2 core schema reads them, which is also how JSON
reads numbers: ``1e-3``, ``1.0e0``, ``1e308``, ``.5`` and ``-1.5E+3`` are floats (PyYAML's YAML 1.1
reads some of them as text), ``010`` is ten, ``0o17`` and ``0x1F`` are octal and hexadecimal, and
``1_000``, ``0b101``, ``1:30`` and dates stay text. ``.inf``, ``.nan`` and literals that overflow to
infinity (``1e309``) are refused as not finite; integers of more than
:data:`~kpamctl.limits.MAX_INTEGER_DIGITS` digits are refused. Booleans keep YAML 1.1's words
(``true``/``false``, ``yes``/``no``, ``on``/``off`` in the three usual capitalisations). Quoted
scalars are always text. The only tags accepted are the core ones (``!!str``, ``!!int``,
``!!float``, ``!!bool``, ``!!null``, ``!!seq``, ``!!map``), whose text must then fit the tag; any
other tag (``!!binary``, ``!!timestamp``, ``!!python/…``, ``!local``) is a located error.

A hostile file is stopped at the event that crosses a limit of :mod:`kpamctl.limits`, before
anything recurses or grows past it: the file's size (``max_bytes``), the nesting depth of lists and
mappings (:data:`~kpamctl.limits.MAX_YAML_DEPTH`, aliases counted at their expanded depth), the
number of values with aliases expanded (:data:`~kpamctl.limits.MAX_YAML_NODES`) and the number of
alias uses (:data:`~kpamctl.limits.MAX_YAML_ALIASES`).

Why one module: the composer-driven builder, its scalar resolution and its limits work on the same
node stream with shared positions; the parts are private to the one public loader.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from yaml.events import AliasEvent, CollectionStartEvent, Event
from yaml.nodes import MappingNode, Node, ScalarNode, SequenceNode

from kpamctl.errors import Diagnostic, SpecError
from kpamctl.limits import MAX_INTEGER_DIGITS, MAX_SPEC_BYTES, MAX_YAML_ALIASES, MAX_YAML_DEPTH, MAX_YAML_NODES

PathKey = tuple[str | int, ...]
"""A location inside the document: keys and list indices from the root."""

_CORE = "tag:yaml.org,2002:"
_STR, _INT, _FLOAT, _BOOL, _NULL, _MERGE = (_CORE + t for t in ("str", "int", "float", "bool", "null", "merge"))
_COLLECTION_TAGS = frozenset({_CORE + "seq", _CORE + "map"})

_NULL_WORDS = frozenset({"", "~", "null", "Null", "NULL"})
_TRUE_WORDS = frozenset({"true", "True", "TRUE", "yes", "Yes", "YES", "on", "On", "ON"})
_FALSE_WORDS = frozenset({"false", "False", "FALSE", "no", "No", "NO", "off", "Off", "OFF"})
# YAML 1.2 core schema (https://yaml.org/spec/1.2.2/#1032-tag-resolution): (regex, base) of integers
_INTEGERS = ((re.compile(r"[-+]?([0-9]+)"), 10), (re.compile(r"0o([0-7]+)"), 8), (re.compile(r"0x([0-9a-fA-F]+)"), 16))
_FLOAT_TEXT = re.compile(r"[-+]?(\.[0-9]+|[0-9]+(\.[0-9]*)?)([eE][-+]?[0-9]+)?")
_INFINITY = re.compile(r"([-+]?)\.(inf|Inf|INF)")
_NAN = re.compile(r"\.(nan|NaN|NAN)")


def format_path(path: PathKey) -> str:
    """JSONPath-like text for a location: ``$.place.constraints[0].tolerance``."""
    out = "$"
    for part in path:
        out += f"[{part}]" if isinstance(part, int) else f".{part}"
    return out


@dataclass(frozen=True)
class Position:
    """1-based line and column in the source file."""

    line: int
    column: int


@dataclass
class YamlDocument:
    """A loaded YAML document: its data, and where each value and each key is in the file."""

    file: str
    data: Any
    value_positions: dict[PathKey, Position] = field(default_factory=dict)
    key_positions: dict[PathKey, Position] = field(default_factory=dict)

    def position(self, path: PathKey, *, key: bool = False) -> Position:
        """Where ``path`` is; for ``key=True`` the position of the mapping key itself.

        Falls back to the nearest enclosing node that exists (e.g. for a missing field).
        """
        table = self.key_positions if key else self.value_positions
        if path in table:
            return table[path]
        while path:
            path = path[:-1]
            if path in self.value_positions:
                return self.value_positions[path]
        return Position(1, 1)

    def diagnostic(self, path: PathKey, message: str, *, key: bool = False) -> Diagnostic:
        """A diagnostic located at ``path`` in this document."""
        pos = self.position(path, key=key)
        return Diagnostic(self.file, pos.line, pos.column, format_path(path), message)


def _pos(mark: yaml.Mark) -> Position:
    return Position(mark.line + 1, mark.column + 1)


def _tag_text(tag: str) -> str:
    """A tag as the user wrote it: ``!!binary`` for the core ``tag:yaml.org,2002:binary``."""
    return "!!" + tag[len(_CORE):] if tag.startswith(_CORE) else tag


def _plain_tag(text: str) -> str:
    """The tag of a plain (unquoted, untagged) scalar under the YAML 1.2 core schema.

    Booleans keep YAML 1.1's words (see the module docstring); ``<<`` is the merge key, so that it
    can be refused by name."""
    if text in _NULL_WORDS:
        return _NULL
    if text in _TRUE_WORDS or text in _FALSE_WORDS:
        return _BOOL
    if any(regex.fullmatch(text) for regex, _ in _INTEGERS):
        return _INT
    if _FLOAT_TEXT.fullmatch(text) or _INFINITY.fullmatch(text) or _NAN.fullmatch(text):
        return _FLOAT
    return _MERGE if text == "<<" else _STR


class _ScalarProblem(ValueError):
    """A scalar whose text does not fit its tag, or a tag kpamctl does not read."""


def _integer(text: str) -> int | None:
    """The integer a YAML 1.2 integer literal means; None if ``text`` is not one.

    Raises _ScalarProblem for more than MAX_INTEGER_DIGITS digits (no count, index or length is
    that large, and converting it to a float overflows)."""
    for regex, base in _INTEGERS:
        match = regex.fullmatch(text)
        if match:
            digits = len(match.group(1))
            if digits > MAX_INTEGER_DIGITS:
                raise _ScalarProblem(f"integer with {digits} digits; at most {MAX_INTEGER_DIGITS} digits are accepted")
            return int(text, base) if base == 10 else int(match.group(1), base)
    return None


def _float(text: str) -> float | None:
    """The float a YAML 1.2 float (or integer) literal means, possibly infinite or NaN; else None."""
    number = _integer(text)
    if number is not None:
        return float(number)
    if _FLOAT_TEXT.fullmatch(text):
        return float(text)
    infinity = _INFINITY.fullmatch(text)
    if infinity:
        return -math.inf if infinity.group(1) == "-" else math.inf
    return math.nan if _NAN.fullmatch(text) else None


def _scalar_value(tag: str, text: str) -> str | int | float | bool | None:
    """The value of a scalar with the (resolved or explicit) ``tag``; _ScalarProblem if none.

    ``<<`` (the merge tag) is text here: as a mapping key the builder refuses it by name."""
    if tag in (_STR, _MERGE):
        return text
    if tag == _BOOL and (text in _TRUE_WORDS or text in _FALSE_WORDS):
        return text in _TRUE_WORDS
    if tag == _NULL and text in _NULL_WORDS:
        return None
    if tag == _INT:
        value: int | float | None = _integer(text)
    elif tag == _FLOAT:
        value = _float(text)
    elif tag in (_BOOL, _NULL):
        value = None
    else:
        raise _ScalarProblem(f"tag '{_tag_text(tag)}' is not supported; write the plain value without a tag")
    if value is None:
        raise _ScalarProblem(f"'{text}' is not a valid {_tag_text(tag)}")
    return value


class _LimitExceeded(Exception):
    """A document crosses one of the limits at ``mark``."""

    def __init__(self, mark: yaml.Mark, message: str):
        super().__init__(message)
        self.mark = mark
        self.message = message


class _LimitedLoader(yaml.SafeLoader):
    """PyYAML's safe loader that resolves plain scalars by :func:`_plain_tag` and keeps to the YAML
    limits while it composes, event by event: the event that crosses one raises _LimitExceeded, so
    neither the scanner, the composer nor the builder goes further (PyYAML's composer recurses per
    nesting level; its scanner is quadratic in flow nesting)."""

    def __init__(self, text: str):
        super().__init__(text)
        self._values = 0  # values composed so far, each alias counted as the values it stands for
        self._aliases = 0  # alias uses so far
        self._heights: list[int] = []  # per open list or mapping: the tallest child so far (levels)
        self._expanded: dict[str, tuple[int, int]] = {}  # anchor → (values, levels) once composed

    def resolve(self, kind: type, value: str, implicit: tuple[bool, bool]) -> str:
        """The tag of an untagged node; plain scalars by the YAML 1.2 core schema."""
        if kind is ScalarNode and implicit[0]:
            return _plain_tag(value)
        return super().resolve(kind, value, implicit)

    def compose_node(self, parent: Node | None, index: Any) -> Node:
        """Compose the next node, counting it (and its expansion, for an alias) against the limits."""
        event = self.peek_event()
        if isinstance(event, AliasEvent):
            self._count_alias(event)
            return super().compose_node(parent, index)
        collection = isinstance(event, CollectionStartEvent)
        if collection:
            if len(self._heights) >= MAX_YAML_DEPTH:
                raise _LimitExceeded(event.start_mark, f"lists and mappings nest deeper than {MAX_YAML_DEPTH} levels")
            self._heights.append(0)
        before = self._values
        self._count_values(1, event, f"document has more than {MAX_YAML_NODES} values")
        node = super().compose_node(parent, index)
        levels = 1 + self._heights.pop() if collection else 0
        self._child_levels(levels)
        if event.anchor is not None:
            self._expanded[event.anchor] = (self._values - before, levels)
        return node

    def _count_alias(self, event: AliasEvent) -> None:
        """Count one alias use as the values and levels of the node it names."""
        self._aliases += 1
        if self._aliases > MAX_YAML_ALIASES:
            raise _LimitExceeded(event.start_mark, f"more than {MAX_YAML_ALIASES} aliases ('*name') in one document")
        if event.anchor not in self._expanded:
            if event.anchor in self.anchors:
                raise _LimitExceeded(event.start_mark, f"alias '*{event.anchor}' is inside the node it names (an endless structure)")
            return  # an undefined alias: PyYAML's composer reports it
        values, levels = self._expanded[event.anchor]
        if len(self._heights) + levels > MAX_YAML_DEPTH:
            raise _LimitExceeded(event.start_mark, f"alias '*{event.anchor}' nests lists and mappings deeper than {MAX_YAML_DEPTH} levels")
        self._count_values(values, event, f"alias expansion exceeds {MAX_YAML_NODES} values")
        self._child_levels(levels)

    def _count_values(self, count: int, event: Event, message: str) -> None:
        self._values += count
        if self._values > MAX_YAML_NODES:
            raise _LimitExceeded(event.start_mark, message)

    def _child_levels(self, levels: int) -> None:
        if self._heights:
            self._heights[-1] = max(self._heights[-1], levels)


class _Builder:
    """Turns a composed node tree into data, recording positions and collecting problems."""

    def __init__(self, file: str):
        self.file = file
        self.doc = YamlDocument(file=file, data=None)
        self.problems: list[Diagnostic] = []

    def problem(self, pos: Position, path: PathKey, message: str) -> None:
        self.problems.append(Diagnostic(self.file, pos.line, pos.column, format_path(path), message))

    def build(self, node: Node, path: PathKey) -> Any:
        self.doc.value_positions[path] = _pos(node.start_mark)
        if isinstance(node, ScalarNode):
            return self._scalar(node, path)
        if node.tag not in _COLLECTION_TAGS:
            self.problem(_pos(node.start_mark), path, f"tag '{_tag_text(node.tag)}' is not supported; write a plain list or mapping")
        if isinstance(node, MappingNode):
            return self._mapping(node, path)
        return [self.build(item, path + (i,)) for i, item in enumerate(node.value)]

    def _mapping(self, node: MappingNode, path: PathKey) -> dict:
        out: dict[str, Any] = {}
        for key_node, value_node in node.value:
            if key_node.tag == _MERGE:
                self.problem(_pos(key_node.start_mark), path, "YAML merge keys ('<<') are not supported; write the fields out")
                continue
            if not isinstance(key_node, ScalarNode):
                self.problem(_pos(key_node.start_mark), path, "mapping keys must be plain names, not lists or mappings")
                continue
            try:
                key = _scalar_value(key_node.tag, key_node.value)
            except _ScalarProblem as exc:
                self.problem(_pos(key_node.start_mark), path, str(exc))
                continue
            if not isinstance(key, str):
                key = str(key_node.value)  # `1:` or `yes:` as a key: keep the text the user wrote
            child = path + (key,)
            if key in out:
                first = self.doc.key_positions[child]
                self.problem(
                    _pos(key_node.start_mark),
                    child,
                    f"duplicate key '{key}' (first defined at line {first.line}, column {first.column})",
                )
                continue
            self.doc.key_positions[child] = _pos(key_node.start_mark)
            out[key] = self.build(value_node, child)
        return out

    def _scalar(self, node: ScalarNode, path: PathKey) -> Any:
        try:
            value = _scalar_value(node.tag, node.value)
        except _ScalarProblem as exc:
            self.problem(_pos(node.start_mark), path, str(exc))
            return node.value
        if isinstance(value, float) and not math.isfinite(value):
            self.problem(_pos(node.start_mark), path, f"'{node.value}' is not a finite number")
        return value


def _syntax_message(exc: yaml.MarkedYAMLError) -> str:
    """A readable message for a PyYAML scanner/parser error."""
    problem = exc.problem or "invalid YAML"
    if "'\\t'" in problem or "\\t" in problem:
        return "tab character in indentation; YAML indents with spaces only"
    text = f"YAML syntax error: {problem}"
    if exc.context:
        text += f" ({exc.context}"
        if exc.context_mark is not None and exc.problem_mark is not None and exc.context_mark.line != exc.problem_mark.line:
            text += f" at line {exc.context_mark.line + 1}"
        text += ")"
    return text


def _binary_position(raw: bytes) -> Position | None:
    """Position of the first byte that makes ``raw`` not a text file, if any."""
    nul = raw.find(b"\x00")
    try:
        raw.decode("utf-8")
        bad = nul
    except UnicodeDecodeError as exc:
        bad = exc.start if nul < 0 else min(nul, exc.start)
    if bad < 0:
        return None
    before = raw[:bad]
    line = before.count(b"\n") + 1
    column = bad - (before.rfind(b"\n") + 1) + 1
    return Position(line, column)


def _too_large(display: str, max_bytes: int) -> SpecError:
    """The error for a file (or text) of more than ``max_bytes`` bytes."""
    message = f"file is larger than {max_bytes} bytes ({max_bytes / (1 << 20):g} MiB), the most accepted for this kind of file"
    return SpecError([Diagnostic(display, 1, 1, "$", message)])


def read_text(path: Path, display: str, *, max_bytes: int = MAX_SPEC_BYTES) -> str:
    """Read ``path`` as UTF-8 text or raise a located SpecError (missing, unreadable, binary, or
    more than ``max_bytes`` bytes: refused from its size before reading, and never read further)."""
    def fail(pos: Position, message: str) -> SpecError:
        return SpecError([Diagnostic(display, pos.line, pos.column, "$", message)])

    try:
        with path.open("rb") as stream:
            if os.fstat(stream.fileno()).st_size > max_bytes:
                raise _too_large(display, max_bytes)
            raw = stream.read(max_bytes + 1)  # a device or a growing file can hold more than it said
    except FileNotFoundError:
        raise fail(Position(1, 1), "file not found") from None
    except IsADirectoryError:
        raise fail(Position(1, 1), "is a directory, not a file") from None
    except OSError as exc:
        raise fail(Position(1, 1), f"cannot read file: {exc.strerror or exc}") from None
    if len(raw) > max_bytes:
        raise _too_large(display, max_bytes)
    bad = _binary_position(raw)
    if bad is not None:
        raise fail(bad, "not a text file (binary or not UTF-8); a spec is UTF-8 YAML")
    text = raw.decode("utf-8")
    return text[1:] if text.startswith("\ufeff") else text


def load_yaml(path: str | Path, *, display: str | None = None, require_mapping: bool = True,
              max_bytes: int = MAX_SPEC_BYTES) -> YamlDocument:
    """Load one YAML document with positions.

    Raises SpecError (exit code 3) with every problem found; never a raw PyYAML exception.
    ``display`` is the file name used in messages (defaults to ``path`` as given); ``max_bytes`` is
    the largest file accepted, in bytes (MAX_DOCUMENT_BYTES for trajectory and object files).
    """
    path = Path(path)
    name = display if display is not None else str(path)
    text = read_text(path, name, max_bytes=max_bytes)
    return _parse(text, name, require_mapping)


def parse_yaml(text: str, name: str, *, require_mapping: bool = True, max_bytes: int = MAX_SPEC_BYTES) -> YamlDocument:
    """Parse YAML text as if it were the file ``name`` (see :func:`load_yaml`); text of more than
    ``max_bytes`` bytes in UTF-8 is refused unread."""
    if len(text) > max_bytes or len(text.encode("utf-8")) > max_bytes:
        raise _too_large(name, max_bytes)
    return _parse(text, name, require_mapping)


def _compose(text: str, name: str) -> Node:
    """The root node of the only document in ``text``; SpecError for a syntax error, a limit crossed,
    no document or more than one."""
    def fail(mark: yaml.Mark | None, message: str) -> SpecError:
        pos = _pos(mark) if mark is not None else Position(1, 1)
        return SpecError([Diagnostic(name, pos.line, pos.column, "$", message)])

    loader = None
    try:
        loader = _LimitedLoader(text)
        root = loader.get_node() if loader.check_node() else None  # check_node drops STREAM-START
        if root is not None and loader.check_node():
            raise fail(loader.peek_event().start_mark, "more than one YAML document ('---'); a file holds one")
    except _LimitExceeded as exc:
        raise fail(exc.mark, exc.message) from None
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        message = _syntax_message(exc)
        if exc.problem == "could not find expected ':'" and exc.context_mark is not None:
            mark = exc.context_mark  # the line that lacks 'key: value', not the one after it
            message = "expected 'key: value' (is the space after ':' missing?)"
        raise fail(mark, message) from None
    except yaml.YAMLError as exc:  # e.g. a reader error on a control character
        raise fail(None, f"YAML error: {exc}") from None
    finally:
        if loader is not None:
            loader.dispose()
    if root is None:
        raise fail(None, "file is empty; expected a mapping of spec fields")
    return root


def _parse(text: str, name: str, require_mapping: bool) -> YamlDocument:
    """The document in ``text`` with positions; SpecError with every problem found."""
    root = _compose(text, name)
    if require_mapping and not isinstance(root, MappingNode):
        kind = "a list" if isinstance(root, SequenceNode) else f"a single value '{root.value}'"
        pos = _pos(root.start_mark)
        raise SpecError([Diagnostic(name, pos.line, pos.column, "$", f"top level is {kind}; expected a mapping of spec fields (key: value)")])
    builder = _Builder(name)
    builder.doc.data = builder.build(root, ())
    if builder.problems:
        raise SpecError(builder.problems)
    return builder.doc
