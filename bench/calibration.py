"""Benchmark the rig calibration in simulation against the simulator's ground truth.

Usage: ``python bench/calibration.py --json FILE [--seed N] [--poses N] [--intrinsic-views N]
[--arm-model-error-mm X]``

The simulated cell: the default rig on a simulated UR10 (reported poses from the nominal model,
the true arm ~1.5 mm RMS off, ~0.1 mm joint-noise repeatability), two fixed dot boards
(``skills.sim.boards.calibration_scene``). Every measurement comes from rendered 2448 x 2048 frames
(``skills.sim.render``) in which the boards are detected in pixels; the arm's poses are the ones it
REPORTS. Steps:

1. intrinsics of each camera from ``--intrinsic-views`` views of its own board;
2. ``--poses`` poses (default 20) seeing both boards: G2P by AX = ZB (OpenCV LI, then refinement);
   F2P by hand-eye AX = XB on the reported flange poses (OpenCV TSAI, then refinement).

JSON keys: ``G2P_rot_deg``, ``G2P_trans_mm``, ``F2P_rot_deg``, ``F2P_trans_mm`` (refined), the same
with suffix ``_initial`` (OpenCV's answer from the same data: LI for G2P, TSAI for F2P),
``focal_rel_err_local``, ``focal_rel_err_global``, ``reproj_rms_px_local``, ``reproj_rms_px_global``,
plus context (every OpenCV method's error, one-sigma estimates, rejected views, timings).

The hand-eye F2P is computed from the poses the arm REPORTS; the simulated arm's kinematic model
is off by ~1.4 mm (nearly the same offset over the calibration poses), and a constant flange-side
error is indistinguishable from a different F2P, so no hand-eye method can recover the true F2P
from reported poses. ``F2P_*_true_poses`` runs the same pipeline on the arm's true poses
(evaluation only) to show what the method itself achieves; ``--arm-model-error-mm 0`` gives an
arm whose model is exact.
"""

from __future__ import annotations

import os

# One thread everywhere, before numpy loads its BLAS: small least-squares problems on a loaded
# 2-core machine run many times slower with OpenBLAS threads fighting for the cores.
for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

import argparse
import json
import pathlib
import sys
import time

import numpy as np

from skills import geometry
from skills.clock import SimClock
from skills.robot.sim_arm import SimArm
from skills.robot.ur_kinematics import DHParameters, inverse
from skills.sim.boards import calibration_scene
from skills.sim.render import render
from skills.sim.rig import GLOBAL_ORIGIN_F_MM, GLOBAL_TILT_RAD, LOCAL_ORIGIN_F_MM, default_rig
from skills.vision.calibration.board import detect_board
from skills.vision.calibration.handeye import calibrate_hand_eye
from skills.vision.calibration.intrinsics import calibrate_intrinsics
from skills.vision.calibration.poses import BoardView, plan_calibration_poses
from skills.vision.calibration.robot_world import calibrate_G2P
from skills.vision.calibration_file import make_rig_calibration, save_calibration
from skills.vision.camera import CameraModel

TARGETS = {"rot_deg": 0.02, "trans_mm": 0.3, "focal_rel_err": 1e-3}
# Flange looking along base +x, image down = base -z: the boards stand in front of the arm.
F2B_NOMINAL = geometry.make_transform(np.column_stack([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]]), (600.0, 0.0, 700.0))
Q_NEAR = np.array([0.0, -1.6, 1.6, -1.6, -1.6, 0.0])
SPEED_MM_S, ACC_MM_S2 = 250.0, 500.0
# The global board covers a small part of the global view: aim far off so it visits the corners
# (distortion). Measured here: aiming up to 12 deg off covers 40 % of the image cells and leaves G2P
# 0.25 mm off; 25-30 deg cover 65-75 % and leave 0.01-0.06 mm.
AIM_GLOBAL_DEG = 30.0


def errors(estimate: np.ndarray, truth: np.ndarray) -> tuple[float, float]:
    """Rotation (deg) between the two and the distance (mm) between their translations."""
    rotation = np.degrees(geometry.rotation_angle(estimate[:3, :3] @ truth[:3, :3].T))
    return float(rotation), float(np.linalg.norm(estimate[:3, 3] - truth[:3, 3]))


