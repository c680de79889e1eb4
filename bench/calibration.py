"""Benchmark the rig calibration in simulation: run the calibration TREE, compare with the simulator's truth.

Usage: ``python bench/calibration.py --json FILE [--seed N] [--poses N] [--intrinsic-views N]
[--arm-model-error-mm X] [--write-calibration FILE]``

It runs ``tasks/calibrate.yaml`` (``trees/calibrate.yaml``: the same leaves and steps as
``run-tree tasks/calibrate.yaml``) on its simulated cell: the default rig on a simulated UR10
(reported poses from the nominal model, the true arm ~1.5 mm RMS off, ~0.1 mm joint-noise
repeatability) and two fixed dot boards; every measurement comes from rendered 2448 x 2048 frames,
the arm's poses are the ones it REPORTS. The tree: locate the boards with the nominal rig;
``--intrinsic-views`` views of each camera's own board (intrinsics); ``--poses`` poses seeing both
boards: G2P by AX = ZB (OpenCV LI, then refinement), F2P by hand-eye AX = XB on the reported flange
poses (OpenCV TSAI, then refinement).

JSON keys: ``G2P_rot_deg``, ``G2P_trans_mm``, ``F2P_rot_deg``, ``F2P_trans_mm`` (refined), the same
with suffix ``_initial`` (OpenCV's answer from the same data: LI for G2P, TSAI for F2P),
``focal_rel_err_local``, ``focal_rel_err_global``, ``reproj_rms_px_local``, ``reproj_rms_px_global``,
plus context (every OpenCV method's error, one-sigma estimates, skipped poses, timings).

The hand-eye F2P is computed from the poses the arm REPORTS; the simulated arm's kinematic model
is off by ~1.4 mm (nearly the same offset over the calibration poses), and a constant flange-side
error is indistinguishable from a different F2P, so no hand-eye method can recover the true F2P
from reported poses. ``F2P_*_true_poses`` solves the same views with the arm's true poses (noted
beside every pose the tree read, evaluation only) to show what the method itself achieves;
``--arm-model-error-mm 0`` gives an arm whose model is exact.
"""

from __future__ import annotations

import os

# One thread everywhere, before numpy loads its BLAS: small least-squares problems on a loaded
# 2-core machine run many times slower with OpenBLAS threads fighting for the cores.
for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

import argparse
import dataclasses
import json
import logging
import pathlib
import sys
import tempfile
import time

import numpy as np
import py_trees
import structlog
from py_trees.common import Status

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from executive.run.job import build_backends  # noqa: E402
from executive.trees.prepare import prepare  # noqa: E402
from executive.trees.registry import load_plugins  # noqa: E402
from executive.trees.runner import Runner, setup_tree, shutdown_tree  # noqa: E402
from executive.trees.task import load_task  # noqa: E402
from skills import geometry  # noqa: E402
from skills.robot.sim_arm import SimArm  # noqa: E402
from skills.vision.calibration.procedure import solve_extrinsics  # noqa: E402

TASK = ROOT / "tasks" / "calibrate.yaml"
TARGETS = {"rot_deg": 0.02, "trans_mm": 0.3, "focal_rel_err": 1e-3}
DEFAULT_ARM_MODEL_ERROR_MM = 1.5  # SimArm's own default: the cell is used as the scene builds it


def errors(estimate: np.ndarray, truth: np.ndarray) -> tuple[float, float]:
    """Rotation (deg) between the two and the distance (mm) between their translations."""
    rotation = np.degrees(geometry.rotation_angle(estimate[:3, :3] @ truth[:3, :3].T))
    return float(rotation), float(np.linalg.norm(estimate[:3, 3] - truth[:3, 3]))


class TruthTap:
    """Evaluation only: the arm, noting its TRUE flange pose beside every pose it reports to the tree."""

    def __init__(self, arm) -> None:
        self._arm = arm
        self.pairs: list[tuple[np.ndarray, np.ndarray]] = []

    def __getattr__(self, name: str):
        return getattr(self._arm, name)

    def F2B(self) -> np.ndarray:
        reported = self._arm.F2B()
        self.pairs.append((reported.copy(), self._arm.true_F2B()))
        return reported

    def true_pose_of(self, reported: np.ndarray) -> np.ndarray:
        for seen, true in reversed(self.pairs):
            if np.array_equal(seen, reported):
                return true
        msg = "bench: a view's flange pose was not read through the arm"
        raise KeyError(msg)


