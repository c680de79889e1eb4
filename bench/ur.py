"""Benchmark the ur-rtde backend against the controller simulator.

``python bench/ur.py --json FILE``

- ``move_overhead_ms``: per short move, wall time from ``move_linear`` to ``done()`` minus the move's
  simulated motion time (the simulator runs in real time here), median over the moves;
  ``command_ms`` is the ``move_linear`` call alone (the reach check and the moveL handshake).
- ``job_ok`` / ``true_err_mm_max``: ``run-tree tasks/line3.yaml --robot ur://127.0.0.2`` against
  ``ur-sim-controller``, if run-tree offers ``--robot``; otherwise null (with the reason in ``notes``).
"""

from __future__ import annotations

import argparse
import functools
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from skills.robot.ur_rtde_arm import URRTDEArm, trapezoid_time  # noqa: E402
from skills.robot.ursim.arms import ur10_sim_arm  # noqa: E402
from skills.robot.ursim.process import SimulatorProcess  # noqa: E402

BENCH_HOST = "127.0.0.31"
JOB_HOST = "127.0.0.2"


def measure_moves(count: int, step_mm: float, speed: float, acc: float) -> dict[str, float]:
    """Short moves up and down on a real-time simulator; poll done() every 1 ms like a fast leaf."""
    overheads, commands = [], []
    motion_s = trapezoid_time(step_mm, speed, acc)
    with SimulatorProcess(BENCH_HOST, functools.partial(ur10_sim_arm, seed=1), speedup=1.0):
        arm = URRTDEArm(BENCH_HOST)
        try:
            for k in range(count):
                target = arm.F2B()
                target[2, 3] += step_mm if k % 2 == 0 else -step_mm
                start = time.perf_counter()
                handle = arm.move_linear(target, speed, acc)
                commanded = time.perf_counter()
                while not handle.done():
                    time.sleep(0.001)
                end = time.perf_counter()
                result = handle.result()
                if result.status.value != "reached":
                    msg = f"move {k}: expected reached, got {result.status.value}: {result.message}"
                    raise RuntimeError(msg)
                overheads.append((end - start - motion_s) * 1000.0)
                commands.append((commanded - start) * 1000.0)
        finally:
            arm.close()
    return {
        "move_overhead_ms": statistics.median(overheads),
        "move_overhead_ms_p90": float(np.percentile(overheads, 90)),
        "command_ms": statistics.median(commands),
        "motion_ms": motion_s * 1000.0,
        "moves": count,
    }


def run_job(speedup: float, timeout_s: float) -> tuple[bool | None, float | None, str]:
    """line3 through ur-rtde, if run-tree supports --robot; returns (ok, max true error mm, note)."""
    help_text = subprocess.run(["run-tree", "--help"], capture_output=True, text=True, timeout=60).stdout
    if "--robot" not in help_text:
        return None, None, "run-tree has no --robot option yet: line3 through ur-rtde not run"
    task = ROOT / "tasks" / "line3.yaml"
    simulator = subprocess.Popen(["ur-sim-controller", "--host", JOB_HOST, "--speedup", str(speedup), str(task)], stderr=subprocess.PIPE, text=True)
    try:
        line = simulator.stderr.readline() if simulator.stderr else ""
        if "listening" not in line:
            return None, None, f"ur-sim-controller did not start: {line.strip()}"
        with tempfile.TemporaryDirectory() as folder:
            summary_path = Path(folder) / "summary.json"
            job = subprocess.run(
                ["run-tree", str(task), "--robot", f"ur://{JOB_HOST}", "--summary-json", str(summary_path)],
                capture_output=True, text=True, timeout=timeout_s,
            )
            if not summary_path.exists():
                return False, None, f"run-tree exited {job.returncode} without a summary: {job.stderr.strip()[-300:]}"
            summary = json.loads(summary_path.read_text())
        errors = [s.get("true_error_mm") for s in summary.get("stations", []) if s.get("true_error_mm") is not None]
        return bool(summary.get("ok")), (max(errors) if errors else None), f"run-tree exited {job.returncode}"
    finally:
        simulator.terminate()
        simulator.wait(timeout=10)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", metavar="FILE", help="write the figures as JSON")
    parser.add_argument("--moves", type=int, default=50)
    parser.add_argument("--step-mm", type=float, default=5.0)
    parser.add_argument("--speed", type=float, default=100.0, help="mm/s")
    parser.add_argument("--acc", type=float, default=1000.0, help="mm/s^2")
    parser.add_argument("--job-speedup", type=float, default=4.0)
    parser.add_argument("--job-timeout", type=float, default=600.0)
    parser.add_argument("--skip-job", action="store_true")
    args = parser.parse_args()

    figures: dict[str, object] = measure_moves(args.moves, args.step_mm, args.speed, args.acc)
    if args.skip_job:
        ok, error, note = None, None, "skipped (--skip-job)"
    else:
        ok, error, note = run_job(args.job_speedup, args.job_timeout)
    figures.update({"job_ok": ok, "true_err_mm_max": error, "notes": note, "target_move_overhead_ms": 20.0})

    print(f"{'figure':<24}{'value':>12}")
    for key in ("move_overhead_ms", "move_overhead_ms_p90", "command_ms", "motion_ms", "moves", "job_ok", "true_err_mm_max"):
        value = figures[key]
        text = f"{value:.2f}" if isinstance(value, float) else str(value)
        print(f"{key:<24}{text:>12}")
    print(f"notes: {note}")
    if args.json:
        Path(args.json).write_text(json.dumps(figures, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
