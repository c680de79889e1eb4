"""The real arm: a UR controller through ur-rtde, behind the same non-blocking interface as SimArm.

Units are converted here and only here: the library speaks flange poses ``F2B`` (4x4, mm), the
controller TCP poses in metres and rotation vectors. The TCP offset and payload are sent to the
controller on connect (and again after a reset, since a fresh control script forgets them).

Motion is ``moveL(..., asynchronous=True)``; a handle polls the async-operation register and the
streamed state, never sleeping. The ur-rtde clients live in a child process
(:mod:`skills.robot.ur_rtde_client`, which says why); every call is waited for with a timeout, so a
controller that stops answering becomes an :class:`ArmFault`, not a hang, and a lost connection ends
with the child, never with a crash of this process.
Faults (unreachable controller, control script not running, protective or emergency stop from the
safety status bits, a data stream that stopped, a move that outlasts its expected time) are raised as
the subclasses below, with messages; once faulted, no motion is commanded until :meth:`reset`.

The clock must follow wall time (the default :class:`~skills.clock.WallClock`): timeouts are measured
on it.
"""

from __future__ import annotations

import math
import re
import socket
import struct
from collections.abc import Callable, Sequence
from typing import Any, TypeVar

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial.transform import Rotation

from skills.clock import Clock, WallClock
from skills.geometry import check_transform, from_rotvec, invert, to_rotvec
from skills.robot.arm import ArmFault, ArmStatus, MotionResult, MotionStatus, UnreachablePose
from skills.robot.blend_path import BlendedPath, path_time_s
from skills.robot.joint_path import JointPath, plan_joint_path
from skills.robot.straight_path import StraightPath, plan_straight_path
from skills.robot.ur_rtde_client import ClientError, ClientGone, RTDEClients
from skills.robot.ur_codes import (
    ROBOT_POWER_ON,
    ROBOT_PROGRAM_RUNNING,
    SAFETY_EMERGENCY_STOP,
    SAFETY_FAULT,
    SAFETY_PROTECTIVE_STOP,
    SAFETY_ROBOT_EMERGENCY_STOP,
    SAFETY_SAFEGUARD_STOP,
    SAFETY_SYSTEM_EMERGENCY_STOP,
    SAFETY_VIOLATION,
    RobotMode,
    RuntimeState,
    SafetyMode,
)
from skills.robot.ur_kinematics import DEFAULT_JOINT_LIMITS, DHParameters, describe_pose, inverse

T = TypeVar("T")

RTDE_PORT = 30004
M_TO_MM = 1000.0
FLAG_UPLOAD_SCRIPT = 1  # ur-rtde's RTDEControlInterface flags
FLAG_UPPER_RANGE_REGISTERS = 8
# The controller simulator's mark that output double registers 12-17 hold the true flange pose
# (skills/robot/ursim/controller.py writes it; no real controller program does).
TRUTH_MARKER_REGISTER = 12
TRUTH_MARKER = 0x55525349

# The mode names as the controller reports them (codes in skills/robot/ur_codes.py).
ROBOT_MODE_RUNNING = int(RobotMode.RUNNING)
ROBOT_MODES = {int(mode): mode.name for mode in RobotMode}
RUNTIME_STATES = {int(state): state.name for state in RuntimeState}
SAFETY_MODES = {int(mode): mode.name for mode in SafetyMode}
#: The dashboard answers ``is in remote control`` (and ``get serial number``) from PolyScope 5.6 on
#: (ur-rtde refuses to ask before); CB3 controllers have no remote control mode.
DASHBOARD_REMOTE_CONTROL_SINCE = (5, 6)


class ControllerUnreachable(ArmFault):
    """No UR controller answers at the address (or it accepts but sends no data)."""


class ControllerBusy(ArmFault):
    """Another client holds the controller's RTDE input registers."""


class RemoteControlOff(ArmFault):
    """The controller is in local control: it takes no program or dashboard command from the network."""


class ControlScriptNotRunning(ArmFault):
    """The ur-rtde control script is not running on the controller."""


class ProtectiveStop(ArmFault):
    """The controller is in a protective (or safeguard) stop."""


class EmergencyStop(ArmFault):
    """An emergency stop is engaged."""


class StreamLost(ArmFault):
    """The RTDE data stream stopped or the controller stopped answering commands."""


class MotionTimeout(ArmFault):
    """A move did not finish within its expected time."""


def tcp_pose_to_transform(pose: ArrayLike) -> np.ndarray:
    """UR pose ``[x, y, z, rx, ry, rz]`` (m, rotation vector) to a 4x4 transform in mm."""
    values = np.asarray(pose, dtype=np.float64).reshape(6)
    return from_rotvec(values[3:], values[:3] * M_TO_MM)


def transform_to_tcp_pose(A2B: np.ndarray) -> list[float]:
    """A 4x4 transform in mm to a UR pose ``[x, y, z, rx, ry, rz]`` (m, rotation vector)."""
    rotvec, translation = to_rotvec(A2B)
    return [*(translation / M_TO_MM).tolist(), *rotvec.tolist()]


def trapezoid_time(distance: float, speed: float, acc: float) -> float:
    """Duration of a rest-to-rest trapezoidal (or triangular) profile over ``distance``."""
    if distance <= 0:
        return 0.0
    if speed * speed / acc >= distance:
        return 2.0 * math.sqrt(distance / acc)
    return distance / speed + speed / acc


def parse_polyscope_version(text: str) -> tuple[int, ...] | None:
    """``(major, minor, bugfix, build)`` from a dashboard answer such as ``5.9.4.1031232`` or
    ``URSoftware 5.12.2.1101534 (Feb 02 2023)``; None when there is no version in it."""
    match = re.search(r"(\d+)\.(\d+)(?:\.(\d+))?(?:\.(\d+))?", text)
    if match is None:
        return None
    return tuple(int(v or 0) for v in match.groups())


def controller_has_inverse_kinematics(version: tuple[int, ...]) -> bool:
    """ur-rtde injects its inverse-kinematics functions (getInverseKinematics, ...HasSolution) only on
    PolyScope >= 5.10 (e-Series) / >= 3.15 (CB3); older controllers answer "no solution" to every pose."""
    major, minor = version[0], version[1]
    return (major, minor) >= (5, 10) if major >= 5 else (major, minor) >= (3, 15)


URI_OPTIONS = {"registers": ("lower", "upper")}


def robot_uri_options(uri: str) -> dict[str, Any]:
    """URRTDEArm options from the query of ``ur://HOST?registers=upper``: ``registers=upper`` uses RTDE
    input registers 24-47 (when a fieldbus adapter, EtherNet/IP, PROFINET or MODBUS, owns 0-23)."""
    parse_robot_uri(uri)
    options: dict[str, Any] = {}
    query = uri.partition("?")[2]
    for item in filter(None, query.split("&")):
        key, _, value = item.partition("=")
        if key not in URI_OPTIONS or value not in URI_OPTIONS[key]:
            allowed = ", ".join(f"{k}={'|'.join(v)}" for k, v in URI_OPTIONS.items())
            msg = f"robot address {uri!r}: unknown option {item!r} (expected {allowed})"
            raise ValueError(msg)
        options["upper_range_registers"] = value == "upper"
    return options


