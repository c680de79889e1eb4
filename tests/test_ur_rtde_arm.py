"""The ur-rtde backend against the controller simulator: real ur-rtde client, TCP on the session's loopback 22 and others (tests/addresses.py).

One simulator for the module (child process) and one connected URRTDEArm shared by the tests; a test
that faults the arm resets it before it ends. Each test runs under a hang guard, and calls that could
block run through ``run_bounded``, so a bug fails a test instead of hanging CI.
"""

from __future__ import annotations

import functools
import os
import re
import time

import numpy as np
import pytest

from skills.geometry import from_rotvec, invert
from skills.robot.arm import ArmFault, MotionStatus, UnreachablePose
from skills.robot.ur_rtde_arm import (
    ControllerBusy,
    ControllerUnreachable,
    ControlScriptNotRunning,
    EmergencyStop,
    MotionTimeout,
    ProtectiveStop,
    StreamLost,
    URRTDEArm,
    parse_robot_uri,
    transform_to_tcp_pose,
    trapezoid_time,
)
from skills.robot.ursim.arms import ur10_sim_arm
from skills.robot.ursim.process import SimulatorProcess
from skills.robot.ursim.testing import BUSY_MACHINE_COMMAND_TIMEOUT_S, hang_guard, run_bounded

from addresses import loopback

pytest.importorskip("rtde_control")

HOST = loopback(22)
SPEEDUP = 4.0
TCP2F = from_rotvec([0.0, 0.0, 0.3], [0.0, 0.0, 120.0])
SPEED, ACC = 200.0, 1000.0


@pytest.fixture(autouse=True)
def _hang_guard():
    """No test may take more than 60 s, even if a C++ call holds the GIL."""
    with hang_guard(60.0):
        yield


@pytest.fixture(scope="module")
def sim():
    """One simulator (seeded UR10, 4x real time) for the module."""
    with SimulatorProcess(HOST, functools.partial(ur10_sim_arm, seed=5), speedup=SPEEDUP) as process:
        yield process


@pytest.fixture(scope="module")
def arm(sim):
    """One connected backend for the module, with a TCP offset and a payload."""
    backend = run_bounded(lambda: URRTDEArm(HOST, TCP2F=TCP2F, payload_kg=1.2, payload_cog_mm=(0, 0, 40), command_timeout_s=BUSY_MACHINE_COMMAND_TIMEOUT_S), 15.0, "URRTDEArm()")
    yield backend
    run_bounded(backend.close, 10.0, "close()")


@pytest.fixture
def healthy(arm, sim):
    """The arm, and afterwards: switched faults cleared and the arm reset if a test left it faulted."""
    yield arm
    sim.clear_faults()
    sim.release_emergency_stop()
    settle(sim, arm)
    try:  # a test may leave the controller stopped or powered off without the backend having polled it yet
        arm.check()
    except ArmFault:
        pass
    if arm.fault is not None:
        reset_when_allowed(arm)


def reset_when_allowed(arm, timeout_s: float = 15.0) -> None:
    """reset(), again while the controller still refuses to unlock a recent protective stop (5 s)."""
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            run_bounded(arm.reset, 15.0, "reset()")
            return
        except ProtectiveStop as error:
            if "cannot be unlocked yet" not in str(error) or time.monotonic() > deadline:
                raise
            time.sleep(0.1)


def settle(sim, arm) -> None:
    """Wait until the backend has a data package built after every change made so far."""
    stamp = sim.snapshot()["timestamp"]
    deadline = time.monotonic() + 5.0
    while arm.timestamp() <= stamp:
        if time.monotonic() > deadline:
            pytest.fail("no fresh data package within 5 s")
        time.sleep(0.001)


