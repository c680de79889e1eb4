"""Measuring against the taught view on the same dots (skills.vision.reference): what is wrong in the
task table's dots cancels in eq. 3 even when the station's frame leaves out a dot the teaching used."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from skills import geometry
from skills.sim.rig import default_rig
from skills.vision import targets
from skills.vision.pose import estimate_pose
from skills.vision.reference import referenced_pose, taught_pose

LOCAL = default_rig().local_camera
CODE = "020812"


def _view(tilt_deg: float = 8.0) -> np.ndarray:
    """The target 300 mm in front of the local camera, a little tilted (a taught view)."""
    rotation = (Rotation.from_euler("x", tilt_deg, degrees=True) * Rotation.from_matrix(np.diag([1.0, -1.0, -1.0]))).as_matrix()
    return geometry.make_transform(rotation, np.array([0.0, 0.0, 300.0]) - rotation @ np.array([16.0, 18.0, 0.0]))


def _image(dots_true: np.ndarray, M2C: np.ndarray, rng, noise_px: float) -> np.ndarray:
    return LOCAL.project(geometry.transform_points(M2C, dots_true)) + rng.normal(0.0, noise_px, (len(dots_true), 2))


def _dT_error_deg(M2C_now: np.ndarray, M2C_taught: np.ndarray, true_dT: np.ndarray) -> float:
    return math.degrees(geometry.rotation_angle(M2C_now @ geometry.invert(M2C_taught) @ geometry.invert(true_dT)))


def test_a_dot_left_out_at_the_station_does_not_shift_the_deviation():
    """The table's dots 20 um off the printed ones (a print off its drawing, measured with 20 um error):
    taught on 8 dots (5 frames), measured at the station on 7 (centre noise 0.006 px, the detector's on
    local frames). Against the table's pose the deviation is off by a tenth of a degree and more; against
    the taught view on the same 7 dots, by about the pixel noise's own (~0.02 deg)."""
    plain, referenced = [], []
    for seed in range(12):
        rng = np.random.default_rng(seed)
        printed = targets.CodedTarget.manufactured(CODE, rng, 0.0).dots_mm
        table_dots = printed + rng.normal(0.0, 0.02, printed.shape)
        M2C_taught_true = _view()
        taught_px = np.mean([_image(printed, M2C_taught_true, rng, 0.006) for _ in range(5)], axis=0)
        M2C_taught = estimate_pose(taught_px, table_dots, LOCAL).M2C
        true_dT = geometry.from_rotvec(np.radians([0.03, -0.05, 0.02]), (0.05, -0.08, 0.1))
        now_px = _image(printed, true_dT @ M2C_taught_true, rng, 0.006)
        used = np.ones(8, dtype=bool)
        used[int(rng.integers(8))] = False  # e.g. the pin's shadow on one dot
        M2C_now = estimate_pose(now_px[used], table_dots[used], LOCAL, reject_outliers=False).M2C
        same = taught_pose(taught_px, table_dots, used, LOCAL, M2C_taught)
        plain.append(_dT_error_deg(M2C_now, M2C_taught, true_dT))
        referenced.append(_dT_error_deg(referenced_pose(M2C_now, same, M2C_taught), M2C_taught, true_dT))
    plain, referenced = np.array(plain), np.array(referenced)
    assert np.all(referenced < plain)
    assert np.median(referenced) < 0.03 and referenced.max() < 0.06
    assert np.median(plain) > 0.1


def test_with_every_dot_used_and_exact_dots_the_reference_changes_nothing():
    """Exact table dots, every dot used: the referenced pose is the measured one (to numerical noise)."""
    rng = np.random.default_rng(3)
    dots = targets.CodedTarget.manufactured(CODE, rng, 0.0).dots_mm
    M2C_taught = _view()
    taught_px = _image(dots, M2C_taught, rng, 0.0)
    now = geometry.from_rotvec(np.radians([0.5, 0.2, -0.3]), (1.0, 2.0, -3.0)) @ M2C_taught
    M2C_now = estimate_pose(_image(dots, now, rng, 0.0), dots, LOCAL).M2C
    referenced = referenced_pose(M2C_now, taught_pose(taught_px, dots, np.ones(8, bool), LOCAL, M2C_taught), M2C_taught)
    np.testing.assert_allclose(referenced, M2C_now, atol=1e-6)


def test_too_few_dots_or_mismatched_shapes_are_refused():
    rng = np.random.default_rng(1)
    dots = targets.CodedTarget.manufactured(CODE, rng, 0.0).dots_mm
    px = _image(dots, _view(), rng, 0.0)
    with pytest.raises(ValueError, match="at least 4 dots"):
        taught_pose(px, dots, np.array([True, True, True] + [False] * 5), LOCAL, _view())
    with pytest.raises(ValueError, match="taught points"):
        taught_pose(px[:7], dots, np.ones(8, bool), LOCAL, _view())
