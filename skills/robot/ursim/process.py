"""Run a :class:`ControllerSimulator` in a child process and drive its fault switches from the parent.

The ur-rtde client keeps Python's GIL while its constructors wait for the controller, so a client and
a simulator written in Python cannot share one process: the simulator would never get to answer. Tests
and tools therefore start the simulator here, in a spawned child, and call its methods over a pipe.
"""

from __future__ import annotations

import multiprocessing
import multiprocessing.connection
import threading
import traceback
from collections.abc import Callable
from typing import Any

from skills.clock import SimClock

ArmFactory = Callable[[SimClock], Any]


class SimulatorError(RuntimeError):
    """The simulator process failed to start or a call into it failed."""


def _child(connection: multiprocessing.connection.Connection, host: str, arm_factory: ArmFactory, options: dict[str, Any]) -> None:
    import logging
    import os

    from skills.robot.ursim.controller import ControllerSimulator

    if os.environ.get("URSIM_LOG"):
        logging.basicConfig(level=os.environ["URSIM_LOG"].upper(), format="ur-sim %(relativeCreated)d %(name)s: %(message)s")

    try:
        clock = SimClock()
        arm = arm_factory(clock)
        simulator = ControllerSimulator(arm, clock, host, **options).start()
    except Exception as error:  # report any start-up failure to the parent, then exit
        connection.send(("error", f"{type(error).__name__}: {error}\n{traceback.format_exc()}"))
        return
    connection.send(("ready", None))
    try:
        while True:
            try:
                request = connection.recv()
            except (EOFError, OSError):
                break  # the parent went away: shut down
            kind, target, name, args, kwargs = request
            if kind == "stop":
                break
            try:
                owner = simulator.arm.arm if target == "arm" else simulator
                attribute = getattr(owner, name)
                result = attribute(*args, **kwargs) if callable(attribute) else attribute
                connection.send(("ok", result))
            except Exception as error:  # the parent re-raises it with the child's traceback
                connection.send(("error", f"{type(error).__name__}: {error}\n{traceback.format_exc()}"))
    finally:
        simulator.stop()
        try:
            connection.send(("stopped", None))
        except OSError:
            pass


class SimulatorProcess:
    """A controller simulator on ``host`` in a child process.

    Args:
        host: the loopback (127.x.y.z) or other address to bind.
        arm_factory: a picklable callable ``(clock) -> arm`` run in the child.
        start_timeout_s: how long to wait for the child to listen.
        **options: keyword arguments for :class:`ControllerSimulator` (speedup, controller_version, ...).
    """

    def __init__(self, host: str, arm_factory: ArmFactory, start_timeout_s: float = 20.0, **options: Any) -> None:
        self.host = host
        self.arm_factory = arm_factory
        self.options = options
        self.start_timeout_s = start_timeout_s
        self._process: multiprocessing.process.BaseProcess | None = None
        self._connection: multiprocessing.connection.Connection | None = None
        self._lock = threading.Lock()

    def start(self) -> SimulatorProcess:
        context = multiprocessing.get_context("spawn")
        parent, child = context.Pipe()
        self._process = context.Process(
            target=_child, args=(child, self.host, self.arm_factory, self.options), name=f"ur-sim-{self.host}", daemon=True
        )
        self._process.start()
        child.close()
        self._connection = parent
        if not parent.poll(self.start_timeout_s):
            self.stop()
            msg = f"ur-sim on {self.host}: the simulator process did not start within {self.start_timeout_s} s"
            raise SimulatorError(msg)
        try:
            status, detail = parent.recv()
        except EOFError:
            status, detail = "error", "the child exited before it was ready (see its stderr)"
        if status != "ready":
            self.stop()
            msg = f"ur-sim on {self.host}: the simulator process failed to start: {detail}"
            raise SimulatorError(msg)
        return self

    def _request(self, target: str, name: str, args: tuple[Any, ...], kwargs: dict[str, Any], timeout_s: float = 10.0) -> Any:
        if self._connection is None:
            msg = f"ur-sim on {self.host}: not started"
            raise SimulatorError(msg)
        with self._lock:
            self._connection.send(("call", target, name, args, kwargs))
            if not self._connection.poll(timeout_s):
                msg = f"ur-sim on {self.host}: no answer to {name}() within {timeout_s} s"
                raise SimulatorError(msg)
            status, result = self._connection.recv()
        if status != "ok":
            msg = f"ur-sim on {self.host}: {name}() failed in the simulator: {result}"
            raise SimulatorError(msg)
        return result

    def call(self, name: str, *args: Any, **kwargs: Any) -> Any:
        """Call a :class:`ControllerSimulator` method (or read an attribute) in the child."""
        return self._request("sim", name, args, kwargs)

    def call_arm(self, name: str, *args: Any, **kwargs: Any) -> Any:
        """Call a method of the simulated arm in the child (e.g. ``true_F2B``)."""
        return self._request("arm", name, args, kwargs)

    # Fault switches and observations, forwarded by name for readability at call sites.
    def protective_stop(self) -> None:
        self.call("protective_stop")

    def emergency_stop(self) -> None:
        self.call("emergency_stop")

    def release_emergency_stop(self) -> None:
        self.call("release_emergency_stop")

    def drop_stream(self, dropped: bool = True) -> None:
        self.call("drop_stream", dropped)

    def close_stream(self, closed: bool = True) -> None:
        self.call("close_stream", closed)

    def stall_motion(self, stalled: bool = True) -> None:
        self.call("stall_motion", stalled)

    def second_client(self, present: bool = True) -> None:
        self.call("second_client", present)

    def clear_faults(self) -> None:
        self.call("clear_faults")

    def wait_for_time(self, time_s: float, timeout_s: float = 30.0) -> None:
        """Wait (polling) until the simulator's clock reads ``time_s`` (simulated seconds)."""
        import time

        deadline = time.monotonic() + timeout_s
        while self.call("snapshot")["timestamp"] < time_s:
            if time.monotonic() > deadline:
                msg = f"ur-sim on {self.host}: simulated time {time_s:.2f} s not reached within {timeout_s} s"
                raise SimulatorError(msg)
            time.sleep(0.02)

    def snapshot(self) -> dict[str, object]:
        return self.call("snapshot")

    def events(self) -> list[tuple[float, str]]:
        return self.call("events")

    def stop(self) -> None:
        """Ask the child to stop; kill it if it does not within 5 s."""
        if self._connection is not None:
            try:
                with self._lock:
                    self._connection.send(("stop", "", "", (), {}))
                    self._connection.poll(5.0)
            except OSError:
                pass
            self._connection.close()
            self._connection = None
        if self._process is not None:
            self._process.join(timeout=5.0)
            if self._process.is_alive():
                self._process.kill()
                self._process.join(timeout=2.0)
            self._process = None

    def __enter__(self) -> SimulatorProcess:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
