"""Simulated UR10: timing on the simulated clock, straight-line motion, model error, repeatability, faults."""

from __future__ import annotations

import math

import numpy as np
import pytest

from skills.clock import SimClock
from skills.geometry import from_rotvec, rotation_angle
from skills.robot import sim_arm as sim_arm_module
from skills.robot.arm import ArmFault, MotionStatus, UnreachablePose
from skills.robot.sim_arm import SimArm
from skills.robot.ur_kinematics import forward, workspace_sample

Q_START = np.array([0.0, -1.6, 1.6, -1.57, -1.57, 0.0])  # flange ~0.9 m from the base, tool pointing down-ish


@pytest.fixture
def clock() -> SimClock:
    return SimClock()


@pytest.fixture
def arm(clock, rng) -> SimArm:
    return SimArm(clock, rng, Q_START)


def _shifted(F2B: np.ndarray, dx: float = 0.0, dy: float = 0.0, dz: float = 0.0) -> np.ndarray:
    out = F2B.copy()
    out[:3, 3] += (dx, dy, dz)
    return out


def _run(clock: SimClock, handle, dt: float = 0.05, limit_s: float = 60.0) -> None:
    """Advance the clock until the move ends (capped so a bug cannot hang the test)."""
    for _ in range(int(limit_s / dt)):
        if handle.done():
            return
        clock.advance(dt)
    raise AssertionError("move did not end")


class TestTiming:
    def test_trapezoid_duration(self, arm, clock):
        """300 mm at 100 mm/s and 500 mm/s^2 takes 300/100 + 100/500 = 3.2 s on the simulated clock."""
        handle = arm.move_linear(_shifted(arm.F2B(), dx=300.0), 100.0, 500.0)
        clock.advance(3.19)
        assert not handle.done() and arm.is_moving()
        clock.advance(0.02)
        assert handle.done() and not arm.is_moving()
        assert handle.result().status is MotionStatus.REACHED

    def test_short_move_is_triangular(self, arm, clock):
        """10 mm at 100 mm/s and 500 mm/s^2 never reaches cruise: 2 sqrt(10/500) = 0.283 s."""
        handle = arm.move_linear(_shifted(arm.F2B(), dz=10.0), 100.0, 500.0)
        clock.advance(0.28)
        assert not handle.done()
        clock.advance(0.004)
        assert handle.done()

    def test_rotation_cap_sets_duration(self, clock, rng):
        """A pure 90 deg turn at 1 rad/s and 2 rad/s^2 takes pi/2 + 0.5 s whatever the linear speed."""
        arm = SimArm(clock, rng, Q_START, angular_speed_rad_s=1.0, angular_acc_rad_s2=2.0)
        start = arm.F2B()
        handle = arm.move_linear(start @ from_rotvec((0.0, 0.0, math.pi / 2), (0.0, 0.0, 0.0)), 500.0, 2000.0)
        clock.advance(math.pi / 2 + 0.5 - 0.01)
        assert not handle.done()
        clock.advance(0.02)
        assert handle.done() and handle.result().status is MotionStatus.REACHED

    def test_combined_move_respects_both_caps(self, clock, rng):
        """Moving 200 mm while turning 60 deg keeps under 100 mm/s and 0.5 rad/s and lasts at least the longer of the two."""
        arm = SimArm(clock, rng, Q_START, angular_speed_rad_s=0.5, angular_acc_rad_s2=2.0)
        start = arm.F2B()
        target = _shifted(start @ from_rotvec((0.0, math.radians(60), 0.0), (0.0, 0.0, 0.0)), dy=200.0)
        handle = arm.move_linear(target, 100.0, 500.0)
        dt = 0.02
        previous = arm.F2B()
        while not handle.done():
            clock.advance(dt)
            pose = arm.F2B() if not handle.done() else handle.result().F2B_reported
            if not handle.done():
                assert np.linalg.norm(pose[:3, 3] - previous[:3, 3]) / dt <= 100.0 + 1e-6
                assert rotation_angle(np.linalg.inv(previous) @ pose) / dt <= 0.5 + 1e-6
            previous = pose
        assert clock.now() >= max(200.0 / 100.0 + 100.0 / 500.0, math.radians(60) / 0.5 + 0.5 / 2.0) - dt

    def test_zero_length_move_ends_at_once(self, arm):
        """A move to where the arm already is ends at once without moving the joints."""
        q = arm.joints()
        handle = arm.move_linear(arm.F2B(), 100.0, 500.0)
        assert handle.done() and handle.result().status is MotionStatus.REACHED
        np.testing.assert_array_equal(arm.joints(), q)


