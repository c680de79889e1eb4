"""Replay speed, journal size and the journal's cost, on line3 (simulated cell), nominal and with faults.

    python bench/replay.py --json FILE [--repeats R]

For each scenario (the golden runs of tests/replays: nominal, target lost in the fine servo, camera
timeout in the coarse move, a station not found) the job runs on the simulated cell without a journal
and with one, and the journal is replayed (fast-forward through repeated waits, the default, and every
tick). Times are of the ticks only (the runner's loop; the journal's end record included), best of the
repeats. Keys:

- ``replay_speedup``: simulated run with journal / replay, line3 nominal (target >= 50);
- ``journal_bytes_per_tick``: median bytes of a tick line, line3 nominal (target <= 2048);
- ``journal_overhead_pct``: run with journal vs without, line3 nominal (target <= 30).
"""

from __future__ import annotations

import argparse
import json
import logging
import statistics
import sys
import tempfile
import time
from pathlib import Path

import py_trees
import structlog

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from executive.run import job  # noqa: E402
from executive.faults import load_faults  # noqa: E402
from executive.journal import read_journal  # noqa: E402
from executive.trees.prepare import prepare  # noqa: E402
from executive.journal.recording import start_journal  # noqa: E402
from executive.trees.registry import load_plugins  # noqa: E402
from executive.journal.replay import replay_tree  # noqa: E402
from executive.run.replay import JobAdapter  # noqa: E402
from executive.trees.runner import Runner, setup_tree  # noqa: E402
from executive.trees.task import load_task  # noqa: E402

TASK = ROOT / "tasks" / "line3.yaml"
REPLAYS = ROOT / "tests" / "replays"
SCENARIOS = {
    "line3_nominal": None,
    "fine_servo_target_lost": REPLAYS / "fine_servo_target_lost.faults.yaml",
    "coarse_camera_timeout": REPLAYS / "coarse_camera_timeout.faults.yaml",
    "station_not_found": REPLAYS / "station_not_found.faults.yaml",
}
TARGETS = {"replay_speedup": (">=", 50.0), "journal_bytes_per_tick": ("<=", 2048.0), "journal_overhead_pct": ("<=", 30.0)}


def run(faults: Path | None, journal: Path | None) -> tuple[float, int]:
    """One run of line3 on the simulated cell, as run-tree does; returns (wall time of the ticks, ticks)."""
    task = load_task(TASK)
    prepared = prepare(task)
    seed = task.cell.seed or 0
    py_trees.blackboard.Blackboard.storage.clear()
    backends = job.build_backends(prepared, seed)
    root = prepared.tree.root
    runner = Runner(root, backends.values["clock"], task.tick_period_s)
    recording = None
    plan = load_faults(faults) if faults else None
    if journal is not None:
        recording = start_journal(prepared, seed=seed, path=journal, args={"faults": plan and plan.describe()})
        recording.setup_tree(root, **backends.values)
        recording.attach(runner)
    else:
        setup_tree(root, **backends.values)
    if plan is not None:
        plan.attach(runner, prepared.tree, cell=backends.cell, recording=recording)
    started = time.perf_counter()
    runner.run(max_ticks=int(3600 / task.tick_period_s))
    if recording is not None:
        recording.finish(runner)
    return time.perf_counter() - started, runner.tick_count


def replay_time(journal_path: Path, fast_forward: bool) -> tuple[float, bool, int]:
    """Wall time of replaying the ticks (tree rebuilt beforehand, as run-tree --replay does)."""
    journal = read_journal(journal_path)
    adapter = JobAdapter()
    prepared = adapter.prepare(load_task(TASK), journal.header)
    static = adapter.static_backends(prepared, journal.header)
    started = time.perf_counter()
    result = replay_tree(journal, prepared.tree, static, fast_forward=fast_forward)
    return time.perf_counter() - started, result.identical, result.skipped


def measure(name: str, faults: Path | None, repeats: int, directory: Path) -> dict:
    journal = directory / f"{name}.jsonl"
    plain, with_journal, fast, full = [], [], [], []
    ticks = skipped = 0
    identical = True
    for _ in range(repeats):
        plain.append(run(faults, None)[0])
        seconds, ticks = run(faults, journal)
        with_journal.append(seconds)
        seconds, same, skipped = replay_time(journal, True)
        fast.append(seconds)
        identical &= same
        seconds, same, _ = replay_time(journal, False)
        full.append(seconds)
        identical &= same
    lines = journal.read_text().splitlines()
    sizes = [len(line.encode()) + 1 for line in lines[1:] if line.startswith('{"tick"')]
    return {
        "ticks": ticks,
        "run_s": min(plain),
        "run_with_journal_s": min(with_journal),
        "replay_s": min(fast),
        "replay_every_tick_s": min(full),
        "replay_speedup": min(with_journal) / min(fast),
        "replay_speedup_every_tick": min(with_journal) / min(full),
        "ticks_fast_forwarded": skipped,
        "identical": identical,
        "journal_bytes": sum(len(line.encode()) + 1 for line in lines),
        "journal_bytes_per_tick": statistics.median(sizes),
        "journal_bytes_per_tick_max": max(sizes),
        "journal_overhead_pct": 100.0 * (min(with_journal) - min(plain)) / min(plain),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", metavar="FILE", required=True, help="write the figures here")
    parser.add_argument("--repeats", type=int, default=3, help="runs per scenario (best is kept)")
    args = parser.parse_args()
    load_plugins()
    structlog.configure(wrapper_class=structlog.make_filtering_bound_logger(logging.CRITICAL))
    with tempfile.TemporaryDirectory() as directory:
        scenarios = {name: measure(name, faults, args.repeats, Path(directory)) for name, faults in SCENARIOS.items()}
    nominal = scenarios["line3_nominal"]
    document = {key: nominal[key] for key in TARGETS} | {"targets": {k: f"{op} {v:g}" for k, (op, v) in TARGETS.items()},
                                                         "scenarios": scenarios, "repeats": args.repeats}
    header = f"{'scenario':24} {'ticks':>6} {'run s':>7} {'+journal':>9} {'replay s':>9} {'speedup':>8} " \
             f"{'every tick':>11} {'B/tick':>7} {'overhead':>9} identical"
    print(header)
    for name, s in scenarios.items():
        print(f"{name:24} {s['ticks']:6d} {s['run_s']:7.3f} {s['run_with_journal_s']:9.3f} {s['replay_s']:9.4f} "
              f"{s['replay_speedup']:7.0f}x {s['replay_speedup_every_tick']:10.0f}x {s['journal_bytes_per_tick']:7.0f} "
              f"{s['journal_overhead_pct']:8.1f}% {s['identical']}")
    ok = True
    for key, (op, target) in TARGETS.items():
        value = document[key]
        good = value >= target if op == ">=" else value <= target
        ok &= good
        print(f"{key} = {value:.1f} (target {op} {target:g}): {'ok' if good else 'MISSED'}")
    Path(args.json).write_text(json.dumps(document, indent=2) + "\n")
    return 0 if ok and all(s["identical"] for s in scenarios.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
