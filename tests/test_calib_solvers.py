"""Closed-form AX = XB (hand-eye F2P) and AX = ZB (two-camera G2P) on synthetic transforms."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from skills import geometry
from skills.vision.calibration.handeye import HAND_EYE_METHODS, DegeneratePoseSet, check_rotation_spread, solve_ax_xb
from skills.vision.calibration.robot_world import ROBOT_WORLD_METHODS, solve_ax_zb


def random_transform(rng: np.random.Generator, angle_rad: float = np.pi, spread_mm: float = 300.0) -> np.ndarray:
    return geometry.make_transform(Rotation.from_rotvec(rng.normal(size=3) * angle_rad / 2.0), rng.normal(0.0, spread_mm, 3))


def hand_eye_data(rng, n=10, noise=(0.0, 0.0)):
    """F2P, board2B and per-pose (F2B, board2P) with optional noise on the board poses (rad, mm)."""
    F2P = random_transform(rng)
    board2B = random_transform(rng)
    F2B, board2P = [], []
    for _ in range(n):
        pose = geometry.make_transform(Rotation.from_rotvec(rng.normal(size=3) * 0.35), rng.normal(0.0, 150.0, 3) + (600.0, 0.0, 500.0))
        exact = F2P @ geometry.invert(pose) @ board2B
        jitter = geometry.from_rotvec(rng.normal(size=3) * noise[0], rng.normal(size=3) * noise[1])
        F2B.append(pose)
        board2P.append(jitter @ exact)
    return F2P, board2B, F2B, board2P


def robot_world_data(rng, n=10, noise=(0.0, 0.0)):
    """G2P, boardG2boardP and per-pose (boardP2P, boardG2G) with optional noise on boardG2G."""
    G2P = random_transform(rng)
    Z = random_transform(rng, spread_mm=1500.0)
    boardP2P, boardG2G = [], []
    for _ in range(n):
        A = geometry.make_transform(Rotation.from_rotvec(rng.normal(size=3) * 0.35), rng.normal(0.0, 100.0, 3) + (0.0, 0.0, 300.0))
        jitter = geometry.from_rotvec(rng.normal(size=3) * noise[0], rng.normal(size=3) * noise[1])
        boardP2P.append(A)
        boardG2G.append(jitter @ geometry.invert(G2P) @ A @ Z)
    return G2P, Z, boardP2P, boardG2G


def angle_deg(A, B) -> float:
    return float(np.degrees(geometry.rotation_angle(A[:3, :3] @ B[:3, :3].T)))


class TestHandEye:
    @pytest.mark.parametrize("method", list(HAND_EYE_METHODS))
    def test_noise_free_round_trip_is_exact(self, rng, method):
        """Every OpenCV hand-eye method returns the true F2P from consistent transforms, to 1e-9."""
        F2P, _, F2B, board2P = hand_eye_data(rng)
        np.testing.assert_allclose(solve_ax_xb(F2B, board2P, method), F2P, atol=1e-9)

    def test_noisy_round_trip_within_bounds(self, rng):
        """With 0.01 deg / 0.02 mm noise on the board poses, TSAI stays within 0.05 deg and 0.5 mm."""
        F2P, _, F2B, board2P = hand_eye_data(rng, n=20, noise=(np.radians(0.01), 0.02))
        estimate = solve_ax_xb(F2B, board2P, "TSAI")
        assert angle_deg(estimate, F2P) < 0.05
        assert np.linalg.norm(estimate[:3, 3] - F2P[:3, 3]) < 0.5

    def test_rotations_about_one_axis_are_refused(self, rng):
        """Flange poses that all turn about one axis leave F2P undetermined: refused, naming the axis."""
        F2P = random_transform(rng)
        board2B = random_transform(rng)
        F2B = [geometry.from_rotvec((0.0, 0.0, a), (600.0 + 10 * k, 0.0, 500.0)) for k, a in enumerate(np.linspace(-0.5, 0.5, 8))]
        board2P = [F2P @ geometry.invert(T) @ board2B for T in F2B]
        with pytest.raises(DegeneratePoseSet, match=r"all 8 rotations are about one axis \(0\.000, 0\.000, 1\.000\).*second, non-parallel axis"):
            solve_ax_xb(F2B, board2P)

    def test_too_few_poses_are_refused(self, rng):
        """Two poses give one motion: at least three are needed."""
        _, _, F2B, board2P = hand_eye_data(rng, n=2)
        with pytest.raises(DegeneratePoseSet, match="at least 3 poses"):
            solve_ax_xb(F2B, board2P)

    def test_no_rotation_is_refused(self, rng):
        """Pure translations carry no hand-eye rotation information."""
        F2B = [geometry.make_transform(np.eye(3), (600.0 + 50 * k, 20.0 * k, 500.0)) for k in range(5)]
        with pytest.raises(DegeneratePoseSet, match=r"turn at most 0\.00 deg"):
            check_rotation_spread(F2B, "hand-eye F2P", "the flange frame")

    def test_unknown_method_is_refused(self, rng):
        """A method name that OpenCV does not have is named in the error."""
        _, _, F2B, board2P = hand_eye_data(rng, n=4)
        with pytest.raises(ValueError, match="expected one of TSAI, PARK.*got 'LI'"):
            solve_ax_xb(F2B, board2P, "LI")


class TestRobotWorld:
    @pytest.mark.parametrize("method", list(ROBOT_WORLD_METHODS))
    def test_noise_free_round_trip_is_exact(self, rng, method):
        """LI and SHAH return the true G2P and board relation from general consistent motions, to 1e-9."""
        G2P, Z, A, B = robot_world_data(rng)
        G2P_est, Z_est = solve_ax_zb(A, B, method)
        np.testing.assert_allclose(G2P_est, G2P, atol=1e-9)
        np.testing.assert_allclose(Z_est, Z, atol=1e-9)

    def test_noisy_round_trip_within_bounds(self, rng):
        """With 0.01 deg / 0.02 mm noise, SHAH's G2P stays within 0.05 deg and 1 mm."""
        G2P, _, A, B = robot_world_data(rng, n=20, noise=(np.radians(0.01), 0.02))
        estimate, _ = solve_ax_zb(A, B, "SHAH")
        assert angle_deg(estimate, G2P) < 0.05
        assert np.linalg.norm(estimate[:3, 3] - G2P[:3, 3]) < 1.0

    def test_li_breaks_down_when_the_rig_turns_about_one_point(self, rng):
        """Noise-free, OpenCV's LI misses the translation by far when every pose turns about one point; SHAH does not."""
        G2P, Z = random_transform(rng), random_transform(rng)
        point = np.array([0.0, 0.0, 300.0])
        A = []
        for _ in range(12):
            turn = geometry.make_transform(np.eye(3), point) @ geometry.from_rotvec(rng.normal(size=3) * 0.2, -point)
            A.append(geometry.invert(turn))  # boardP2P of a camera turned about a point of the board
        B = [geometry.invert(G2P) @ a @ Z for a in A]
        try:
            li, _ = solve_ax_zb(A, B, "LI")
            li_error = float(np.linalg.norm(li[:3, 3] - G2P[:3, 3]))
        except cv2.error:
            li_error = np.inf  # sometimes it does not even return
        shah, _ = solve_ax_zb(A, B, "SHAH")
        assert li_error > 1.0
        np.testing.assert_allclose(shah, G2P, atol=1e-8)

    def test_rotations_about_one_axis_are_refused(self, rng):
        """A rig that only turns about one axis cannot fix G2P: refused with a clear message."""
        G2P, Z = random_transform(rng), random_transform(rng)
        A = [geometry.from_rotvec((0.0, a, 0.0), (0.0, 10.0 * a, 300.0)) for a in np.linspace(-0.4, 0.4, 6)]
        B = [geometry.invert(G2P) @ a @ Z for a in A]
        with pytest.raises(DegeneratePoseSet, match="two-camera extrinsic G2P: degenerate pose set: all 6 rotations are about one axis"):
            solve_ax_zb(A, B)

    def test_mismatched_lengths_are_refused(self, rng):
        """One global-board pose per local-board pose, or a clear error."""
        _, _, A, B = robot_world_data(rng, n=5)
        with pytest.raises(ValueError, match="got 5 local and 4 global"):
            solve_ax_zb(A, B[:4])
