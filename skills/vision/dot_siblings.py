"""A small dot that does not look like its target's other dots is flagged: partly hidden, or merged.

On the global camera a 5 mm dot is 4-9 px across: too few edge pixels for the edge-sector test of
``skills.vision.dots`` to see 2-10 % of it hidden (a 0.3 px deep chord). But the eight dots of one
target are images of the same disc at nearly the same depth and angle, seen through the same blur:
their median, sampled around each measured centre, is a template of what a whole dot looks like there.
Each dot is fitted as gain x template + offset over a disc a little wider than the dots (pixels nearer
another dot of the target left out), and its residual is compared with the target's median residual
(the noise, whatever the gain, PRNU or blur): a dot with a piece missing, or with something touching
it, leaves a residual much larger than the others, concentrated on one side. Such dots are flagged so
that PnP leaves them out (and a target with too few clean dots is refused).

Measured on the realistic global sets (bench/vision.py, bars 0.5-3 mm in front of a dot): a dot with
3 % or more of its area hidden has a residual 4-40 times the target's median, whole dots stay below ~3.
"""

from __future__ import annotations

import math
from dataclasses import replace

import cv2
import numpy as np

from skills.vision.dots import Dot

# The check applies to dots up to this major diameter (larger ones have enough edge pixels for the
# edge-sector test, and their shapes vary more across a tilted target at close range).
MAX_DIAMETER_PX = 16.0
# The fitted disc reaches this far beyond the largest dot's semi-major axis.
REACH_PX = 2.0
# A dot is flagged when its mean squared residual exceeds the target's median by this factor...
MAX_RESIDUAL_RATIO = 3.0
# ...or when one of SECTORS sectors around it sums to this many noise sigmas (a piece missing on one side).
SECTORS = 8
MAX_SECTOR_SIGMAS = 3.5
# ...or when both are raised at once (a small piece missing raises the residual and puts it on one side;
# on whole dots the two vary independently): measured on the realistic global sets, whole dots pass
# both of these together 99.7 % of the time, and every dot 2 % or more hidden (111) exceeds both.
JOINT_RESIDUAL_RATIO = 2.0
JOINT_SECTOR_SIGMAS = 2.5


def odd_dots(image: np.ndarray, dots: tuple[Dot, ...] | list[Dot]) -> np.ndarray:
    """(N,) True for each dot of one target that does not match the template of its siblings.

    Returns all False when there are fewer than 5 dots or the dots are too large for this check.
    """
    n = len(dots)
    flagged = np.zeros(n, dtype=bool)
    if n < 5:
        return flagged
    centres = np.array([d.centre_px for d in dots], dtype=np.float64)
    semi = np.array([d.semi_axes_px[0] for d in dots], dtype=np.float64)
    if 2.0 * float(np.median(semi)) > MAX_DIAMETER_PX:
        return flagged
    reach = float(semi.max()) + REACH_PX
    half = int(math.ceil(reach)) + 1
    grid = np.arange(-half, half + 1, dtype=np.float32)
    gx, gy = np.meshgrid(grid, grid)
    radius = np.hypot(gx, gy)
    height, width = image.shape[:2]
    # Each window reaches half + 2 px before and half + 4 after a centre (Lanczos takes 3 and 4 pixels beside each sample).
    if np.any(centres[:, 0] < half + 2) or np.any(centres[:, 1] < half + 2) or np.any(centres[:, 0] > width - half - 6) \
            or np.any(centres[:, 1] > height - half - 6):
        return flagged
    source = image.astype(np.float32) if image.dtype != np.float32 else image
    patches = np.empty((n,) + gx.shape, dtype=np.float64)
    masks = np.empty((n,) + gx.shape, dtype=bool)
    for i, (cx, cy) in enumerate(centres):
        # Lanczos resampling: sub-pixel shifts without the extra blur of bilinear interpolation.
        x0, y0 = int(cx) - half - 2, int(cy) - half - 2
        window = source[y0 : y0 + 2 * half + 6, x0 : x0 + 2 * half + 6]
        patches[i] = cv2.remap(window, gx + np.float32(cx - x0), gy + np.float32(cy - y0), cv2.INTER_LANCZOS4)
        mask = radius <= reach
        for j in range(n):
            if j != i:
                mask &= np.hypot(gx + (cx - centres[j, 0]), gy + (cy - centres[j, 1])) > semi[j] + REACH_PX
        masks[i] = mask
    template = np.median(patches, axis=0)
    sector = ((np.arctan2(gy, gx) + math.pi) * (SECTORS / (2.0 * math.pi))).astype(np.int64) % SECTORS
    mean_square = np.full(n, np.nan)
    sums = np.zeros((n, SECTORS))
    counts = np.zeros((n, SECTORS))
    for i in range(n):
        m = masks[i]
        if np.count_nonzero(m) < 8:
            continue
        design = np.column_stack([template[m], np.ones(np.count_nonzero(m))])
        coefficients, *_ = np.linalg.lstsq(design, patches[i][m], rcond=None)
        residual = patches[i][m] - design @ coefficients
        mean_square[i] = float(np.mean(residual**2))
        inner = radius[m] > 0.5
        sums[i] = np.bincount(sector[m][inner], residual[inner], SECTORS)
        counts[i] = np.bincount(sector[m][inner], minlength=SECTORS)
    finite = np.isfinite(mean_square)
    if np.count_nonzero(finite) < 5:
        return flagged
    noise2 = float(np.median(mean_square[finite]))
    if not noise2 > 0.0:
        return flagged
    sector_sigmas = np.abs(sums) / np.sqrt(np.maximum(counts, 1.0) * noise2)
    ratio, sector_max = mean_square / noise2, np.max(sector_sigmas, axis=1)
    joint = (ratio > JOINT_RESIDUAL_RATIO) & (sector_max > JOINT_SECTOR_SIGMAS)
    flagged = finite & ((ratio > MAX_RESIDUAL_RATIO) | (sector_max > MAX_SECTOR_SIGMAS) | joint)
    return flagged


def flag_odd_dots(image: np.ndarray, dots: tuple[Dot, ...]) -> tuple[Dot, ...]:
    """The dots with those that do not match their siblings marked ``clean=False``."""
    odd = odd_dots(image, dots)
    if not np.any(odd):
        return tuple(dots)
    return tuple(replace(d, clean=False) if flag else d for d, flag in zip(dots, odd))
