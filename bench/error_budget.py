"""Error budget of the simulated cell: the true pin-to-hole error with no error source, with each
source alone, and with all of them, on the paper's thresholds (0.1 deg, 0.2 mm), by Monte Carlo.

    python bench/error_budget.py --json FILE [--png FILE] [--runs N] [--only CODE ...] [--countermeasures]
                                 [--workers N | --scheduler tcp://HOST:PORT] [--results FILE.jsonl]

Each run teaches the task table and runs line3 on cells under that error model (see bench/sim_runs.py);
S = lateral_mm_median, lateral_mm_p95, tilt_deg_median, tilt_deg_p95, success_rate, runs (stations),
over every station of every run, aligned or not. JSON: {"none": S, "all": S, "sources": {NAME: S}}.
Independent sources add in quadrature, so the 'all' median is compared with the root sum of squares
of each source's median excess over 'none' ("rss" in the JSON). The rows use the fine servo's
countermeasures as tasks/line3.yaml sets them; ``--countermeasures`` adds, on the realistic cell,
a row with every countermeasure off and one per countermeasure alone ("countermeasures" in the JSON).
The runs go to the campaign runner (2 worker processes by default) and stream to ``--results``
(default beside --json); started again on the same file, the bench resumes where it stopped.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from sim_runs import add_campaign_arguments, quiet, run_rows, scene_variant, statistics, variation  # noqa: E402

from skills.sim.error_model import SOURCES  # noqa: E402

PAPER = {"theta_deg": 0.1, "L_mm": 0.2}
#: The fine servo's countermeasures (executive/leaves/station.py), each as its task parameters when on ...
COUNTERMEASURES = {
    "aim": {"aim_fraction": 0.5},
    "approach": {"approach_mm": 0.5},
    "average": {"average_frames": 4},
    "settle_check": {"settle_tolerance_mm": 0.01},
    "verify": {"verify_frames": 2},
    "aim_lateral": {"aim_fraction": 0.25, "aim_lateral": True},
}
#: ... and off.
COUNTERMEASURES_OFF = {"aim_fraction": 1.0, "approach_mm": 0.0, "average_frames": 1, "settle_tolerance_mm": 0.0,
                       "verify_frames": 0, "aim_lateral": False}


def row_runs(name: str, error_model: dict, runs: int, only: list[str], scratch: Path, parameters: dict) -> list:
    """A row's runs: ``runs`` teach-and-run seeds on a cell under ``error_model``."""
    scene = scene_variant(error_model, scratch, name)
    return [variation(name, 2000 + k, scene, parameters, only) for k in range(runs)]


def rss_excess(none: dict, sources: dict, key: str) -> float:
    return math.sqrt(sum(max(s[key] - none[key], 0.0) ** 2 for s in sources.values() if s[key] is not None))


def chart(results: dict, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = ["none", *results["sources"], "all (servo as line3.yaml)"]
    rows = [results["none"], *results["sources"].values(), results["all"]]
    for key, row in results.get("countermeasures", {}).items():
        names.append(f"all, {'no countermeasure' if key == 'off' else 'only ' + key}")
        rows.append(row)
    fig, axes = plt.subplots(1, 2, figsize=(13, 7), sharey=True)
    y = range(len(names))
    for ax, key, unit in ((axes[0], "lateral_mm", "mm"), (axes[1], "tilt_deg", "deg")):
        ax.barh(y, [r[f"{key}_p95"] for r in rows], color="#c9d6ea", label="p95")
        ax.barh(y, [r[f"{key}_median"] for r in rows], color="#2b5797", label="median")
        ax.set_xlabel(f"true pin-to-hole {key.split('_')[0]} error ({unit})")
        ax.grid(axis="x", alpha=0.3)
    axes[0].set_yticks(list(y), names)
    axes[0].invert_yaxis()
    axes[0].legend(loc="lower right")
    fig.suptitle(f"Error budget, paper thresholds, {results['runs_per_source']} runs per source")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", required=True, help="write the results here")
    parser.add_argument("--png", help="write a bar chart here (needs matplotlib: pip install -e '.[bench]')")
    parser.add_argument("--runs", type=int, default=10, help="teach-and-run line3 repetitions per error model (default 10)")
    parser.add_argument("--only", nargs="*", default=[], help="stations to run (default all three)")
    parser.add_argument("--sources", nargs="*", default=list(SOURCES), help="sources to run alone (default all)")
    parser.add_argument("--countermeasures", action="store_true", help="also run the realistic cell with each countermeasure alone and none")
    add_campaign_arguments(parser)
    args = parser.parse_args()
    quiet()
    scratch = Path(args.json).resolve().parent / ".error-budget-bench"
    scratch.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    plan = {"none": ({"profile": "ideal"}, PAPER)}
    plan |= {name: ({"profile": "ideal", name: True}, PAPER) for name in args.sources}
    plan["all"] = ({"profile": "realistic"}, PAPER)
    if args.countermeasures:
        plan["countermeasure-off"] = ({"profile": "realistic"}, {**PAPER, **COUNTERMEASURES_OFF})
        plan |= {f"countermeasure-{name}": ({"profile": "realistic"}, {**PAPER, **COUNTERMEASURES_OFF, **on})
                 for name, on in COUNTERMEASURES.items()}
    runs = [v for name, (model, parameters) in plan.items() for v in row_runs(name, model, args.runs, args.only, scratch, parameters)]
    rows = {name: statistics(stations) for name, stations in
            run_rows(runs, Path(args.results or Path(args.json).with_suffix(".runs.jsonl")), args.workers, args.scheduler).items()}
    results = {"none": rows["none"], "sources": {name: rows[name] for name in args.sources}, "all": rows["all"]}
    if args.countermeasures:
        results["countermeasures"] = {"off": rows["countermeasure-off"]} | {name: rows[f"countermeasure-{name}"] for name in COUNTERMEASURES}
    results["rss"] = {key: rss_excess(results["none"], results["sources"], key) for key in ("lateral_mm_median", "tilt_deg_median")}
    results["runs_per_source"] = args.runs
    results["thresholds"] = PAPER
    results["wall_s"] = time.perf_counter() - started
    print(f"{'source':<30}{'lat med':>9}{'lat p95':>9}{'tilt med':>9}{'tilt p95':>9}{'success':>9}{'steps':>7}{'n':>5}")
    rows = [("none", results["none"]), *results["sources"].items(), ("all (servo as in line3.yaml)", results["all"])]
    rows += [(f"all, {'no countermeasure' if k == 'off' else 'only ' + k}", v) for k, v in results.get("countermeasures", {}).items()]
    for name, row in rows:
        print(f"{name:<30}{row['lateral_mm_median']:9.4f}{row['lateral_mm_p95']:9.4f}{row['tilt_deg_median']:9.4f}"
              f"{row['tilt_deg_p95']:9.4f}{row['success_rate']:9.3f}{row['fine_steps_median']:7.1f}{row['runs']:5d}")
    none = results["none"]
    print(f"all vs none + rss of each source's excess: lateral {results['all']['lateral_mm_median']:.4f} vs "
          f"{none['lateral_mm_median']:.4f} + {results['rss']['lateral_mm_median']:.4f} mm; tilt "
          f"{results['all']['tilt_deg_median']:.4f} vs {none['tilt_deg_median']:.4f} + {results['rss']['tilt_deg_median']:.4f} deg")
    print(f"({args.runs} runs per error model, {results['wall_s']:.0f} s)")
    Path(args.json).write_text(json.dumps(results, indent=2) + "\n")
    if args.png:
        chart(results, args.png)
    return 0


if __name__ == "__main__":
    sys.exit(main())
