"""The UR controller simulator, spoken to by the real ur-rtde client (and a raw RTDE socket) over TCP.

One simulator for the module, in a child process on its own address (the ur-rtde client keeps the
GIL while it waits, so it cannot share a process with a Python server). Every test runs under a hang
guard; calls that could block run through ``run_bounded``.
"""

from __future__ import annotations

import functools
import socket
import struct
import time
from pathlib import Path

import numpy as np
import pytest

from skills.robot.ursim import packets
from skills.robot.ursim.arms import ur10_sim_arm
from skills.robot.ur_rtde_arm import read_outputs
from skills.sim.ur_controller import _installation_payload, _parser
from skills.sim.ur_controller import main as cli_main
from skills.robot.ursim.faults import ScheduledFault, parse_fault
from skills.robot.ursim.process import SimulatorProcess
from skills.robot.ursim.rtde_fields import recipe_struct
from skills.robot.ursim.script_server import split_programs
from skills.robot.ursim.testing import hang_guard, run_bounded

from addresses import loopback

HOST = loopback(21)
SPEEDUP = 4.0

rtde_control = pytest.importorskip("rtde_control")
rtde_receive = pytest.importorskip("rtde_receive")
dashboard_client = pytest.importorskip("dashboard_client")


@pytest.fixture(autouse=True)
def _hang_guard():
    """No test may take more than 60 s, even if a C++ call holds the GIL."""
    with hang_guard(60.0):
        yield


@pytest.fixture(scope="module")
def sim():
    """One simulator (seeded UR10) for the whole module."""
    # Protocol tests: the operator's delays (5 s unlock, power on, brake release) are tested in test_ur_rtde_arm.
    with SimulatorProcess(HOST, functools.partial(ur10_sim_arm, seed=11), speedup=SPEEDUP, unlock_delay_s=0.0, power_on_s=0.0,
                          brake_release_s=0.0) as process:
        yield process


@pytest.fixture(scope="module")
def receive(sim):
    """A receive interface kept for the module (each disconnect costs ~0.5 s)."""
    interface = run_bounded(lambda: rtde_receive.RTDEReceiveInterface(HOST), 10.0, "RTDEReceiveInterface()")
    yield interface
    interface.disconnect()


@pytest.fixture(scope="module")
def control(sim):
    """A control interface kept for the module; faults in tests leave it usable again (see recover)."""
    interface = run_bounded(lambda: rtde_control.RTDEControlInterface(HOST), 10.0, "RTDEControlInterface()")
    yield interface
    interface.disconnect()


def recover(sim, control) -> None:
    """Clear switched faults and safety stops, then re-upload the control script."""
    sim.clear_faults()
    sim.release_emergency_stop()
    board = dashboard_client.DashboardClient(HOST)
    board.connect()
    board.unlockProtectiveStop()
    board.powerOn()
    board.brakeRelease()
    board.disconnect()
    control.reuploadScript()
    wait_until(lambda: control.isProgramRunning(), "the control script to run")


def wait_until(predicate, what: str, timeout_s: float = 5.0) -> None:
    """Poll a condition (bounded); fail with what was awaited."""
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            pytest.fail(f"timed out after {timeout_s} s waiting for {what}")
        time.sleep(0.005)


def wait_async_finished(control) -> None:
    wait_until(lambda: not control.getAsyncOperationProgressEx().isAsyncOperationRunning(), "the async move to finish")


def fresh(sim, receive) -> None:
    """Wait for a data package built after every change made so far (newer than the simulator's last)."""
    stamp = sim.snapshot()["timestamp"]
    wait_until(lambda: receive.getTimestamp() > stamp, "a new data package")


class RawRTDE:
    """A bare RTDE client on a socket, for protocol details ur-rtde hides."""

    def __init__(self, host: str) -> None:
        self.sock = socket.create_connection((host, 30004), timeout=3.0)

    def request(self, kind: str, payload: bytes = b"") -> bytes:
        self.sock.sendall(packets.pack_packet(ord(kind), payload))
        return self.expect(kind)

    def expect(self, kind: str) -> bytes:
        while True:
            got, payload = packets.read_packet(self.sock)
            if got == ord(kind):
                return payload

    def close(self) -> None:
        self.sock.close()