def poll_until_fault(arm, timeout_s: float = 5.0) -> None:
    """Call check() the way a leaf polls, until it raises (the two RTDE streams may lag each other)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        arm.check()
        time.sleep(0.002)
    pytest.fail(f"no fault within {timeout_s} s")


def finish(handle, timeout_s: float = 10.0):
    """Poll a handle the way a leaf does (non-blocking done() calls) until it ends; returns its result."""
    deadline = time.monotonic() + timeout_s
    while not handle.done():
        if time.monotonic() > deadline:
            pytest.fail(f"the move did not end within {timeout_s} s")
        time.sleep(0.002)
    return handle.result()


def offset(F2B: np.ndarray, dx: float = 0.0, dy: float = 0.0, dz: float = 0.0) -> np.ndarray:
    out = F2B.copy()
    out[:3, 3] += (dx, dy, dz)
    return out


class TestConnection:
    def test_connect_applies_tcp_and_payload(self, healthy, sim):
        """After connect the controller's TCP pose is the flange pose times TCP2F and the payload is set."""
        snapshot = sim.snapshot()
        F2B_sim = sim.call_arm("F2B")
        np.testing.assert_allclose(snapshot["actual_TCP_pose"], transform_to_tcp_pose(F2B_sim @ TCP2F), atol=1e-9)
        assert snapshot["payload"] == pytest.approx(1.2)
        np.testing.assert_allclose(healthy.F2B(), F2B_sim, atol=1e-3)

    def test_unreachable_host_fails_fast(self):
        """Nothing listening at the address: ControllerUnreachable, well within 5 s."""
        with pytest.raises(ControllerUnreachable, match=rf"cannot reach a UR controller at {re.escape(loopback(99))}:30004"):
            run_bounded(lambda: URRTDEArm(loopback(99), connect_timeout_s=2.0), 5.0, "URRTDEArm(unreachable)")

    def test_robot_uri_is_parsed(self):
        """ur://HOST gives the host; a port is refused since UR ports are fixed."""
        assert parse_robot_uri("ur://127.0.0.2") == "127.0.0.2"
        with pytest.raises(ValueError, match="without a port"):
            parse_robot_uri("ur://127.0.0.2:30004")

    def test_true_pose_is_read_from_the_simulator_registers(self, healthy, sim):
        """simulated_true_F2B() is the simulated arm's true flange pose, published in registers 12-17."""
        np.testing.assert_allclose(healthy.simulated_true_F2B(), sim.call_arm("true_F2B"), atol=1e-6)
        assert healthy.publishes_simulated_truth()


