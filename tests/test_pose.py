"""Target pose: SQPnP + weighted LM, covariance, the ellipse-centre bias correction, locate_target."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from skills import geometry
from skills.sim.render import distort_pixels, projected_ellipse, render, target_discs
from skills.sim.rig import default_rig
from skills.vision import targets
from skills.vision.camera import CameraModel
from skills.vision.pose import ellipse_centres, estimate_pose, locate_target, measure_detection

IDENTITY = np.eye(4)
LOCAL = default_rig().local_camera
PINHOLE = CameraModel("pinhole", 2448, 2048, LOCAL.K, np.zeros(5))


def _M2C(tilt_deg: float, azimuth_deg: float, spin_deg: float, centre=(0.0, 0.0, 300.0)) -> np.ndarray:
    """A target facing the camera, tilted about an in-plane axis and spun, its pattern centred at ``centre``."""
    azimuth = math.radians(azimuth_deg)
    tilt = Rotation.from_rotvec(math.radians(tilt_deg) * np.array([math.cos(azimuth), math.sin(azimuth), 0.0]))
    rotation = (tilt * Rotation.from_matrix(np.diag([1.0, -1.0, -1.0])) * Rotation.from_euler("z", spin_deg, degrees=True)).as_matrix()
    return geometry.make_transform(rotation, np.asarray(centre, float) - rotation @ np.array([16.0, 18.0, 0.0]))


def _errors(M2C_estimated: np.ndarray, M2C_true: np.ndarray) -> tuple[float, float]:
    """(translation error mm, rotation error deg)."""
    delta = M2C_estimated @ geometry.invert(M2C_true)
    return float(np.linalg.norm(M2C_estimated[:3, 3] - M2C_true[:3, 3])), math.degrees(geometry.rotation_angle(delta))


class TestEstimatePose:
    def test_exact_points_give_exact_pose(self, rng):
        """Exact projections of measured dots (with distortion) give the pose to micrometres."""
        dots = targets.CodedTarget.manufactured("061015", rng).dots_mm
        M2C = _M2C(35.0, 70.0, 20.0, (20.0, -10.0, 310.0))
        pose = estimate_pose(LOCAL.project(geometry.transform_points(M2C, dots)), dots, LOCAL)
        t_err, r_err = _errors(pose.M2C, M2C)
        assert t_err < 1e-6 and r_err < 1e-7
        assert pose.reprojection_rms_px < 1e-6 and pose.n_points == 8

    def test_covariance_predicts_the_scatter(self, rng):
        """With 0.02 px centre noise the sigma-weighted covariance predicts the pose scatter (chi-square, 6 dof)."""
        dots = targets.nominal_dots("020711")
        M2C = _M2C(20.0, 10.0, 0.0)
        exact = LOCAL.project(geometry.transform_points(M2C, dots))
        sigmas = np.full(8, 0.02)
        chi2 = []
        for _ in range(150):
            pose = estimate_pose(exact + rng.normal(0.0, 0.02, (8, 2)), dots, LOCAL, sigmas)
            rotvec_err = Rotation.from_matrix(pose.M2C[:3, :3]).as_rotvec() - Rotation.from_matrix(M2C[:3, :3]).as_rotvec()
            error = np.concatenate([rotvec_err, pose.M2C[:3, 3] - M2C[:3, 3]])
            chi2.append(error @ np.linalg.solve(pose.covariance, error))
        assert 4.5 < np.mean(chi2) < 7.5

    def test_unknown_sigmas_scale_covariance_by_residual(self, rng):
        """Without sigmas (or with NaN ones) the covariance comes from the residual and the weights are equal."""
        dots = targets.nominal_dots("020711")
        points = LOCAL.project(geometry.transform_points(_M2C(10.0, 0.0, 0.0), dots)) + rng.normal(0.0, 0.5, (8, 2))
        plain = estimate_pose(points, dots, LOCAL)
        nan_sigmas = estimate_pose(points, dots, LOCAL, np.full(8, np.nan))
        np.testing.assert_allclose(plain.M2C, nan_sigmas.M2C)
        np.testing.assert_allclose(plain.covariance, nan_sigmas.covariance)
        quieter = estimate_pose(LOCAL.project(geometry.transform_points(_M2C(10.0, 0.0, 0.0), dots)) + rng.normal(0.0, 0.05, (8, 2)), dots, LOCAL)
        assert plain.translation_sigma_mm[2] > 3.0 * quieter.translation_sigma_mm[2]


class TestEllipseBias:
    def test_ellipse_centres_match_the_renderer(self, rng):
        """Predicted ellipse centres agree with the renderer's exact image conics (pinhole and distorted)."""
        target = targets.CodedTarget.manufactured("051113", rng)
        M2C = _M2C(50.0, 30.0, 45.0, (30.0, 20.0, 280.0))
        discs = target_discs(target, M2C)
        for camera in (PINHOLE, LOCAL):
            truth = distort_pixels(camera, np.array([projected_ellipse(camera, IDENTITY, d).centre_px for d in discs]))
            np.testing.assert_allclose(ellipse_centres(M2C, target.dots_mm, 2.5, camera), truth, atol=2e-3)
        truth = np.array([projected_ellipse(PINHOLE, IDENTITY, d).centre_px for d in discs])
        np.testing.assert_allclose(ellipse_centres(M2C, target.dots_mm, 2.5, PINHOLE), truth, atol=1e-8)

    def test_bias_correction_removes_the_pose_error(self, rng):
        """Fed exact ellipse centres of a 45 deg tilted target, the corrected pose is near exact, the raw one is not."""
        target = targets.CodedTarget.manufactured("030814", rng)
        M2C = _M2C(45.0, 0.0, 0.0)
        discs = target_discs(target, M2C)
        points = distort_pixels(LOCAL, np.array([projected_ellipse(LOCAL, IDENTITY, d).centre_px for d in discs]))
        raw_t, raw_r = _errors(estimate_pose(points, target.dots_mm, LOCAL).M2C, M2C)
        fixed_t, fixed_r = _errors(estimate_pose(points, target.dots_mm, LOCAL, dot_diameter_mm=5.0).M2C, M2C)
        assert raw_t > 0.005 or raw_r > 0.005
        assert fixed_t < 0.2 * raw_t and fixed_t < 0.002
        assert fixed_r < 0.2 * raw_r and fixed_r < 0.001


