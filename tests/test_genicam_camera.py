"""The GenICam backend against the demo GenTL producer the genicam wheel ships (viky.cti: three
devices, a bouncing ball, RGBa8 and Mono8): acquisition, features by name, devices, timeouts, formats."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

from skills.clock import SimClock
from skills.vision.frames import CameraFault

harvesters = pytest.importorskip("harvesters.core", reason="GenICam extra not installed: pip install -e '.[genicam]'")
genicam = pytest.importorskip("genicam", reason="the genicam wheel is not available for this platform")

from skills.vision.camera_backends import camera_from_config
from skills.vision.genicam_camera import GenICamCamera

CTI = Path(genicam.__file__).parent / "viky.cti"
if not CTI.is_file():
    pytest.skip(f"the genicam wheel ships no viky.cti here ({CTI})", allow_module_level=True)


@pytest.fixture
def clock():
    return SimClock()


@pytest.fixture
def camera(clock):
    cam = GenICamCamera("local", CTI, clock, device="VikyTL_DEV_red")
    yield cam
    cam.close()


def test_frames_are_acquired_and_converted_to_grey(camera, clock):
    """RGBa8 frames become 400x400 8-bit grey, stamped by the clock; the scene moves between frames."""
    assert camera.feature("PixelFormat") == "RGBa8"
    first = camera.capture()
    clock.advance(0.5)
    frames = [camera.capture() for _ in range(5)]
    assert first.image.shape == (400, 400) and first.image.dtype == np.uint8
    assert frames[-1].timestamp == pytest.approx(0.5)
    assert first.image.std() > 0  # not a blank buffer
    assert any(not np.array_equal(first.image, f.image) for f in frames)  # the ball moves


def test_features_are_set_by_name(clock):
    """PixelFormat and Width set by their GenICam names change the frames that come."""
    cam = GenICamCamera("global", CTI, clock, device="1", features={"PixelFormat": "Mono8", "Width": 320})
    try:
        frame = cam.capture()
        assert cam.feature("PixelFormat") == "Mono8" and cam.feature("Width") == 320
        assert frame.image.shape == (400, 320) and frame.image.dtype == np.uint8
    finally:
        cam.close()


def test_unknown_feature_and_refused_value_are_bad_input(clock):
    with pytest.raises(ValueError, match=r"no feature 'PixelFormt'; did you mean PixelFormat"):
        GenICamCamera("local", CTI, clock, device=0, features={"PixelFormt": "Mono8"})
    with pytest.raises(ValueError, match=r"PixelFormat = 'Mono12' refused \(it offers RGBa8, Mono8\)"):
        GenICamCamera("local", CTI, clock, device=0, features={"PixelFormat": "Mono12"})
    with pytest.raises(ValueError, match=r"no feature 'TriggerMode'"):
        GenICamCamera("local", CTI, clock, device=0, software_trigger=True)


def test_devices_are_chosen_by_id_serial_or_index(clock):
    with pytest.raises(ValueError, match=r"finds 3 devices; name one with device: \(VikyTL_DEV_red \(serial 0\)"):
        GenICamCamera("local", CTI, clock)
    with pytest.raises(ValueError, match=r"no device 'VikyTL_DEV_pink'; devices: VikyTL_DEV_red"):
        GenICamCamera("local", CTI, clock, device="VikyTL_DEV_pink")


def test_a_frame_that_does_not_come_in_time_is_a_camera_fault(clock):
    """At 1 frame per second, a capture waiting 50 ms times out: CameraFault, not a hang or a crash."""
    cam = GenICamCamera("local", CTI, clock, device=2, features={"AcquisitionFrameRate": 1.0}, timeout_s=0.05)
    try:
        with pytest.raises(CameraFault, match=r"local camera: no frame within 0.05 s \(fetch timed out"):
            for _ in range(3):
                cam.capture()
    finally:
        cam.close()


def test_task_config_builds_the_camera(clock, tmp_path):
    """cell.cameras.NAME.genicam from a task file: the producer path relative to the task's folder."""
    cam = camera_from_config("local", {"genicam": {"cti": str(CTI), "device": "VikyTL_DEV_green", "features": {"PixelFormat": "Mono8"}}},
                             tmp_path, clock)
    try:
        assert cam.capture().image.ndim == 2
    finally:
        cam.close()
    with pytest.raises(ValueError, match="no GenTL producer at"):
        camera_from_config("local", {"genicam": {"cti": "missing.cti"}}, tmp_path, clock)
    with pytest.raises(ValueError, match=r"expected 'cti'"):
        camera_from_config("local", {"genicam": {"device": 0}}, tmp_path, clock)


class MonotonicClock:
    """Wall time, so that a capture's stamps and the pauses between captures are on one time base."""

    def now(self) -> float:
        return time.monotonic()


