"""Time bounds for tests that talk to a controller: a hung client must fail a test, never hang CI."""

from __future__ import annotations

import faulthandler
import sys
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import TypeVar

T = TypeVar("T")

#: A control call's bound (``URRTDEArm(command_timeout_s=...)``) against the controller simulator: a real
#: controller answers in milliseconds and the backend's 2 s says it stopped answering, but the simulator
#: shares a 2-core machine with the test suite (and perhaps a second one), where an answer can take seconds.
BUSY_MACHINE_COMMAND_TIMEOUT_S = 10.0


def run_bounded(function: Callable[[], T], timeout_s: float, what: str) -> T:
    """Run ``function`` on a thread and return its result; raise TimeoutError if it outlasts ``timeout_s``.

    The thread is a daemon: if it hangs, the test fails and the process can still exit.
    """
    outcome: dict[str, object] = {}

    def target() -> None:
        try:
            outcome["value"] = function()
        except BaseException as error:  # re-raised in the caller
            outcome["error"] = error

    thread = threading.Thread(target=target, name=f"bounded: {what}", daemon=True)
    thread.start()
    thread.join(timeout_s)
    if thread.is_alive():
        msg = f"{what} did not return within {timeout_s:.1f} s"
        raise TimeoutError(msg)
    if "error" in outcome:
        raise outcome["error"]  # type: ignore[misc]
    return outcome["value"]  # type: ignore[return-value]


@contextmanager
def hang_guard(timeout_s: float) -> Iterator[None]:
    """Last resort when a C++ call keeps the GIL (no Python thread can time it out): after ``timeout_s``
    dump every thread's traceback and exit the process with an error."""
    faulthandler.dump_traceback_later(timeout_s, exit=True, file=sys.stderr)
    try:
        yield
    finally:
        faulthandler.cancel_dump_traceback_later()
