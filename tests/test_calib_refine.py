"""Reprojection refinement: the ellipse-centre model and the AX = ZB, AX = XB and intrinsics bundles."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from skills import geometry
from skills.vision.calibration.board import DotBoard, solve_board_pose
from skills.vision.calibration.handeye import calibrate_hand_eye
from skills.vision.calibration.refine import ellipse_centres, project_dots, refine_hand_eye, refine_intrinsics, refine_robot_world
from skills.vision.calibration.robot_world import calibrate_G2P
from skills.vision.camera import CameraModel

# Small boards keep the bundles fast; the geometry is that of the rig (0.3 m and 1.5 m).
NEAR_BOARD = DotBoard("near", rows=4, cols=5, pitch_mm=40.0, dot_diameter_mm=10.0, mark_diameter_mm=15.0)
FAR_BOARD = DotBoard("far", rows=4, cols=5, pitch_mm=120.0, dot_diameter_mm=36.0, mark_diameter_mm=54.0)
LOCAL = CameraModel.from_lens("local", 8.12, 300.0, principal_offset_px=(35.8, 40.1), dist=(-0.04, 0.006, -0.0002, 0.0003, 0.0))
GLOBAL = CameraModel.from_lens("global", 6.05, 1500.0, principal_offset_px=(-6.3, 4.8), dist=(-0.08, 0.011, 0.0004, -0.0003, 0.0))
FACING = np.diag([1.0, -1.0, -1.0])


def board_in_front(board: DotBoard, distance_mm: float, rotvec=(0.0, 0.0, 0.0), offset=(0.0, 0.0)) -> np.ndarray:
    """board2C: the camera ``distance_mm`` above the board centre (shifted by ``offset``), turned about the centre."""
    centre = board.centre_mm()
    nominal = geometry.make_transform(FACING, centre + (offset[0], offset[1], distance_mm))
    turn = geometry.make_transform(np.eye(3), centre) @ geometry.from_rotvec(rotvec, (0.0, 0.0, 0.0)) @ geometry.make_transform(np.eye(3), -centre)
    return geometry.invert(turn @ nominal)


def rig_scene(rng, n=10):
    """True G2P, F2P, board poses and, per pose, F2B, boardP2P and boardG2G (the rig turns about the near board)."""
    F2P = geometry.invert(geometry.from_rotvec(np.radians([0.3, -0.2, 0.2]), (75.0, 0.0, 60.0)))
    G2F = geometry.from_rotvec(np.radians([-0.3, 1.4, -0.2]), (-85.0, 0.0, 70.0))
    G2P = F2P @ G2F
    F2B0 = geometry.make_transform(np.column_stack([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]]), (600.0, 0.0, 700.0))
    near2B = F2B0 @ geometry.invert(F2P) @ board_in_front(NEAR_BOARD, 300.0)
    far2B = F2B0 @ G2F @ board_in_front(FAR_BOARD, 1500.0, offset=(-200.0, 0.0))
    poses = []
    for k in range(n):
        axis = np.array([np.cos(2.4 * k), np.sin(2.4 * k), 0.0])
        turn = axis * np.radians(12.0) * (0.6 + 0.4 * rng.random()) + np.array([0.0, 0.0, rng.uniform(-0.3, 0.3)])
        boardP2P = board_in_front(NEAR_BOARD, 300.0 * rng.uniform(0.95, 1.05), turn)
        F2B = near2B @ geometry.invert(boardP2P) @ F2P
        boardG2G = geometry.invert(F2B @ G2F) @ far2B
        poses.append((F2B, boardP2P, boardG2G))
    return G2P, F2P, near2B, far2B, poses


def observe(camera, board, board2C, rng, noise_px):
    return project_dots(camera, board2C, board) + rng.normal(0.0, noise_px, (board.count, 2))


def angle_deg(A, B) -> float:
    return float(np.degrees(geometry.rotation_angle(A[:3, :3] @ B[:3, :3].T)))


class TestEllipseCentres:
    def test_fronto_parallel_circle_centre_is_its_projection(self):
        """A circle facing the camera squarely images to a circle around the projected centre."""
        board2C = geometry.make_transform(FACING, (10.0, -20.0, 300.0))
        points = np.array([[0.0, 0.0, 0.0]])
        np.testing.assert_allclose(ellipse_centres(board2C, points, [5.0]), ellipse_centres(board2C, points, None), atol=1e-15)

    def test_tilted_circle_matches_a_conic_fitted_to_its_rim(self):
        """The closed-form centre equals the centre of the conic through the projected rim, to 1e-12."""
        board2C = geometry.make_transform(Rotation.from_rotvec((0.5, -0.3, 0.2)).as_matrix() @ FACING, (40.0, 30.0, 250.0))
        centre, radius = np.array([20.0, -10.0, 0.0]), 6.0
        angles = np.linspace(0.0, 2.0 * np.pi, 40, endpoint=False)
        rim = centre + radius * np.column_stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)])
        p = geometry.transform_points(board2C, rim)
        x, y = p[:, 0] / p[:, 2], p[:, 1] / p[:, 2]
        design = np.column_stack([x * x, x * y, y * y, x, y, np.ones_like(x)])
        a, b, c, d, e, f = np.linalg.svd(design)[2][-1]
        conic_centre = np.linalg.solve([[2 * a, b], [b, 2 * c]], [-d, -e])
        np.testing.assert_allclose(ellipse_centres(board2C, centre[None], [radius])[0], conic_centre, atol=1e-12)
        # ...and differs from the projected centre by a visible amount at this tilt.
        offset = np.linalg.norm(ellipse_centres(board2C, centre[None], None)[0] - conic_centre) * LOCAL.focal_px
        assert offset > 0.05


class TestRefineRobotWorld:
    def test_noise_free_refinement_is_exact(self, rng):
        """From a guess 0.5 deg and 5 mm off, noise-free views give G2P back to 1e-9."""
        G2P, _, near2B, far2B, poses = rig_scene(rng)
        local = [observe(LOCAL, NEAR_BOARD, p[1], rng, 0.0) for p in poses]
        far = [observe(GLOBAL, FAR_BOARD, p[2], rng, 0.0) for p in poses]
        Z = geometry.invert(near2B) @ far2B
        guess = geometry.from_rotvec(np.radians([0.5, 0.0, -0.3]), (5.0, -3.0, 2.0)) @ G2P
        refined = refine_robot_world(NEAR_BOARD, local, LOCAL, FAR_BOARD, far, GLOBAL, guess, geometry.from_rotvec((0.0, 0.01, 0.0), (20.0, 0.0, 0.0)) @ Z, [p[1] for p in poses])
        np.testing.assert_allclose(refined.G2P, G2P, atol=1e-9)
        np.testing.assert_allclose(refined.boardG2boardP, Z, atol=1e-7)
        assert refined.rms_px_global < 1e-8

    def test_noisy_calibration_is_accurate_and_its_sigma_honest(self, rng):
        """With 0.02 px noise, calibrate_G2P lands within 0.005 deg and 0.1 mm, inside 4 sigma."""
        G2P, _, _, _, poses = rig_scene(rng, n=12)
        local = [observe(LOCAL, NEAR_BOARD, p[1], rng, 0.02) for p in poses]
        far = [observe(GLOBAL, FAR_BOARD, p[2], rng, 0.02) for p in poses]
        result = calibrate_G2P(NEAR_BOARD, local, LOCAL, FAR_BOARD, far, GLOBAL)
        translation_error = np.abs(result.G2P[:3, 3] - G2P[:3, 3])
        assert angle_deg(result.G2P, G2P) < 0.005
        assert np.linalg.norm(translation_error) < 0.1
        assert np.all(translation_error < 4.0 * result.G2P_std.translation_mm)
        assert 0.015 < result.rms_px_local < 0.035


class TestRefineHandEye:
    def test_noise_free_refinement_is_exact(self, rng):
        """Exact flange poses and noise-free views give F2P back to 1e-9, with or without a robot prior."""
        _, F2P, near2B, _, poses = rig_scene(rng)
        local = [observe(LOCAL, NEAR_BOARD, p[1], rng, 0.0) for p in poses]
        F2B = [p[0] for p in poses]
        guess = geometry.from_rotvec(np.radians([0.3, 0.2, 0.0]), (2.0, -1.0, 3.0)) @ F2P
        for prior in (None, (np.radians(0.005), 0.05)):
            refined = refine_hand_eye(NEAR_BOARD, local, LOCAL, F2B, guess, near2B @ geometry.from_rotvec((0, 0, 0.01), (3.0, 0, 0)), prior)
            np.testing.assert_allclose(refined.F2P, F2P, atol=1e-9)

    def test_robot_prior_beats_trusting_noisy_poses(self, rng):
        """With 0.05 mm / 0.005 deg arm noise, the prior-weighted refinement is no worse than OpenCV's TSAI."""
        _, F2P, _, _, poses = rig_scene(rng, n=15)
        local = [observe(LOCAL, NEAR_BOARD, p[1], rng, 0.01) for p in poses]
        F2B = [p[0] @ geometry.from_rotvec(rng.normal(size=3) * np.radians(0.005), rng.normal(size=3) * 0.05) for p in poses]
        result = calibrate_hand_eye(NEAR_BOARD, local, LOCAL, F2B, "TSAI", pixel_sigma_px=0.01)
        refined = np.linalg.norm(result.F2P[:3, 3] - F2P[:3, 3])
        initial = np.linalg.norm(result.F2P_initial[:3, 3] - F2P[:3, 3])
        assert refined < 0.2
        assert refined <= initial * 1.05
        assert set(result.F2P_by_method) == {"TSAI", "PARK", "HORAUD", "ANDREFF", "DANIILIDIS"}


