"""Teaching the task table (paper Table 1): from local-camera observations of a target held
pre-aligned on the tool, the entry's image points and expected pose.

A target can be mounted on the tool several times (each mounting seats it again on the teaching
fixture, with that mounting's own registration error): the entry is then the mean over the mountings
(:func:`entry_from_mountings`), whose registration errors average down as 1/sqrt(N), and the
mountings' spread about that mean (:func:`remount_spread`) is the fixture's remount repeatability as
the camera sees it."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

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


@dataclass(frozen=True)
class RemountSpread:
    """How far the mountings' taught poses lie from their mean (all zero for one mounting).

    Attributes:
        mountings: how many mountings were taught.
        rms_mm / max_mm: root mean square and largest distance of a mounting's target origin from the mean's (mm).
        rms_deg / max_deg: the same for the angle between a mounting's orientation and the mean's (deg).
    """

    mountings: int
    rms_mm: float
    max_mm: float
    rms_deg: float
    max_deg: float

    def as_dict(self) -> dict:
        return {"mountings": self.mountings, "rms_mm": round(self.rms_mm, 4), "max_mm": round(self.max_mm, 4),
                "rms_deg": round(self.rms_deg, 4), "max_deg": round(self.max_deg, 4)}


def remount_spread(poses: Sequence[np.ndarray], mean: np.ndarray) -> RemountSpread:
    """The mountings' ``poses`` (M2P) about their ``mean``."""
    deviations = [geometry.invert(mean) @ geometry.check_transform(p, "pose") for p in poses]
    mm = np.array([np.linalg.norm(d[:3, 3]) for d in deviations])
    deg = np.degrees([geometry.rotation_angle(d) for d in deviations])
    return RemountSpread(len(poses), float(np.sqrt(np.mean(mm**2))), float(mm.max()), float(np.sqrt(np.mean(deg**2))), float(deg.max()))


def entry_from_mountings(code: str, dots_mm: ArrayLike, mountings: Sequence[Sequence[TargetObservation]],
                         dot_diameter_mm: float) -> tuple[TaskEntry, RemountSpread]:
    """A task-table entry from several mountings of the target on the tool, each observed over several
    frames: every mounting's entry (:func:`entry_from_observations`), then their mean image points and
    mean pose (:func:`mean_pose`), and the mountings' spread about it.

    Raises:
        ValueError: when no mounting is given, or a mounting's frames did not find the target.
    """
    if not mountings:
        msg = f"teaching {code}: expected at least one mounting, got none"
        raise ValueError(msg)
    entries = []
    for k, observations in enumerate(mountings, start=1):
        try:
            entries.append(entry_from_observations(code, dots_mm, observations, dot_diameter_mm))
        except ValueError as error:
            msg = f"{error} (mounting {k} of {len(mountings)})"
            raise ValueError(msg) from error
    poses = [e.M2P_expected for e in entries]
    mean = mean_pose(poses)
    entry = TaskEntry(code, np.asarray(dots_mm, float), np.mean([e.image_points_px for e in entries], axis=0), mean, dot_diameter_mm)
    return entry, remount_spread(poses, mean)
