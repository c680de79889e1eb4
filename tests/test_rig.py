"""The simulated camera rig: lenses, fields of view, mounting geometry, seeded variations."""

from __future__ import annotations

import math

import numpy as np
import pytest

from skills.geometry import invert, make_transform, rotation_angle, transform_points
from skills.sim.render import undistort_pixels
from skills.sim.rig import Rig, default_rig
from skills.vision.camera import CameraModel


def field_of_view_mm(camera: CameraModel, distance_mm: float) -> tuple[float, float]:
    """Width and height (mm) seen through the middle of the image at ``distance_mm``."""
    w, h = camera.width - 1, camera.height - 1
    edges = np.array([[0, h / 2], [w, h / 2], [w / 2, 0], [w / 2, h]], dtype=np.float64)
    undistorted = undistort_pixels(camera, edges)
    normalised = (undistorted - camera.K[:2, 2]) / np.diag(camera.K)[:2]
    return (normalised[1, 0] - normalised[0, 0]) * distance_mm, (normalised[3, 1] - normalised[2, 1]) * distance_mm


class TestCameras:
    def test_sensor_and_lenses(self):
        """Both cameras are MER-502-79U3M sensors with 6 mm (global) and 8 mm (local) lenses."""
        rig = default_rig()
        for camera in (rig.global_camera, rig.local_camera):
            assert (camera.width, camera.height, camera.pixel_pitch_mm) == (2448, 2048, 0.00345)
            assert camera.f_number == 4.0
        assert rig.global_camera.focal_length_mm == pytest.approx(6.0, rel=0.02)
        assert rig.local_camera.focal_length_mm == pytest.approx(8.0, rel=0.02)
        assert (rig.global_camera.focus_distance_mm, rig.local_camera.focus_distance_mm) == (1500.0, 300.0)

    def test_local_camera_has_the_table_1_intrinsics(self):
        """The local camera's f and principal point are those that reproduce the paper's Table 1."""
        K = default_rig().local_camera.K
        assert K[0, 0] == pytest.approx(2354.0, abs=0.5)
        assert K[0, 2] == pytest.approx(1259.3, abs=0.1) and K[1, 2] == pytest.approx(1063.6, abs=0.1)

    def test_plausible_distortion_and_offsets(self):
        """Each camera has its own barrel distortion and a small principal-point offset."""
        rig = default_rig()
        k1_global, k1_local = rig.global_camera.dist[0], rig.local_camera.dist[0]
        assert -0.1 < k1_global < -0.06 and -0.06 < k1_local < -0.02
        for camera in (rig.global_camera, rig.local_camera):
            offset = camera.K[:2, 2] - ((camera.width - 1) / 2, (camera.height - 1) / 2)
            assert 1.0 < np.linalg.norm(offset) < 60.0
            assert np.all(np.abs(camera.dist[2:4]) < 1e-3) and abs(camera.dist[1]) < 0.02

    @pytest.mark.parametrize(
        ("name", "distance_mm", "width_mm", "height_mm"),
        [("local", 300.0, 300.0, 250.0), ("global", 1500.0, 2000.0, 1600.0)],
    )
    def test_field_of_view(self, name, distance_mm, width_mm, height_mm):
        """The local camera sees ~0.3 x 0.25 m at 0.3 m, the global camera ~2 x 1.6 m at 1.5 m."""
        width, height = field_of_view_mm(default_rig().camera(name), distance_mm)
        assert width == pytest.approx(width_mm, rel=0.15)
        assert height == pytest.approx(height_mm, rel=0.15)

    def test_defocus_at_the_other_distance(self):
        """Each camera is sharp at its own distance and blurred at the other's."""
        rig = default_rig()
        assert rig.local_camera.blur_diameter_px(290.0) < 1.0 and rig.global_camera.blur_diameter_px(1500.0) < 0.01
        assert rig.local_camera.blur_diameter_px(1500.0) > 10.0
        assert rig.global_camera.blur_diameter_px(300.0) > 5.0