class TestRefineIntrinsics:
    def test_noise_free_refinement_recovers_the_camera(self, rng):
        """From a guess 1 % off in focal length, noise-free views give K and distortion back."""
        views, poses = [], []
        for k in range(8):
            turn = np.array([np.cos(2.4 * k), np.sin(2.4 * k), 0.0]) * np.radians(20.0)
            board2C = board_in_front(NEAR_BOARD, 320.0, turn, offset=(rng.uniform(-60, 60), rng.uniform(-50, 50)))
            views.append(observe(LOCAL, NEAR_BOARD, board2C, rng, 0.0))
            poses.append(board2C)
        K0 = LOCAL.K.copy()
        K0[0, 0] *= 1.01
        K0[1, 1] *= 1.01
        start = [solve_board_pose(CameraModel("guess", LOCAL.width, LOCAL.height, K0, np.zeros(5)), NEAR_BOARD, v) for v in views]
        refined = refine_intrinsics(NEAR_BOARD, views, (LOCAL.width, LOCAL.height), K0, np.zeros(5), start)
        np.testing.assert_allclose(refined.K, LOCAL.K, rtol=1e-8)
        np.testing.assert_allclose(refined.dist, LOCAL.dist, atol=1e-7)
        assert refined.rms_px < 1e-6

    def test_mismatched_inputs_are_refused(self):
        """Mismatched inputs are refused before any work."""
        with pytest.raises(ValueError, match="expected as many global views"):
            refine_robot_world(NEAR_BOARD, [np.zeros((20, 2))] * 3, LOCAL, FAR_BOARD, [np.zeros((20, 2))] * 2, GLOBAL, np.eye(4), np.eye(4), [np.eye(4)] * 3)