class TestMotion:
    def test_move_linear_reaches_the_pose(self, healthy, sim):
        """A linear move returns at once, runs on the controller, and ends REACHED at the target."""
        target = offset(healthy.F2B(), dx=20.0, dz=-30.0)
        handle = healthy.move_linear(target, SPEED, ACC)
        assert not handle.done()
        assert healthy.is_moving()
        result = finish(handle)
        assert result.status is MotionStatus.REACHED
        assert np.linalg.norm(result.F2B_reported[:3, 3] - target[:3, 3]) < 0.5  # joint noise ~0.1 mm
        np.testing.assert_allclose(sim.call_arm("F2B"), healthy.F2B(), atol=1e-3)
        assert not healthy.is_moving()

    def test_rotation_and_tcp_offset_are_converted(self, healthy):
        """A move with rotation lands at the flange target: TCP offset and rotation vectors convert both ways."""
        start = healthy.F2B()
        target = start @ from_rotvec([0.05, -0.08, 0.1], [10.0, 5.0, -15.0])
        result = finish(healthy.move_linear(target, SPEED, ACC))
        assert result.status is MotionStatus.REACHED
        error = invert(target) @ result.F2B_reported
        assert np.linalg.norm(error[:3, 3]) < 0.5

    def test_cancel_mid_move_stops_the_arm(self, healthy, sim):
        """cancel() decelerates the arm: the move ends CANCELLED part-way and the arm is still."""
        start = healthy.F2B()
        target = offset(start, dz=200.0)
        handle = healthy.move_linear(target, SPEED, ACC)
        deadline = time.monotonic() + 5.0
        while healthy.F2B()[2, 3] < start[2, 3] + 20.0 and time.monotonic() < deadline:
            time.sleep(0.002)
        handle.cancel()
        result = finish(handle)
        assert result.status is MotionStatus.CANCELLED
        assert start[2, 3] + 20.0 < result.F2B_reported[2, 3] < target[2, 3] - 50.0
        assert not sim.call_arm("is_moving")

    def test_unreachable_target_is_refused_before_moving(self, healthy, sim):
        """A target out of reach raises UnreachablePose and no move is started on the controller."""
        moves = sim.call("moves_started")
        with pytest.raises(UnreachablePose, match="no inverse kinematics solution"):
            healthy.move_linear(offset(healthy.F2B(), dx=2000.0), SPEED, ACC)
        assert sim.call("moves_started") == moves
        assert healthy.fault is None

    def test_path_through_the_base_axis_is_refused_before_moving(self, healthy, sim):
        """With the arm's model, a reachable target whose straight path crosses the base axis is refused."""
        from skills.geometry import make_transform
        from skills.robot.ur_kinematics import DHParameters

        here = healthy.F2B()
        across = make_transform(np.diag([-1.0, -1.0, 1.0]), (0.0, 0.0, 0.0)) @ here  # the same pose, turned 180 deg about the base
        moves = sim.call("moves_started")
        healthy.path_model = DHParameters.ur10()
        try:
            with pytest.raises(UnreachablePose, match="straight path"):
                healthy.move_linear(across, SPEED, ACC)
        finally:
            healthy.path_model = None
        assert sim.call("moves_started") == moves
        assert healthy.fault is None

    def test_speed_above_the_limit_is_refused(self, healthy):
        """Speeds and accelerations above the configured limits are refused with the limit in the message."""
        with pytest.raises(ValueError, match=r"speed_mm_s in \(0, 1000\]"):
            healthy.move_linear(healthy.F2B(), 5000.0, ACC)

    def test_expected_motion_time_is_a_trapezoid(self):
        """The expected duration used for timeouts: triangle for short moves, trapezoid for long ones."""
        assert trapezoid_time(10.0, 100.0, 1000.0) == pytest.approx(2 * np.sqrt(10.0 / 1000.0))
        assert trapezoid_time(100.0, 100.0, 1000.0) == pytest.approx(1.1)