class Cell:
    """The simulated arm, rig and boards; frames rendered from the TRUE flange pose."""

    def __init__(self, seed: int, arm_model_error_mm: float = 1.5) -> None:
        self.rig = default_rig()
        self.scene = calibration_scene(self.rig, F2B_NOMINAL)
        self.clock = SimClock()
        self.rng = np.random.default_rng(seed)
        nominal = DHParameters.ur10()
        q_start = inverse(nominal, F2B_NOMINAL, Q_NEAR)
        if arm_model_error_mm > 0:
            self.arm = SimArm(self.clock, self.rng, q_start, model_error_rms_mm=arm_model_error_mm)
        else:
            self.arm = SimArm(self.clock, self.rng, q_start, dh_true=nominal)
        self.frames = 0

    def reachable(self, F2B: np.ndarray) -> bool | str:
        try:
            inverse(self.arm.dh_nominal, F2B, self.arm.joints(), self.arm.joint_limits)
        except RuntimeError as error:
            return str(error)
        return True

    def move(self, F2B: np.ndarray) -> np.ndarray:
        """Move there and wait; returns the pose the controller reports."""
        handle = self.arm.move_linear(F2B, SPEED_MM_S, ACC_MM_S2)
        while not handle.done():
            self.clock.advance(0.05)
        self.clock.advance(0.2)  # settle
        return self.arm.F2B()

    def capture(self, name: str) -> np.ndarray:
        camera = self.rig.camera(name)
        C2B = self.arm.true_F2B() @ self.rig.C2F(name)
        self.frames += 1
        return render(camera, geometry.invert(C2B), self.scene.discs_seen_from(C2B), np.random.default_rng((7, self.frames)))


def nominal_setup():
    """What the planner knows: nominal lenses and mounting (no ground truth)."""
    local = CameraModel.from_lens("local", 8.0, 300.0)
    global_ = CameraModel.from_lens("global", 6.0, 1500.0)
    F2P = geometry.invert(geometry.make_transform(np.eye(3), LOCAL_ORIGIN_F_MM))
    F2G = geometry.invert(geometry.from_rotvec((0.0, GLOBAL_TILT_RAD, 0.0), GLOBAL_ORIGIN_F_MM))
    return local, global_, F2P, F2G


