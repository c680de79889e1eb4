"""Intrinsics: OpenCV's calibration, views rejected with reasons, and the ellipse-centre refinement."""

from __future__ import annotations

import numpy as np
import pytest

from skills import geometry
from skills.vision.calibration.board import BoardDetection, DotBoard
from skills.vision.calibration.intrinsics import calibrate_intrinsics, cell_coverage, view_coverage
from skills.vision.calibration.refine import project_dots
from skills.vision.camera import CameraModel

BOARD = DotBoard("small", rows=5, cols=6, pitch_mm=30.0, dot_diameter_mm=10.0, mark_diameter_mm=15.0)
CAMERA = CameraModel.from_lens("local", 8.12, 300.0, principal_offset_px=(35.8, 40.1), dist=(-0.04, 0.006, -0.0002, 0.0003, 0.0))
SIZE = (CAMERA.width, CAMERA.height)
FACING = np.diag([1.0, -1.0, -1.0])


def views(rng, n=12, noise_px=0.02):
    """Image points of the board at spread tilts and places in the image."""
    out = []
    centre = BOARD.centre_mm()
    for k in range(n):
        axis = np.array([np.cos(2.4 * k), np.sin(2.4 * k), 0.0])
        nominal = geometry.make_transform(FACING, centre + (rng.uniform(-70, 70), rng.uniform(-60, 60), rng.uniform(260, 340)))
        turn = geometry.make_transform(np.eye(3), centre) @ geometry.from_rotvec(axis * np.radians(25.0), (0, 0, 0)) @ geometry.make_transform(np.eye(3), -centre)
        board2C = geometry.invert(turn @ nominal)
        out.append(project_dots(CAMERA, board2C, BOARD) + rng.normal(0.0, noise_px, (BOARD.count, 2)))
    return out


class TestCalibrateIntrinsics:
    def test_recovers_focal_length_to_a_hundredth_of_a_percent(self, rng):
        """Twelve views with 0.02 px noise give f within 1e-4 and the principal point within 0.5 px."""
        result = calibrate_intrinsics(BOARD, views(rng), SIZE)
        assert abs(result.K[0, 0] / CAMERA.K[0, 0] - 1.0) < 1e-4
        assert np.linalg.norm(result.K[:2, 2] - CAMERA.K[:2, 2]) < 0.5
        assert 0.015 < result.rms_px < 0.04
        assert result.rejected == ()
        assert len(result.per_view_rms_px) == 12

    def test_refinement_removes_the_ellipse_centre_bias(self, rng):
        """Noise-free, OpenCV (projected centres) is biased; the ellipse-centre refinement is not."""
        result = calibrate_intrinsics(BOARD, views(rng, noise_px=0.0), SIZE)
        assert abs(result.K[0, 0] / CAMERA.K[0, 0] - 1.0) < 1e-7
        assert abs(result.opencv_K[0, 0] / CAMERA.K[0, 0] - 1.0) > 10 * abs(result.K[0, 0] / CAMERA.K[0, 0] - 1.0)

    def test_bad_views_are_rejected_with_reasons(self, rng):
        """Not found, too few points, blurred, poor coverage and high residual each give their reason."""
        good = views(rng, n=10)
        shrunk = good[1].mean(axis=0) + 0.1 * (good[1] - good[1].mean(axis=0))
        bad = [
            None,
            BoardDetection(None, "found 12 dots, board small has 30"),
            good[0][:20],
            BoardDetection(good[0], "", blur_px=6.0),
            shrunk,
            good[2] + rng.normal(0.0, 2.0, good[2].shape),
        ]
        result = calibrate_intrinsics(BOARD, bad + good, SIZE)
        reasons = {r.index: r.reason for r in result.rejected}
        assert reasons[0] == "board not found"
        assert reasons[1] == "board not found: found 12 dots, board small has 30"
        assert reasons[2].startswith("too few points: 20 of 30")
        assert reasons[3].startswith("blurred: edge sigma 6.00 px")
        assert reasons[4].startswith("poor coverage")
        assert reasons[5].startswith("high residual: reprojection RMS")
        assert result.used == tuple(range(6, 16))

    def test_too_few_usable_views_are_refused_listing_why(self, rng):
        """With four usable views the calibration refuses and lists the rejections."""
        with pytest.raises(ValueError, match=r"at least 5 usable views, got 4 \(view 0: board not found\)"):
            calibrate_intrinsics(BOARD, [None] + views(rng, n=4), SIZE)

    def test_camera_model_keeps_the_lens_facts(self, rng):
        """The calibrated model carries the new K and distortion and the nominal lens facts."""
        result = calibrate_intrinsics(BOARD, views(rng, n=8), SIZE)
        model = result.camera_model("local", CAMERA)
        np.testing.assert_array_equal(model.K, result.K)
        assert model.focus_distance_mm == CAMERA.focus_distance_mm


def test_coverage_measures():
    """Hull coverage is an area fraction; cell coverage counts touched cells of a 10 x 10 grid."""
    square = np.array([[0.0, 0.0], [SIZE[0] / 2, 0.0], [SIZE[0] / 2, SIZE[1] / 2], [0.0, SIZE[1] / 2]])
    assert view_coverage(square, SIZE) == pytest.approx(0.25)
    assert cell_coverage([square], SIZE) == pytest.approx(0.04)
