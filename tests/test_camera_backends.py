"""Real-cell camera backends: image files (recorded sessions) and OpenCV VideoCapture sources, live
ones against the MJPEG camera emulator (latency, buffered frames, hung and closed streams)."""

from __future__ import annotations

import re
import threading
import time

import cv2
import numpy as np
import pytest
from structlog.testing import capture_logs

from skills import geometry
from skills.clock import SimClock
from skills.sim.camera_stream import CameraStream, StreamServer, StreamSettings
from skills.sim.render import render, target_discs
from skills.sim.rig import default_rig
from skills.vision.camera_backends import ImageFileCamera, VideoCaptureCamera, camera_from_config
from skills.vision.frames import CameraFault
from skills.vision.service import VisionService
from skills.vision.targets import CodedTarget

from addresses import loopback


@pytest.fixture
def recorded(tmp_path):
    """Two local-camera frames of target 061015 at 0.3 m, saved as PNG like a recorded session."""
    rig = default_rig()
    target = CodedTarget.nominal("061015")
    M2W = geometry.from_rotvec((np.pi, 0.0, 0.2), (-15.0, -20.0, 300.0))
    for k in range(2):
        image = render(rig.local_camera, np.eye(4), target_discs(target, M2W), np.random.default_rng(k))
        cv2.imwrite(str(tmp_path / f"local_{k:03d}.png"), image)
    return tmp_path, rig, target, M2W


class TestImageFiles:
    def test_a_recorded_session_goes_through_the_real_vision(self, recorded):
        """Frames read from files are located and measured like live ones, in name order."""
        folder, rig, target, M2W = recorded
        camera = camera_from_config("local", {"files": "local_*.png"}, folder, SimClock())
        vision = VisionService({"local": camera}, {"local": rig.local_camera})
        observation = vision.locate("local", "061015", target.dots_mm)
        assert observation.found
        np.testing.assert_allclose(observation.M2C[:3, 3], M2W[:3, 3], atol=0.05)
        assert vision.locate("local", "061015", target.dots_mm).found
        with pytest.raises(CameraFault, match="no more frames"):
            camera.capture()

    def test_loop_and_colour(self, recorded, tmp_path):
        """A looping session starts again; colour files come back as 2-D grey frames."""
        folder, *_ = recorded
        colour = cv2.cvtColor(cv2.imread(str(folder / "local_000.png"), cv2.IMREAD_GRAYSCALE), cv2.COLOR_GRAY2BGR)
        cv2.imwrite(str(tmp_path / "colour.png"), colour)
        camera = ImageFileCamera("local", [tmp_path / "colour.png"], SimClock(), loop=True)
        first, second = camera.capture(), camera.capture()
        assert first.image.ndim == 2 and first.digest == second.digest

    def test_unreadable_file_is_a_camera_fault(self, tmp_path):
        """A file that is not an image is a CameraFault naming it, not an OpenCV error."""
        (tmp_path / "broken.png").write_text("not an image")
        with pytest.raises(CameraFault, match="cannot read image file .*broken.png"):
            ImageFileCamera("global", [tmp_path / "broken.png"], SimClock()).capture()


class TestVideoCapture:
    def test_a_video_stream(self, tmp_path):
        """A video OpenCV can open gives grey frames, then a CameraFault when it ends."""
        path = str(tmp_path / "session.avi")
        writer = cv2.VideoWriter(path, cv2.VideoWriter_fourcc(*"MJPG"), 5.0, (320, 240))
        if not writer.isOpened():
            pytest.skip("this OpenCV build cannot write MJPG video")
        for k in range(3):
            writer.write(np.full((240, 320, 3), 40 * k, np.uint8))
        writer.release()
        camera = camera_from_config("global", {"device": path}, tmp_path, SimClock())
        frames = [camera.capture() for _ in range(3)]
        assert all(f.image.shape == (240, 320) for f in frames)
        with pytest.raises(CameraFault, match="no frame from video source"):
            camera.capture()
        camera.close()

    def test_missing_source(self, tmp_path):
        """A source that cannot be opened is a CameraFault."""
        with pytest.raises(CameraFault, match="cannot open video source"):
            VideoCaptureCamera("global", str(tmp_path / "nothing.avi"), SimClock())


class TestConfig:
    @pytest.mark.parametrize(("config", "pattern"), [
        ({}, "exactly one of 'files'"),
        ({"files": "*.png", "device": 0}, "exactly one of 'files'"),
        ({"file": "*.png"}, r"unknown keys \['file'\]"),
    ])
    def test_bad_configs(self, config, pattern, tmp_path):
        """A camera entry must name files or a device, and nothing unknown."""
        with pytest.raises(ValueError, match=pattern):
            camera_from_config("local", config, tmp_path, SimClock())

    def test_no_matching_files(self, tmp_path):
        """A pattern that matches nothing says so."""
        with pytest.raises(ValueError, match="no image file matches"):
            camera_from_config("local", {"files": "*.png"}, tmp_path, SimClock())


