"""YAML loading that remembers where each value came from, for errors that say file:line:column.

``load(path)`` returns plain-looking data in which every mapping is a :class:`MarkedDict` and every
list a :class:`MarkedList`; both carry ``.where`` (the node's own position) and ``where_of(key)`` (the
position of one key's value or one item). Scalars are ordinary Python values.

Every input file is read through :func:`read_bytes` / :func:`read_text`: regular files only (a symlink
to ``/dev/zero`` or a directory is refused, not read), at most :data:`MAX_FILE_BYTES`, UTF-8 checked
with the position of the first bad byte. A document may hold at most :data:`MAX_NODES` values once its
aliases are expanded and nest at most :data:`MAX_DEPTH` deep, so a few lines of aliases (a "billion
laughs") fail at once instead of expanding for minutes. Numbers YAML 1.1 reads as strings (``2e-2``,
``1E5``, ``1.5e3``) read as numbers, as in YAML 1.2.
"""

from __future__ import annotations

import os
import re
import stat
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

#: The largest input file read (task, tree, scene, task table, calibration, faults files).
MAX_FILE_BYTES = 16 * 1024 * 1024
#: Values in one YAML document once aliases are expanded (line3's task table holds about 300).
MAX_NODES = 200_000
#: How deep mappings and lists may nest in one YAML document.
MAX_DEPTH = 64


@dataclass(frozen=True)
class Where:
    """A position in a source file; prints as ``file:line:column`` (1-based)."""

    file: str
    line: int
    column: int

    def __str__(self) -> str:
        if self.line <= 0:  # the file as a whole (unreadable, too large) or the command line
            return self.file
        return f"{self.file}:{self.line}:{self.column}"


UNKNOWN = Where("<unknown>", 0, 0)


class _Loader(getattr(yaml, "CSafeLoader", yaml.SafeLoader)):  # type: ignore[misc]
    """libyaml's parser when PyYAML has it (several times faster; it keeps line and column marks)."""


# YAML 1.2 floats that YAML 1.1 resolves as strings: an exponent without a dot or without a sign
# (2e-2, 1E5, 1.5e3).
_FLOAT_1_2 = re.compile(r"^[-+]?([0-9]+(\.[0-9]*)?|\.[0-9]+)[eE][-+]?[0-9]+$")
_Loader.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT_1_2, list("-+0123456789."))
_LOADER = _Loader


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


def _check_size(file: str, root: yaml.Node) -> None:
    """Refuse a document that expands to more than MAX_NODES values, nests deeper than MAX_DEPTH, or
    refers to itself through an alias (each node counted once: linear in the document's size)."""
    measured: dict[int, tuple[int, int]] = {}  # node id -> (values below it once expanded, height)
    active: set[int] = set()

    def measure(node: yaml.Node, depth: int) -> tuple[int, int]:
        if isinstance(node, yaml.ScalarNode):
            return 1, 0
        key = id(node)
        if key in measured:
            size, height = measured[key]
        elif key in active:
            raise SourceError(_mark(file, node), "expected a document without recursive aliases, found an "
                              "alias inside the node it names")
        else:
            if depth >= MAX_DEPTH:
                raise SourceError(_mark(file, node), f"expected mappings and lists nested at most {MAX_DEPTH} "
                                  "deep, found deeper")
            active.add(key)
            size, height = 1, 0
            children = (n for pair in node.value for n in pair) if isinstance(node, yaml.MappingNode) else node.value
            for child in children:
                child_size, child_height = measure(child, depth + 1)
                size += child_size
                height = max(height, child_height + 1)
                if size > MAX_NODES:
                    raise SourceError(_mark(file, node), f"expected at most {MAX_NODES} values once aliases are "
                                      "expanded, found more (an alias bomb?)")
            active.discard(key)
            measured[key] = size, height
        if depth + height > MAX_DEPTH:
            raise SourceError(_mark(file, node), f"expected mappings and lists nested at most {MAX_DEPTH} deep, "
                              "found deeper")
        return size, height

    measure(root, 0)


def plain(value: Any) -> Any:
    """Loaded YAML as plain dicts and lists (no positions; scalars as loaded)."""
    if isinstance(value, dict):
        return {k: plain(v) for k, v in value.items()}
    if isinstance(value, list):
        return [plain(v) for v in value]
    return value


