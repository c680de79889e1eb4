"""Small pictures of captured frames for a run report: a downscaled view plus full-resolution crops
around each decoded target, drawn with what was detected and what the pose reprojects.

A :class:`SnapshotCollector` is a vision-service frame sink: it keeps, per frame digest, a downscaled
copy (a 2448 x 2048 frame is 5 MB; its 640-pixel-wide view is 0.3 MB) and a crop around every target
the detector decoded, so a whole job's frames fit in memory. :func:`draw_snapshot` draws on them and
encodes the pictures as JPEG (sensor noise makes a lossless PNG of a 700-pixel crop ~1 MB; JPEG at
quality 92 keeps every pixel's place and is ten times smaller).
"""

from __future__ import annotations

import json
from collections.abc import Collection, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import ArrayLike

from skills.vision.camera import CameraModel
from skills.vision.decode import Detection
from skills.vision.frames import Frame

VIEW_WIDTH_PX = 640
CROP_MARGIN = 0.6  # of the target's size on each side: the dots and some background
MIN_CROP_PX = 96
JPEG_QUALITY = 85  # the downscaled view
CROP_JPEG_QUALITY = 92  # the full-resolution crops: close to lossless where the dots' edges are

# BGR colours: detected frame dots, detected code dots, the reprojected model, other targets, text.
DETECTED = (80, 220, 80)
CODE_DOTS = (255, 160, 40)
MODEL = (230, 60, 230)
OTHER = (170, 170, 170)
TEXT = (60, 230, 255)


@dataclass
class Snapshot:
    """One frame as the report keeps it.

    Attributes:
        view: the frame downscaled by ``scale`` (uint8, 2-D).
        scale: view pixels per frame pixel.
        crops: code -> (x0, y0, full-resolution crop) around each decoded target.
        detections: code -> (8, 2) dot centres the detector found in this frame.
    """

    camera: str
    digest: str
    timestamp: float
    view: np.ndarray = field(repr=False)
    scale: float
    size: tuple[int, int]
    crops: dict[str, tuple[int, int, np.ndarray]] = field(default_factory=dict, repr=False)
    detections: dict[str, np.ndarray] = field(default_factory=dict, repr=False)


def crop_box(points_px: ArrayLike, size: tuple[int, int]) -> tuple[int, int, int, int]:
    """(x0, y0, x1, y1) of a square around ``points_px`` with a margin, inside an image of ``size`` (w, h)."""
    points = np.asarray(points_px, float).reshape(-1, 2)
    low, high = points.min(axis=0), points.max(axis=0)
    centre = (low + high) / 2.0
    half = max(float((high - low).max()) * (0.5 + CROP_MARGIN), MIN_CROP_PX / 2.0)
    width, height = size
    x0, y0 = int(max(0, np.floor(centre[0] - half))), int(max(0, np.floor(centre[1] - half)))
    x1, y1 = int(min(width, np.ceil(centre[0] + half))), int(min(height, np.ceil(centre[1] + half)))
    return x0, y0, x1, y1


def snapshot_of(frame: Frame, detections: list[Detection]) -> Snapshot:
    """The downscaled view and the target crops of one frame (grey, or a saved picture in BGR)."""
    image = np.asarray(frame.image)
    if image.dtype != np.uint8:
        image = cv2.convertScaleAbs(image, alpha=255.0 / max(1.0, float(image.max())))
    height, width = image.shape[:2]
    scale = min(1.0, VIEW_WIDTH_PX / width)
    view = cv2.resize(image, (round(width * scale), round(height * scale)), interpolation=cv2.INTER_AREA)
    crops, found = {}, {}
    for detection in detections:
        x0, y0, x1, y1 = crop_box(detection.points_px, (width, height))
        crops[detection.code] = (x0, y0, image[y0:y1, x0:x1].copy())
        found[detection.code] = np.asarray(detection.points_px, float).copy()
    return Snapshot(frame.camera, frame.digest, float(frame.timestamp), view, scale, (width, height), crops, found)