@pytest.fixture
def raw(sim):
    client = RawRTDE(HOST)
    yield client
    client.close()


class TestRTDEProtocol:
    def test_version_negotiation_accepts_2_refuses_3(self, raw):
        """Protocol version 2 is accepted and an unknown version refused."""
        assert raw.request("V", struct.pack(">H", 3)) == b"\x00"
        assert raw.request("V", struct.pack(">H", 2)) == b"\x01"

    def test_controller_version_is_e_series(self, raw):
        """The controller reports an e-Series version (major 5), so clients stream at 500 Hz."""
        raw.request("V", struct.pack(">H", 2))
        assert struct.unpack(">IIII", raw.request("v"))[:2] == (5, 11)

    def test_output_recipe_has_ur_types_and_not_found(self, raw):
        """Output setup answers UR's type names, and NOT_FOUND (recipe 0) for an unknown field."""
        raw.request("V", struct.pack(">H", 2))
        names = "timestamp,actual_TCP_pose,robot_mode,runtime_state,joint_mode,actual_digital_input_bits,actual_tool_accelerometer"
        reply = raw.request("O", struct.pack(">d", 100.0) + names.encode())
        assert reply[0] == 1
        assert reply[1:].decode().split(",") == ["DOUBLE", "VECTOR6D", "INT32", "UINT32", "VECTOR6INT32", "UINT64", "VECTOR3D"]
        refused = raw.request("O", struct.pack(">d", 100.0) + b"timestamp,no_such_field")
        assert refused[0] == 0
        assert refused[1:].decode().split(",") == ["DOUBLE", "NOT_FOUND"]

    def packages(self, raw, count: int) -> list[float]:
        """Start a 500 Hz stream of (timestamp, actual_q, safety bits), check ``count`` packages' layout, pause."""
        raw.request("V", struct.pack(">H", 2))
        raw.request("O", struct.pack(">d", 500.0) + b"timestamp,actual_q,safety_status_bits")
        assert raw.request("S") == b"\x01"
        layout = recipe_struct(["DOUBLE", "VECTOR6D", "UINT32"])
        stamps = []
        for _ in range(count):
            payload = raw.expect("U")
            assert len(payload) == layout.size
            values = layout.unpack(payload)
            assert values[0] == 1 and values[-1] == 1  # recipe 1, safety bit 0: normal
            stamps.append(values[1])
        assert raw.request("P") == b"\x01"
        return stamps

    def test_data_packages_match_the_recipe_one_per_controller_cycle(self, sim, raw):
        """After start, packages carry the recipe's layout; at the 500 Hz asked for, one per 500 Hz controller
        cycle, each with its own later controller timestamp (no wall-clock rate: see the slow test)."""
        assert sim.call("rate_hz") == 500.0
        before = sim.call("cycles")
        stamps = self.packages(raw, 40)
        assert np.all(np.diff(stamps) > 0)
        assert sim.call("cycles") - before >= len(stamps)  # no cycle sent two; none was invented

    @pytest.mark.slow
    def test_data_packages_stream_at_least_100_per_wall_second(self, raw):
        """The stream's rate in wall time (what a client sees), >= 100 Hz: a real-clock figure, so slow-only
        (a loaded machine starves the controller's thread)."""
        stamps = self.packages(raw, 40)
        assert (len(stamps) - 1) * SPEEDUP / (stamps[-1] - stamps[0]) >= 100.0  # packages per wall second

    def test_input_registers_held_by_another_connection_are_in_use(self, sim, raw):
        """An input field set up by one connection is IN_USE for another, and free again after it closes."""
        raw.request("V", struct.pack(">H", 2))
        assert raw.request("I", b"input_int_register_40,input_double_register_40")[1:] == b"INT32,DOUBLE"
        assert try_input_setup(b"input_int_register_40") == b"\x00IN_USE"
        raw.close()
        wait_until(lambda: try_input_setup(b"input_int_register_40") == b"\x01INT32", "the register to be released")


