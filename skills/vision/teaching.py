"""Teaching the task table (paper Table 1): from local-camera observations of a target held
pre-aligned on the tool, the entry's image points and expected pose."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial.transform import Rotation

from skills import geometry
from skills.vision.service import TargetObservation
from skills.vision.task_table import TaskEntry


def mean_pose(poses: Sequence[np.ndarray]) -> np.ndarray:
    """The mean of rigid transforms: chordal mean rotation (scipy) and mean translation."""
    if not poses:
        msg = "mean_pose: expected at least one pose, got none"
        raise ValueError(msg)
    stack = np.stack([geometry.check_transform(p, "pose") for p in poses])
    rotation = Rotation.from_matrix(stack[:, :3, :3]).mean()
    return geometry.make_transform(rotation, stack[:, :3, 3].mean(axis=0))


def entry_from_observations(code: str, dots_mm: ArrayLike, observations: Sequence[TargetObservation], dot_diameter_mm: float) -> TaskEntry:
    """A task-table entry from several frames of the held target (averaged to beat pixel noise).

    Raises:
        ValueError: when no frame found the target, or a frame saw another code.
    """
    found = [o for o in observations if o.found and o.code == code]
    if not found:
        msg = f"teaching {code}: the local camera found the target in none of {len(observations)} frames"
        raise ValueError(msg)
    image_points = np.mean([o.points_px for o in found], axis=0)
    return TaskEntry(code, np.asarray(dots_mm, float), image_points, mean_pose([o.M2C for o in found]), dot_diameter_mm)
