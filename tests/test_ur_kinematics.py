"""UR10 kinematics: forward against the public geometry, analytic and numeric inverse, limits, reach."""

from __future__ import annotations

import math

import numpy as np
import pytest

from skills.geometry import from_rotvec
from skills.robot.arm import UnreachablePose
from skills.robot.ur_kinematics import (
    DEFAULT_JOINT_LIMITS,
    DHParameters,
    analytic_solutions,
    forward,
    inverse,
    model_error_mm,
    workspace_sample,
)

NOMINAL = DHParameters.ur10()


def _random_joints(rng: np.random.Generator, count: int) -> np.ndarray:
    return rng.uniform(-math.pi, math.pi, (count, 6))


class TestForward:
    def test_zero_pose_is_the_stretched_arm(self):
        """At zero joints the UR10 lies along -x: x = a2 + a3, y = -(d4 + d6), z = d1 - d5."""
        F2B = forward(NOMINAL, np.zeros(6))
        np.testing.assert_allclose(F2B[:3, 3], (-612.0 - 572.3, -(163.941 + 92.2), 127.3 - 115.7), atol=1e-9)
        # Flange z axis points along -y (towards the wrist's d6 offset).
        np.testing.assert_allclose(F2B[:3, 2], (0.0, -1.0, 0.0), atol=1e-12)

    def test_batch_matches_single(self, rng):
        """Forward kinematics of (N, 6) joints equals the single-configuration result row by row."""
        q = _random_joints(rng, 5)
        batch = forward(NOMINAL, q)
        assert batch.shape == (5, 4, 4)
        for i in range(5):
            np.testing.assert_allclose(batch[i], forward(NOMINAL, q[i]), atol=1e-12)

    def test_joint_one_turns_about_base_z(self):
        """Turning joint 1 by 90 deg rotates the flange position about the base z axis."""
        q = np.array([0.0, -1.0, 1.2, -0.4, 0.9, 0.3])
        p0 = forward(NOMINAL, q)[:3, 3]
        q[0] = math.pi / 2
        p1 = forward(NOMINAL, q)[:3, 3]
        np.testing.assert_allclose(p1, (-p0[1], p0[0], p0[2]), atol=1e-9)


class TestAnalyticInverse:
    def test_round_trip_random_joints(self, rng):
        """For random joints, the inverse seeded near them returns them."""
        for q in _random_joints(rng, 100):
            q_back = inverse(NOMINAL, forward(NOMINAL, q), q_near=q)
            np.testing.assert_allclose(q_back, q, atol=1e-7)

    def test_eight_solutions_all_reproduce_the_pose(self):
        """A generic pose well inside the workspace has 8 distinct solutions, each with the same FK."""
        q = np.array([0.3, -1.2, 1.5, -1.9, -1.4, 0.5])
        F2B = forward(NOMINAL, q)
        solutions, _ = analytic_solutions(NOMINAL, F2B)
        assert len(solutions) == 8
        assert len({tuple(np.round(s, 6)) for s in solutions}) == 8
        for s in solutions:
            np.testing.assert_allclose(forward(NOMINAL, s), F2B, atol=1e-8)

    def test_closest_to_seed_is_chosen(self):
        """Seeding with another branch's joints returns that branch, not the original joints."""
        q = np.array([0.3, -1.2, 1.5, -1.9, -1.4, 0.5])
        F2B = forward(NOMINAL, q)
        solutions, _ = analytic_solutions(NOMINAL, F2B)
        other = max(solutions, key=lambda s: np.linalg.norm(s - q))
        np.testing.assert_allclose(inverse(NOMINAL, F2B, q_near=other + 0.01), other, atol=1e-7)

    def test_picks_the_turn_nearest_the_seed(self):
        """With +/-2 pi limits, joint 6 near 5 rad stays near 5 rad rather than wrapping to -1.28."""
        q = np.array([0.3, -1.2, 1.5, -1.9, -1.4, 5.0])
        q_back = inverse(NOMINAL, forward(NOMINAL, q), q_near=q)
        assert q_back[5] == pytest.approx(5.0, abs=1e-7)

    def test_wrist_singularity_still_solves(self):
        """With joint 5 at zero (joints 4 and 6 aligned) the inverse still reproduces the pose."""
        q = np.array([0.2, -1.0, 1.3, -0.6, 0.0, 0.4])
        F2B = forward(NOMINAL, q)
        np.testing.assert_allclose(forward(NOMINAL, inverse(NOMINAL, F2B, q_near=q)), F2B, atol=1e-8)