def try_input_setup(names: bytes) -> bytes:
    """The reply of a fresh connection to an input setup."""
    client = RawRTDE(HOST)
    try:
        client.request("V", struct.pack(">H", 2))
        return client.request("I", names)
    finally:
        client.close()


class TestDashboard:
    def test_dashboard_answers_what_ur_rtde_asks(self, sim):
        """PolyscopeVersion, serial number, remote control, robot and safety modes answer like a controller."""
        board = dashboard_client.DashboardClient(HOST)
        board.connect()
        try:
            assert board.polyscopeVersion().startswith("5.11")
            assert board.getSerialNumber() == "20185500042"
            assert board.isInRemoteControl() is True
            assert board.robotmode() == "Robotmode: RUNNING"
            assert board.safetystatus() == "Safetystatus: NORMAL"
        finally:
            board.disconnect()

    def test_unknown_command_is_not_understood(self, sim):
        """An unknown dashboard command gets the controller's 'could not understand' line."""
        with socket.create_connection((HOST, 29999), timeout=3.0) as sock:
            reader = sock.makefile("r")
            assert reader.readline().startswith("Connected: Universal Robots Dashboard Server")
            sock.sendall(b"fly away\n")
            assert reader.readline().strip() == "could not understand: 'fly away'"


class TestControlScript:
    def test_control_script_runs_after_connect(self, sim, control):
        """Connecting uploads the control script and the controller reports it PLAYING."""
        assert control.isProgramRunning()
        assert any("program rtde_control started" in text for _, text in sim.events())

    def test_synchronous_movel_reaches_the_pose(self, sim, control, receive):
        """moveL (command 3) blocks until the arm is at the target; the reported TCP pose matches it."""
        start = receive.getActualTCPPose()
        target = [start[0] + 0.02, start[1], start[2] - 0.03, *start[3:]]
        assert run_bounded(lambda: control.moveL(target, 0.25, 1.2), 10.0, "moveL")
        fresh(sim, receive)
        np.testing.assert_allclose(receive.getActualTCPPose()[:3], target[:3], atol=5e-4)  # joint noise ~0.1 mm
        assert control.isSteady()
        assert f"move {sim.call('moves_started')} started" in [text for _, text in sim.events()]  # the command log

    def test_async_movel_reports_progress_then_finishes(self, sim, control, receive):
        """An async moveL returns at once with the async operation running, which ends at the target."""
        start = receive.getActualTCPPose()
        target = [start[0], start[1] + 0.05, start[2], *start[3:]]
        assert control.moveL(target, 0.25, 1.2, True)
        assert control.getAsyncOperationProgressEx().isAsyncOperationRunning()
        wait_async_finished(control)
        fresh(sim, receive)
        np.testing.assert_allclose(receive.getActualTCPPose()[:3], target[:3], atol=5e-4)

    def test_stopl_mid_move_stops_short(self, sim, control, receive):
        """stopL during an async move decelerates the arm to rest before the target."""
        start = receive.getActualTCPPose()
        target = [start[0], start[1], start[2] + 0.3, *start[3:]]
        control.moveL(target, 0.25, 1.2, True)
        wait_until(lambda: receive.getActualTCPPose()[2] > start[2] + 0.02, "the arm to be on its way")
        control.stopL(1.2, True)
        wait_async_finished(control)
        fresh(sim, receive)
        stopped = receive.getActualTCPPose()[2]
        assert start[2] + 0.02 < stopped < target[2] - 0.05
        assert control.isSteady()

    def test_kinematics_commands_agree_with_the_stream(self, sim, control, receive):
        """getForwardKinematics equals actual_TCP_pose; inverse kinematics of it gives the actual joints."""
        fresh(sim, receive)
        pose = receive.getActualTCPPose()
        np.testing.assert_allclose(control.getForwardKinematics(), pose, atol=1e-9)
        np.testing.assert_allclose(control.getInverseKinematics(pose), receive.getActualQ(), atol=1e-6)
        assert control.getInverseKinematicsHasSolution(pose)
        assert not control.getInverseKinematicsHasSolution([3.0, 0.0, 0.0, 0.0, 0.0, 0.0])

    def test_tcp_offset_and_payload_are_applied(self, sim, control, receive):
        """setTcp moves actual_TCP_pose by the offset along the flange axis and shows in the RTDE output
        tcp_offset (read on a bare connection: ur-rtde's receive interface has no getter); setPayload shows
        in the stream."""
        flange = receive.getActualTCPPose()
        control.setTcp([0.0, 0.0, 0.1, 0.0, 0.0, 0.0])
        control.setPayload(1.5, [0.0, 0.0, 0.05])
        try:
            fresh(sim, receive)
            tcp = receive.getActualTCPPose()
            assert np.linalg.norm(np.subtract(tcp[:3], flange[:3])) == pytest.approx(0.1, abs=1e-6)
            assert control.getTCPOffset() == pytest.approx([0.0, 0.0, 0.1, 0.0, 0.0, 0.0])
            assert receive.getPayload() == pytest.approx(1.5)
            _, outputs = run_bounded(lambda: read_outputs(HOST, ["tcp_offset", "payload_cog"], 2.0), 10.0, "read_outputs")
            assert outputs["tcp_offset"] == pytest.approx([0.0, 0.0, 0.1, 0.0, 0.0, 0.0])
            assert outputs["payload_cog"] == pytest.approx([0.0, 0.0, 0.05])
        finally:
            control.setTcp([0.0] * 6)

    def test_true_flange_pose_is_published_in_registers_12_to_17(self, sim, receive):
        """Output double registers 12-17 carry the true arm's flange pose, ~1-2 mm from the reported one."""
        fresh(sim, receive)
        sim_true = sim.call_arm("true_F2B")
        registers = [receive.getOutputDoubleRegister(12 + k) for k in range(6)]
        np.testing.assert_allclose(np.array(registers[:3]) * 1000.0, sim_true[:3, 3], atol=1e-6)
        reported = np.array(receive.getActualTCPPose()[:3]) * 1000.0
        assert 0.05 < np.linalg.norm(reported - sim_true[:3, 3]) < 5.0


