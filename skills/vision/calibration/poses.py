"""Calibration pose planning: flange poses that keep a board in view and spread the rotations.

Every pose looks at the board from about ``distance_mm`` after a tilt about an axis in the board
plane (axes spread by the golden angle, so any few poses already turn about different axes), a
roll about the optical axis, a change of distance and a small aim offset so the board covers
different parts of the image. A candidate that leaves a board out of view is shrunk towards the
nominal view; one the arm cannot reach (``reach_check``) is skipped and returned with its reason.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from skills import geometry
from skills.vision.calibration.board import LOCAL_BOARD, DotBoard, hidden_by_plate
from skills.vision.camera import CameraModel

GOLDEN_ANGLE = np.pi * (3.0 - np.sqrt(5.0))
# Turns the camera to look down -z of the board: camera x = board x, camera y = -board y.
_FACING = geometry.make_transform(np.diag([1.0, -1.0, -1.0]), (0.0, 0.0, 0.0))


@dataclass(frozen=True)
class BoardView:
    """A board that a flange-mounted camera must also see (e.g. the global board for G2P)."""

    board: DotBoard
    board2B: np.ndarray = field(repr=False)
    camera: CameraModel = field(repr=False)
    F2C: np.ndarray = field(repr=False)


@dataclass(frozen=True)
class PlannedPose:
    """A flange pose to visit, with the board's expected pose in the planning camera."""

    F2B: np.ndarray = field(repr=False)
    board2C: np.ndarray = field(repr=False)
    tilt_rad: float
    roll_rad: float


@dataclass(frozen=True)
class SkippedPose:
    """A candidate pose left out, and why (for a log line)."""

    F2B: np.ndarray = field(repr=False)
    reason: str


@dataclass(frozen=True)
class PosePlan:
    poses: tuple[PlannedPose, ...]
    skipped: tuple[SkippedPose, ...]


ReachCheck = Callable[[np.ndarray], "bool | str | None"]


def plan_calibration_poses(
    board2B: np.ndarray,
    camera: CameraModel,
    F2P_nominal: np.ndarray,
    *,
    n: int = 20,
    rng: np.random.Generator,
    reach_check: ReachCheck | None = None,
    board: DotBoard = LOCAL_BOARD,
    distance_mm: float | None = None,
    max_tilt_rad: float = np.radians(25.0),
    max_roll_rad: float = np.radians(30.0),
    distance_spread: float = 0.1,
    max_aim_rad: float = np.radians(6.0),
    also_visible: Sequence[BoardView] = (),
    margin_px: float = 100.0,
    max_attempts: int | None = None,
    pivot_mm: float | None = None,
    occluders: Sequence[tuple[DotBoard, np.ndarray]] = (),
    occlusion_margin_mm: float = 0.0,
) -> PosePlan:
    """Plan ``n`` flange poses for calibrating with ``board`` fixed at ``board2B``.

    Args:
        board2B: the board's pose in the base (its dots face +z).
        camera: the camera that must see the board (nominal intrinsics suffice).
        F2P_nominal: flange-to-camera transform of that camera (for the global camera pass F2G).
        n: number of poses wanted.
        rng: the seeded generator that draws tilts, rolls, distances and aims (the first pose is
            always the untilted view).
        reach_check: called with each candidate ``F2B``; True/None = reachable, False or a text
            (the reason) = unreachable; an exception counts as unreachable with its message.
        distance_mm: viewing distance; default the camera's focus distance.
        also_visible: further boards that must stay in view of their cameras at every pose.
        margin_px: room kept between every dot and the image border; the default 100 px covers
            what nominal planning does not know (lens tolerance, principal point, mounting error,
            the arm's own error: together some 70 px at the image corners).
        pivot_mm: distance from the camera, along its nominal line of sight, of the point the
            tilts turn about; default the board centre (board stays centred). Smaller values sweep
            the board across the image (coverage for intrinsics) and keep the arm's motion short.
        occluders: board plates ``(board, board2B)`` that must not hide any dot of the boards
            to be seen (a plate never hides its own dots).
        occlusion_margin_mm: how much bigger than they are the occluding plates are taken (for
            board poses known only roughly: a column hidden by the other plate loses the board).

    Returns:
        The accepted poses (at most ``n``) and the skipped candidates with reasons.
    """
    board2B = geometry.check_transform(board2B, "board2B")
    F2C = geometry.check_transform(F2P_nominal, "F2P_nominal")
    distance = float(camera.focus_distance_mm if distance_mm is None else distance_mm)
    pivot = distance if pivot_mm is None else float(pivot_mm)
    attempts = 3 * n if max_attempts is None else max_attempts
    poses: list[PlannedPose] = []
    skipped: list[SkippedPose] = []
    azimuth0 = rng.uniform(0.0, 2.0 * np.pi)
    for k in range(attempts):
        if len(poses) >= n:
            break
        if k == 0:
            tilt = roll = 0.0
            aim = np.zeros(2)
            scale = 1.0
        else:
            tilt = max_tilt_rad * rng.uniform(0.5, 1.0)
            roll = max_roll_rad * rng.uniform(-1.0, 1.0)
            aim = max_aim_rad * rng.uniform(-1.0, 1.0, size=2)
            scale = 1.0 + distance_spread * rng.uniform(-1.0, 1.0)
        azimuth = azimuth0 + k * GOLDEN_ANGLE
        candidate = None
        for shrink in (1.0, 0.7, 0.5, 0.3):
            C2board = _camera_pose(board, distance * scale, tilt * shrink, azimuth, roll * shrink, aim * shrink, pivot * scale)
            F2B = board2B @ C2board @ F2C
            if _visible(camera, board2B @ C2board, board, board2B, margin_px, occluders, occlusion_margin_mm) and all(
                _visible(v.camera, F2B @ geometry.invert(v.F2C), v.board, v.board2B, margin_px, occluders, occlusion_margin_mm)
                for v in also_visible
            ):
                candidate = PlannedPose(F2B, geometry.invert(C2board), tilt * shrink, roll * shrink)
                break
        if candidate is None:
            continue  # no shrunk version keeps every board in view: not a pose worth reporting
        reason = _unreachable(reach_check, candidate.F2B)
        if reason:
            skipped.append(SkippedPose(candidate.F2B, reason))
        else:
            poses.append(candidate)
    return PosePlan(tuple(poses), tuple(skipped))


