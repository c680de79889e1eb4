"""Line 3 on the real-cell path against the embedded run, seed by seed.

``python bench/real_path.py --json FILE [--seeds 3 4 5] [--latency-ms 150] [--buffer 4]``

For each seed the line runs twice: embedded (``run-tree tasks/line3.yaml --seed N``, the simulated
cell in the job's process) and on the real-cell path (``skills.sim.hil.HILCell``: the real ur-rtde
client against ``ur-sim-controller``, real ``cv2.VideoCapture`` on ``ur-sim-cameras``' MJPEG streams
with the given latency and buffered frames, an operator file; the true error scored afterwards from
the camera server's truth log). Both use the cell of the same seed.

Writes ``stations`` (per seed and code: aligned both ways, true lateral mm and tilt deg both ways),
``aligned_real`` / ``aligned_embedded`` (counts), ``lateral_mm_median_real`` / ``_embedded``,
``lateral_sum_ratio`` (the real path's total true lateral error over the embedded run's; the issue's
target is at most 1.5), ``stale_frames`` (observations exposed before the motion they follow ended;
target 0), ``observations`` and the wall time per station of each path.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from executive.campaign.invariants import check_journal  # noqa: E402
from executive.run.job import safety_envelope  # noqa: E402
from executive.trees.task import load_task  # noqa: E402
from skills.sim.hil import HILCell, station_done_times  # noqa: E402

TASK = ROOT / "tasks/line3.yaml"
SCENE = ROOT / "tasks/line3.scene.yaml"
HOSTS = ("127.0.0.33", "127.0.0.34")


def run_tree(*arguments: str, cwd: Path, timeout: float = 1800.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "executive.cli", *arguments], capture_output=True, text=True, timeout=timeout,
                          cwd=cwd, env={**os.environ, "PYTHONPATH": str(ROOT)})


def embedded(seed: int, work: Path) -> tuple[dict[str, dict], float]:
    summary = work / f"embedded-{seed}.json"
    started = time.perf_counter()
    run_tree(str(TASK), "--seed", str(seed), "--summary-json", str(summary), "--journal", str(work / f"embedded-{seed}.jsonl"), cwd=work)
    wall = time.perf_counter() - started
    stations = json.loads(summary.read_text())["stations"]
    return {s["code"]: {"aligned": bool(s["aligned"]), "lateral_mm": s["true_lateral_mm"], "tilt_deg": s["true_tilt_deg"]}
            for s in stations}, wall


def real_path(seed: int, work: Path, latency_ms: float, buffer_frames: int) -> tuple[dict[str, dict], float, int, int]:
    folder = work / f"real-{seed}"
    with HILCell(folder, SCENE, seed, *HOSTS, latency_ms=latency_ms, buffer_frames=buffer_frames) as cell:
        settings = {"latency_ms": latency_ms, "timeout_s": 10}
        task = cell.task_file(TASK, cameras={"global": settings, "local": settings})
        answers = folder / "operator.txt"
        answers.write_text("\n")
        summary, journal = folder / "summary.json", folder / "real.jsonl"
        started = time.perf_counter()
        run_tree(str(task), "--operator", str(answers), "--summary-json", str(summary), "--journal", str(journal), cwd=folder)
        wall = time.perf_counter() - started
        aligned = {s["code"]: bool(s["aligned"]) for s in json.loads(summary.read_text())["stations"]} if summary.exists() else {}
        errors = cell.pin_errors(station_done_times(journal)) if journal.exists() else {}
    found = check_journal(journal, safety_envelope(load_task(task)))
    out = {code: {"aligned": aligned.get(code, False), "lateral_mm": errors[code].lateral_mm if code in errors else None,
                  "tilt_deg": errors[code].angle_deg if code in errors else None} for code in aligned}
    return out, wall, len(found.stale_frames), found.observations


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", required=True, metavar="FILE")
    parser.add_argument("--seeds", type=int, nargs="+", default=[3, 4, 5])
    parser.add_argument("--latency-ms", type=float, default=150.0)
    parser.add_argument("--buffer", type=int, default=4)
    args = parser.parse_args()
    rows, stale, observations, walls = [], 0, 0, {"real": [], "embedded": []}
    with tempfile.TemporaryDirectory(prefix="real_path_") as directory:
        work = Path(directory)
        for seed in args.seeds:
            inside, wall_embedded = embedded(seed, work)
            real, wall_real, stale_seed, observed = real_path(seed, work, args.latency_ms, args.buffer)
            stale += stale_seed
            observations += observed
            walls["embedded"].append(wall_embedded / max(1, len(inside)))
            walls["real"].append(wall_real / max(1, len(real)))
            for code in inside:
                rows.append({"seed": seed, "code": code, "embedded": inside[code], "real": real.get(code, {"aligned": False})})
    aligned_real = sum(bool(r["real"].get("aligned")) for r in rows)
    aligned_embedded = sum(bool(r["embedded"]["aligned"]) for r in rows)
    lateral_real = [r["real"]["lateral_mm"] for r in rows if r["real"].get("lateral_mm") is not None]
    lateral_embedded = [r["embedded"]["lateral_mm"] for r in rows]
    results = {
        "seeds": args.seeds, "latency_ms": args.latency_ms, "buffer_frames": args.buffer,
        "stations": rows, "stations_run": len(rows),
        "aligned_real": aligned_real, "aligned_embedded": aligned_embedded,
        "lateral_mm_median_real": statistics.median(lateral_real) if lateral_real else None,
        "lateral_mm_median_embedded": statistics.median(lateral_embedded),
        "lateral_sum_ratio": sum(lateral_real) / sum(lateral_embedded) if lateral_real else None,
        "stale_frames": stale, "observations": observations,
        "wall_s_per_station_real": statistics.median(walls["real"]),
        "wall_s_per_station_embedded": statistics.median(walls["embedded"]),
    }
    print(f"{'seed':>4} {'code':>7} {'embedded mm':>12} {'real mm':>9} {'embedded deg':>13} {'real deg':>9}")
    for r in rows:
        real_mm = r["real"].get("lateral_mm")
        real_deg = r["real"].get("tilt_deg")
        print(f"{r['seed']:>4} {r['code']:>7} {r['embedded']['lateral_mm']:>12.3f} "
              f"{'-' if real_mm is None else f'{real_mm:.3f}':>9} {r['embedded']['tilt_deg']:>13.3f} "
              f"{'-' if real_deg is None else f'{real_deg:.3f}':>9}")
    for key in ("aligned_real", "aligned_embedded", "stations_run", "lateral_mm_median_real", "lateral_mm_median_embedded",
                "lateral_sum_ratio", "stale_frames", "observations", "wall_s_per_station_real", "wall_s_per_station_embedded"):
        value = results[key]
        print(f"{key:28} {value:.3f}" if isinstance(value, float) else f"{key:28} {value}")
    Path(args.json).write_text(json.dumps({"bench": "real_path", "results": results}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