class TestFaults:
    def test_protective_stop_sets_bit_2_and_refuses_moves(self, sim, control, receive):
        """A protective stop sets safety bit 2 and pauses the script; moveL is refused, not hung."""
        sim.protective_stop()
        try:
            fresh(sim, receive)
            assert receive.isProtectiveStopped()
            assert receive.getSafetyStatusBits() & (1 << 2)
            assert receive.getRuntimeState() == 4  # PAUSED
            wait_until(lambda: not control.isProgramRunning(), "the script to pause")
            start = receive.getActualTCPPose()
            assert run_bounded(lambda: control.moveL([start[0], start[1], start[2] + 0.01, *start[3:]], 0.25, 1.2, True), 5.0, "moveL") is False
        finally:
            recover(sim, control)

    def test_emergency_stop_sets_bit_7_and_powers_off(self, sim, control, receive):
        """An emergency stop sets bits 6 and 7, stops the script and powers the arm off until power on."""
        sim.emergency_stop()
        try:
            fresh(sim, receive)
            assert receive.isEmergencyStopped()
            assert receive.getSafetyStatusBits() & (1 << 7)
            assert receive.getRobotMode() == 3  # POWER_OFF
            assert receive.getRuntimeState() == 1  # STOPPED
        finally:
            recover(sim, control)
        fresh(sim, receive)
        assert receive.getRobotMode() == 7

    def test_dropped_stream_keeps_the_socket_but_sends_nothing(self, sim, receive):
        """With the stream dropped the timestamp stops advancing while the connection stays open."""
        fresh(sim, receive)
        sessions = sim.call("sessions")
        sim.drop_stream(True)
        try:
            time.sleep(0.05)
            stamp = receive.getTimestamp()
            time.sleep(0.2)
            assert receive.getTimestamp() == stamp
            assert sim.call("sessions") == sessions
        finally:
            sim.drop_stream(False)
        fresh(sim, receive)

    def test_stalled_move_never_finishes(self, sim, control, receive):
        """With stalled motion the arm stops part-way and the async operation stays running."""
        start = receive.getActualTCPPose()
        sim.stall_motion(True)
        try:
            control.moveL([start[0], start[1], start[2] + 0.04, *start[3:]], 0.25, 1.2, True)
            wait_until(lambda: not sim.call_arm("is_moving"), "the arm to halt part-way")
            assert control.getAsyncOperationProgressEx().isAsyncOperationRunning()
            fresh(sim, receive)
            assert receive.getActualTCPPose()[2] < start[2] + 0.03
            control.stopL(1.2, True)
            wait_async_finished(control)
        finally:
            sim.stall_motion(False)

    def test_second_client_takes_the_controller(self, sim, control):
        """A second client stops our script and holds the input registers: a new client gets ur-rtde's IN_USE error."""
        sim.second_client(True)
        try:
            wait_until(lambda: not control.isProgramRunning(), "the script to stop")
            with pytest.raises(RuntimeError, match="input registers are already in use"):
                run_bounded(lambda: rtde_control.RTDEControlInterface(HOST), 10.0, "a second RTDEControlInterface()")
        finally:
            recover(sim, control)


