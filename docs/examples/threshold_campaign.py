"""A campaign from Python: station 020812 of line 3 at two pairs of thresholds, a few seeds each
(docs/how-to/campaign.md).

    python docs/examples/threshold_campaign.py out/thresholds.jsonl [--runs N] [--scheduler tcp://HOST:8786]

Each run is a ``run-tree`` process on a Dask worker; results stream to the JSON-lines file as runs
finish, and started again on the same file the campaign runs only what is missing.
"""

from __future__ import annotations

import argparse
import statistics

from executive.campaign import Campaign, Variation, run_campaign, run_seeds

THRESHOLDS = {"paper": {"theta_deg": 0.1, "L_mm": 0.2}, "tight": {"theta_deg": 0.05, "L_mm": 0.1}}


def variations(runs: int, seed: int = 7) -> list[Variation]:
    """The same seeds for both threshold sets, so the two are compared on the same cells."""
    seeds = run_seeds(seed, runs)
    return [Variation(f"{name}-{k}", s, overrides=values, only=("020812",), tags={"thresholds": name})
            for name, values in THRESHOLDS.items() for k, s in enumerate(seeds)]


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("results", help="the JSON-lines results file (resumed if it exists)")
    parser.add_argument("--runs", type=int, default=2, help="seeds per threshold set (default 2)")
    parser.add_argument("--scheduler", help="an existing Dask cluster (default: a LocalCluster)")
    args = parser.parse_args()

    campaign = Campaign("tasks/line3.yaml", variations(args.runs))
    results = run_campaign(campaign, args.results, workers=2 if args.scheduler is None else None,
                           scheduler=args.scheduler)

    for name in THRESHOLDS:
        stations = [s for r in results if r["tags"]["thresholds"] == name for s in r["stations"] or ()]
        lateral = statistics.median(s["true_lateral_mm"] for s in stations)
        steps = statistics.median(s["fine_steps"] for s in stations)
        aligned = sum(s["aligned"] for s in stations)
        print(f"{name}: {aligned}/{len(stations)} aligned, true lateral error median {lateral:.3f} mm, "
              f"fine steps median {steps:g}")


if __name__ == "__main__":
    main()
