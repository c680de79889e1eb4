"""The keys of a file format, declared once: the loader refuses any other key, the reference lists them.

A loader that reads its keys one by one keeps a tuple of :class:`Key` beside it::

    HOLE_KEYS = (
        Key("position_mm", "[x, y, z] numbers", "the hole's centre", unit="mm", range_text="each within 10000"),
        Key("spin_deg", "number", "the hole frame's turn about its axis", unit="deg", default=0.0,
            range_text="[-360, 360]"),
    )
    reject_unknown_keys(hole, names(HOLE_KEYS), "station hole")

``docs/generate_reference.py`` builds the reference tables from the same tuples, so a key the loader
takes is a key the reference shows.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any


class _Required:
    """Marks a key without a default: the file must give it."""

    def __repr__(self) -> str:
        return "required"


REQUIRED: Any = _Required()


@dataclass(frozen=True)
class Key:
    """One key of a file: its name, its type as a reader writes it, what it means, its unit, default
    (or :data:`REQUIRED`) and the values it may take (``range_text``, empty when the type says it all)."""

    name: str
    type: str
    meaning: str
    unit: str = ""
    default: Any = REQUIRED
    range_text: str = ""

    @property
    def required(self) -> bool:
        return self.default is REQUIRED


def names(keys: Iterable[Key]) -> tuple[str, ...]:
    """The key names of a declaration, in its order."""
    return tuple(key.name for key in keys)
