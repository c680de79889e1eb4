"""Camera backends for a real cell: OpenCV ``VideoCapture`` devices and image files (recorded sessions).

Both return 2-D 8-bit (or 16-bit) frames stamped by the injected clock, and raise
:class:`~skills.vision.frames.CameraFault` when no frame comes, never a bare OpenCV error.
GenICam/USB3 Vision cameras (the paper's Daheng) come in the same way through ``harvesters``
(:mod:`skills.vision.genicam_camera`, an optional extra).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from skills.clock import Clock
from skills.vision.frames import CameraFault, Frame


def _grey(image: np.ndarray) -> np.ndarray:
    if image.ndim == 3:
        code = cv2.COLOR_BGRA2GRAY if image.shape[2] == 4 else cv2.COLOR_BGR2GRAY
        image = cv2.cvtColor(image, code)
    return np.ascontiguousarray(image)


class ImageFileCamera:
    """Frames from image files, in name order: a recorded session replayed through the real vision."""

    def __init__(self, name: str, paths: list[Path], clock: Clock, loop: bool = False) -> None:
        if not paths:
            msg = f"{name} camera: expected at least one image file, found none"
            raise ValueError(msg)
        self.name = name
        self.paths = [Path(p) for p in paths]
        self.loop = loop
        self._clock = clock
        self._next = 0

    @classmethod
    def from_pattern(cls, name: str, pattern: str, base_dir: Path, clock: Clock, loop: bool = False) -> "ImageFileCamera":
        """All files matching a glob pattern (relative to ``base_dir``), sorted by name."""
        paths = sorted(Path(base_dir).glob(pattern))
        if not paths:
            msg = f"{name} camera: no image file matches {pattern!r} in {base_dir}"
            raise ValueError(msg)
        return cls(name, paths, clock, loop)

    def capture(self) -> Frame:
        if self._next >= len(self.paths):
            if not self.loop:
                msg = f"{self.name} camera: the recorded session has no more frames ({len(self.paths)} used)"
                raise CameraFault(msg)
            self._next = 0
        path = self.paths[self._next]
        self._next += 1
        image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if image is None:
            msg = f"{self.name} camera: cannot read image file {path}"
            raise CameraFault(msg)
        image = _grey(image)
        return Frame(image, self.name, self._clock.now(), Frame.digest_of(image))


class VideoCaptureCamera:
    """A camera OpenCV can open (a device index, a device path or a video stream)."""

    def __init__(self, name: str, source: int | str, clock: Clock, width: int | None = None, height: int | None = None,
                 exposure: float | None = None) -> None:
        self.name = name
        self.source = source
        self._clock = clock
        self._capture = cv2.VideoCapture(source)
        if not self._capture.isOpened():
            msg = f"{name} camera: cannot open video source {source!r}"
            raise CameraFault(msg)
        for prop, value in ((cv2.CAP_PROP_FRAME_WIDTH, width), (cv2.CAP_PROP_FRAME_HEIGHT, height), (cv2.CAP_PROP_EXPOSURE, exposure)):
            if value is not None:
                self._capture.set(prop, float(value))

    def capture(self) -> Frame:
        ok, image = self._capture.read()
        if not ok or image is None:
            msg = f"{self.name} camera: no frame from video source {self.source!r}"
            raise CameraFault(msg)
        image = _grey(image)
        return Frame(image, self.name, self._clock.now(), Frame.digest_of(image))

    def close(self) -> None:
        self._capture.release()


def camera_from_config(name: str, config: Mapping[str, Any], base_dir: Path, clock: Clock):
    """A backend from a task's ``cameras:`` entry: ``{files: "session/*.png", loop: false}`` or
    ``{device: 0, width: 2448, height: 2048, exposure: 10000}`` or ``{genicam: {cti: PATH, device: ID,
    features: {ExposureTime: 10000, Gain: 0, PixelFormat: Mono8}}}`` (see :mod:`skills.vision.genicam_camera`).

    Raises:
        ValueError: a config that names neither or both, or unknown keys (with the closest known one).
    """
    known = {"files", "loop", "device", "width", "height", "exposure", "genicam"}
    unknown = sorted(set(config) - known)
    if unknown:
        msg = f"{name} camera: unknown keys {unknown}; expected some of {sorted(known)}"
        raise ValueError(msg)
    if "genicam" in config:
        if len(config) > 1:
            msg = f"{name} camera: 'genicam' takes its settings inside it (cti, device, features, timeout_s), found also {sorted(set(config) - {'genicam'})}"
            raise ValueError(msg)
        from skills.vision.genicam_camera import genicam_from_config

        return genicam_from_config(name, config["genicam"], base_dir, clock)
    if ("files" in config) == ("device" in config):
        msg = f"{name} camera: expected exactly one of 'files' (a glob of image files) or 'device' (an OpenCV source), found {sorted(config)}"
        raise ValueError(msg)
    if "files" in config:
        return ImageFileCamera.from_pattern(name, str(config["files"]), base_dir, clock, bool(config.get("loop", False)))
    return VideoCaptureCamera(name, config["device"], clock, config.get("width"), config.get("height"), config.get("exposure"))
