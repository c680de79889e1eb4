"""The task table (paper Table 1), format ``task-table/1``: what each target looks like when aligned.

One block per target: its code, the dot diameter, the measured 3D dots ``Q_j`` (mm, target frame
{M}) and their image points ``q_j`` (px, local camera) in DOT_NAMES order (O, C, D, B, A, code1..3),
and the expected pose ``M2P_expected`` as R, t and, for a person, the rotation vector in degrees
(derived from R; checked against it on load). Layout::

    format: task-table/1
    camera: local
    date: '2025-01-01T12:00:00'
    seed: 20221213
    targets:
      - code: '061015'
        dot_diameter_mm: 5.0
        dots:  # Q_mm: X, Y, Z in {M};  q_px: u, v in the image
          - {name: O,     Q_mm: [0.0, 0.0, 0.0],          q_px: [1259.3, 1063.6]}
          - {name: C,     Q_mm: [16.118, 15.979, 0.0],    q_px: [...]}
          ...
        M2P_expected:
          R:
            - [r00, r01, r02]
            - [r10, r11, r12]
            - [r20, r21, r22]
          t_mm: [x, y, z]
          rotvec_deg: [rx, ry, rz]
    notes: ''

Numbers are written with fixed decimals, aligned in columns (:data:`DECIMALS`: Q 4, q 4, R 12,
t 6, rotation vector 6), far below their accuracy; saving a loaded table writes the same text.
Errors on load name the file, line and column, the key, what was expected and what was found.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from skills import geometry
from skills.keys import Key
from skills.vision.calibration_file import (
    MAX_MAGNITUDE, _short, check_format, check_rotation, field_of, number, quote, read_array, read_number, require_mapping,
    row,
)
from skills.vision.targets import DOT_NAMES, CodedTarget, parse_code
from skills.yamlsource import SourceError, Where, load, unquoted_number_note

FORMAT = "task-table/1"
# Decimals written: far below what each quantity is known to (dots ~0.01 mm, image points ~0.01 px).
DECIMALS = {"Q_mm": 4, "q_px": 4, "R": 12, "t_mm": 6, "rotvec_deg": 6}
ROTVEC_TOLERANCE_DEG = 2e-6
CAMERAS = ("local", "global")

# The keys of a task table, each mapping's own (every key is read; the table's writer gives them all).
TABLE_KEYS = (
    Key("format", "text", "the file's format", range_text=FORMAT),
    Key("camera", "text", "the camera the table was taught with", range_text=", ".join(CAMERAS)),
    Key("date", "text", "when the table was taught (ISO 8601, in quotes)"),
    Key("seed", "integer or null", "the random seed of the teaching run (null on a real cell)",
        range_text="an integer in [0, 2^63), or null"),
    Key("targets", "list of targets", "one entry per target: the job's stations, in this order",
        range_text="at least one, each code once"),
    Key("notes", "text", "free text", default=""),
)
#: One entry of ``targets``.
ENTRY_KEYS = (
    Key("code", "text", "the target's code, six digits in quotes", range_text="a valid code (see the target catalogue)"),
    Key("dot_diameter_mm", "number", "the target's dot diameter", unit="mm", range_text="> 0"),
    Key("dots", "list of 8 dots", "the measured dots and their image points", range_text=", ".join(DOT_NAMES) + ", in this order"),
    Key("M2P_expected", "mapping", "the target's pose in the local camera {P} when the pin is aligned"),
)
#: One item of ``dots``.
DOT_KEYS = (
    Key("name", "text", "the dot's name", range_text="the next of " + ", ".join(DOT_NAMES)),
    Key("Q_mm", "[X, Y, Z] numbers", "the dot measured in the target frame {M}", unit="mm", range_text=f"each within +-{MAX_MAGNITUDE:g}"),
    Key("q_px", "[u, v] numbers", "the dot's image point in the taught view", unit="px", range_text=f"each within +-{MAX_MAGNITUDE:g}"),
)
#: ``M2P_expected``.
POSE_KEYS = (
    Key("R", "3 x 3 numbers", "the rotation, rows first", range_text="orthonormal, det +1"),
    Key("t_mm", "[x, y, z] numbers", "the translation", unit="mm", range_text=f"each within +-{MAX_MAGNITUDE:g}"),
    Key("rotvec_deg", "[x, y, z] numbers", "the rotation vector of R, for a person to read (checked against R)", unit="deg",
        default="none (not checked)", range_text=f"within {ROTVEC_TOLERANCE_DEG:g} deg of R's"),
)


@dataclass(frozen=True)
class TaskEntry:
    """One target of the task table."""

    code: str
    dots_mm: np.ndarray = field(repr=False)          # (8, 3) Q_j, DOT_NAMES order
    image_points_px: np.ndarray = field(repr=False)  # (8, 2) q_j
    M2P_expected: np.ndarray = field(repr=False)     # (4, 4)
    dot_diameter_mm: float

    def __post_init__(self) -> None:
        parse_code(self.code)
        dots = np.asarray(self.dots_mm, dtype=np.float64)
        image = np.asarray(self.image_points_px, dtype=np.float64)
        if dots.shape != (8, 3) or image.shape != (8, 2):
            msg = f"task entry {self.code}: expected dots (8, 3) and image points (8, 2), found {dots.shape} and {image.shape}"
            raise ValueError(msg)
        object.__setattr__(self, "dots_mm", dots)
        object.__setattr__(self, "image_points_px", image)
        object.__setattr__(self, "M2P_expected", geometry.check_transform(self.M2P_expected, f"task entry {self.code} M2P_expected"))

    def target(self) -> CodedTarget:
        """The physical target with its measured dots, for PnP."""
        return CodedTarget(self.code, self.dots_mm, self.dot_diameter_mm)


@dataclass(frozen=True)
class TaskTable:
    """All targets of a line, taught with one camera."""

    entries: tuple[TaskEntry, ...]
    camera: str = "local"
    date: str = ""
    seed: int | None = None
    notes: str = ""

    def __post_init__(self) -> None:
        codes = [e.code for e in self.entries]
        repeated = sorted({c for c in codes if codes.count(c) > 1})
        if repeated:
            msg = f"task table: expected each code once, found {', '.join(repeated)} more than once"
            raise ValueError(msg)
        object.__setattr__(self, "entries", tuple(self.entries))

    @property
    def codes(self) -> tuple[str, ...]:
        return tuple(e.code for e in self.entries)

    def entry(self, code: str) -> TaskEntry:
        for e in self.entries:
            if e.code == code:
                return e
        msg = f"task table: no target {code!r}; it holds {', '.join(self.codes) or 'none'}"
        raise KeyError(msg)


def save_task_table(path: str | Path, table: TaskTable) -> None:
    """Write ``table`` in the readable ``task-table/1`` layout."""
    lines = [
        "# Task table (paper Table 1): per target its code, the measured dots Q_j (mm, target frame {M}),",
        "# their image points q_j (px) and the expected pose M2P_expected. See skills/vision/task_table.py.",
        f"format: {FORMAT}",
        f"camera: {quote(table.camera)}",
        f"date: {quote(table.date)}",
        f"seed: {'null' if table.seed is None else int(table.seed)}",
        "targets:" if table.entries else "targets: []",
    ]
    for entry in table.entries:
        Q = _columns(entry.dots_mm, DECIMALS["Q_mm"])
        q = _columns(entry.image_points_px, DECIMALS["q_px"])
        names = [f"{n}," for n in DOT_NAMES]
        wn = max(map(len, names))
        rotvec, translation = geometry.to_rotvec(entry.M2P_expected)
        lines += [
            f"  - code: {quote(entry.code)}",
            f"    dot_diameter_mm: {number(entry.dot_diameter_mm)}",
            "    dots:  # Q_mm: X, Y, Z in {M};  q_px: u, v in the image",
            *(f"      - {{name: {n.ljust(wn)} Q_mm: {a}, q_px: {b}}}" for n, a, b in zip(names, Q, q)),
            "    M2P_expected:",
            "      R:",
            *(f"        - {r}" for r in _columns(entry.M2P_expected[:3, :3], DECIMALS["R"])),
            f"      t_mm: {_columns(translation[None], DECIMALS['t_mm'])[0]}",
            f"      rotvec_deg: {_columns(np.degrees(rotvec)[None], DECIMALS['rotvec_deg'])[0]}  # from R, for reading",
        ]
    lines.append(f"notes: {quote(table.notes)}")
    Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")


def _columns(values: np.ndarray, decimals: int) -> list[str]:
    """Rows of fixed-decimal numbers as YAML flow lists, right-aligned column by column."""
    cells = [[f"{float(v):.{decimals}f}" for v in r] for r in np.atleast_2d(values)]
    widths = [max(len(r[j]) for r in cells) for j in range(len(cells[0]))]
    return ["[" + ", ".join(c.rjust(w) for c, w in zip(r, widths)) + "]" for r in cells]


def load_task_table(path: str | Path) -> TaskTable:
    """Read and validate a ``task-table/1`` file.

    Raises:
        SourceError: ``file:line:column: key 'targets[1].dots[3].Q_mm': expected ..., found ...``.
    """
    data = load(path)
    root = require_mapping(data, "", Where(str(path), 1, 1))
    check_format(root, FORMAT)
    targets = field_of(root, "targets")
    if not isinstance(targets, list):
        raise SourceError(root.where_of("targets"), f"key 'targets': expected a list of targets, found {type(targets).__name__}")
    if not targets:  # a job over no stations would "succeed" having aligned nothing
        raise SourceError(root.where_of("targets"), "key 'targets': expected at least one target, found an empty list")
    entries, seen = [], {}
    for index, node in enumerate(targets):
        key = f"targets[{index}]"
        node = require_mapping(node, key, targets.where_of(index))
        entry = _read_entry(node, key)
        if entry.code in seen:
            raise SourceError(node.where_of("code"), f"key '{key}.code': expected each code once, found {entry.code} again (first at targets[{seen[entry.code]}])")
        seen[entry.code] = index
        entries.append(entry)
    seed = field_of(root, "seed")
    if seed is not None and (not isinstance(seed, int) or isinstance(seed, bool) or not 0 <= seed < 2**63):
        raise SourceError(root.where_of("seed"), f"key 'seed': expected an integer in [0, 2^63) or null, found {_short(seed)}")
    camera = field_of(root, "camera")
    date = field_of(root, "date")
    for name, value in (("camera", camera), ("date", date)):
        if not isinstance(value, str):
            raise SourceError(root.where_of(name), f"key '{name}': expected text, found {value!r}")
    if camera not in CAMERAS:
        raise SourceError(root.where_of("camera"), f"key 'camera': expected one of {', '.join(CAMERAS)} (the camera "
                          f"the table was taught with), found {camera!r}")
    notes = root.get("notes", "")
    return TaskTable(tuple(entries), camera, date, seed, "" if notes is None else str(notes))


def read_dots(node, key: str = "", image_points: bool = False) -> tuple[float, list, list | None]:
    """A target's dot diameter and its 8 dots, ``dots: [{name, Q_mm[, q_px]}, ...]`` in the order of
    :data:`~skills.vision.targets.DOT_NAMES`, from the mapping at ``key`` (``""``: the file's top level;
    a task-table entry and a target-catalogue file write them alike). Returns the diameter, the 8 ``Q_mm``
    and, with ``image_points``, the 8 ``q_px`` (else None).

    Raises:
        SourceError: ``file:line:column: key 'KEY.dots[3].Q_mm': expected 3 numbers, found ...``.
    """
    def named(sub: str) -> str:
        return f"{key}.{sub}" if key else sub

    diameter = read_number(node, "dot_diameter_mm", key, minimum=0.0)
    if diameter <= 0:
        raise SourceError(node.where_of("dot_diameter_mm"), f"key '{named('dot_diameter_mm')}': expected a positive number, found {diameter}")
    dots = field_of(node, "dots", key)
    if not isinstance(dots, list) or len(dots) != len(DOT_NAMES):
        found = f"{len(dots)} dots" if isinstance(dots, list) else type(dots).__name__
        raise SourceError(node.where_of("dots"), f"key '{named('dots')}': expected {len(DOT_NAMES)} dots ({', '.join(DOT_NAMES)}), found {found}")
    Q, q = [], []
    for j, (dot, name) in enumerate(zip(dots, DOT_NAMES)):
        dot_key = named(f"dots[{j}]")
        dot = require_mapping(dot, dot_key, dots.where_of(j))
        found_name = field_of(dot, "name", dot_key)
        if str(found_name) != name:
            raise SourceError(dot.where_of("name"), f"key '{dot_key}.name': expected {name} (order {', '.join(DOT_NAMES)}), found {found_name!r}")
        Q.append(read_array(dot, "Q_mm", (3,), dot_key))
        if image_points:
            q.append(read_array(dot, "q_px", (2,), dot_key))
    return diameter, Q, (q if image_points else None)


def _read_entry(node, key: str) -> TaskEntry:
    code = field_of(node, "code", key)
    if isinstance(code, int) and not isinstance(code, bool):
        raise SourceError(node.where_of("code"), f"key '{key}.code': expected six digits in quotes such as '061015', "
                          f"found the number {int(code)} ({unquoted_number_note(code)})")
    try:
        parse_code(str(code))
    except ValueError as error:
        raise SourceError(node.where_of("code"), f"key '{key}.code': {error}") from None
    diameter, Q, q = read_dots(node, key, image_points=True)
    pose = require_mapping(field_of(node, "M2P_expected", key), f"{key}.M2P_expected", node.where_of("M2P_expected"))
    pose_key = f"{key}.M2P_expected"
    R = read_array(pose, "R", (3, 3), pose_key)
    check_rotation(R, pose.where_of("R"), f"{pose_key}.R")
    t = read_array(pose, "t_mm", (3,), pose_key)
    if "rotvec_deg" in pose:
        rotvec = read_array(pose, "rotvec_deg", (3,), pose_key)
        from_R = np.degrees(Rotation.from_matrix(R).as_rotvec())
        if np.max(np.abs(rotvec - from_R)) > ROTVEC_TOLERANCE_DEG:
            raise SourceError(
                pose.where_of("rotvec_deg"),
                f"key '{pose_key}.rotvec_deg': expected the rotation vector of R, {row(from_R)} deg (edit R, not this), found {rotvec.tolist()}",
            )
    return TaskEntry(str(code), np.array(Q), np.array(q), geometry.make_transform(R, t), diameter)

