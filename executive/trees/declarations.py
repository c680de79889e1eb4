"""What a leaf declares on its class: parameters (:class:`Param`) and blackboard ports (:class:`Read`,
:class:`Write`). The tree loader checks YAML against these before anything moves."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any


class _Required:
    """Marks a parameter without a default: the tree must give it."""

    def __repr__(self) -> str:
        return "REQUIRED"


REQUIRED: Any = _Required()

_TYPE_NAMES = {bool: "boolean", int: "integer", float: "number", str: "string", list: "list",
               dict: "mapping", object: "any value"}


def type_name(kind: type | tuple[type, ...]) -> str:
    """A reader's name for a Python type, or 'a or b' for a tuple of types."""
    if isinstance(kind, tuple):
        return " or ".join(type_name(k) for k in kind)
    return _TYPE_NAMES.get(kind, kind.__name__)


def _bound(value: float) -> str:
    """A bound as written in a file: ``1000000`` rather than ``1e+06``, ``0.1`` rather than ``0.100``."""
    if isinstance(value, int) or float(value).is_integer() and abs(value) < 1e16:
        return str(int(value))
    return f"{value:g}"


def _finite_number(value: Any) -> bool:
    """A number a float can hold exactly enough: not NaN, not infinite, not a 400-digit integer."""
    try:
        return math.isfinite(float(value))
    except OverflowError:
        return False


def coerce(kind: type | tuple[type, ...], value: Any) -> tuple[bool, Any]:
    """Check ``value`` against ``kind``; ints pass as floats, booleans never pass as numbers, and a
    number must be finite (NaN, infinity and integers beyond a float's range never pass).

    Returns:
        ``(ok, value)`` with the value converted (float for ``float``, plain list/dict for containers).
    """
    kinds = kind if isinstance(kind, tuple) else (kind,)
    for one in kinds:
        if one is object:
            return True, value
        if one is bool and isinstance(value, bool):
            return True, value
        if one is int and isinstance(value, int) and not isinstance(value, bool) and _finite_number(value):
            return True, value
        if one is float and isinstance(value, (int, float)) and not isinstance(value, bool) and _finite_number(value):
            return True, float(value)
        if one is str and isinstance(value, str):
            return True, value
        if one is list and isinstance(value, (list, tuple)):
            return True, list(value)
        if one is dict and isinstance(value, dict):
            return True, dict(value)
        if one not in (bool, int, float, str, list, dict) and isinstance(value, one):
            return True, value
    return False, value


@dataclass(frozen=True)
class Param:
    """A leaf (or option, or task) parameter: name, type, default (or :data:`REQUIRED`), unit, description.

    ``choices`` restricts the value to a set; ``minimum`` and ``maximum`` are inclusive bounds for
    numbers and ``above`` an exclusive lower bound (a threshold that must be > 0): every number a
    leaf takes has a physically sensible range, shown by ``run-tree --skills``. ``validate`` returns
    an 'expected ...' text when a value is wrong in a way types and bounds cannot say. ``output``
    marks a file the leaf writes, relative to the task file (checked before anything moves).
    """

    name: str
    type: type | tuple[type, ...]
    default: Any = REQUIRED
    unit: str = ""
    description: str = ""
    choices: tuple | None = None
    minimum: float | None = None
    validate: Callable[[Any], str | None] | None = None
    maximum: float | None = None
    above: float | None = None
    #: a file the leaf writes (relative to the task file): checked writable before the run starts
    output: bool = False

    @property
    def required(self) -> bool:
        return self.default is REQUIRED

    def range_text(self) -> str:
        """The bounds as a reader writes them: ``> 0``, ``>= 1``, ``in [0, 60]``, ``in (0, 10]``."""
        low = (f"({_bound(self.above)}" if self.above is not None else
               f"[{_bound(self.minimum)}" if self.minimum is not None else None)
        if low is not None and self.maximum is not None:
            return f"in {low}, {_bound(self.maximum)}]"
        if low is not None:
            return f"> {_bound(self.above)}" if self.above is not None else f">= {_bound(self.minimum)}"
        return f"<= {_bound(self.maximum)}" if self.maximum is not None else ""

    def expected(self) -> str:
        """What a good value looks like, for error messages."""
        if self.choices is not None:
            return "one of " + ", ".join(repr(c) for c in self.choices)
        text = type_name(self.type)
        if self.unit:
            text += f" ({self.unit})"
        bounds = self.range_text()
        return f"{text} {bounds}" if bounds else text

    def out_of_range(self, value: Any) -> bool:
        """True when ``value`` has the right type but lies outside the declared bounds."""
        ok, converted = coerce(self.type, value)
        return ok and self.choices is None and isinstance(converted, (int, float)) and not self.in_range(converted)

    def range_expected(self) -> str:
        """The bounds as ``MIN-MAX unit`` for an out-of-range message: ``0-100 mm (more than 0)``."""
        unit = f" {self.unit}" if self.unit else ""
        low = self.above if self.above is not None else self.minimum
        if low is not None and self.maximum is not None:
            text = f"{_bound(low)}-{_bound(self.maximum)}{unit}"
        elif self.maximum is not None:
            return f"at most {_bound(self.maximum)}{unit}"
        elif low is not None:
            return f"{'more than' if self.above is not None else 'at least'} {_bound(low)}{unit}"
        else:
            return self.expected()
        return f"{text} (more than {_bound(self.above)})" if self.above is not None else text

    def in_range(self, value: Any) -> bool:
        """True when a number lies within the declared bounds (anything else passes)."""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return True
        if self.minimum is not None and value < self.minimum:
            return False
        if self.above is not None and not value > self.above:
            return False
        return not (self.maximum is not None and value > self.maximum)

    def check(self, value: Any) -> tuple[str | None, Any]:
        """Validate and convert a value.

        Returns:
            ``(None, converted)`` when good, else ``(expected_text, value)``.
        """
        ok, converted = coerce(self.type, value)
        if not ok:
            return self.expected(), value
        if self.choices is not None and converted not in self.choices:
            return self.expected(), value
        if not self.in_range(converted):
            return self.expected(), value
        if self.validate is not None:
            try:
                problem = self.validate(converted)
            except (TypeError, ValueError, ArithmeticError, KeyError, IndexError):  # a validator's own blind spot
                problem = self.expected()
            if problem:
                return problem, value
        return None, converted


@dataclass(frozen=True)
class Read:
    """A blackboard key the leaf reads, through ``port``; ``default_key`` unless remapped in YAML.

    ``default_key=None`` means the tree must map the port. ``optional=True`` reads may be absent
    (the loader does not require a writer).
    """

    port: str
    default_key: str | None
    doc: str = ""
    optional: bool = False


@dataclass(frozen=True)
class Write:
    """A blackboard key the leaf writes (and may read back), through ``port``."""

    port: str
    default_key: str | None
    doc: str = ""


def normalise_key(key: str) -> str:
    """A blackboard key in py_trees' absolute form (``/station/020812/waypoints``).

    Raises:
        ValueError: when the key is empty, has spaces or dots (py_trees reads dots as attributes),
            or still holds ``{`` / ``}``.
    """
    if not isinstance(key, str) or not key.strip("/"):
        msg = f"expected a blackboard key such as 'station/020812/waypoints', found {key!r}"
        raise ValueError(msg)
    bad = [c for c in key if c.isspace() or c in ".{}"]
    if bad:
        msg = f"expected a blackboard key without spaces, dots or braces, found {key!r}"
        raise ValueError(msg)
    return "/" + key.strip("/")
