"""The fine servo does not act on a measurement worse than its quality thresholds."""

from __future__ import annotations

import numpy as np
import py_trees
import pytest
from py_trees.common import Status

from executive.leaves.station import LocalFineServo
from skills.vision.service import TargetObservation


@pytest.fixture(autouse=True)
def clean_blackboard():
    py_trees.blackboard.Blackboard.clear()
    yield
    py_trees.blackboard.Blackboard.clear()


def servo(**params) -> LocalFineServo:
    """The leaf with its blackboard keys for station 020812 (as the tree loader maps them)."""
    ports = {d.port: d.default_key.replace("{code}", "020812") for d in LocalFineServo.PORTS}
    return LocalFineServo("fine_servo", {"code": "020812", **params}, ports)


def observation(n_dots=8, rms=0.03, rotation_sigma_deg=0.005, translation_sigma_mm=0.01, found=True):
    return TargetObservation("local", 0.0, "d", "020812", found, np.eye(4), np.zeros((8, 2)), rms,
                             np.full(3, translation_sigma_mm), np.full(3, np.radians(rotation_sigma_deg)),
                             np.zeros(2), (), n_dots_used=n_dots)


class TestQualityGate:
    @pytest.mark.parametrize("poor, words", [
        ({"n_dots": 5}, "5 dots used"),
        ({"rms": 0.8}, "reprojection RMS 0.800"),
        ({"rotation_sigma_deg": 0.2}, "rotation sigma 0.2000 deg"),
        ({"translation_sigma_mm": 0.3}, "translation sigma 0.3000 mm"),
    ])
    def test_each_threshold(self, poor, words):
        """Each quality figure beyond its threshold is named; a good measurement passes."""
        leaf = servo()
        assert leaf._quality_problem(observation()) == ""
        assert words in leaf._quality_problem(observation(**poor))

    def test_poor_measurements_are_not_acted_on(self, monkeypatch):
        """Measurements worse than the thresholds count as frames without the target: no move, then lost."""
        servo_ = servo(lost_frames=2)
        servo_._state, servo_._misses, servo_._timeouts, servo_._steps, servo_._expected = "capture", 0, 0, 0, None
        monkeypatch.setattr(servo_, "settled", lambda: True)
        monkeypatch.setattr(servo_, "start_settle", lambda: None)
        monkeypatch.setattr(servo_, "locate", lambda camera, expected=None: observation(rotation_sigma_deg=0.5))
        monkeypatch.setattr(servo_, "_servo", lambda M2P: pytest.fail("the servo acted on a poor measurement"))
        assert servo_.update() == Status.RUNNING
        assert servo_.update() == Status.FAILURE
        assert servo_.read("lost") is True
