"""The paper's Table 1: its 8 image points decode as 061015 and PnP reproduces its expected pose."""

from __future__ import annotations

import numpy as np

from skills.vision import targets
from skills.vision.camera import CameraModel
from skills.vision.decode import decode_points
from skills.vision.pose import estimate_pose

# Table 1 (target 061015), rows in the table's order O, C, D, B, A, 06, 10, 15.
TABLE1_Q_MM = np.array(
    [
        (0.017, -0.105, 0.020),
        (16.118, 15.979, 0.017),
        (36.508, 36.498, 0.003),
        (-0.083, 15.533, 0.010),
        (15.505, 0.034, 0.032),
        (0.098, 31.004, 0.010),
        (15.526, 36.600, 0.002),
        (36.519, -0.094, 0.026),
    ]
)
TABLE1_Q_PX = np.array(
    [
        (927.819, 1322.297),
        (1093.635, 1257.100),
        (1304.275, 1172.926),
        (973.918, 1212.509),
        (1039.607, 1371.220),
        (1020.524, 1103.443),
        (1149.399, 1109.038),
        (1190.548, 1435.119),
    ]
)
TABLE1_T_MM = np.array([-42.307, 33.166, 300.810])
# The table's rotation; its third column is garbled in print (R33 = -0.100), so only columns 1-2 are compared.
TABLE1_R_COLUMNS_12 = np.array([[0.920, 0.391], [0.391, -0.917], [0.018, -0.075]])
# The intrinsics that reproduce the table (vision notes section 6), no distortion.
TABLE1_CAMERA = CameraModel("table1", 2448, 2048, np.array([[2354.0, 0.0, 1259.3], [0.0, 2354.0, 1063.6], [0.0, 0.0, 1.0]]), np.zeros(5))


def test_table1_points_decode_as_061015_in_table_order(rng):
    """The 8 pixel points, shuffled, decode as 061015 and come back in the table's row order."""
    for _ in range(8):
        detection = decode_points(TABLE1_Q_PX[rng.permutation(8)])
        assert detection is not None
        assert detection.code == "061015"
        np.testing.assert_array_equal(detection.points_px, TABLE1_Q_PX)


def test_table1_measured_dots_match_the_code():
    """Table 1's measured Q_j lie within 0.8 mm of the nominal 061015 layout (C is the farthest, 0.78 mm)."""
    assert np.max(np.linalg.norm(TABLE1_Q_MM - targets.nominal_dots("061015"), axis=1)) < 0.8


def test_table1_pnp_reproduces_the_expected_translation():
    """PnP from Table 1's q_j and Q_j gives t within 0.5 mm of the table and rotation columns within 0.03."""
    detection = decode_points(TABLE1_Q_PX)
    pose = estimate_pose(detection.points_px, TABLE1_Q_MM, TABLE1_CAMERA)
    assert np.linalg.norm(pose.M2C[:3, 3] - TABLE1_T_MM) < 0.5
    np.testing.assert_allclose(pose.M2C[:3, :2], TABLE1_R_COLUMNS_12, atol=0.03)
    # The table is ~1.5 px inconsistent in itself: the residual shows it, and the covariance follows.
    assert 1.0 < pose.reprojection_rms_px < 2.0
    assert 0.2 < pose.translation_sigma_mm[2] < 3.0