class WrittenInt(int):
    """An integer whose unquoted YAML text reads otherwise: ``040711`` (YAML 1.1 reads a leading 0 as
    octal: 16841), ``1_000``, ``0x1F``. ``written`` keeps the text, so a message can say to quote it."""

    written: str

    def __new__(cls, value: int, written: str = "") -> WrittenInt:
        number = super().__new__(cls, value)
        number.written = written
        return number


def unquoted_number_note(value: Any) -> str | None:
    """For an integer read from an unquoted scalar (a code or a name written as digits): how to keep it as
    text, e.g. ``the unquoted 040711 reads as the octal number 16841: write it in quotes: '040711'``."""
    if isinstance(value, bool) or not isinstance(value, int):
        return None
    written = getattr(value, "written", "") or str(value)
    if written.lstrip("+-").startswith("0") and written.strip("+-") != "0" and written.isdigit():
        return f"the unquoted {written} reads as the octal number {int(value)}: write it in quotes: '{written}'"
    return f"write it in quotes: '{written}'"


def _scalar(file: str, node: yaml.Node, constructor: yaml.constructor.SafeConstructor) -> Any:
    """A scalar's value; a tag or value YAML cannot construct (a 5000-digit integer, a bad date, an
    unknown tag) is a SourceError at its position. An unquoted integer whose text is not its value
    (``040711`` is octal 16841) is a :class:`WrittenInt` that remembers the text."""
    try:
        value = constructor.construct_object(node, deep=True)
    except (yaml.YAMLError, ValueError, TypeError, OverflowError) as error:
        problem = getattr(error, "problem", None) or str(error)
        raise SourceError(_mark(file, node), f"cannot read this value: {problem}") from None
    if type(value) is int and not node.style and str(node.value).strip() != str(value):  # plain: libyaml says ""
        return WrittenInt(value, str(node.value).strip())
    return value


def _convert(file: str, node: yaml.Node, constructor: yaml.constructor.SafeConstructor) -> Any:
    if isinstance(node, yaml.MappingNode):
        out = MarkedDict()
        out.where = _mark(file, node)
        marks = {}
        for key_node, value_node in node.value:
            if not isinstance(key_node, yaml.ScalarNode):
                raise SourceError(_mark(file, key_node), "expected a plain key (a name or a number), "
                                  "found a mapping or a list")
            key = _scalar(file, key_node, constructor)
            if isinstance(key, (list, dict, set)):
                raise SourceError(_mark(file, key_node), f"expected a plain key, found {_describe(key)}")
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
    return _scalar(file, node, constructor)


def loads(text: str, file: str = "<string>") -> Any:
    """Parse YAML text, keeping positions; a syntax error, an oversized document or a value YAML
    cannot construct becomes a :class:`SourceError`."""
    if len(text) > MAX_FILE_BYTES:
        raise SourceError(Where(file, 0, 0), f"expected at most {MAX_FILE_BYTES // 2**20} MB of YAML, "
                          f"found {len(text) / 2**20:.0f} MB")
    try:
        node = yaml.compose(text, Loader=_LOADER)
    except yaml.MarkedYAMLError as error:
        mark = error.problem_mark or error.context_mark
        where = Where(file, mark.line + 1, mark.column + 1) if mark else Where(file, 0, 0)
        raise SourceError(where, f"invalid YAML: {error.problem or error}") from None
    except yaml.reader.ReaderError as error:  # a control character: its position is a character index
        line = text.count("\n", 0, error.position) + 1
        column = error.position - (text.rfind("\n", 0, error.position) + 1) + 1
        raise SourceError(Where(file, line, column), f"invalid YAML: character {error.character!r} is not allowed "
                          "(a control character)") from None
    except (yaml.YAMLError, ValueError, RecursionError) as error:
        raise SourceError(Where(file, 0, 0), f"invalid YAML: {error}") from None
    if node is None:
        return None
    _check_size(file, node)
    constructor = yaml.SafeLoader("")
    return _convert(file, node, constructor)