class TestLocateTarget:
    def test_rendered_frame(self, rng):
        """A rendered local frame at 0.3 m gives the pose within 0.03 mm and 0.02 deg."""
        target = targets.CodedTarget.manufactured("040913", rng)
        M2C = _M2C(25.0, 120.0, -60.0, (-15.0, 10.0, 300.0))
        image = render(LOCAL, IDENTITY, target_discs(target, M2C), rng)
        found = locate_target(image, LOCAL, "040913", target.dots_mm)
        assert found is not None
        detection, pose = found
        assert detection.code == "040913"
        t_err, r_err = _errors(pose.M2C, M2C)
        assert t_err < 0.03 and r_err < 0.02
        assert pose.reprojection_rms_px < 0.1

    def test_absent_or_repeated_code_gives_none(self, rng):
        """A code that is not in the frame, or is there twice, gives None."""
        target = targets.CodedTarget.manufactured("040913", rng)
        discs = target_discs(target, _M2C(0, 0, 0, (-40.0, 0.0, 320.0))) + target_discs(target, _M2C(0, 0, 0, (40.0, 0.0, 320.0)))
        image = render(LOCAL, IDENTITY, discs, rng)
        assert locate_target(image, LOCAL, "010203", target.dots_mm) is None
        assert locate_target(image, LOCAL, "040913", target.dots_mm) is None

    def test_image_must_match_the_camera(self):
        """An image of another size than the camera's intrinsics is refused."""
        with pytest.raises(ValueError, match=r"expected 2048 x 2448 pixels \(rows x columns\) to match camera 'local', got 1024 x 1224"):
            locate_target(np.zeros((1024, 1224), np.uint8), LOCAL, "040913", targets.nominal_dots("040913"))

    def test_bad_image_type(self):
        """A colour frame is refused before anything else."""
        with pytest.raises(ValueError, match=r"expected a 2-D \(single-channel\) image"):
            locate_target(np.zeros((2048, 2448, 3), np.uint8), LOCAL, "040913", targets.nominal_dots("040913"))


class TestBadInput:
    def test_mismatched_points_and_dots(self):
        """Image points and dots must pair up."""
        with pytest.raises(ValueError, match=r"expected dots_mm with shape \(8, 3\) to match the image points, got shape \(7, 3\)"):
            estimate_pose(np.zeros((8, 2)), np.zeros((7, 3)), LOCAL)

    def test_too_few_points(self):
        """Three points are not enough."""
        with pytest.raises(ValueError, match=r"expected image points with shape \(N, 2\), N >= 4, got shape \(3, 2\)"):
            estimate_pose(np.zeros((3, 2)), np.zeros((3, 3)), LOCAL)

    def test_negative_sigma(self):
        """Sigmas must be positive."""
        dots = targets.nominal_dots("020711")
        points = LOCAL.project(geometry.transform_points(_M2C(0, 0, 0), dots))
        with pytest.raises(ValueError, match="expected positive centre sigmas"):
            estimate_pose(points, dots, LOCAL, np.r_[np.full(7, 0.02), -0.02])

    def test_bad_dot_diameter(self):
        """A dot diameter must be positive."""
        dots = targets.nominal_dots("020711")
        points = LOCAL.project(geometry.transform_points(_M2C(0, 0, 0), dots))
        with pytest.raises(ValueError, match="expected a positive dot diameter in mm, got 0"):
            estimate_pose(points, dots, LOCAL, dot_diameter_mm=0.0)