def run(seed: int, n_poses: int, n_intrinsic: int, arm_model_error_mm: float = 1.5, log=print, keep_data: bool = False) -> dict:
    """One simulated calibration; ``keep_data`` adds the raw detections and cell under ``_data``."""
    started = time.perf_counter()
    cell = Cell(seed, arm_model_error_mm)
    rng = np.random.default_rng(seed + 1)
    local_nominal, global_nominal, F2P_nominal, F2G_nominal = nominal_setup()
    scene = cell.scene
    plates = [(scene.local_board, scene.local_board2B), (scene.global_board, scene.global_board2B)]
    out: dict = {"seed": seed, "poses": n_poses, "intrinsic_views": n_intrinsic, "arm_model_error_rms_mm": arm_model_error_mm, "skipped": []}

    # 1. Intrinsics: each camera sweeps its own board (tilts about a point between camera and board).
    intrinsics = {}
    timings = {"detect_s": 0.0, "render_s": 0.0}
    for name, camera, F2C, board, board2B, pivot, aim in (
        ("local", local_nominal, F2P_nominal, scene.local_board, scene.local_board2B, 150.0, 12.0),
        ("global", global_nominal, F2G_nominal, scene.global_board, scene.global_board2B, 300.0, AIM_GLOBAL_DEG),
    ):
        plan = plan_calibration_poses(
            board2B, camera, F2C, n=n_intrinsic, rng=rng, reach_check=cell.reachable, board=board,
            max_aim_rad=np.radians(aim), pivot_mm=pivot, occluders=plates,
        )
        out["skipped"] += [f"{name} intrinsics: {s.reason}" for s in plan.skipped]
        views = []
        for pose in plan.poses:
            cell.move(pose.F2B)
            t0 = time.perf_counter()
            image = cell.capture(name)
            t1 = time.perf_counter()
            views.append(detect_board(image, board))
            timings["render_s"] += t1 - t0
            timings["detect_s"] += time.perf_counter() - t1
        result = calibrate_intrinsics(board, views, (camera.width, camera.height))
        intrinsics[name] = result
        for r in result.rejected:
            out["skipped"].append(f"{name} intrinsics view {r.index}: {r.reason}")
        log(f"{name} intrinsics: {len(result.used)} views, RMS {result.rms_px:.4f} px, coverage {result.coverage:.2f}")
    local_camera = intrinsics["local"].camera_model("local", local_nominal)
    global_camera = intrinsics["global"].camera_model("global", global_nominal)

    # 2. Extrinsics: poses that keep both boards in view.
    plan = plan_calibration_poses(
        scene.local_board2B, local_nominal, F2P_nominal, n=n_poses, rng=rng, reach_check=cell.reachable,
        board=scene.local_board, also_visible=[BoardView(scene.global_board, scene.global_board2B, global_nominal, F2G_nominal)],
        occluders=plates,
    )
    out["skipped"] += [f"extrinsics: {s.reason}" for s in plan.skipped]
    local_points, global_points, F2B_reported, F2B_true = [], [], [], []
    for k, pose in enumerate(plan.poses):
        reported = cell.move(pose.F2B)
        local = detect_board(cell.capture("local"), scene.local_board)
        far = detect_board(cell.capture("global"), scene.global_board)
        if not (local.ok and far.ok):
            out["skipped"].append(f"extrinsics pose {k}: local {local.reason or 'ok'}, global {far.reason or 'ok'}")
            continue
        local_points.append(local.points_px)
        global_points.append(far.points_px)
        F2B_reported.append(reported)
        F2B_true.append(cell.arm.true_F2B())
    t0 = time.perf_counter()
    g2p = calibrate_G2P(scene.local_board, local_points, local_camera, scene.global_board, global_points, global_camera, "LI")
    t1 = time.perf_counter()
    pixel_sigma = intrinsics["local"].rms_px / np.sqrt(2.0)
    f2p = calibrate_hand_eye(scene.local_board, local_points, local_camera, F2B_reported, "TSAI", pixel_sigma_px=pixel_sigma)
    t2 = time.perf_counter()

    rig = cell.rig
    f2p_true_poses = calibrate_hand_eye(scene.local_board, local_points, local_camera, F2B_true, "TSAI", pixel_sigma_px=pixel_sigma)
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
    out["reproj_rms_px_local"] = intrinsics["local"].rms_px
    out["reproj_rms_px_global"] = intrinsics["global"].rms_px
    out["extrinsic_poses_used"] = len(local_points)
    out["G2P_start_method"] = g2p.start_method
    out["G2P_by_method"] = {m: dict(zip(("rot_deg", "trans_mm"), errors(T, rig.G2P))) for m, T in g2p.G2P_by_method.items()}
    out["F2P_by_method"] = {m: dict(zip(("rot_deg", "trans_mm"), errors(T, rig.F2P))) for m, T in f2p.F2P_by_method.items()}
    out["G2P_std"] = {"rot_deg": g2p.G2P_std.rotation_deg, "trans_mm": g2p.G2P_std.translation_total_mm}
    out["F2P_std"] = {"rot_deg": f2p.F2P_std.rotation_deg, "trans_mm": f2p.F2P_std.translation_total_mm}
    out["G2P_rms_px"] = {"local": g2p.rms_px_local, "global": g2p.rms_px_global}
    out["F2P_rms_px"] = f2p.rms_px
    out["G2P_opencv_failures"] = list(g2p.failures)
    # Context: the arm's own error over these poses (reported vs true flange pose).
    arm_error = [errors(r, t)[1] for r, t in zip(F2B_reported, F2B_true)]
    out["arm_reported_error_mm"] = {"mean": float(np.mean(arm_error)), "min": float(np.min(arm_error)), "max": float(np.max(arm_error))}
    if keep_data:
        out["_data"] = {"local_points": local_points, "global_points": global_points, "F2B_reported": F2B_reported,
                        "F2B_true": F2B_true, "cell": cell, "intrinsics": intrinsics, "local_camera": local_camera, "global_camera": global_camera,
                        "G2P": g2p, "F2P": f2p}
    timings.update({"G2P_s": t1 - t0, "F2P_s": t2 - t1, "total_s": time.perf_counter() - started, "frames": cell.frames})
    out["timings"] = timings
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--json", type=pathlib.Path, required=True)
    parser.add_argument("--seed", type=int, default=20221213)
    parser.add_argument("--poses", type=int, default=20)
    parser.add_argument("--intrinsic-views", type=int, default=20)
    parser.add_argument("--arm-model-error-mm", type=float, default=1.5, help="RMS error of the simulated arm's kinematic model; 0 = exact")
    parser.add_argument("--write-calibration", type=pathlib.Path, help="also write the result as a rig-calibration/1 file")
    args = parser.parse_args(argv)
    result = run(args.seed, args.poses, args.intrinsic_views, args.arm_model_error_mm, keep_data=args.write_calibration is not None)
    data = result.pop("_data", None)
    if args.write_calibration is not None:
        calibration = make_rig_calibration(
            data["intrinsics"]["local"], data["intrinsics"]["global"], data["G2P"], data["F2P"],
            date="simulation", seed=args.seed, notes=f"bench/calibration.py, simulated cell, arm model error {args.arm_model_error_mm} mm RMS",
        )
        save_calibration(args.write_calibration, calibration)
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
        rows.append((f"focal_rel_err_{name}", f"{value:.2e}", f"{result[f'focal_rel_err_{name}_opencv']:.2e}", "<= 1e-3", "ok" if value <= TARGETS["focal_rel_err"] else "MISS"))
        rows.append((f"reproj_rms_px_{name}", f"{result[f'reproj_rms_px_{name}']:.4f}", "", "", ""))
    print(f"{'quantity':<28}{'refined':>12}{'OpenCV':>12}{'target':>10}{'':>6}")
    for row in rows:
        print(f"{row[0]:<28}{row[1]:>12}{row[2]:>12}{row[3]:>10}{row[4]:>6}")
    arm = result["arm_reported_error_mm"]
    print(f"arm: reported flange pose off the true one by {arm['min']:.2f}-{arm['max']:.2f} mm over the extrinsic poses")
    print(f"poses used: extrinsics {result['extrinsic_poses_used']}, intrinsics local {result['intrinsics_views_local']}, global {result['intrinsics_views_global']}")
    print(f"skipped: {len(result['skipped'])}; frames {result['timings']['frames']}, total {result['timings']['total_s']:.1f} s")
    for line in result["skipped"]:
        print("  " + line)
    args.json.write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