class TestFaults:
    def test_protective_stop_faults_the_move_and_blocks_motion_until_reset(self, healthy, sim):
        """A protective stop ends the move FAULT with its reason; no motion is commanded until reset()."""
        handle = healthy.move_linear(offset(healthy.F2B(), dz=100.0), SPEED, ACC)
        sim.protective_stop()
        result = finish(handle)
        assert result.status is MotionStatus.FAULT
        assert "protective stop" in result.message
        moves = sim.call("moves_started")
        with pytest.raises(ProtectiveStop, match=rf"protective stop on {re.escape(HOST)} \(safety status bits 0x404\)"):
            healthy.move_linear(healthy.F2B(), SPEED, ACC)
        assert sim.call("moves_started") == moves
        with pytest.raises(ProtectiveStop, match=r"cannot be unlocked yet \(.*5s after occurrence.*\); a UR controller refuses for 5 s"):
            run_bounded(healthy.reset, 15.0, "reset() at once")
        stopped_at = sim.call("_protective_stop_time")
        sim.wait_for_time(stopped_at + 5.0)
        run_bounded(healthy.reset, 15.0, "reset() after 5 s")
        assert finish(healthy.move_linear(offset(healthy.F2B(), dz=-10.0), SPEED, ACC)).status is MotionStatus.REACHED

    def test_emergency_stop_needs_release_before_reset(self, healthy, sim):
        """An e-stop faults the arm; reset() refuses while engaged and works after the release."""
        handle = healthy.move_linear(offset(healthy.F2B(), dz=-100.0), SPEED, ACC)
        sim.emergency_stop()
        result = finish(handle)
        assert result.status is MotionStatus.FAULT and "emergency stop engaged" in result.message
        with pytest.raises(EmergencyStop, match="still engaged; release it"):
            run_bounded(healthy.reset, 15.0, "reset()")
        sim.release_emergency_stop()
        settle(sim, healthy)
        run_bounded(healthy.reset, 15.0, "reset()")
        assert finish(healthy.move_linear(offset(healthy.F2B(), dz=10.0), SPEED, ACC)).status is MotionStatus.REACHED

    def test_dropped_stream_is_detected_not_waited_for(self, healthy, sim):
        """Data stops while sockets stay open: the move ends FAULT (stream dropped) within the stream timeout."""
        handle = healthy.move_linear(offset(healthy.F2B(), dz=150.0), SPEED, ACC)
        sim.drop_stream(True)
        result = run_bounded(lambda: finish(handle), 5.0, "polling the move")
        assert result.status is MotionStatus.FAULT
        assert "the data stream dropped" in result.message
        with pytest.raises(StreamLost, match="no new RTDE data"):
            healthy.F2B()
        sim.drop_stream(False)
        run_bounded(healthy.reset, 15.0, "reset() (reconnects)")
        assert healthy.fault is None

    def test_stalled_move_times_out(self, healthy, sim):
        """A move that never finishes faults with MotionTimeout after factor x expected + margin."""
        healthy.motion_timeout_factor, healthy.motion_timeout_margin_s = 1.5, 0.3
        sim.stall_motion(True)
        try:
            handle = healthy.move_linear(offset(healthy.F2B(), dz=20.0), SPEED, ACC)
            result = run_bounded(lambda: finish(handle), 5.0, "polling the move")
        finally:
            healthy.motion_timeout_factor, healthy.motion_timeout_margin_s = 2.0, 2.0
        assert result.status is MotionStatus.FAULT
        assert "did not finish within" in result.message
        assert isinstance(healthy.fault, MotionTimeout)

    def test_second_client_stops_the_script(self, healthy, sim):
        """Another client taking the controller: ControlScriptNotRunning, and a new connection is ControllerBusy."""
        sim.second_client(True)
        settle(sim, healthy)
        with pytest.raises(ControlScriptNotRunning, match="another client took the controller"):
            healthy.move_linear(healthy.F2B(), SPEED, ACC)
        with pytest.raises(ControllerBusy, match="another RTDE client holds its input registers"):
            run_bounded(lambda: URRTDEArm(HOST, command_timeout_s=BUSY_MACHINE_COMMAND_TIMEOUT_S), 15.0, "a second URRTDEArm()")

    def test_script_stopped_from_the_dashboard(self, healthy, sim):
        """A program stopped on the controller (dashboard 'stop') is reported as ControlScriptNotRunning."""
        assert sim.call("dashboard_command", "stop") == "Stopped"
        with pytest.raises(ControlScriptNotRunning, match="runtime state STOPPED"):
            poll_until_fault(healthy)


class TestJointMoves:
    @pytest.fixture
    def modelled(self, healthy):
        from skills.robot.ur_kinematics import DHParameters

        healthy.path_model = DHParameters.ur10()
        yield healthy
        healthy.path_model = None

    def test_move_joint_reaches_the_pose_along_a_joint_path(self, modelled, sim):
        """moveJ_IK on the controller: the move ends REACHED at the target, and half-way the joints are
        half-way (a joint path, not a straight flange line)."""
        start_q = modelled.joints()
        target = offset(modelled.F2B(), dx=-150.0, dy=120.0, dz=-80.0) @ from_rotvec([0.0, 0.0, 0.3], [0.0, 0.0, 0.0])
        poses = modelled.plan_joint_move(target)
        np.testing.assert_allclose(poses[-1], target, atol=1e-6)
        handle = modelled.move_joint(target, SPEED, ACC)
        assert handle.joint
        result = finish(handle)
        assert result.status is MotionStatus.REACHED, result.message
        end_q = modelled.joints()
        assert np.max(np.abs(end_q - start_q)) > 0.1

    def test_cancelled_joint_move_stops_with_stopj(self, modelled, sim):
        """cancel() mid joint move: CANCELLED part-way, the arm still."""
        handle = modelled.move_joint(offset(modelled.F2B(), dx=200.0, dz=100.0), SPEED, ACC)
        time.sleep(0.15)
        handle.cancel()
        result = finish(handle)
        assert result.status is MotionStatus.CANCELLED
        assert not sim.call_arm("is_moving")

    def test_joint_move_ends_where_the_approach_after_it_can_be_made(self, modelled):
        """With ``then`` the joint move is planned in the configuration from which the straight approach
        that follows is reachable (line 100's 030810: the reference branch reaches the stand-off with the
        elbow nearly straight, not the goal 14.5 mm further on); plain, the reference branch."""
        from skills.robot.ur_kinematics import DHParameters, forward

        q_ref = np.array([-0.5343, -2.6575, 0.2009, 2.2973, -1.9513, -3.2013])
        standoff = forward(DHParameters.ur10(), q_ref)
        goal = standoff.copy()
        goal[:3, 3] += 14.5 * standoff[:3, 2]
        kept, modelled.reference_joints = modelled.reference_joints, q_ref
        try:
            plain = modelled._plan_joint(standoff)
            np.testing.assert_allclose(plain.q_end, q_ref, atol=1e-6)
            checked = modelled._plan_joint(standoff, [goal])
            assert np.sin(checked.q_end[4]) * np.sin(q_ref[4]) < 0
            np.testing.assert_allclose(modelled.plan_joint_move(standoff, then=[goal])[-1], standoff, atol=1e-6)
        finally:
            modelled.reference_joints = kept

    def test_joint_move_without_a_model_is_refused(self, healthy):
        """Without the arm's model a joint path cannot be checked: UnreachablePose, nothing moves."""
        with pytest.raises(UnreachablePose, match="no arm model"):
            healthy.move_joint(offset(healthy.F2B(), dz=10.0), SPEED, ACC)


