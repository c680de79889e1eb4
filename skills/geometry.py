"""Rigid transforms as 4x4 float64 arrays named ``A2B`` (frame A coordinates to frame B).

Rotations are delegated to :class:`scipy.spatial.transform.Rotation`; nothing here writes
quaternion algebra by hand.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial.transform import Rotation

ORTHONORMAL_TOLERANCE = 1e-6


def check_transform(A2B: ArrayLike, name: str = "transform") -> np.ndarray:
    """Return ``A2B`` as a float64 4x4 array after checking it is a rigid transform.

    Raises:
        ValueError: with what was expected and what arrived.
    """
    array = np.asarray(A2B, dtype=np.float64)
    if array.shape != (4, 4):
        msg = f"{name}: expected a homogeneous transformation matrix with shape (4, 4), got shape {array.shape}"
        raise ValueError(msg)
    if not np.all(np.isfinite(array)):
        msg = f"{name}: expected finite values, got {array.tolist()}"
        raise ValueError(msg)
    if not np.allclose(array[3], (0.0, 0.0, 0.0, 1.0), atol=1e-9):
        msg = f"{name}: expected last row (0, 0, 0, 1), got {array[3].tolist()}"
        raise ValueError(msg)
    rotation = array[:3, :3]
    error = np.max(np.abs(rotation @ rotation.T - np.eye(3)))
    if error > ORTHONORMAL_TOLERANCE or np.linalg.det(rotation) <= 0:
        msg = (
            f"{name}: expected an orthonormal right-handed rotation (|R R^T - I| <= {ORTHONORMAL_TOLERANCE}, "
            f"det R = +1), got |R R^T - I| = {error:.3g}, det R = {np.linalg.det(rotation):.6g}"
        )
        raise ValueError(msg)
    return array


def make_transform(rotation: Rotation | ArrayLike, translation: ArrayLike) -> np.ndarray:
    """Build ``A2B`` from a rotation (``Rotation`` or 3x3 matrix) and a translation (3,) in mm."""
    out = np.eye(4)
    out[:3, :3] = rotation.as_matrix() if isinstance(rotation, Rotation) else np.asarray(rotation, float)
    out[:3, 3] = np.asarray(translation, dtype=np.float64).reshape(3)
    return out


def from_rotvec(rotvec: ArrayLike, translation: ArrayLike) -> np.ndarray:
    """Build ``A2B`` from a rotation vector (rad) and a translation (mm)."""
    return make_transform(Rotation.from_rotvec(np.asarray(rotvec, dtype=np.float64)), translation)


def to_rotvec(A2B: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Return (rotation vector in rad, translation in mm) of ``A2B``."""
    array = np.asarray(A2B, dtype=np.float64)
    return Rotation.from_matrix(array[:3, :3]).as_rotvec(), array[:3, 3].copy()


def invert(A2B: ArrayLike) -> np.ndarray:
    """Return ``B2A``, the inverse of a rigid transform, without a general matrix inverse."""
    array = np.asarray(A2B, dtype=np.float64)
    out = np.eye(4)
    out[:3, :3] = array[:3, :3].T
    out[:3, 3] = -array[:3, :3].T @ array[:3, 3]
    return out


def transform_points(A2B: ArrayLike, points_A: ArrayLike) -> np.ndarray:
    """Map points (N, 3) in frame A to frame B."""
    array = np.asarray(A2B, dtype=np.float64)
    points = np.asarray(points_A, dtype=np.float64).reshape(-1, 3)
    return points @ array[:3, :3].T + array[:3, 3]


def rotation_angle(A2B: ArrayLike) -> float:
    """Angle (rad) of the rotation part, the norm of its rotation vector."""
    return float(np.linalg.norm(Rotation.from_matrix(np.asarray(A2B, float)[:3, :3]).as_rotvec()))


def translation_norm(A2B: ArrayLike) -> float:
    """Norm (mm) of the translation part."""
    return float(np.linalg.norm(np.asarray(A2B, float)[:3, 3]))


def look_at(eye: ArrayLike, target: ArrayLike, up: ArrayLike = (0.0, 0.0, 1.0)) -> np.ndarray:
    """Camera-to-world transform of a camera at ``eye`` whose optical axis (+z) points at ``target``.

    Camera axes follow OpenCV: +x right, +y down, +z forward. ``up`` is the world direction that
    should appear upwards in the image; it must not be parallel to the viewing direction.
    """
    eye = np.asarray(eye, dtype=np.float64)
    z = np.asarray(target, dtype=np.float64) - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, dtype=np.float64))
    if np.linalg.norm(x) < 1e-9:
        msg = f"look_at: 'up' {tuple(up)} is parallel to the viewing direction {tuple(z)}"
        raise ValueError(msg)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return make_transform(np.column_stack([x, y, z]), eye)
