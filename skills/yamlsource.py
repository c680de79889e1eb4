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
        node = yaml.compose(text, Loader=yaml.SafeLoader)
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
