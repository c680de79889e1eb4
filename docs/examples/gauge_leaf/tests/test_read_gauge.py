"""read_gauge tick by tick, with station-align's testing harness (executive.testing).

Run from the repository root: python -m pytest docs/examples/gauge_leaf/tests
"""

from __future__ import annotations

import py_trees
import pytest
from py_trees.common import Status

import gauge_leaf.leaves  # noqa: F401  (registers read_gauge)
from executive.testing import ExpectationFailed, Harness
from gauge_leaf.gauge import GaugeFault

TREE = """
format: tree/1
root:
  read_gauge: depth
  params: {timeout_s: 0.5, minimum_mm: 2.0, maximum_mm: 3.0}
  ports: {value: "fixture/depth_mm"}
"""


class ScriptedGauge:
    """A gauge whose reading arrives on the n-th poll after a request (never, with ``answer_on=None``)."""

    def __init__(self, value: float, answer_on: int | None = 1, fault: str | None = None) -> None:
        self.value, self.answer_on, self.fault = value, answer_on, fault
        self.requests = self.polls = self.cancels = 0

    def request(self) -> None:
        self.requests += 1
        self.polls = 0

    def poll(self) -> float | None:
        self.polls += 1
        if self.fault:
            raise GaugeFault(self.fault)
        return self.value if self.polls == self.answer_on else None

    def cancel(self) -> None:
        self.cancels += 1


@pytest.fixture(autouse=True)
def _empty_blackboard():
    py_trees.blackboard.Blackboard.clear()
    yield
    py_trees.blackboard.Blackboard.clear()


def harness(gauge: ScriptedGauge, tree: str = TREE) -> Harness:
    return Harness.from_tree(tree, backends={"gauge": gauge}, tick_period_s=0.1)


def test_the_reading_arrives_on_the_third_tick():
    """RUNNING while the gauge has not answered, then SUCCESS with the value on the blackboard."""
    gauge = ScriptedGauge(2.512, answer_on=3)
    h = harness(gauge)
    # tick | t (s) | the gauge      | depth
    #   1  |  0.0  | asked, no value | RUNNING
    #   2  |  0.1  | no value        | RUNNING
    #   3  |  0.2  | 2.512           | SUCCESS, fixture/depth_mm = 2.512
    assert h.tick() == Status.RUNNING
    assert h.tick() == Status.RUNNING
    assert h.blackboard("fixture/depth_mm", default=None) is None
    assert h.tick() == Status.SUCCESS
    h.expect_blackboard("fixture/depth_mm", 2.512)
    assert (gauge.requests, gauge.polls) == (1, 3)


def test_no_answer_within_the_timeout_fails():
    """A gauge that never answers fails the leaf once timeout_s of the run's clock has passed."""
    h = harness(ScriptedGauge(2.5, answer_on=None))
    assert h.tick_until("depth", Status.FAILURE, max_ticks=10) == 6  # t = 0.0 ... 0.5 s
    assert h.node("depth").feedback_message == "no reading within 0.5 s"


@pytest.mark.parametrize(("gauge", "message"), [
    (ScriptedGauge(3.2), "reading 3.200 mm outside [2, 3] mm"),
    (ScriptedGauge(2.5, fault="no answer on the data cable"), "gauge fault: no answer on the data cable"),
])
def test_a_bad_reading_fails_and_says_why(gauge, message):
    """A reading outside [minimum_mm, maximum_mm], or a gauge fault, fails at once with the reason."""
    h = harness(gauge)
    assert h.tick() == Status.FAILURE
    assert h.node("depth").feedback_message == message
    with pytest.raises(ExpectationFailed, match="is not written"):
        h.expect_blackboard("fixture/depth_mm")


def test_an_interrupted_reading_is_cancelled():
    """A timeout above the leaf interrupts it: terminate() cancels the open request."""
    gauge = ScriptedGauge(2.5, answer_on=None)
    h = harness(gauge, """
        format: tree/1
        root:
          timeout: limit
          seconds: 0.25
          child:
            read_gauge: depth
            params: {timeout_s: 5.0}
        """)
    assert h.run(max_ticks=10) == Status.FAILURE
    assert h.status("limit/depth") == Status.INVALID
    assert gauge.cancels == 1
