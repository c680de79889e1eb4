"""Scene files and the world's ground truth: validation errors, station geometry, pin error."""

from __future__ import annotations

import numpy as np
import pytest

from skills import geometry
from skills.sim.scene import load_scene
from skills.sim.world import pin_error
from skills.yamlsource import SourceError

GOOD = """\
format: scene/1
seed: 3
start_pose: {position_mm: [250, 0, 750], look_at_mm: [1200, 0, 400]}
stations:
  - code: "020812"
    hole: {position_mm: [1150, -480, 420], facing: [-1.0, 0.55, 0.2], diameter_mm: 10.04}
    target: {offset_mm: [62, -20], spin_deg: 25, tilt_deg: 3}
"""


def write(tmp_path, text):
    path = tmp_path / "scene.yaml"
    path.write_text(text)
    return path


class TestLoadScene:
    def test_line3(self):
        """The committed line3 scene has the paper's three codes and holes, surfaces up to ~90 deg apart."""
        world = load_scene("tasks/line3.scene.yaml")
        assert [s.code for s in world.stations] == ["020812", "010812", "031012"]
        assert [s.hole_diameter_mm for s in world.stations] == [10.04, 10.20, 10.98]
        normals = [-s.H2B[:3, 2] for s in world.stations]
        angles = [np.degrees(np.arccos(normals[i] @ normals[j])) for i in range(3) for j in range(i + 1, 3)]
        assert 80.0 < max(angles) < 95.0
        camera_position = world.start_F2B[:3, 3]
        for station in world.stations:
            assert 900.0 < np.linalg.norm(station.H2B[:3, 3] - camera_position) < 1500.0

    def test_seeded(self, tmp_path):
        """The same seed manufactures the same targets."""
        a = load_scene(write(tmp_path, GOOD)).stations[0].target.dots_mm
        b = load_scene(write(tmp_path, GOOD)).stations[0].target.dots_mm
        np.testing.assert_array_equal(a, b)

    def test_target_faces_out_of_the_part(self):
        """A station's target normal points back out of the surface, towards the robot."""
        station = load_scene("tasks/line3.scene.yaml").stations[0]
        assert station.M2B[:3, 2] @ station.H2B[:3, 2] < -0.99

    @pytest.mark.parametrize(
        ("old", "new", "pattern"),
        [
            ('code: "020812"', 'code: "020816"', r"scene.yaml:5:\d+: station 0: target code 020816: id 16 out of range"),
            ("diameter_mm: 10.04", "diameter_mm: big", r"scene.yaml:6:\d+: station 020812 hole: key 'diameter_mm': expected a number, found string 'big'"),
            ("facing: [-1.0, 0.55, 0.2]", "facing: [-1.0, 0.55]", r"scene.yaml:6:\d+: .*'facing': expected a list of 3 numbers"),
            ("spin_deg: 25", "spinn_deg: 25", r"scene.yaml:7:\d+: .*unknown key 'spinn_deg' \(did you mean 'spin_deg'\?\)"),
            ("format: scene/1", "format: scene/2", r"scene.yaml:1:\d+: scene: expected format 'scene/1', found 'scene/2'"),
        ],
    )
    def test_errors(self, tmp_path, old, new, pattern):
        """A bad scene file names file:line:column, what was expected and what was found."""
        with pytest.raises(SourceError, match=pattern):
            load_scene(write(tmp_path, GOOD.replace(old, new)))

    def test_missing_key(self, tmp_path):
        """A missing required key is named."""
        with pytest.raises(SourceError, match=r"missing key 'hole'"):
            load_scene(write(tmp_path, GOOD.split("    hole:")[0]))


class TestPinError:
    def test_aligned_and_offset(self):
        """A pin tip on the hole frame has zero error; an offset beyond the clearance is not insertable."""
        station = load_scene("tasks/line3.scene.yaml").stations[0]
        aligned = pin_error(station.H2B, station, 9.90)
        assert aligned.position_mm == pytest.approx(0.0, abs=1e-9) and aligned.insertable
        shifted = station.H2B @ geometry.from_rotvec((0, 0, 0), (0.05, 0.0, -1.0))
        inside = pin_error(shifted, station, 9.90)
        assert inside.lateral_mm == pytest.approx(0.05) and inside.axial_mm == pytest.approx(-1.0) and inside.insertable
        too_far = pin_error(station.H2B @ geometry.from_rotvec((0, 0, 0), (0.08, 0.0, 0.0)), station, 9.90)
        assert not too_far.insertable  # radial clearance of the 10.04 mm hole is 0.07 mm

    def test_tilt_counts(self):
        """A tilted pin reports its angle and needs clearance for it."""
        station = load_scene("tasks/line3.scene.yaml").stations[2]
        tilted = pin_error(station.H2B @ geometry.from_rotvec((np.radians(4.0), 0, 0), (0, 0, 0)), station, 9.90)
        assert tilted.angle_deg == pytest.approx(4.0)
        assert not tilted.insertable
