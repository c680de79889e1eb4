"""Calibration maths: dot boards, intrinsics, hand-eye (AX = XB), two-camera extrinsic (AX = ZB).

Modules, one concept each:
- :mod:`board`: dot-grid boards (geometry, orientation mark, plates) and their detection in pixels;
- :mod:`intrinsics`: ``cv2.calibrateCamera`` with view rejection, then ellipse-centre refinement;
- :mod:`robot_world`: ``G2P`` from two fixed boards (``cv2.calibrateRobotWorldHandEye``, refined);
- :mod:`handeye`: ``F2P`` from reported flange poses (``cv2.calibrateHandEye``, refined);
- :mod:`refine`: the reprojection models and least-squares refinements with covariance;
- :mod:`poses`: planning calibration poses that keep boards in view and spread rotations.
"""

from skills.vision.calibration.board import GLOBAL_BOARD, LOCAL_BOARD, BoardDetection, DotBoard, detect_board, solve_board_pose
from skills.vision.calibration.handeye import DegeneratePoseSet, HandEyeResult, calibrate_hand_eye, solve_ax_xb
from skills.vision.calibration.intrinsics import IntrinsicsResult, ViewRejection, calibrate_intrinsics
from skills.vision.calibration.poses import BoardView, PlannedPose, PosePlan, SkippedPose, plan_calibration_poses
from skills.vision.calibration.refine import TransformStd, project_dots
from skills.vision.calibration.robot_world import RobotWorldResult, calibrate_G2P, solve_ax_zb

__all__ = [
    "GLOBAL_BOARD", "LOCAL_BOARD", "BoardDetection", "BoardView", "DegeneratePoseSet", "DotBoard", "HandEyeResult",
    "IntrinsicsResult", "PlannedPose", "PosePlan", "RobotWorldResult", "SkippedPose", "TransformStd", "ViewRejection",
    "calibrate_G2P", "calibrate_hand_eye", "calibrate_intrinsics", "detect_board", "plan_calibration_poses",
    "project_dots", "solve_ax_xb", "solve_ax_zb", "solve_board_pose",
]
