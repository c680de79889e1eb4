"""Benchmark the renderer: each rig camera at its own working distance and at the other camera's,
then the realistic cell of line 3 rendered by the default path and by the full (reference) path.

Usage: ``python bench/render.py --json FILE [--save DIR] [--repeats N] [--cell-repeats N]``

Each frame of the first part is 2448 x 2048 with a coded target (020812) in the middle, a second
target (061015) beside it and 14 stray blobs: 30 discs. Timings are single-threaded
(``cv2.setNumThreads(1)``). With ``--save DIR`` the first frame of each case is written as
``local_near.png``, ``local_far.png``, ``global_near.png`` and ``global_far.png``.

The second part records every frame one run of line 3 renders (``run-tree tasks/line3.yaml``, run in
this process on its simulated cell: the realistic error profile, 58 discs, 8 panels), each at the moment
the job captures it, after the waits its leaves compute (a frame blurred by a settling arm is blurred
here as in the job). Each frame is rendered ``--cell-repeats`` times by each path, alternating, from the
same rng (the default path without the undistorted pixels kept from earlier frames, so what a station's
later frames gain from them is not counted); the table shows the median milliseconds per frame (CPU time
of this single thread, which other processes on the machine do not inflate; wall time beside it in the
JSON), the ratio and the largest pixel difference. ``speedup_vs_full`` is the full path's total time
over the default path's for the same frames; ``max_abs_diff_dn`` the largest difference of any pixel.
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import copy
import io
import json
import math
import os
import pathlib
import statistics
import sys
import tempfile
import time
from unittest import mock

import cv2
import numpy as np

from skills.geometry import from_rotvec
from skills.sim import cell as cell_module
from skills.sim.render import clutter_discs, forget_pixel_rays, projected_ellipse, render, target_discs
from skills.sim.rig import default_rig
from skills.vision.targets import CodedTarget

DISTANCES_MM = {"near": 300.0, "far": 1500.0}
TARGET_BUDGET_MS = 100.0
LINE3_TASK = pathlib.Path(__file__).resolve().parents[1] / "tasks" / "line3.yaml"
TARGET_SPEEDUP = 5.0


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
    parser.add_argument("--cell-repeats", type=int, default=3, help="renders of each line 3 frame by each path")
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
    cell_frames = realistic_cell(args.cell_repeats)
    result.update(cell_frames)
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(result, indent=2) + "\n")
    return 0


def record_job_frames() -> list[tuple[str, dict]]:
    """The render calls of one run of line 3 (``run-tree tasks/line3.yaml`` on its simulated cell, in this
    process, journal in a temporary folder): (what, the arguments of ``render``) for every frame the job
    captures, at the moments its leaves capture them (after the waits the fine servo computes)."""
    from executive import cli
    from executive.journal import RUNS_ENV

    real_render = cell_module.render
    frames: list[tuple[str, dict]] = []
    captured: collections.Counter[str] = collections.Counter()  # frames so far, per camera

    def recording(camera, W2C, discs, rng, settings, sensor=None, panels=(), W2C_exposure=()):
        captured[camera.name] += 1
        frames.append((f"{camera.name} frame {captured[camera.name]}",
                       dict(camera=camera, W2C=W2C, discs=discs, rng_state=copy.deepcopy(rng.bit_generator.state),
                            settings=settings, sensor=sensor, panels=panels, W2C_exposure=W2C_exposure)))
        return real_render(camera, W2C, discs, rng, settings, sensor, panels=panels, W2C_exposure=W2C_exposure)

    with tempfile.TemporaryDirectory() as runs, mock.patch.dict(os.environ, {RUNS_ENV: runs}), \
            mock.patch.object(cell_module, "render", recording), contextlib.redirect_stdout(io.StringIO()) as console:
        code = cli.main([str(LINE3_TASK)])
    if code != 0:
        raise SystemExit(f"bench/render.py: run-tree {LINE3_TASK.name} exited {code}:\n{console.getvalue()[-2000:]}")
    return frames


def render_recorded(call: dict, reference: bool) -> tuple[np.ndarray, float, float]:
    """One recorded frame rendered from its own rng state: the image, CPU ms and wall ms.

    The default path starts without kept undistorted pixels (they are shared within the frame's
    poses, not credited from the frames before it)."""
    forget_pixel_rays()
    rng = np.random.default_rng()
    rng.bit_generator.state = call["rng_state"]
    cpu, wall = time.process_time(), time.perf_counter()
    image = render(call["camera"], call["W2C"], call["discs"], rng, call["settings"], call["sensor"], panels=call["panels"],
                   W2C_exposure=call["W2C_exposure"], reference=reference)
    return image, (time.process_time() - cpu) * 1e3, (time.perf_counter() - wall) * 1e3


def realistic_cell(repeats: int) -> dict:
    """Line 3's frames by the full and the default path, side by side (see the module's docstring)."""
    rows = []
    frames = record_job_frames()
    for _, call in frames[:2]:  # warm-up, both cameras, both paths: panel textures, ray grids, kernels
        render_recorded(call, True)
        render_recorded(call, False)
    for what, call in frames:
        times = {True: [], False: []}
        walls = {True: [], False: []}
        images = {}
        for _ in range(repeats):
            for reference in (True, False):  # alternating: a slow spell of the machine hits both
                images[reference], cpu_ms, wall_ms = render_recorded(call, reference)
                times[reference].append(cpu_ms)
                walls[reference].append(wall_ms)
        difference = np.abs(images[True].astype(np.int16) - images[False].astype(np.int16))
        rows.append({
            "frame": what,
            "blur_poses": len(call["W2C_exposure"]),
            "full_ms": statistics.median(times[True]),
            "fast_ms": statistics.median(times[False]),
            "full_wall_ms": statistics.median(walls[True]),
            "fast_wall_ms": statistics.median(walls[False]),
            "max_abs_diff_dn": int(difference.max()),
            "pixels_differing": int(np.count_nonzero(difference)),
        })
    full = sum(r["full_ms"] for r in rows)
    fast = sum(r["fast_ms"] for r in rows)
    speedup = full / fast
    speedup_wall = sum(r["full_wall_ms"] for r in rows) / sum(r["fast_wall_ms"] for r in rows)
    max_diff = max(r["max_abs_diff_dn"] for r in rows)
    print()
    header = f"{'line 3 frame':<26}{'blur':>5}{'full ms':>9}{'fast ms':>9}{'ratio':>7}{'max diff DN':>13}{'px differing':>14}"
    print(header)
    print("-" * len(header))
    for r in rows:
        print(f"{r['frame']:<26}{r['blur_poses']:>5}{r['full_ms']:>9.0f}{r['fast_ms']:>9.0f}{r['full_ms'] / r['fast_ms']:>7.1f}"
              f"{r['max_abs_diff_dn']:>13}{r['pixels_differing']:>14}")
    print(f"speedup_vs_full: {speedup:.2f} (target {TARGET_SPEEDUP:g}; wall clock {speedup_wall:.2f}), "
          f"{full / len(rows):.0f} -> {fast / len(rows):.0f} ms per frame; max_abs_diff_dn: {max_diff}")
    return {
        "speedup_vs_full": speedup,
        "speedup_vs_full_wall": speedup_wall,
        "max_abs_diff_dn": max_diff,
        "target_speedup": TARGET_SPEEDUP,
        "cell_frames": rows,
        "cell_repeats": repeats,
    }


if __name__ == "__main__":
    sys.exit(main())