class SnapshotCollector:
    """A frame sink that keeps a :class:`Snapshot` per frame digest (only ``wanted`` ones when given).

    Args:
        wanted: the digests to keep (e.g. those a journal names); None keeps every frame.
        limit: at most this many snapshots (later frames are dropped, and counted in ``dropped``).
    """

    def __init__(self, wanted: Collection[str] | None = None, limit: int = 500, match_by_order: bool = True) -> None:
        self.wanted = None if wanted is None else set(wanted)
        self.match_by_order = match_by_order
        self.limit = limit
        self.snapshots: dict[str, Snapshot] = {}
        self.order: list[str] = []
        self.dropped = 0

    def __call__(self, frame: Frame, detections: list[Detection]) -> None:
        self.order.append(frame.digest)
        if frame.digest in self.snapshots or (self.wanted is not None and frame.digest not in self.wanted):
            return
        if len(self.snapshots) >= self.limit:
            self.dropped += 1
            return
        self.snapshots[frame.digest] = snapshot_of(frame, detections)

    def find(self, digest: str, index: int) -> tuple[Snapshot | None, bool]:
        """The snapshot with ``digest``, else (when capture order matches the journal's calls, as in a re-run)
        the ``index``-th frame captured; and whether the digest matched."""
        if digest in self.snapshots:
            return self.snapshots[digest], True
        if self.match_by_order and 0 <= index < len(self.order):
            return self.snapshots.get(self.order[index]), False
        return None, False


def reproject(model: CameraModel, M2C: ArrayLike, dots_mm: ArrayLike) -> np.ndarray:
    """The target's dots (N, 3 mm in {M}) seen through the measured pose ``M2C``: pixels (N, 2)."""
    M2C = np.asarray(M2C, float)
    dots = np.asarray(dots_mm, float).reshape(-1, 3)
    return model.project(dots @ M2C[:3, :3].T + M2C[:3, 3])


GAMMA = 0.6  # lifts the dark background (clutter, gradient) without washing out the bright dots
_LIFT = np.clip(255.0 * (np.arange(256) / 255.0) ** GAMMA, 0, 255).astype(np.uint8)


def _stretch(gray: np.ndarray) -> np.ndarray:
    """A BGR copy with the dark frame stretched (min-max, then a gamma) so a person can see it.

    A BGR picture (a frame saved with its detections drawn) is already made for a person: copied as is.
    """
    if gray.ndim == 3:
        return gray.copy()
    stretched = cv2.LUT(cv2.normalize(gray, None, 0, 255, cv2.NORM_MINMAX), _LIFT)
    return cv2.cvtColor(stretched, cv2.COLOR_GRAY2BGR)


def _draw_target(out: np.ndarray, points: np.ndarray | None, model_px: np.ndarray | None, code: str,
                 scale: float, offset: tuple[float, float], radius: int, colour=DETECTED, label: bool = True,
                 thickness: int = 1, font_scale: float = 0.45) -> None:
    shift = np.asarray(offset, float)
    if model_px is not None:
        model = np.round((np.asarray(model_px, float) - shift) * scale).astype(int)
        cv2.polylines(out, [model[[0, 1, 2]]], False, MODEL, thickness, cv2.LINE_AA)  # O-C-D, the frame diagonal
        for x, y in model:
            cv2.drawMarker(out, (int(x), int(y)), MODEL, cv2.MARKER_CROSS, 2 * radius + 2, thickness, cv2.LINE_AA)
    if points is not None:
        pts = np.round((np.asarray(points, float) - shift) * scale).astype(int)
        for k, (x, y) in enumerate(pts):
            cv2.circle(out, (int(x), int(y)), radius, colour if k < 5 else (CODE_DOTS if colour == DETECTED else colour),
                       thickness, cv2.LINE_AA)
        if label:
            x, y = pts.min(axis=0)
            baseline = max(int(22 * font_scale), int(y) - 2 * radius)
            cv2.putText(out, code, (max(0, int(x)), baseline), cv2.FONT_HERSHEY_SIMPLEX, font_scale,
                        TEXT if colour == DETECTED else colour, thickness, cv2.LINE_AA)


