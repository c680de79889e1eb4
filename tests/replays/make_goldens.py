"""Record the golden journals replayed by tests/test_replay.py (run it again when a change of the job's
behaviour is meant): line3 on the simulated cell, nominal and with the faults of the *.faults.yaml here.

    python tests/replays/make_goldens.py
"""

from __future__ import annotations

import gzip
import logging
import sys
from pathlib import Path

import structlog

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent.parent
sys.path.insert(0, str(ROOT))

from executive.run.job import record_job  # noqa: E402
from executive.trees.registry import load_plugins  # noqa: E402

SCENARIOS = {
    "line3_nominal": None,
    "fine_servo_target_lost": HERE / "fine_servo_target_lost.faults.yaml",
    "coarse_camera_timeout": HERE / "coarse_camera_timeout.faults.yaml",
    "station_not_found": HERE / "station_not_found.faults.yaml",
}


def main() -> None:
    load_plugins()
    structlog.configure(wrapper_class=structlog.make_filtering_bound_logger(logging.ERROR))
    for name, faults in SCENARIOS.items():
        plain = HERE / f"{name}.jsonl"
        run = record_job(ROOT / "tasks" / "line3.yaml", journal=plain, faults=faults)
        packed = HERE / f"{name}.jsonl.gz"
        # mtime=0: the same journal gives the same bytes
        packed.write_bytes(gzip.compress(plain.read_bytes(), compresslevel=9, mtime=0))
        size = plain.stat().st_size
        plain.unlink()
        print(f"{packed.relative_to(ROOT)}: {run.runner.tick_count} ticks, root {run.status.value}, "
              f"{size / 1024:.0f} KiB ({packed.stat().st_size / 1024:.0f} KiB compressed)")


if __name__ == "__main__":
    main()
