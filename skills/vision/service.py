"""The vision service the behaviour-tree leaves call: capture a frame, detect, decode, solve PnP.

Everything a leaf learns from a camera comes back as one small, frozen observation (poses, image
points, codes and the frame's digest, no pixels), so a journal can record it and a replay can
serve it again without rendering or detecting anything.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from skills.vision.calibration.board import DotBoard, detect_board
from skills.vision.camera import CameraModel
from skills.vision.decode import Detection, detect_targets
from skills.vision.frames import CameraBackend, Frame
from skills.vision.pose import estimate_pose


@dataclass(frozen=True)
class TargetObservation:
    """One camera's view of one target code: found or not, and its pose if found.

    Attributes:
        camera, timestamp, digest: which frame.
        code: the code looked for.
        found: True when the code was decoded exactly once.
        M2C: (4, 4) the target in the camera, or None.
        points_px: (8, 2) decoded dot centres, or None.
        reprojection_rms_px: PnP residual (NaN when not found).
        translation_sigma_mm, rotation_sigma_rad: (3,) one-sigma PnP uncertainty, or None.
        centre_px: (2,) where the target is in the image (mean of its dots), or None.
        others: codes of the other targets decoded in the same frame.
    """

    camera: str
    timestamp: float
    digest: str
    code: str
    found: bool
    M2C: np.ndarray | None = field(default=None, repr=False)
    points_px: np.ndarray | None = field(default=None, repr=False)
    reprojection_rms_px: float = float("nan")
    translation_sigma_mm: np.ndarray | None = field(default=None, repr=False)
    rotation_sigma_rad: np.ndarray | None = field(default=None, repr=False)
    centre_px: np.ndarray | None = field(default=None, repr=False)
    others: tuple[str, ...] = ()


@dataclass(frozen=True)
class SceneObservation:
    """Every target code decoded in one frame, with where each is in the image."""

    camera: str
    timestamp: float
    digest: str
    codes: tuple[str, ...]
    centres_px: tuple[tuple[float, float], ...]
    image_size: tuple[int, int]


@dataclass(frozen=True)
class BoardObservation:
    """One camera's view of a calibration board: its dots in board order, or why not.

    Attributes:
        camera, timestamp, digest: which frame.
        board: the board's name.
        points_px: (N, 2) dot centres in board order, or None when the board was not found.
        reason: empty when found, else what went wrong (for a log line).
        blur_px: edge blur (Gaussian sigma, px) at the dots; NaN when unknown.
        image_size: (width, height) of the frame.
    """

    camera: str
    timestamp: float
    digest: str
    board: str
    points_px: np.ndarray | None = field(default=None, repr=False)
    reason: str = ""
    blur_px: float = float("nan")
    image_size: tuple[int, int] = (0, 0)

    @property
    def found(self) -> bool:
        return self.points_px is not None


FrameSink = Callable[[Frame, list[Detection]], None]


class VisionService:
    """Cameras plus the calibrated models the measurements use (never the simulator's truth).

    ``models=None`` is a service for a rig not calibrated yet: it finds calibration boards
    (:meth:`board`, pixels only) and refuses to measure targets.
    """

    def __init__(self, cameras: Mapping[str, CameraBackend], models: Mapping[str, CameraModel] | None, frame_sink: FrameSink | None = None) -> None:
        missing = sorted(set(cameras) - set(models)) if models is not None else []
        if missing:
            msg = f"VisionService: no calibrated camera model for {missing}; models given for {sorted(models)}"
            raise ValueError(msg)
        self.cameras = dict(cameras)
        self.models = dict(models) if models is not None else {}
        self.frame_sink = frame_sink

    def _model(self, camera: str) -> CameraModel:
        if camera not in self.models:
            msg = f"VisionService: no calibrated model for the {camera} camera (an uncalibrated service only finds boards)"
            raise KeyError(msg)
        return self.models[camera]

    def _frame(self, camera: str) -> Frame:
        if camera not in self.cameras:
            msg = f"VisionService: no camera {camera!r}; cameras are {sorted(self.cameras)}"
            raise KeyError(msg)
        return self.cameras[camera].capture()

    def _capture(self, camera: str) -> tuple[Frame, list[Detection]]:
        frame = self._frame(camera)
        detections = detect_targets(frame.image)
        if self.frame_sink is not None:
            self.frame_sink(frame, detections)
        return frame, detections

    def board(self, camera: str, board: DotBoard) -> BoardObservation:
        """Capture and find a calibration board's dots (pixels only: no camera model needed)."""
        frame = self._frame(camera)
        if self.frame_sink is not None:
            self.frame_sink(frame, [])
        detection = detect_board(frame.image, board)
        height, width = frame.image.shape[:2]
        return BoardObservation(camera, frame.timestamp, frame.digest, board.name, detection.points_px,
                                detection.reason, float(detection.blur_px), (int(width), int(height)))

    def survey(self, camera: str) -> SceneObservation:
        """Capture and decode every target in view."""
        model = self._model(camera)
        frame, detections = self._capture(camera)
        return SceneObservation(
            camera,
            frame.timestamp,
            frame.digest,
            tuple(d.code for d in detections),
            tuple(tuple(float(v) for v in d.points_px.mean(axis=0)) for d in detections),
            (model.width, model.height),
        )

    def locate(self, camera: str, code: str, dots_mm: ArrayLike, dot_diameter_mm: float = 5.0) -> TargetObservation:
        """Capture, find ``code`` (exactly once, or not found) and solve its pose with the task-table dots."""
        model = self._model(camera)
        frame, detections = self._capture(camera)
        matches = [d for d in detections if d.code == code]
        others = tuple(d.code for d in detections if d.code != code)
        if len(matches) != 1:
            return TargetObservation(camera, frame.timestamp, frame.digest, code, False, others=others)
        detection = matches[0]
        pose = estimate_pose(detection.points_px, dots_mm, model, detection.sigmas_px, dot_diameter_mm=dot_diameter_mm)
        return TargetObservation(
            camera,
            frame.timestamp,
            frame.digest,
            code,
            True,
            pose.M2C,
            detection.points_px,
            pose.reprojection_rms_px,
            pose.translation_sigma_mm,
            pose.rotation_sigma_rad,
            detection.points_px.mean(axis=0),
            others,
        )