class TestCommandLine:
    @pytest.mark.parametrize(
        ("text", "expected"),
        [
            ("protective_stop@t=2.5", ScheduledFault("protective_stop", at_time_s=2.5)),
            ("drop-stream@move=3", ScheduledFault("drop_stream", at_move=3)),
            ("stall_motion@move=1+0.2", ScheduledFault("stall_motion", at_move=1, delay_s=0.2)),
        ],
    )
    def test_fault_specs_parse(self, text, expected):
        """--fault KIND@t=S and KIND@move=N[+S] parse into scheduled faults."""
        assert parse_fault(text) == expected

    def test_bad_fault_spec_names_the_kinds(self):
        """A bad --fault says what it expected and what it got."""
        with pytest.raises(ValueError, match=r"expected KIND@t=SECONDS .* got 'explode@t=1'"):
            parse_fault("explode@t=1")

    def test_installation_payload_is_the_tasks_unless_given(self):
        """ur-sim-controller TASK starts with the task's payload_kg / payload_cog_mm as the installation's
        (a cell set up for it); --payload and --payload-cog replace them; a bad centre is refused."""
        task = str(Path(__file__).resolve().parents[1] / "tasks" / "line3.yaml")
        mass, cog_m = _installation_payload(_parser().parse_args([task]))
        assert mass == pytest.approx(1.6) and cog_m == pytest.approx((0.0, 0.0, 0.07))
        mass, cog_m = _installation_payload(_parser().parse_args([task, "--payload", "0.5", "--payload-cog", "0,10,40"]))
        assert mass == pytest.approx(0.5) and cog_m == pytest.approx((0.0, 0.01, 0.04))
        with pytest.raises(ValueError, match=r"--payload-cog: expected X,Y,Z in mm .* got '0,70'"):
            _installation_payload(_parser().parse_args([task, "--payload-cog", "0,70"]))

    def test_cli_without_a_scene_exits_2(self, capsys):
        """ur-sim-controller with no task or scene prints the reason and exits 2 (nothing is bound)."""
        assert cli_main(["--host", loopback(29)]) == 2
        assert "give a TASK.yaml" in capsys.readouterr().err


def test_script_socket_splits_complete_programs():
    """Programs are taken from the script stream once their closing 'end' arrives, nested ends aside."""
    text = "def rtde_control():\n  if x:\n    y()\n  end\nend\nsec aside():\nend\ndef partial():\n  z()\n"
    programs, rest = split_programs(text)
    assert [(name, secondary) for name, _, secondary in programs] == [("rtde_control", False), ("aside", True)]
    assert rest.startswith("def partial():")
