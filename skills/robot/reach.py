"""Can the arm reach a flange pose? Asked of the arm's own kinematic model before a plan is used."""

from __future__ import annotations

from collections.abc import Callable
from types import SimpleNamespace

import numpy as np

from skills.robot.arm import UnreachablePose
from skills.robot.ur_kinematics import DEFAULT_JOINT_LIMITS, ELBOW_UP_SEED, DHParameters, inverse

ReachCheck = Callable[[np.ndarray], "bool | str"]
# Measured on calibration plans for the UR10: poses with the wrist within ~10 deg of straight made
# a third of the next straight-line moves pass the wrist singularity.
MIN_SINGULARITY_DEG = 15.0


def ik_reach_check(arm, min_singularity_deg: float = MIN_SINGULARITY_DEG) -> ReachCheck | None:
    """A check ``F2B -> True | reason`` by the arm's nominal inverse kinematics, or None without a model.

    Uses the arm's ``dh_nominal`` (the controller's model), ``joint_limits`` and current ``joints()``
    (to pick the nearest branch), as the simulated arm offers them; an arm that offers no model
    (a real controller answers only when asked to move) gets None: its moves are checked as they start.
    A pose whose wrist (joint 5) or elbow (joint 3) is within ``min_singularity_deg`` of straight
    counts as unreachable too: straight-line moves to and from it flip joints (the UR refuses them).
    """
    dh = getattr(arm, "dh_nominal", None)
    if dh is None:
        return None
    limits = getattr(arm, "joint_limits", DEFAULT_JOINT_LIMITS)
    q_near = np.asarray(arm.joints(), dtype=np.float64)

    def check(F2B: np.ndarray) -> bool | str:
        try:
            q = inverse(dh, F2B, q_near=q_near, joint_limits=limits, name="F2B")
        except UnreachablePose as error:
            return str(error)
        for joint, what in ((4, "wrist"), (2, "elbow")):
            bend = np.degrees(np.arcsin(min(1.0, abs(np.sin(q[joint])))))
            if bend < min_singularity_deg:
                return f"near the {what} singularity: joint {joint + 1} {bend:.1f} deg from straight (< {min_singularity_deg:g} deg)"
        return True

    return check


def nominal_reach_check(start_F2B: np.ndarray, dh: DHParameters | None = None,
                        joint_limits=DEFAULT_JOINT_LIMITS) -> ReachCheck:
    """:func:`ik_reach_check` of an arm not built yet: the nominal model (default UR10) standing at
    ``start_F2B`` (solved on the elbow-up branch, as the simulated cell starts), for checks before a run.

    Raises:
        UnreachablePose: the start pose itself is out of reach.
    """
    dh = dh or DHParameters.ur10()
    q_start = inverse(dh, start_F2B, ELBOW_UP_SEED, joint_limits=joint_limits, name="start pose")
    arm = SimpleNamespace(dh_nominal=dh, joint_limits=joint_limits, joints=lambda: q_start)
    check = ik_reach_check(arm)
    assert check is not None
    return check