class TestSightFromImage:
    """Where a target is from its image alone: the ray through its dots' mean, as long as the depth the
    affine map of dots onto image gives (focal length over its larger singular value)."""

    def test_a_target_facing_the_camera_is_placed_at_its_centre_and_depth(self):
        from skills.vision.pose import sight_from_image

        dots = targets.nominal_dots("031012")
        M2C = _M2C(0.0, 0.0, 30.0, centre=(40.0, -25.0, 800.0))
        points = PINHOLE.project(geometry.transform_points(M2C, dots))
        sight = sight_from_image(points, dots, PINHOLE.K)
        centre = geometry.transform_points(M2C, dots).mean(axis=0)
        np.testing.assert_allclose(sight, centre, atol=1e-6)

    def test_a_tilted_target_keeps_its_depth_within_a_few_mm(self):
        """Tilted 40 deg at 800 mm: the larger singular value still gives the depth (the smaller one shrinks);
        the perspective across the target leaves about 1 mm."""
        from skills.vision.pose import sight_from_image

        dots = targets.nominal_dots("031012")
        M2C = _M2C(40.0, 60.0, 0.0, centre=(0.0, 0.0, 800.0))
        sight = sight_from_image(PINHOLE.project(geometry.transform_points(M2C, dots)), dots, PINHOLE.K)
        centre = geometry.transform_points(M2C, dots).mean(axis=0)
        assert abs(sight[2] - centre[2]) < 2.0 and np.linalg.norm(sight[:2] - centre[:2]) < 0.5  # 1.05 and 0.14 mm measured

    def test_points_that_do_not_match_the_dots_give_nothing(self):
        from skills.vision.pose import sight_from_image

        dots = targets.nominal_dots("031012")
        points = PINHOLE.project(geometry.transform_points(_M2C(0.0, 0.0, 0.0), dots))
        assert sight_from_image(points[:7], dots, PINHOLE.K) is None
        assert sight_from_image(points[:2], dots[:2], PINHOLE.K) is None
        assert sight_from_image(points[:3], dots[:3], PINHOLE.K) is not None


class TestMeasureDetection:
    """measure_detection on a decoded target's points: the pose, which dots it used, and its refusals."""

    @staticmethod
    def detection(points, sigmas=0.05):
        from skills.vision.decode import Detection

        return Detection("020711", np.asarray(points, float), np.full(len(points), sigmas), np.eye(3), 0.0)

    def test_a_clean_target_is_measured_from_all_its_dots(self, rng):
        dots = targets.nominal_dots("020711")
        M2C = _M2C(30.0, 40.0, 10.0, (10.0, 5.0, 320.0))
        points = LOCAL.project(geometry.transform_points(M2C, dots))  # the dots' centres, not ellipse centres
        pose, reason = measure_detection(self.detection(points), dots, LOCAL, dot_diameter_mm=None)
        assert reason == "" and pose is not None
        t_err, r_err = _errors(pose.M2C, M2C)
        assert t_err < 1e-5 and r_err < 1e-7
        corrected, _ = measure_detection(self.detection(points), dots, LOCAL)  # taken as ellipse centres of 5 mm dots
        assert _errors(corrected.M2C, M2C)[0] > 1e-3
        assert pose.used.dtype == bool and pose.used.tolist() == [True] * 8

    def test_too_few_dots_are_refused(self):
        dots = targets.nominal_dots("020711")[:5]
        points = LOCAL.project(geometry.transform_points(_M2C(10.0, 0.0, 0.0), dots))
        pose, reason = measure_detection(self.detection(points), dots, LOCAL)
        assert pose is None and reason == "5 clean dots of 5 (at least 6 needed)"

    def test_a_rotation_too_uncertain_is_refused_with_its_sigma(self):
        dots = targets.nominal_dots("020711")
        points = LOCAL.project(geometry.transform_points(_M2C(30.0, 40.0, 10.0), dots))
        pose, reason = measure_detection(self.detection(points, sigmas=0.2), dots, LOCAL, max_rotation_sigma_deg=0.001)
        assert pose is None
        assert re.fullmatch(r"rotation too uncertain: one sigma \d+\.\d\d deg \(at most 0\.001\)", reason)
        pose, reason = measure_detection(self.detection(points, sigmas=0.2), dots, LOCAL)
        assert pose is not None and reason == ""


