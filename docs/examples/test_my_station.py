"""Tick-by-tick tests of the timed station of tutorial step 3 (docs/tutorial/4-write-a-test.md).

Run them with ``python -m pytest -q docs/examples/test_my_station.py``. Nothing here writes a file:
the harness keeps its journal in memory.
"""

from __future__ import annotations

import logging

import pytest
import structlog
from py_trees.common import Status

from executive.faults import FaultPlan, camera_loses_target, when_running
from executive.testing import Harness

TASK = "docs/examples/timed/line3_timed.yaml"


@pytest.fixture(autouse=True)
def quiet():
    """The leaves log every move; show only errors."""
    structlog.configure(wrapper_class=structlog.make_filtering_bound_logger(logging.ERROR))
    yield
    structlog.reset_defaults()


def test_the_time_limit_stops_the_line():
    """A station still running after station_seconds fails, and the stations after it never start."""
    # Stand-ins replace every leaf of the job: they stay RUNNING and need no cell. The start poses are
    # written before the first tick, so the job skips the search and goes to the first station.
    h = Harness.from_task(TASK, backends="none", stand_ins=True, blackboard={"start_poses": {}})
    h.tick()
    h.expect("job/search_once/start_poses_known", Status.SUCCESS)
    h.expect("job/timed[020812]/station[020812]/align_or_record_failure/align/to_start", Status.RUNNING)

    # tick   clock     job/timed[020812]   to_start
    # 1      0.00 s    RUNNING             RUNNING
    # 3000   59.98 s   RUNNING             RUNNING
    # 3001   60.00 s   FAILURE             INVALID (cancelled)
    h.tick_until("job/timed[020812]", Status.FAILURE, max_ticks=3100)
    assert h.ticks == 3001
    assert h.clock.now() == pytest.approx(60.02)  # the clock has moved on after the last tick
    h.expect("job/timed[020812]/station[020812]/align_or_record_failure/align/to_start", Status.INVALID)
    h.expect("job", Status.FAILURE)
    h.expect("job/timed[010812]", Status.INVALID)  # never ticked


def test_a_station_aligns_within_its_time_limit():
    """On the simulated cell, station 020812 aligns well inside the default 60 s."""
    h = Harness.from_task(TASK, only=["020812"])
    h.tick_until("job/timed[020812]", Status.SUCCESS, max_ticks=3000)
    h.expect_blackboard("station/020812/aligned", True)
    assert h.clock.now() < 60.0
    fine_moves = [c for c in h.calls("arm.move_linear") if c["n"].endswith("/fine_servo")]
    assert 1 <= len(fine_moves) <= 12  # the servo's max_steps


def test_a_lost_target_is_found_again_after_a_retreat():
    """The local camera loses the target twice in the fine servo: the station retreats and still aligns."""
    plan = FaultPlan([camera_loses_target("local", frames=2, when=when_running("*/timed[020812]/*/fine_servo"))])
    h = Harness.from_task(TASK, only=["020812"], faults=plan)
    h.tick_until("*/timed[020812]/*/recover/retreat", Status.SUCCESS, max_ticks=3000)
    h.expect("job/timed[020812]", Status.RUNNING)  # the retreat is inside the time limit
    h.run()
    h.expect_blackboard("station/020812/aligned", True)
    assert h.expect_called("vision.locate")[-1]["r"]["v"]["found"]
