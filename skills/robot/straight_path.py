"""Straight-line flange moves: the commanded poses along the way, and the check that the arm can follow
them (every sample reachable, no joint flipping branch at a singularity), before anything moves."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from skills.robot.arm import UnreachablePose
from skills.robot.ur_kinematics import DHParameters, describe_pose, inverse

#: Spacing of the inverse-kinematics samples checked along a path when it is planned (mm, rad).
PATH_SAMPLE_MM = 25.0
PATH_SAMPLE_RAD = 0.05
MAX_PATH_SAMPLES = 200
#: A joint that jumps more than this between path samples means a branch flip near a singularity.
MAX_JOINT_JUMP_RAD = 1.0


class StraightPath:
    """Commanded flange poses from ``start`` to ``end``: straight line in translation, slerp in rotation."""

    def __init__(self, start: np.ndarray, end: np.ndarray) -> None:
        self.start = start
        self.end = end
        self.distance_mm = float(np.linalg.norm(end[:3, 3] - start[:3, 3]))
        self.angle_rad = float(np.linalg.norm(Rotation.from_matrix(start[:3, :3].T @ end[:3, :3]).as_rotvec()))
        self._slerp = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([start[:3, :3], end[:3, :3]])))

    def pose(self, s: float) -> np.ndarray:
        """The flange pose a fraction ``s`` in [0, 1] of the way."""
        out = np.eye(4)
        out[:3, :3] = self._slerp(s).as_matrix()
        out[:3, 3] = (1.0 - s) * self.start[:3, 3] + s * self.end[:3, 3]
        return out


def plan_straight_path(dh: DHParameters, path: StraightPath, q_start: np.ndarray, joint_limits, target: np.ndarray,
                       then: Sequence[np.ndarray] = ()) -> np.ndarray:
    """Joints (N + 1, 6) at evenly spaced fractions of ``path``, starting from ``q_start``; with ``then``,
    also checked that the arm can go on from the path's end in straight lines through those poses
    (:func:`plan_approach`).

    Raises:
        UnreachablePose: the target, or a pose on the way, is out of reach or past a joint limit, or the
            path passes a singularity (a joint would jump by more than ``MAX_JOINT_JUMP_RAD``), or the
            approach ``then`` cannot be made from the configuration the path ends in.
    """
    count = int(min(MAX_PATH_SAMPLES, max(1, math.ceil(max(path.distance_mm / PATH_SAMPLE_MM, path.angle_rad / PATH_SAMPLE_RAD)))))
    # Check the end first, so an unreachable target is reported as such.
    inverse(dh, path.end, q_near=q_start, joint_limits=joint_limits, name="move_linear target")
    joints = [np.asarray(q_start, dtype=np.float64)]
    for k in range(1, count + 1):
        s = k / count
        try:
            q = inverse(dh, path.pose(s), q_near=joints[-1], joint_limits=joint_limits, name="path")
        except UnreachablePose as error:
            msg = f"move_linear target {describe_pose(target)}: the straight path is unreachable at {s:.0%}: {error}"
            raise UnreachablePose(msg) from None
        jump = np.abs(q - joints[-1])
        if jump.max() > MAX_JOINT_JUMP_RAD:
            k_joint = int(np.argmax(jump))
            msg = (
                f"move_linear target {describe_pose(target)}: the straight path passes a singularity near {s:.0%} "
                f"(joint {k_joint + 1} would jump by {jump[k_joint]:.2f} rad)"
            )
            raise UnreachablePose(msg)
        joints.append(q)
    if then:
        try:
            plan_approach(dh, path.end, joints[-1], then, joint_limits)
        except UnreachablePose as error:
            raise UnreachablePose(f"move_linear target {describe_pose(target)}: {error}") from None
    return np.array(joints)


def plan_approach(dh: DHParameters, F2B_from: np.ndarray, q_from: np.ndarray, then: Sequence[np.ndarray], joint_limits) -> np.ndarray:
    """Check that the arm, at ``F2B_from`` in configuration ``q_from``, can go on in straight lines
    through each pose of ``then`` in turn (the approach that follows a move); returns the last joints.

    Raises:
        UnreachablePose: a pose of ``then``, or a point on the way to it, is out of reach from that
            configuration (the arm would have to change branch), or the way passes a singularity.
    """
    q, start = np.asarray(q_from, dtype=np.float64), F2B_from
    for pose in then:
        try:
            q = plan_straight_path(dh, StraightPath(start, pose), q, joint_limits, pose)[-1]
        except UnreachablePose as error:
            msg = f"the straight approach that follows, to {describe_pose(pose)}, cannot be made from this configuration: {error}"
            raise UnreachablePose(msg) from None
        start = pose
    return q