def _camera_pose(board: DotBoard, distance: float, tilt: float, azimuth: float, roll: float, aim: np.ndarray, pivot: float) -> np.ndarray:
    """``C2board``: turned about an axis parallel to the board through the pivot, rolled, aimed off.

    The pivot lies on the nominal line of sight, ``pivot`` from the camera: ``pivot = distance``
    is the board centre (the board stays centred), 0 the camera centre (the board sweeps the image).
    """
    axis = np.array([np.cos(azimuth), np.sin(azimuth), 0.0])
    point = board.centre_mm() + np.array([0.0, 0.0, distance - pivot])
    about = geometry.make_transform(np.eye(3), point) @ geometry.make_transform(Rotation.from_rotvec(axis * tilt), -point)
    nominal = geometry.make_transform(np.eye(3), board.centre_mm() + np.array([0.0, 0.0, distance])) @ _FACING
    turn = Rotation.from_euler("z", roll) * Rotation.from_euler("xy", aim)
    return about @ nominal @ geometry.make_transform(turn, (0.0, 0.0, 0.0))


def _visible(
    camera: CameraModel, C2B: np.ndarray, board: DotBoard, board2B: np.ndarray, margin_px: float,
    occluders: Sequence[tuple[DotBoard, np.ndarray]], occlusion_margin_mm: float = 0.0,
) -> bool:
    """Every dot of the board in the image (with margin) and not hidden by another board's plate."""
    if not _in_view(camera, geometry.invert(C2B) @ board2B, board, margin_px):
        return False
    dots_B = geometry.transform_points(board2B, board.points_mm())
    return not any(
        np.any(hidden_by_plate(C2B[:3, 3], dots_B, other, other2B, occlusion_margin_mm))
        for other, other2B in occluders
    )


def _in_view(camera: CameraModel, board2C: np.ndarray, board: DotBoard, margin_px: float) -> bool:
    points = geometry.transform_points(board2C, board.points_mm())
    if np.any(points[:, 2] <= 0):
        return False
    pixels = camera.project(points)
    # The whole dot must be inside, not only its centre.
    radius_px = camera.focal_px * board.mark_diameter_mm / 2.0 / points[:, 2]
    low = pixels - radius_px[:, None] - margin_px
    high = pixels + radius_px[:, None] + margin_px
    return bool(np.all(low >= 0) and np.all(high[:, 0] <= camera.width - 1) and np.all(high[:, 1] <= camera.height - 1))


def _unreachable(reach_check: ReachCheck | None, F2B: np.ndarray) -> str:
    if reach_check is None:
        return ""
    try:
        answer = reach_check(F2B)
    except (RuntimeError, ValueError) as error:  # ArmFault / UnreachablePose are RuntimeErrors
        return f"unreachable: {error}"
    if isinstance(answer, (bool, np.bool_)):
        return "" if answer else "unreachable"
    if answer is None or answer == "":
        return ""
    return f"unreachable: {answer}"
