"""The target catalogue: each coded target's dots as an instrument measured them (a photogrammetry or
CMM report), one file per code, format ``target/1``, in one folder (a task's ``target_catalogue: DIR``)::

    # DIR/020812.yaml
    format: target/1
    code: '020812'
    dot_diameter_mm: 5.0
    dots:  # Q_mm: X, Y, Z in the target frame {M}, in DOT_NAMES order (as the task table)
      - {name: O,     Q_mm: [0.0021, -0.0034, 0.0009]}
      - {name: C,     Q_mm: [15.5012, 15.4987, -0.0011]}
      ...
      - {name: code3, Q_mm: [...]}
    instrument: 'photogrammetry, V-STARS'   # optional provenance
    measured: '2025-01-01'                  # optional

Teaching on a real cell takes a target's measured dots and dot diameter from here (the simulated cell
takes them from its own instrument). Errors on load name the file, line and column, the key, what was
expected and what was found.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from skills.keys import Key, names
from skills.vision.calibration_file import (
    MAX_MAGNITUDE, check_format, field_of, number, quote, require_mapping,
)
from skills.vision.targets import DOT_NAMES, parse_code
from skills.vision.task_table import read_dots
from skills.yamlsource import SourceError, Where, load

FORMAT = "target/1"
#: The keys of a target file; the loader refuses any other.
TARGET_KEYS = (
    Key("format", "text", "the file's format", range_text=FORMAT),
    Key("code", "text", "the target's code, six digits in quotes", range_text="a valid code, the file's own name"),
    Key("dot_diameter_mm", "number", "the dots' diameter as measured", unit="mm", range_text="> 0"),
    Key("dots", "list of 8 dots", "the measured dots", range_text=", ".join(DOT_NAMES) + ", in this order"),
    Key("instrument", "text", "what measured the dots (provenance)", default=""),
    Key("measured", "text", "when they were measured", default=""),
)
#: One item of ``dots``.
DOT_KEYS = (
    Key("name", "text", "the dot's name", range_text="the next of " + ", ".join(DOT_NAMES)),
    Key("Q_mm", "[X, Y, Z] numbers", "the dot in the target frame {M}", unit="mm", range_text=f"each within +-{MAX_MAGNITUDE:g}"),
)
_KEYS = names(TARGET_KEYS)
DECIMALS = 4  # mm: an instrument measures dots to a few micrometres


@dataclass(frozen=True)
class MeasuredTarget:
    """One target of the catalogue: its code, dot diameter and measured dots (8, 3) in DOT_NAMES order."""

    code: str
    dot_diameter_mm: float
    dots_mm: np.ndarray = field(repr=False)
    instrument: str = ""
    measured: str = ""
    source: str = ""  # the file it was read from

    def __post_init__(self) -> None:
        parse_code(self.code)
        dots = np.asarray(self.dots_mm, dtype=np.float64)
        if dots.shape != (len(DOT_NAMES), 3) or not np.all(np.isfinite(dots)):
            msg = f"target {self.code}: expected {len(DOT_NAMES)} finite dots (8, 3), found shape {dots.shape}"
            raise ValueError(msg)
        if not self.dot_diameter_mm > 0:
            msg = f"target {self.code}: expected a positive dot diameter, found {self.dot_diameter_mm!r}"
            raise ValueError(msg)
        object.__setattr__(self, "dots_mm", dots)


@dataclass(frozen=True)
class TargetCatalogue:
    """Every target of a catalogue folder, by code."""

    directory: Path
    targets: dict[str, MeasuredTarget]

    @property
    def codes(self) -> tuple[str, ...]:
        return tuple(sorted(self.targets))

    def target(self, code: str) -> MeasuredTarget:
        """The target ``code``; a KeyError naming the file it expected when there is none."""
        try:
            return self.targets[code]
        except KeyError:
            msg = (f"target catalogue {self.directory}: no target {code} (expected the file {self.directory / (code + '.yaml')}); "
                   f"it holds {', '.join(self.codes) or 'none'}")
            raise KeyError(msg) from None


def load_target(path: str | Path) -> MeasuredTarget:
    """Read and validate one ``target/1`` file; its code must be its file name's.

    Raises:
        SourceError: ``file:line:column: key 'dots[3].Q_mm': expected 3 numbers, found ...``.
    """
    path = Path(path)
    root = require_mapping(load(path), "", Where(str(path), 1, 1))
    check_format(root, FORMAT)
    for key in root:
        if key not in _KEYS:
            raise SourceError(root.where_of(key), f"key {key!r}: expected one of {', '.join(_KEYS)}, found an unknown key")
    code = field_of(root, "code")
    if isinstance(code, int) and not isinstance(code, bool):
        raise SourceError(root.where_of("code"), f"key 'code': expected six digits in quotes such as '020812', found the number {code}")
    try:
        parse_code(str(code))
    except ValueError as error:
        raise SourceError(root.where_of("code"), f"key 'code': {error}") from None
    if str(code) != path.stem:
        raise SourceError(root.where_of("code"), f"key 'code': expected {path.stem!r} (the file is named after its target), "
                          f"found {str(code)!r}")
    diameter, Q, _ = read_dots(root)
    provenance = {}
    for key in ("instrument", "measured"):
        value = root.get(key, "")
        if value is not None and not isinstance(value, str):
            raise SourceError(root.where_of(key), f"key {key!r}: expected text in quotes, found {value!r}")
        provenance[key] = value or ""
    return MeasuredTarget(str(code), diameter, np.array(Q), source=str(path), **provenance)


def load_catalogue(directory: str | Path) -> TargetCatalogue:
    """Every ``CODE.yaml`` in ``directory`` (other files are not read).

    Raises:
        SourceError: a bad file (file:line:column), or a directory that is not there.
    """
    directory = Path(directory)
    if not directory.is_dir():
        raise SourceError(Where(str(directory), 0, 0), "expected a folder of target files (CODE.yaml), found "
                          + ("a file" if directory.exists() else "nothing"))
    targets = {}
    for path in sorted(directory.glob("*.yaml")):
        target = load_target(path)
        targets[target.code] = target
    return TargetCatalogue(directory, targets)


def save_target(path: str | Path, target: MeasuredTarget) -> None:
    """Write ``target`` as a ``target/1`` file (dots with fixed decimals, columns aligned)."""
    cells = [[f"{float(v):.{DECIMALS}f}" for v in row] for row in target.dots_mm]
    widths = [max(len(r[j]) for r in cells) for j in range(3)]
    names = [f"{n}," for n in DOT_NAMES]
    wn = max(map(len, names))
    lines = [
        "# A coded target's dots as measured (skills/vision/target_catalogue.py): mm in the target frame {M}.",
        f"format: {FORMAT}",
        f"code: {quote(target.code)}",
        f"dot_diameter_mm: {number(target.dot_diameter_mm)}",
        "dots:  # Q_mm: X, Y, Z in {M}",
        *(f"  - {{name: {n.ljust(wn)} Q_mm: [{', '.join(c.rjust(w) for c, w in zip(r, widths))}]}}" for n, r in zip(names, cells)),
    ]
    if target.instrument:
        lines.append(f"instrument: {quote(target.instrument)}")
    if target.measured:
        lines.append(f"measured: {quote(target.measured)}")
    Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")
