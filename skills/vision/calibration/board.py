"""Dot-grid calibration boards: geometry, orientation mark, and detection in an image.

A board is a grid of ``rows x cols`` bright dots at ``pitch_mm`` on a dark plate. Board frame: origin
at dot (row 0, col 0), +x along a row (increasing col), +y along a column (increasing row), +z out of
the plate on the side the dots face (towards the camera that sees it). Points are ordered row-major:
index ``row * cols + col``.

Orientation mark: the dot at (row 0, col 1) is bigger (``mark_diameter_mm``). With ``rows != cols``
the grid's shape fixes the 90-degree ambiguity; the handedness of a board seen from its dotted side
fixes the mirror; the mark fixes the remaining 180-degree turn ((0, 1) maps to (rows-1, cols-2), a
normal dot). Every check is applied, so a detection is never ordered by guess.

Two boards are sized for the rig (2448 x 2048 px, 3.45 um pixels):
- :data:`LOCAL_BOARD` 9 x 7 dots at 25 mm, 8 mm dots: 200 x 150 mm, about 63 % x 57 % of the local
  camera's 317 x 265 mm field at 0.3 m;
- :data:`GLOBAL_BOARD` 8 x 6 dots at 90 mm, 30 mm dots: 630 x 450 mm, about 30 % x 25 % of the
  global camera's 2.1 x 1.8 m field at 1.5 m, small enough to stay in view beside the local board
  while the rig tilts for it.
The two boards differ in grid (9 x 7 and 8 x 6) and in mark (1.5 and 1.8 times the dot diameter)
so that one board seen by the other's camera (defocused, as clutter, perhaps cut by the image
border) is never taken for the other: a grid must end where the board ends, and its mark must have
the designed area ratio to its neighbours.

A board's plate (for occlusion) extends one pitch beyond the outer dot centres.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import ArrayLike

from skills.vision.dots import detect_dots


@dataclass(frozen=True)
class DotBoard:
    """A planar grid of circular dots with one bigger dot as orientation mark."""

    name: str
    rows: int
    cols: int
    pitch_mm: float
    dot_diameter_mm: float
    mark_diameter_mm: float

    def __post_init__(self) -> None:
        if self.rows < 3 or self.cols < 3 or self.rows == self.cols:
            msg = f"board {self.name}: expected at least 3 x 3 dots with rows != cols (the outline fixes the orientation), got {self.rows} x {self.cols}"
            raise ValueError(msg)
        if not (0 < self.dot_diameter_mm < self.mark_diameter_mm < self.pitch_mm):
            msg = (
                f"board {self.name}: expected 0 < dot diameter < mark diameter < pitch, got "
                f"{self.dot_diameter_mm}, {self.mark_diameter_mm}, {self.pitch_mm} mm"
            )
            raise ValueError(msg)

    @property
    def count(self) -> int:
        return self.rows * self.cols

    @property
    def mark_index(self) -> int:
        """Index of the bigger orientation dot (row 0, col 1)."""
        return 1

    @property
    def size_mm(self) -> tuple[float, float]:
        """Span of the dot centres (x, y) in mm."""
        return ((self.cols - 1) * self.pitch_mm, (self.rows - 1) * self.pitch_mm)

    def centre_mm(self) -> np.ndarray:
        """Centre of the grid (3,) in the board frame."""
        return np.array([self.size_mm[0] / 2.0, self.size_mm[1] / 2.0, 0.0])

    def points_mm(self) -> np.ndarray:
        """Dot centres (N, 3) in the board frame, row-major, z = 0."""
        rows, cols = np.mgrid[0 : self.rows, 0 : self.cols]
        return np.column_stack([cols.ravel() * self.pitch_mm, rows.ravel() * self.pitch_mm, np.zeros(self.count)])

    def diameters_mm(self) -> np.ndarray:
        """Dot diameters (N,) in mm, the orientation mark included."""
        out = np.full(self.count, self.dot_diameter_mm)
        out[self.mark_index] = self.mark_diameter_mm
        return out

    def radii_mm(self) -> np.ndarray:
        return self.diameters_mm() / 2.0

    def plate_mm(self) -> tuple[np.ndarray, np.ndarray]:
        """The plate's lower and upper corner (x, y) in the board frame: one pitch beyond the dots."""
        low = np.array([-self.pitch_mm, -self.pitch_mm])
        return low, np.asarray(self.size_mm) - low


