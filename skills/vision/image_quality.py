"""Image measures for a cell check: clipped pixels, edge blur (focus) and what is in view.

Pure functions: an image in, numbers out (no camera, no clock).

Why not the variance of the Laplacian as the focus measure: on our frames (retro-reflective dots on a
dark background, a few thousand edge pixels in five million) it measures the sensor noise. Measured
on a synthetic frame of 40 dots with grey-level noise sigma 2: 993 sharp, 108 at 1 px of blur, 82 at
8 px, and 80 for the noise alone. :func:`edge_blur_px` instead estimates the blur of the strongest
edges, in pixels, whatever their number: for an edge blurred by a Gaussian of sigma s, the mean
squared second derivative across it over the mean squared first derivative is 1 / (2 s^2).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import cv2
import numpy as np

from skills.vision.calibration.board import detect_board
from skills.vision.decode import detect_targets

#: The Gaussian (px) every frame is smoothed with before its derivatives are taken, so that the
#: pixel noise does not pass for sharp edges; removed from the estimate again (variances add).
SMOOTHING_PX = 1.0
#: The share of pixels with the strongest gradient that count as "the strongest edges".
EDGE_SHARE = 0.002
#: An edge must be this many times steeper than the noise alone makes the smoothed image
#: (its gradient), else the frame counts as having no edges (a blank wall, a lens cap).
EDGE_OVER_NOISE = 8.0
#: Fewer edge pixels than this: no focus measure.
MIN_EDGE_PIXELS = 50


@dataclass(frozen=True)
class ImageQuality:
    """What :func:`image_quality` measures on one frame.

    Attributes:
        width, height: the frame's size (px).
        full_scale: the top of the pixel range (255 for 8 bits).
        clipped_low_share, clipped_high_share: share of pixels at 0 and at ``full_scale`` (0..1).
        edge_blur_px: the strongest edges' blur (Gaussian sigma, px); None when the frame has no edges.
        edge_pixels: how many pixels the blur was measured on.
        noise_dn: the grey-level noise estimated from the frame (sigma, grey levels).
    """

    width: int
    height: int
    full_scale: int
    clipped_low_share: float
    clipped_high_share: float
    edge_blur_px: float | None
    edge_pixels: int
    noise_dn: float


def _check_image(image: np.ndarray) -> np.ndarray:
    image = np.asarray(image)
    if image.ndim != 2 or image.size == 0 or not np.issubdtype(image.dtype, np.integer):
        msg = f"expected a 2-D grey image of integers (height, width), got shape {image.shape} and dtype {image.dtype}"
        raise ValueError(msg)
    return image


def clipped_shares(image: np.ndarray, full_scale: int | None = None) -> tuple[float, float]:
    """The share of pixels at 0 and at the top of the range.

    Args:
        image: (H, W) integer grey image.
        full_scale: the top of the range; default the dtype's (255 for uint8, 65535 for uint16: a
            12-bit camera in 16-bit frames needs 4095 given).
    """
    image = _check_image(image)
    top = int(np.iinfo(image.dtype).max if full_scale is None else full_scale)
    count = float(image.size)
    return float(np.count_nonzero(image <= 0)) / count, float(np.count_nonzero(image >= top)) / count


def noise_sigma(image: np.ndarray) -> float:
    """The grey-level noise (sigma) from the median absolute Laplacian (robust to the few edges).

    The 3x3 Laplacian of white noise of sigma n has sigma n * sqrt(20); the median absolute value of a
    normal variable is 0.6745 sigma.
    """
    image = _check_image(image)
    laplacian = cv2.Laplacian(image.astype(np.float32), cv2.CV_32F, ksize=1)
    # Every other pixel each way: a quarter of the work, the same median to a few per cent.
    return float(np.median(np.abs(laplacian[::2, ::2])) / 0.6745 / math.sqrt(20.0))


def edge_blur_px(image: np.ndarray, noise_dn: float | None = None) -> tuple[float | None, int]:
    """The blur (Gaussian sigma, px) of the image's strongest edges, and how many pixels it used.

    Returns ``(None, n)`` when the frame has too few edges clearly above its noise to judge.
    The estimate includes the lens, the pixel's own extent (about 0.3 px) and any motion blur; it
    reads a perfect step as about 0 px and is biased low by up to ~0.5 px below 1 px of blur.
    ``noise_dn``: the frame's noise if known (default :func:`noise_sigma`).
    """
    image = _check_image(image)
    smooth = cv2.GaussianBlur(image.astype(np.float32), (0, 0), SMOOTHING_PX)
    gx = cv2.Sobel(smooth, cv2.CV_32F, 1, 0, ksize=3, scale=1.0 / 8.0)
    gy = cv2.Sobel(smooth, cv2.CV_32F, 0, 1, ksize=3, scale=1.0 / 8.0)
    gradient2 = gx * gx + gy * gy
    # The noise's gradient after smoothing by s: sigma_n / (2 sqrt(pi) s^2) per axis (white noise).
    noise = noise_sigma(image) if noise_dn is None else noise_dn
    noise_gradient = noise / (2.0 * math.sqrt(math.pi) * SMOOTHING_PX**2)
    floor = (EDGE_OVER_NOISE * max(noise_gradient, 0.05)) ** 2
    threshold = max(float(np.quantile(gradient2[::2, ::2], 1.0 - EDGE_SHARE)), floor)
    edges = gradient2 >= threshold
    if np.count_nonzero(edges) < MIN_EDGE_PIXELS:
        return None, int(np.count_nonzero(edges))
    # Both sides of each edge, where the second derivative peaks.
    near = cv2.dilate(edges.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
    laplacian = cv2.Laplacian(smooth, cv2.CV_32F, ksize=1)
    near_laplacian = laplacian[near].astype(np.float64)
    ratio = float(np.mean(near_laplacian**2)) / max(float(np.mean(gradient2[near], dtype=np.float64)), 1e-12)
    sigma2 = 1.0 / (2.0 * max(ratio, 1e-12))
    return math.sqrt(max(sigma2 - SMOOTHING_PX**2, 0.0)), int(np.count_nonzero(near))


def image_quality(image: np.ndarray, full_scale: int | None = None) -> ImageQuality:
    """Every measure above on one frame."""
    image = _check_image(image)
    low, high = clipped_shares(image, full_scale)
    noise = noise_sigma(image)
    blur, pixels = edge_blur_px(image, noise)
    top = int(np.iinfo(image.dtype).max if full_scale is None else full_scale)
    return ImageQuality(int(image.shape[1]), int(image.shape[0]), top, low, high, blur, pixels, noise)


def time_per_frame_s(capture_ends_s: Iterable[float]) -> float | None:
    """The median time between the ends of back-to-back captures (None with fewer than two)."""
    ends = np.asarray(list(capture_ends_s), dtype=np.float64)
    if ends.size < 2:
        return None
    return float(np.median(np.diff(ends)))


@dataclass(frozen=True)
class InView:
    """Coded targets decoded and calibration boards found in one frame."""

    codes: tuple[str, ...]
    boards: tuple[str, ...]


def in_view(image: np.ndarray, boards: Iterable = ()) -> InView:
    """Decode every coded target and look for each board (:class:`skills.vision.calibration.board.DotBoard`)."""
    image = _check_image(image)
    if image.dtype != np.uint8:  # the detectors take 8-bit frames
        image = cv2.normalize(image, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)
    codes = tuple(sorted(detection.code for detection in detect_targets(image)))
    found = tuple(board.name for board in boards if detect_board(image, board).points_px is not None)
    return InView(codes, found)
