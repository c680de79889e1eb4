"""Dot boards: geometry, orientation, and detection in rendered frames (no ground truth to the detector)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from skills import geometry
from skills.sim.boards import board_discs
from skills.sim.render import render
from skills.vision.calibration.board import GLOBAL_BOARD, LOCAL_BOARD, DotBoard, detect_board, hidden_by_plate, solve_board_pose
from skills.vision.calibration.refine import project_dots
from skills.vision.camera import CameraModel

LOCAL = CameraModel.from_lens("local", 8.12, 300.0, principal_offset_px=(35.8, 40.1), dist=(-0.04, 0.006, -0.0002, 0.0003, 0.0))
FACING = np.diag([1.0, -1.0, -1.0])


def board_pose(board: DotBoard, distance_mm: float, rotvec=(0.0, 0.0, 0.0)) -> np.ndarray:
    """board2C of a board centred ahead, facing the camera, turned by ``rotvec`` about its centre."""
    centre = board.centre_mm()
    C2board = geometry.make_transform(np.eye(3), centre) @ geometry.from_rotvec(rotvec, (0, 0, 0)) @ geometry.make_transform(FACING, (0.0, 0.0, distance_mm))
    return geometry.invert(C2board)


def frame(discs, seed=1) -> np.ndarray:
    """Render discs given in the camera frame (W = C)."""
    return render(LOCAL, np.eye(4), discs, np.random.default_rng(seed))


class TestGeometry:
    def test_points_are_row_major_at_the_pitch(self):
        """Index row * cols + col holds (col * pitch, row * pitch, 0)."""
        points = LOCAL_BOARD.points_mm()
        assert points.shape == (63, 3)
        np.testing.assert_allclose(points[1 * 9 + 4], (100.0, 25.0, 0.0))
        np.testing.assert_allclose(LOCAL_BOARD.centre_mm(), (100.0, 75.0, 0.0))

    def test_the_mark_is_the_one_bigger_dot(self):
        """Dot (row 0, col 1) carries the mark diameter, every other dot the normal one."""
        diameters = GLOBAL_BOARD.diameters_mm()
        assert diameters[GLOBAL_BOARD.mark_index] == GLOBAL_BOARD.mark_diameter_mm
        assert np.sum(diameters != GLOBAL_BOARD.dot_diameter_mm) == 1

    @pytest.mark.parametrize(
        ("kwargs", "message"),
        [
            ({"rows": 5, "cols": 5}, "rows != cols"),
            ({"mark_diameter_mm": 6.0}, "dot diameter < mark diameter < pitch"),
        ],
    )
    def test_ambiguous_boards_are_refused(self, kwargs, message):
        """A square grid or a mark no bigger than the dots could be read in more than one order."""
        spec = {"name": "b", "rows": 4, "cols": 5, "pitch_mm": 20.0, "dot_diameter_mm": 8.0, "mark_diameter_mm": 12.0} | kwargs
        with pytest.raises(ValueError, match=message):
            DotBoard(**spec)

    def test_a_plate_hides_what_is_behind_it_only(self):
        """A sight line through the plate is blocked; one beside it, or to the plate's own dots, is not."""
        board2W = geometry.make_transform(FACING, (-100.0, 75.0, 300.0))  # LOCAL_BOARD centred on the z axis
        eye = np.zeros(3)
        behind, beside = (0.0, 0.0, 1500.0), (800.0, 0.0, 1500.0)
        own = geometry.transform_points(board2W, LOCAL_BOARD.points_mm()[:3])
        hidden = hidden_by_plate(eye, np.vstack([behind, beside, own]), LOCAL_BOARD, board2W)
        assert hidden.tolist() == [True, False, False, False, False]


class TestDetection:
    def test_tilted_board_is_found_in_order_to_hundredths_of_a_pixel(self):
        """A 25-degree tilted board is detected in board order within 0.06 px of the ellipse centres."""
        board2C = board_pose(LOCAL_BOARD, 300.0, np.radians([15.0, -20.0, 30.0]))
        detection = detect_board(frame(board_discs(LOCAL_BOARD, board2C)), LOCAL_BOARD)
        assert detection.ok, detection.reason
        error = np.linalg.norm(detection.points_px - project_dots(LOCAL, board2C, LOCAL_BOARD), axis=1)
        assert error.max() < 0.06
        assert detection.blur_px < 2.0

    def test_board_turned_upside_down_keeps_its_order(self):
        """Turned 180 degrees in its plane, the board's first dot is still found first (the mark decides)."""
        board2C = board_pose(LOCAL_BOARD, 300.0, (0.0, 0.0, np.pi))
        detection = detect_board(frame(board_discs(LOCAL_BOARD, board2C)), LOCAL_BOARD)
        assert detection.ok, detection.reason
        np.testing.assert_allclose(detection.points_px, project_dots(LOCAL, board2C, LOCAL_BOARD), atol=0.1)
        pose = solve_board_pose(LOCAL, LOCAL_BOARD, detection.points_px)
        assert np.degrees(geometry.rotation_angle(pose[:3, :3] @ board2C[:3, :3].T)) < 0.05

    def test_other_board_in_view_is_neither_confused_nor_in_the_way(self):
        """With the far board beside it (defocused), the near board is found, and the far one refused."""
        near2C = board_pose(LOCAL_BOARD, 300.0, np.radians([5.0, 8.0, 0.0]))
        far2C = geometry.make_transform(FACING, (-1250.0, -225.0, 1500.0))  # left of the near board, not behind it
        image = frame(board_discs(LOCAL_BOARD, near2C) + board_discs(GLOBAL_BOARD, far2C))
        near = detect_board(image, LOCAL_BOARD)
        assert near.ok, near.reason
        np.testing.assert_allclose(near.points_px, project_dots(LOCAL, near2C, LOCAL_BOARD), atol=0.1)
        assert not detect_board(image, GLOBAL_BOARD).ok

    def test_board_partly_out_of_view_is_not_found_with_a_reason(self):
        """A board cut by the image border is refused, and the reason says how many dots were seen."""
        board2C = geometry.make_transform(np.eye(3), (90.0, 0.0, 0.0)) @ board_pose(LOCAL_BOARD, 300.0)
        detection = detect_board(frame(board_discs(LOCAL_BOARD, board2C)), LOCAL_BOARD)
        assert not detection.ok
        assert "dots" in detection.reason

    def test_wrong_image_type_is_refused(self):
        """A float image is not a camera frame."""
        with pytest.raises(ValueError, match="2-D uint8 image"):
            detect_board(np.zeros((10, 10)), LOCAL_BOARD)


def test_board_pose_needs_every_point():
    """PnP on a board wants all its dots, in order."""
    with pytest.raises(ValueError, match="expected 63 image points"):
        solve_board_pose(LOCAL, LOCAL_BOARD, np.zeros((60, 2)))


def test_rotation_helper_turns_about_the_centre():
    """The test helper keeps the board centre on the optical axis (sanity of the fixture)."""
    board2C = board_pose(LOCAL_BOARD, 300.0, Rotation.from_euler("x", 20, degrees=True).as_rotvec())
    centre = geometry.transform_points(board2C, LOCAL_BOARD.centre_mm()[None])[0]
    np.testing.assert_allclose(centre, (0.0, 0.0, 300.0), atol=1e-9)
