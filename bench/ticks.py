"""Executive overhead per tick on the expanded 3-station job tree with trivial RUNNING stand-ins.

    python bench/ticks.py --json FILE [--ticks N] [--repeats R]

Uses ``tasks/line3.yaml`` when it exists (its tree, task table and hooks), else the test job in
``tests/data/trees`` with three stations. Registered leaves are replaced by stand-ins with the same
ports (built-ins stay). Two scenarios: ``start`` (every stand-in RUNNING, the headline figure) and
``deep`` (stand-ins succeed, writing their outputs, except the deepest leaf of the last station,
so each tick walks down through the memory composites and a reactive selector). Measured:
``Runner.tick()`` with a minimal recording hook (path and status of each visited node, in memory:
what a journal needs per tick), the bare ``Runner.tick()``, and py_trees' ``BehaviourTree.tick()``
on the same tree for comparison. Median per tick, best of the repeats.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import py_trees
from py_trees.common import Status

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from executive.trees.runner import Runner, setup_tree  # noqa: E402
from executive.testing import fake_leaf, job_fakes  # noqa: E402
from executive.trees.loader import load_tree  # noqa: E402
from skills.clock import SimClock  # noqa: E402

TARGET_US = 50.0
LINE3 = ROOT / "tasks" / "line3.yaml"


def build_tree(stand_ins=True):
    """The stand-in tree and where it came from."""
    if LINE3.exists():
        from executive.trees.prepare import prepare
        from executive.trees.registry import load_plugins

        load_plugins()
        return prepare(LINE3, stand_ins=stand_ins).tree, str(LINE3.relative_to(ROOT))
    job = ROOT / "tests" / "data" / "trees" / "job.yaml"
    stations = [{"code": "020812"}, {"code": "061015"}, {"code": "030507"}]
    tree = load_tree(job, registry=job_fakes(), parameters={"theta_deg": 0.1, "L_mm": 0.2},
                     context={"stations": stations}, stand_ins=stand_ins)
    return tree, str(job.relative_to(ROOT))


def _succeeding(running: str | None = None):
    """A stand-in factory: fakes that succeed (writing their outputs), except ``running`` which runs."""
    def make(path, cls, params, ports):
        script = (Status.RUNNING,) if path == running else (Status.SUCCESS,)
        return fake_leaf(cls.PARAMS, cls.PORTS, script, name=f"StandIn_{cls.__name__}")(
            path.rsplit("/", 1)[-1], params, ports)

    return make


def deep_stand_ins():
    """Stand-ins for the deep scenario, and the path of the one that runs.

    A dry run with succeeding stand-ins finds the deepest registered leaf the job reaches (the last
    one at that depth, i.e. in the last station); that leaf then stays RUNNING.
    """
    tree, _ = build_tree(_succeeding())
    sim = SimClock()
    setup_tree(tree.root, clock=sim)
    runner = Runner(tree.root, sim, 0.02, collect_visited=True)
    reached: list[str] = []
    while runner.tick() == Status.RUNNING and runner.tick_count < 100_000:
        reached += [n.path for n in runner.visited if not getattr(n, "builtin", True)]
    reached += [n.path for n in runner.visited if not getattr(n, "builtin", True)]
    target = max(reversed(reached), key=lambda path: path.count("/"))
    py_trees.blackboard.Blackboard.clear()
    return _succeeding(target), target


class FrozenClock:
    """Reads a SimClock but never advances it: timeouts cannot fire while ticks are timed."""

    def __init__(self, clock: SimClock) -> None:
        self.now = clock.now

    def advance(self, seconds: float) -> None:
        pass


def warm_up(root, clock: SimClock, ready) -> None:
    """Tick on the sim clock until ``ready()`` (past waits such as settle times)."""
    runner = Runner(root, clock, 0.02)
    for _ in range(100_000):
        runner.tick()
        if ready():
            return
    msg = "warm-up: the tree never reached the timed state"
    raise RuntimeError(msg)


def time_ticks(tick, ticks: int) -> float:
    """Median microseconds of ``tick()`` over ``ticks`` calls (after a short warm-up)."""
    for _ in range(100):
        tick()
    samples = []
    clock = time.perf_counter_ns
    for _ in range(ticks):
        start = clock()
        tick()
        samples.append(clock() - start)
    return statistics.median(samples) / 1000.0


MODES = ("start/recording", "start/bare", "start/py_trees", "deep/recording", "deep/bare", "deep/py_trees")


def measure(ticks: int, repeats: int) -> dict:
    results: dict[str, list[float]] = {mode: [] for mode in MODES}
    nodes = visited = 0
    source = target = ""
    for _ in range(repeats):
        for mode in MODES:
            scenario, how = mode.split("/")
            py_trees.blackboard.Blackboard.clear()
            stand_ins, target = deep_stand_ins() if scenario == "deep" else (True, target)
            tree, source = build_tree(stand_ins)
            nodes = len(tree.nodes)
            sim = SimClock()
            setup_tree(tree.root, clock=sim)
            if scenario == "deep":
                deep_leaf = tree.find(target)
                warm_up(tree.root, sim, lambda leaf=deep_leaf: leaf.status == Status.RUNNING)
            clock = FrozenClock(sim)
            if how == "py_trees":
                behaviour_tree = py_trees.trees.BehaviourTree(tree.root)
                results[mode].append(time_ticks(behaviour_tree.tick, ticks))
            else:
                runner = Runner(tree.root, clock, 0.02, collect_visited=(how == "recording"))
                if how == "recording":
                    record: list = []
                    runner.post_tick.append(
                        lambda r, record=record: record.append([(n.path, n.status) for n in r.visited]))
                results[mode].append(time_ticks(runner.tick, ticks))
                if scenario == "deep" and how == "recording":
                    visited = len(runner.visited)
            if tree.root.status != Status.RUNNING:
                msg = f"{mode}: expected the tree to be RUNNING while timed, found {tree.root.status}"
                raise RuntimeError(msg)
    best = {mode: round(min(values), 2) for mode, values in results.items()}
    return {
        "us_per_tick_median": best["start/recording"],
        "us_per_tick_median_bare": best["start/bare"],
        "py_trees_tree_tick_us_median": best["start/py_trees"],
        "deep_us_per_tick_median": best["deep/recording"],
        "deep_us_per_tick_median_bare": best["deep/bare"],
        "deep_py_trees_tree_tick_us_median": best["deep/py_trees"],
        "deep_running_leaf": target,
        "deep_nodes_visited_per_tick": visited,
        "target_us": TARGET_US,
        "ok": max(best["start/recording"], best["deep/recording"]) <= TARGET_US,
        "nodes": nodes,
        "tree": source,
        "ticks": ticks,
        "repeats": repeats,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", metavar="FILE", help="write the results as JSON")
    parser.add_argument("--ticks", type=int, default=5000)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    result = measure(args.ticks, args.repeats)
    print(f"tree: {result['tree']} ({result['nodes']} nodes), median of {args.ticks} ticks, best of {args.repeats}")
    print("start: every stand-in RUNNING; deep: all succeed but "
          f"{result['deep_running_leaf']} ({result['deep_nodes_visited_per_tick']} nodes visited per tick)")
    print(f"{'configuration':<44}{'start us':>10}{'deep us':>10}")
    for label, key in (("Runner.tick + recording hook", "us_per_tick_median"),
                       ("Runner.tick (bare)", "us_per_tick_median_bare"),
                       ("py_trees BehaviourTree.tick (comparison)", "py_trees_tree_tick_us_median")):
        print(f"{label:<44}{result[key]:>10.2f}{result['deep_' + key]:>10.2f}")
    print(f"target <= {TARGET_US:g} us: {'ok' if result['ok'] else 'MISSED'}")
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
