"""Faults scheduled from the command line: ``KIND@t=SECONDS`` or ``KIND@move=N[+SECONDS]``.

``t=`` counts simulated seconds from the start; ``move=N`` fires when the N-th move has started (plus an
optional delay in simulated seconds, so a fault can land mid-move). Kinds are the simulator's switches,
and ``die``: the controller process exits at once, as if killed.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field

from skills.robot.ursim.controller import ControllerSimulator

KINDS = ("protective_stop", "emergency_stop", "power_off", "drop_stream", "close_stream", "stall_motion", "second_client", "die")
_SPEC = re.compile(r"^(?P<kind>[a-z_-]+)@(?:t=(?P<t>[0-9.]+)|move=(?P<move>[0-9]+)(?:\+(?P<delay>[0-9.]+))?)$")


@dataclass
class ScheduledFault:
    kind: str
    at_time_s: float | None = None
    at_move: int | None = None
    delay_s: float = 0.0
    fired: bool = field(default=False, compare=False)

    def due(self, simulator: ControllerSimulator, start_time: float) -> bool:
        now = simulator.clock.now()
        if self.at_time_s is not None:
            return now - start_time >= self.at_time_s
        assert self.at_move is not None
        return simulator.moves_started >= self.at_move and now - simulator.last_move_time >= self.delay_s

    def fire(self, simulator: ControllerSimulator) -> None:
        self.fired = True
        if self.kind == "die":
            # The controller process dies at once (as if killed): the OS closes every socket.
            os._exit(137)
        if self.kind in ("protective_stop", "emergency_stop", "power_off"):
            getattr(simulator, self.kind)()
        else:
            getattr(simulator, self.kind)(True)


def parse_fault(text: str) -> ScheduledFault:
    """Parse ``KIND@t=SECONDS`` or ``KIND@move=N[+SECONDS]`` (kind with ``_`` or ``-``)."""
    match = _SPEC.match(text.strip())
    kind = match.group("kind").replace("-", "_") if match else ""
    if match is None or kind not in KINDS:
        msg = (
            f"--fault: expected KIND@t=SECONDS or KIND@move=N[+SECONDS] with KIND one of {', '.join(KINDS)}, "
            f"got {text!r}"
        )
        raise ValueError(msg)
    if match.group("t") is not None:
        return ScheduledFault(kind, at_time_s=float(match.group("t")))
    return ScheduledFault(kind, at_move=int(match.group("move")), delay_s=float(match.group("delay") or 0.0))


class FaultSchedule:
    """A controller hook that fires each scheduled fault once, when it is due."""

    def __init__(self, faults: list[ScheduledFault], start_time: float = 0.0) -> None:
        self.faults = faults
        self.start_time = start_time

    def __call__(self, simulator: ControllerSimulator) -> None:
        for fault in self.faults:
            if not fault.fired and fault.due(simulator, self.start_time):
                fault.fire(simulator)
