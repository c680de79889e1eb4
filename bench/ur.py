"""Benchmark the ur-rtde backend against the controller simulator.

``python bench/ur.py --json FILE``

- ``move_overhead_ms``: per short move, wall time from ``move_linear`` to ``done()`` minus the move's
  simulated motion time (the simulator runs in real time here), median over the moves;
  ``command_ms`` is the ``move_linear`` call alone (the reach check and the moveL handshake).
- ``job_ok`` / ``true_err_mm_max``: ``run-tree tasks/line3.yaml --robot ur://127.0.0.2`` against
  ``ur-sim-controller``, if run-tree offers ``--robot``; otherwise null (with the reason in ``notes``).
  ``transit_joint_moves``: the joint moves (``arm.move_joint``) in that job's journal.
- ``fault_matrix``: ``{case: "ok" | "failed: ..."}``, each case (a controller behaviour: dropped or
  closed stream, killed controller, protective stop unlocked too early then after 5 s, e-stop, power
  off, remote control off, slider 10/30/100 %, PolyScope 5.9 and 5.12, fieldbus, stalled motion) run
  in a process of its own against its own simulator, so a crash or a hang shows as a failed case.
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
MATRIX_HOST = "127.0.0.32"
SPEED, ACC = 200.0, 1000.0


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


# --- the fault matrix ---------------------------------------------------------------------------------


def _finish(handle, timeout_s: float = 20.0):
    deadline = time.monotonic() + timeout_s
    while not handle.done():
        if time.monotonic() > deadline:
            msg = f"the move did not end within {timeout_s} s"
            raise RuntimeError(msg)
        time.sleep(0.002)
    return handle.result()


def _shifted(F2B: np.ndarray, dz: float = 0.0, dx: float = 0.0) -> np.ndarray:
    out = F2B.copy()
    out[:3, 3] += (dx, 0.0, dz)
    return out


def _expect(condition: bool, what: str) -> None:
    if not condition:
        raise AssertionError(what)


def _expect_raises(kind: type, text: str, call) -> str:
    try:
        call()
    except kind as error:
        _expect(text in str(error), f"{kind.__name__} without {text!r}: {error}")
        return str(error)
    except Exception as error:  # noqa: BLE001 - reported as the case's failure
        raise AssertionError(f"expected {kind.__name__} ({text!r}), got {type(error).__name__}: {error}") from None
    raise AssertionError(f"expected {kind.__name__} ({text!r}), nothing raised")


def run_case(case: str, host: str) -> str:
    """One matrix case against a fresh simulator (4x speed-up); returns what happened, raises if wrong."""
    from skills.robot import ur_rtde_arm as ur
    from skills.robot.arm import MotionStatus, UnreachablePose
    from skills.robot.ur_kinematics import DHParameters

    options: dict = {"speedup": 4.0}
    if case.startswith("polyscope_"):
        major, minor = (int(v) for v in case.split("_")[1].split("."))
        options["controller_version"] = (major, minor, 0, 0)
    if case == "fieldbus_on":
        options["fieldbus"] = True
    if case == "remote_control_off":
        options["remote_control"] = False
    if case.startswith("slider_"):
        options["speed_slider"] = int(case.split("_")[1]) / 100.0
    with SimulatorProcess(host, functools.partial(ur10_sim_arm, seed=5), **options) as sim:
        if case == "remote_control_off":
            return _expect_raises(ur.RemoteControlOff, "switch the pendant to remote control", lambda: URRTDEArm(host))
        if case == "fieldbus_on":
            _expect_raises(ur.ControllerBusy, "?registers=upper", lambda: URRTDEArm(host))
            arm = URRTDEArm.from_uri(f"ur://{host}?registers=upper")
        else:
            arm = URRTDEArm(host, path_model=DHParameters.ur10())
        try:
            here = arm.F2B()
            if case.startswith("slider_"):
                arm.motion_timeout_factor, arm.motion_timeout_margin_s = 1.5, 0.3
                result = _finish(arm.move_linear(_shifted(here, dz=60.0), SPEED, ACC), 60.0)
                _expect(result.status is MotionStatus.REACHED, f"ended {result.status.value}: {result.message}")
                return "reached"
            if case.startswith("polyscope_"):
                _expect(_finish(arm.move_linear(_shifted(here, dz=-20.0), SPEED, ACC)).status is MotionStatus.REACHED, "not reached")
                return _expect_raises(UnreachablePose, "", lambda: arm.move_linear(_shifted(arm.F2B(), dx=2000.0), SPEED, ACC))
            if case == "fieldbus_on":
                _expect(_finish(arm.move_linear(_shifted(here, dz=-20.0), SPEED, ACC)).status is MotionStatus.REACHED, "not reached")
                return "reached on registers 24-47"
            if case == "stalled_motion":
                arm.motion_timeout_factor, arm.motion_timeout_margin_s = 1.5, 0.3
                sim.stall_motion(True)
                result = _finish(arm.move_linear(_shifted(here, dz=20.0), SPEED, ACC))
                _expect(result.status is MotionStatus.FAULT and isinstance(arm.fault, ur.MotionTimeout), result.message)
                return result.message
            handle = arm.move_linear(_shifted(here, dz=80.0), SPEED, ACC)
            time.sleep(0.05)
            if case == "dropped_stream_kept":
                sim.drop_stream(True)
            elif case == "dropped_stream_closed":
                sim.close_stream(True)
            elif case == "controller_killed":
                sim._process.kill()
            elif case.startswith("protective_stop"):
                sim.protective_stop()
            elif case == "emergency_stop":
                sim.emergency_stop()
            elif case == "power_off":
                sim.call("power_off")
            result = _finish(handle)
            _expect(result.status is MotionStatus.FAULT, f"the move ended {result.status.value}: {result.message}")
            if case == "controller_killed":
                arm.close()
                return _expect_raises(ur.ControllerUnreachable, "cannot reach", arm.reset)
            if case == "dropped_stream_kept":
                sim.drop_stream(False)
            if case == "dropped_stream_closed":
                sim.close_stream(False)
            if case == "protective_stop_unlock_early":
                return _expect_raises(ur.ProtectiveStop, "cannot be unlocked yet", arm.reset)
            if case == "protective_stop_after_5s":
                sim.wait_for_time(sim.call("_protective_stop_time") + 5.0)
            if case == "emergency_stop":
                _expect_raises(ur.EmergencyStop, "still engaged", arm.reset)
                sim.release_emergency_stop()
                time.sleep(0.05)
            arm.reset()
            after = _finish(arm.move_linear(_shifted(arm.F2B(), dz=-20.0), SPEED, ACC))
            _expect(after.status is MotionStatus.REACHED, f"after reset: {after.status.value}: {after.message}")
            return f"{result.message}; after reset: reached"
        finally:
            arm.close()


MATRIX = ("dropped_stream_kept", "dropped_stream_closed", "controller_killed", "protective_stop_unlock_early",
          "protective_stop_after_5s", "emergency_stop", "power_off", "remote_control_off", "slider_10", "slider_30",
          "slider_100", "polyscope_5.9", "polyscope_5.12", "fieldbus_on", "stalled_motion")


def fault_matrix(cases: tuple[str, ...] = MATRIX, timeout_s: float = 90.0) -> dict[str, str]:
    """Each case in a child process (``bench/ur.py --case NAME``): ``ok`` or ``failed: ...``."""
    results = {}
    for case in cases:
        try:
            child = subprocess.run([sys.executable, __file__, "--case", case], capture_output=True, text=True, timeout=timeout_s, cwd=ROOT)
        except subprocess.TimeoutExpired:
            results[case] = f"failed: no answer within {timeout_s:.0f} s (hang)"
            continue
        lines = [line for line in child.stdout.splitlines() if line.startswith("case: ")]
        if child.returncode == 0 and lines:
            results[case] = "ok"
        else:
            detail = lines[-1][len("case: "):] if lines else child.stderr.strip().splitlines()[-1:] or [""]
            results[case] = f"failed: exit {child.returncode}: {detail if isinstance(detail, str) else detail[0]}"[:300]
    return results


def run_job(speedup: float, timeout_s: float) -> tuple[bool | None, float | None, str]:
    """line3 through ur-rtde, if run-tree supports --robot; returns (ok, max true error mm, note)."""
    help_text = subprocess.run(["run-tree", "--help"], capture_output=True, text=True, timeout=60).stdout
    if "--robot" not in help_text:
        return None, None, "run-tree has no --robot option yet: line3 through ur-rtde not run"
    task = ROOT / "tasks" / "line3.yaml"
    simulator = subprocess.Popen([sys.executable, "-m", "skills.sim.ur_controller", "--host", JOB_HOST, "--speedup", str(speedup), str(task)],
                                 stderr=subprocess.PIPE, text=True, cwd=ROOT, env={**__import__("os").environ, "PYTHONPATH": str(ROOT)})
    try:
        line = simulator.stderr.readline() if simulator.stderr else ""
        if "listening" not in line:
            return None, None, f"ur-sim-controller did not start: {line.strip()}"
        with tempfile.TemporaryDirectory() as folder:
            summary_path = Path(folder) / "summary.json"
            job = subprocess.run(
                [sys.executable, "-m", "executive.cli", str(task), "--robot", f"ur://{JOB_HOST}", "--summary-json", str(summary_path)],
                capture_output=True, text=True, timeout=timeout_s, cwd=folder,
                env={**__import__("os").environ, "PYTHONPATH": str(ROOT)},
            )
            if not summary_path.exists():
                return False, None, f"run-tree exited {job.returncode} without a summary: {job.stderr.strip()[-300:]}"
            summary = json.loads(summary_path.read_text())
            journals = list(Path(folder).glob("runs/*.jsonl"))
            run_job.transit_joint_moves = sum(p.read_text().count('"c":"arm.move_joint"') for p in journals) if journals else None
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
    parser.add_argument("--skip-matrix", action="store_true")
    parser.add_argument("--matrix", help="comma-separated cases of the fault matrix (default all)")
    parser.add_argument("--case", help=argparse.SUPPRESS)  # one matrix case, in the child process
    args = parser.parse_args()
    if args.case:
        try:
            print(f"case: {run_case(args.case, MATRIX_HOST)}", flush=True)
        except Exception as error:  # noqa: BLE001 - the parent reports it
            print(f"case: {type(error).__name__}: {error}", flush=True)
            return 1
        return 0

    figures: dict[str, object] = measure_moves(args.moves, args.step_mm, args.speed, args.acc)
    if args.skip_job:
        ok, error, note = None, None, "skipped (--skip-job)"
    else:
        ok, error, note = run_job(args.job_speedup, args.job_timeout)
    figures.update({"job_ok": ok, "true_err_mm_max": error, "notes": note, "target_move_overhead_ms": 20.0,
                    "transit_joint_moves": getattr(run_job, "transit_joint_moves", None)})
    if not args.skip_matrix:
        figures["fault_matrix"] = fault_matrix(tuple(args.matrix.split(",")) if args.matrix else MATRIX)

    print(f"{'figure':<24}{'value':>12}")
    for key in ("move_overhead_ms", "move_overhead_ms_p90", "command_ms", "motion_ms", "moves", "job_ok", "true_err_mm_max",
                "transit_joint_moves"):
        value = figures[key]
        text = f"{value:.2f}" if isinstance(value, float) else str(value)
        print(f"{key:<24}{text:>12}")
    for case, outcome in figures.get("fault_matrix", {}).items():
        print(f"fault {case:<30} {outcome}")
    print(f"notes: {note}")
    if args.json:
        Path(args.json).write_text(json.dumps(figures, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