def read_bytes(path: str | Path, limit: int = MAX_FILE_BYTES) -> bytes:
    """A regular file's bytes, at most ``limit`` of them.

    Raises:
        SourceError: the file is missing, unreadable, a directory, a device (``/dev/zero``), a pipe,
            or larger than ``limit``; the message names the file.
    """
    path = Path(path)
    where = Where(str(path), 0, 0)
    try:
        with open(path, "rb") as handle:
            info = os.fstat(handle.fileno())
            if not stat.S_ISREG(info.st_mode):
                kind = "a directory" if stat.S_ISDIR(info.st_mode) else "a device or a pipe (not a regular file)"
                raise SourceError(where, f"expected a file, found {kind}")
            data = handle.read(limit + 1)
    except IsADirectoryError:
        raise SourceError(where, "expected a file, found a directory") from None
    except OSError as error:
        raise SourceError(where, f"cannot read file: {error.strerror or error}") from None
    if len(data) > limit:
        raise SourceError(where, f"expected a file of at most {limit / 2**20:g} MB, found a larger one")
    return data


def decode_utf8(data: bytes, file: str) -> str:
    """``data`` as text; bytes that are not UTF-8 are a SourceError at their line and column."""
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as error:
        line = data.count(b"\n", 0, error.start) + 1
        column = error.start - (data.rfind(b"\n", 0, error.start) + 1) + 1
        raise SourceError(Where(file, line, column), f"expected UTF-8 text, found byte 0x{data[error.start]:02x}") from None


def read_text(path: str | Path, limit: int = MAX_FILE_BYTES) -> str:
    """A regular file's text (UTF-8, at most ``limit`` bytes); see :func:`read_bytes`."""
    return decode_utf8(read_bytes(path, limit), str(path))


def load(path: str | Path) -> Any:
    """Read (bounded, UTF-8 checked) and parse a YAML file, keeping positions."""
    return loads(read_text(path), str(Path(path)))


def finite_float(value: Any) -> float | None:
    """``value`` as a finite float, or None (NaN, infinity, an integer too large for a float)."""
    try:
        number = float(value)
    except (OverflowError, TypeError, ValueError):
        return None
    return number if number == number and abs(number) != float("inf") else None


def _finite(value: Any) -> bool:
    return isinstance(value, int) and abs(value) < 2**1023 or finite_float(value) is not None


_REQUIRED = object()
_TYPE_NAMES = {bool: "a boolean", int: "an integer", float: "a number", str: "a string", dict: "a mapping", list: "a list"}


def _describe(value: Any) -> str:
    if isinstance(value, bool):
        return f"boolean {value}"
    if isinstance(value, (int, float)):
        text = str(value)
        text = f"number {text if len(text) <= 40 else text[:20] + '...(' + str(len(text)) + ' digits)'}"
        written = getattr(value, "written", None)
        return f"{text} ({unquoted_number_note(value)})" if written else text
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
        value, ok = finite_float(value), True
    if ok and kind in (int, float) and (value is None or not _finite(value)):
        raise SourceError(where, f"{prefix}key {key!r}: expected a finite number, found {_describe(mapping[key])}")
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
    numbers = all(isinstance(v, (int, float)) and not isinstance(v, bool) and _finite(v) for v in value)
    if len(value) != length or not numbers:
        found = ", ".join(_describe(v) for v in value)
        raise SourceError(where, f"{prefix}key {key!r}: expected a list of {length} numbers, found [{found}]")
    import numpy as np

    return np.asarray(value, dtype=np.float64)


def reject_unknown_keys(mapping: Any, allowed: set[str] | tuple[str, ...], context: str = "") -> None:
    """Refuse keys outside ``allowed``, suggesting the closest known one (a typo must not be ignored)."""
    import difflib

    prefix = f"{context}: " if context else ""
    if not isinstance(mapping, dict):
        raise SourceError(where_of(mapping), f"{prefix}expected a mapping, found {_describe(mapping)}")
    for key in mapping:
        if key not in allowed:
            close = difflib.get_close_matches(str(key), list(allowed), n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else f" (known keys: {', '.join(sorted(allowed))})"
            where = mapping.where_of(key) if isinstance(mapping, MarkedDict) else UNKNOWN
            raise SourceError(where, f"{prefix}unknown key {key!r}{hint}")
