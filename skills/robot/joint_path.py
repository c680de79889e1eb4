"""Joint-space moves (UR ``movej``): every joint goes linearly from its start to its end angle, all
arriving together, so the flange follows a curve. Planned and checked before anything moves.

A transit between stations is a joint move: shorter in time than a straight line, and free of the
singularities a straight line can cross. Its path is checked on the arm's model: the end joints
(inverse kinematics on the branch of the current joints, within the limits) and, at samples along
the way, the arm's distance to itself (:data:`SELF_COLLISION_MARGIN_MM`); the caller checks the
flange poses against the safety envelope and its keep-out boxes.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from skills.robot.arm import UnreachablePose
from skills.robot.straight_path import plan_approach
from skills.robot.ur_kinematics import DHParameters, describe_pose, forward, inverse_solutions

#: Samples along a joint path for the checks: one per this many radians of the leading joint.
SAMPLE_RAD = 0.05
MAX_SAMPLES = 200
#: Clearance between the links of the arm's model, centre line to centre line: the UR10's links are
#: tubes of roughly 90-120 mm diameter (UR10 technical drawing), so two of them touch below ~100 mm.
SELF_COLLISION_MARGIN_MM = 120.0
#: ur-rtde's moveJ defaults (rtde_control_interface.h): 1.05 rad/s and 1.4 rad/s^2.
JOINT_SPEED_RAD_S = 1.05
JOINT_ACC_RAD_S2 = 1.4
_POINTS_PER_LINK = 6


@dataclass(frozen=True, eq=False)
class JointPath:
    """A planned joint move: start and end joints (rad) and the flange poses at samples along it."""

    q_start: np.ndarray
    q_end: np.ndarray
    flange_poses: np.ndarray  # (N + 1, 4, 4), mm, nominal model, s = k / N

    @property
    def span_rad(self) -> float:
        """The leading joint's travel (what UR's movej speed and acceleration refer to)."""
        return float(np.max(np.abs(self.q_end - self.q_start)))

    def joints_at(self, s: float) -> np.ndarray:
        """Joints a fraction ``s`` in [0, 1] of the way."""
        return self.q_start + s * (self.q_end - self.q_start)

    @property
    def flange_length_mm(self) -> float:
        """Length of the flange's curve (sum over the samples)."""
        return float(np.sum(np.linalg.norm(np.diff(self.flange_poses[:, :3, 3], axis=0), axis=1)))

    def rates(self, speed_mm_s: float, acc_mm_s2: float, joint_speed_rad_s: float = JOINT_SPEED_RAD_S,
              joint_acc_rad_s2: float = JOINT_ACC_RAD_S2) -> tuple[float, float]:
        """Peak speed (1/s) and acceleration (1/s^2) of the path fraction s, such that neither the
        leading joint nor the flange (its fastest stretch between samples) exceeds its limits."""
        count = len(self.flange_poses) - 1
        steps = np.linalg.norm(np.diff(self.flange_poses[:, :3, 3], axis=0), axis=1) if count > 0 else np.zeros(1)
        flange_per_s = float(np.max(steps)) * count if count > 0 else 0.0  # mm per unit of s, at worst
        speed, acc = math.inf, math.inf
        if self.span_rad > 0:
            speed, acc = joint_speed_rad_s / self.span_rad, joint_acc_rad_s2 / self.span_rad
        if flange_per_s > 0:
            speed, acc = min(speed, speed_mm_s / flange_per_s), min(acc, acc_mm_s2 / flange_per_s)
        return speed, acc


def link_points(dh: DHParameters, q: np.ndarray) -> np.ndarray:
    """Origins of the base and of the six joint frames for joints ``q`` (N, 6): shape (N, 7, 3), mm."""
    q = np.asarray(q, dtype=np.float64).reshape(-1, 6)
    out = np.zeros((q.shape[0], 7, 3))
    frame = np.tile(np.eye(4), (q.shape[0], 1, 1))
    for i in range(6):
        theta = q[:, i] + dh.theta_offset[i]
        ct, st = np.cos(theta), np.sin(theta)
        ca, sa = math.cos(dh.alpha[i]), math.sin(dh.alpha[i])
        link = np.zeros((q.shape[0], 4, 4))
        link[:, 0, 0], link[:, 0, 1], link[:, 0, 2], link[:, 0, 3] = ct, -st * ca, st * sa, dh.a[i] * ct
        link[:, 1, 0], link[:, 1, 1], link[:, 1, 2], link[:, 1, 3] = st, ct * ca, -ct * sa, dh.a[i] * st
        link[:, 2, 1], link[:, 2, 2], link[:, 2, 3] = sa, ca, dh.d[i]
        link[:, 3, 3] = 1.0
        frame = frame @ link
        out[:, i + 1] = frame[:, :3, 3]
    return out