class TestPath:
    def test_straight_line_with_trapezoid_positions(self, arm, clock):
        """Mid-motion poses lie on the straight line at the trapezoid's distances, and the joints follow by IK."""
        start = arm.F2B()
        target = _shifted(start, dx=240.0, dy=-120.0, dz=80.0)
        length = float(np.linalg.norm(target[:3, 3] - start[:3, 3]))
        direction = (target[:3, 3] - start[:3, 3]) / length
        handle = arm.move_linear(target, 100.0, 500.0)
        duration = length / 100.0 + 100.0 / 500.0
        for t, expected in ((0.1, 0.5 * 500.0 * 0.1**2), (duration / 2, length / 2), (duration - 0.1, length - 2.5)):
            clock.advance(t - clock.now())
            offset = arm.F2B()[:3, 3] - start[:3, 3]
            assert float(offset @ direction) == pytest.approx(expected, abs=1e-6)
            assert np.linalg.norm(np.cross(offset, direction)) < 1e-6
            np.testing.assert_allclose(forward(arm.dh_nominal, arm.joints()), arm.F2B(), atol=1e-8)
        _run(clock, handle)

    def test_rotation_is_slerped(self, clock, rng):
        """Halfway through a combined move, the flange has turned half the angle about the same axis."""
        arm = SimArm(clock, rng, Q_START)
        start = arm.F2B()
        target = _shifted(start @ from_rotvec((0.3, -0.2, 0.4), (0.0, 0.0, 0.0)), dz=-100.0)
        handle = arm.move_linear(target, 50.0, 200.0)
        end_time = handle._move.profile.end_time
        clock.advance(end_time / 2)
        middle = arm.F2B()
        total = rotation_angle(np.linalg.inv(start) @ target)
        assert rotation_angle(np.linalg.inv(start) @ middle) == pytest.approx(total / 2, abs=1e-9)
        _run(clock, handle)

    def test_repeated_queries_at_one_time_reuse_the_ik(self, arm, clock, monkeypatch):
        """F2B(), true_F2B(), joints() and done() at the same clock time solve the inverse kinematics once."""
        handle = arm.move_linear(_shifted(arm.F2B(), dy=200.0), 100.0, 500.0)
        calls = []
        original = sim_arm_module.inverse
        monkeypatch.setattr(sim_arm_module, "inverse", lambda *a, **k: calls.append(1) or original(*a, **k))
        clock.advance(0.7)
        for _ in range(50):
            arm.F2B(), arm.true_F2B(), arm.joints(), handle.done()
        assert len(calls) == 1
        clock.advance(0.1)
        arm.F2B()
        assert len(calls) == 2