class TestNumericInverse:
    def test_perturbed_arm_round_trip(self, rng):
        """On a perturbed arm the refined inverse reproduces the pose to well below a micrometre."""
        true_arm = NOMINAL.perturbed(rng)
        assert not true_arm.has_ur_structure()
        for q in _random_joints(rng, 5):
            F2B = forward(true_arm, q)
            q_back = inverse(true_arm, F2B, q_near=q)
            np.testing.assert_allclose(forward(true_arm, q_back)[:3, 3], F2B[:3, 3], atol=1e-5)
            np.testing.assert_allclose(q_back, q, atol=1e-6)


class TestUnreachable:
    def test_out_of_reach_says_by_how_much(self):
        """A flange 100 mm beyond the stretched arm is out of reach by 100.0 mm, and the pose is named."""
        F2B = forward(NOMINAL, np.zeros(6))
        F2B[0, 3] -= 100.0  # the arm is stretched along -x
        with pytest.raises(UnreachablePose, match=r"station_3 unreachable: t = \(-1284\.3, .*out of reach by 100\.0 mm"):
            inverse(NOMINAL, F2B, q_near=np.zeros(6), name="station_3")

    def test_joint_limit_names_the_joint(self):
        """If every solution puts joint 1 outside a narrowed range, the message names joint 1 and its limits."""
        limits = DEFAULT_JOINT_LIMITS.copy()
        limits[0] = (-0.1, 0.1)
        q = np.array([1.0, -1.2, 1.5, -1.9, -1.4, 0.5])
        with pytest.raises(UnreachablePose, match=r"joint 1 outside limits \[-0\.100, 0\.100\] rad"):
            inverse(NOMINAL, forward(NOMINAL, q), q_near=q, joint_limits=limits)

    def test_wrist_on_base_axis_has_no_solution(self):
        """A wrist centre on the base axis is inside the shoulder offset: no solution, and why."""
        F2B = from_rotvec((0.0, 0.0, 0.0), (0.0, 0.0, 800.0 + 92.2))
        with pytest.raises(UnreachablePose, match=r"no solution \(wrist centre 0\.0 mm from the base axis"):
            inverse(NOMINAL, F2B, q_near=np.zeros(6))

    def test_bad_transform_and_limits_are_refused(self):
        """A 3x3 pose and reversed limits are refused with what was expected."""
        with pytest.raises(ValueError, match=r"target: expected a homogeneous"):
            inverse(NOMINAL, np.eye(3), q_near=np.zeros(6), name="target")
        with pytest.raises(ValueError, match=r"joint_limits: expected shape \(6, 2\)"):
            inverse(NOMINAL, np.eye(4), q_near=np.zeros(6), joint_limits=[[1.0, -1.0]] * 6)


class TestPerturbation:
    def test_seeded_and_deterministic(self):
        """The same seed gives the same true arm; another seed another one."""
        a = NOMINAL.perturbed(np.random.default_rng(7))
        b = NOMINAL.perturbed(np.random.default_rng(7))
        c = NOMINAL.perturbed(np.random.default_rng(8))
        np.testing.assert_array_equal(a.d, b.d)
        assert not np.allclose(a.d, c.d)

    def test_model_error_is_one_to_two_mm_over_the_workspace(self):
        """Over 20 seeds and a fresh workspace sample, the mean reported-vs-true error lies in 1-2 mm."""
        joints = workspace_sample(count=400, seed=99)
        for seed in range(20):
            error = model_error_mm(NOMINAL, NOMINAL.perturbed(np.random.default_rng(seed)), joints)
            assert 1.0 <= error.mean() <= 2.0, (seed, error.mean())
            assert np.percentile(error, 95) < 3.5

    def test_raw_draw_without_scaling(self):
        """With rms_error_mm=None the draw keeps its sigmas: zero sigmas give the nominal arm back."""
        same = NOMINAL.perturbed(np.random.default_rng(1), rms_error_mm=None, length_sigma_mm=0.0, angle_sigma_rad=0.0)
        np.testing.assert_array_equal(same.a, NOMINAL.a)
        np.testing.assert_array_equal(same.theta_offset, NOMINAL.theta_offset)

    def test_bad_parameters_are_refused(self):
        """Five link lengths, or a non-positive target error, are refused with what was found."""
        with pytest.raises(ValueError, match=r"DHParameters\.a: expected 6 finite numbers"):
            DHParameters(a=[0.0] * 5)
        with pytest.raises(ValueError, match="positive rms_error_mm"):
            NOMINAL.perturbed(np.random.default_rng(1), rms_error_mm=0.0)