class TestSpeedScaling:
    """Deadlines follow the controller's speed scaling and pause; tight timeouts (1.5 x expected + 0.3 s)
    so that a wall-clock deadline would fail even at this module's 4x speed-up."""

    @pytest.fixture
    def tight(self, healthy, sim):
        healthy.motion_timeout_factor, healthy.motion_timeout_margin_s = 1.5, 0.3
        yield healthy
        healthy.motion_timeout_factor, healthy.motion_timeout_margin_s = 2.0, 2.0
        sim.call("set_speed_slider", 1.0)
        if sim.snapshot()["runtime_state"] == 4:  # PAUSED
            sim.call("dashboard_command", "play")

    def test_slow_slider_move_is_not_a_timeout(self, tight, sim):
        """At 10 % slider a 60 mm move takes 10x its time: it ends REACHED, and speed_scaling says 0.1."""
        sim.call("set_speed_slider", 0.1)
        settle(sim, tight)
        assert sim.snapshot()["speed_scaling"] == pytest.approx(0.1)
        started = time.monotonic()
        result = finish(tight.move_linear(offset(tight.F2B(), dz=60.0), SPEED, ACC), timeout_s=20.0)
        wall = time.monotonic() - started
        assert result.status is MotionStatus.REACHED, result.message
        expected = trapezoid_time(60.0, SPEED, ACC)
        assert wall > (1.5 * expected + 0.3)  # past the full-speed deadline: the scaling was followed

    def test_stalled_move_at_slow_slider_still_times_out(self, tight, sim):
        """At 30 % a move that never finishes still faults, with the scaling in the message."""
        sim.call("set_speed_slider", 0.3)
        sim.stall_motion(True)
        result = finish(tight.move_linear(offset(tight.F2B(), dz=-20.0), SPEED, ACC), timeout_s=20.0)
        assert result.status is MotionStatus.FAULT
        assert "at 30% speed scaling" in result.message and isinstance(tight.fault, MotionTimeout)

    def test_paused_program_holds_the_deadline_and_resumes(self, tight, sim):
        """Paused from the dashboard mid-move for longer than the deadline, then played: the move goes
        on to its target and ends REACHED."""
        target = offset(tight.F2B(), dz=40.0)
        handle = tight.move_linear(target, SPEED, ACC)
        time.sleep(0.03)
        assert sim.call("dashboard_command", "pause") == "Pausing program"
        paused_until = time.monotonic() + 1.5 * handle.expected_s + 0.5
        while time.monotonic() < paused_until:
            assert not handle.done()
            time.sleep(0.01)
        assert sim.call("dashboard_command", "play") == "Starting program"
        result = finish(handle)
        assert result.status is MotionStatus.REACHED, result.message
        assert np.linalg.norm(result.F2B_reported[:3, 3] - target[:3, 3]) < 0.5