def board_named(name: str) -> DotBoard:
    """One of the known boards (:data:`BOARDS`) by name, for files and trees that name a board."""
    if name not in BOARDS:
        msg = f"calibration board: expected one of {', '.join(sorted(BOARDS))}, found {name!r}"
        raise ValueError(msg)
    return BOARDS[name]


def hidden_by_plate(eye_W: ArrayLike, points_W: ArrayLike, board: DotBoard, board2W: ArrayLike, margin_mm: float = 0.0) -> np.ndarray:
    """Which points (N, 3) a board's plate hides from an eye (3,), all in one frame W.

    A point is hidden when the segment from the eye to it crosses the plate strictly between them
    (a board's own dots, on the plate, are not hidden by it). ``margin_mm`` grows the plate on
    every side (planning with a board pose known only roughly).
    """
    T = np.asarray(board2W, dtype=np.float64)
    W2board_R, W2board_t = T[:3, :3].T, -T[:3, :3].T @ T[:3, 3]
    eye = W2board_R @ np.asarray(eye_W, dtype=np.float64).reshape(3) + W2board_t
    points = np.asarray(points_W, dtype=np.float64).reshape(-1, 3) @ W2board_R.T + W2board_t
    denominator = eye[2] - points[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(np.abs(denominator) > 1e-12, eye[2] / denominator, -1.0)
    crossing = eye[None, :2] + s[:, None] * (points[:, :2] - eye[None, :2])
    low, high = board.plate_mm()
    inside = np.all((crossing >= low - margin_mm) & (crossing <= high + margin_mm), axis=1)
    return (s > 1e-9) & (s < 1.0 - 1e-6) & inside


LOCAL_BOARD = DotBoard("local", rows=7, cols=9, pitch_mm=25.0, dot_diameter_mm=8.0, mark_diameter_mm=12.0)
GLOBAL_BOARD = DotBoard("global", rows=6, cols=8, pitch_mm=90.0, dot_diameter_mm=30.0, mark_diameter_mm=54.0)
BOARDS: dict[str, DotBoard] = {board.name: board for board in (LOCAL_BOARD, GLOBAL_BOARD)}
# Accepted measured mark area ratio, as factors of the designed one: the boards' ratios (2.25 and
# 3.24) fall outside each other's band.
MARK_TOLERANCE = (0.8, 1.25)
# A dot continues the lattice if it lies within this fraction of a step of the extrapolated place.
LATTICE_TOLERANCE = 0.2


@dataclass(frozen=True)
class BoardDetection:
    """The board's dots found in one image, or why not.

    Attributes:
        points_px: (N, 2) image points in board order, or None when the board was not found.
        reason: empty when found, else what went wrong (for a log line).
        blur_px: edge blur (Gaussian sigma, px) estimated at the dots; NaN when unknown.
        found: number of candidate blobs that were considered.
    """

    points_px: np.ndarray | None
    reason: str = ""
    blur_px: float = float("nan")
    found: int = 0

    @property
    def ok(self) -> bool:
        return self.points_px is not None


def detect_board(image: np.ndarray, board: DotBoard, min_diameter_px: float = 6.0, max_diameter_px: float = 160.0) -> BoardDetection:
    """Find ``board`` in an 8-bit grey image and return its dots in board order.

    Dots are measured by :func:`skills.vision.dots.detect_dots` (dual-conic ellipse centres);
    dots far more defocused than the sharpest quarter are dropped (the other board, seen by the
    wrong camera); the rest are grouped into clusters by their spacing, and each big enough
    cluster is ordered by :func:`order_grid` (lattice, window, handedness, mark).

    Returns:
        The detection; ``blur_px`` is the median edge blur of the board's dots, for rejecting
        blurred views.
    """
    image = np.asarray(image)
    if image.ndim != 2 or image.dtype != np.uint8:
        msg = f"detect_board: expected a 2-D uint8 image, got shape {image.shape} dtype {image.dtype}"
        raise ValueError(msg)
    dots = detect_dots(image, min_diameter_px=min_diameter_px, max_diameter_px=max_diameter_px)
    if len(dots) < board.count:
        return BoardDetection(None, f"found {len(dots)} dots, board {board.name} has {board.count}", found=len(dots))
    centres = np.array([d.centre_px for d in dots], dtype=np.float64)
    areas = np.array([d.area_px for d in dots], dtype=np.float64)
    blur = dot_blur_px(image, centres, np.sqrt(areas / np.pi))
    # The other board, seen by the wrong camera, is far out of focus: drop dots much more blurred
    # than the sharp ones (a blurred view keeps all its dots, all equally blurred).
    sharp = np.nanpercentile(blur, 25) if np.any(np.isfinite(blur)) else np.nan
    if np.isfinite(sharp):
        keep_sharp = ~(blur > max(2.0 * sharp, sharp + 1.5))
        centres, areas, blur = centres[keep_sharp], areas[keep_sharp], blur[keep_sharp]
    reason = f"no group of {board.count} dots with the spacing of a grid"
    for cluster in _clusters(centres):
        if len(cluster) < board.count:
            break
        keep = cluster[_similar_size(areas[cluster], board)]
        if len(keep) < board.count:
            continue
        order, why = order_grid(centres[keep], areas[keep], board)
        if order is None:
            reason = why
            continue
        return BoardDetection(centres[keep][order], "", float(np.nanmedian(blur[keep][order])), len(dots))
    return BoardDetection(None, f"board {board.name}: {reason}", found=len(dots))


def dot_blur_px(image: np.ndarray, centres: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """Gaussian-equivalent edge blur (px) of each dot, from its steepest slope; NaN if unmeasurable.

    A step of contrast c blurred by a Gaussian of sigma s has a steepest slope of c / (s sqrt(2 pi)).
    """
    height, width = image.shape
    out = np.full(len(centres), np.nan)
    for i, (centre, radius) in enumerate(zip(centres, radii)):
        reach = int(np.ceil(radius * 1.5)) + 4
        x, y = int(round(centre[0])), int(round(centre[1]))
        x0, y0, x1, y1 = max(0, x - reach), max(0, y - reach), min(width, x + reach + 1), min(height, y + reach + 1)
        patch = image[y0:y1, x0:x1].astype(np.float32)
        if patch.shape[0] < 5 or patch.shape[1] < 5:
            continue
        smooth = cv2.GaussianBlur(patch, (0, 0), 0.7)
        contrast = float(np.percentile(smooth, 98) - np.percentile(smooth, 5))
        gx = cv2.Sobel(smooth, cv2.CV_32F, 1, 0, ksize=3) / 8.0
        gy = cv2.Sobel(smooth, cv2.CV_32F, 0, 1, ksize=3) / 8.0
        steepest = float(np.percentile(np.hypot(gx, gy), 99))
        if steepest > 0 and contrast > 0:
            sigma = contrast / (steepest * np.sqrt(2.0 * np.pi))
            out[i] = np.sqrt(max(sigma * sigma - 0.49, 0.0))  # take the 0.7 px smoothing out again
    return out


def _clusters(centres: np.ndarray) -> list[np.ndarray]:
    """Groups of dots linked to neighbours within 1.6 of their own nearest-neighbour spacing, biggest first."""
    count = len(centres)
    distances = np.linalg.norm(centres[:, None, :] - centres[None, :, :], axis=2)
    np.fill_diagonal(distances, np.inf)
    nearest = distances.min(axis=1)
    # Diagonal neighbours of a grid are 1.41 pitches away; the next ring 2 pitches.
    linked = distances < 1.6 * np.minimum(nearest[:, None], nearest[None, :])
    labels = np.full(count, -1)
    for seed in range(count):
        if labels[seed] >= 0:
            continue
        labels[seed] = seed
        stack = [seed]
        while stack:
            i = stack.pop()
            for j in np.flatnonzero(linked[i] & (labels < 0)):
                labels[j] = seed
                stack.append(j)
    groups = [np.flatnonzero(labels == label) for label in np.unique(labels)]
    return sorted(groups, key=len, reverse=True)


def order_grid(centres: ArrayLike, areas: ArrayLike, board: DotBoard, seeds: int = 6) -> tuple[np.ndarray | None, str]:
    """Indices of ``centres`` (M, 2) in board order, or (None, reason).

    A lattice is grown from a seed dot and its two nearest non-parallel neighbours: each next dot
    is predicted by extrapolating the row or column through its two predecessors (so perspective
    is followed) and accepted if a dot lies within ``LATTICE_TOLERANCE`` of a step. Extra dots (another board,
    clutter) that do not continue the lattice stay out; a ``cols x rows`` window that is complete
    is the board. The window's four labellings are cut to one by the handedness of a board seen
    from its dotted side and the bigger mark dot.
    """
    centres = np.asarray(centres, dtype=np.float64).reshape(-1, 2)
    areas = np.asarray(areas, dtype=np.float64).ravel()
    if len(centres) < board.count:
        return None, f"{len(centres)} dots, board {board.name} has {board.count}"
    reason = f"dots do not form a {board.cols} x {board.rows} grid"
    distance_to_middle = np.linalg.norm(centres - np.median(centres, axis=0), axis=1)
    for seed in np.argsort(distance_to_middle)[:seeds]:
        lattice = _grow_lattice(centres, int(seed))
        if lattice is None:
            continue
        window = _complete_window(lattice, board)
        if window is None:
            continue
        order, why = _label_window(window, centres, areas, board)
        if order is not None:
            return order, ""
        reason = why
    return None, reason


def _grow_lattice(centres: np.ndarray, seed: int) -> dict[tuple[int, int], int] | None:
    """Integer lattice coordinates -> dot index, grown from ``seed``; None without two axes."""
    offsets = centres - centres[seed]
    lengths = np.linalg.norm(offsets, axis=1)
    lengths[seed] = np.inf
    order = np.argsort(lengths)
    first = int(order[0])
    u = offsets[first]
    v = None
    for k in order[1:6]:
        cosine = abs(float(offsets[k] @ u)) / (lengths[k] * lengths[first])
        if cosine < 0.5 and lengths[k] < 1.6 * lengths[first]:
            v = offsets[int(k)]
            break
    if v is None:
        return None
    taken = {seed}
    cells: dict[tuple[int, int], int] = {(0, 0): seed}
    queue = [(0, 0)]
    while queue:
        i, j = queue.pop(0)
        here = centres[cells[(i, j)]]
        for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            target = (i + di, j + dj)
            if target in cells:
                continue
            behind = cells.get((i - di, j - dj))
            if behind is not None:
                step = here - centres[behind]
            else:
                # No predecessor on this line: borrow the step of a neighbour line, else the seed's.
                step = None
                for side in ((i + dj, j + di), (i - dj, j - di)):
                    a, b = cells.get(side), cells.get((side[0] + di, side[1] + dj))
                    if a is not None and b is not None:
                        step = centres[b] - centres[a]
                        break
                if step is None:
                    step = di * u + dj * v
            predicted = here + step
            gaps = np.linalg.norm(centres - predicted, axis=1)
            nearest = int(np.argmin(gaps))
            if gaps[nearest] < LATTICE_TOLERANCE * np.linalg.norm(step) and nearest not in taken:
                cells[target] = nearest
                taken.add(nearest)
                queue.append(target)
    return cells


def _complete_window(cells: dict[tuple[int, int], int], board: DotBoard) -> np.ndarray | None:
    """The one fully populated window of the board's size, as (width, height) indices, or None."""
    keys = np.array(list(cells))
    found = []
    for width, height in ((board.cols, board.rows), (board.rows, board.cols)):
        for i0 in range(keys[:, 0].min(), keys[:, 0].max() - width + 2):
            for j0 in range(keys[:, 1].min(), keys[:, 1].max() - height + 2):
                window = [[cells.get((i0 + a, j0 + b), -1) for b in range(height)] for a in range(width)]
                window = np.array(window)
                if np.all(window >= 0):
                    found.append(window)
    if len(found) != 1:
        return None
    window = found[0]
    # The board ends where the window ends: a lattice that goes on along a whole side is a bigger
    # grid (the other board), not this one. A stray dot or two that happen to continue it are not.
    width, height = window.shape
    lookup = {index: (a, b) for a in range(width) for b in range(height) for index in [window[a, b]]}
    a0 = [key for key, index in cells.items() if index == window[0, 0]][0]
    beyond = {"left": 0, "right": 0, "top": 0, "bottom": 0}
    for (i, j), index in cells.items():
        if index in lookup:
            continue
        a, b = i - a0[0], j - a0[1]
        if 0 <= b < height and a in (-1, width):
            beyond["left" if a < 0 else "right"] += 1
        if 0 <= a < width and b in (-1, height):
            beyond["top" if b < 0 else "bottom"] += 1
    limits = {"left": height, "right": height, "top": width, "bottom": width}
    if any(count >= max(3, limits[side] // 2) for side, count in beyond.items()):
        return None
    return window


def _label_window(window: np.ndarray, centres: np.ndarray, areas: np.ndarray, board: DotBoard) -> tuple[np.ndarray | None, str]:
    """Board order from a window of indices: orientation by handedness, then by the mark."""
    grid = window if window.shape == (board.cols, board.rows) else window.T
    candidates = []
    for flip_cols in (False, True):
        for flip_rows in (False, True):
            labelled = grid[::-1] if flip_cols else grid
            labelled = labelled[:, ::-1] if flip_rows else labelled
            order = labelled.T.ravel()  # row-major: index row * cols + col
            corners = centres[order][_corner_indices(board)]
            grid_corners = np.array([[0, 0], [board.cols - 1, 0], [board.cols - 1, board.rows - 1], [0, board.rows - 1]], float)
            homography = cv2.getPerspectiveTransform(grid_corners.astype(np.float32), corners.astype(np.float32)).astype(np.float64)
            # Seen from the dotted side, board x and y appear with the handedness of a frame whose
            # z points at the camera: a negative 2-D cross product in image coordinates.
            if _seen_from_front(homography):
                candidates.append((order, _mark_ratio(order, areas, board)))
    if not candidates:
        return None, "grid seen from behind"
    order, ratio = max(candidates, key=lambda c: c[1])
    expected = (board.mark_diameter_mm / board.dot_diameter_mm) ** 2
    if not MARK_TOLERANCE[0] * expected <= ratio <= MARK_TOLERANCE[1] * expected:
        return None, f"orientation mark not found (area ratio to its neighbours {ratio:.2f}, expected {expected:.2f})"
    return order, ""


def _mark_ratio(order: np.ndarray, areas: np.ndarray, board: DotBoard) -> float:
    """Area of the mark dot over the mean of its grid neighbours (same scale under perspective)."""
    neighbours = [0, 2, board.cols + 1]
    return float(areas[order[board.mark_index]] / np.mean(areas[order[neighbours]]))


def _corner_indices(board: DotBoard) -> np.ndarray:
    return np.array([0, board.cols - 1, board.count - 1, board.count - board.cols])


def _seen_from_front(grid2image: np.ndarray) -> bool:
    centre = np.array([1.0, 1.0, 1.0])
    p0 = grid2image @ centre
    px = grid2image @ (centre + [1.0, 0.0, 0.0])
    py = grid2image @ (centre + [0.0, 1.0, 0.0])
    dx = px[:2] / px[2] - p0[:2] / p0[2]
    dy = py[:2] / py[2] - p0[:2] / p0[2]
    return bool(dx[0] * dy[1] - dx[1] * dy[0] < 0.0)


def _similar_size(areas: np.ndarray, board: DotBoard) -> np.ndarray:
    """Keep blobs whose area is near the typical board dot (clutter is often much bigger or smaller)."""
    typical = np.median(np.sort(areas)[-board.count :])
    mark_ratio = (board.mark_diameter_mm / board.dot_diameter_mm) ** 2
    return (areas > typical / 3.0) & (areas < typical * mark_ratio * 2.0)


def solve_board_pose(camera, board: DotBoard, points_px: ArrayLike) -> np.ndarray:
    """``board2C`` (4, 4) from the board's image points (N, 2) in board order (SQPnP, then LM).

    Uses the projected dot centres (OpenCV's model); :mod:`refine` corrects for the ellipse-centre
    offset where it matters.
    """
    image = np.asarray(points_px, dtype=np.float64).reshape(-1, 1, 2)
    if image.shape[0] != board.count:
        msg = f"solve_board_pose: expected {board.count} image points for board {board.name}, got {image.shape[0]}"
        raise ValueError(msg)
    objects = board.points_mm().reshape(-1, 1, 3)
    ok, rvec, tvec = cv2.solvePnP(objects, image, camera.K, camera.dist, flags=cv2.SOLVEPNP_SQPNP)
    if not ok:
        msg = f"solve_board_pose: PnP failed for board {board.name}"
        raise ValueError(msg)
    rvec, tvec = cv2.solvePnPRefineLM(objects, image, camera.K, camera.dist, rvec, tvec)
    out = np.eye(4)
    out[:3, :3] = cv2.Rodrigues(rvec)[0]
    out[:3, 3] = tvec.ravel()
    return out
