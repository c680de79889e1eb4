"""Camera backends for a real cell: OpenCV ``VideoCapture`` sources and image files (recorded sessions).

Both return 2-D 8-bit (or 16-bit) frames stamped by the injected clock, and raise
:class:`~skills.vision.frames.CameraFault` when no frame comes, never a bare OpenCV error.
GenICam/USB3 Vision cameras (the paper's Daheng) come in the same way through ``harvesters``
(:mod:`skills.vision.genicam_camera`, an optional extra).

A live camera's capture returns a frame whose exposure started after the call, or a CameraFault:
devices and network streams buffer frames, so the next frame read after a move may show the arm
before it. :class:`VideoCaptureCamera` therefore reads its source all the time on a thread of its
own (buffers never fill) and a capture waits for a frame that arrived at least ``latency_ms``
after the call. Recorded sessions (image files, video files) replay in order; their frames have no
exposure time on the task's clock (``exposed_at`` None).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, TypeVar

import cv2
import numpy as np
import structlog

from skills.clock import Clock
from skills.keys import names
from skills.vision import camera_config
from skills.vision.frames import CameraFault, Frame

log = structlog.get_logger("skills.vision.camera")
T = TypeVar("T")

# A grab that returned sooner than this found its frame already buffered. After a (re)open, FFmpeg has
# read ahead while probing the stream and a device may hold filled buffers: their arrival stamps are
# late, so frames count only from the first grab that had to wait for the source.
CAUGHT_UP_WAIT_S = 0.005
# The first wait before a reopen; it doubles with each attempt, up to RECONNECT_BACKOFF_MAX_S.
RECONNECT_BACKOFF_S = 0.2
RECONNECT_BACKOFF_MAX_S = 5.0


def _within(timeout_s: float, what: str, read: Callable[[], T]) -> T:
    """``read()`` on a worker thread, or a CameraFault naming ``what`` when it takes longer than ``timeout_s``
    (a file on a share that hangs; the worker is left to finish on its own)."""
    result: list[Any] = []

    def work() -> None:
        try:
            result.append((True, read()))
        except BaseException as error:  # handed to the caller below
            result.append((False, error))

    worker = threading.Thread(target=work, name=what, daemon=True)
    worker.start()
    worker.join(timeout_s)
    if not result:
        msg = f"{what}: no frame within timeout_s {timeout_s:g} s"
        raise CameraFault(msg)
    ok, value = result[0]
    if not ok:
        raise value
    return value


def _grey(image: np.ndarray) -> np.ndarray:
    if image.ndim == 3:
        code = cv2.COLOR_BGRA2GRAY if image.shape[2] == 4 else cv2.COLOR_BGR2GRAY
        image = cv2.cvtColor(image, code)
    return np.ascontiguousarray(image)


class ImageFileCamera:
    """Frames from image files, in name order: a recorded session replayed through the real vision.

    A recorded frame was exposed long before the call: ``exposed_at`` is None. A file that takes longer
    than ``timeout_s`` to read (a hung network share) is a CameraFault.
    """

    def __init__(self, name: str, paths: list[Path], clock: Clock, loop: bool = False,
                 timeout_s: float = camera_config.DEFAULT_TIMEOUT_S) -> None:
        if not paths:
            msg = f"{name} camera: expected at least one image file, found none"
            raise ValueError(msg)
        self.timeout_s = camera_config.number(name, "timeout_s", timeout_s, 0.01, 600.0, "s")
        self.name = name
        self.paths = [Path(p) for p in paths]
        self.loop = loop
        self._clock = clock
        self._next = 0

    @classmethod
    def from_pattern(cls, name: str, pattern: str, base_dir: Path, clock: Clock, loop: bool = False,
                     timeout_s: float = camera_config.DEFAULT_TIMEOUT_S) -> "ImageFileCamera":
        """All files matching a glob pattern (relative to ``base_dir``), sorted by name."""
        paths = sorted(Path(base_dir).glob(pattern))
        if not paths:
            msg = f"{name} camera: no image file matches {pattern!r} in {base_dir}"
            raise ValueError(msg)
        return cls(name, paths, clock, loop, timeout_s)

    def capture(self) -> Frame:
        if self._next >= len(self.paths):
            if not self.loop:
                msg = f"{self.name} camera: the recorded session has no more frames ({len(self.paths)} used)"
                raise CameraFault(msg)
            self._next = 0
        path = self.paths[self._next]
        self._next += 1
        image = _within(self.timeout_s, f"{self.name} camera: image file {path}", lambda: cv2.imread(str(path), cv2.IMREAD_UNCHANGED))
        if image is None:
            msg = f"{self.name} camera: cannot read image file {path}"
            raise CameraFault(msg)
        image = _grey(image)
        return Frame(image, self.name, self._clock.now(), Frame.digest_of(image))


def _is_recording(source: int | str) -> bool:
    """A video file (replayed in order), as opposed to a live device or stream."""
    return isinstance(source, (str, Path)) and "://" not in str(source) and Path(source).is_file()


class VideoCaptureCamera:
    """A camera OpenCV can open: a device index, a device path, a network stream, or a video file.

    A live source (device or stream) is read continuously by a reader thread that stamps each frame's
    arrival with the clock and keeps only the newest. ``capture()`` waits for the first frame that
    arrived at or after ``call + latency_ms``; with ``latency_ms`` the longest delay from the start of an
    exposure to the frame's arrival, that frame's exposure started after the call. Its ``exposed_at`` is
    ``arrival - latency_ms`` (a lower bound, so its age is never understated); a frame older than
    ``max_frame_age_ms`` when returned is a CameraFault. No such frame within ``timeout_s`` is a
    CameraFault naming the camera, the source, the wait and the last frame's age.

    Network streams (URLs) open through FFmpeg with open and read timeouts of ``timeout_s``, so a hung
    stream is noticed in that time, not OpenCV's 30 s. A stream that closes or falls silent is reopened
    up to ``reconnect_attempts`` times, waiting 0.2 s, 0.4 s, ... (at most 5 s) before each, each logged;
    after the last, captures fail at once saying so. Motion JPEG streams are read undecoded and only the
    frame a capture returns is decoded (a 2448 x 2048 stream at 10 fps costs the reader about 1 % of a core,
    against 40 % decoding every frame); other codecs are decoded as they arrive.

    A video file replays in order (``exposed_at`` None) and ends with a CameraFault.

    Args:
        name: ``global`` or ``local`` (for messages).
        source: a device index, a device path, a URL or a video file.
        clock: stamps the frames; for a live source it must follow wall time (WallClock).
        width, height, exposure: set on the device when given (OpenCV properties).
        latency_ms: the longest delay from exposure start to arrival on the host (ms, 0-10000, default 0):
            measure it (e.g. film a clock) and add the jitter.
        max_frame_age_ms: the oldest a returned frame may be (ms, above latency_ms, default latency_ms + 1000).
        timeout_s: how long a capture waits for a fresh frame (s, 0.01-600, above latency_ms, default 2).
        reconnect_attempts: reopenings of a lost live source before captures fail for good (0-100, default 5).
    """

    def __init__(self, name: str, source: int | str, clock: Clock, width: int | None = None, height: int | None = None,
                 exposure: float | None = None, *, latency_ms: float = 0.0, max_frame_age_ms: float | None = None,
                 timeout_s: float = camera_config.DEFAULT_TIMEOUT_S,
                 reconnect_attempts: int = camera_config.DEFAULT_RECONNECT_ATTEMPTS) -> None:
        self.name = name
        self.source = source
        self._clock = clock
        self.latency_s, self.max_frame_age_s, self.timeout_s = camera_config.freshness(name, latency_ms, max_frame_age_ms, timeout_s)
        self.reconnect_attempts = camera_config.attempts(name, reconnect_attempts)
        self._settings = ((cv2.CAP_PROP_FRAME_WIDTH, width), (cv2.CAP_PROP_FRAME_HEIGHT, height), (cv2.CAP_PROP_EXPOSURE, exposure))
        self.live = not _is_recording(source)
        opened = self._open()
        if opened is None:
            msg = f"{name} camera: cannot open video source {source!r}"
            raise CameraFault(msg)
        self._capture, self._raw = opened
        # Shared with the reader thread, under _ready:
        self._ready = threading.Condition()
        self._wanted: list[float] = []                             # arrival thresholds of waiting captures
        self._delivered: tuple[float, np.ndarray] | None = None    # (arrival, pixels or JPEG bytes)
        self._last_arrival: float | None = None
        self._lost: str | None = None                              # why the stream is down, while reconnecting
        self._given_up: str | None = None                          # why captures fail for good
        self._stop = threading.Event()
        self._reader: threading.Thread | None = None
        if self.live:
            self._reader = threading.Thread(target=self._read, name=f"{name} camera reader", daemon=True)
            self._reader.start()

    def _open(self) -> tuple[Any, bool] | None:
        """A fresh VideoCapture and whether it hands out undecoded JPEG; None when the source does not open."""
        if isinstance(self.source, str) and "://" in self.source:
            milliseconds = int(self.timeout_s * 1000)
            capture = cv2.VideoCapture(self.source, cv2.CAP_FFMPEG,
                                       [cv2.CAP_PROP_OPEN_TIMEOUT_MSEC, milliseconds, cv2.CAP_PROP_READ_TIMEOUT_MSEC, milliseconds])
        else:
            capture = cv2.VideoCapture(self.source)
        if not capture.isOpened():
            capture.release()
            return None
        for prop, value in self._settings:
            if value is not None:
                capture.set(prop, float(value))
        raw = False
        if self.live and capture.getBackendName() == "FFMPEG":
            fourcc = int(capture.get(cv2.CAP_PROP_FOURCC)).to_bytes(4, "little")
            raw = fourcc == b"MJPG" and bool(capture.set(cv2.CAP_PROP_FORMAT, -1))
        return capture, raw

    # -- the reader thread: the only user of the VideoCapture once it runs --

    def _read(self) -> None:
        capture, raw = self._capture, self._raw
        caught_up, attempt, lost, reason = False, 0, "", ""
        try:
            while not self._stop.is_set():
                if capture is None:
                    attempt += 1
                    if attempt > self.reconnect_attempts:
                        if self.reconnect_attempts == 0:
                            self._give_up(f"the stream was lost ({lost}) and reconnect_attempts is 0")
                        else:
                            self._give_up(f"the stream was lost ({lost}) and {self.reconnect_attempts} reconnect attempts "
                                          f"failed (the last: {reason})")
                        return
                    delay = min(RECONNECT_BACKOFF_S * 2 ** (attempt - 1), RECONNECT_BACKOFF_MAX_S)
                    log.warning("camera reconnect", camera=self.name, source=str(self.source), attempt=attempt,
                                attempts=self.reconnect_attempts, reason=reason, delay_s=delay)
                    if self._stop.wait(delay):
                        return
                    opened = self._open()
                    if opened is None:
                        reason = "the source does not open"
                        continue
                    capture, raw = opened
                    log.info("camera reconnected", camera=self.name, source=str(self.source), attempt=attempt)
                    caught_up, attempt = False, 0
                    with self._ready:
                        self._lost = None
                    continue
                started = time.monotonic()  # how long the grab waited: the device's physical time
                ok = capture.grab()
                waited = time.monotonic() - started
                arrival = self._clock.now()
                if not ok:
                    lost = reason = (f"no data for {waited:.1f} s" if waited >= 0.9 * self.timeout_s else "the stream ended or closed")
                    capture.release()
                    capture = None
                    with self._ready:
                        self._lost = reason
                    continue
                caught_up = caught_up or waited >= CAUGHT_UP_WAIT_S
                if not caught_up:
                    continue  # read ahead while opening: arrived earlier than stamped
                with self._ready:
                    self._last_arrival = arrival
                    wanted = any(arrival >= threshold for threshold in self._wanted)
                if wanted:
                    ok, payload = capture.retrieve()
                    if ok and payload is not None:
                        with self._ready:
                            self._delivered = (arrival, np.array(payload, copy=True))
                            self._ready.notify_all()
        except Exception as error:  # an OpenCV error in the reader: captures must hear of it, not hang
            self._give_up(f"the reader failed: {type(error).__name__}: {error}")
        finally:
            if capture is not None:
                capture.release()

    def _give_up(self, reason: str) -> None:
        log.error("camera lost", camera=self.name, source=str(self.source), reason=reason)
        with self._ready:
            self._given_up = reason
            self._ready.notify_all()

    # -- captures --

    def capture(self) -> Frame:
        """A frame exposed after the call (live sources) or the next recorded one; CameraFault otherwise."""
        if not self.live:
            return self._replay()
        called = self._clock.now()
        threshold = called + self.latency_s
        # The deadline is the device's physical time; the stamps are the injected clock's.
        deadline = time.monotonic() + self.timeout_s
        with self._ready:
            self._wanted.append(threshold)
            try:
                while self._delivered is None or self._delivered[0] < threshold:
                    if self._given_up is not None:
                        msg = f"{self.name} camera: no frame from video source {self.source!r}: {self._given_up}"
                        raise CameraFault(msg)
                    remaining = deadline - time.monotonic()
                    if remaining <= 0:
                        raise CameraFault(self._timeout_message(called))
                    self._ready.wait(min(remaining, 0.1))
                arrival, payload = self._delivered
            finally:
                self._wanted.remove(threshold)
        image = cv2.imdecode(payload.reshape(-1), cv2.IMREAD_GRAYSCALE) if self._raw else _grey(payload)
        if image is None:
            msg = f"{self.name} camera: a corrupt JPEG frame from video source {self.source!r}"
            raise CameraFault(msg)
        exposed_at = arrival - self.latency_s
        now = self._clock.now()
        if now - exposed_at > self.max_frame_age_s:
            msg = (f"{self.name} camera: the frame from {self.source!r} was {1000 * (now - exposed_at):.0f} ms old when "
                   f"returned, over max_frame_age_ms {1000 * self.max_frame_age_s:g}")
            raise CameraFault(msg)
        return Frame(image, self.name, now, Frame.digest_of(image), exposed_at=exposed_at)

    def _timeout_message(self, called: float) -> str:
        now = self._clock.now()
        if self._last_arrival is None:
            last = "no frame has arrived since the source opened"
        else:
            last = f"the last frame arrived {now - self._last_arrival:.2f} s ago (exposed at least {now - self._last_arrival + self.latency_s:.2f} s ago)"
        state = f"; the stream is down ({self._lost}), reconnecting" if self._lost else ""
        return (f"{self.name} camera: no fresh frame from video source {self.source!r} within timeout_s {self.timeout_s:g} s "
                f"(waited {now - called:.2f} s; {last}{state})")

    def _replay(self) -> Frame:
        ok, image = _within(self.timeout_s, f"{self.name} camera: video source {self.source!r}", self._capture.read)
        if not ok or image is None:
            msg = f"{self.name} camera: no frame from video source {self.source!r} (the recording ended)"
            raise CameraFault(msg)
        image = _grey(image)
        return Frame(image, self.name, self._clock.now(), Frame.digest_of(image))

    def close(self) -> None:
        """Stop the reader (it releases the device; a grab in progress ends within timeout_s)."""
        self._stop.set()
        if self._reader is not None:
            self._reader.join(self.timeout_s + 1.0)
        else:
            self._capture.release()


# A task's cell.cameras.NAME keys, by kind of camera (declared in camera_config).
FILE_KEYS = names(camera_config.FILE_KEYS)
DEVICE_KEYS = names(camera_config.DEVICE_KEYS)


def camera_from_config(name: str, config: Mapping[str, Any], base_dir: Path, clock: Clock):
    """A backend from a task's ``cell.cameras.NAME`` entry, one of:

    - ``{files: "session/*.png", loop: false, timeout_s: 2}``: a recorded session (glob relative to the
      task's folder; ``loop`` starts again at the end; ``timeout_s`` bounds reading one file);
    - ``{device: 0 | /dev/video0 | http://HOST/stream | session.avi, width: 2448, height: 2048,
      exposure: 10000, latency_ms: 0, max_frame_age_ms: 1000, timeout_s: 2, reconnect_attempts: 5}``:
      an OpenCV source (see :class:`VideoCaptureCamera` for the freshness keys: ``latency_ms`` ms 0-10000
      default 0, ``max_frame_age_ms`` ms above latency_ms up to 60000 default latency_ms + 1000,
      ``timeout_s`` s 0.01-600 default 2, ``reconnect_attempts`` integer 0-100 default 5);
    - ``{genicam: {cti: PATH, device: ID, features: {...}, stream_features: {...}, trigger: auto,
      latency_ms: 0, max_frame_age_ms: 1000, timeout_s: 2}}`` (see :mod:`skills.vision.genicam_camera`).

    Raises:
        ValueError: a config that names neither or both, unknown keys (with the closest known one), or a
            value of the wrong type or out of range (what was expected, what was found).
    """
    if not isinstance(config, Mapping):
        msg = f"{name} camera: expected a mapping (files: GLOB, device: SOURCE or genicam: {{...}}), found {config!r}"
        raise ValueError(msg)
    camera_config.check_keys(name, "", config, {*FILE_KEYS, *DEVICE_KEYS, camera_config.GENICAM.name})
    camera_config.min_frame_rate(name, config)  # no backend uses it (the cell check does): checked here all the same
    if "genicam" in config:
        if len(config) > 1:
            msg = (f"{name} camera: 'genicam' takes its settings inside it (cti, device, features, stream_features, trigger, "
                   f"latency_ms, max_frame_age_ms, timeout_s, min_frame_rate_hz), found also {sorted(set(config) - {'genicam'})}")
            raise ValueError(msg)
        from skills.vision.genicam_camera import genicam_from_config

        return genicam_from_config(name, config["genicam"], base_dir, clock)
    if ("files" in config) == ("device" in config):
        msg = f"{name} camera: expected exactly one of 'files' (a glob of image files) or 'device' (an OpenCV source), found {sorted(config)}"
        raise ValueError(msg)
    if "files" in config:
        camera_config.check_keys(name, "files: ", config, FILE_KEYS)
        return ImageFileCamera.from_pattern(name, str(config["files"]), base_dir, clock, bool(config.get("loop", False)),
                                            config.get("timeout_s", camera_config.DEFAULT_TIMEOUT_S))
    camera_config.check_keys(name, "device: ", config, DEVICE_KEYS)
    device = config["device"]
    if isinstance(device, bool) or not isinstance(device, (int, str)):
        msg = f"{name} camera: device: expected a device index, a device path, a URL or a video file, found {device!r}"
        raise ValueError(msg)
    return VideoCaptureCamera(name, device, clock, config.get("width"), config.get("height"), config.get("exposure"),
                              latency_ms=config.get("latency_ms", 0.0), max_frame_age_ms=config.get("max_frame_age_ms"),
                              timeout_s=config.get("timeout_s", camera_config.DEFAULT_TIMEOUT_S),
                              reconnect_attempts=config.get("reconnect_attempts", camera_config.DEFAULT_RECONNECT_ATTEMPTS))
