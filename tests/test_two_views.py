"""The flat target's two-fold ambiguity settled by a second view after a known sideways move."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from skills import geometry
from skills.sim.rig import default_rig
from skills.vision import targets
from skills.vision.pose import estimate_pose
from skills.vision.two_views import settle_by_two_views, sideways_camera_move


def candidates(camera, M2G, rng):
    """Both IPPE poses of the target's dots seen from this view, with 0.05 px of centre noise."""
    dots = targets.nominal_dots("061015")
    points = camera.project(geometry.transform_points(M2G, dots)) + rng.normal(0.0, 0.05, (8, 2))
    pose = estimate_pose(points, dots, camera, np.full(8, 0.05))
    assert pose.alternative_M2C is not None
    return [pose.M2C, pose.alternative_M2C]


@pytest.fixture
def view():
    """A target 1.8 m in front of the global camera, tilted 20 deg, and the camera in the base."""
    camera = default_rig().global_camera
    R = (Rotation.from_euler("x", 20, degrees=True) * Rotation.from_matrix(np.diag([1.0, -1.0, -1.0]))).as_matrix()
    M2G = geometry.make_transform(R, np.array([40.0, -30.0, 1800.0]) - R @ np.array([16.0, 18.0, 0.0]))
    G2B = geometry.make_transform(Rotation.from_euler("zyx", [30, -20, 100], degrees=True).as_matrix(), [300.0, 50.0, 800.0])
    return camera, M2G, G2B


def rotation_deg(a, b) -> float:
    return math.degrees(geometry.rotation_angle(a @ geometry.invert(b)))


def test_second_view_settles_the_ambiguity(view):
    """After a 150 mm sideways move the true pose is the one both views agree on, whichever is listed first."""
    camera, M2G, G2B = view
    rng = np.random.default_rng(1)
    G2B_aside = sideways_camera_move(G2B, M2G, 150.0)
    assert abs(np.linalg.norm(G2B_aside[:3, 3] - G2B[:3, 3]) - 150.0) < 1e-9
    M2G_aside = geometry.invert(G2B_aside) @ G2B @ M2G
    first, second = candidates(camera, M2G, rng), candidates(camera, M2G_aside, rng)
    assert rotation_deg(first[0], first[1]) > 5.0  # the two poses really differ
    for order in (1, -1):
        M2G_found, reason = settle_by_two_views(first[::order], G2B, second[::order], G2B_aside)
        assert reason == "" and rotation_deg(M2G_found, M2G_aside) < 1.0
        assert np.linalg.norm(M2G_found[:3, 3] - M2G_aside[:3, 3]) < 20.0


def test_no_move_settles_nothing(view):
    """Two views from the same place agree with both poses: refused, with the reason."""
    camera, M2G, G2B = view
    rng = np.random.default_rng(2)
    M2G_found, reason = settle_by_two_views(candidates(camera, M2G, rng), G2B, candidates(camera, M2G, rng), G2B)
    assert M2G_found is None and "did not tell them apart" in reason


def test_views_that_disagree_are_refused(view):
    """A second view of something else (no pose within the agreement) is refused."""
    camera, M2G, G2B = view
    rng = np.random.default_rng(3)
    turned = M2G @ geometry.make_transform(Rotation.from_euler("y", 30, degrees=True).as_matrix(), [0.0, 0.0, 0.0])
    M2G_found, reason = settle_by_two_views(candidates(camera, M2G, rng), G2B, [turned], G2B)
    assert M2G_found is None and "agree on no pose" in reason
