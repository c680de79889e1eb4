"""The rig calibration file (``tasks/rig.calibration.yaml``), format ``rig-calibration/1``.

Units: lengths mm, angles deg, image quantities px. A transform ``A2B`` maps frame-A coordinates
to frame B (4 x 4, nested lists, rows first). Layout::

    format: rig-calibration/1
    date: '2025-01-01T12:00:00'        # when it was computed (ISO 8601 text)
    seed: 20221213                     # random seed of the run (null for a real cell)
    cameras:                           # both 'global' {G} and 'local' {P} are required
      local:
        image_size: [2448, 2048]       # width, height
        K:                             # camera matrix (3 x 3), px
          - [2318.8, 0.0, 1223.5]
          - [0.0, 2318.8, 1023.5]
          - [0.0, 0.0, 1.0]
        distortion: [k1, k2, p1, p2, k3]   # OpenCV order
        reprojection_rms_px: 0.04      # intrinsics calibration, over all used views
      global: {...same keys...}
    G2P:                               # global camera to local camera (AX = ZB, refined)
      matrix: [[...], [...], [...], [0.0, 0.0, 0.0, 1.0]]
      std_rotation_deg: [sx, sy, sz]   # one sigma, small rotation about the axes of {P}
      std_translation_mm: [sx, sy, sz] # one sigma, in {P}
      reprojection_rms_px: 0.05
    F2P:                               # flange to local camera (hand-eye AX = XB, refined)
      matrix: ...
      std_rotation_deg: ...
      std_translation_mm: ...
      reprojection_rms_px: ...
    notes: ''                          # optional free text

Loading validates every shape, that K is a camera matrix and each transform rigid (orthonormal
rotation, det +1, last row 0 0 0 1); an error names the file, line and column, the key, what was
expected and what was found. Floats are written with ``repr`` so a file round-trips exactly.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from skills import geometry
from skills.vision.calibration.refine import TransformStd
from skills.keys import Key
from skills.vision.camera import CameraModel
from skills.yamlsource import MarkedDict, SourceError, Where, finite_float, load, where_of

FORMAT = "rig-calibration/1"
#: No number in a calibration or task-table file is larger (pixels, millimetres, coefficients).
MAX_MAGNITUDE = 1e7
#: A transform between parts of one rig, or a target seen by its camera, lies within 10 m.
MAX_TRANSLATION_MM = 10000.0
CAMERA_NAMES = ("global", "local")

# The keys of a calibration file, each mapping's own (every key is read; the file's writer gives them all).
_SEED = "an integer in [0, 2^63), or null"
CALIBRATION_KEYS = (
    Key("format", "text", "the file's format", range_text=FORMAT),
    Key("date", "text", "when the calibration was computed (ISO 8601, in quotes)"),
    Key("seed", "integer or null", "the random seed of the run that computed it (null on a real cell)", range_text=_SEED),
    Key("cameras", "mapping", "each camera's intrinsics, by name", range_text="both " + " and ".join(CAMERA_NAMES)),
    Key("G2P", "mapping (a calibrated transform)", "global camera {G} to local camera {P} (AX = ZB, refined)"),
    Key("F2P", "mapping (a calibrated transform)", "flange {F} to local camera {P} (hand-eye AX = XB, refined)"),
    Key("notes", "text", "free text", default=""),
)
#: ``cameras.global`` and ``cameras.local``.
CAMERA_KEYS = (
    Key("image_size", "[width, height] integers", "the image the intrinsics are for", unit="px", range_text="each > 0"),
    Key("K", "3 x 3 numbers", "the camera matrix: focal lengths and principal point", unit="px",
        range_text="positive focal lengths, K[1][0] = 0, last row [0, 0, 1]"),
    Key("distortion", "5 numbers", "lens distortion k1, k2, p1, p2, k3 (OpenCV order)",
        range_text=f"each within +-{MAX_MAGNITUDE:g}"),
    Key("reprojection_rms_px", "number", "RMS reprojection error of the intrinsics fit over its views", unit="px",
        range_text=f"[0, {MAX_MAGNITUDE:g}]"),
)
#: ``G2P`` and ``F2P``.
TRANSFORM_KEYS = (
    Key("matrix", "4 x 4 numbers", "the rigid transform A2B, rows first", unit="mm",
        range_text=f"orthonormal rotation (det +1), last row [0, 0, 0, 1], translation within {MAX_TRANSLATION_MM:g}"),
    Key("std_rotation_deg", "[x, y, z] numbers", "one-sigma rotation about the axes of {P}", unit="deg", range_text=">= 0"),
    Key("std_translation_mm", "[x, y, z] numbers", "one-sigma translation in {P}", unit="mm", range_text=">= 0"),
    Key("reprojection_rms_px", "number", "RMS reprojection error of the refined fit", unit="px",
        range_text=f"[0, {MAX_MAGNITUDE:g}]"),
)


@dataclass(frozen=True)
class CameraCalibration:
    """Intrinsics of one camera as calibrated."""

    name: str
    width: int
    height: int
    K: np.ndarray = field(repr=False)
    dist: np.ndarray = field(repr=False)
    rms_px: float

    def camera_model(self, nominal: CameraModel | None = None) -> CameraModel:
        """A :class:`CameraModel` with these intrinsics (lens facts from ``nominal`` if given)."""
        if nominal is None:
            return CameraModel(self.name, self.width, self.height, self.K, self.dist)
        return CameraModel(
            self.name, self.width, self.height, self.K, self.dist, nominal.pixel_pitch_mm,
            nominal.focal_length_mm, nominal.f_number, nominal.focus_distance_mm,
        )


@dataclass(frozen=True)
class CalibratedTransform:
    """A calibrated rigid transform with its one-sigma uncertainty and fit."""

    matrix: np.ndarray = field(repr=False)
    std: TransformStd
    rms_px: float


@dataclass(frozen=True)
class RigCalibration:
    """Everything ``tasks/rig.calibration.yaml`` holds."""

    cameras: dict[str, CameraCalibration]
    G2P: CalibratedTransform
    F2P: CalibratedTransform
    date: str
    seed: int | None
    notes: str = ""


def make_rig_calibration(local, global_, g2p, f2p, date: str, seed: int | None, notes: str = "") -> RigCalibration:
    """A :class:`RigCalibration` from the calibration results.

    Args:
        local, global_: :class:`~skills.vision.calibration.intrinsics.IntrinsicsResult` per camera.
        g2p: :class:`~skills.vision.calibration.robot_world.RobotWorldResult`; its RMS in the
            file is over both cameras' points.
        f2p: :class:`~skills.vision.calibration.handeye.HandEyeResult`.
        date: ISO 8601 text (from the caller's clock: nothing here reads the time).
    """
    cameras = {
        name: CameraCalibration(name, result.image_size[0], result.image_size[1], result.K, result.dist, result.rms_px)
        for name, result in (("local", local), ("global", global_))
    }
    n_local, n_global = len(g2p.per_view_rms_px_local), len(g2p.per_view_rms_px_global)
    g2p_rms = float(np.sqrt((n_local * g2p.rms_px_local**2 + n_global * g2p.rms_px_global**2) / max(n_local + n_global, 1)))
    return RigCalibration(
        cameras, CalibratedTransform(g2p.G2P, g2p.G2P_std, g2p_rms), CalibratedTransform(f2p.F2P, f2p.F2P_std, f2p.rms_px),
        date, seed, notes,
    )


def save_calibration(path: str | Path, calibration: RigCalibration) -> None:
    """Write ``calibration`` in format ``rig-calibration/1`` (validated first)."""
    for name in CAMERA_NAMES:
        if name not in calibration.cameras:
            msg = f"save_calibration: expected cameras {', '.join(CAMERA_NAMES)}, found {', '.join(calibration.cameras)}"
            raise ValueError(msg)
    geometry.check_transform(calibration.G2P.matrix, "G2P")
    geometry.check_transform(calibration.F2P.matrix, "F2P")
    lines = [
        "# Rig calibration: intrinsics of both cameras, the two-camera extrinsic G2P and the hand-eye F2P.",
        "# Lengths mm, angles deg, pixels px; A2B maps frame-A coordinates to frame B. See skills/vision/calibration_file.py.",
        f"format: {FORMAT}",
        f"date: {quote(calibration.date)}",
        f"seed: {'null' if calibration.seed is None else int(calibration.seed)}",
        "cameras:",
    ]
    for name in CAMERA_NAMES:
        camera = calibration.cameras[name]
        lines += [
            f"  {name}:",
            f"    image_size: [{int(camera.width)}, {int(camera.height)}]",
            "    K:",
            *matrix_lines(camera.K, "      "),
            f"    distortion: {row(camera.dist)}  # k1, k2, p1, p2, k3",
            f"    reprojection_rms_px: {number(camera.rms_px)}",
        ]
    for key, transform, comment in (
        ("G2P", calibration.G2P, "global camera to local camera (AX = ZB, refined by reprojection)"),
        ("F2P", calibration.F2P, "flange to local camera (hand-eye AX = XB, refined by reprojection)"),
    ):
        lines += [
            f"{key}:  # {comment}",
            "  matrix:",
            *matrix_lines(transform.matrix, "    "),
            f"  std_rotation_deg: {row(np.degrees(transform.std.rotation_rad))}",
            f"  std_translation_mm: {row(transform.std.translation_mm)}",
            f"  reprojection_rms_px: {number(transform.rms_px)}",
        ]
    lines.append(f"notes: {quote(calibration.notes)}")
    Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")


def load_calibration(path: str | Path) -> RigCalibration:
    """Read and validate a ``rig-calibration/1`` file.

    Raises:
        SourceError: ``file:line:column: key 'X': expected ..., found ...``.
    """
    data = load(path)
    root = require_mapping(data, "", Where(str(path), 1, 1))
    check_format(root, FORMAT)
    cameras_node = require_mapping(field_of(root, "cameras"), "cameras", root.where_of("cameras"))
    cameras = {}
    for name in CAMERA_NAMES:
        node = require_mapping(field_of(cameras_node, name, "cameras"), f"cameras.{name}", cameras_node.where_of(name))
        key = f"cameras.{name}"
        size = read_array(node, "image_size", (2,), key)
        if np.any(size <= 0) or np.any(size != np.round(size)):
            raise SourceError(node.where_of("image_size"), f"key '{key}.image_size': expected two positive integers (width, height), found {size.tolist()}")
        K = read_array(node, "K", (3, 3), key)
        if not (K[0, 0] > 0 and K[1, 1] > 0 and np.allclose(K[2], (0.0, 0.0, 1.0)) and K[1, 0] == 0.0):
            raise SourceError(node.where_of("K"), f"key '{key}.K': expected a camera matrix (positive focal lengths, K[1][0] = 0, last row [0, 0, 1]), found {K.tolist()}")
        dist = read_array(node, "distortion", (5,), key)
        rms = read_number(node, "reprojection_rms_px", key, minimum=0.0)
        cameras[name] = CameraCalibration(name, int(size[0]), int(size[1]), K, dist, rms)
    transforms = {name: read_calibrated_transform(root, name) for name in ("G2P", "F2P")}
    seed = field_of(root, "seed")
    if seed is not None and (not isinstance(seed, int) or isinstance(seed, bool) or not 0 <= seed < 2**63):
        raise SourceError(root.where_of("seed"), f"key 'seed': expected an integer in [0, 2^63) or null, found {_short(seed)}")
    date = field_of(root, "date")
    if not isinstance(date, str):
        raise SourceError(root.where_of("date"), f"key 'date': expected ISO 8601 text in quotes, found {date!r}")
    notes = root.get("notes", "")
    return RigCalibration(cameras, transforms["G2P"], transforms["F2P"], date, seed, "" if notes is None else str(notes))


def read_calibrated_transform(root: MarkedDict, key: str) -> CalibratedTransform:
    node = require_mapping(field_of(root, key), key, root.where_of(key))
    matrix = read_transform(node, "matrix", key)
    std_rotation = np.radians(read_array(node, "std_rotation_deg", (3,), key, minimum=0.0))
    std_translation = read_array(node, "std_translation_mm", (3,), key, minimum=0.0)
    rms = read_number(node, "reprojection_rms_px", key, minimum=0.0)
    return CalibratedTransform(matrix, TransformStd(std_rotation, std_translation), rms)


# --- YAML field readers and writers, shared with the task-table file -------------------------------


def field_of(node: MarkedDict, key: str, parent: str = "") -> Any:
    """``node[key]``, or a SourceError at the mapping saying the key is missing."""
    if key not in node:
        full = f"{parent}.{key}" if parent else key
        present = ", ".join(str(k) for k in node) or "nothing"
        raise SourceError(node.where, f"key '{full}': expected it here, found only {present}")
    return node[key]


def require_mapping(value: Any, key: str, where: Where) -> MarkedDict:
    if not isinstance(value, dict):
        name = f"key '{key}'" if key else "file"
        found = "nothing (an empty file)" if value is None and not key else (
            f"a list {_short(value)}" if isinstance(value, list) else f"{type(value).__name__} {_short(value)}")
        raise SourceError(where_of(value, where), f"{name}: expected a mapping, found {found}")
    return value


def check_format(root: MarkedDict, expected: str) -> None:
    found = field_of(root, "format")
    if found != expected:
        raise SourceError(root.where_of("format"), f"key 'format': expected {expected}, found {found!r}")


def read_array(node: MarkedDict, key: str, shape: tuple[int, ...], parent: str = "", minimum: float | None = None) -> np.ndarray:
    """A nested list of numbers of exactly ``shape``."""
    full = f"{parent}.{key}" if parent else key
    value = field_of(node, key, parent)
    where = node.where_of(key)
    found = _shape_of(value)
    if found != shape:
        expected = " x ".join(str(s) for s in shape)
        if found is None:
            found_text = "not a regular list of numbers"
        elif found == ():
            found_text = "a single number"
        else:
            found_text = " x ".join(str(s) for s in found)
        raise SourceError(where, f"key '{full}': expected {expected} numbers, found {found_text}: {_short(value)}")
    try:
        array = np.asarray(value, dtype=np.float64)
    except OverflowError:  # an integer beyond a float's range
        array = np.full(shape, np.inf)
    if not np.all(np.isfinite(array)):
        raise SourceError(where, f"key '{full}': expected finite numbers, found {_short(value)}")
    if minimum is not None and np.any(array < minimum):
        raise SourceError(where, f"key '{full}': expected numbers >= {minimum}, found {array.tolist()}")
    if np.any(np.abs(array) > MAX_MAGNITUDE):
        raise SourceError(where, f"key '{full}': expected numbers within +-{MAX_MAGNITUDE:g}, found {_short(value)}")
    return array


def read_number(node: MarkedDict, key: str, parent: str = "", minimum: float | None = None) -> float:
    full = f"{parent}.{key}" if parent else key
    value = field_of(node, key, parent)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or finite_float(value) is None \
            or abs(value) > MAX_MAGNITUDE:
        raise SourceError(node.where_of(key), f"key '{full}': expected a finite number within +-{MAX_MAGNITUDE:g}, "
                          f"found {_short(value)}")
    if minimum is not None and value < minimum:
        raise SourceError(node.where_of(key), f"key '{full}': expected a number >= {minimum}, found {value}")
    return float(value)


def read_transform(node: MarkedDict, key: str, parent: str = "") -> np.ndarray:
    """A 4 x 4 rigid transform: shape, last row and orthonormal rotation checked."""
    full = f"{parent}.{key}" if parent else key
    matrix = read_array(node, key, (4, 4), parent)
    where = node.where_of(key)
    if not np.allclose(matrix[3], (0.0, 0.0, 0.0, 1.0), atol=1e-12):
        raise SourceError(where, f"key '{full}': expected last row [0, 0, 0, 1], found {matrix[3].tolist()}")
    check_rotation(matrix[:3, :3], where, full)
    if np.any(np.abs(matrix[:3, 3]) > MAX_TRANSLATION_MM):
        raise SourceError(where, f"key '{full}': expected a translation within {MAX_TRANSLATION_MM:g} mm on each axis "
                          f"(one rig, one cell), found {matrix[:3, 3].tolist()}")
    return matrix


def check_rotation(rotation: np.ndarray, where: Where, full: str) -> None:
    error = float(np.max(np.abs(rotation @ rotation.T - np.eye(3))))
    det = float(np.linalg.det(rotation))
    if error > geometry.ORTHONORMAL_TOLERANCE or det <= 0:
        raise SourceError(
            where,
            f"key '{full}': expected an orthonormal rotation (|R R^T - I| <= {geometry.ORTHONORMAL_TOLERANCE:g}, det R = +1), "
            f"found |R R^T - I| = {error:.3g}, det R = {det:.6g}",
        )


def number(value: float) -> str:
    """A float written so that YAML reads back exactly the same value."""
    return repr(float(value))


def row(values) -> str:
    return "[" + ", ".join(number(v) for v in np.asarray(values, dtype=np.float64).ravel()) + "]"


def matrix_lines(matrix, indent: str) -> list[str]:
    """Rows of a matrix as YAML list items, columns padded so they line up."""
    matrix = np.asarray(matrix, dtype=np.float64)
    cells = [[number(v) for v in r] for r in matrix]
    widths = [max(len(cells[i][j]) for i in range(len(cells))) for j in range(len(cells[0]))]
    return [indent + "- [" + ", ".join(c.rjust(w) for c, w in zip(r, widths)) + "]" for r in cells]


def quote(text: str) -> str:
    """Single-quoted YAML text."""
    return "'" + str(text).replace("'", "''") + "'"


def _shape_of(value: Any) -> tuple[int, ...] | None:
    """Shape of a regular nested list of numbers, or None."""
    if isinstance(value, bool):
        return None
    if isinstance(value, (int, float)):
        return ()
    if not isinstance(value, list) or not value:
        return None
    shapes = {_shape_of(item) for item in value}
    if len(shapes) != 1 or None in shapes:
        return None
    return (len(value), *shapes.pop())


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."
