"""Run report and MCAP export cost on the line3 journal (simulated cell, the task's error profile).

    python bench/report.py --json FILE [--repeats R]

Records one line3 run with a journal (its wall time is the anchor: the same work as the re-render the
report does when it has no frames), then, best of the repeats:

- ``report_s``: ``run-tree --report out.html JOURNAL`` (frames re-rendered in simulation), target <= 10 s;
- ``report_mb``: the HTML file's size, target <= 15 MB;
- ``report_after_run_s``: the report when the run kept its frames (no re-render);
- ``mcap_s``, ``mcap_mb``: ``run-tree --export-mcap out.mcap JOURNAL``;
- ``report_vs_run``: report_s / the run's wall time (the anchor, measured side by side).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import sys
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace

import structlog

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from executive.run import job  # noqa: E402
from executive.view.mcap import export_mcap  # noqa: E402
from executive.run.job import record_job  # noqa: E402
from executive.trees.registry import load_plugins  # noqa: E402
from executive.view.html import write_report  # noqa: E402
from executive.trees.task import load_task  # noqa: E402
from skills.vision.snapshots import SnapshotCollector  # noqa: E402

TASK = ROOT / "tasks" / "line3.yaml"
TARGETS = {"report_s": ("<=", 10.0), "report_mb": ("<=", 15.0)}


def timed(function, *args, **kwargs) -> tuple[float, object]:
    started = time.perf_counter()
    with contextlib.redirect_stdout(io.StringIO()):
        value = function(*args, **kwargs)
    return time.perf_counter() - started, value


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", metavar="FILE", required=True)
    parser.add_argument("--repeats", type=int, default=2)
    options = parser.parse_args(argv)
    load_plugins()
    figures: dict[str, float] = {}
    with tempfile.TemporaryDirectory(prefix="bench-report-") as scratch, structlog.testing.capture_logs():
        directory = Path(scratch)
        run_s, run = timed(record_job, TASK, journal=directory / "line3.jsonl", directory=directory)
        journal = run.journal
        report_s, mcap_s, after_s = [], [], []
        for k in range(options.repeats):
            seconds, _ = timed(write_report, journal, directory / f"r{k}.html")
            report_s.append(seconds)
            seconds, _ = timed(export_mcap, journal, directory / f"m{k}.mcap")
            mcap_s.append(seconds)
        collector = SnapshotCollector()  # the run as run-tree --report does it: frames kept as they come
        args = SimpleNamespace(seed=None, only=[], overrides=[], resume=None, faults=None, robot=None, realtime=False,
                               save_frames=None, journal=str(directory / "kept.jsonl"), journal_directory=str(directory))
        with contextlib.redirect_stdout(io.StringIO()):
            kept = job.execute(load_task(TASK), args, frame_sink=collector)
        for k in range(options.repeats):
            seconds, _ = timed(write_report, kept.recording.path, directory / f"a{k}.html", collector)
            after_s.append(seconds)
        figures = {
            "run_s": run_s,
            "report_s": min(report_s),
            "report_mb": (directory / "r0.html").stat().st_size / 1e6,
            "report_after_run_s": min(after_s),
            "mcap_s": min(mcap_s),
            "mcap_mb": (directory / "m0.mcap").stat().st_size / 1e6,
        }
        figures["report_vs_run"] = figures["report_s"] / run_s
    print(f"{'figure':<22}{'value':>10}  target")
    for name, value in figures.items():
        target = TARGETS.get(name)
        verdict = "" if target is None else f"{target[0]} {target[1]:g}  " + (
            "ok" if (value <= target[1] if target[0] == "<=" else value >= target[1]) else "MISSED")
        print(f"{name:<22}{value:>10.2f}  {verdict}")
    Path(options.json).write_text(json.dumps(figures, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