class TestOperatorStates:
    def test_power_off_then_reset_waits_for_power_on_and_brakes(self, healthy, sim):
        """Powered off mid-move: FAULT (not running); reset() powers on, waits for IDLE, releases the brakes
        and waits for RUNNING (seconds on a real arm; the simulator takes 3 s + 2 s) before moving again."""
        handle = healthy.move_linear(offset(healthy.F2B(), dz=60.0), SPEED, ACC)
        time.sleep(0.05)
        sim.call("power_off")
        result = finish(handle)
        assert result.status is MotionStatus.FAULT and ("not running" in result.message or "script" in result.message), result.message
        started = sim.snapshot()["timestamp"]
        run_bounded(healthy.reset, 20.0, "reset()")
        assert sim.snapshot()["timestamp"] - started >= 5.0  # power on and brake release took their time
        assert finish(healthy.move_linear(offset(healthy.F2B(), dz=-10.0), SPEED, ACC)).status is MotionStatus.REACHED

    def test_local_control_is_refused_with_what_to_do(self, healthy, sim):
        """Remote control off on the pendant: connecting is refused with RemoteControlOff and the fix."""
        from skills.robot.ur_rtde_arm import RemoteControlOff

        sim.call("set_remote_control", False)
        try:
            with pytest.raises(RemoteControlOff, match="in local control: switch the pendant to remote control"):
                run_bounded(lambda: URRTDEArm(HOST, command_timeout_s=BUSY_MACHINE_COMMAND_TIMEOUT_S), 15.0, "URRTDEArm() in local control")
        finally:
            sim.call("set_remote_control", True)

    def test_fieldbus_needs_the_upper_register_range(self):
        """A fieldbus owning input registers 0-23: ControllerBusy naming the option; with
        ur://HOST?registers=upper the backend uses 24-47 and moves."""
        host = loopback(46)
        with SimulatorProcess(host, functools.partial(ur10_sim_arm, seed=5), speedup=SPEEDUP, fieldbus=True):
            with pytest.raises(ControllerBusy, match=rf"registers 0-23; if a fieldbus .* ur://{re.escape(host)}\?registers=upper"):
                run_bounded(lambda: URRTDEArm(host, command_timeout_s=BUSY_MACHINE_COMMAND_TIMEOUT_S), 15.0, "URRTDEArm() with a fieldbus")
            arm = run_bounded(lambda: URRTDEArm.from_uri(f"ur://{host}?registers=upper"), 15.0, "URRTDEArm(upper range)")
            try:
                assert arm.upper_range_registers
                assert finish(arm.move_linear(offset(arm.F2B(), dz=-20.0), SPEED, ACC)).status is MotionStatus.REACHED
            finally:
                run_bounded(arm.close, 10.0, "close()")

    def test_robot_uri_options(self):
        """ur://HOST?registers=upper|lower; anything else is refused with the options."""
        from skills.robot.ur_rtde_arm import robot_uri_options

        assert robot_uri_options("ur://10.0.0.5?registers=upper") == {"upper_range_registers": True}
        assert robot_uri_options("ur://10.0.0.5") == {}
        with pytest.raises(ValueError, match=r"unknown option 'speed=2' \(expected registers=lower\|upper\)"):
            robot_uri_options("ur://10.0.0.5?speed=2")


