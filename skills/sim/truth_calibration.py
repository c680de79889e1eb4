"""TEMPORARY: a rig calibration file written from the simulator's truth, so the alignment job can run
before the calibration tree exists. To be removed when `run-tree tasks/calibrate.yaml` writes
`tasks/rig.calibration.yaml` from rendered boards (issue 4). Nothing else may import this module.
"""

from __future__ import annotations

import numpy as np

from skills.sim.rig import Rig
from skills.vision.calibration.refine import TransformStd
from skills.vision.calibration_file import CalibratedTransform, CameraCalibration, RigCalibration


def calibration_from_truth(rig: Rig, seed: int | None) -> RigCalibration:
    """The rig's true intrinsics and transforms, labelled as such in the file's notes."""
    cameras = {
        name: CameraCalibration(name, model.width, model.height, model.K, model.dist, 0.0)
        for name, model in (("global", rig.global_camera), ("local", rig.local_camera))
    }
    zero = TransformStd(np.zeros(3), np.zeros(3))
    return RigCalibration(
        cameras,
        CalibratedTransform(rig.G2P, zero, 0.0),
        CalibratedTransform(rig.F2P, zero, 0.0),
        date="simulator truth",
        seed=seed,
        notes="TEMPORARY: written from the simulator's truth by skills/sim/truth_calibration.py, not calibrated",
    )
