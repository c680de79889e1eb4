"""Benchmark the renderer: each rig camera at its own working distance and at the other camera's.

Usage: ``python bench/render.py --json FILE [--save DIR] [--repeats N]``

Each frame is 2448 x 2048 with a coded target (020812) in the middle, a second target (061015)
beside it and 14 stray blobs: 30 discs. Timings are single-threaded (``cv2.setNumThreads(1)``).
With ``--save DIR`` the first frame of each case is written as ``local_near.png``, ``local_far.png``,
``global_near.png`` and ``global_far.png``.
"""

from __future__ import annotations

import argparse
import json
import math
import pathlib
import statistics
import sys
import time

import cv2
import numpy as np

from skills.geometry import from_rotvec
from skills.sim.render import clutter_discs, projected_ellipse, render, target_discs
from skills.sim.rig import default_rig
from skills.vision.targets import CodedTarget

DISTANCES_MM = {"near": 300.0, "far": 1500.0}
TARGET_BUDGET_MS = 100.0


def scene(camera, distance_mm: float, rng: np.random.Generator):
    """Discs (in the camera frame, W = C) of two targets and clutter filling the view at a distance."""
    field_mm = camera.width / camera.focal_px * distance_mm
    # Target +z must face the camera: flip about x, then tilt 12 deg about an oblique axis.
    M2C = from_rotvec((math.pi, 0.0, 0.0), (-18.0, 18.0, distance_mm)) @ from_rotvec((0.15, 0.12, 0.0), (0.0, 0.0, 0.0))
    other_M2C = from_rotvec((math.pi, 0.0, 0.0), (0.22 * field_mm, -0.12 * field_mm, distance_mm + 20.0))
    discs = target_discs(CodedTarget.nominal("020812"), M2C)
    discs += target_discs(CodedTarget.nominal("061015"), other_M2C, radiance=0.9)
    discs += clutter_discs(rng, (0.0, 0.0, distance_mm + 10.0), (0.0, 0.0, -1.0), 14, 0.4 * field_mm)
    return discs


def run_case(rig, camera_name: str, distance_name: str, repeats: int, save_dir: pathlib.Path | None) -> dict:
    camera = rig.camera(camera_name)
    distance = DISTANCES_MM[distance_name]
    W2C = np.eye(4)
    discs = scene(camera, distance, np.random.default_rng(100))
    times_ms, image = [], None
    for seed in range(repeats):
        rng = np.random.default_rng(seed)
        start = time.perf_counter()
        frame = render(camera, W2C, discs, rng)
        times_ms.append((time.perf_counter() - start) * 1e3)
        if image is None:
            image = frame
    target = discs[:8]
    dot_px = [2.0 * float(np.sqrt(np.prod(projected_ellipse(camera, W2C, d).semi_axes_px))) for d in target]
    centres = [camera.project(d.centre_W[None, :])[0] for d in target]
    peaks = [int(image[int(round(c[1])) - 3 : int(round(c[1])) + 4, int(round(c[0])) - 3 : int(round(c[0])) + 4].max()) for c in centres]
    name = f"{camera_name}_{distance_name}"
    if save_dir is not None:
        cv2.imwrite(str(save_dir / f"{name}.png"), image)
    return {
        "camera": camera_name,
        "distance_mm": distance,
        "discs": len(discs),
        "render_ms_median": statistics.median(times_ms),
        "render_ms": times_ms,
        "render_ms_min": min(times_ms),
        "repeats": repeats,
        "dot_diameter_px": float(np.mean(dot_px)),
        "blur_diameter_px": float(camera.blur_diameter_px(distance)),
        "target_dot_peak_grey": float(np.median(peaks)),
        "background_grey": float(np.median(image)),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", required=True, type=pathlib.Path, help="where to write the results")
    parser.add_argument("--save", type=pathlib.Path, help="directory for the PNG frames")
    parser.add_argument("--repeats", type=int, default=15, help="frames rendered per case")
    args = parser.parse_args(argv)
    cv2.setNumThreads(1)
    if args.save is not None:
        args.save.mkdir(parents=True, exist_ok=True)
    rig = default_rig()
    render(rig.local_camera, np.eye(4), [], np.random.default_rng(0))  # warm-up: caches, page faults
    cases = {}
    for camera_name in ("local", "global"):
        for distance_name in ("near", "far"):
            cases[f"{camera_name}_{distance_name}"] = run_case(rig, camera_name, distance_name, args.repeats, args.save)
    # Per camera: the median over all its frames, near and far pooled.
    per_camera = {
        camera_name: statistics.median([t for d in DISTANCES_MM for t in cases[f"{camera_name}_{d}"]["render_ms"]])
        for camera_name in ("local", "global")
    }
    header = f"{'case':<13}{'discs':>6}{'dot px':>8}{'blur px':>9}{'peak':>6}{'bg':>5}{'median ms':>11}{'min ms':>8}"
    print(header)
    print("-" * len(header))
    for name, case in cases.items():
        print(
            f"{name:<13}{case['discs']:>6}{case['dot_diameter_px']:>8.1f}{case['blur_diameter_px']:>9.1f}"
            f"{case['target_dot_peak_grey']:>6.0f}{case['background_grey']:>5.0f}"
            f"{case['render_ms_median']:>11.1f}{case['render_ms_min']:>8.1f}"
        )
    print(f"render_ms_median: local {per_camera['local']:.1f}, global {per_camera['global']:.1f} (budget {TARGET_BUDGET_MS:.0f} ms)")
    result = {
        "render_ms_median": per_camera,
        "budget_ms": TARGET_BUDGET_MS,
        "frame": [rig.local_camera.width, rig.local_camera.height],
        "threads": 1,
        "cases": cases,
    }
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
