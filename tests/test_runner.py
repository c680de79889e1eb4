"""The runner: ticks on an injected clock, hooks, timeouts and waits on that clock, halting, Ctrl-C."""

from __future__ import annotations

import os
import signal
import textwrap
from pathlib import Path

import py_trees
import pytest
from py_trees.common import Status

from executive.trees.registry import Registry
from executive.trees.runner import Runner, setup_tree
from executive.testing import fake_leaf, job_fakes
from executive.trees.loader import load_tree, loads_tree
from skills.clock import SimClock

DATA = Path(__file__).parent / "data" / "trees"


def tree_of(text: str, registry: Registry, **options):
    return loads_tree(textwrap.dedent(text), registry=registry, **options)


@pytest.fixture
def registry():
    registry = Registry()
    registry.add("move", fake_leaf(script=(Status.RUNNING,), name="Move"))
    registry.add("boom", type("Boom", (fake_leaf(),), {"update": lambda self: 1 / 0}))
    return registry


def test_runs_the_job_to_success_on_a_sim_clock():
    """The test job with succeeding fakes finishes; the sim clock moved one period per tick."""
    registry = job_fakes()
    tree = load_tree(DATA / "job.yaml", registry=registry, parameters={"theta_deg": 0.1, "L_mm": 0.2},
                     context={"stations": [{"code": "A"}, {"code": "B"}]})
    clock = SimClock()
    setup_tree(tree.root, clock=clock)
    runner = Runner(tree.root, clock, tick_period_s=1 / 32)
    assert runner.run(max_ticks=1000) == Status.SUCCESS
    # station A's settle (0.2 s) starts on tick 1 and ends on tick 8 (t = 7/32 s), where B's starts;
    # B's ends on tick 15 (t = 14/32 s), and the rest of each station finishes within its tick
    assert runner.tick_count == 15
    assert clock.now() == 15 / 32
    assert py_trees.blackboard.Blackboard.get("/station/B/aligned") is True


def test_hooks_see_each_tick_at_its_clock_time(registry):
    """Pre and post hooks run every tick; post hooks see the tick's time before the clock advances."""
    tree = tree_of("format: tree/1\nroot: move\n", registry)
    clock = SimClock()
    runner = Runner(tree.root, clock, tick_period_s=0.5)
    seen = []
    runner.pre_tick.append(lambda r: seen.append(("pre", r.tick_count, r.clock.now())))
    runner.post_tick.append(lambda r: seen.append(("post", r.tick_count, r.clock.now(), r.status)))
    assert runner.run(max_ticks=2) == Status.RUNNING
    assert seen == [("pre", 0, 0.0), ("post", 1, 0.0, Status.RUNNING),
                    ("pre", 1, 0.5), ("post", 2, 0.5, Status.RUNNING)]


def test_timeout_uses_the_injected_clock(registry):
    """A timeout of 1 s at 4 Hz fails on the 5th tick without stepping the child again, and cancels it."""
    tree = tree_of("""
        format: tree/1
        root:
          timeout: limit
          seconds: 1.0
          child: move
        """, registry)
    clock = SimClock()
    setup_tree(tree.root, clock=clock)
    runner = Runner(tree.root, clock, tick_period_s=0.25)
    assert runner.run(max_ticks=100) == Status.FAILURE
    move = tree.find("limit/move")
    assert (runner.tick_count, move.ticks, move.terminated) == (5, 4, [Status.INVALID])
    assert tree.root.feedback_message == "timed out after 1 s"


def test_timeout_needs_a_clock(registry):
    """A timeout set up without a clock backend says so."""
    tree = tree_of("format: tree/1\nroot: {timeout: limit, seconds: 1, child: move}\n", registry)
    with pytest.raises(ValueError, match="limit: timeout needs a 'clock' backend"):
        setup_tree(tree.root)


def test_wait_uses_the_injected_clock(registry):
    """wait 0.5 s at 10 Hz succeeds on the tick where 0.5 s have passed."""
    tree = tree_of("format: tree/1\nroot: {wait: settle, params: {seconds: 0.5}}\n", registry)
    clock = SimClock(start=100.0)
    setup_tree(tree.root, clock=clock)
    runner = Runner(tree.root, clock, tick_period_s=0.125)
    assert runner.run(max_ticks=100) == Status.SUCCESS
    assert runner.tick_count == 5


