"""Realistic scenery in the renderer: plates, surfaces, step edges, texture, occluders, scene-file keys."""

from __future__ import annotations

import math

import numpy as np
import pytest

from skills import geometry
from skills.sim import scenery
from skills.sim.render import Disc, RenderSettings, render, target_discs
from skills.sim.scene import load_scene
from skills.vision.camera import CameraModel
from skills.vision.targets import CodedTarget
from skills.yamlsource import SourceError

QUIET = RenderSettings(read_noise=0.0, photon_gain=0.0, gradient=0.0, defocus=False, background=10.0)
FACING = np.diag([1.0, -1.0, -1.0])  # a panel whose +z points back at a camera looking along +z


@pytest.fixture
def camera() -> CameraModel:
    return CameraModel.from_lens("small", 8.0, 300.0, width=640, height=512)


def frontal(x_mm: float = 0.0, y_mm: float = 0.0, z_mm: float = 300.0) -> np.ndarray:
    return geometry.make_transform(FACING, (x_mm, y_mm, z_mm))


def pixel(camera, point_C) -> tuple[int, int]:
    x, y = camera.project(np.asarray(point_C, float)[None])[0]
    return int(round(y)), int(round(x))


class TestPanels:
    def test_plate_has_its_grey_level_and_edge(self, camera):
        """A frontal 40 mm plate shows its grey level inside and the background outside, a ramp between."""
        plate = scenery.Panel(frontal(), (40.0, 40.0), 80.0)
        image = render(camera, np.eye(4), [], np.random.default_rng(0), QUIET, panels=[plate])
        assert image[pixel(camera, (0, 0, 300))] == pytest.approx(80, abs=1)
        assert image[pixel(camera, (30, 0, 300))] == pytest.approx(10, abs=1)
        row, column = pixel(camera, (20.0, 0.0, 300.0))  # on the edge: about halfway
        assert 30 < image[row, column] < 60

    def test_panel_seen_from_behind_is_not_drawn(self, camera):
        """A panel facing away from the camera leaves the frame untouched."""
        back = scenery.Panel(geometry.make_transform(np.eye(3), (0, 0, 300)), (40.0, 40.0), 80.0)
        image = render(camera, np.eye(4), [], np.random.default_rng(0), QUIET, panels=[back])
        assert int(image.max()) == 10

    def test_step_edge(self, camera):
        """A step splits the panel into two faces of their own grey levels."""
        panel = scenery.Panel(frontal(), (100.0, 60.0), 40.0, step_grey=120.0, step_x_mm=0.0)
        image = render(camera, np.eye(4), [], np.random.default_rng(0), QUIET, panels=[panel])
        assert image[pixel(camera, (-10, 0, 300))] == pytest.approx(40, abs=1)
        assert image[pixel(camera, (10, 0, 300))] == pytest.approx(120, abs=1)

    def test_texture_is_seeded_and_has_its_amplitude(self, camera):
        """The same seed gives the same texture, another seed another; its spread is about texture_grey."""
        def frame(seed):
            panel = scenery.Panel(frontal(), (100.0, 80.0), 100.0, texture_grey=6.0, texture_mm=2.0, seed=seed)
            return render(camera, np.eye(4), [], np.random.default_rng(0), QUIET, panels=[panel]).astype(float)
        a, b, c = frame(1), frame(1), frame(2)
        np.testing.assert_array_equal(a, b)
        centre = a[150:350, 200:440]
        assert 3.0 < centre.std() < 8.0
        assert np.abs(a - c)[150:350, 200:440].mean() > 1.0

    def test_dots_shine_over_their_plate(self, camera):
        """A dot on a plate is the plate's level plus the dot's light."""
        target = CodedTarget.nominal("061015")
        M2C = frontal() @ geometry.make_transform(np.eye(3), (-16.0, -18.0, 0.0))
        plate = scenery.backing_plate(target, M2C, 60.0)
        image = render(camera, np.eye(4), target_discs(target, M2C), np.random.default_rng(0), QUIET, panels=[plate])
        dot_C = geometry.transform_points(M2C, target.dots_mm[:1])[0]
        assert image[pixel(camera, dot_C)] == pytest.approx(min(255, 60 + 200), abs=2)

    def test_occluder_hides_a_dot(self, camera):
        """A bar in front of a dot replaces it with the bar's grey; hidden_fraction says how much is hidden."""
        disc = Disc(np.array([0.0, 0.0, 300.0]), np.array([0.0, 0.0, -1.0]), 2.5)
        # A 20 mm wide bar 50 mm in front, its edge through the dot's centre (in the camera's view).
        bar = scenery.occluder_bar(frontal(x_mm=10.0 * 250.0 / 300.0, z_mm=250.0), 20.0 * 250.0 / 300.0, 40.0, grey=5.0)
        image = render(camera, np.eye(4), [disc], np.random.default_rng(0), QUIET, panels=[bar])
        row, column = pixel(camera, (0, 0, 300))
        assert image[row, column - 4] > 150  # the half still seen
        assert image[row, column + 4] == pytest.approx(5, abs=1)  # the half hidden
        assert scenery.hidden_fraction(disc, [bar], np.eye(4)) == pytest.approx(0.5, abs=0.05)
        assert scenery.hidden_fraction(disc, [], np.eye(4)) == 0.0

    def test_bad_panels(self):
        """Sizes and grey levels are checked."""
        with pytest.raises(ValueError, match="size_mm"):
            scenery.Panel(np.eye(4), (0.0, 10.0), 50.0)
        with pytest.raises(ValueError, match="grey"):
            scenery.Panel(np.eye(4), (10.0, 10.0), 300.0)