RATE = 20.0  # frames per second: the demo device's frame ids are its timeline


class TestFreshFrames:
    """The demo producer free-runs (it has no trigger) into 3 buffers, oldest first: a capture drops them."""

    def open(self, **settings) -> GenICamCamera:
        return GenICamCamera("local", CTI, MonotonicClock(), device="VikyTL_DEV_red",
                             features={"AcquisitionFrameRate": RATE}, **settings)

    def test_a_capture_after_a_pause_is_exposed_after_the_call(self):
        """After 1.5 s, the frame returned is the one the device made after the call (by its frame id at 20 fps),
        not one of the three it buffered 1.5 s earlier."""
        cam = self.open()
        try:
            assert cam.trigger == "free_run"  # auto: the device has no software trigger
            first = cam.capture()
            time.sleep(1.5)
            called = time.monotonic()
            frame = cam.capture()
            made_by_the_call = first.frame_id + RATE * (called - first.timestamp)
            assert frame.frame_id >= made_by_the_call - 2, f"frame {frame.frame_id}, the device was at {made_by_the_call:.0f}"
            assert frame.exposed_at is not None and frame.exposed_at >= called
            assert frame.timestamp - called < cam.timeout_s and frame.age_s is not None and frame.age_s >= 0
        finally:
            cam.close()

    def test_the_producer_alone_hands_out_a_stale_frame(self):
        """What the capture guards against: a fetch after the pause gives the oldest buffered frame."""
        cam = self.open()
        try:
            first = cam.capture()
            time.sleep(1.5)
            called = time.monotonic()
            with cam._acquirer.fetch(timeout=2.0) as buffer:
                stale = buffer.frame_id
            assert stale <= first.frame_id + 3 < first.frame_id + RATE * (called - first.timestamp) - 10
        finally:
            cam.close()

    def test_stream_features_are_set_on_the_data_stream(self):
        """stream_features go to the data stream's node map (the producer's buffer handling), not the device's."""
        cam = self.open(stream_features={"StreamBufferHandlingMode": "NewestOnly"})
        try:
            assert cam.stream_feature("StreamBufferHandlingMode") == "NewestOnly"
            assert cam.capture().image.ndim == 2
        finally:
            cam.close()
        with pytest.raises(ValueError, match=r"the data stream has no feature 'StreamBufferHandlingMod'; did you mean StreamBufferHandlingMode"):
            self.open(stream_features={"StreamBufferHandlingMod": "NewestOnly"})
        with pytest.raises(ValueError, match=r"data stream feature StreamBufferHandlingMode = 'Newest' refused \(it offers OldestFirst"):
            self.open(stream_features={"StreamBufferHandlingMode": "Newest"})

    def test_no_frame_in_time_says_which_camera_and_source(self):
        """A timeout names the camera, the producer and device, the wait and the last frame's age."""
        cam = GenICamCamera("local", CTI, MonotonicClock(), device=2, features={"AcquisitionFrameRate": 1.0}, timeout_s=0.3)
        try:
            started = time.monotonic()
            with pytest.raises(CameraFault, match=r"local camera: no frame within 0.3 s \(fetch timed out; free run, from viky.cti "
                                                  r"device VikyTL_DEV_\w+; waited 0\.\d\d s; "):
                for _ in range(3):
                    cam.capture()
            assert time.monotonic() - started < 3 * 1.0 + 5.0
        finally:
            cam.close()


@pytest.mark.parametrize(("settings", "pattern"), [
    ({"trigger": "soft"}, r"trigger: expected one of auto, software, free_run, found 'soft' \(did you mean 'software'\?\)"),
    ({"trigger": "software"}, r"no feature 'TriggerMode'"),
    ({"trigger": "free_run", "software_trigger": True}, r"software_trigger: True contradicts trigger: free_run"),
    ({"software_trigger": "yes"}, r"genicam.software_trigger: expected true or false, found 'yes'"),
    ({"latency_ms": 50, "max_frame_age_ms": 20}, r"max_frame_age_ms: expected more than latency_ms \(50 ms"),
    ({"timeout_s": "2 s"}, r"timeout_s: expected a number in \[0.01, 600\] s, found '2 s'"),
    ({"trigger_mode": "auto"}, r"genicam: unknown keys \['trigger_mode'\] \('trigger_mode': did you mean 'trigger'\?\)"),
    ({"stream_features": ["NewestOnly"]}, r"genicam.stream_features: expected a mapping of GenICam feature names"),
])
def test_bad_freshness_settings_are_refused(settings, pattern, clock, tmp_path):
    """Each genicam key is checked, with what was expected, what was found and the closest known name."""
    with pytest.raises(ValueError, match=pattern):
        camera_from_config("local", {"genicam": {"cti": str(CTI), "device": 0, **settings}}, tmp_path, clock)