def parse_robot_uri(uri: str) -> str:
    """The host of ``ur://HOST[?options]`` (UR ports are fixed; a port in the URI is refused)."""
    if not uri.startswith("ur://") or len(uri.partition("?")[0]) <= len("ur://"):
        msg = f"robot address: expected ur://HOST, got {uri!r}"
        raise ValueError(msg)
    host = uri[len("ur://") :].partition("?")[0].rstrip("/")
    if ":" in host:
        msg = f"robot address: expected ur://HOST without a port (UR controllers use fixed ports), got {uri!r}"
        raise ValueError(msg)
    return host


#: UR's RTDE wire types (the RTDE guide) as ``struct`` codes, for :func:`read_outputs`.
RTDE_TYPES = {"BOOL": "?", "UINT8": "B", "UINT32": "I", "UINT64": "Q", "INT32": "i", "DOUBLE": "d",
              "VECTOR3D": "3d", "VECTOR6D": "6d", "VECTOR6INT32": "6i", "VECTOR6UINT32": "6I"}


def read_outputs(host: str, names: Sequence[str], timeout_s: float) -> tuple[tuple[int, ...], dict[str, Any]]:
    """Open a bare RTDE connection, read one data package of ``names`` and close it (nothing is
    written to the controller; for fields ur-rtde's receive interface has no getter for).

    Returns:
        the RTDE controller version (major, minor, bugfix, build), and each name's value (a list for a
        vector); a name the controller does not know (``NOT_FOUND``, e.g. on an older version) is left out.

    Raises:
        ControllerUnreachable: nothing answers within ``timeout_s``, or no data package arrives.
    """
    try:
        with socket.create_connection((host, RTDE_PORT), timeout=timeout_s) as sock:
            sock.settimeout(timeout_s)

            def request(kind: str, payload: bytes = b"") -> bytes:
                sock.sendall(struct.pack(">HB", 3 + len(payload), ord(kind)) + payload)
                return _read_reply(sock, kind)

            if request("V", struct.pack(">H", 2))[:1] != b"\x01":
                msg = f"UR controller at {host}: RTDE protocol version 2 refused"
                raise ControllerUnreachable(msg)
            version = struct.unpack(">IIII", request("v")[:16])
            wanted = list(names)
            reply = request("O", struct.pack(">d", 125.0) + ",".join(wanted).encode())
            types = reply[1:].decode(errors="replace").split(",")
            if "NOT_FOUND" in types:  # ask again without the fields this version does not have
                wanted = [name for name, kind in zip(wanted, types, strict=True) if kind != "NOT_FOUND"]
                if not wanted:
                    return version, {}
                reply = request("O", struct.pack(">d", 125.0) + ",".join(wanted).encode())
                types = reply[1:].decode(errors="replace").split(",")
            unknown = [kind for kind in types if kind not in RTDE_TYPES]
            if unknown or len(types) != len(wanted):
                msg = f"UR controller at {host}: RTDE outputs {wanted} answered with types {types}"
                raise ControllerUnreachable(msg)
            request("S")
            data = _read_reply(sock, "U")
            flat = struct.unpack(">" + "".join(RTDE_TYPES[kind] for kind in types), data[1:])
            try:
                sock.sendall(struct.pack(">HB", 3, ord("P")))
            except OSError:
                pass
    except TimeoutError as error:
        msg = f"UR controller at {host}:{RTDE_PORT} did not answer within {timeout_s:.1f} s ({error or 'timed out'})"
        raise ControllerUnreachable(msg) from None
    except OSError as error:
        msg = f"cannot reach a UR controller at {host}:{RTDE_PORT}: {error}"
        raise ControllerUnreachable(msg) from None
    values: dict[str, Any] = {}
    position = 0
    for name, kind in zip(wanted, types, strict=True):
        count = int(RTDE_TYPES[kind][:-1]) if kind.startswith("VECTOR") else 1
        chunk = flat[position : position + count]
        values[name] = list(chunk) if count > 1 else chunk[0]
        position += count
    return version, values


def probe_controller(host: str, timeout_s: float) -> dict[str, Any]:
    """Open a bare RTDE connection, read one data package and close it.

    Returns robot_mode, safety_status_bits, runtime_state and version (the RTDE controller version). Raises ControllerUnreachable when nothing
    answers within ``timeout_s`` or no data package arrives.
    """
    names = ("robot_mode", "safety_status_bits", "runtime_state")
    version, values = read_outputs(host, names, timeout_s)
    missing = [name for name in names if name not in values]
    if missing:
        msg = f"UR controller at {host}: RTDE outputs {missing} not available"
        raise ControllerUnreachable(msg)
    return {**{name: int(values[name]) for name in names}, "version": version}


def _read_reply(sock: socket.socket, kind: str) -> bytes:
    """Read packets until one of type ``kind`` arrives (skipping text messages); returns its payload."""
    while True:
        header = _read_exact(sock, 3)
        size, got = struct.unpack(">HB", header)
        payload = _read_exact(sock, size - 3)
        if got == ord(kind):
            return payload


def _read_exact(sock: socket.socket, count: int) -> bytes:
    data = b""
    while len(data) < count:
        chunk = sock.recv(count - len(data))
        if not chunk:
            msg = "the controller closed the connection"
            raise ConnectionError(msg)
        data += chunk
    return data


class URMotionHandle:
    """The handle of one ``moveL`` (see :class:`skills.robot.arm.MotionHandle`)."""

    def __init__(
        self,
        arm: URRTDEArm,
        F2B_target: np.ndarray,
        started_s: float,
        deadline_s: float,
        expected_s: float,
        deceleration_m_s2: float,
        joint: bool = False,
    ) -> None:
        self._arm = arm
        self.F2B_target = F2B_target
        self.expected_s = expected_s
        self._started = started_s
        self._deadline = deadline_s
        self._deceleration = deceleration_m_s2
        self.joint = joint  # a moveJ: cancelled with stopJ (joint space), else stopL
        self._allowed_s = deadline_s - started_s
        self._progress_s = 0.0  # trajectory time elapsed: wall time x speed scaling, none while paused
        self._last_poll_s = started_s
        self._slowest_scaling = 1.0
        self._cancelled = False
        self._finished_at_timestamp: float | None = None
        self._result: MotionResult | None = None

    def done(self) -> bool:
        """True once the motion has ended, for whatever reason (a fault ends it with status FAULT)."""
        if self._result is not None:
            return True
        arm = self._arm
        try:
            arm._poll_faults()
            now = arm._clock.now()
            scaling = arm._trajectory_rate()
            self._slowest_scaling = min(self._slowest_scaling, scaling) if scaling > 0 else self._slowest_scaling
            self._progress_s += max(0.0, now - self._last_poll_s) * scaling
            self._last_poll_s = now
            if self._progress_s > self._allowed_s:
                slower = f" at {self._slowest_scaling:.0%} speed scaling" if self._slowest_scaling < 0.995 else ""
                arm._fault_now(
                    MotionTimeout(
                        f"the move to {describe_pose(self.F2B_target)} did not finish within {self._allowed_s:.1f} s of trajectory "
                        f"time{slower} ({now - self._started:.1f} s wall; expected {self.expected_s:.2f} s at full speed); "
                        "the arm is being stopped"
                    )
                )
            if self._finished_at_timestamp is None:
                if arm._async_running():
                    return False
                self._finished_at_timestamp = arm._receive.getTimestamp()
            # The receive stream is a separate connection: wait for one package newer than the end.
            if arm._receive.getTimestamp() <= self._finished_at_timestamp:
                return False
            arm._poll_faults(confirm=True)  # that newer package's safety state: a stop that ended the move shows
            self._result = self._classify(arm.F2B())
        except ArmFault as fault:
            self._end_with_fault(fault)
        return True

    def _classify(self, F2B_final: np.ndarray) -> MotionResult:
        if self._cancelled:
            return MotionResult(MotionStatus.CANCELLED, F2B_final, "cancelled")
        error = invert(self.F2B_target) @ F2B_final
        error_mm = float(np.linalg.norm(error[:3, 3]))
        error_rad = float(np.linalg.norm(Rotation.from_matrix(error[:3, :3]).as_rotvec()))
        if error_mm <= self._arm.reached_tolerance_mm and error_rad <= self._arm.reached_tolerance_rad:
            return MotionResult(MotionStatus.REACHED, F2B_final)
        message = f"stopped {error_mm:.2f} mm and {math.degrees(error_rad):.3f} deg from the target"
        return MotionResult(MotionStatus.STOPPED_SHORT, F2B_final, message)

    def _end_with_fault(self, fault: ArmFault) -> None:
        try:
            F2B_last = self._arm._last_F2B()
        except ArmFault:
            F2B_last = np.full((4, 4), np.nan)
        self._result = MotionResult(MotionStatus.FAULT, F2B_last, str(fault))

    def cancel(self) -> None:
        """Decelerate and stop (``stopL``, asynchronous); ``done()`` becomes true when the arm is still."""
        if self._result is not None or self._cancelled:
            return
        self._cancelled = True
        self._arm._send_stop(self._deceleration, joint=self.joint)

    def result(self) -> MotionResult:
        """How the move ended. Raises RuntimeError if called before ``done()``."""
        if not self.done():
            msg = f"result(): the move to {describe_pose(self.F2B_target)} is still running; poll done() first"
            raise RuntimeError(msg)
        assert self._result is not None
        return self._result


