"""The gauge backend: a dial gauge with a data output, asked for one reading at a time.

A backend a leaf can poll never blocks: ``request()`` asks for a reading, ``poll()`` returns it once it
has arrived (``None`` until then), ``cancel()`` forgets a request still open. A real gauge's driver
(a serial or USB data cable) offers the same three methods; a barcode reader would too, with a
string for a value.
"""

from __future__ import annotations

from typing import Any, Protocol


class GaugeFault(Exception):
    """The gauge cannot answer (cable unplugged, gauge switched off)."""


class Gauge(Protocol):
    """What ``read_gauge`` needs of a gauge."""

    def request(self) -> None: ...

    def poll(self) -> float | None: ...

    def cancel(self) -> None: ...


class SimulatedGauge:
    """A dial gauge that answers ``latency_s`` after a request, on the run's injected clock.

    Args:
        clock: anything with ``now()`` in seconds (the run's simulated or wall clock).
        value_mm: what the gauge reads.
        latency_s: how long a reading takes to arrive (a data cable's request-to-answer time).
        noise_mm: standard deviation of the reading's noise, drawn from ``rng`` (none without one).
        rng: a seeded ``numpy.random.Generator``: same seed, same readings.
    """

    DECIMALS = 3  # a digital dial gauge shows micrometres

    def __init__(self, clock: Any, value_mm: float, latency_s: float = 0.15, noise_mm: float = 0.002,
                 rng: Any = None) -> None:
        self.clock = clock
        self.value_mm = value_mm
        self.latency_s = latency_s
        self.noise_mm = noise_mm
        self.rng = rng
        self._due: float | None = None

    def request(self) -> None:
        self._due = self.clock.now() + self.latency_s

    def poll(self) -> float | None:
        if self._due is None:
            msg = "poll() without a request()"
            raise GaugeFault(msg)
        if self.clock.now() < self._due:
            return None
        self._due = None
        noise = 0.0 if self.rng is None else float(self.rng.normal(0.0, self.noise_mm))
        return round(self.value_mm + noise, self.DECIMALS)

    def cancel(self) -> None:
        self._due = None