class TestTwoArms:
    def test_reported_differs_from_true_by_one_to_two_mm(self):
        """Over 40 workspace configurations the reported pose is 1-2 mm from the true one on average, never above 5 mm."""
        errors = []
        for q in workspace_sample(count=40, seed=5):
            arm = SimArm(SimClock(), np.random.default_rng(11), q)
            errors.append(np.linalg.norm(arm.F2B()[:3, 3] - arm.true_F2B()[:3, 3]))
        assert 1.0 <= np.mean(errors) <= 2.0
        assert max(errors) < 5.0

    def test_seed_sets_the_true_arm(self, clock):
        """The same seed gives the same true arm; another seed a different one."""
        a = SimArm(clock, np.random.default_rng(3), Q_START).true_F2B()
        b = SimArm(clock, np.random.default_rng(3), Q_START).true_F2B()
        c = SimArm(clock, np.random.default_rng(4), Q_START).true_F2B()
        np.testing.assert_array_equal(a, b)
        assert not np.allclose(a, c, atol=1e-3)

    def test_repeatability_is_about_a_tenth_of_a_millimetre(self, arm, clock):
        """ISO 9283 repeatability (mean + 3 std of distances to the barycentre) of 60 returns is 0.05-0.15 mm."""
        home = arm.F2B()
        away = _shifted(home, dx=150.0, dz=-100.0)
        reported, true = [], []
        for _ in range(60):
            for target in (away, home):
                handle = arm.move_linear(target, 1000.0, 5000.0)
                clock.advance(10.0)
                assert handle.result().status is MotionStatus.REACHED
            reported.append(arm.F2B()[:3, 3])
            true.append(arm.true_F2B()[:3, 3])
        for positions in (np.array(reported), np.array(true)):
            distances = np.linalg.norm(positions - positions.mean(axis=0), axis=1)
            assert 0.05 <= distances.mean() + 3.0 * distances.std() <= 0.15
        # The reported pose after a move is the commanded one up to that noise.
        assert np.max(np.linalg.norm(np.array(reported) - home[:3, 3], axis=1)) < 0.2

    def test_result_reports_the_final_pose(self, arm, clock):
        """MotionResult.F2B_reported is what F2B() says once the arm is still."""
        handle = arm.move_linear(_shifted(arm.F2B(), dz=50.0), 100.0, 500.0)
        _run(clock, handle)
        np.testing.assert_array_equal(handle.result().F2B_reported, arm.F2B())


class TestCancelAndStop:
    def test_cancel_decelerates_to_rest(self, arm, clock):
        """Cancelled at cruise (100 mm/s, 500 mm/s^2) the arm brakes over 10 mm in 0.2 s and ends CANCELLED."""
        start = arm.F2B()
        handle = arm.move_linear(_shifted(start, dx=300.0), 100.0, 500.0)
        clock.advance(1.0)  # at cruise: 10 mm of ramp + 80 mm cruising = 90 mm
        handle.cancel()
        assert not handle.done()
        clock.advance(0.199)
        assert not handle.done()
        clock.advance(0.002)
        assert handle.done()
        result = handle.result()
        assert result.status is MotionStatus.CANCELLED
        assert arm.F2B()[0, 3] - start[0, 3] == pytest.approx(100.0, abs=0.3)  # 90 + 10 braking, within joint noise

    def test_stop_cancels_the_running_move(self, arm, clock):
        """stop() brakes the running move and its handle ends CANCELLED."""
        handle = arm.move_linear(_shifted(arm.F2B(), dy=300.0), 100.0, 500.0)
        clock.advance(0.5)
        arm.stop()
        _run(clock, handle)
        assert handle.result().status is MotionStatus.CANCELLED

    def test_second_move_while_running_is_refused(self, arm, clock):
        """A new move while one (or its braking) is under way raises RuntimeError; after done() it is accepted."""
        first = arm.move_linear(_shifted(arm.F2B(), dx=100.0), 100.0, 500.0)
        with pytest.raises(RuntimeError, match="a move is still under way"):
            arm.move_linear(_shifted(arm.F2B(), dx=-100.0), 100.0, 500.0)
        clock.advance(0.5)
        first.cancel()
        with pytest.raises(RuntimeError, match="still under way"):
            arm.move_linear(arm.F2B(), 100.0, 500.0)
        _run(clock, first)
        _run(clock, arm.move_linear(_shifted(arm.F2B(), dx=-50.0), 100.0, 500.0))

    def test_result_before_done_is_refused(self, arm):
        """result() while the arm moves raises RuntimeError."""
        handle = arm.move_linear(_shifted(arm.F2B(), dx=100.0), 100.0, 500.0)
        with pytest.raises(RuntimeError, match="poll done"):
            handle.result()


