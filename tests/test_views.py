"""Search view planning: pan/tilt about the global camera's centre, and the paper's translation grid."""

from __future__ import annotations

import numpy as np
import pytest

from skills import geometry
from skills.robot.views import field_of_view_rad, grid_views, pan_tilt_views
from skills.vision.camera import CameraModel

CAMERA = CameraModel.from_lens("global", 6.0, 1500.0)
G2F = geometry.from_rotvec((0.0, 0.01, 0.0), (-85.0, 0.0, 70.0))
F2B = geometry.look_at((250.0, 0.0, 750.0), (1200.0, 0.0, 400.0))


class TestPanTilt:
    def test_camera_stays_put_and_turns_by_steps(self):
        """Every view keeps the camera centre where it was; the nearest views are one step away."""
        views = pan_tilt_views(F2B, G2F, CAMERA, overlap=0.15)
        centres = [(view @ G2F)[:3, 3] for view in views]
        for centre in centres:
            np.testing.assert_allclose(centre, centres[0], atol=1e-9)
        np.testing.assert_allclose(views[0], F2B, atol=1e-12)
        fov_h, fov_v = field_of_view_rad(CAMERA)
        first_turns = [geometry.rotation_angle(geometry.invert(views[0] @ G2F) @ (v @ G2F)) for v in views[1:5]]
        assert min(first_turns) == pytest.approx(min(fov_h, fov_v) * 0.85, rel=1e-6)

    def test_bad_overlap(self):
        """An overlap of the whole field of view is refused."""
        with pytest.raises(ValueError, match="overlap"):
            pan_tilt_views(F2B, G2F, CAMERA, overlap=0.95)


class TestGrid:
    def test_grid_translates_in_image_plane(self):
        """The paper's grid keeps the camera orientation and moves it by the step in its image plane."""
        views = grid_views(F2B, G2F, step_mm=500.0, columns=3, rows=3)
        assert len(views) == 9
        np.testing.assert_allclose(views[0], F2B, atol=1e-9)
        G2B0 = F2B @ G2F
        for view in views:
            in_start_camera = geometry.invert(G2B0) @ (view @ G2F)
            np.testing.assert_allclose(in_start_camera[:3, :3], np.eye(3), atol=1e-12)
            assert in_start_camera[2, 3] == pytest.approx(0.0, abs=1e-9)
            assert {round(abs(v)) for v in in_start_camera[:2, 3]} <= {0, 500}