# Pairs of model segments (indices into link_points) that must keep the margin: the base column and the
# upper arm against the wrist and flange, and the base column against the forearm.
_CHECKED_PAIRS = (((0, 1), (3, 4)), ((0, 1), (4, 5)), ((0, 1), (5, 6)), ((1, 2), (4, 5)), ((1, 2), (5, 6)), ((0, 1), (2, 3)))


def self_clearance_mm(dh: DHParameters, q: np.ndarray) -> np.ndarray:
    """The smallest distance between checked link pairs of the model, per configuration (N,), mm."""
    points = link_points(dh, q)
    t = np.linspace(0.0, 1.0, _POINTS_PER_LINK)[None, :, None]
    clearance = np.full(points.shape[0], np.inf)
    for (a0, a1), (b0, b1) in _CHECKED_PAIRS:
        pa = points[:, a0, None] + t * (points[:, a1, None] - points[:, a0, None])  # (N, P, 3)
        pb = points[:, b0, None] + t * (points[:, b1, None] - points[:, b0, None])
        distances = np.linalg.norm(pa[:, :, None, :] - pb[:, None, :, :], axis=-1)
        clearance = np.minimum(clearance, distances.reshape(points.shape[0], -1).min(axis=1))
    return clearance


def plan_joint_path(dh: DHParameters, q_start: np.ndarray, F2B_target: np.ndarray, joint_limits,
                    self_margin_mm: float = SELF_COLLISION_MARGIN_MM, q_near: np.ndarray | None = None,
                    then: Sequence[np.ndarray] = ()) -> JointPath:
    """The joint move from ``q_start`` to ``F2B_target``: its inverse kinematics nearest ``q_near``.

    With ``then`` (the poses a straight approach goes through after the move, e.g. a stand-off and the
    goal behind it), the configuration nearest ``q_near`` from which that approach can be made: near
    the edge of the reach, or of a wrist singularity, the nearest branch can reach the move's end but
    not a goal 15 mm further on, which another branch reaches.

    ``q_near`` should be the arm's reference configuration (where the job started, the way a UR
    program's waypoints are taught in one configuration), not the current joints: the nearest
    solution to wherever the arm is can be another wrist or elbow branch, from which the straight
    approach that follows a transit crosses a singularity. Default: ``q_start``.

    Raises:
        UnreachablePose: the target is out of reach or past a joint limit, no configuration reaching it
            can make the approach ``then``, or the arm would come closer to itself than
            ``self_margin_mm`` on the way (with where and how close).
    """
    q_start = np.asarray(q_start, dtype=np.float64).reshape(6)
    near = q_start if q_near is None else np.asarray(q_near, dtype=np.float64).reshape(6)
    q_end = _end_joints(dh, F2B_target, near, joint_limits, then)
    span = float(np.max(np.abs(q_end - q_start)))
    count = int(min(MAX_SAMPLES, max(1, math.ceil(span / SAMPLE_RAD))))
    fractions = np.linspace(0.0, 1.0, count + 1)
    joints = q_start[None, :] + fractions[:, None] * (q_end - q_start)[None, :]
    clearance = self_clearance_mm(dh, joints)
    # The start pose itself may be tight (where the arm already is); only getting tighter is refused.
    worst = int(np.argmin(clearance))
    if clearance[worst] < self_margin_mm and clearance[worst] < clearance[0] - 1e-6:
        msg = (
            f"move_joint target {describe_pose(F2B_target)}: the joint path brings the arm within "
            f"{clearance[worst]:.0f} mm of itself at {fractions[worst]:.0%} (self-collision margin {self_margin_mm:g} mm)"
        )
        raise UnreachablePose(msg)
    return JointPath(q_start, q_end, forward(dh, joints))


def _end_joints(dh: DHParameters, F2B_target: np.ndarray, near: np.ndarray, joint_limits, then: Sequence[np.ndarray]) -> np.ndarray:
    """The end configuration nearest ``near`` (from which the approach ``then`` can be made)."""
    solutions = inverse_solutions(dh, F2B_target, q_near=near, joint_limits=joint_limits, name="move_joint target")
    if not then:
        return next(solutions)
    first_error = None
    for q_end in solutions:
        try:
            plan_approach(dh, F2B_target, q_end, then, joint_limits)
        except UnreachablePose as error:
            first_error = first_error or error
            continue
        return q_end
    msg = f"move_joint target {describe_pose(F2B_target)}: no configuration reaching it can go on as asked: {first_error}"
    raise UnreachablePose(msg)