class TestFaults:
    def test_protective_stop(self, arm, clock):
        """A protective stop ends the move at once with FAULT where it was; moves raise ArmFault until reset()."""
        start = arm.F2B()
        handle = arm.move_linear(_shifted(start, dx=300.0), 100.0, 500.0)
        clock.advance(1.0)
        arm.inject_protective_stop()
        assert handle.done() and handle.result().status is MotionStatus.FAULT
        assert "protective stop" in handle.result().message
        assert arm.F2B()[0, 3] - start[0, 3] == pytest.approx(90.0, abs=0.3)
        with pytest.raises(ArmFault, match="protective stop .*no motion until reset"):
            arm.move_linear(start, 100.0, 500.0)
        arm.reset()
        _run(clock, arm.move_linear(start, 100.0, 500.0))

    def test_stop_short(self, arm, clock):
        """An injected stop-short ends the next move at 40% with STOPPED_SHORT; the one after is normal."""
        start = arm.F2B()
        arm.inject_stop_short(0.4)
        handle = arm.move_linear(_shifted(start, dz=-200.0), 100.0, 500.0)
        _run(clock, handle)
        assert handle.result().status is MotionStatus.STOPPED_SHORT
        assert arm.F2B()[2, 3] - start[2, 3] == pytest.approx(-80.0, abs=0.3)
        again = arm.move_linear(_shifted(start, dz=-200.0), 100.0, 500.0)
        _run(clock, again)
        assert again.result().status is MotionStatus.REACHED

    def test_disconnect(self, arm, clock):
        """After a disconnection the move ends FAULT and the controller cannot be asked anything until reset()."""
        handle = arm.move_linear(_shifted(arm.F2B(), dx=100.0), 100.0, 500.0)
        clock.advance(0.3)
        arm.inject_disconnect()
        assert handle.done() and handle.result().status is MotionStatus.FAULT
        with pytest.raises(ArmFault, match="connection to the controller lost"):
            arm.F2B()
        with pytest.raises(ArmFault, match="connection"):
            arm.move_linear(np.eye(4), 100.0, 500.0)
        assert arm.true_F2B().shape == (4, 4)
        arm.reset()
        assert arm.F2B().shape == (4, 4)


class TestValidation:
    def test_unreachable_target_moves_nothing(self, arm):
        """A target 3 m away raises UnreachablePose naming the target and the shortfall; the arm stays put."""
        before = arm.F2B()
        with pytest.raises(UnreachablePose, match=r"move_linear target unreachable: t = .*out of reach by \d+\.\d mm"):
            arm.move_linear(_shifted(before, dx=-3000.0), 100.0, 500.0)
        assert not arm.is_moving()
        np.testing.assert_array_equal(arm.F2B(), before)

    def test_path_through_the_base_axis_is_refused(self, arm):
        """A straight line whose middle passes the base axis is refused before moving, with where on the path."""
        start = arm.F2B()
        mirrored = start.copy()
        mirrored[:2, 3] = -start[:2, 3]
        with pytest.raises(UnreachablePose, match=r"straight path (is unreachable at \d+%|passes a singularity)"):
            arm.move_linear(mirrored, 100.0, 500.0)

    @pytest.mark.parametrize(("speed", "acc", "pattern"), [(0.0, 500.0, "positive finite speed_mm_s, got 0.0"), (100.0, -1.0, "positive finite acc_mm_s2, got -1.0"), (float("nan"), 1.0, "speed_mm_s, got nan")])
    def test_bad_speed_or_acceleration(self, arm, speed, acc, pattern):
        """Non-positive or NaN speed and acceleration are refused with the value."""
        with pytest.raises(ValueError, match=pattern):
            arm.move_linear(arm.F2B(), speed, acc)

    def test_bad_target_is_named(self, arm):
        """A 3x3 target is refused under the name move_linear F2B_target."""
        with pytest.raises(ValueError, match=r"move_linear F2B_target: expected a homogeneous"):
            arm.move_linear(np.eye(3), 100.0, 500.0)

    def test_start_outside_limits_is_refused(self, clock, rng):
        """q_start beyond a joint limit is refused naming the joint."""
        limits = np.tile([-math.pi, math.pi], (6, 1))
        with pytest.raises(ValueError, match="q_start joint 3 = 4.000 rad is outside its limits"):
            SimArm(clock, rng, [0.0, -1.0, 4.0, 0.0, 0.0, 0.0], joint_limits=limits)

    def test_same_seed_same_run(self, clock):
        """Two arms with the same seed and commands end at identical true poses."""
        finals = []
        for _ in range(2):
            local_clock = SimClock()
            arm = SimArm(local_clock, np.random.default_rng(42), Q_START)
            _run(local_clock, arm.move_linear(_shifted(arm.F2B(), dx=80.0, dz=40.0), 100.0, 500.0))
            finals.append(arm.true_F2B())
        np.testing.assert_array_equal(finals[0], finals[1])
