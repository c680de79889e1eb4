"""YAML loading that remembers where each value came from, for errors that say file:line:column.

``load(path)`` returns plain-looking data in which every mapping is a :class:`MarkedDict` and every
list a :class:`MarkedList`; both carry ``.where`` (the node's own position) and ``where_of(key)`` (the
position of one key's value or one item). Scalars are ordinary Python values.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml


@dataclass(frozen=True)
class Where:
    """A position in a source file; prints as ``file:line:column`` (1-based)."""

    file: str
    line: int
    column: int

    def __str__(self) -> str:
        return f"{self.file}:{self.line}:{self.column}"


UNKNOWN = Where("<unknown>", 0, 0)

# libyaml's parser when PyYAML has it (several times faster; it keeps line and column marks).
_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


class SourceError(ValueError):
    """A bad input file: the message starts with file:line:column."""

    def __init__(self, where: Where, message: str) -> None:
        self.where = where
        self.detail = message
        super().__init__(f"{where}: {message}")


class MarkedDict(dict):
    """A dict that knows where it and each of its values were written."""

    where: Where = UNKNOWN

    def where_of(self, key: Any) -> Where:
        return getattr(self, "_marks", {}).get(key, self.where)


class MarkedList(list):
    """A list that knows where it and each of its items were written."""

    where: Where = UNKNOWN

    def where_of(self, index: int) -> Where:
        marks = getattr(self, "_marks", [])
        return marks[index] if 0 <= index < len(marks) else self.where


def where_of(value: Any, fallback: Where = UNKNOWN) -> Where:
    """The position of a loaded mapping or list, or ``fallback`` for scalars."""
    return getattr(value, "where", fallback)


def _mark(file: str, node: yaml.Node) -> Where:
    return Where(file, node.start_mark.line + 1, node.start_mark.column + 1)


def _convert(file: str, node: yaml.Node, constructor: yaml.constructor.SafeConstructor) -> Any:
    if isinstance(node, yaml.MappingNode):
        out = MarkedDict()
        out.where = _mark(file, node)
        marks = {}
        for key_node, value_node in node.value:
            key = constructor.construct_object(key_node, deep=True)
            if key in out:
                raise SourceError(_mark(file, key_node), f"duplicate key {key!r}")
            out[key] = _convert(file, value_node, constructor)
            marks[key] = _mark(file, value_node)
        out._marks = marks
        return out
    if isinstance(node, yaml.SequenceNode):
        out_list = MarkedList(_convert(file, item, constructor) for item in node.value)
        out_list.where = _mark(file, node)
        out_list._marks = [_mark(file, item) for item in node.value]
        return out_list
    return constructor.construct_object(node, deep=True)


def loads(text: str, file: str = "<string>") -> Any:
    """Parse YAML text, keeping positions; a syntax error becomes a :class:`SourceError`."""
    try:
        node = yaml.compose(text, Loader=_LOADER)
    except yaml.MarkedYAMLError as error:
        mark = error.problem_mark or error.context_mark
        where = Where(file, mark.line + 1, mark.column + 1) if mark else Where(file, 0, 0)
        raise SourceError(where, f"invalid YAML: {error.problem or error}") from None
    if node is None:
        return None
    constructor = yaml.SafeLoader("")
    return _convert(file, node, constructor)


def load(path: str | Path) -> Any:
    """Read and parse a YAML file, keeping positions."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as error:
        raise SourceError(Where(str(path), 0, 0), f"cannot read file: {error.strerror}") from None
    return loads(text, str(path))


_REQUIRED = object()
_TYPE_NAMES = {bool: "a boolean", int: "an integer", float: "a number", str: "a string", dict: "a mapping", list: "a list"}


def _describe(value: Any) -> str:
    if isinstance(value, bool):
        return f"boolean {value}"
    if isinstance(value, (int, float)):
        return f"number {value}"
    if isinstance(value, str):
        return f"string {value!r}"
    if isinstance(value, dict):
        return "a mapping"
    if isinstance(value, list):
        return f"a list of {len(value)}"
    return "nothing" if value is None else type(value).__name__


def field(mapping: Any, key: str, kind: type, default: Any = _REQUIRED, context: str = "") -> Any:
    """Read ``mapping[key]`` checking its type; errors say file:line:column, expected and found.

    ``kind`` float accepts integers too. A missing key takes ``default``, or is an error if none.
    """
    prefix = f"{context}: " if context else ""
    if not isinstance(mapping, dict):
        raise SourceError(where_of(mapping), f"{prefix}expected a mapping, found {_describe(mapping)}")
    if key not in mapping:
        if default is _REQUIRED:
            known = ", ".join(repr(k) for k in mapping) or "none"
            raise SourceError(where_of(mapping), f"{prefix}missing key {key!r} (keys found: {known})")
        return default
    value = mapping[key]
    where = mapping.where_of(key) if isinstance(mapping, MarkedDict) else UNKNOWN
    ok = isinstance(value, kind) and not (kind in (int, float) and isinstance(value, bool))
    if kind is float and isinstance(value, int) and not isinstance(value, bool):
        value, ok = float(value), True
    if not ok:
        raise SourceError(where, f"{prefix}key {key!r}: expected {_TYPE_NAMES.get(kind, kind.__name__)}, found {_describe(value)}")
    return value


def vector(mapping: Any, key: str, length: int, default: Any = _REQUIRED, context: str = "") -> Any:
    """Read a list of ``length`` numbers as a float array."""
    value = field(mapping, key, list, default, context)
    if value is default and default is not _REQUIRED:
        return default
    prefix = f"{context}: " if context else ""
    where = mapping.where_of(key) if isinstance(mapping, MarkedDict) else UNKNOWN
    numbers = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
    if len(value) != length or not numbers:
        found = ", ".join(_describe(v) for v in value)
        raise SourceError(where, f"{prefix}key {key!r}: expected a list of {length} numbers, found [{found}]")
    import numpy as np

    return np.asarray(value, dtype=np.float64)


def reject_unknown_keys(mapping: Any, allowed: set[str] | tuple[str, ...], context: str = "") -> None:
    """Refuse keys outside ``allowed``, suggesting the closest known one (a typo must not be ignored)."""
    import difflib

    prefix = f"{context}: " if context else ""
    for key in mapping:
        if key not in allowed:
            close = difflib.get_close_matches(str(key), list(allowed), n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else f" (known keys: {', '.join(sorted(allowed))})"
            where = mapping.where_of(key) if isinstance(mapping, MarkedDict) else UNKNOWN
            raise SourceError(where, f"{prefix}unknown key {key!r}{hint}")