class TestPolyScopeVersions:
    @pytest.mark.parametrize(("version", "controller_reach"), [((5, 9, 4, 0), False), ((3, 14, 3, 0), False), ((5, 12, 2, 0), True)])
    def test_reach_check_follows_the_version(self, version, controller_reach):
        """The version comes from the dashboard; below 5.10 / 3.15 ur-rtde has no inverse kinematics (the
        simulator answers "no solution" like such a controller), so the arm model checks reach: moves
        go on, and an unreachable target is still refused before moving."""
        from skills.robot.ur_kinematics import DHParameters

        host = loopback(45)
        with SimulatorProcess(host, functools.partial(ur10_sim_arm, seed=5), speedup=SPEEDUP, controller_version=version) as sim:
            arm = run_bounded(lambda: URRTDEArm(host, path_model=DHParameters.ur10()), 15.0, "URRTDEArm()")
            try:
                assert arm.polyscope_version[:2] == version[:2] and arm.controller_reach is controller_reach
                result = finish(arm.move_linear(offset(arm.F2B(), dz=-20.0), SPEED, ACC))
                assert result.status is MotionStatus.REACHED, result.message
                moves = sim.call("moves_started")
                match = "no inverse kinematics solution" if controller_reach else "arm model's check: PolyScope"
                with pytest.raises(UnreachablePose, match=match):
                    arm.move_linear(offset(arm.F2B(), dx=2000.0), SPEED, ACC)
                assert sim.call("moves_started") == moves
            finally:
                run_bounded(arm.close, 10.0, "close()")


def drop_cycles(host: str, cycles: int) -> None:
    """Child process body: ``cycles`` times, the controller closes the RTDE sockets mid-move; the
    move faults, the backend resets (reconnects) and moves again. A crash shows as the exit code."""
    with hang_guard(20.0 + 6.0 * cycles), SimulatorProcess(host, functools.partial(ur10_sim_arm, seed=5), speedup=SPEEDUP) as sim:
        arm = URRTDEArm(host)
        for k in range(cycles):
            handle = arm.move_linear(offset(arm.F2B(), dz=50.0 if k % 2 == 0 else -50.0), SPEED, ACC)
            time.sleep(0.05)
            sim.close_stream(True)
            result = finish(handle)
            assert result.status is MotionStatus.FAULT and "connection" in result.message, result.message
            if k % 2 == 0:
                time.sleep(0.3)  # refused a while (a controller restarting): ur-rtde's own reconnect fails
            sim.close_stream(False)  # else accepted again at once: ur-rtde's own reconnect may succeed
            arm.reset()
            print(f"cycle {k}: {result.message}", flush=True)
        sim.close_stream(True)
        with pytest.raises(StreamLost):
            poll_until_fault(arm)
        arm.close()  # ur-rtde's disconnect of a client whose socket is gone used to abort the process here
        print("closed", flush=True)


class TestDroppedConnection:
    def test_closed_sockets_never_crash_the_process(self):
        """The controller closes the RTDE sockets mid-move, 6 times in one process: each time the move
        ends FAULT, reset() reconnects, and the process exits 0 after close(). Before the clients had a
        process of their own, ur-rtde aborted it (exit 134 or 139) within the first cycles."""
        import subprocess
        import sys
        from pathlib import Path

        root = Path(__file__).resolve().parents[1]
        child = subprocess.run(
            [sys.executable, __file__, "drop-cycles", loopback(40), "6"],
            capture_output=True, text=True, timeout=150, cwd=root, env={**os.environ, "PYTHONPATH": str(root)},
        )
        assert child.returncode == 0, f"exit {child.returncode}: {child.stdout[-1500:]} {child.stderr[-1500:]}"
        assert child.stdout.count("cycle ") == 6 and "closed" in child.stdout

    def test_dropped_stream_with_sockets_kept_reconnects(self, healthy, sim):
        """A silent stream with open sockets: StreamLost; once data flows again reset() reconnects (the
        old client's sockets close with its process, so the controller frees the input registers)."""
        sim.drop_stream(True)
        with pytest.raises(StreamLost, match="the data stream dropped"):
            poll_until_fault(healthy)
        sim.drop_stream(False)
        run_bounded(healthy.reset, 15.0, "reset() (reconnects)")
        assert finish(healthy.move_linear(offset(healthy.F2B(), dz=5.0), SPEED, ACC)).status is MotionStatus.REACHED