class URRTDEArm:
    """A UR arm through ur-rtde (see the module docstring).

    Args:
        host: the controller's address (``parse_robot_uri`` turns ``ur://HOST`` into it).
        TCP2F: the tool centre point in the flange frame (4x4, mm); default identity.
        payload_kg, payload_cog_mm: the tool's mass and centre of gravity (flange frame).
        max_speed_mm_s, max_acc_mm_s2: limits; faster requests are refused with ValueError.
        clock: a wall-time clock for timeouts.
        connect_timeout_s: how long to wait for the controller to answer on connect.
        stream_timeout_s: how long the streamed timestamp may stand still before the stream counts as lost.
        command_timeout_s: how long a control call may take before the controller counts as not answering.
        motion_timeout_factor, motion_timeout_margin_s: a move faults after factor x expected + margin.
        reached_tolerance_mm, reached_tolerance_rad: a finished move within these of its target is REACHED.
        check_reach: ask the controller's inverse kinematics before each move (UnreachablePose if none).
        path_model: the arm's nominal kinematics (e.g. ``DHParameters.ur10()``): when given, the straight
            path of every move is checked from the actual joints before it is commanded, so a path
            through a singularity is refused (UnreachablePose, nothing moves) instead of faulting mid-way.
        upper_range_registers: use RTDE input registers 24-47 instead of 0-23 (an enabled fieldbus
            adapter owns 0-23; ``ur://HOST?registers=upper``).
        connect: connect in the constructor (else call :meth:`connect`).
    """

    def __init__(
        self,
        host: str,
        *,
        TCP2F: ArrayLike | None = None,
        payload_kg: float = 0.0,
        payload_cog_mm: ArrayLike = (0.0, 0.0, 0.0),
        max_speed_mm_s: float = 1000.0,
        max_acc_mm_s2: float = 3000.0,
        clock: Clock | None = None,
        connect_timeout_s: float = 2.0,
        stream_timeout_s: float = 0.5,
        command_timeout_s: float = 2.0,
        motion_timeout_factor: float = 2.0,
        motion_timeout_margin_s: float = 2.0,
        reached_tolerance_mm: float = 0.5,
        reached_tolerance_rad: float = math.radians(0.05),
        angular_speed_rad_s: float = 1.0,
        angular_acc_rad_s2: float = 2.0,
        check_reach: bool = True,
        path_model: DHParameters | None = None,
        upper_range_registers: bool = False,
        connect: bool = True,
    ) -> None:
        self.host = host
        self.TCP2F = check_transform(np.eye(4) if TCP2F is None else TCP2F, "URRTDEArm TCP2F")
        self.payload_kg = float(payload_kg)
        self.payload_cog_mm = np.asarray(payload_cog_mm, dtype=np.float64).reshape(3)
        for name, value in (("max_speed_mm_s", max_speed_mm_s), ("max_acc_mm_s2", max_acc_mm_s2), ("payload_kg", payload_kg + 1.0)):
            if not (math.isfinite(value) and value > 0):
                msg = f"URRTDEArm: expected a positive {name}, got {value}"
                raise ValueError(msg)
        self.max_speed_mm_s = float(max_speed_mm_s)
        self.max_acc_mm_s2 = float(max_acc_mm_s2)
        self._clock: Clock = clock or WallClock()
        self.connect_timeout_s = connect_timeout_s
        self.stream_timeout_s = stream_timeout_s
        self.command_timeout_s = command_timeout_s
        self.motion_timeout_factor = motion_timeout_factor
        self.motion_timeout_margin_s = motion_timeout_margin_s
        self.reached_tolerance_mm = reached_tolerance_mm
        self.reached_tolerance_rad = reached_tolerance_rad
        self.angular_speed_rad_s = angular_speed_rad_s
        self.angular_acc_rad_s2 = angular_acc_rad_s2
        self.check_reach = check_reach
        self.path_model = path_model
        self.upper_range_registers = upper_range_registers
        self.power_on_timeout_s = 30.0  # each of power on and brake release (a few seconds on a real arm)
        self._clients: RTDEClients | None = None
        self.polyscope_version: tuple[int, ...] = (0, 0, 0, 0)
        self.reference_joints: np.ndarray | None = None  # joint-move targets are solved near these
        self.controller_reach = True
        self._control: Any = None
        self._receive: Any = None
        self._fault: ArmFault | None = None
        self._active: URMotionHandle | None = None
        self._last_timestamp = -math.inf
        self._last_timestamp_change = 0.0
        self._last_pose: np.ndarray | None = None
        self._script_down_since: float | None = None
        if connect:
            self.connect()

    @classmethod
    def from_uri(cls, uri: str, **options: Any) -> URRTDEArm:
        """``URRTDEArm.from_uri("ur://127.0.0.2", TCP2F=...)``."""
        return cls(parse_robot_uri(uri), **{**robot_uri_options(uri), **options})

    # --- connection ------------------------------------------------------------------------------
    def connect(self) -> None:
        """Connect to the controller, upload the control script, set TCP and payload.

        Raises:
            ControllerUnreachable, EmergencyStop, ProtectiveStop, ControllerBusy, ControlScriptNotRunning.
        """
        state = probe_controller(self.host, self.connect_timeout_s)
        self._raise_for_state(state["safety_status_bits"], state["robot_mode"], prefix="cannot connect: ")
        try:
            clients = RTDEClients(self.host)
        except ClientGone as error:
            msg = f"the ur-rtde client process for {self.host} did not start: {error}"
            raise ControllerUnreachable(msg) from None
        try:
            clients.call("host", "connect_receive", self.host, timeout_s=self.connect_timeout_s + 5.0)
        except (ClientError, ClientGone) as error:
            clients.kill()
            msg = f"RTDE receive interface to {self.host} failed: {_reason(error)}"
            raise ControllerUnreachable(msg) from None
        try:
            flags = FLAG_UPLOAD_SCRIPT | (FLAG_UPPER_RANGE_REGISTERS if self.upper_range_registers else 0)
            clients.call("host", "connect_control", self.host, flags, timeout_s=self.connect_timeout_s + 10.0)  # + the script's start
        except (ClientError, ClientGone) as error:
            clients.kill()
            text = _reason(error)
            if "already in use" in text:
                upper = "24-47" if self.upper_range_registers else "0-23"
                hint = "" if self.upper_range_registers else (
                    "; if a fieldbus (EtherNet/IP, PROFINET, MODBUS) is enabled it owns registers 0-23: "
                    f"connect with ur://{self.host}?registers=upper")
                msg = f"UR controller at {self.host} is busy: another RTDE client holds its input registers {upper}{hint} ({text})"
                raise ControllerBusy(msg) from None
            if "remote control" in text:
                msg = f"the UR controller at {self.host} is in local control: switch the pendant to remote control, then connect again ({text})"
                raise RemoteControlOff(msg) from None
            if "control script" in text:
                msg = f"the ur-rtde control script did not start on {self.host}: {text}"
                raise ControlScriptNotRunning(msg) from None
            msg = f"RTDE control interface to {self.host} failed: {text}"
            raise ControllerUnreachable(msg) from None
        self._clients = clients
        self._control = _Remote(self, "control")
        self._receive = _Remote(self, "receive")
        self.polyscope_version = self._read_polyscope_version(tuple(state["version"]))
        self.controller_reach = controller_has_inverse_kinematics(self.polyscope_version)
        self._fault = None
        self._script_down_since = None
        self._note_timestamp(force=True)
        self._apply_tool()

    def _read_polyscope_version(self, rtde_version: tuple[int, ...]) -> tuple[int, ...]:
        """The controller's PolyScope version (dashboard ``PolyscopeVersion``); the RTDE controller
        version when the dashboard does not say."""
        assert self._clients is not None
        try:
            self._clients.call("host", "connect_dashboard", self.host, timeout_s=self.connect_timeout_s + 2.0)
            text = str(self._clients.call("dashboard", "polyscopeVersion", timeout_s=self.command_timeout_s))
            self._clients.call("host", "disconnect_dashboard", timeout_s=self.command_timeout_s)
        except (ClientError, ClientGone):
            text = ""
        return parse_polyscope_version(text) or rtde_version

    def _apply_tool(self) -> None:
        TCP_pose = transform_to_tcp_pose(self.TCP2F)
        cog_m = (self.payload_cog_mm / M_TO_MM).tolist()
        self._call(lambda: self._control.setTcp(TCP_pose), "setTcp")
        if self.payload_kg > 0:
            self._call(lambda: self._control.setPayload(self.payload_kg, cog_m), "setPayload")

    def close(self) -> None:
        """Stop the script and disconnect (bounded). After a lost connection the client process is
        ended instead (see :mod:`skills.robot.ur_rtde_client`)."""
        clients, self._clients = self._clients, None
        self._control = None
        self._receive = None
        if clients is None:
            return
        if isinstance(self._fault, StreamLost) or not clients.alive:
            clients.kill()
        else:
            clients.close(timeout_s=self.command_timeout_s + 1.0)

    def __enter__(self) -> URRTDEArm:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _begin_move(self, command: str, F2B_target: ArrayLike, speed_mm_s: float, acc_mm_s2: float) -> np.ndarray:
        """What every move checks before it is commanded: the target, limits within the backend's, no fault
        (confirmed with the controller), no move under way. Returns the checked target."""
        target = check_transform(F2B_target, f"{command} F2B_target")
        for name, value, limit in (("speed_mm_s", speed_mm_s, self.max_speed_mm_s), ("acc_mm_s2", acc_mm_s2, self.max_acc_mm_s2)):
            if not (math.isfinite(value) and 0 < value <= limit):
                msg = f"{command}: expected {name} in (0, {limit:g}], got {value!r}"
                raise ValueError(msg)
        self._poll_faults(confirm=True)
        if self._active is not None and not self._active.done():
            msg = f"{command}: a move to {describe_pose(self._active.F2B_target)} is still under way; wait for done() or cancel() it"
            raise RuntimeError(msg)
        return target

    # --- the Arm protocol ------------------------------------------------------------------------
    def move_linear(self, F2B_target: ArrayLike, speed_mm_s: float, acc_mm_s2: float,
                    then: Sequence[np.ndarray] = ()) -> URMotionHandle:
        """Start a straight-line move (``moveL``, asynchronous); returns at once with a handle. With
        ``then`` and an arm model (``path_model``), refused unless the arm can go on from the target in
        straight lines through those poses (the approach that follows).

        Raises:
            ValueError: bad transform, speed or acceleration (non-positive or above the limits).
            UnreachablePose: the controller finds no inverse kinematics for the target.
            ArmFault: the arm is faulted (see the subclasses), until :meth:`reset`.
            RuntimeError: another move is still under way.
        """
        target = self._begin_move("move_linear", F2B_target, speed_mm_s, acc_mm_s2)
        pose = transform_to_tcp_pose(target @ self.TCP2F)
        self._check_reach(target, pose, "move_linear")
        start = self.F2B()
        if self.path_model is not None:
            plan_straight_path(self.path_model, StraightPath(start, target), self.joints(), DEFAULT_JOINT_LIMITS, target, then)
        expected = max(
            trapezoid_time(float(np.linalg.norm(target[:3, 3] - start[:3, 3])), speed_mm_s, acc_mm_s2),
            trapezoid_time(_angle(invert(start) @ target), self.angular_speed_rad_s, self.angular_acc_rad_s2),
        )
        speed, acc = speed_mm_s / M_TO_MM, acc_mm_s2 / M_TO_MM
        accepted = self._call(lambda: self._control.moveL(pose, speed, acc, True), "moveL")
        if not accepted:
            self._poll_faults(confirm=True)
            self._fault_now(ArmFault(f"the controller at {self.host} refused moveL to {describe_pose(target)}"))
        started = self._clock.now()
        deadline = started + expected * self.motion_timeout_factor + self.motion_timeout_margin_s
        self._active = URMotionHandle(self, target, started, deadline, expected, acc)
        return self._active

    def move_path(self, poses: Sequence[ArrayLike], speed_mm_s: float, acc_mm_s2: float,
                  blend_mm: float | Sequence[float] = 0.0) -> URMotionHandle:
        """Start a blended straight-line path (ur-rtde ``moveL(path, asynchronous=True)``: one
        ``[x, y, z, rx, ry, rz, v, a, r]`` per pose, the last with r = 0); returns at once with a handle
        whose target is the last pose. The client stops the control script, uploads it again with the
        path's ``movel`` lines injected, waits for it to run and sends the path command (see
        :mod:`skills.robot.ursim.control_script`); blend radii beyond half a segment are cut here
        (:class:`skills.robot.blend_path.BlendedPath`) so that the controller never sees overlapping blends.

        Raises:
            ValueError: bad poses, speed, acceleration or radius.
            UnreachablePose: the controller (or the arm model) finds no inverse kinematics for a pose,
                or the arm model finds the rounded path unreachable.
            ArmFault: the arm is faulted, until :meth:`reset`.
            RuntimeError: another move is still under way.
        """
        targets = [check_transform(pose, f"move_path pose {k + 1}") for k, pose in enumerate(poses)]
        if not targets:
            raise ValueError("move_path: expected at least one pose")
        self._begin_move("move_path", targets[-1], speed_mm_s, acc_mm_s2)
        start = self.F2B()
        path = BlendedPath(start, targets, blend_mm)
        entries = []
        for k, target in enumerate(targets):
            pose = transform_to_tcp_pose(target @ self.TCP2F)
            self._check_reach(target, pose, "move_path")
            radius = float(path.radii_mm[k]) / M_TO_MM if k < len(path.radii_mm) else 0.0
            entries.append([*pose, speed_mm_s / M_TO_MM, acc_mm_s2 / M_TO_MM, radius])
        if self.path_model is not None:
            q = np.asarray(self.joints(), dtype=np.float64)
            for k in range(1, 65):
                q = inverse(self.path_model, path.pose(k / 64), q_near=q, joint_limits=DEFAULT_JOINT_LIMITS, name="move_path")
        expected = path_time_s(path, speed_mm_s, acc_mm_s2, angular_speed_rad_s=self.angular_speed_rad_s,
                               angular_acc_rad_s2=self.angular_acc_rad_s2)
        accepted = self._call(lambda: self._control.moveL(entries, True), "moveL(path)")
        if not accepted:
            self._poll_faults(confirm=True)
            self._fault_now(ArmFault(f"the controller at {self.host} refused moveL(path) to {describe_pose(targets[-1])}"))
        started = self._clock.now()
        deadline = started + expected * self.motion_timeout_factor + self.motion_timeout_margin_s
        self._active = URMotionHandle(self, targets[-1], started, deadline, expected, acc_mm_s2 / M_TO_MM)
        return self._active

    def _check_reach(self, target: np.ndarray, pose: list[float], what: str) -> None:
        """With ``check_reach``: the controller's inverse kinematics (PolyScope >= 5.10 / 3.15), else
        the arm model's own (``path_model``; without one, the move is checked as it starts)."""
        if not self.check_reach:
            return
        if self.controller_reach:
            has_solution = self._control.getInverseKinematicsHasSolution
            if not self._call(lambda: has_solution(pose), "getInverseKinematicsHasSolution"):
                self._poll_faults(confirm=True)  # a stopped script also answers "no"
                msg = f"{what} target {describe_pose(target)}: the controller finds no inverse kinematics solution"
                raise UnreachablePose(msg)
        elif self.path_model is not None:
            version = ".".join(str(v) for v in self.polyscope_version[:2])
            try:
                inverse(self.path_model, target, q_near=self.joints(), joint_limits=DEFAULT_JOINT_LIMITS, name=f"{what} target")
            except UnreachablePose as error:
                msg = f"{error} (the arm model's check: PolyScope {version} has no inverse kinematics for ur-rtde)"
                raise UnreachablePose(msg) from None

    def plan_joint_move(self, F2B_target: ArrayLike, then: Sequence[np.ndarray] = ()) -> np.ndarray:
        """Flange poses along the joint move to ``F2B_target`` on the arm's model (see :meth:`move_joint`).

        Raises:
            UnreachablePose: no ``path_model`` (a joint path cannot be checked without one), the target is
                out of reach or past a limit, or the arm would come too close to itself on the way.
        """
        return self._plan_joint(check_transform(F2B_target, "plan_joint_move F2B_target"), then).flange_poses

    def _plan_joint(self, target: np.ndarray, then: Sequence[np.ndarray] = ()) -> JointPath:
        if self.path_model is None:
            msg = f"move_joint target {describe_pose(target)}: no arm model (path_model) to check a joint path with"
            raise UnreachablePose(msg)
        self._poll_faults(confirm=True)
        q = self.joints()
        if self.reference_joints is None:
            self.reference_joints = q
        return plan_joint_path(self.path_model, q, target, DEFAULT_JOINT_LIMITS, q_near=self.reference_joints, then=then)

    def move_joint(self, F2B_target: ArrayLike, speed_mm_s: float, acc_mm_s2: float,
                   then: Sequence[np.ndarray] = ()) -> URMotionHandle:
        """Start a joint-space move (``moveJ``, asynchronous) to the joints planned on the arm model near
        :attr:`reference_joints` (the configuration at the first joint move; with ``then``, the nearest from
        which the arm can go on straight through those poses), refined by the controller's
        own inverse kinematics on PolyScope >= 5.10 / 3.15, the leading joint's speed chosen so that the
        flange stays within
        ``speed_mm_s`` / ``acc_mm_s2``; returns at once with a handle. Raises like :meth:`move_linear`."""
        target = self._begin_move("move_joint", F2B_target, speed_mm_s, acc_mm_s2)
        path = self._plan_joint(target, then)
        rate, rate_acc = path.rates(speed_mm_s, acc_mm_s2)
        span = path.span_rad
        if span <= 0 or not math.isfinite(rate):
            rate, rate_acc, span = 1.0, 1.0, 0.0
        joint_speed, joint_acc = rate * span, rate_acc * span
        speed, acc = max(joint_speed, 1e-3), max(joint_acc, 1e-3)
        q_end = [float(v) for v in path.q_end]
        if self.controller_reach:
            # The controller's own inverse kinematics (its calibrated model) near the planned joints: it
            # lands where it reports the target; the path checked above is the nominal model's.
            pose = transform_to_tcp_pose(target @ self.TCP2F)
            q_end = [float(v) for v in self._call(lambda: self._control.getInverseKinematics(pose, q_end), "getInverseKinematics")]
            if np.max(np.abs(np.asarray(q_end) - path.q_end)) > 0.1:
                msg = f"move_joint target {describe_pose(target)}: the controller's inverse kinematics is not the planned configuration"
                raise UnreachablePose(msg)
        accepted = self._call(lambda: self._control.moveJ(q_end, speed, acc, True), "moveJ")
        if not accepted:
            self._poll_faults(confirm=True)
            self._fault_now(ArmFault(f"the controller at {self.host} refused moveJ to {describe_pose(target)}"))
        expected = trapezoid_time(1.0, rate, rate_acc) if span > 0 else 0.0
        started = self._clock.now()
        deadline = started + expected * self.motion_timeout_factor + self.motion_timeout_margin_s
        self._active = URMotionHandle(self, target, started, deadline, expected, max(joint_acc, 0.1), joint=True)
        return self._active

    def stop(self) -> None:
        """Stop any motion (``stopL`` at the last move's deceleration, asynchronous)."""
        if self._clients is None:
            return
        handle = self._active
        if handle is not None and not handle.done():
            handle.cancel()
        else:
            self._send_stop(self.max_acc_mm_s2 / M_TO_MM)

    # --- force mode (skills.robot.arm.ForceArm) ----------------------------------------------------
    def force_mode(self, task_frame_B: ArrayLike, selection: Sequence[int], wrench: Sequence[float],
                   limits: Sequence[float]) -> None:
        """``forceMode`` (type 2: the task frame as given) with the task frame in the base (mm), the wrench
        (N, N m) and the compliant axes' speed limits (mm/s, rad/s). Raises ArmFault."""
        self._poll_faults(confirm=True)
        pose = transform_to_tcp_pose(check_transform(task_frame_B, "force_mode task_frame"))
        speeds = [float(v) / M_TO_MM for v in list(limits)[:3]] + [float(v) for v in list(limits)[3:]]
        self._call(lambda: self._control.forceMode(pose, [int(v) for v in selection], [float(v) for v in wrench], 2, speeds),
                   "forceMode")

    def force_mode_stop(self) -> None:
        """``forceModeStop``."""
        self._call(lambda: self._control.forceModeStop(), "forceModeStop")

    def speed_linear(self, velocity: Sequence[float], acc_mm_s2: float) -> None:
        """``speedL`` (mm/s and rad/s in the base), until changed or ``speed_stop()``."""
        self._poll_faults(confirm=True)
        xd = [float(v) / M_TO_MM for v in list(velocity)[:3]] + [float(v) for v in list(velocity)[3:]]
        self._call(lambda: self._control.speedL(xd, float(acc_mm_s2) / M_TO_MM, 0.0), "speedL")

    def speed_stop(self) -> None:
        """``speedStop``."""
        self._call(lambda: self._control.speedStop(self.max_acc_mm_s2 / M_TO_MM), "speedStop")

    def zero_ft_sensor(self) -> None:
        """``zeroFtSensor``."""
        self._call(lambda: self._control.zeroFtSensor(), "zeroFtSensor")

    def tcp_force(self) -> np.ndarray:
        """RTDE ``actual_TCP_force`` (6,): N, then N m. Raises StreamLost when the data is stale."""
        self._poll_faults(stream_only=True)
        return np.asarray(self._receive.getActualTCPForce(), dtype=np.float64)

    def F2B(self) -> np.ndarray:
        """The flange pose the controller reports (mm). Raises StreamLost when the data is stale."""
        self._poll_faults(stream_only=True)
        return self._last_F2B()

    def is_moving(self) -> bool:
        """True while a move is under way."""
        return self._active is not None and not self._active.done()

    # --- beyond the protocol ---------------------------------------------------------------------
    @property
    def fault(self) -> ArmFault | None:
        """The fault that stopped the arm, or None."""
        return self._fault

    def cell_status(self) -> ArmStatus:
        """The controller's state for a cell check, read without moving anything or uploading a program
        (works whether or not this arm is connected).

        Robot and safety mode, power, program state, speed slider and payload come from ur-rtde's
        receive interface, version, model, remote control and the loaded program from its dashboard
        client (both in a client process of their own, closed again); the active TCP from the RTDE
        output ``tcp_offset`` on a bare connection (the receive interface has no getter for it).
        What the controller's version does not report is None, with a note.

        Raises:
            ControllerUnreachable: nothing answers at the address, or no data arrives.
        """
        host = self.host
        rtde_version, outputs = read_outputs(host, ("tcp_offset",), self.connect_timeout_s)
        try:
            clients = RTDEClients(host)
        except ClientGone as error:
            msg = f"the ur-rtde client process for {host} did not start: {error}"
            raise ControllerUnreachable(msg) from None
        try:
            try:
                clients.call("host", "connect_receive", host, timeout_s=self.connect_timeout_s + 5.0)
                receive = clients.call("host", "status", timeout_s=self.command_timeout_s)
            except (ClientError, ClientGone) as error:
                msg = f"RTDE receive interface to {host} failed: {_reason(error)}"
                raise ControllerUnreachable(msg) from None
            if not receive["connected"] or receive["robot_mode"] is None:
                msg = f"the RTDE receive interface to {host} connected, but no data package arrived"
                raise ControllerUnreachable(msg)
            dashboard = _dashboard_status(clients, host, tuple(rtde_version), self.connect_timeout_s, self.command_timeout_s)
        finally:
            clients.close(timeout_s=self.command_timeout_s + 1.0)
        version = dashboard.pop("version")
        notes = list(dashboard.pop("notes"))
        for name, reason in receive["missing"].items():
            notes.append(f"{name}: not reported by this controller ({reason})")
        tcp = outputs.get("tcp_offset")
        if tcp is None:
            notes.append("tcp_offset: not reported by this controller (RTDE output unknown to it)")
        cog = receive["payload_cog"]
        return ArmStatus(
            backend="ur-rtde",
            address=host,
            controller_version=".".join(str(v) for v in version),
            robot_mode=ROBOT_MODES.get(int(receive["robot_mode"]), str(receive["robot_mode"])),
            safety_mode=SAFETY_MODES.get(int(receive["safety_mode"]), str(receive["safety_mode"])),
            powered=bool(int(receive["robot_status"]) & ROBOT_POWER_ON),
            runtime_state=RUNTIME_STATES.get(int(receive["runtime_state"]), str(receive["runtime_state"])),
            speed_slider=None if receive["target_speed_fraction"] is None else float(receive["target_speed_fraction"]),
            payload_kg=None if receive["payload"] is None else float(receive["payload"]),
            payload_cog_mm=None if cog is None else tuple(float(v) * M_TO_MM for v in cog),
            tcp_offset_mm=None if tcp is None else tuple(float(v) * M_TO_MM for v in tcp[:3]),
            tcp_rotation_deg=None if tcp is None else tuple(math.degrees(float(v)) for v in tcp[3:]),
            notes=tuple(notes),
            **dashboard,
        )

    def check(self) -> None:
        """Raise the current fault, if any (polls the controller state)."""
        self._poll_faults(confirm=True)

    def timestamp(self) -> float:
        """The controller time (s) of the last data package received (no fault check: works when faulted)."""
        if self._receive is None:
            msg = f"not connected to {self.host}"
            raise StreamLost(msg)
        return float(self._receive.getTimestamp())

    def joints(self) -> np.ndarray:
        """Actual joint angles (rad), shape (6,)."""
        self._poll_faults(stream_only=True)
        return np.asarray(self._receive.getActualQ(), dtype=np.float64)

    def publishes_simulated_truth(self) -> bool:
        """Whether the controller is the controller simulator publishing the true flange pose: its
        marker in output_int_register_12 and a pose in registers 12-17 within 50 mm of the reported one."""
        self._poll_faults(stream_only=True)
        if int(self._receive.getOutputIntRegister(TRUTH_MARKER_REGISTER)) != TRUTH_MARKER:
            return False
        return bool(np.linalg.norm(self.simulated_true_F2B()[:3, 3] - self.F2B()[:3, 3]) < 50.0)

    def simulated_true_F2B(self) -> np.ndarray:
        """Evaluation only, on the controller simulator: the true flange pose it publishes in
        output double registers 12-17 (m, rotation vector)."""
        self._poll_faults(stream_only=True)
        return tcp_pose_to_transform([self._receive.getOutputDoubleRegister(12 + k) for k in range(6)])

    def reset(self) -> None:
        """The operator's reset after fixing the cause: unlock a protective stop, power on, re-upload the
        control script, re-apply TCP and payload, and clear the fault.

        Raises:
            EmergencyStop: the e-stop is still engaged (release it first).
            ArmFault: a step failed (with the controller's answer).
        """
        if self._control is None or self._receive is None or isinstance(self._fault, StreamLost):
            self.close()
            self._fault = None
            self.connect()
            return
        # Read a package newer than this call, so the operator's last action is seen.
        timestamp = float(self._receive.getTimestamp())
        self._wait(lambda: float(self._receive.getTimestamp()) != timestamp, max(self.stream_timeout_s, 0.1), "fresh RTDE data", StreamLost)
        bits = int(self._receive.getSafetyStatusBits())
        if bits & (SAFETY_EMERGENCY_STOP | SAFETY_SYSTEM_EMERGENCY_STOP | SAFETY_ROBOT_EMERGENCY_STOP):
            msg = f"reset: the emergency stop on {self.host} is still engaged; release it, then reset again"
            raise EmergencyStop(msg)
        dashboard = _Remote(self, "dashboard")
        try:
            self._clients.call("host", "connect_dashboard", self.host, timeout_s=self.connect_timeout_s + 2.0)
            if bits & SAFETY_PROTECTIVE_STOP:
                try:
                    dashboard.unlockProtectiveStop()
                except ArmFault:
                    raise
                except RuntimeError as error:
                    msg = (f"reset on {self.host}: the protective stop cannot be unlocked yet ({_reason(error)}); "
                           "a UR controller refuses for 5 s after it occurred: inspect the cause, then reset again")
                    raise ProtectiveStop(msg) from None
            dashboard.closeSafetyPopup()
            mode = lambda: int(self._receive.getRobotMode())  # noqa: E731
            if mode() != ROBOT_MODE_RUNNING:
                if mode() in (int(RobotMode.POWER_OFF), int(RobotMode.BOOTING), int(RobotMode.POWER_ON)):
                    dashboard.powerOn()
                    self._wait(lambda: mode() == int(RobotMode.IDLE), self.power_on_timeout_s, "the arm to power on (robot mode IDLE)")
                dashboard.brakeRelease()
                self._wait(lambda: mode() == ROBOT_MODE_RUNNING, self.power_on_timeout_s, "the brakes to release (robot mode RUNNING)")
        except ArmFault:
            raise
        except RuntimeError as error:
            msg = f"reset on {self.host}: the dashboard refused: {_reason(error)}"
            raise ArmFault(msg) from None
        finally:
            try:
                self._clients.call("host", "disconnect_dashboard", timeout_s=self.command_timeout_s)
            except (ClientError, ClientGone):
                pass
        stopped = SAFETY_PROTECTIVE_STOP | SAFETY_SAFEGUARD_STOP
        self._wait(lambda: not int(self._receive.getSafetyStatusBits()) & stopped, 2.0, "the protective stop to clear")
        if not self._program_running():
            self._call(lambda: self._control.reuploadScript(), "reuploadScript")
            self._wait(self._script_ready, 5.0, "the control script to run after re-upload")
        self._fault = None
        self._active = None
        self._script_down_since = None
        self._note_timestamp(force=True)
        self._apply_tool()

    # --- internals -------------------------------------------------------------------------------
    def _call(self, function: Callable[[], T], name: str) -> T:
        """Run a control call (in the client process, with its timeout); a failure explains itself."""
        if self._clients is None:
            msg = f"{name}: not connected to {self.host}; call connect() or reset()"
            raise StreamLost(msg)
        try:
            return function()
        except ArmFault:
            raise
        except RuntimeError as error:
            self._poll_faults(confirm=True)  # a stopped script or a safety stop explains it better
            msg = f"{name} on {self.host} failed: {_reason(error)}"
            raise ArmFault(msg) from None

    def _remote(self, target: str, method: str, args: tuple[Any, ...]) -> Any:
        """One call into the client process; a process that does not answer is a lost connection."""
        if self._clients is None:
            msg = f"not connected to {self.host}; call connect() or reset()"
            raise StreamLost(msg)
        try:
            return self._clients.call(target, method, *args, timeout_s=self.command_timeout_s)
        except ClientGone as error:
            fault = StreamLost(f"the controller at {self.host} did not complete {method}: {error}")
            self._fault = self._fault or fault
            raise self._fault from None

    def _send_stop(self, deceleration_m_s2: float, joint: bool = False) -> None:
        """Post ``stopL`` (``stopJ`` for a joint move, deceleration in rad/s^2) without waiting for it
        (its completion shows in the async status)."""
        if self._clients is not None:
            try:
                self._clients.post("control", "stopJ" if joint else "stopL", deceleration_m_s2, True)
            except ClientGone:
                pass

    def _trajectory_rate(self) -> float:
        """How fast trajectory time passes per wall second: the controller's speed scaling (the
        slider, and any reduction it applies), none while the program is paused. Never below 1 %
        while playing (UR's lowest slider setting), so a stalled move still times out."""
        if int(self._receive.getRuntimeState()) == int(RuntimeState.PAUSED):
            return 0.0
        return min(1.0, max(0.01, float(self._receive.getSpeedScaling())))

    def _async_running(self) -> bool:
        return bool(self._remote("host", "async_running", ()))

    def _program_running(self) -> bool:
        # From the receive stream, the one the runtime state, the safety bits and the timestamp come from:
        # the control interface's own stream may lag it, and after a pause and play it could still say
        # "not running" in a package older than the receive one that says PLAYING (a false fault, seen
        # with a suite beside another).
        return bool(int(self._receive.getRobotStatus()) & ROBOT_PROGRAM_RUNNING)

    def _script_ready(self) -> bool:
        """After an upload: the program runs by both streams. The control interface takes commands once its
        own stream says so; the receive stream alone can say it sooner (a first command then failed)."""
        return self._program_running() and bool(int(self._control.getRobotStatus()) & ROBOT_PROGRAM_RUNNING)

    def _last_F2B(self) -> np.ndarray:
        if self._receive is None:
            msg = f"not connected to {self.host}"
            raise StreamLost(msg)
        self._last_pose = tcp_pose_to_transform(self._receive.getActualTCPPose()) @ invert(self.TCP2F)
        return self._last_pose

    def _note_timestamp(self, force: bool = False) -> float:
        timestamp = float(self._receive.getTimestamp())
        now = self._clock.now()
        if force or timestamp != self._last_timestamp:
            self._last_timestamp = timestamp
            self._last_timestamp_change = now
        return now - self._last_timestamp_change

    def _poll_faults(self, stream_only: bool = False, confirm: bool = False) -> None:
        """Raise the stored fault, or detect a new one from the streamed state.

        Args:
            stream_only: check only that data still arrives (for pose reads).
            confirm: settle an unconfirmed "script not running" now (waits for one package, a few ms)
                instead of on a later poll; used before commanding motion.
        """
        if self._fault is not None:
            raise self._fault
        if self._receive is None or self._control is None:
            msg = f"not connected to {self.host}; call connect() or reset()"
            raise StreamLost(msg)
        if not self._receive.isConnected():
            self._fault_now(StreamLost(f"the RTDE connection to {self.host} is lost (the receive interface disconnected)"))
        stale = self._note_timestamp()
        if stale > self.stream_timeout_s:
            self._fault_now(
                StreamLost(
                    f"no new RTDE data from {self.host} for {stale:.2f} s (controller timestamp stuck at "
                    f"{self._last_timestamp:.3f} s): the data stream dropped"
                )
            )
        if stream_only:
            return
        self._raise_for_state(*self._safety_then_mode())
        if self._program_running():
            self._script_down_since = None
            return
        # The control and receive interfaces are separate streams: before blaming the script, look at the
        # safety bits of a receive package at least as new as the one that showed it stopped (a protective
        # stop pauses the script, and that package may not have arrived yet).
        if int(self._receive.getRuntimeState()) == int(RuntimeState.PAUSED) and not confirm:
            return  # paused on the pendant or dashboard: a move waits (its deadline holds) until play
        timestamp = float(self._receive.getTimestamp())
        if self._script_down_since is None:
            self._script_down_since = timestamp
        if timestamp <= self._script_down_since:
            if not confirm:
                return
            newer = lambda: float(self._receive.getTimestamp()) > timestamp  # noqa: E731
            self._wait(newer, max(self.stream_timeout_s, 0.05), "fresh RTDE data", StreamLost)
            self._poll_faults(stream_only=True)
        runtime = RUNTIME_STATES.get(int(self._receive.getRuntimeState()), "unknown")
        # Each getter reads the newest packet: bits read now are at least as new as that runtime state, so
        # a protective stop (which pauses the program) is reported as such, not as a pause (seen in CI).
        self._raise_for_state(*self._safety_then_mode())
        if runtime == "PAUSED":
            msg = f"the program on {self.host} is paused (pendant or dashboard): press play, then command motion again"
            raise ControlScriptNotRunning(msg)
        self._fault_now(
            ControlScriptNotRunning(
                f"the ur-rtde control script is not running on {self.host} (runtime state {runtime}): it was stopped "
                "(dashboard, pendant, a runtime error such as an unreachable path) or another client took the controller"
            )
        )

    def _safety_then_mode(self) -> tuple[int, int]:
        """The safety bits and the robot mode, the mode read first: each getter reads the newest RTDE
        packet, so reading the bits first could pair an older packet's bits with a newer mode (an
        e-stop's POWER_OFF without its e-stop bit, reported as 'not running' instead of the e-stop)."""
        mode = int(self._receive.getRobotMode())
        return int(self._receive.getSafetyStatusBits()), mode

    def _raise_for_state(self, safety_bits: int, robot_mode: int, prefix: str = "") -> None:
        if safety_bits & (SAFETY_EMERGENCY_STOP | SAFETY_SYSTEM_EMERGENCY_STOP | SAFETY_ROBOT_EMERGENCY_STOP):
            self._fault_now(EmergencyStop(f"{prefix}emergency stop engaged on {self.host} (safety status bits 0x{safety_bits:03x})"))
        if safety_bits & SAFETY_PROTECTIVE_STOP:
            self._fault_now(
                ProtectiveStop(
                    f"{prefix}protective stop on {self.host} (safety status bits 0x{safety_bits:03x}); "
                    "inspect the cause, then reset()"
                )
            )
        if safety_bits & SAFETY_SAFEGUARD_STOP:
            self._fault_now(ProtectiveStop(f"{prefix}safeguard stop on {self.host} (safety status bits 0x{safety_bits:03x})"))
        if safety_bits & (SAFETY_VIOLATION | SAFETY_FAULT):
            self._fault_now(ArmFault(f"{prefix}safety violation or fault on {self.host} (safety status bits 0x{safety_bits:03x})"))
        if robot_mode != ROBOT_MODE_RUNNING:
            mode = ROBOT_MODES.get(robot_mode, str(robot_mode))
            self._fault_now(
                ArmFault(f"{prefix}the robot at {self.host} is not running (robot mode {mode}): power it on and release the brakes")
            )

    def _fault_now(self, fault: ArmFault) -> None:
        """Record the first fault, stop motion best-effort, and raise it."""
        if self._fault is None:
            self._fault = fault
            if not isinstance(fault, (StreamLost, EmergencyStop)) and self._clients is not None:
                self._send_stop(self.max_acc_mm_s2 / M_TO_MM)
        raise self._fault

    def _wait(self, predicate: Callable[[], bool], timeout_s: float, what: str, error: type[ArmFault] = ArmFault) -> None:
        """Wait (sleeping, bounded) for a condition: used by reset(), an operator action, and to settle
        a state reading that needs one more data package (a few ms)."""
        import time

        deadline = self._clock.now() + timeout_s
        while not predicate():
            if self._clock.now() > deadline:
                msg = f"{self.host}: timed out after {timeout_s:.2f} s waiting for {what}"
                raise error(msg)
            time.sleep(0.001)


