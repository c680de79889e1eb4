"""The GenICam backend against the demo GenTL producer the genicam wheel ships (viky.cti: three
devices, a bouncing ball, RGBa8 and Mono8): acquisition, features by name, devices, timeouts, formats."""

from __future__ import annotations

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
