"""Calibration pose planning: boards in view, rotations spread, unreachable poses skipped with reasons."""

from __future__ import annotations

import numpy as np

from skills import geometry
from skills.robot.arm import UnreachablePose
from skills.vision.calibration.board import GLOBAL_BOARD, LOCAL_BOARD, hidden_by_plate
from skills.vision.calibration.handeye import check_rotation_spread
from skills.vision.calibration.poses import BoardView, plan_calibration_poses
from skills.vision.camera import CameraModel

LOCAL = CameraModel.from_lens("local", 8.0, 300.0)
GLOBAL = CameraModel.from_lens("global", 6.0, 1500.0)
F2P = geometry.invert(geometry.make_transform(np.eye(3), (75.0, 0.0, 60.0)))
F2G = geometry.invert(geometry.make_transform(np.eye(3), (-85.0, 0.0, 70.0)))
# Flange looking along base +x; the local board 300 mm ahead of the local camera, facing it.
F2B0 = geometry.make_transform(np.column_stack([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]]), (600.0, 0.0, 700.0))
FACING = geometry.make_transform(np.diag([1.0, -1.0, -1.0]), (0.0, 0.0, 0.0))


def facing_board(board, C2B, distance_mm, shift_mm=(0.0, 0.0)) -> np.ndarray:
    C2board = geometry.make_transform(np.eye(3), board.centre_mm() + (shift_mm[0], shift_mm[1], distance_mm)) @ FACING
    return C2B @ geometry.invert(C2board)


LOCAL2B = facing_board(LOCAL_BOARD, F2B0 @ geometry.invert(F2P), 300.0)
GLOBAL2B = facing_board(GLOBAL_BOARD, F2B0 @ geometry.invert(F2G), 1500.0, (300.0, 0.0))  # image left, away from the near board


def in_view(camera, board, board2C, margin=0.0) -> bool:
    points = geometry.transform_points(board2C, board.points_mm())
    pixels = camera.project(points)
    return bool(np.all(points[:, 2] > 0) and np.all(pixels >= margin) and np.all(pixels[:, 0] < camera.width - margin) and np.all(pixels[:, 1] < camera.height - margin))


class TestPlan:
    def test_every_pose_sees_the_board_and_rotations_spread(self, rng):
        """Twenty poses, each with the whole board in view, turning about several axes up to 25 deg."""
        plan = plan_calibration_poses(LOCAL2B, LOCAL, F2P, n=20, rng=rng)
        assert len(plan.poses) == 20 and plan.skipped == ()
        for pose in plan.poses:
            board2P = F2P @ geometry.invert(pose.F2B) @ LOCAL2B
            np.testing.assert_allclose(board2P, pose.board2C, atol=1e-9)
            assert in_view(LOCAL, LOCAL_BOARD, board2P, margin=20.0)
        tilts = np.degrees([p.tilt_rad for p in plan.poses])
        assert tilts[0] == 0.0 and tilts.max() > 20.0 and tilts.max() <= 25.0
        check_rotation_spread([p.F2B for p in plan.poses], "plan", "flange", min_second_axis_rad=np.radians(10.0))

    def test_same_seed_same_plan(self):
        """The plan is a function of the seed."""
        first = plan_calibration_poses(LOCAL2B, LOCAL, F2P, n=5, rng=np.random.default_rng(3))
        second = plan_calibration_poses(LOCAL2B, LOCAL, F2P, n=5, rng=np.random.default_rng(3))
        for a, b in zip(first.poses, second.poses):
            np.testing.assert_array_equal(a.F2B, b.F2B)

    def test_unreachable_poses_are_skipped_with_their_reason(self, rng):
        """A reach check that refuses high poses (by False, a text or an exception) skips them, with reasons."""
        calls = {"n": 0}

        def reach(F2B):
            calls["n"] += 1
            if F2B[2, 3] > 760.0:
                raise UnreachablePose(f"out of reach at z = {F2B[2, 3]:.0f} mm")
            if F2B[2, 3] > 740.0:
                return "wrist limit"
            return F2B[2, 3] > 600.0 or False

        plan = plan_calibration_poses(LOCAL2B, LOCAL, F2P, n=12, rng=rng, reach_check=reach)
        assert len(plan.poses) == 12
        assert plan.skipped, "expected some poses above 740 mm"
        assert all(p.F2B[2, 3] <= 740.0 for p in plan.poses)
        assert all(s.reason.startswith("unreachable") for s in plan.skipped)
        assert any("out of reach at z" in s.reason for s in plan.skipped) or any("wrist limit" in s.reason for s in plan.skipped)
        assert calls["n"] == len(plan.poses) + len(plan.skipped)

    def test_also_visible_board_stays_in_view_and_unhidden(self, rng):
        """With the far board required too, every pose shows it whole to the global camera, not behind the near plate."""
        plan = plan_calibration_poses(
            LOCAL2B, LOCAL, F2P, n=10, rng=rng, also_visible=[BoardView(GLOBAL_BOARD, GLOBAL2B, GLOBAL, F2G)],
            occluders=[(LOCAL_BOARD, LOCAL2B), (GLOBAL_BOARD, GLOBAL2B)],
        )
        assert len(plan.poses) == 10
        for pose in plan.poses:
            G2B = pose.F2B @ geometry.invert(F2G)
            assert in_view(GLOBAL, GLOBAL_BOARD, geometry.invert(G2B) @ GLOBAL2B)
            dots = geometry.transform_points(GLOBAL2B, GLOBAL_BOARD.points_mm())
            assert not hidden_by_plate(G2B[:3, 3], dots, LOCAL_BOARD, LOCAL2B).any()

    def test_pivot_at_the_camera_sweeps_the_board_across_the_image(self, rng):
        """Turning about the camera centre moves the board's image around (coverage for intrinsics)."""
        plan = plan_calibration_poses(LOCAL2B, LOCAL, F2P, n=12, rng=rng, pivot_mm=0.0, max_tilt_rad=np.radians(12.0))
        centres = [LOCAL.project(geometry.transform_points(p.board2C, LOCAL_BOARD.centre_mm()[None]))[0] for p in plan.poses]
        spread = np.ptp(np.array(centres), axis=0)
        assert spread[0] > 250.0 and spread[1] > 250.0
