"""Motion maths of the alignment loop: the next flange pose (eq. 4) and limited, in-view corrections.

A correction ``dT = M2P_current @ inv(M2P_expected)`` (eq. 3) applied to the flange by eq. 4 brings
the target's pose in the local camera to ``M2P_expected``. Too large a correction is cut down by
moving the target, in the camera frame, along the path from its current to its expected pose (slerp in
rotation, straight line in translation): both ends are in view, and so is every pose in between.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial.transform import Rotation, Slerp

from skills.geometry import check_transform, invert

#: Samples used to find where a correction first exceeds the translation limit, before bisection.
_SEARCH_SAMPLES = 65
_BISECTION_STEPS = 40


def next_flange_pose(F2B_current: ArrayLike, F2P: ArrayLike, dT: ArrayLike) -> np.ndarray:
    """Eq. 4: ``F2B_e = F2B_i @ P2F @ dT @ inv(P2F)`` with ``P2F = inv(F2P)``.

    Args:
        F2B_current: the flange in the base now (4x4, mm).
        F2P: the hand-eye transform, flange in the local camera (4x4, mm).
        dT: the correction ``M2P_current @ inv(M2P_expected)`` (4x4, mm).

    Returns:
        The flange pose that puts the target at its expected pose in the camera (4x4, mm).
    """
    F2B = check_transform(F2B_current, "F2B_current")
    P2F = invert(check_transform(F2P, "F2P"))
    correction = check_transform(dT, "dT")
    return F2B @ P2F @ correction @ invert(P2F)


def interpolate_target_pose(M2P_current: ArrayLike, M2P_expected: ArrayLike, s: float | ArrayLike) -> np.ndarray:
    """The target pose a fraction ``s`` of the way from current to expected (slerp + linear).

    Args:
        s: fraction in [0, 1], a scalar or an array of shape (N,).

    Returns:
        ``M2P_s``, shape (4, 4), or (N, 4, 4) for an array ``s``.
    """
    current = check_transform(M2P_current, "M2P_current")
    expected = check_transform(M2P_expected, "M2P_expected")
    fractions = np.asarray(s, dtype=np.float64)
    if np.any(~np.isfinite(fractions)) or np.any(fractions < 0.0) or np.any(fractions > 1.0):
        msg = f"interpolate_target_pose: expected s in [0, 1], got {fractions.tolist()}"
        raise ValueError(msg)
    return _interpolate(current, expected, fractions)


def _interpolate(current: np.ndarray, expected: np.ndarray, fractions: np.ndarray) -> np.ndarray:
    flat = np.atleast_1d(fractions)
    slerp = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([current[:3, :3], expected[:3, :3]])))
    out = np.tile(np.eye(4), (flat.size, 1, 1))
    out[:, :3, :3] = slerp(flat).as_matrix()
    out[:, :3, 3] = (1.0 - flat)[:, None] * current[:3, 3] + flat[:, None] * expected[:3, 3]
    return out[0] if fractions.ndim == 0 else out


def _step_sizes(current: np.ndarray, expected: np.ndarray, fractions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(rotation rad, translation mm) of ``dT_step = M2P_current @ inv(M2P_s)`` for each fraction."""
    M2P_s = _interpolate(current, expected, np.atleast_1d(fractions))
    # inv(M2P_s) = [R_s^T, -R_s^T t_s]; so dT_step = [R_c R_s^T, t_c - R_c R_s^T t_s].
    R_step = current[:3, :3] @ np.transpose(M2P_s[:, :3, :3], (0, 2, 1))
    t_step = current[:3, 3] - np.einsum("nij,nj->ni", R_step, M2P_s[:, :3, 3])
    angles = np.linalg.norm(Rotation.from_matrix(R_step).as_rotvec(), axis=1)
    return angles, np.linalg.norm(t_step, axis=1)


def limited_correction(
    M2P_current: ArrayLike,
    M2P_expected: ArrayLike,
    max_rotation_rad: float,
    max_translation_mm: float,
) -> tuple[np.ndarray, float]:
    """The largest partial correction along the in-view path that stays within both step limits.

    ``dT_step = M2P_current @ inv(M2P_s)`` for the largest ``s <= 1`` such that every step up to
    ``s`` rotates by at most ``max_rotation_rad`` and translates by at most ``max_translation_mm``.
    Applied by eq. 4 it moves the target in the camera to ``M2P_s``, on the path between its current
    and expected image poses, so it stays in view. ``s == 1`` means the full correction (eq. 3).

    Returns:
        (``dT_step`` 4x4 mm, ``s`` in (0, 1]).

    Raises:
        ValueError: on a bad transform or a non-positive limit.
    """
    current = check_transform(M2P_current, "M2P_current")
    expected = check_transform(M2P_expected, "M2P_expected")
    for name, value in (("max_rotation_rad", max_rotation_rad), ("max_translation_mm", max_translation_mm)):
        if not (np.isfinite(value) and value > 0):
            msg = f"limited_correction: expected a positive finite {name}, got {value}"
            raise ValueError(msg)
    # The step's rotation grows linearly with s (slerp), so its limit gives s directly.
    full_angle, full_translation = _step_sizes(current, expected, np.array([1.0]))
    s_max = 1.0 if full_angle[0] <= max_rotation_rad else max_rotation_rad / full_angle[0]
    if full_translation[0] <= max_translation_mm and s_max == 1.0:
        s = 1.0
    else:
        # Translation of the step need not be monotonic in s: find its first crossing of the limit.
        grid = np.linspace(0.0, s_max, _SEARCH_SAMPLES)
        _, translations = _step_sizes(current, expected, grid)
        over = np.nonzero(translations > max_translation_mm)[0]
        if over.size == 0:
            s = s_max
        else:
            low, high = grid[over[0] - 1], grid[over[0]]
            for _ in range(_BISECTION_STEPS):
                middle = 0.5 * (low + high)
                if _step_sizes(current, expected, np.array([middle]))[1][0] > max_translation_mm:
                    high = middle
                else:
                    low = middle
            s = float(low)
    return current @ invert(_interpolate(current, expected, np.asarray(s))), float(s)
