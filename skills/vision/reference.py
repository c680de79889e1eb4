"""Measuring against the taught view with the same dots.

The fine servo compares the target's pose now with the pose taught for it (eq. 3:
``dT = M2P @ inv(M2P_e)``). Both are PnP solutions on the task table's dots ``Q_j``, and what is wrong
in ``Q_j`` (the instrument's few micrometres, a print off its drawing, a bowed plate) biases both by
nearly the same amount, since the two views are nearly the same: it cancels in ``dT``, but only if both
poses rest on the same dots. A tilt is the weak direction of a small flat target, and dropping one dot
moves its bias by up to ~0.1 deg (measured on line 3 with 5 um dot errors: the taught pose and the
station's from 7 or 6 of the 8 dots differed by 0.06-0.09 deg more than the true relations did).

So the taught reference is solved again from the taught image points ``q_j`` (the task table's, paper
Table 1) of exactly the dots the measurement used, with the measurement's own weights, and the
measured pose is expressed against the table's ``M2P_e``::

    M2C_referenced = M2C @ inv(M2C_taught(same dots)) @ M2P_e

so that ``M2C_referenced @ inv(M2P_e) = M2C @ inv(M2C_taught(same dots))``: the deviation eq. 3 gives
is the one between two views of the same dots.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from skills import geometry
from skills.vision.camera import CameraModel
from skills.vision.pose import estimate_pose


def taught_pose(taught_px: ArrayLike, dots_mm: ArrayLike, used: ArrayLike, camera: CameraModel, M2C_taught: ArrayLike,
                sigmas_px: ArrayLike | None = None, dot_diameter_mm: float | None = None) -> np.ndarray:
    """The taught target pose solved from the taught image points of the ``used`` dots only.

    Args:
        taught_px: (8, 2) the task table's image points q_j.
        dots_mm: (8, 3) the task table's dots Q_j.
        used: (8,) bool, the dots the measurement to compare rests on.
        camera: the calibrated camera the table was taught with.
        M2C_taught: (4, 4) the table's expected pose (chooses between a flat target's two solutions).
        sigmas_px: (8,) the measurement's centre sigmas (its weights), or None for equal weights.
        dot_diameter_mm: as in :func:`skills.vision.pose.estimate_pose`.

    Raises:
        ValueError: on shapes that do not match, or fewer than 4 dots used.
    """
    points = np.asarray(taught_px, dtype=np.float64)
    dots = np.asarray(dots_mm, dtype=np.float64)
    used = np.asarray(used, dtype=bool)
    if points.shape != (len(dots), 2) or used.shape != (len(dots),):
        msg = f"taught_pose: expected {len(dots)} taught points and a used flag per dot, got {points.shape} and {used.shape}"
        raise ValueError(msg)
    if np.count_nonzero(used) < 4:
        msg = f"taught_pose: expected at least 4 dots used, got {int(np.count_nonzero(used))}"
        raise ValueError(msg)
    M2C_taught = geometry.check_transform(M2C_taught, "taught_pose M2C_taught")
    sigmas = None if sigmas_px is None else np.asarray(sigmas_px, dtype=np.float64)[used]
    pose = estimate_pose(points[used], dots[used], camera, sigmas, dot_diameter_mm=dot_diameter_mm, R_prior=M2C_taught,
                         reject_outliers=False)
    options = [pose.M2C] + ([pose.alternative_M2C] if pose.alternative_M2C is not None else [])
    return min(options, key=lambda M2C: geometry.rotation_angle(M2C @ geometry.invert(M2C_taught)))


def referenced_pose(M2C: ArrayLike, taught_same_dots: ArrayLike, M2C_taught: ArrayLike) -> np.ndarray:
    """``M2C`` expressed against the table's ``M2C_taught`` (module docstring): its deviation from
    ``M2C_taught`` is its deviation from ``taught_same_dots``."""
    M2C = geometry.check_transform(M2C, "referenced_pose M2C")
    same = geometry.check_transform(taught_same_dots, "referenced_pose taught_same_dots")
    return M2C @ geometry.invert(same) @ geometry.check_transform(M2C_taught, "referenced_pose M2C_taught")