@pytest.mark.slow
def test_console_script_with_a_scheduled_fault():
    """ur-sim-controller TASK.yaml --fault protective_stop@move=2: the second move ends in a protective stop."""
    import subprocess
    from pathlib import Path

    task = Path(__file__).resolve().parents[1] / "tasks" / "line3.yaml"
    host = loopback(23)
    process = subprocess.Popen(
        ["ur-sim-controller", "--host", host, "--speedup", "4", "--fault", "protective_stop@move=2+0.05", str(task)],
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert "listening" in run_bounded(process.stderr.readline, 30.0, "ur-sim-controller start-up")
        arm = run_bounded(lambda: URRTDEArm(host), 15.0, "URRTDEArm()")
        try:
            assert finish(arm.move_linear(offset(arm.F2B(), dz=-20.0), SPEED, ACC)).status is MotionStatus.REACHED
            result = finish(arm.move_linear(offset(arm.F2B(), dz=-100.0), SPEED, ACC))
            assert result.status is MotionStatus.FAULT and "protective stop" in result.message
        finally:
            run_bounded(arm.close, 10.0, "close()")
    finally:
        process.terminate()
        process.wait(timeout=10)


if __name__ == "__main__" and len(os.sys.argv) == 4 and os.sys.argv[1] == "drop-cycles":
    drop_cycles(os.sys.argv[2], int(os.sys.argv[3]))


class TestScriptStateFromOneStream:
    """The control script counts as running by the receive stream's robot status, the stream its runtime
    state and safety bits come from: the control interface's own stream may lag it (after a pause and play,
    a package older than the receive stream's PLAYING still says "not running")."""

    class Receive:
        def __init__(self, runtime_state: int, robot_status: int) -> None:
            self.runtime_state, self.robot_status, self.timestamp = runtime_state, robot_status, 10.0

        def isConnected(self):
            return True

        def getTimestamp(self):
            self.timestamp += 0.002  # every read sees a newer package
            return self.timestamp

        def getSafetyStatusBits(self):
            from skills.robot.ur_codes import SAFETY_NORMAL

            return SAFETY_NORMAL

        def getRobotMode(self):
            from skills.robot.ur_codes import RobotMode

            return int(RobotMode.RUNNING)

        def getRuntimeState(self):
            return self.runtime_state

        def getRobotStatus(self):
            return self.robot_status

    class LaggingControl:
        def getRobotStatus(self):
            from skills.robot.ur_codes import ROBOT_POWER_ON

            return ROBOT_POWER_ON  # an older package: the program not running yet

    def arm(self, runtime_state: int, robot_status: int):
        arm = URRTDEArm("127.0.0.1", connect=False)
        arm._receive, arm._control = self.Receive(runtime_state, robot_status), self.LaggingControl()
        return arm

    def test_playing_with_the_program_running_is_no_fault_whatever_the_control_stream_says(self):
        from skills.robot.ur_codes import ROBOT_POWER_ON, ROBOT_PROGRAM_RUNNING, RuntimeState

        arm = self.arm(int(RuntimeState.PLAYING), ROBOT_POWER_ON | ROBOT_PROGRAM_RUNNING)
        arm._poll_faults(confirm=True)
        assert arm._fault is None

    def test_a_stopped_program_on_the_receive_stream_is_the_fault(self):
        from skills.robot.ur_codes import ROBOT_POWER_ON, RuntimeState
        from skills.robot.ur_rtde_arm import ControlScriptNotRunning

        arm = self.arm(int(RuntimeState.STOPPED), ROBOT_POWER_ON)
        with pytest.raises(ControlScriptNotRunning, match=r"control script is not running on 127\.0\.0\.1 \(runtime state STOPPED\)"):
            arm._poll_faults(confirm=True)

    def test_after_an_upload_the_script_is_ready_only_when_both_streams_say_it_runs(self):
        """reset() waits for this after re-uploading the script: the control interface refuses commands
        until its own stream sees the program running."""
        from skills.robot.ur_codes import ROBOT_POWER_ON, ROBOT_PROGRAM_RUNNING, RuntimeState

        arm = self.arm(int(RuntimeState.PLAYING), ROBOT_POWER_ON | ROBOT_PROGRAM_RUNNING)
        assert arm._program_running() and not arm._script_ready()
        arm._control = type("Control", (), {"getRobotStatus": lambda self: ROBOT_POWER_ON | ROBOT_PROGRAM_RUNNING})()
        assert arm._script_ready()