def run(seed: int, n_poses: int, n_intrinsic: int, arm_model_error_mm: float = DEFAULT_ARM_MODEL_ERROR_MM,
        output: pathlib.Path | None = None) -> dict:
    """One simulated calibration by the tree; ``output`` keeps the rig-calibration file it writes."""
    started = time.perf_counter()
    load_plugins()
    base = load_task(TASK)
    with tempfile.TemporaryDirectory() as scratch:
        written = output or pathlib.Path(scratch) / "rig.calibration.yaml"
        parameters = {**base.parameters, "intrinsic_views": n_intrinsic, "extrinsic_poses": n_poses, "output": str(written.resolve())}
        prepared = prepare(dataclasses.replace(base, parameters=parameters))
        py_trees.blackboard.Blackboard.storage.clear()
        backends = build_backends(prepared, seed)
        cell = backends.cell
        if arm_model_error_mm != DEFAULT_ARM_MODEL_ERROR_MM:
            rng = np.random.default_rng(seed)
            nominal = cell.arm.dh_nominal
            options = {"dh_true": nominal} if arm_model_error_mm == 0 else {"model_error_rms_mm": arm_model_error_mm}
            cell.arm = SimArm(cell.clock, rng, cell.arm.joints(), **options)
            if hasattr(cell, "pose_source"):
                cell.pose_source = cell.arm
        tap = TruthTap(cell.arm)
        values = {**backends.values, "arm": tap}
        root = prepared.tree.root
        setup_tree(root, **values)
        runner = Runner(root, cell.clock, prepared.task.tick_period_s)
        try:
            status = runner.run(max_ticks=int(3600 / prepared.task.tick_period_s))
        finally:
            shutdown_tree(root)
        tree_s = time.perf_counter() - started
        if status != Status.SUCCESS:
            failed = [f"{n.name}: {n.feedback_message}" for n in root.iterate() if n.status == Status.FAILURE and not n.children]
            msg = f"bench: the calibration tree ended {status.value}: {'; '.join(failed)}"
            raise RuntimeError(msg)
        board = py_trees.blackboard.Blackboard.storage
        out = evaluate(board, tap, cell)
    out.update({"seed": seed, "poses": n_poses, "intrinsic_views": n_intrinsic, "arm_model_error_rms_mm": arm_model_error_mm})
    frames = sum(camera.frames_captured for camera in cell.cameras.values())
    out["timings"] = {"tree_s": tree_s, "total_s": time.perf_counter() - started, "frames": frames,
                      "ticks": runner.tick_count, "sim_time_s": cell.clock.now()}
    return out


