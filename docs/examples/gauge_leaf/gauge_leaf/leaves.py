"""The ``read_gauge`` leaf: read a dial gauge and write the value to the blackboard.

Like every leaf it never blocks a tick: ``initialise()`` asks the gauge for a reading, ``update()``
polls it once per tick, ``terminate()`` cancels a request still open when the tree moves on.
"""

from __future__ import annotations

from typing import Any

from py_trees.common import Status

from executive.trees.registry import Leaf, Param, Write, register
from gauge_leaf.gauge import GaugeFault, SimulatedGauge


@register("read_gauge")
class ReadGauge(Leaf):
    """Read a dial gauge through the `gauge` backend and write the value (mm) to the blackboard."""

    PARAMS = (
        Param("timeout_s", float, 2.0, "s", "fail when no reading has arrived by then", above=0.0, maximum=60.0),
        Param("minimum_mm", float, 0.0, "mm", "fail on a reading below this", minimum=-100.0, maximum=100.0),
        Param("maximum_mm", float, 10.0, "mm", "fail on a reading above this", minimum=-100.0, maximum=100.0),
        Param("simulated_mm", float, 2.5, "mm", "what the simulated gauge reads (a cell without a gauge backend)",
              minimum=-100.0, maximum=100.0),
    )
    PORTS = (Write("value", "gauge/value_mm", "the reading (mm)"),)
    BACKENDS = ("clock",)

    def setup(self, **backends: Any) -> None:
        super().setup(**backends)
        # A cell (or a test) with a real gauge passes it as the `gauge` backend; otherwise a simulated
        # one on the run's clock, its noise from the run's seeded generator.
        self.gauge = backends.get("gauge") or SimulatedGauge(self.backend("clock"), self.params["simulated_mm"],
                                                             rng=backends.get("rng"))

    def initialise(self) -> None:
        self.deadline = self.backend("clock").now() + self.params["timeout_s"]
        self.gauge.request()

    def update(self) -> Status:
        try:
            reading = self.gauge.poll()
        except GaugeFault as error:
            self.feedback_message = f"gauge fault: {error}"
            return Status.FAILURE
        if reading is None:
            if self.backend("clock").now() >= self.deadline:
                self.feedback_message = f"no reading within {self.params['timeout_s']:g} s"
                return Status.FAILURE
            return Status.RUNNING
        low, high = self.params["minimum_mm"], self.params["maximum_mm"]
        if not low <= reading <= high:
            self.feedback_message = f"reading {reading:.3f} mm outside [{low:g}, {high:g}] mm"
            return Status.FAILURE
        self.write("value", reading)
        self.feedback_message = f"{reading:.3f} mm"
        return Status.SUCCESS

    def terminate(self, new_status: Status) -> None:
        if new_status == Status.INVALID:  # interrupted (a timeout above, a halt): the reading is not wanted
            self.gauge.cancel()
