"""``{name}`` substitutions in tree files.

A string that is exactly one placeholder (``"{theta_deg}"``) becomes the value itself, with its type;
inside longer strings values are formatted (``"station/{code}/waypoints"``). ``{item.field}`` reads a
field of a mapping (or an attribute). ``{{`` and ``}}`` are literal braces. Lists and mappings are
substituted item by item (mapping keys are left alone).
"""

from __future__ import annotations

import re
from collections.abc import Iterator, Mapping
from typing import Any

from executive.trees.problems import suggest

_NAME = r"[A-Za-z_][A-Za-z0-9_]*(?:\.[A-Za-z0-9_]+)*"
_WHOLE = re.compile(r"\{(" + _NAME + r")\}")
_TOKEN = re.compile(r"\{\{|\}\}|\{([^{}]*)\}|[{}]")
_VALID = re.compile(_NAME)


class SubstitutionError(ValueError):
    """A bad placeholder: what was expected, what was found, the closest known name."""

    def __init__(self, expected: str, found: str, suggestion: str | None = None) -> None:
        self.expected = expected
        self.found = found
        self.suggestion = suggestion
        super().__init__(f"expected {expected}, found {found}")


def lookup(name: str, scope: Mapping[str, Any]) -> Any:
    """The value of ``name`` or ``name.field.field`` in ``scope``."""
    head, *fields = name.split(".")
    if head not in scope:
        names = ", ".join(sorted(scope)) or "(none)"
        raise SubstitutionError(f"a name in scope ({names})", "{" + name + "}", suggest(head, scope))
    value = scope[head]
    for field in fields:
        if isinstance(value, Mapping):
            if field not in value:
                keys = ", ".join(sorted(map(str, value))) or "(none)"
                raise SubstitutionError(f"a field of {head} ({keys})", "{" + name + "}",
                                        suggest(field, map(str, value)))
            value = value[field]
        elif hasattr(value, field) and not field.startswith("_"):
            value = getattr(value, field)
        else:
            raise SubstitutionError(f"a field of {head}", "{" + name + "}")
    return value


def placeholder_name(value: Any) -> str | None:
    """The name of a value that is exactly one placeholder (``"{theta_deg}"`` -> ``theta_deg``), else None."""
    match = _WHOLE.fullmatch(value) if isinstance(value, str) else None
    return match.group(1) if match else None


def placeholder_names(value: Any) -> Iterator[str]:
    """The name (before any ``.field``) of every placeholder in ``value``, its lists and mappings."""
    if isinstance(value, str):
        for match in _TOKEN.finditer(value):
            inner = match.group(1)
            if inner is not None and _VALID.fullmatch(inner.strip()):
                yield inner.strip().split(".")[0]
    elif isinstance(value, Mapping):
        for item in value.values():
            yield from placeholder_names(item)
    elif isinstance(value, (list, tuple)):
        for item in value:
            yield from placeholder_names(item)


def substitute(value: Any, scope: Mapping[str, Any]) -> Any:
    """``value`` with every placeholder replaced; containers come back as plain lists and dicts.

    Raises:
        SubstitutionError: unknown name or field, or an unbalanced brace.
    """
    if isinstance(value, str):
        return _substitute_string(value, scope)
    if isinstance(value, Mapping):
        return {key: substitute(item, scope) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [substitute(item, scope) for item in value]
    return value


def _substitute_string(text: str, scope: Mapping[str, Any]) -> Any:
    if "{" not in text and "}" not in text:
        return text
    whole = _WHOLE.fullmatch(text)
    if whole:
        return lookup(whole.group(1), scope)
    out = []
    position = 0
    for match in _TOKEN.finditer(text):
        out.append(text[position:match.start()])
        token = match.group(0)
        if token in ("{{", "}}"):
            out.append(token[0])
        elif match.group(1) is not None and _VALID.fullmatch(match.group(1).strip()):
            out.append(str(lookup(match.group(1).strip(), scope)))
        elif match.group(1) is not None:
            raise SubstitutionError("{name} or {name.field}", repr(token))
        else:
            raise SubstitutionError("balanced braces ({{ and }} for literal ones)", repr(text))
        position = match.end()
    out.append(text[position:])
    return "".join(out)
