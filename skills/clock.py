"""Injected clocks: skills and leaves read time from one of these, never from ``time.time()``."""

from __future__ import annotations

import time
from typing import Protocol


class Clock(Protocol):
    """What skills need of a clock: the current time in seconds."""

    def now(self) -> float: ...


class SimClock:
    """A simulated clock that only moves when told to; deterministic by construction."""

    def __init__(self, start: float = 0.0) -> None:
        self._now = float(start)

    def now(self) -> float:
        return self._now

    def advance(self, seconds: float) -> None:
        if seconds < 0:
            msg = f"SimClock.advance: expected a non-negative duration, got {seconds}"
            raise ValueError(msg)
        self._now += float(seconds)


class WallClock:
    """Monotonic wall time, for real hardware runs; ``origin_epoch_s``: the wall time (s since the epoch)
    its zero stands for, to set its times beside other logs."""

    def __init__(self) -> None:
        self._origin = time.monotonic()
        self.origin_epoch_s = time.time()

    def now(self) -> float:
        return time.monotonic() - self._origin
