"""A small flat target's two-fold pose ambiguity settled by a second view from a known arm motion.

Far away a flat target's image fits two poses nearly as well (IPPE's two solutions: the target's
tilt mirrored about the line of sight). When neither the pixels nor an expected orientation tell them
apart, moving the camera sideways by a known amount does: the true pose stays put in the robot base,
while the mirror image follows the line of sight, which turns by about b / d (baseline over
distance), so the wrong solution moves by about twice that. Each view's candidates are put in the
base with the arm's reported pose and the calibration (no truth), and the one pair that agrees
settles it; anything less clear is refused.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from skills import geometry

# The consistent pair must agree within this rotation (global-camera rotation noise is ~0.1-0.5 deg)...
AGREE_RAD = math.radians(2.5)
# ...and every pair involving the other candidate of the second view must be at least this far apart.
APART_RAD = math.radians(5.0)


def sideways_camera_move(G2B: ArrayLike, M2G: ArrayLike, baseline_mm: float) -> np.ndarray:
    """(4, 4) the camera pose ``G2B`` moved by ``baseline_mm`` across the line of sight to the target.

    The direction is the camera's x axis with its component along the line of sight removed (the
    distance to the target stays about the same, the target stays in view); negative moves the other way.
    """
    G2B = geometry.check_transform(G2B, "G2B")
    sight = np.asarray(M2G, dtype=np.float64)[:3, 3]
    sight = sight / np.linalg.norm(sight)
    x = np.array([1.0, 0.0, 0.0]) - sight * sight[0]
    x /= np.linalg.norm(x)
    step = geometry.make_transform(np.eye(3), baseline_mm * x)
    return G2B @ step


def settle_by_two_views(
    first: Sequence[ArrayLike], G2B_first: ArrayLike, second: Sequence[ArrayLike], G2B_second: ArrayLike,
    agree_rad: float = AGREE_RAD, apart_rad: float = APART_RAD,
) -> tuple[np.ndarray | None, str]:
    """The target pose in the second view (M2G, 4x4) consistent with the first, or None and why.

    Args:
        first, second: each view's candidate poses M2G (one or two; two when unresolved).
        G2B_first, G2B_second: the camera's pose in the robot base at each view (arm pose and calibration).
    """
    if not first or not second:
        return None, "a view without a pose"
    B2G_second = geometry.invert(geometry.check_transform(G2B_second, "G2B_second"))
    G2B_first = geometry.check_transform(G2B_first, "G2B_first")
    predicted = [B2G_second @ G2B_first @ np.asarray(M2G, dtype=np.float64) for M2G in first]
    gaps = np.array([[geometry.rotation_angle(p @ geometry.invert(np.asarray(c, dtype=np.float64))) for c in second] for p in predicted])
    i, j = np.unravel_index(int(np.argmin(gaps)), gaps.shape)
    best = float(gaps[i, j])
    if best > agree_rad:
        return None, f"the views agree on no pose (closest {math.degrees(best):.2f} deg apart, at most {math.degrees(agree_rad):.2f})"
    others = np.delete(gaps, j, axis=1)
    if others.size and float(np.min(others)) < apart_rad:
        return None, (f"both poses of the second view agree with the first ({math.degrees(best):.2f} and "
                      f"{math.degrees(float(np.min(others))):.2f} deg): the move did not tell them apart")
    return np.asarray(second[j], dtype=np.float64), ""
