"""The ur-rtde clients in a child process of their own, spoken to over a pipe.

Why a process: ur-rtde 1.6.5's clients cannot be let go once the controller has closed their sockets.
``disconnect()`` writes to the dead socket and raises, the destructor calls it again and the exception
escapes a noexcept destructor (std::terminate, exit 134); and the control client's receive thread
reconnects by itself when its socket ends, racing any ``disconnect()`` or ``reconnect()`` made
meanwhile (a segfault, exit 139). Reproduced in most runs with the controller simulator closing the
RTDE sockets (tests/test_ur_rtde_arm.py, TestDroppedConnection). In a child, a lost connection is
ended by killing the child: no destructor, no racing thread survives it, and the controller sees
every socket close (so it frees the input registers a self-reconnected client held). A C++ call that
blocks (ur-rtde holds the GIL while it waits) blocks only the child; the parent's wait times out.

Requests are ``(id, target, method, args)``; ``target`` is ``control``, ``receive`` or ``dashboard``
(created by ``connect_*`` methods), or ``host`` for the helpers of :class:`_Host`. Replies are
``(id, "ok", value)`` or ``(id, "error", "Type: message")``. A request posted without waiting has its
reply skipped when it arrives.
"""

from __future__ import annotations

import itertools
import os
import subprocess
import sys
import threading
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any


class ClientError(RuntimeError):
    """A ur-rtde call raised in the child (the message is the child's ``Type: message``)."""


class ClientGone(RuntimeError):
    """The child did not answer in time or exited: the clients are lost."""


class RTDEClients:
    """A child process holding ur-rtde's control, receive and dashboard clients for one host."""

    def __init__(self, host: str, start_timeout_s: float = 20.0) -> None:
        self.host = host
        root = str(Path(__file__).resolve().parents[2])  # this checkout's skills, whatever sys.path says
        env = {**os.environ, "PYTHONPATH": os.pathsep.join([root, *filter(None, [os.environ.get("PYTHONPATH")])])}
        parent_read, child_write = os.pipe()
        child_read, parent_write = os.pipe()
        self._process = subprocess.Popen(
            [sys.executable, "-m", "skills.robot.ur_rtde_client", str(child_read), str(child_write)],
            pass_fds=(child_read, child_write),
            stdin=subprocess.DEVNULL,
            env=env,
        )
        os.close(child_read)
        os.close(child_write)
        self._to_child = Connection(parent_write, readable=False)
        self._from_child = Connection(parent_read, writable=False)
        self._ids = itertools.count(1)
        self._lock = threading.Lock()
        self.call("host", "ping", timeout_s=start_timeout_s)

    def call(self, target: str, method: str, *args: Any, timeout_s: float = 2.0) -> Any:
        """Run ``target.method(*args)`` in the child and return its value.

        Raises:
            ClientError: the call raised there.
            ClientGone: no answer within ``timeout_s`` (the child is then killed) or the child exited.
        """
        with self._lock:
            request = self._post(target, method, args)
            while True:
                try:
                    if not self._from_child.poll(timeout_s):
                        self.kill()
                        msg = f"{target}.{method} got no answer within {timeout_s:.1f} s"
                        raise ClientGone(msg)
                    reply_id, status, value = self._from_child.recv()
                except (EOFError, OSError) as error:
                    self.kill()
                    msg = f"the ur-rtde client process for {self.host} exited ({error or 'end of pipe'})"
                    raise ClientGone(msg) from None
                if reply_id != request:
                    continue  # the late answer of a request posted without waiting
                if status == "ok":
                    return value
                raise ClientError(value)

    def post(self, target: str, method: str, *args: Any) -> None:
        """Send a request without waiting for its answer (a stop while polling a move)."""
        with self._lock:
            self._post(target, method, args)

    def _post(self, target: str, method: str, args: tuple[Any, ...]) -> int:
        request = next(self._ids)
        try:
            self._to_child.send((request, target, method, args))
        except OSError as error:
            self.kill()
            msg = f"the ur-rtde client process for {self.host} is gone ({error})"
            raise ClientGone(msg) from None
        return request

    @property
    def alive(self) -> bool:
        return self._process.poll() is None

    def close(self, timeout_s: float = 3.0) -> None:
        """Disconnect the clients in the child (when their connection is alive) and let it exit."""
        if self.alive:
            try:
                self.call("host", "shutdown", timeout_s=timeout_s)
            except (ClientGone, ClientError):
                pass
        self.kill()

    def kill(self) -> None:
        """End the child at once (no disconnect: a lost connection cannot be disconnected safely)."""
        if self._process.poll() is None:
            self._process.kill()
        try:
            self._process.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            pass
        for connection in (self._to_child, self._from_child):
            try:
                connection.close()
            except OSError:
                pass