def evaluate(board, tap: TruthTap, cell) -> dict:
    """The tree's results (on the blackboard) against the simulator's truth."""
    rig, scene = cell.rig, cell.calibration_scene
    setup = board["/calibration/setup"]
    intrinsics = {name: board[f"/calibration/{name}/intrinsics"] for name in ("local", "global")}
    g2p, f2p = board["/calibration/G2P"], board["/calibration/F2P"]
    views = board["/calibration/extrinsics/views"]
    true_views = [dataclasses.replace(v, F2B=tap.true_pose_of(v.F2B)) for v in views]
    _, f2p_true_poses = solve_extrinsics(setup, true_views, intrinsics["local"], intrinsics["global"])
    out: dict = {"skipped": []}
    for purpose in ("local_intrinsics", "global_intrinsics", "extrinsics"):
        plan = board[f"/calibration/{purpose}/plan"]
        used = {v.index for v in board[f"/calibration/{purpose}/views"]}
        out["skipped"] += [f"{purpose} plan: {reason}" for reason in plan.skipped]
        out["skipped"] += [f"{purpose} pose {k}: not captured (see the log)" for k in range(len(plan.poses)) if k not in used]
    for name, result in intrinsics.items():
        out["skipped"] += [f"{name} intrinsics view {r.index}: {r.reason}" for r in result.rejected]
    for key, estimate, truth in (
        ("G2P", g2p.G2P, rig.G2P), ("G2P_initial", g2p.G2P_initial, rig.G2P),
        ("F2P", f2p.F2P, rig.F2P), ("F2P_initial", f2p.F2P_initial, rig.F2P),
        ("F2P_true_poses", f2p_true_poses.F2P, rig.F2P), ("F2P_initial_true_poses", f2p_true_poses.F2P_initial, rig.F2P),
    ):
        rot, trans = errors(estimate, truth) if estimate is not None else (float("nan"), float("nan"))
        base, _, suffix = key.partition("_")
        out[f"{base}_rot_deg{'_' + suffix if suffix else ''}"] = rot
        out[f"{base}_trans_mm{'_' + suffix if suffix else ''}"] = trans
    for name, camera in (("local", rig.local_camera), ("global", rig.global_camera)):
        result = intrinsics[name]
        focal = (result.K[0, 0] + result.K[1, 1]) / 2.0
        out[f"focal_rel_err_{name}"] = float(abs(focal / camera.focal_px - 1.0))
        out[f"focal_rel_err_{name}_opencv"] = float(abs((result.opencv_K[0, 0] + result.opencv_K[1, 1]) / 2.0 / camera.focal_px - 1.0))
        out[f"principal_err_px_{name}"] = float(np.linalg.norm(result.K[:2, 2] - camera.K[:2, 2]))
        out[f"intrinsics_views_{name}"] = len(result.used)
        out[f"reproj_rms_px_{name}"] = result.rms_px
    out["extrinsic_poses_used"] = len(views)
    out["G2P_start_method"] = g2p.start_method
    out["G2P_by_method"] = {m: dict(zip(("rot_deg", "trans_mm"), errors(T, rig.G2P))) for m, T in g2p.G2P_by_method.items()}
    out["F2P_by_method"] = {m: dict(zip(("rot_deg", "trans_mm"), errors(T, rig.F2P))) for m, T in f2p.F2P_by_method.items()}
    out["G2P_std"] = {"rot_deg": g2p.G2P_std.rotation_deg, "trans_mm": g2p.G2P_std.translation_total_mm}
    out["F2P_std"] = {"rot_deg": f2p.F2P_std.rotation_deg, "trans_mm": f2p.F2P_std.translation_total_mm}
    out["G2P_rms_px"] = {"local": g2p.rms_px_local, "global": g2p.rms_px_global}
    out["F2P_rms_px"] = f2p.rms_px
    out["G2P_opencv_failures"] = list(g2p.failures)
    # Context: the arm's own error over these poses (reported vs true flange pose).
    arm_error = [errors(v.F2B, t.F2B)[1] for v, t in zip(views, true_views)]
    out["arm_reported_error_mm"] = {"mean": float(np.mean(arm_error)), "min": float(np.min(arm_error)), "max": float(np.max(arm_error))}
    # Context: how far off the planner's rough board poses (from the nominal rig) were.
    out["board_located_error"] = {
        camera: dict(zip(("rot_deg", "trans_mm"), errors(setup.boards[camera].board2B, truth)))
        for camera, truth in (("local", scene.local_board2B), ("global", scene.global_board2B))
    }
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--json", type=pathlib.Path, required=True)
    parser.add_argument("--seed", type=int, default=20221213)
    parser.add_argument("--poses", type=int, default=20)
    parser.add_argument("--intrinsic-views", type=int, default=20)
    parser.add_argument("--arm-model-error-mm", type=float, default=DEFAULT_ARM_MODEL_ERROR_MM,
                        help="RMS error of the simulated arm's kinematic model; 0 = exact")
    parser.add_argument("--write-calibration", type=pathlib.Path, help="keep the rig-calibration/1 file the tree writes here")
    args = parser.parse_args(argv)
    structlog.configure(wrapper_class=structlog.make_filtering_bound_logger(logging.WARNING))
    result = run(args.seed, args.poses, args.intrinsic_views, args.arm_model_error_mm, args.write_calibration)
    if args.write_calibration is not None:
        print(f"wrote {args.write_calibration}")
    rows = []
    for what in ("G2P", "F2P"):
        for unit, limit in (("rot_deg", TARGETS["rot_deg"]), ("trans_mm", TARGETS["trans_mm"])):
            refined, initial = result[f"{what}_{unit}"], result[f"{what}_{unit}_initial"]
            ok = refined <= limit and refined < initial
            rows.append((f"{what}_{unit}", f"{refined:.4f}", f"{initial:.4f}", f"<= {limit}", "ok" if ok else "MISS"))
    for unit, limit in (("rot_deg", TARGETS["rot_deg"]), ("trans_mm", TARGETS["trans_mm"])):
        refined, initial = result[f"F2P_{unit}_true_poses"], result[f"F2P_{unit}_initial_true_poses"]
        ok = refined <= limit and refined < initial
        rows.append((f"F2P_{unit} (true poses)", f"{refined:.4f}", f"{initial:.4f}", f"<= {limit}", "ok" if ok else "MISS"))
    for name in ("local", "global"):
        value = result[f"focal_rel_err_{name}"]
        rows.append((f"focal_rel_err_{name}", f"{value:.2e}", f"{result[f'focal_rel_err_{name}_opencv']:.2e}", "<= 1e-3",
                     "ok" if value <= TARGETS["focal_rel_err"] else "MISS"))
        rows.append((f"reproj_rms_px_{name}", f"{result[f'reproj_rms_px_{name}']:.4f}", "", "", ""))
    print(f"{'quantity':<28}{'refined':>12}{'OpenCV':>12}{'target':>10}{'':>6}")
    for row in rows:
        print(f"{row[0]:<28}{row[1]:>12}{row[2]:>12}{row[3]:>10}{row[4]:>6}")
    arm = result["arm_reported_error_mm"]
    timings = result["timings"]
    print(f"arm: reported flange pose off the true one by {arm['min']:.2f}-{arm['max']:.2f} mm over the extrinsic poses")
    print(f"poses used: extrinsics {result['extrinsic_poses_used']}, intrinsics local {result['intrinsics_views_local']}, "
          f"global {result['intrinsics_views_global']}")
    print(f"skipped: {len(result['skipped'])}; frames {timings['frames']}, {timings['ticks']} ticks, "
          f"{timings['sim_time_s']:.0f} s simulated, total {timings['total_s']:.1f} s wall")
    for line in result["skipped"]:
        print("  " + line)
    args.json.write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
