"""Two-camera extrinsic ``G2P`` without a common field of view (AX = ZB), then refinement.

Two boards are fixed in the cell, one seen by each camera, their relation ``boardG2boardP`` unknown;
the rig moves rigidly. Per pose v::

    G2P @ boardG2G_v = boardP2P_v @ boardG2boardP

which is OpenCV's ``calibrateRobotWorldHandEye`` equation ``world2cam_v @ base2world =
gripper2cam @ base2gripper_v`` with world = board P, cam = local camera, base = board G,
gripper = global camera: it returns base2world = ``boardG2boardP`` and gripper2cam = ``G2P``.
The arm's reported poses are not used at all, so its errors do not enter ``G2P``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np

from skills import geometry
from skills.vision.calibration.board import DotBoard, solve_board_pose
from skills.vision.calibration.handeye import check_rotation_spread, checked_pose_pairs, nearest_rotation
from skills.vision.calibration.refine import TransformStd, project_dots, refine_robot_world
from skills.vision.camera import CameraModel

ROBOT_WORLD_METHODS: dict[str, int] = {
    "LI": cv2.CALIB_ROBOT_WORLD_HAND_EYE_LI,
    "SHAH": cv2.CALIB_ROBOT_WORLD_HAND_EYE_SHAH,
}


def solve_ax_zb(boardP2P: Sequence[np.ndarray], boardG2G: Sequence[np.ndarray], method: str = "LI") -> tuple[np.ndarray, np.ndarray]:
    """Closed-form ``(G2P, boardG2boardP)`` from per-pose board poses in each camera."""
    A, B = checked_pose_pairs(method, ROBOT_WORLD_METHODS, "robot-world G2P", boardP2P, "boardP2P", boardG2G, "boardG2G",
                              "one global-board pose per local-board pose", "local", "global")
    check_rotation_spread([geometry.invert(T) for T in A], "two-camera extrinsic G2P", "the first local-camera frame")
    R_world, t_world, R_cam, t_cam = cv2.calibrateRobotWorldHandEye(
        [T[:3, :3] for T in A], [T[:3, 3].reshape(3, 1) for T in A],
        [T[:3, :3] for T in B], [T[:3, 3].reshape(3, 1) for T in B],
        method=ROBOT_WORLD_METHODS[method],
    )
    G2P = geometry.make_transform(nearest_rotation(R_cam), t_cam.ravel())
    boardG2boardP = geometry.make_transform(nearest_rotation(R_world), t_world.ravel())
    return G2P, boardG2boardP


@dataclass(frozen=True)
class RobotWorldResult:
    """``G2P`` refined, beside OpenCV's closed-form answers from the same data.

    ``G2P_initial`` is the answer of ``initial_method`` (default LI; None if it failed outright,
    see ``failures``); the refinement starts from
    whichever OpenCV answer reprojects best (``start_method``): OpenCV's LI is exact on general
    motions but breaks down when the rig turns about one point (every pose looking at the board
    centre, the usual calibration pattern): noise-free, its translation is then off by decimetres.
    """

    G2P: np.ndarray = field(repr=False)
    G2P_initial: np.ndarray | None = field(repr=False)
    initial_method: str
    start_method: str
    G2P_by_method: dict[str, np.ndarray] = field(repr=False)
    boardG2boardP: np.ndarray = field(repr=False)
    G2P_std: TransformStd
    rms_px_local: float
    rms_px_global: float
    per_view_rms_px_local: np.ndarray = field(repr=False)
    per_view_rms_px_global: np.ndarray = field(repr=False)
    failures: tuple[str, ...] = ()


def calibrate_G2P(
    local_board: DotBoard, local_points: Sequence[np.ndarray], local_camera: CameraModel,
    global_board: DotBoard, global_points: Sequence[np.ndarray], global_camera: CameraModel,
    method: str = "LI",
) -> RobotWorldResult:
    """``G2P`` from simultaneous views: per pose the local board's points and the global board's (N, 2)."""
    if len(local_points) != len(global_points):
        msg = f"calibrate_G2P: expected the same number of local and global views, got {len(local_points)} and {len(global_points)}"
        raise ValueError(msg)
    boardP2P = [solve_board_pose(local_camera, local_board, p) for p in local_points]
    boardG2G = [solve_board_pose(global_camera, global_board, p) for p in global_points]
    if method not in ROBOT_WORLD_METHODS:
        msg = f"robot-world method: expected one of {', '.join(ROBOT_WORLD_METHODS)}, got {method!r}"
        raise ValueError(msg)
    answers, failures = {}, []
    for name in (method, *[m for m in ROBOT_WORLD_METHODS if m != method]):
        try:
            answers[name] = solve_ax_zb(boardP2P, boardG2G, name)
        except cv2.error as error:  # LI can fail outright on poses that turn about one point
            failures.append(f"{name}: {str(error).strip().splitlines()[-1]}")
    if not answers:
        msg = f"two-camera extrinsic G2P: every OpenCV method failed ({'; '.join(failures)})"
        raise ValueError(msg)
    costs = {name: _global_reprojection(global_board, global_points, global_camera, boardP2P, *answer) for name, answer in answers.items()}
    start = min(costs, key=costs.get)
    G2P0, Z0 = answers[start]
    refined = refine_robot_world(local_board, local_points, local_camera, global_board, global_points, global_camera, G2P0, Z0, boardP2P)
    return RobotWorldResult(
        G2P=refined.G2P, G2P_initial=answers[method][0] if method in answers else None, initial_method=method, start_method=start,
        G2P_by_method={name: answer[0] for name, answer in answers.items()}, boardG2boardP=refined.boardG2boardP,
        G2P_std=refined.G2P_std, rms_px_local=refined.rms_px_local, rms_px_global=refined.rms_px_global,
        per_view_rms_px_local=refined.per_view_rms_px_local, per_view_rms_px_global=refined.per_view_rms_px_global,
        failures=tuple(failures),
    )


def _global_reprojection(
    board: DotBoard, points: Sequence[np.ndarray], camera: CameraModel, boardP2P: Sequence[np.ndarray],
    G2P: np.ndarray, boardG2boardP: np.ndarray,
) -> float:
    """Median reprojection error (px) of the global board predicted through ``G2P``; inf if behind."""
    errors = []
    for observed, pose in zip(points, boardP2P):
        boardG2G = geometry.invert(G2P) @ pose @ boardG2boardP
        if np.any(geometry.transform_points(boardG2G, board.points_mm())[:, 2] <= 0):
            return float("inf")
        errors.append(np.linalg.norm(project_dots(camera, boardG2G, board, exact_centres=False) - observed, axis=1))
    return float(np.median(np.concatenate(errors)))