class _Host:
    """The child's side: the clients and a few compound reads (one round trip each)."""

    def __init__(self) -> None:
        self.control: Any = None
        self.receive: Any = None
        self.dashboard: Any = None

    def ping(self) -> bool:
        return True

    def connect_receive(self, host: str) -> None:
        import rtde_receive

        self.receive = rtde_receive.RTDEReceiveInterface(host)

    def connect_control(self, host: str, flags: int | None = None) -> None:
        import rtde_control

        if flags is None:
            self.control = rtde_control.RTDEControlInterface(host)
        else:
            self.control = rtde_control.RTDEControlInterface(host, -1.0, flags)

    def connect_dashboard(self, host: str) -> None:
        import dashboard_client

        self.dashboard = dashboard_client.DashboardClient(host)
        self.dashboard.connect()

    def disconnect_dashboard(self) -> None:
        board, self.dashboard = self.dashboard, None
        if board is not None:
            board.disconnect()

    def async_running(self) -> bool:
        return bool(self.control.getAsyncOperationProgressEx().isAsyncOperationRunning())

    def state(self) -> dict[str, Any]:
        """What a poll reads, in one answer."""
        receive = self.receive
        return {
            "connected": bool(receive.isConnected()),
            "timestamp": float(receive.getTimestamp()),
            "safety_status_bits": int(receive.getSafetyStatusBits()),
            "robot_mode": int(receive.getRobotMode()),
            "runtime_state": int(receive.getRuntimeState()),
            "speed_scaling": float(receive.getSpeedScaling()),
            "robot_status": int(self.control.getRobotStatus()) if self.control is not None else 0,
        }

    def status(self) -> dict[str, Any]:
        """The receive interface's view of the controller for a cell check, in one answer; a getter the
        client cannot serve on this controller version (payload before 5.9 / 3.14) gives None and why."""
        receive = self.receive
        getters = {
            "connected": receive.isConnected, "timestamp": receive.getTimestamp, "robot_mode": receive.getRobotMode,
            "safety_mode": receive.getSafetyMode, "safety_status_bits": receive.getSafetyStatusBits,
            "runtime_state": receive.getRuntimeState, "robot_status": receive.getRobotStatus,
            "speed_scaling": receive.getSpeedScaling, "target_speed_fraction": receive.getTargetSpeedFraction,
            "payload": receive.getPayload, "payload_cog": receive.getPayloadCog,
        }
        values: dict[str, Any] = {}
        missing: dict[str, str] = {}
        for name, getter in getters.items():
            try:
                value = getter()
            except RuntimeError as error:
                values[name] = None
                missing[name] = str(error)
                continue
            values[name] = [float(v) for v in value] if isinstance(value, (list, tuple)) else value
        values["missing"] = missing
        return values

    def shutdown(self) -> None:
        """Disconnect what is connected (the parent calls this only with a live connection)."""
        for name in ("dashboard", "control", "receive"):
            client = getattr(self, name)
            if client is not None:
                try:
                    client.disconnect()
                except RuntimeError:
                    pass


def _serve(read_fd: int, write_fd: int) -> None:
    requests = Connection(read_fd, writable=False)
    replies = Connection(write_fd, readable=False)
    host = _Host()
    while True:
        try:
            request, target, method, args = requests.recv()
        except (EOFError, OSError):
            os._exit(0)  # the parent went away: no destructors (see the module docstring)
        try:
            owner = host if target == "host" else getattr(host, target)
            if owner is None:
                msg = f"{target} is not connected"
                raise RuntimeError(msg)
            value = getattr(owner, method)(*args)
            if not isinstance(value, (bool, int, float, str, list, tuple, dict, type(None))):
                value = repr(value)
            reply = (request, "ok", value)
        except Exception as error:  # handed to the parent
            reply = (request, "error", f"{type(error).__name__}: {error}")
        replies.send(reply)
        if target == "host" and method == "shutdown":
            os._exit(0)


if __name__ == "__main__":
    _serve(int(sys.argv[1]), int(sys.argv[2]))