class TestPoseInputs:
    """estimate_pose's refusals, each with what it expected and found, and the sigmas it falls back from."""

    dots = targets.nominal_dots("020711")

    def points(self):
        return LOCAL.project(geometry.transform_points(_M2C(20.0, 10.0, 0.0), self.dots))

    @pytest.mark.parametrize(("points", "dots", "sigmas", "message"), [
        (np.zeros((8, 3)), None, None, r"^estimate_pose: expected image points with shape \(N, 2\), N >= 4, got shape \(8, 3\)$"),
        (np.zeros(16), None, None, r"^estimate_pose: expected image points with shape \(N, 2\), N >= 4, got shape \(16,\)$"),
        (None, np.zeros((8, 2)), None, r"^estimate_pose: expected dots_mm with shape \(8, 3\) to match the image points, got shape \(8, 2\)$"),
        (None, None, np.full(7, 0.1), r"^estimate_pose: expected 8 centre sigmas, got 7$"),
        (None, None, np.array([0.1] * 7 + [-0.1]), r"^estimate_pose: expected positive centre sigmas, got \[0.1, .*, -0.1\]$"),
    ])
    def test_bad_inputs(self, points, dots, sigmas, message):
        with pytest.raises(ValueError, match=message):
            estimate_pose(self.points() if points is None else points, self.dots if dots is None else dots, LOCAL, sigmas)

    @pytest.mark.parametrize(("which", "shape"), [("image points", "coincide"), ("image points", "lie on one line"),
                                                  ("dots_mm", "coincide"), ("dots_mm", "lie on one line")])
    def test_degenerate_points_or_dots(self, which, shape):
        """Points or dots on one line, or all at one place, are a ValueError that says so: never OpenCV's
        assertion from inside SQPnP or numpy's failed SVD (what a caller catching ValueError would miss)."""
        points, dots = self.points(), self.dots.copy()
        values = points if which == "image points" else dots
        if shape == "coincide":
            values[:] = values[0]
        else:
            values[:] = values[0] + np.outer(np.linspace(0.0, 1.0, len(values)), values[-1] - values[0])
        unit = "px" if which == "image points" else "mm"
        # Coincident: both spreads at rounding level; on a line: the first one long (tens of px or mm).
        spreads = r"\S+ and \S+" if shape == "coincide" else r"[1-9]\d+(\.\d+)? and \S+"
        with pytest.raises(ValueError, match=rf"^estimate_pose: expected {which} not all on one line, got 8 that {shape} "
                                             rf"\(spreads {spreads} {unit}\): no pose can be solved from them$"):
            estimate_pose(points, dots, LOCAL)

    def test_a_line_off_by_a_hundred_millionth_of_a_pixel_is_still_a_line(self):
        """Points 1e-8 px off a 400 px line: the second spread is below 1e-9 of the first, refused as a
        line, with the spread found (what double precision cannot tell from one)."""
        along = np.linspace(100.0, 500.0, len(self.dots))
        points = np.c_[along, np.full(len(self.dots), 300.0)]
        points[::2, 1] += 1e-8
        with pytest.raises(ValueError, match=r"got 8 that lie on one line \(spreads 370 and 1\.\d+e-08 px\)"):
            estimate_pose(points, self.dots, LOCAL)

    def test_non_finite_points_or_dots(self):
        bad_points, bad_dots = self.points(), self.dots.copy()
        bad_points[2, 0], bad_dots[2, 0] = np.inf, np.nan
        for points, dots in ((bad_points, self.dots), (self.points(), bad_dots)):
            with pytest.raises(ValueError, match=r"^estimate_pose: expected finite image points and dot coordinates, got NaN or infinity$"):
                estimate_pose(points, dots, LOCAL)

    def test_non_finite_sigmas_fall_back_to_equal_weights(self):
        """Sigmas with a NaN (decoded from bare points) weigh the dots equally, like no sigmas."""
        with_nan = estimate_pose(self.points(), self.dots, LOCAL, np.full(8, np.nan))
        without = estimate_pose(self.points(), self.dots, LOCAL)
        np.testing.assert_allclose(with_nan.M2C, without.M2C, atol=1e-9)
        np.testing.assert_allclose(with_nan.covariance, without.covariance, rtol=1e-9)


@settings(max_examples=40, deadline=None)
@given(st.floats(1e-12, 1.0), st.integers(0, 2**32 - 1))
def test_nearly_collinear_points_give_a_pose_or_a_value_error(scatter_px, seed):
    """Points a hair off one line: a pose, or a ValueError, and nothing else."""
    dots = targets.nominal_dots("020711")
    rng = np.random.default_rng(seed)
    along = np.linspace(100.0, 900.0, len(dots))
    points = np.c_[along, 500.0 + 0.3 * along] + rng.normal(0.0, scatter_px, (len(dots), 2))
    try:
        estimate_pose(points, dots, LOCAL)
    except ValueError:
        pass