def _dashboard_status(clients: RTDEClients, host: str, rtde_version: tuple[int, ...], connect_timeout_s: float,
                      command_timeout_s: float) -> dict[str, Any]:
    """PolyScope version, model, serial number, remote control and loaded program from the dashboard
    (each None, with a note, where this version or a refusal leaves it unknown)."""
    status: dict[str, Any] = {"version": rtde_version, "robot_model": None, "serial_number": None, "remote_control": None,
                              "loaded_program": None, "notes": []}
    try:
        clients.call("host", "connect_dashboard", host, timeout_s=connect_timeout_s + 2.0)
    except (ClientError, ClientGone) as error:
        status["notes"].append(f"no dashboard server answers at {host}:29999 ({_reason(error)})")
        return status

    def ask(method: str) -> str | None:
        try:
            return str(clients.call("dashboard", method, timeout_s=command_timeout_s)).strip()
        except (ClientError, ClientGone) as error:
            status["notes"].append(f"dashboard {method}: {_reason(error)}")
            return None

    version = parse_polyscope_version(ask("polyscopeVersion") or "")
    if version is not None:
        status["version"] = version
    version = status["version"]
    status["robot_model"] = ask("getRobotModel")
    if version[0] >= 5 and tuple(version[:2]) >= DASHBOARD_REMOTE_CONTROL_SINCE:
        status["serial_number"] = ask("getSerialNumber")
        remote = ask("isInRemoteControl")
        status["remote_control"] = None if remote is None else remote.lower() == "true"
    elif version[0] >= 5:
        status["notes"].append(f"remote control: PolyScope {version[0]}.{version[1]} does not report it (dashboard from 5.6)")
    else:
        status["notes"].append("remote control: a CB3 controller has no remote control mode")
    program = ask("getLoadedProgram")
    if program is not None and not program.lower().startswith("no program"):
        status["loaded_program"] = program.split(":", 1)[1].strip() if program.lower().startswith("loaded program") else program
    try:
        clients.call("host", "disconnect_dashboard", timeout_s=command_timeout_s)
    except (ClientError, ClientGone):
        pass
    return status


class _Remote:
    """``remote.getX(...)``: a ur-rtde client's method called in the arm's client process."""

    def __init__(self, arm: URRTDEArm, target: str) -> None:
        self._arm = arm
        self._target = target

    def __getattr__(self, method: str) -> Callable[..., Any]:
        return lambda *args: self._arm._remote(self._target, method, args)


def _reason(error: BaseException) -> str:
    """The ur-rtde message of an error raised in the client process (without the type name)."""
    text = str(error)
    return text.split(": ", 1)[1] if text.startswith("RuntimeError: ") else text


def _angle(A2B: np.ndarray) -> float:
    return float(np.linalg.norm(Rotation.from_matrix(A2B[:3, :3]).as_rotvec()))
