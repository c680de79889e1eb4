"""The 8-dot coded target (GCT-like): 5 frame dots and 3 code dots from a candidate table.

Frame dots (mm, target frame {M}, z = 0 on the target plane)::

    O = (0, 0)   A = (15.5, 0)   B = (0, 15.5)   C = (15.5, 15.5)   D = (36.5, 36.5)

O, C and D lie on the diagonal; A and B are mirror images across it, told apart by handedness.
The code is the three sorted two-digit ids of the code dots, e.g. ``061015``.

Candidate table (designed here; ids 06, 10 and 15 are the paper's Table 1 positions)::

    id  x (mm)  y (mm)        id  x (mm)  y (mm)        id  x (mm)  y (mm)
    01   -3.0     7.5         06    0.0    31.0         11   26.0    32.5
    02   -8.0    14.0         07   20.5    26.5         12    7.5    39.5
    03    5.0    22.0         08   -8.0    29.5         13   23.0    40.0
    04   -3.0    23.0         09    8.0    30.0         14   31.0    42.5
    05   13.0    23.5         10   15.5    36.5         15   36.5     0.0

Design rules, all checked by the tests:
- candidates are at least ``CANDIDATE_SPACING_MM`` (8 mm) from each other and from every frame dot,
  so a code dot snaps to a unique candidate within half that spacing (4 mm) and 5 mm dots never touch;
- the mirror image of every candidate across the diagonal (x, y) -> (y, x) is at least the spacing
  from every candidate, with one exception forced by the paper's ids: 06 at (0, 31) and 15 at
  (36.5, 0) mirror to 5.5 mm of each other. A code has three ids, so the mirror of at least one of
  them lands far from every candidate: a mirrored target never snaps to a valid code, it is rejected;
- no candidate lies within 4 mm of the O-C-D diagonal, so no code dot can pose as a frame dot.
15 candidates give C(15, 3) = 455 codes.

Dot order used everywhere (the paper's Table 1 order): O, C, D, B, A, then the code dots by id.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

FRAME_DOTS_MM: dict[str, tuple[float, float]] = {
    "O": (0.0, 0.0),
    "A": (15.5, 0.0),
    "B": (0.0, 15.5),
    "C": (15.5, 15.5),
    "D": (36.5, 36.5),
}
FRAME_ORDER: tuple[str, ...] = ("O", "C", "D", "B", "A")
DOT_NAMES: tuple[str, ...] = (*FRAME_ORDER, "code1", "code2", "code3")

CANDIDATES_MM: dict[int, tuple[float, float]] = {
    1: (-3.0, 7.5),
    2: (-8.0, 14.0),
    3: (5.0, 22.0),
    4: (-3.0, 23.0),
    5: (13.0, 23.5),
    6: (0.0, 31.0),
    7: (20.5, 26.5),
    8: (-8.0, 29.5),
    9: (8.0, 30.0),
    10: (15.5, 36.5),
    11: (26.0, 32.5),
    12: (7.5, 39.5),
    13: (23.0, 40.0),
    14: (31.0, 42.5),
    15: (36.5, 0.0),
}
CANDIDATE_SPACING_MM = 8.0
SNAP_RADIUS_MM = CANDIDATE_SPACING_MM / 2.0
DEFAULT_DOT_DIAMETER_MM = 5.0

_CANDIDATE_IDS = np.array(sorted(CANDIDATES_MM), dtype=int)
_CANDIDATE_XY = np.array([CANDIDATES_MM[i] for i in _CANDIDATE_IDS], dtype=np.float64)


def format_code(ids: ArrayLike) -> str:
    """Format three candidate ids as a code string, sorted: (15, 6, 10) -> '061015'."""
    return "".join(f"{int(i):02d}" for i in sorted(int(i) for i in np.asarray(ids).ravel()))


def parse_code(code: str) -> tuple[int, int, int]:
    """Return the three candidate ids of a code string.

    Raises:
        ValueError: if the code is not six digits naming three distinct, sorted candidate ids.
    """
    text = str(code)
    if len(text) != 6 or not (text.isascii() and text.isdigit()):  # not fullwidth or other digits
        msg = f"target code: expected six digits such as '061015', got {code!r}"
        raise ValueError(msg)
    ids = (int(text[0:2]), int(text[2:4]), int(text[4:6]))
    unknown = [i for i in ids if i not in CANDIDATES_MM]
    if unknown:
        listed = " and ".join(f"{i:02d}" for i in unknown)
        msg = (f"target code {text}: id{'s' if len(unknown) > 1 else ''} {listed} out of range: expected three "
               f"candidate ids {min(CANDIDATES_MM):02d}-{max(CANDIDATES_MM):02d} (two digits each, increasing, "
               f"such as '020812')")
        raise ValueError(msg)
    if not (ids[0] < ids[1] < ids[2]):
        msg = f"target code {text}: expected three distinct ids in increasing order, got {ids}"
        raise ValueError(msg)
    return ids


def all_codes() -> list[str]:
    """Every valid code, sorted (455 of them)."""
    return [format_code(c) for c in itertools.combinations(_CANDIDATE_IDS, 3)]


def nominal_dots(code: str) -> np.ndarray:
    """Nominal dot coordinates (8, 3) in mm, in :data:`DOT_NAMES` order."""
    ids = parse_code(code)
    xy = [FRAME_DOTS_MM[name] for name in FRAME_ORDER] + [CANDIDATES_MM[i] for i in ids]
    return np.column_stack([np.asarray(xy, dtype=np.float64), np.zeros(8)])


def snap_code_dots(points_mm: ArrayLike, radius_mm: float = SNAP_RADIUS_MM) -> str | None:
    """Snap three code-dot positions (3, 2) in the target frame to candidates.

    Returns the code, or None when any point is not within ``radius_mm`` of a candidate or two
    points snap to the same candidate: a pattern that does not snap cleanly is never guessed.
    """
    points = np.asarray(points_mm, dtype=np.float64).reshape(-1, 2)
    if points.shape[0] != 3:
        return None
    distances = np.linalg.norm(points[:, None, :] - _CANDIDATE_XY[None, :, :], axis=2)
    nearest = np.argmin(distances, axis=1)
    if np.any(distances[np.arange(3), nearest] > radius_mm) or len(set(nearest.tolist())) != 3:
        return None
    return format_code(_CANDIDATE_IDS[nearest])


def sort_code_dots(points_mm: ArrayLike) -> np.ndarray:
    """Indices that put three snapped code dots (3, 2) in increasing id order."""
    points = np.asarray(points_mm, dtype=np.float64).reshape(3, 2)
    distances = np.linalg.norm(points[:, None, :] - _CANDIDATE_XY[None, :, :], axis=2)
    return np.argsort(_CANDIDATE_IDS[np.argmin(distances, axis=1)], kind="stable")


@dataclass(frozen=True)
class CodedTarget:
    """A physical target: its code, measured dot coordinates (8, 3) mm in DOT_NAMES order, dot size."""

    code: str
    dots_mm: np.ndarray = field(repr=False)
    dot_diameter_mm: float = DEFAULT_DOT_DIAMETER_MM

    def __post_init__(self) -> None:
        parse_code(self.code)
        dots = np.asarray(self.dots_mm, dtype=np.float64)
        if dots.shape != (8, 3) or not np.all(np.isfinite(dots)):
            msg = f"target {self.code}: expected dots_mm with shape (8, 3) and finite values, got shape {dots.shape}"
            raise ValueError(msg)
        if not self.dot_diameter_mm > 0:
            msg = f"target {self.code}: expected a positive dot diameter in mm, got {self.dot_diameter_mm}"
            raise ValueError(msg)
        object.__setattr__(self, "dots_mm", dots)

    @classmethod
    def nominal(cls, code: str, dot_diameter_mm: float = DEFAULT_DOT_DIAMETER_MM) -> "CodedTarget":
        """The target with its nominal (as designed) dot coordinates."""
        return cls(code, nominal_dots(code), dot_diameter_mm)

    @classmethod
    def manufactured(
        cls, code: str, rng: np.random.Generator, sigma_mm: float = 0.05, dot_diameter_mm: float = DEFAULT_DOT_DIAMETER_MM
    ) -> "CodedTarget":
        """A target whose dots sit off their nominal places by seeded manufacturing error (as Table 1's)."""
        dots = nominal_dots(code) + rng.normal(0.0, sigma_mm, size=(8, 3)) * np.array([1.0, 1.0, 0.3])
        return cls(code, dots, dot_diameter_mm)
