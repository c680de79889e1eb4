"""Real-cell camera backends: image files (recorded sessions) and OpenCV VideoCapture sources."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from skills import geometry
from skills.clock import SimClock
from skills.sim.render import render, target_discs
from skills.sim.rig import default_rig
from skills.vision.camera_backends import ImageFileCamera, VideoCaptureCamera, camera_from_config
from skills.vision.frames import CameraFault
from skills.vision.service import VisionService
from skills.vision.targets import CodedTarget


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