class MonotonicClock:
    """The emulator's time base (``time.monotonic``), so that its exposure records compare with the frames' stamps."""

    def now(self) -> float:
        return time.monotonic()


class CountingSource:
    """A frame source that writes a counter into the pixels (16 bits as 40 px blocks, safe through JPEG) and
    remembers when it produced each frame: the truth a test holds a capture against."""

    def __init__(self) -> None:
        self.exposed: dict[int, float] = {}
        self._count = 0
        self._lock = threading.Lock()

    def __call__(self) -> np.ndarray:
        with self._lock:
            n, self._count = self._count, self._count + 1
            self.exposed[n] = time.monotonic()
        image = np.full((240, 320), 30, np.uint8)
        for bit in range(16):
            if n >> bit & 1:
                row, col = divmod(bit, 8)
                image[row * 40:(row + 1) * 40, col * 40:(col + 1) * 40] = 225
        return image

    @staticmethod
    def number(image: np.ndarray) -> int:
        grey = image if image.ndim == 2 else image[..., 0]
        return sum(1 << bit for bit in range(16) if grey[(bit // 8) * 40 + 20, (bit % 8) * 40 + 20] > 128)

    def exposure_of(self, image: np.ndarray) -> float:
        return self.exposed[self.number(image)]


LATENCY_S = 0.150
# latency_ms is the longest delay from exposure start to arrival: the emulator's 150 ms plus its encoding
# and 2 ms delivery polling (measured 1-3 ms), plus the reader's wake-up on a loaded machine.
LATENCY_MS = 180.0


@pytest.fixture
def stream():
    """A 10 fps camera stream with 150 ms latency and 4 buffered frames on the session's loopback 70 (any free port)."""
    source = CountingSource()
    camera = CameraStream("global", source, StreamSettings(fps=10.0, latency_s=LATENCY_S, buffer_frames=4))
    server = StreamServer(loopback(70), 0, {"global": camera})
    server.start()
    yield server.url("global"), camera, source
    server.stop()


@pytest.fixture
def cameras():
    """Live cameras a test opens, closed after it."""
    opened: list[VideoCaptureCamera] = []
    yield opened
    for camera in opened:
        camera.close()


def open_live(cameras, url, **settings) -> VideoCaptureCamera:
    camera = VideoCaptureCamera("global", url, MonotonicClock(), **{"latency_ms": LATENCY_MS, **settings})
    cameras.append(camera)
    return camera


class TestLiveStream:
    def test_a_capture_after_a_pause_is_exposed_after_the_call(self, stream, cameras):
        """After a 1 s pause (4 frames buffered, 150 ms latency), the frame returned began its exposure after
        the call, within a frame period and the latency of it; its exposed_at is a lower bound of the truth."""
        url, _, source = stream
        camera = open_live(cameras, url)
        camera.capture()
        for _ in range(2):
            time.sleep(1.0)
            called = time.monotonic()
            frame = camera.capture()
            exposed = source.exposure_of(frame.image)
            assert exposed >= called, f"exposed {1000 * (called - exposed):.0f} ms before the call"
            assert exposed - called < 0.1 + LATENCY_MS / 1000 + 1.0  # fresh, not the next buffered one
            assert frame.exposed_at is not None and frame.exposed_at <= exposed + 0.005
            assert frame.age_s is not None and 0.0 <= frame.age_s <= camera.max_frame_age_s
            assert frame.image.shape == (240, 320)

    def test_a_plain_read_after_a_pause_is_stale(self, stream):
        """The old way (VideoCapture.read() on demand) returns a frame exposed long before the call: what the
        test above guards against."""
        url, _, source = stream
        capture = cv2.VideoCapture(url, cv2.CAP_FFMPEG, [cv2.CAP_PROP_OPEN_TIMEOUT_MSEC, 5000, cv2.CAP_PROP_READ_TIMEOUT_MSEC, 5000])
        try:
            assert capture.read()[0]
            time.sleep(1.0)
            called = time.monotonic()
            ok, image = capture.read()
            assert ok and called - source.exposure_of(image) > 0.5
        finally:
            capture.release()

    def test_a_hung_stream_is_a_fault_within_the_timeout(self, stream, cameras):
        """A stream that keeps its connection and sends nothing: a CameraFault after timeout_s, not OpenCV's 30 s;
        the frames it buffered before it stopped are not returned as fresh."""
        url, emulator, _ = stream
        camera = open_live(cameras, url, timeout_s=1.0)
        camera.capture()
        time.sleep(0.5)  # frames pile up on the way (the old reader returned 9 of them after the stop)
        emulator.set_state("hang")
        started = time.monotonic()
        with pytest.raises(CameraFault, match=r"global camera: no fresh frame from video source 'http://" + re.escape(loopback(70)) + r":\d+/global' "
                                              r"within timeout_s 1 s \(waited 1\.\d\d s; the last frame arrived"):
            camera.capture()
        assert time.monotonic() - started < 1.0 + 5.0

    def test_a_closed_stream_that_comes_back_is_used_again(self, stream, cameras):
        """The stream closes, the camera reconnects with a backoff (each attempt logged), and once the stream is
        back a capture returns a fresh frame from it."""
        url, emulator, source = stream
        camera = open_live(cameras, url, timeout_s=5.0)
        camera.capture()
        with capture_logs() as logs:
            emulator.set_state("closed")
            time.sleep(0.8)
            emulator.set_state("live")
            called = time.monotonic()
            frame = camera.capture()
        assert source.exposure_of(frame.image) >= called
        attempts = [entry for entry in logs if entry["event"] == "camera reconnect"]
        assert attempts and attempts[0]["camera"] == "global" and attempts[0]["source"] == url
        assert attempts[0]["attempt"] == 1 and attempts[0]["reason"] == "the stream ended or closed"
        assert any(entry["event"] == "camera reconnected" for entry in logs)

    def test_a_stream_that_stays_closed_ends_in_a_fault(self, stream, cameras):
        """After the bounded reconnect attempts, captures fail at once and say why."""
        url, emulator, _ = stream
        camera = open_live(cameras, url, timeout_s=0.5, reconnect_attempts=2)
        camera.capture()
        emulator.set_state("closed")
        deadline = time.monotonic() + 15.0
        message = ""
        while "reconnect attempts failed" not in message and time.monotonic() < deadline:
            with pytest.raises(CameraFault) as fault:
                camera.capture()
            message = str(fault.value)
        assert "the stream was lost (the stream ended or closed) and 2 reconnect attempts failed (the last: the source does not open)" in message
        started = time.monotonic()
        with pytest.raises(CameraFault, match="2 reconnect attempts failed"):
            camera.capture()
        assert time.monotonic() - started < 0.5  # at once, not after another timeout


class TestFreshnessConfig:
    @pytest.mark.parametrize(("config", "pattern"), [
        ({"latency_ms": "fast"}, r"latency_ms: expected a number in \[0, 10000\] ms, found 'fast'"),
        ({"latency_ms": -5}, r"latency_ms: expected a number in \[0, 10000\] ms, found -5"),
        ({"latency_ms": 150, "max_frame_age_ms": 100}, r"max_frame_age_ms: expected more than latency_ms \(150 ms"),
        ({"max_frame_age_ms": 0}, r"max_frame_age_ms: expected a number in \(0, 60000\] ms, found 0"),
        ({"timeout_s": 0}, r"timeout_s: expected a number in \[0.01, 600\] s, found 0"),
        ({"timeout_s": 0.1, "latency_ms": 200}, r"timeout_s: expected more than latency_ms \(200 ms"),
        ({"reconnect_attempts": 2.5}, r"reconnect_attempts: expected an integer in \[0, 100\], found 2.5"),
        ({"reconnect_attempts": True}, r"reconnect_attempts: expected an integer in \[0, 100\], found True"),
        ({"timeout": 1}, r"unknown keys \['timeout'\] \('timeout': did you mean 'timeout_s'\?\)"),
        ({"latency": 10}, r"did you mean 'latency_ms'\?"),
    ])
    def test_bad_values_are_refused_before_the_device_opens(self, config, pattern, tmp_path):
        """Each freshness key is checked for type and range, with what was expected and what was found."""
        with pytest.raises(ValueError, match=pattern):
            camera_from_config("global", {"device": 0, **config}, tmp_path, SimClock())

    def test_keys_of_the_wrong_kind_of_camera(self, tmp_path):
        """A recorded session has no latency or reconnection: those keys are refused there."""
        with pytest.raises(ValueError, match=r"local camera: files: unknown keys \['latency_ms', 'reconnect_attempts'\]"):
            camera_from_config("local", {"files": "*.png", "latency_ms": 10, "reconnect_attempts": 2}, tmp_path, SimClock())

    def test_a_file_that_does_not_come_in_time_is_a_fault(self, recorded, monkeypatch):
        """Reading an image file (a hung share) is bounded by timeout_s."""
        folder, *_ = recorded
        camera = camera_from_config("local", {"files": "local_*.png", "timeout_s": 0.2}, folder, SimClock())
        monkeypatch.setattr(cv2, "imread", lambda *args: time.sleep(1.0))
        started = time.monotonic()
        with pytest.raises(CameraFault, match=r"local camera: image file .*local_000.png: no frame within timeout_s 0.2 s"):
            camera.capture()
        assert time.monotonic() - started < 0.2 + 5.0
