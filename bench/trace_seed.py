"""Trace one teach-and-run seed's true pin-to-hole errors to the cell's error sources: the seed run on the
realistic cell ('all'), then again with each source switched off alone ('without NAME'), at the paper's
thresholds, as bench/error_budget.py runs it (teaching seed 100000 + seed, job seed ``seed``).

    python bench/trace_seed.py --seed 3004 --json FILE [--sources NAME ...] [--teach-mountings N]
                          [--workers N | --scheduler tcp://HOST:PORT] [--results FILE.jsonl]
    python bench/trace_seed.py --registration-only 200 [--teach-mountings N]

``--registration-only K`` runs nothing: over the job seeds 1001..1000+K (the alignment bench's) and
every station, the distribution of what the mountings alone leave (the line below), for N mountings.

Per station it prints the true lateral error and tilt, the measured residual at the pin tip, and for
each row the change against 'all'; a source whose removal takes most of a station's error away is
what caused it. Switching a source off changes nothing else: every other draw keeps its seed. The
registration line is what the target's mountings alone leave (teaching vs station, from the
simulator's draws: the evaluation side, read after the run, as the true errors are): if the servo
brought the target exactly to the taught relation, that would be the pin's error.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from sim_runs import add_campaign_arguments, quiet, run_rows, scene_variant, variation  # noqa: E402

from skills import geometry  # noqa: E402
from skills.sim.cell import build_sim_cell  # noqa: E402
from skills.sim.error_model import SOURCES, realistic  # noqa: E402
from skills.sim.world import pin_error  # noqa: E402
from skills.vision.teaching import mean_pose  # noqa: E402

PAPER = {"theta_deg": 0.1, "L_mm": 0.2}
FIELDS = ("true_lateral_mm", "true_tilt_deg", "residual_tool_mm", "residual_deg", "fine_steps")


def registration_left(scene: Path, seed: int, mountings: int) -> dict[str, dict]:
    """Per station, the pin error the mountings alone leave: the station mounting against the mean of
    the teaching mountings (the pin brought to the taught target-to-pin relation, on the hole's target)."""
    errors = realistic().only("fixture_registration")
    job = build_sim_cell(scene, seed, error_model=errors)
    teaching = build_sim_cell(scene, 100_000 + seed, error_model=errors)
    out = {}
    for station in job.world.stations:
        code = station.code
        taught = mean_pose([teaching._registration(code, "teaching" if k == 1 else f"teaching/{k}") for k in range(1, mountings + 1)])
        station_error = job._registration(code, "station")
        T2H = station.M2H @ station_error @ geometry.invert(taught) @ geometry.invert(station.M2H)
        error = pin_error(station.H2B @ T2H, station, job.rig.pin_diameter_mm)
        out[code] = {"true_lateral_mm": error.lateral_mm, "true_tilt_deg": error.angle_deg}
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, help="the job seed (teaching: 100000 + seed)")
    parser.add_argument("--json", help="write the rows here")
    parser.add_argument("--registration-only", type=int, metavar="K", help="only the mountings' share over K seeds (no run)")
    parser.add_argument("--sources", nargs="*", default=list(SOURCES), help="sources to switch off one at a time (default all)")
    parser.add_argument("--teach-mountings", type=int, metavar="N", help="mountings per target when teaching (default: the task's)")
    add_campaign_arguments(parser)
    args = parser.parse_args()
    scene = ROOT / "tasks" / "line3.scene.yaml"
    if args.registration_only:
        mountings = args.teach_mountings or 1
        left = [v for seed in range(1001, 1001 + args.registration_only) for v in registration_left(scene, seed, mountings).values()]
        lateral, tilt = ([v[key] for v in left] for key in ("true_lateral_mm", "true_tilt_deg"))
        print(f"the mountings alone ({mountings} teaching, 1 station), {len(left)} stations: lateral median "
              f"{np.median(lateral):.4f} p95 {np.percentile(lateral, 95):.4f} mm, tilt median {np.median(tilt):.4f} "
              f"p95 {np.percentile(tilt, 95):.4f} deg")
        return 0
    if args.seed is None or args.json is None:
        parser.error("expected --seed and --json (or --registration-only K)")
    quiet()
    scratch = Path(args.json).resolve().parent / ".trace-bench"
    scratch.mkdir(parents=True, exist_ok=True)
    teaching = {} if args.teach_mountings is None else {"teach_mountings": args.teach_mountings}
    models = {"all": {"profile": "realistic"}} | {f"without {name}": {"profile": "realistic", name: False} for name in args.sources}
    scenes = {row: scene_variant(model, scratch, row.replace(" ", "-")) for row, model in models.items()}
    runs = [variation(row, args.seed, scene, PAPER, teaching=teaching) for row, scene in scenes.items()]
    rows = run_rows(runs, Path(args.results or Path(args.json).with_suffix(".runs.jsonl")), args.workers, args.scheduler)
    table = {row: {s["code"]: {k: s.get(k) for k in (*FIELDS, "aligned")} for s in stations} for row, stations in rows.items()}
    left = registration_left(scenes["all"], args.seed, args.teach_mountings or 1)
    codes = list(table["all"])
    print(f"seed {args.seed}: true lateral (mm) / tilt (deg) per station; rows without a source: change against 'all'")
    print(f"{'row':<34}" + "".join(f"{code:>22}" for code in codes))
    for row, stations in table.items():
        cells = []
        for code in codes:
            s, a = stations[code], table["all"][code]
            if row == "all":
                cells.append(f"{s['true_lateral_mm']:.3f} / {s['true_tilt_deg']:.3f} (r {s['residual_tool_mm']:.3f})")
            else:
                cells.append(f"{s['true_lateral_mm'] - a['true_lateral_mm']:+.3f} / {s['true_tilt_deg'] - a['true_tilt_deg']:+.3f}")
        print(f"{row:<34}" + "".join(f"{c:>22}" for c in cells))
    print(f"{'registration alone (mountings)':<34}" + "".join(
        f"{left[c]['true_lateral_mm']:.3f} / {left[c]['true_tilt_deg']:.3f}".rjust(22) for c in codes))
    Path(args.json).write_text(json.dumps({"seed": args.seed, "teaching": teaching, "rows": table, "registration_alone": left,
                                           "thresholds": PAPER}, indent=2, default=float) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
