"""The real-cell path run against the simulated cell: ur-rtde to ur-sim-controller, cv2.VideoCapture to
ur-sim-cameras' MJPEG streams (with a camera's latency and buffers), an operator; the true error is
scored outside the job, from the camera server's truth log. Addresses 127.0.0.80-89 are this module's.
"""

from __future__ import annotations

import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from skills.sim.hil import HILCell
from skills.vision.calibration_file import load_calibration
from skills.vision.frames import Frame
from skills.vision.service import VisionService

pytest.importorskip("rtde_control")

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "tasks/line3.scene.yaml"


class _OneFrame:
    def __init__(self, name: str, image: np.ndarray) -> None:
        self.name, self.image = name, image

    def capture(self) -> Frame:
        return Frame(self.image, self.name, 0.0, Frame.digest_of(self.image))


def _grab(url: str, reads: int = 3) -> np.ndarray:
    capture = cv2.VideoCapture(url, cv2.CAP_FFMPEG, [cv2.CAP_PROP_OPEN_TIMEOUT_MSEC, 10000, cv2.CAP_PROP_READ_TIMEOUT_MSEC, 10000])
    try:
        assert capture.isOpened(), url
        image = None
        for _ in range(reads):
            ok, image = capture.read()
            assert ok
        return cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    finally:
        capture.release()


class TestCameraServer:
    """ur-sim-cameras renders the scene from the pose ur-sim-controller publishes, and streams it."""

    def test_streams_show_the_cell_where_the_arm_truly_is(self, tmp_path):
        """From the start pose the global stream shows line 3's targets, decoded by the job's own vision;
        a target seated on the tool appears in the local stream; the truth log scores a pin error."""
        with HILCell(tmp_path, SCENE, 3, "127.0.0.80", "127.0.0.81", latency_ms=0.0) as cell:
            calibration = load_calibration(ROOT / "tasks/rig.calibration.yaml")
            models = {name: calibration.cameras[name].camera_model() for name in ("global", "local")}
            image = _grab(cell.url("global"))
            assert image.shape == (2048, 2448)
            seen = VisionService({"global": _OneFrame("global", image)}, models).survey("global")
            assert "010812" in seen.codes
            assert "holding 020812" in cell.hold("020812")
            local = _grab(cell.url("local"), reads=8)
            seen = VisionService({"local": _OneFrame("local", local)}, models).survey("local")
            assert seen.codes == ("020812",)
            assert cell.hold(None) == "holding nothing"
            errors = cell.pin_errors({"020812": time.time()})
            assert np.isfinite(errors["020812"].lateral_mm) and errors["020812"].lateral_mm > 100.0  # the arm is far from it

    def test_a_stream_can_hang_and_close(self, tmp_path):
        """The fault controls a test uses: hang keeps the connection and sends nothing, closed refuses."""
        with HILCell(tmp_path, SCENE, 3, "127.0.0.82", "127.0.0.83", latency_ms=0.0) as cell:
            assert cell.set_stream("local", "closed") == "local: closed"
            capture = cv2.VideoCapture(cell.url("local"), cv2.CAP_FFMPEG, [cv2.CAP_PROP_OPEN_TIMEOUT_MSEC, 3000])
            assert not capture.isOpened()
            with pytest.raises(RuntimeError, match="expected a state among"):
                cell.set_stream("local", "sleepy")