class TestClutterBuilders:
    def test_dot_grid_and_mirrored_target(self):
        """A 7 x 7 grid has 49 dots at its pitch; a mirrored target swaps x and y of every dot."""
        grid = scenery.dot_grid_discs(np.eye(4), 7, 7, 10.0, 4.0)
        assert len(grid) == 49
        assert np.linalg.norm(grid[1].centre_W - grid[0].centre_W) == pytest.approx(10.0)
        target = CodedTarget.nominal("061015")
        mirrored = scenery.mirrored_target_discs(target, np.eye(4))
        np.testing.assert_allclose([d.centre_W[:2] for d in mirrored], target.dots_mm[:, [1, 0]])


SCENE = """\
format: scene/1
seed: 3
start_pose: {position_mm: [250, 0, 750], look_at_mm: [1200, 0, 400]}
stations:
  - code: "020812"
    hole: {position_mm: [1150, -480, 420], facing: [-1.0, 0.55, 0.2], diameter_mm: 10.04}
    target: {offset_mm: [62, -20], spin_deg: 25, tilt_deg: 3}
    decoys: [{code: "030912", offset_mm: [-260, 140]}]
    plate: {grey: 35, margin_mm: 8, texture_grey: 1.5}
    surface: {grey: 95, size_mm: [700, 700], texture_grey: 4, step_grey: 60, step_x_mm: 150}
    occluders: [{offset_mm: [40, 10], spin_deg: 30, lift_mm: 20, length_mm: 300, width_mm: 6}]
"""


class TestSceneFile:
    def test_station_scenery(self, tmp_path):
        """A station's plate (one per target), surface and occluders become panels of the world."""
        path = tmp_path / "scene.yaml"
        path.write_text(SCENE)
        world = load_scene(path)
        kinds = [(p.over_discs, p.grey) for p in world.panels]
        assert kinds == [(False, 95.0), (False, 35.0), (False, 35.0), (True, 15.0)]
        # The plate lies in its target's plane, just behind the dots, and faces the same way.
        station = world.stations[0]
        plate = world.panels[1]
        np.testing.assert_allclose(plate.P2W[:3, 2], station.M2B[:3, 2], atol=1e-12)
        assert float((plate.P2W[:3, 3] - station.M2B[:3, 3]) @ station.M2B[:3, 2]) == pytest.approx(-0.2)
        # The targets' manufacturing errors do not depend on the scenery.
        plain = tmp_path / "plain.yaml"
        plain.write_text("\n".join(line for line in SCENE.splitlines() if not line.strip().startswith(("plate", "surface", "occluders"))))
        np.testing.assert_array_equal(load_scene(plain).stations[0].target.dots_mm, station.target.dots_mm)

    @pytest.mark.parametrize("bad, message", [
        ("plate: {grey: 300}", r"scene.yaml:9:\d+: station 020812 plate: expected grey between 0 and 255"),
        ("surface: {size_mm: [0, 10]}", r"scene.yaml:9:\d+: station 020812 surface: expected a positive size_mm"),
        ("occluders: [{offset_mm: [1, 2], width_mm: -1}]", r"scene.yaml:9:\d+: station 020812 occluder 0: expected width_mm > 0"),
        ("plate: {gray: 30}", r"scene.yaml:9:\d+: .*gray"),
    ])
    def test_bad_scenery(self, tmp_path, bad, message):
        """Bad scenery names file:line, what was expected and what was found."""
        lines = SCENE.splitlines()[:7] + ["    decoys: []", "    " + bad]
        path = tmp_path / "scene.yaml"
        path.write_text("\n".join(lines) + "\n")
        with pytest.raises(SourceError, match=message):
            load_scene(path)

    def test_line3_uses_plates_and_surfaces(self):
        """The line3 scene puts every target on a plate in front of a textured surface."""
        world = load_scene("tasks/line3.scene.yaml")
        plates = [p for p in world.panels if p.size_mm[0] < 100]
        surfaces = [p for p in world.panels if p.size_mm[0] >= 100]
        assert len(plates) == len(world.stations) + len(world.decoys)
        assert len(surfaces) == len(world.stations) and all(p.texture_grey > 0 for p in surfaces)
        assert all(abs(s.grey - p.grey) >= 30 for s in surfaces for p in plates[:1])
        assert math.isclose(len([p for p in surfaces if p.step_grey is not None]), 1)
