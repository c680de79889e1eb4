"""Alignment accuracy on the simulated cell: line3 over many seeds, and station 1 alone 50 times
(the paper's Table 3 experiment), with the paper's thresholds and with tight ones.

    python bench/alignment.py --json FILE [--repeats N] [--runs N]

Accuracy is the TRUE pin-to-hole error from the simulator (lateral offset and full rotation between
pin and hole), beside the measured residual the paper reports.
"""

from __future__ import annotations

import argparse
import io
import json
import logging
import sys
import time
from contextlib import redirect_stdout
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import structlog

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from executive.job import run_job  # noqa: E402
from executive.registry import load_plugins  # noqa: E402
from executive.task import load_task  # noqa: E402

THRESHOLDS = {"paper": {"theta_deg": 0.1, "L_mm": 0.2}, "tight": {"theta_deg": 0.02, "L_mm": 0.05}}
TASK = ROOT / "tasks" / "line3.yaml"


def run_once(task, seed: int, only: list[str], summary: Path) -> dict:
    # One scratch journal, overwritten run after run: the journal stays on, as in a user's run.
    args = SimpleNamespace(seed=seed, realtime=False, summary_json=str(summary), save_frames=None,
                           journal=str(summary.parent / "journal.jsonl"), only=only)
    with redirect_stdout(io.StringIO()):
        run_job(task, args)
    return json.loads(summary.read_text())


def campaign(name: str, thresholds: dict, runs: int, repeats: int, scratch: Path) -> dict:
    import dataclasses

    base = load_task(TASK)
    task = dataclasses.replace(base, parameters={**base.parameters, **thresholds})
    first = None
    line_runs, stations = [], []
    for seed in range(1, runs + 1):
        document = run_once(task, 1000 + seed, [], scratch / f"{name}_line_{seed}.json")
        line_runs.append(document["ok"])
        stations += document["stations"]
        first = first or document["stations"][0]["code"]
    singles = [run_once(task, 5000 + k, [first], scratch / f"{name}_single_{k}.json")["stations"][0] for k in range(repeats)]
    every = stations + singles
    aligned = [s for s in every if s["aligned"]]
    err_mm = np.array([s["true_lateral_mm"] for s in aligned])
    err_deg = np.array([s["true_error_deg"] for s in aligned])
    single_mm = np.array([s["true_lateral_mm"] for s in singles if s["aligned"]])
    single_deg = np.array([s["true_error_deg"] for s in singles if s["aligned"]])
    return {
        "success_rate": float(np.mean(line_runs)),
        "station_success_rate": len(aligned) / len(every),
        "fine_steps_median": float(np.median([s["fine_steps"] for s in aligned])),
        "true_err_mm_median": float(np.median(err_mm)),
        "true_err_deg_median": float(np.median(err_deg)),
        "true_err_mm_p95": float(np.percentile(err_mm, 95)),
        "true_err_deg_p95": float(np.percentile(err_deg, 95)),
        "std_mm": float(np.std(single_mm, ddof=1)) if len(single_mm) > 1 else None,
        "std_deg": float(np.std(single_deg, ddof=1)) if len(single_deg) > 1 else None,
        "insertable_rate": float(np.mean([s["insertable"] for s in every])),
        "residual_mm_median": float(np.median([s["residual_mm"] for s in aligned])),
        "residual_deg_median": float(np.median([s["residual_deg"] for s in aligned])),
        "line3_runs": runs,
        "station1_repeats": repeats,
        "station1": first,
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", required=True, help="write the results here")
    parser.add_argument("--runs", type=int, default=20, help="line3 runs per threshold set (default 20)")
    parser.add_argument("--repeats", type=int, default=50, help="station-1 repeats per threshold set (default 50)")
    parser.add_argument("--criterion", choices=("tool", "camera"), default="tool",
                        help="where L applies: the pin tip (ours, default) or dT's translation (the paper's eq. 5)")
    args = parser.parse_args()
    structlog.configure(wrapper_class=structlog.make_filtering_bound_logger(logging.CRITICAL))
    load_plugins()
    scratch = Path(args.json).resolve().parent / ".alignment-bench"
    scratch.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    results = {name: campaign(name, {**thresholds, "criterion": args.criterion}, args.runs, args.repeats, scratch)
               for name, thresholds in THRESHOLDS.items()}
    results["criterion"] = args.criterion
    results["wall_s"] = time.perf_counter() - started
    keys = ["success_rate", "station_success_rate", "fine_steps_median", "true_err_mm_median", "true_err_deg_median",
            "true_err_mm_p95", "true_err_deg_p95", "std_mm", "std_deg", "insertable_rate", "residual_mm_median", "residual_deg_median"]
    print(f"{'metric':<24}{'paper':>12}{'tight':>12}")
    for key in keys:
        row = [results[name][key] for name in THRESHOLDS]
        print(f"{key:<24}" + "".join(f"{v:12.4f}" if v is not None else f"{'-':>12}" for v in row))
    print(f"({args.runs} line3 runs and {args.repeats} station-1 repeats per set, {results['wall_s']:.0f} s)")
    Path(args.json).write_text(json.dumps(results, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
