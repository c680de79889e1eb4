"""Hand-eye calibration ``F2P`` (AX = XB): OpenCV's closed forms, then reprojection refinement.

Eye-in-hand: the local camera {P} rides on the flange {F}; a board is fixed in the base {B}. For
every pose v: ``board2B = F2B_v @ inv(F2P) @ board2P_v``. OpenCV's ``calibrateHandEye`` takes
gripper2base = ``F2B_v`` and target2cam = ``board2P_v`` and returns cam2gripper = ``P2F``.

Degenerate pose sets (every rotation about one axis leaves the translation along it unobservable)
are refused with :class:`DegeneratePoseSet` before anything is solved.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from skills import geometry
from skills.vision.calibration.board import DotBoard, solve_board_pose
from skills.vision.calibration.refine import TransformStd, refine_hand_eye
from skills.vision.camera import CameraModel

HAND_EYE_METHODS: dict[str, int] = {
    "TSAI": cv2.CALIB_HAND_EYE_TSAI,
    "PARK": cv2.CALIB_HAND_EYE_PARK,
    "HORAUD": cv2.CALIB_HAND_EYE_HORAUD,
    "ANDREFF": cv2.CALIB_HAND_EYE_ANDREFF,
    "DANIILIDIS": cv2.CALIB_HAND_EYE_DANIILIDIS,
}
# UR10 CB3 repeatability +/-0.1 mm; its wrist adds a few thousandths of a degree.
ROBOT_SIGMA: tuple[float, float] = (np.radians(0.005), 0.05)
MIN_ROTATION_RAD = np.radians(2.0)
MIN_SECOND_AXIS_RAD = np.radians(2.0)


class DegeneratePoseSet(ValueError):
    """The poses do not determine the calibration (too few, or all rotations about one axis)."""


def check_rotation_spread(
    poses: Sequence[np.ndarray], what: str, frame: str,
    min_rotation_rad: float = MIN_ROTATION_RAD, min_second_axis_rad: float = MIN_SECOND_AXIS_RAD,
) -> None:
    """Refuse a pose set whose rotations, relative to the first, do not span two axes.

    Args:
        poses: (4, 4) or (3, 3) rotations of the moving frame, all expressed the same way.
        what: the calibration, for the message ("hand-eye F2P").
        frame: the frame the relative rotation axes are given in, for the message.

    Raises:
        DegeneratePoseSet: with the dominant axis and how far any pose turns about another.
    """
    if len(poses) < 3:
        msg = f"{what}: expected at least 3 poses (2 motions with non-parallel rotation axes), got {len(poses)}"
        raise DegeneratePoseSet(msg)
    rotations = Rotation.from_matrix(np.stack([np.asarray(T, float)[:3, :3] for T in poses]))
    relative = (rotations[0].inv() * rotations).as_rotvec()[1:]
    largest = float(np.max(np.linalg.norm(relative, axis=1)))
    if largest < min_rotation_rad:
        msg = (
            f"{what}: degenerate pose set: the {len(poses)} poses turn at most {np.degrees(largest):.2f} deg from the first; "
            f"expected rotations of at least {np.degrees(min_rotation_rad):.1f} deg about two non-parallel axes"
        )
        raise DegeneratePoseSet(msg)
    axis = np.linalg.svd(relative, full_matrices=False)[2][0]
    axis = axis * np.sign(axis[np.argmax(np.abs(axis))]) + 0.0  # SVD's sign is arbitrary; +0.0 drops "-0"
    axis = np.where(np.abs(axis) < 5e-4, 0.0, axis)
    off_axis = relative - np.outer(relative @ axis, axis)
    second = float(np.max(np.linalg.norm(off_axis, axis=1)))
    if second < min_second_axis_rad:
        msg = (
            f"{what}: degenerate pose set: all {len(poses)} rotations are about one axis "
            f"({axis[0]:.3f}, {axis[1]:.3f}, {axis[2]:.3f}) in {frame}, at most {np.degrees(second):.2f} deg about any other; "
            f"expected at least {np.degrees(min_second_axis_rad):.1f} deg about a second, non-parallel axis "
            f"(tilt about two different axes)"
        )
        raise DegeneratePoseSet(msg)


def checked_pose_pairs(method: str, methods: dict[str, int], what: str, first: Sequence[np.ndarray], first_name: str,
                       second: Sequence[np.ndarray], second_name: str, expected: str, first_kind: str,
                       second_kind: str) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """The two pose lists of a closed-form solver, checked: a known method, one pose of each per view,
    every pose a 4x4 transform (its index named when it is not)."""
    if method not in methods:
        msg = f"{what} method: expected one of {', '.join(methods)}, got {method!r}"
        raise ValueError(msg)
    if len(first) != len(second):
        msg = f"{what}: expected {expected}, got {len(first)} {first_kind} and {len(second)} {second_kind} poses"
        raise ValueError(msg)
    return ([geometry.check_transform(T, f"{first_name}[{i}]") for i, T in enumerate(first)],
            [geometry.check_transform(T, f"{second_name}[{i}]") for i, T in enumerate(second)])


def solve_ax_xb(F2B: Sequence[np.ndarray], board2P: Sequence[np.ndarray], method: str = "TSAI") -> np.ndarray:
    """Closed-form ``F2P`` from flange poses and board-in-camera poses (OpenCV ``calibrateHandEye``)."""
    F2B, board2P = checked_pose_pairs(method, HAND_EYE_METHODS, "hand-eye", F2B, "F2B", board2P, "board2P",
                                      "one board pose per flange pose", "flange", "board")
    check_rotation_spread(F2B, "hand-eye F2P", "the first flange frame")
    R, t = cv2.calibrateHandEye(
        [T[:3, :3] for T in F2B], [T[:3, 3].reshape(3, 1) for T in F2B],
        [T[:3, :3] for T in board2P], [T[:3, 3].reshape(3, 1) for T in board2P],
        method=HAND_EYE_METHODS[method],
    )
    P2F = geometry.make_transform(nearest_rotation(R), t.ravel())
    return geometry.invert(P2F)


def board_in_base(F2B: Sequence[np.ndarray], board2P: Sequence[np.ndarray], F2P: np.ndarray) -> np.ndarray:
    """Average ``board2B = F2B_v @ inv(F2P) @ board2P_v`` over the views (rotation mean, mean t)."""
    P2F = geometry.invert(F2P)
    estimates = np.stack([np.asarray(a, float) @ P2F @ np.asarray(b, float) for a, b in zip(F2B, board2P)])
    rotation = Rotation.from_matrix(estimates[:, :3, :3]).mean()
    return geometry.make_transform(rotation, estimates[:, :3, 3].mean(axis=0))


@dataclass(frozen=True)
class HandEyeResult:
    """``F2P`` refined, beside OpenCV's initial guess and every OpenCV method's answer."""

    F2P: np.ndarray = field(repr=False)
    F2P_initial: np.ndarray = field(repr=False)
    initial_method: str
    F2P_by_method: dict[str, np.ndarray] = field(repr=False)
    board2B: np.ndarray = field(repr=False)
    F2P_std: TransformStd
    rms_px: float
    per_view_rms_px: np.ndarray = field(repr=False)


def calibrate_hand_eye(
    board: DotBoard, image_points: Sequence[np.ndarray], camera: CameraModel, F2B: Sequence[np.ndarray],
    method: str = "TSAI", robot_sigma: tuple[float, float] | None = ROBOT_SIGMA, pixel_sigma_px: float = 0.05,
) -> HandEyeResult:
    """``F2P`` from the REPORTED flange poses and the local camera's board points (N, 2) per pose.

    Every OpenCV method is tried (failures are skipped); ``method``'s answer starts the refinement.
    ``robot_sigma`` (rad, mm) is the arm's pose repeatability, ``pixel_sigma_px`` the detector's
    noise per axis (the intrinsics calibration's RMS / sqrt 2 is a good value); see
    :func:`refine.refine_hand_eye`. ``robot_sigma=None`` trusts the reported poses exactly.
    """
    board2P = [solve_board_pose(camera, board, points) for points in image_points]
    initial = solve_ax_xb(F2B, board2P, method)
    by_method = {method: initial}
    for name in HAND_EYE_METHODS:
        if name != method:
            try:
                by_method[name] = solve_ax_xb(F2B, board2P, name)
            except (cv2.error, ValueError):
                continue
    board2B = board_in_base(F2B, board2P, initial)
    refined = refine_hand_eye(board, image_points, camera, F2B, initial, board2B, robot_sigma, pixel_sigma_px)
    return HandEyeResult(refined.F2P, initial, method, by_method, refined.board2B, refined.F2P_std, refined.rms_px, refined.per_view_rms_px)


def nearest_rotation(matrix: np.ndarray) -> np.ndarray:
    """The rotation closest to ``matrix`` (SVD), to remove OpenCV's rounding from its output."""
    u, _, vt = np.linalg.svd(np.asarray(matrix, dtype=np.float64))
    out = u @ vt
    if np.linalg.det(out) < 0:
        u[:, -1] *= -1
        out = u @ vt
    return out
