"""Comparing journal values: strings and structure exactly, floating-point numbers within a tolerance.

A replay re-executes the tree's own arithmetic (eq. 4, slerp steps, path checks) on recorded
observations. numpy and OpenBLAS pick CPU-specific kernels (SIMD width, fused multiply-add, summation
order), so the same code on another machine gives results that differ in the last bits: a replay
that compared bits would call that a divergence. Two floats ``a`` and ``b`` match when

    |a - b| <= abs + rel * max(|a|, |b|)

(NaN matches NaN, an infinity only the same infinity). The default, ``rel = 1e-9`` and ``abs = 1e-9``
(millimetres and radians, the journal's units), is some seven orders of magnitude above the last-bit
differences between machines (about 1e-16 relative) and as many below anything a leaf decides on
(0.1 deg = 1.7e-3 rad, 0.2 mm). Integers, booleans, strings, ``None`` and the shape of lists and
mappings compare exactly; so does the type of a value (``1`` is not ``1.0``). ``Tolerance.exact()``
compares bits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Tolerance:
    """How far apart two floats may be and still match.

    Attributes:
        rel: relative tolerance (of the larger magnitude).
        abs: absolute tolerance, in the value's own unit (mm, rad, s).
    """

    rel: float = 1e-9
    abs: float = 1e-9

    def __post_init__(self) -> None:
        for name in ("rel", "abs"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                msg = f"tolerance {name} must be a finite number >= 0, got {value!r}"
                raise ValueError(msg)

    @classmethod
    def exact(cls) -> Tolerance:
        """Bit-for-bit comparison."""
        return cls(0.0, 0.0)

    @property
    def is_exact(self) -> bool:
        return self.rel == 0.0 and self.abs == 0.0

    def floats_match(self, a: float, b: float) -> bool:
        if a == b:
            return True
        if math.isnan(a) or math.isnan(b):
            return math.isnan(a) and math.isnan(b)
        if math.isinf(a) or math.isinf(b):
            return False
        return abs(a - b) <= self.abs + self.rel * max(abs(a), abs(b))

    def describe(self) -> str:
        return "exact" if self.is_exact else f"rel {self.rel:g}, abs {self.abs:g}"


DEFAULT = Tolerance()


@dataclass(frozen=True)
class Difference:
    """Where two encoded values first differ.

    Attributes:
        where: the path of the differing element inside the compared value, e.g. ``[0][1][3]`` (the
            element of a pose matrix), ``.centre_px[1]`` (a dataclass field), ``''`` for the value itself.
        recorded, replayed: both elements in full (``repr`` of a float keeps every digit).
        distance: ``|recorded - replayed|`` for two floats, else None.
    """

    where: str
    recorded: Any
    replayed: Any
    distance: float | None = None

    def describe(self, tolerance: Tolerance = DEFAULT) -> str:
        text = f"at {self.where or '(the value itself)'}: recorded {_full(self.recorded)}, replayed {_full(self.replayed)}"
        if self.distance is not None and math.isfinite(self.distance):
            scale = max(abs(self.recorded), abs(self.replayed))
            relative = f", relative {self.distance / scale:.3g}" if scale > 0 else ""
            text += f" (apart by {self.distance:.3g}{relative}; tolerance {tolerance.describe()})"
        return text


def _full(value: Any) -> str:
    if isinstance(value, float):
        return repr(value)
    text = repr(value)
    return text if len(text) <= 400 else text[:397] + "..."


def first_difference(recorded: Any, replayed: Any, tolerance: Tolerance = DEFAULT, where: str = "") -> Difference | None:
    """The first place where two encoded journal values differ beyond ``tolerance``, or None.

    Encoded numpy arrays, tuples and maps are walked by element index, dataclasses by field name, so
    ``where`` reads like an index into the decoded value.
    """
    kind_a, kind_b = type(recorded), type(replayed)
    if kind_a is float and kind_b is float:
        if tolerance.floats_match(recorded, replayed):
            return None
        distance = abs(recorded - replayed) if not (math.isnan(recorded) or math.isnan(replayed)) else None
        return Difference(where, recorded, replayed, distance)
    if kind_a is not kind_b:
        return Difference(where, recorded, replayed)
    if kind_a is list:
        if len(recorded) != len(replayed):
            return Difference(f"{where} (length)", len(recorded), len(replayed))
        for index, (a, b) in enumerate(zip(recorded, replayed)):
            found = first_difference(a, b, tolerance, f"{where}[{index}]")
            if found is not None:
                return found
        return None
    if kind_a is dict:
        return _dict_difference(recorded, replayed, tolerance, where)
    return None if recorded == replayed else Difference(where, recorded, replayed)


def _dict_difference(a: dict, b: dict, tolerance: Tolerance, where: str) -> Difference | None:
    tag = a.get("$")
    if tag != b.get("$"):
        return Difference(f"{where} (type)", tag or "mapping", b.get("$") or "mapping")
    if tag is None:
        return _fields_difference(a, b, tolerance, where)
    for key in sorted((set(a) | set(b)) - {"$", "v"}):  # dtype, shape, type: exactly
        if a.get(key) != b.get(key):
            return Difference(f"{where} ({key})", a.get(key), b.get(key))
    if tag == "dc" and type(a.get("v")) is dict and type(b.get("v")) is dict:
        return _fields_difference(a["v"], b["v"], tolerance, where)
    if tag in _WRAPPERS:  # the tag holds no data: index straight into the decoded value
        return first_difference(a.get("v"), b.get("v"), tolerance, where)
    return None if a == b else Difference(where, a, b)  # paths, bytes, proxies, opaque values: exactly


#: Tags of :func:`executive.journal.encode` whose ``v`` is the value's content (arrays, scalars, containers).
_WRAPPERS = frozenset({"nd", "np", "tuple", "map", "set", "frozenset", "enum"})


def _fields_difference(a: dict, b: dict, tolerance: Tolerance, where: str) -> Difference | None:
    if a.keys() != b.keys():
        missing = sorted(set(a) - set(b))
        extra = sorted(set(b) - set(a))
        return Difference(f"{where} (fields)", f"has {missing}" if missing else sorted(a),
                          f"has {extra}" if extra else sorted(b))
    for key in a:
        found = first_difference(a[key], b[key], tolerance, f"{where}.{key}")
        if found is not None:
            return found
    return None


def values_match(recorded: Any, replayed: Any, tolerance: Tolerance = DEFAULT) -> bool:
    """Whether two encoded values match within ``tolerance``."""
    return first_difference(recorded, replayed, tolerance) is None
