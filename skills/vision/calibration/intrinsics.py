"""Camera intrinsics from views of a dot board: ``cv2.calibrateCamera``, view rejection, refinement.

Distortion model: OpenCV's (k1, k2, p1, p2, k3), the same as :class:`CameraModel`. Views are
rejected with a reason before calibrating (board not found, blurred, poor coverage) and after it
(reprojection RMS far above the others). The survivors are then refined with the ellipse-centre
model of :mod:`refine` (OpenCV projects dot centres; a detector measures ellipse centres).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np

from skills.vision.calibration.board import BoardDetection, DotBoard, solve_board_pose
from skills.vision.calibration.refine import refine_intrinsics
from skills.vision.camera import CameraModel

MIN_VIEWS = 5
MAX_BLUR_PX = 4.0            # Gaussian sigma of a dot edge; sharper views give better centres
MIN_VIEW_COVERAGE = 0.04     # board hull over image area
MAX_VIEW_RMS_RATIO = 3.0     # a view this many times the median RMS is an outlier ...
MAX_VIEW_RMS_FLOOR_PX = 0.3  # ... unless it is below this anyway


@dataclass(frozen=True)
class ViewRejection:
    """A view left out of the calibration, and why (for a log line)."""

    index: int
    reason: str


@dataclass(frozen=True)
class IntrinsicsResult:
    """Calibrated intrinsics, the views used and rejected, and how well they fit.

    Attributes:
        K, dist: refined camera matrix (3, 3) and distortion (5,).
        rms_px: RMS reprojection error over the used views' points (2-D, px).
        per_view_rms_px: one value per used view, same order as ``used``.
        used: indices of the views that entered the calibration.
        rejected: the others with reasons.
        board2C: (len(used), 4, 4) board poses of the used views.
        intrinsics_std: one-sigma fx, fy, cx, cy, k1, k2, p1, p2, k3.
        coverage: fraction of a 10 x 10 grid of image cells touched by some used point.
        opencv_K, opencv_dist, opencv_rms_px: OpenCV's own answer on the same views.
    """

    K: np.ndarray = field(repr=False)
    dist: np.ndarray = field(repr=False)
    image_size: tuple[int, int]
    rms_px: float
    per_view_rms_px: np.ndarray = field(repr=False)
    used: tuple[int, ...]
    rejected: tuple[ViewRejection, ...]
    board2C: np.ndarray = field(repr=False)
    intrinsics_std: np.ndarray = field(repr=False)
    coverage: float
    opencv_K: np.ndarray = field(repr=False)
    opencv_dist: np.ndarray = field(repr=False)
    opencv_rms_px: float

    def camera_model(self, name: str, nominal: CameraModel | None = None) -> CameraModel:
        """A :class:`CameraModel` with these intrinsics (lens facts copied from ``nominal``)."""
        width, height = self.image_size
        if nominal is None:
            return CameraModel(name, width, height, self.K, self.dist)
        return CameraModel(
            name, width, height, self.K, self.dist, nominal.pixel_pitch_mm, nominal.focal_length_mm,
            nominal.f_number, nominal.focus_distance_mm,
        )


def view_coverage(points_px: np.ndarray, image_size: tuple[int, int]) -> float:
    """Area of the convex hull of the points over the image area."""
    hull = cv2.convexHull(np.asarray(points_px, dtype=np.float32).reshape(-1, 1, 2))
    return float(cv2.contourArea(hull)) / float(image_size[0] * image_size[1])


def cell_coverage(points: Sequence[np.ndarray], image_size: tuple[int, int], cells: int = 10) -> float:
    """Fraction of a ``cells x cells`` image grid touched by any point of any view."""
    width, height = image_size
    touched = np.zeros((cells, cells), dtype=bool)
    for p in points:
        p = np.asarray(p, dtype=np.float64).reshape(-1, 2)
        col = np.clip((p[:, 0] / width * cells).astype(int), 0, cells - 1)
        row = np.clip((p[:, 1] / height * cells).astype(int), 0, cells - 1)
        touched[row, col] = True
    return float(touched.mean())


def calibrate_intrinsics(
    board: DotBoard,
    views: Sequence[BoardDetection | np.ndarray | None],
    image_size: tuple[int, int],
    refine: bool = True,
    max_blur_px: float = MAX_BLUR_PX,
    min_view_coverage: float = MIN_VIEW_COVERAGE,
    min_views: int = MIN_VIEWS,
) -> IntrinsicsResult:
    """Calibrate one camera from detections of ``board`` (one per view, in any order of quality).

    Args:
        views: a :class:`BoardDetection`, image points (N, 2) in board order, or None per view.
        image_size: (width, height) in pixels.

    Raises:
        ValueError: when fewer than ``min_views`` views survive, listing every rejection.
    """
    rejected: list[ViewRejection] = []
    kept: list[tuple[int, np.ndarray]] = []
    for index, view in enumerate(views):
        reason, points = _screen(view, board, image_size, max_blur_px, min_view_coverage)
        if reason:
            rejected.append(ViewRejection(index, reason))
        else:
            kept.append((index, points))
    _require(kept, rejected, min_views, board)

    K, dist, per_view = _opencv(board, [p for _, p in kept], image_size)
    limit = max(MAX_VIEW_RMS_FLOOR_PX, MAX_VIEW_RMS_RATIO * float(np.median(per_view)))
    outliers = [i for i, rms in enumerate(per_view) if rms > limit]
    if outliers:
        for i in outliers:
            rejected.append(ViewRejection(kept[i][0], f"high residual: reprojection RMS {per_view[i]:.3f} px > {limit:.3f} px"))
        kept = [k for i, k in enumerate(kept) if i not in set(outliers)]
        _require(kept, rejected, min_views, board)
        K, dist, per_view = _opencv(board, [p for _, p in kept], image_size)
    opencv_K, opencv_dist = K, dist
    opencv_rms = float(np.sqrt(np.mean(np.square(per_view))))
    points = [p for _, p in kept]
    poses = np.stack([_board_pose(board, p, K, dist) for p in points])
    if refine:
        refined = refine_intrinsics(board, points, image_size, K, dist, poses)
        K, dist, poses = refined.K, refined.dist, refined.board2C
        per_view, rms, std = refined.per_view_rms_px, refined.rms_px, refined.intrinsics_std
    else:
        rms, std = opencv_rms, np.full(9, np.nan)
    return IntrinsicsResult(
        K=K, dist=dist, image_size=(int(image_size[0]), int(image_size[1])), rms_px=float(rms),
        per_view_rms_px=np.asarray(per_view, dtype=np.float64), used=tuple(i for i, _ in kept),
        rejected=tuple(sorted(rejected, key=lambda r: r.index)), board2C=poses, intrinsics_std=std,
        coverage=cell_coverage(points, image_size), opencv_K=opencv_K, opencv_dist=opencv_dist, opencv_rms_px=opencv_rms,
    )


def _screen(view, board: DotBoard, image_size, max_blur_px: float, min_view_coverage: float) -> tuple[str, np.ndarray | None]:
    """Why a view cannot be used ('' if it can), and its points."""
    blur = float("nan")
    if isinstance(view, BoardDetection):
        if not view.ok:
            return f"board not found: {view.reason}", None
        blur, view = view.blur_px, view.points_px
    if view is None:
        return "board not found", None
    points = np.asarray(view, dtype=np.float64).reshape(-1, 2)
    if points.shape[0] != board.count:
        return f"too few points: {points.shape[0]} of {board.count}", None
    if np.isfinite(blur) and blur > max_blur_px:
        return f"blurred: edge sigma {blur:.2f} px > {max_blur_px:.2f} px", None
    coverage = view_coverage(points, image_size)
    if coverage < min_view_coverage:
        return f"poor coverage: board covers {100 * coverage:.1f} % of the image < {100 * min_view_coverage:.1f} %", None
    return "", points


def _require(kept, rejected, min_views: int, board: DotBoard) -> None:
    if len(kept) < min_views:
        reasons = "; ".join(f"view {r.index}: {r.reason}" for r in rejected) or "none rejected"
        msg = f"intrinsics of board {board.name}: expected at least {min_views} usable views, got {len(kept)} ({reasons})"
        raise ValueError(msg)


def _opencv(board: DotBoard, points: Sequence[np.ndarray], image_size) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    objects = [board.points_mm().astype(np.float32).reshape(-1, 1, 3) for _ in points]
    images = [np.asarray(p, dtype=np.float32).reshape(-1, 1, 2) for p in points]
    criteria = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 200, 1e-12)
    result = cv2.calibrateCameraExtended(objects, images, tuple(int(s) for s in image_size), None, None, criteria=criteria)
    _, K, dist, _, _, _, _, per_view = result
    return np.asarray(K, np.float64), np.asarray(dist, np.float64).ravel()[:5], np.asarray(per_view, np.float64).ravel()


def _board_pose(board: DotBoard, points: np.ndarray, K: np.ndarray, dist: np.ndarray) -> np.ndarray:
    camera = CameraModel("calibrating", 1, 1, K, dist)
    return solve_board_pose(camera, board, points)