def _encode(image: np.ndarray, ext: str, quality: int = JPEG_QUALITY) -> bytes:
    params = [cv2.IMWRITE_JPEG_QUALITY, quality] if ext == ".jpg" else [cv2.IMWRITE_PNG_COMPRESSION, 6]
    ok, buffer = cv2.imencode(ext, image, params)
    if not ok:
        msg = f"could not encode a {image.shape} image as {ext}"
        raise ValueError(msg)
    return buffer.tobytes()


def draw_snapshot(snapshot: Snapshot, code: str | None = None, points_px: ArrayLike | None = None,
                  model_px: ArrayLike | None = None, others: Mapping[str, ArrayLike] | None = None
                  ) -> tuple[bytes, bytes | None]:
    """The view and, when ``code`` was decoded, its full-resolution crop (both JPEG), drawn on.

    Args:
        code: the target looked for (None: draw every target the frame's detector decoded).
        points_px: the target's detected dot centres (8, 2) as the run measured them.
        model_px: the target's dots reprojected through the measured pose (8, 2).
        others: further decoded targets, code -> dot centres (drawn in grey; default: the snapshot's).

    Returns:
        (view JPEG bytes, crop JPEG bytes or None when the target was not decoded in this frame).
    """
    others = dict(snapshot.detections if others is None else others)
    points = None if points_px is None else np.asarray(points_px, float)
    if snapshot.view.ndim == 3:  # a saved picture has the run's detections drawn already: add the model only
        others, points = {}, None
    model = None if model_px is None else np.asarray(model_px, float)
    view = _stretch(snapshot.view)
    for other, other_points in others.items():
        if other != code:
            _draw_target(view, np.asarray(other_points, float), None, other, snapshot.scale, (0.0, 0.0), 3,
                         OTHER if code is not None else DETECTED)
    if code is not None and (points is not None or model is not None):
        _draw_target(view, points, model, code, snapshot.scale, (0.0, 0.0), 4)
    crop_bytes = None
    if code is not None and code in snapshot.crops:
        x0, y0, crop = snapshot.crops[code]
        crop_view = _stretch(crop)
        # Drawn to stay readable when the page shows the crop ~200 px wide, whatever its size.
        side = max(crop.shape[:2])
        _draw_target(crop_view, points, model, code, 1.0, (x0, y0), max(4, round(side / 40)),
                     thickness=max(1, round(side / 220)), font_scale=max(0.45, side / 420))
        crop_bytes = _encode(crop_view, ".jpg", CROP_JPEG_QUALITY)
    return _encode(view, ".jpg"), crop_bytes


def encode_view(snapshot: Snapshot) -> bytes:
    """The downscaled view alone (stretched for a person, nothing drawn), as JPEG: for viewers that draw
    annotations themselves (the MCAP export's foxglove.CompressedImage)."""
    return _encode(_stretch(snapshot.view), ".jpg")


def saved_snapshots(directory: str | Path, targets: Mapping[str, list]) -> SnapshotCollector:
    """Snapshots of frames a run saved (``run-tree --save-frames DIR``, see :mod:`skills.vision.drawing`).

    Args:
        directory: the folder holding ``index.jsonl`` and the pictures.
        targets: digest -> the decoded targets to crop around (objects with ``code`` and ``points_px``).

    Raises:
        OSError: no ``index.jsonl`` in ``directory`` (not a folder of saved frames).
    """
    directory = Path(directory)
    index = directory / "index.jsonl"
    if not index.is_file():
        msg = f"{directory}: no index.jsonl (expected a folder written by run-tree --save-frames)"
        raise OSError(msg)
    collector = SnapshotCollector(set(targets), match_by_order=False)
    for line in index.read_text(encoding="utf-8").splitlines():
        entry = json.loads(line)
        if entry["digest"] not in targets:
            continue
        image = cv2.imread(str(directory / entry["file"]), cv2.IMREAD_COLOR)
        if image is None:
            continue
        collector(Frame(image, entry["camera"], float(entry["timestamp"]), entry["digest"]), targets[entry["digest"]])
    return collector