class TestGeometry:
    def test_derived_transforms_are_consistent(self):
        """P2F inverts F2P and G2F chains P2F with G2P."""
        rig = default_rig()
        assert np.allclose(rig.P2F @ rig.F2P, np.eye(4))
        assert np.allclose(rig.G2F, rig.P2F @ rig.G2P)
        assert np.allclose(rig.F2G @ rig.G2F, np.eye(4))
        assert np.allclose(rig.C2F("local"), rig.P2F) and np.allclose(rig.C2F("global"), rig.G2F)

    def test_camera_positions_and_axes(self):
        """Local camera at ~(75, 0, 60) along the pin; global at ~(-85, 0, 70) tilted ~1 deg."""
        rig = default_rig()
        assert np.allclose(rig.P2F[:3, 3], (75.0, 0.0, 60.0), atol=1.0)
        assert np.allclose(rig.G2F[:3, 3], (-85.0, 0.0, 70.0), atol=1.0)
        local_axis_angle = math.degrees(math.acos(rig.P2F[2, 2]))
        global_axis_angle = math.degrees(math.acos(rig.G2F[2, 2]))
        assert 0.05 < local_axis_angle < 0.8
        assert 0.6 < global_axis_angle < 1.6
        assert rig.G2F[0, 2] > 0  # the global axis leans towards the pin

    def test_mounting_error_makes_numbers_not_round(self):
        """The default mounting error is a few tenths of a degree and of a millimetre."""
        rig = default_rig()
        nominal_P2F = make_transform(np.eye(3), (75.0, 0.0, 60.0))
        error = invert(nominal_P2F) @ rig.P2F
        assert 0.1 < math.degrees(rotation_angle(error)) < 1.0
        assert 0.1 < np.linalg.norm(error[:3, 3]) < 1.5

    def test_pin_tip_and_target_beside_the_hole(self):
        """With the pin tip at a hole, a target 75 mm beside it is ~290 mm ahead, near the image centre."""
        rig = default_rig()
        assert np.allclose(rig.T2F, make_transform(np.eye(3), (0.0, 0.0, 350.0)))
        assert rig.pin_diameter_mm == pytest.approx(9.90)
        beside_F = transform_points(rig.T2F, [[75.0, 0.0, 0.0]])
        beside_P = transform_points(rig.F2P, beside_F)
        assert beside_P[0, 2] == pytest.approx(290.0, abs=2.0)
        pixel = rig.local_camera.project(beside_P)[0]
        assert np.linalg.norm(pixel - (1224.0, 1024.0)) < 100.0


class TestSeeding:
    def test_default_is_fixed(self):
        """Without an rng the rig is the same every time."""
        first, second = default_rig(), default_rig()
        assert np.array_equal(first.G2P, second.G2P) and np.array_equal(first.local_camera.K, second.local_camera.K)

    def test_seeded_rigs_vary_and_repeat(self):
        """The same seed gives the same rig, another seed another one, close to the default."""
        first = default_rig(np.random.default_rng(7))
        again = default_rig(np.random.default_rng(7))
        other = default_rig(np.random.default_rng(8))
        assert np.array_equal(first.F2P, again.F2P) and np.array_equal(first.global_camera.dist, again.global_camera.dist)
        assert not np.allclose(first.F2P, other.F2P)
        assert not np.allclose(first.local_camera.K, other.local_camera.K)
        default = default_rig()
        assert np.allclose(first.P2F[:3, 3], default.P2F[:3, 3], atol=3.0)
        assert math.degrees(rotation_angle(invert(default.G2P) @ first.G2P)) < 3.0


class TestValidation:
    def test_bad_transform_is_refused(self):
        """A rig with a non-rigid transform is refused with a message naming it."""
        rig = default_rig()
        with pytest.raises(ValueError, match="rig F2P"):
            Rig(rig.global_camera, rig.local_camera, rig.G2P, np.eye(3), rig.T2F)

    def test_unknown_camera_name(self):
        """Only 'global' and 'local' name cameras."""
        with pytest.raises(ValueError, match="expected camera name 'global' or 'local'"):
            default_rig().camera("far")
