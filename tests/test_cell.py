"""The simulated cell: cameras render from the arm's true pose, faults, ground truth for evaluation."""

from __future__ import annotations

import numpy as np
import pytest

from skills import geometry
from skills.sim.cell import build_sim_cell
from skills.sim.error_model import ideal
from skills.vision.decode import detect_targets
from skills.vision.frames import CameraFault
from skills.vision.pose import locate_target

SCENE = "tasks/line3.scene.yaml"


@pytest.fixture(scope="module")
def cell():
    """An ideal cell: these tests check the geometry, not the error sources (tests/test_error_model.py)."""
    return build_sim_cell(SCENE, seed=5, error_model=ideal())


def move(cell, F2B):
    handle = cell.arm.move_linear(F2B, 300.0, 1200.0)
    while not handle.done():
        cell.clock.advance(0.05)
    return handle.result()


class TestSimCell:
    def test_global_camera_sees_station_codes_from_start(self):
        """From the scene's start pose the global camera decodes real pixels of at least one station."""
        cell = build_sim_cell(SCENE, seed=5)
        codes = {d.code for d in detect_targets(cell.cameras["global"].capture().image)}
        assert codes & {"020812", "010812", "031012"}

    def test_local_camera_at_hole_sees_the_expected_pose(self, cell):
        """With the pin at a hole, the local camera measures the target near the ideal expected pose."""
        station = cell.world.stations[0]
        result = move(cell, station.H2B @ geometry.invert(cell.rig.T2F))
        assert result.status.value == "reached"
        frame = cell.cameras["local"].capture()
        found = locate_target(frame.image, cell.rig.local_camera, station.code, station.target.dots_mm)
        assert found is not None
        expected = cell.truth_M2P_expected(station.code)
        # The arm's 1-2 mm model error is all that separates them.
        assert np.linalg.norm(found[1].M2C[:3, 3] - expected[:3, 3]) < 4.0
        error = cell.true_pin_error(station.code)
        assert error.position_mm < 4.0

    def test_same_seed_same_frames(self):
        """Two cells with the same seed render identical frames; another seed differs."""
        a = build_sim_cell(SCENE, seed=9).cameras["global"].capture()
        b = build_sim_cell(SCENE, seed=9).cameras["global"].capture()
        c = build_sim_cell(SCENE, seed=10).cameras["global"].capture()
        assert a.digest == b.digest and a.digest != c.digest

    def test_faults(self):
        """Injected faults: a timeout raises CameraFault; a lost target hides the stations for N frames."""
        cell = build_sim_cell(SCENE, seed=5)
        camera = cell.cameras["global"]
        camera.faults.timeout_frames = 1
        with pytest.raises(CameraFault, match="global camera: no frame"):
            camera.capture()
        camera.faults.lose_target_frames = 1
        lost = {d.code for d in detect_targets(camera.capture().image)}
        assert not lost & {"020812", "010812", "031012"}
        back = {d.code for d in detect_targets(camera.capture().image)}
        assert back & {"020812", "010812"}
        camera.faults.hidden_codes = {"020812"}
        assert "020812" not in {d.code for d in detect_targets(camera.capture().image)}

    def test_target_held_on_tool_reads_the_ideal_expected_pose(self):
        """Teaching: a target held pre-aligned on the tool is measured at the ideal M2P_expected (ideal cell)."""
        cell = build_sim_cell(SCENE, seed=5, error_model=ideal())
        station = cell.world.stations[1]
        cell.hold_on_tool(station.code)
        frame = cell.cameras["local"].capture()
        found = locate_target(frame.image, cell.rig.local_camera, station.code, station.target.dots_mm)
        assert found is not None
        expected = cell.truth_M2P_expected(station.code)
        assert np.linalg.norm(found[1].M2C[:3, 3] - expected[:3, 3]) < 0.1
        assert geometry.rotation_angle(geometry.invert(expected) @ found[1].M2C) < np.radians(0.05)
        cell.hold_on_tool(None)
        assert cell.held_code is None
