"""StatusWatch: following a tree's status changes gives what comparing every node every tick gives."""

from __future__ import annotations

from pathlib import Path

from py_trees.common import Status

from executive.journal.status_watch import StatusWatch
from executive.testing import job_fakes
from executive.trees.loader import load_tree
from executive.trees.runner import Runner, setup_tree
from skills.clock import SimClock

DATA = Path(__file__).parent / "data" / "trees"


def full_scan(nodes, last):
    """The reference: look at every node."""
    changed = []
    for path, node in nodes.items():
        if node.status is not last[path]:
            changed.append((path, last[path], node.status))
            last[path] = node.status
    return changed


def job_tree(stations: int):
    tree = load_tree(DATA / "job.yaml", registry=job_fakes(), parameters={"theta_deg": 0.1, "L_mm": 0.2},
                     context={"stations": [{"code": f"S{k}"} for k in range(stations)]})
    clock = SimClock()
    setup_tree(tree.root, clock=clock)
    return tree, Runner(tree.root, clock, tick_period_s=1 / 32)


def test_same_changes_as_a_full_scan_tick_by_tick_and_on_a_halt():
    """Every tick of a multi-station job, then a halt mid-run: same paths, same order, same statuses."""
    tree, runner = job_tree(4)
    watch = StatusWatch(tree.nodes)
    last = {path: node.status for path, node in tree.nodes.items()}
    seen = 0
    for tick in range(40):
        runner.tick()
        expected = full_scan(tree.nodes, last)
        assert watch.changes() == expected, f"tick {tick + 1}"
        seen += len(expected)
        if tick == 20:
            runner.halt("test")  # stops the RUNNING branch from the root, between ticks
            expected = full_scan(tree.nodes, last)
            assert expected, "the halt changed nothing: the test does not test the halt"
            assert watch.changes() == expected
            break
    assert seen > 10
    assert watch.changes() == []  # nothing touched since


def test_a_tick_looks_only_at_the_nodes_it_touched():
    """On a long line a tick touches a handful of nodes, not the whole tree."""
    tree, runner = job_tree(30)
    watch = StatusWatch(tree.nodes)
    for _ in range(30):
        runner.tick()
        watch.changes()
    runner.tick()
    assert runner.status == Status.RUNNING
    assert 0 < len(watch._touched) < len(tree.nodes) / 10
