"""The renderer paints far to near: a nearer plate hides a farther target's dots, a farther plate never
covers a nearer target, whatever order the scene lists them in."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from skills import geometry
from skills.sim import scenery
from skills.sim.depth_order import paint_order
from skills.sim.render import Disc, RenderSettings, distort_pixels, projected_ellipse, render, target_discs
from skills.sim.rig import default_rig
from skills.vision import targets
from skills.vision.decode import detect_targets

IDENTITY = np.eye(4)
CENTRE_MM = np.array([16.0, 18.0, 0.0])
QUIET = RenderSettings(read_noise=0.0, photon_gain=0.0, gradient=0.0)


@pytest.fixture(scope="module")
def camera():
    return default_rig().global_camera


def facing(centre_C, spin_deg=0.0, tilt_deg=0.0) -> np.ndarray:
    """M2C of a target facing the camera with its pattern centre at ``centre_C``."""
    R = (Rotation.from_rotvec([math.radians(tilt_deg), 0.0, 0.0]) * Rotation.from_matrix(np.diag([1.0, -1.0, -1.0]))
         * Rotation.from_euler("z", spin_deg, degrees=True)).as_matrix()
    return geometry.make_transform(R, np.asarray(centre_C, dtype=float) - R @ CENTRE_MM)


def plate_of(target, M2C, grey):
    return scenery.backing_plate(target, M2C @ geometry.make_transform(np.eye(3), (0, 0, -0.2)), grey, 8.0)


def covered_by(panel, point_C, inset_mm=3.0) -> bool:
    """Whether the ray to ``point_C`` crosses ``panel`` (at least ``inset_mm`` inside its edges)."""
    R, t = panel.P2W[:3, :3], panel.P2W[:3, 3]
    point = np.asarray(point_C, dtype=float)
    local = R.T @ (point * float(R[:, 2] @ t) / float(R[:, 2] @ point) - t)
    return bool(abs(local[0]) < panel.size_mm[0] / 2 - inset_mm and abs(local[1]) < panel.size_mm[1] / 2 - inset_mm)


def pixel_of(camera, disc) -> tuple[int, int]:
    x, y = distort_pixels(camera, projected_ellipse(camera, IDENTITY, disc).centre_px[None, :])[0]
    return int(round(y)), int(round(x))


@pytest.fixture(scope="module")
def scene(camera):
    """A near target whose plate covers the middle of a far target's pattern, over a part's surface."""
    near, far = targets.CodedTarget.nominal("061015"), targets.CodedTarget.nominal("030714")
    near_M2C = facing([0.0, 0.0, 600.0], spin_deg=10.0)
    far_M2C = facing([8.0, 6.0, 900.0], spin_deg=-25.0)
    surface = scenery.part_surface(geometry.make_transform(np.diag([1.0, -1.0, -1.0]), (0.0, 0.0, 905.0)), (900.0, 900.0), 90.0)
    panels = [surface, plate_of(near, near_M2C, 30.0), plate_of(far, far_M2C, 45.0)]
    return near, far, target_discs(near, near_M2C), target_discs(far, far_M2C), panels


class TestTwoTargetsOneBehindTheOther:
    """The near target's plate covers the middle of the far target's pattern in the image."""

    def test_near_plate_hides_far_dots_in_any_listed_order(self, camera, scene):
        near, far, near_discs, far_discs, panels = scene
        images = [render(camera, IDENTITY, discs, np.random.default_rng(1), QUIET, panels=listed)
                  for discs, listed in [(near_discs + far_discs, panels), (far_discs + near_discs, panels[::-1])]]
        assert np.array_equal(images[0], images[1])
        # The far dots that fall on the near plate's image are hidden: the pixel shows the near plate.
        plate_level = QUIET.exposure * 30.0
        inner = [pixel_of(camera, d) for d in far_discs if covered_by(panels[1], d.centre_W)]
        assert inner, "the scene must put far dots behind the near plate"
        for row, column in inner:
            assert abs(float(images[0][row, column]) - plate_level) < 3.0
        # The near target's own dots are all bright, and it decodes; the far one does not show through.
        for disc in near_discs:
            assert images[0][pixel_of(camera, disc)] > 120
        assert "061015" in [d.code for d in detect_targets(images[0])]

    def test_far_plate_listed_last_does_not_cover_the_near_target(self, camera, scene):
        near, far, near_discs, far_discs, panels = scene
        # The old renderer painted every plate first in list order, then every disc: listing the far
        # plate last drew it over the near plate (and the far dots on top of both).
        layers = paint_order(camera, IDENTITY, [panels[0], panels[1], panels[2]], near_discs + far_discs)
        painted = [panel for panel, _ in layers if panel is not None]
        assert painted.index(panels[0]) < painted.index(panels[2]) < painted.index(panels[1])
        for panel, discs in layers:
            if panel is panels[1]:
                assert set(map(id, discs)) == set(map(id, near_discs))
            if panel is panels[2]:
                assert set(map(id, discs)) == set(map(id, far_discs))


class TestPlateOnItsSurface:
    def test_a_tilted_plate_stays_in_front_of_its_surface(self, camera):
        """A target glued 4 deg off its surface: the plate's corners dip behind the surface plane, but
        the plate (and its dots) are drawn over the surface, as they were before depth ordering."""
        target = targets.CodedTarget.nominal("061015")
        M2C = facing([0.0, 0.0, 500.0], tilt_deg=4.0)
        surface = scenery.part_surface(geometry.make_transform(np.diag([1.0, -1.0, -1.0]), (0.0, 0.0, 501.0)), (600.0, 600.0), 90.0)
        plate = plate_of(target, M2C, 30.0)
        layers = paint_order(camera, IDENTITY, [plate, surface], target_discs(target, M2C))
        assert [panel for panel, _ in layers] == [surface, plate]
        assert len(layers[1][1]) == len(target_discs(target, M2C))


class TestThinOccluder:
    def test_a_thin_bar_over_a_tilted_plate_is_painted_over_it(self, camera):
        """An occluding bar 1.5 mm in front of the farthest dot of a plate tilted 45 deg, 1.7 m away and
        off the image centre on the global camera (the bar about 5 px wide in the image): its middle lies
        farther than the plate's, and the lens moves its image a few pixels off the pinhole rays through
        its image box (line 100's occluded global set: every such ray missed it). It is still painted
        after the plate, so the dot it covers is hidden."""
        target = targets.CodedTarget.nominal("061015")
        M2C = facing([400.0, 300.0, 1700.0], tilt_deg=45.0)
        plate = plate_of(target, M2C, 40.0)
        discs = target_discs(target, M2C)
        j = int(np.argmax([d.centre_W[2] for d in discs]))  # the farthest dot
        on_dot = geometry.make_transform(np.eye(3), (target.dots_mm[j, 0], target.dots_mm[j, 1], 1.5))
        bar = scenery.occluder_bar(M2C @ on_dot, 20.0, 7.0, 10.0)
        assert float((M2C @ on_dot)[2, 3]) > float(plate.P2W[2, 3])  # the bar's middle lies farther than the plate's
        layers = paint_order(camera, IDENTITY, [bar, plate], discs)
        assert [panel for panel, _ in layers] == [plate, bar]
        hidden = render(camera, IDENTITY, discs, np.random.default_rng(2), QUIET, panels=[bar, plate])
        shown = render(camera, IDENTITY, discs, np.random.default_rng(2), QUIET, panels=[plate])
        row, column = pixel_of(camera, discs[j])
        assert shown[row, column] > 200 and hidden[row, column] < shown[row, column] - 100


class TestLooseDiscs:
    def test_a_blob_behind_a_panel_is_hidden_and_one_in_front_shows(self, camera):
        wall = scenery.part_surface(geometry.make_transform(np.diag([1.0, -1.0, -1.0]), (0.0, 0.0, 700.0)), (300.0, 300.0), 60.0)
        behind = Disc(np.array([0.0, 0.0, 800.0]), np.array([0.0, 0.0, -1.0]), 3.0)
        in_front = Disc(np.array([30.0, 0.0, 600.0]), np.array([0.0, 0.0, -1.0]), 3.0)
        image = render(camera, IDENTITY, [behind, in_front], np.random.default_rng(2), QUIET, panels=[wall])
        assert abs(float(image[pixel_of(camera, behind)]) - 60.0) < 3.0
        assert image[pixel_of(camera, in_front)] > 120
        layers = paint_order(camera, IDENTITY, [wall], [behind, in_front])
        assert layers[0] == (None, [behind]) and layers[1][0] is wall and layers[1][1] == [in_front]


def test_the_half_grid_cache_stays_small_for_a_drifting_camera():
    """camera_thermal gives the camera new intrinsics every frame: the scenery's ray grids are kept for
    the last few cameras only, not one per frame for the whole job (~10 MB each)."""
    import dataclasses

    camera = default_rig().local_camera
    for k in range(10):
        K = camera.K.copy()
        K[0, 2] += 0.01 * k
        scenery._normalised_half_grid(dataclasses.replace(camera, K=K))
    assert len(scenery._HALF_GRIDS) <= scenery._HALF_GRIDS_KEPT