def test_halt_terminates_the_running_leaf(registry):
    """halt() stops the tree: the RUNNING leaf gets terminate(INVALID) (motion cancelled)."""
    tree = tree_of("""
        format: tree/1
        root:
          sequence: job
          children: [success, move, failure]
        """, registry)
    runner = Runner(tree.root, SimClock(), tick_period_s=0.1)
    runner.run(max_ticks=3)
    move = tree.find("job/move")
    assert move.status == Status.RUNNING and move.terminated == []
    runner.halt("operator")
    assert move.terminated == [Status.INVALID]
    assert (tree.root.status, runner.status, runner.halted, runner.halt_reason) == (
        Status.INVALID, Status.INVALID, True, "operator")


def test_requested_halt_happens_at_the_next_tick_boundary(registry):
    """request_halt() from a hook stops run() before the next tick."""
    tree = tree_of("format: tree/1\nroot: move\n", registry)
    runner = Runner(tree.root, SimClock(), tick_period_s=0.1)
    runner.post_tick.append(lambda r: r.tick_count == 3 and r.request_halt("enough"))
    assert runner.run(max_ticks=100) == Status.INVALID
    assert (runner.tick_count, runner.halt_reason, tree.root.terminated) == (3, "enough", [Status.INVALID])


def test_exception_in_a_tick_halts_then_reraises(registry):
    """A leaf raising mid-tick halts the tree (the running sibling is cancelled) and the error propagates."""
    tree = tree_of("""
        format: tree/1
        root:
          parallel: both
          children: [move, boom]
        """, registry)
    runner = Runner(tree.root, SimClock(), tick_period_s=0.1)
    with pytest.raises(ZeroDivisionError):
        runner.run(max_ticks=5)
    assert tree.find("both/move").terminated == [Status.INVALID]
    assert runner.halt_reason == "exception during tick: ZeroDivisionError"


def test_sigint_requests_a_safe_halt(registry):
    """Ctrl-C (SIGINT) during a run halts at the next tick boundary and restores the old handler."""
    tree = tree_of("format: tree/1\nroot: move\n", registry)
    runner = Runner(tree.root, SimClock(), tick_period_s=0.1)
    runner.post_tick.append(lambda r: r.tick_count == 2 and os.kill(os.getpid(), signal.SIGINT))
    before = signal.getsignal(signal.SIGINT)
    with runner.sigint_halts():
        status = runner.run(max_ticks=100)
    assert (status, runner.tick_count, runner.halt_reason) == (Status.INVALID, 2, "SIGINT")
    assert tree.root.terminated == [Status.INVALID]
    assert signal.getsignal(signal.SIGINT) is before


def test_second_sigint_interrupts(registry):
    """A second Ctrl-C before the tick boundary raises KeyboardInterrupt, and the tree is still halted."""
    tree = tree_of("format: tree/1\nroot: move\n", registry)
    runner = Runner(tree.root, SimClock(), tick_period_s=0.1)

    def twice(r):
        os.kill(os.getpid(), signal.SIGINT)
        os.kill(os.getpid(), signal.SIGINT)

    runner.pre_tick.append(twice)
    with runner.sigint_halts(), pytest.raises(KeyboardInterrupt):
        runner.run(max_ticks=100)
    assert runner.halted


def test_realtime_paces_to_the_wall_clock(registry):
    """realtime=True sleeps the rest of each period (fake wall clock: each tick takes 0.01 s)."""
    tree = tree_of("format: tree/1\nroot: move\n", registry)
    wall = [0.0]
    sleeps = []

    def tick_work(r):
        wall[0] += 0.01

    def sleep(seconds):
        sleeps.append(round(seconds, 9))
        wall[0] += seconds

    runner = Runner(tree.root, SimClock(), 0.1, realtime=True, wall=lambda: wall[0], sleep=sleep)
    runner.pre_tick.append(tick_work)
    runner.run(max_ticks=3)
    assert sleeps == [0.09, 0.09, 0.09]
    assert wall[0] == pytest.approx(0.3)


def test_collect_visited(registry):
    """collect_visited keeps the nodes the last tick visited (a memory sequence skips finished children)."""
    tree = tree_of("format: tree/1\nroot: {sequence: job, children: [success, move]}\n", registry)
    runner = Runner(tree.root, SimClock(), 0.1, collect_visited=True)
    runner.tick()
    assert [n.path for n in runner.visited] == ["job/success", "job/move", "job"]
    runner.tick()
    assert [n.path for n in runner.visited] == ["job/move", "job"]


def test_rejects_bad_tick_period(registry):
    """A zero tick period is refused with what was expected."""
    tree = tree_of("format: tree/1\nroot: move\n", registry)
    with pytest.raises(ValueError, match="expected tick_period_s > 0, found 0"):
        Runner(tree.root, SimClock(), 0)
