"""Rigid transforms: validation at the edge, inversion, rotation-vector round trips."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from skills import geometry


class TestCheckTransform:
    def test_rejects_wrong_shape(self):
        """A 3x3 matrix is refused with the shape it had."""
        with pytest.raises(ValueError, match=r"shape \(4, 4\), got shape \(3, 3\)"):
            geometry.check_transform(np.eye(3), "M2P")

    def test_rejects_non_orthonormal(self):
        """A scaled rotation is refused and the message names the transform."""
        bad = np.eye(4)
        bad[0, 0] = 1.01
        with pytest.raises(ValueError, match="M2P: expected an orthonormal"):
            geometry.check_transform(bad, "M2P")

    def test_rejects_reflection(self):
        """A reflection is not a rotation."""
        bad = np.diag([1.0, 1.0, -1.0, 1.0])
        with pytest.raises(ValueError, match=r"det R = -1"):
            geometry.check_transform(bad)


class TestTransforms:
    def test_invert_round_trip(self, rng):
        """A2B @ B2A is the identity for random rigid transforms."""
        for _ in range(20):
            A2B = geometry.make_transform(Rotation.random(random_state=rng.integers(1 << 30)), rng.normal(0, 500, 3))
            np.testing.assert_allclose(A2B @ geometry.invert(A2B), np.eye(4), atol=1e-12)

    def test_rotvec_round_trip(self, rng):
        """from_rotvec and to_rotvec are inverse for angles below pi."""
        rotvec = rng.normal(0, 0.7, 3)
        t = rng.normal(0, 100, 3)
        back_r, back_t = geometry.to_rotvec(geometry.from_rotvec(rotvec, t))
        np.testing.assert_allclose(back_r, rotvec, atol=1e-12)
        np.testing.assert_allclose(back_t, t, atol=1e-12)

    def test_look_at_points_optical_axis(self):
        """The camera's +z axis points at the target and the target projects to the axis."""
        C2W = geometry.look_at((100.0, 0.0, 0.0), (100.0, 0.0, -500.0), up=(0.0, 1.0, 0.0))
        target_in_camera = geometry.transform_points(geometry.invert(C2W), [(100.0, 0.0, -500.0)])[0]
        np.testing.assert_allclose(target_in_camera, (0.0, 0.0, 500.0), atol=1e-9)
        assert geometry.check_transform(C2W) is not None

    def test_look_at_keeps_up_upwards(self):
        """World 'up' appears towards the top of the image (camera -y), so images are not upside down."""
        C2W = geometry.look_at((0.0, 0.0, 0.0), (1000.0, 0.0, 0.0), up=(0.0, 0.0, 1.0))
        above = geometry.transform_points(geometry.invert(C2W), [(1000.0, 0.0, 100.0)])[0]
        right = geometry.transform_points(geometry.invert(C2W), [(1000.0, -100.0, 0.0)])[0]
        assert above[1] < 0 and right[0] > 0
