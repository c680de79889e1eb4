"""line3 through the real ur-rtde client, against the controller simulator in its own process.

The simulator (ur-sim-controller) builds the same simulated arm as the direct simulation; the job's
cameras render from the true pose it publishes. Its addresses are the session's loopback 24-49 (tests/addresses.py).
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from skills.robot.ursim.testing import hang_guard

from addresses import loopback

pytest.importorskip("rtde_control")

ROOT = Path(__file__).resolve().parents[1]
HOST = loopback(24)


# The controller's ports (RTDE, script, dashboard): it is ready once all three accept a connection.
PORTS = (30004, 30003, 29999)
# How long a controller may take to start on a loaded machine before the test gives up (a readiness
# deadline, not a timing claim: a fast start returns at once).
READY_DEADLINE_S = 60.0


def start_controller(host: str, *options: str) -> subprocess.Popen:
    """ur-sim-controller for tasks/line3.yaml's cell on ``host``, 10x faster than real time, once it listens."""
    # Its output goes to a file (a pipe nobody reads would fill and stop it), read when it fails to start.
    log = tempfile.TemporaryFile(mode="w+", encoding="utf-8")  # noqa: SIM115 (closed with the process)
    process = subprocess.Popen([sys.executable, "-m", "skills.sim.ur_controller", "--host", host, str(ROOT / "tasks/line3.yaml"),
                                "--speedup", "10", *options], stdout=log, stderr=subprocess.STDOUT, text=True)
    deadline = time.monotonic() + READY_DEADLINE_S
    waiting = list(PORTS)
    while waiting:
        if process.poll() is not None:
            log.seek(0)
            pytest.fail(f"ur-sim-controller on {host} exited with {process.returncode}: {log.read()[-2000:]}")
        if time.monotonic() > deadline:
            process.kill()
            pytest.fail(f"ur-sim-controller on {host} did not listen on ports {waiting} within {READY_DEADLINE_S:.0f} s")
        try:
            with socket.create_connection((host, waiting[0]), timeout=0.5):
                waiting.pop(0)
        except OSError:
            time.sleep(0.05)
    return process


@pytest.fixture(scope="module")
def controller():
    process = start_controller(HOST)
    yield process
    process.terminate()
    process.wait(timeout=10)


def run_tree(*arguments, timeout=120):
    return subprocess.run([sys.executable, "-m", "executive.cli", str(ROOT / "tasks/line3.yaml"), *arguments],
                          capture_output=True, text=True, timeout=timeout, cwd=ROOT)


def test_a_station_through_ur_rtde(controller, tmp_path):
    """One station aligns through ur-rtde with the accuracy of the direct simulation."""
    with hang_guard(150.0):
        summary = tmp_path / "summary.json"
        result = run_tree("--robot", f"ur://{HOST}", "--only", "010812", "--summary-json", str(summary))
    assert result.returncode == 0, result.stderr[-3000:]
    station = json.loads(summary.read_text())["stations"][0]
    assert station["aligned"] and station["true_lateral_mm"] < 0.2


def test_unreachable_controller_is_a_fault(tmp_path):
    """No controller at the address: exit code 3, a message, no traceback; no hang (the run is bounded by
    a generous slow-machine timeout, not timed: a connection refused on loopback ends it at once)."""
    result = run_tree("--robot", f"ur://{loopback(25)}", "--only", "010812", timeout=180)
    assert result.returncode == 3
    assert "run-tree: robot:" in result.stderr and "Traceback" not in result.stderr


def test_protective_stop_mid_job_is_a_fault(tmp_path):
    """A protective stop during the job: the station fails with the reason, run-tree exits 3, no hang."""
    host = loopback(26)
    process = start_controller(host, "--fault", "protective_stop@move=4")
    try:
        with hang_guard(150.0):
            summary = tmp_path / "summary.json"
            result = run_tree("--robot", f"ur://{host}", "--only", "010812", "--summary-json", str(summary))
        assert result.returncode == 3, result.stdout[-2000:] + result.stderr[-2000:]
        station = json.loads(summary.read_text())["stations"][0]
        assert not station["aligned"]
        assert "protective stop" in result.stderr.lower() and "Traceback" not in result.stderr
    finally:
        process.terminate()
        process.wait(timeout=10)


@pytest.mark.parametrize(("host", "fault"), [(loopback(42), "close_stream@move=4"), (loopback(43), "die@move=4"),
                                             pytest.param(loopback(49), "kill", marks=pytest.mark.slow)])
def test_lost_connection_mid_job_is_a_fault(tmp_path, host, fault):
    """The controller closes the RTDE sockets, or its process dies mid-move (die@move=4), or is killed
    from outside: run-tree reports the lost connection and exits 3; it never crashes (ur-rtde's
    disconnect of a dead client used to abort it)."""
    process = start_controller(host, *(["--fault", fault] if fault != "kill" else []))
    try:
        with hang_guard(150.0):
            job = subprocess.Popen([sys.executable, "-m", "executive.cli", str(ROOT / "tasks/line3.yaml"), "--robot", f"ur://{host}",
                                    "--only", "010812"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path,
                                   env={**os.environ, "PYTHONPATH": str(ROOT)})
            if fault == "kill":
                time.sleep(3.0)  # connecting or under way (the job may even be done on a fast machine)
                process.kill()
            stdout, stderr = job.communicate(timeout=120)
        if fault == "kill" and job.returncode == 0:
            pytest.skip("the job finished before the controller was killed (die@move=4 covers mid-job)")
        assert job.returncode == 3, f"exit {job.returncode}: {stdout[-1500:]} {stderr[-1500:]}"
        # Killed while connecting (a loaded machine) or mid-job: either way a lost connection, exit 3.
        assert "run-tree: robot" in stderr and "connection" in stderr.split("run-tree: robot", 1)[1].lower(), stderr[-1500:]
        assert "Traceback" not in stderr
    finally:
        process.kill()
        process.wait(timeout=10)


MATRIX = [
    # (controller options, expected exit code, text the message must contain)
    (("--fault", "emergency_stop@move=4"), 3, "emergency stop engaged"),
    (("--fault", "power_off@move=4"), 3, "not running"),
    (("--fault", "drop_stream@move=4"), 3, "the data stream dropped"),
    (("--fault", "stall_motion@move=4"), 3, "did not finish within"),
    (("--local-control",), 3, "in local control: switch the pendant to remote control"),
    (("--fieldbus",), 3, "?registers=upper"),
    (("--speed-slider", "30"), 0, ""),
    (("--polyscope", "5.9"), 0, ""),
    (("--polyscope", "5.12"), 0, ""),
]


@pytest.mark.slow
@pytest.mark.parametrize(("options", "code", "text"), MATRIX, ids=[" ".join(m[0]) for m in MATRIX])
def test_run_tree_under_each_controller_behaviour(tmp_path, options, code, text):
    """One station through run-tree under each case of bench/ur.py's fault matrix: exit 3 with a clear
    message (no traceback, no crash), or success where the arm can go on (slider, PolyScope versions)."""
    host = loopback(48)
    process = start_controller(host, *options)
    try:
        with hang_guard(200.0):
            result = subprocess.run([sys.executable, "-m", "executive.cli", str(ROOT / "tasks/line3.yaml"), "--robot", f"ur://{host}",
                                     "--only", "010812"], capture_output=True, text=True, timeout=180, cwd=tmp_path,
                                    env={**os.environ, "PYTHONPATH": str(ROOT)})
        assert result.returncode == code, f"exit {result.returncode}: {result.stdout[-1500:]} {result.stderr[-2000:]}"
        assert text in result.stderr and "Traceback" not in result.stderr, result.stderr[-2000:]
    finally:
        process.kill()
        process.wait(timeout=10)


def test_simulated_cameras_need_the_simulator_truth(tmp_path):
    """A simulated cell with a controller that does not publish the true pose (any real robot): refused
    before any motion, exit 2, with why and what to do."""
    host = loopback(44)
    process = start_controller(host, "--no-truth")
    try:
        result = subprocess.run([sys.executable, "-m", "executive.cli", str(ROOT / "tasks/line3.yaml"), "--robot", f"ur://{host}"],
                                capture_output=True, text=True, timeout=60, cwd=tmp_path, env={**os.environ, "PYTHONPATH": str(ROOT)})
        assert result.returncode == 2, result.stderr[-2000:]
        assert "only ur-sim-controller publishes" in result.stderr and "cell: {kind: robot" in result.stderr
        assert "Traceback" not in result.stderr and "search" not in result.stdout
    finally:
        process.kill()
        process.wait(timeout=10)


@pytest.mark.slow
def test_line3_through_ur_rtde(controller, tmp_path):
    """All three stations align through the real ur-rtde client."""
    summary = tmp_path / "summary.json"
    result = run_tree("--robot", f"ur://{HOST}", "--summary-json", str(summary), timeout=300)
    assert result.returncode == 0, result.stderr[-3000:]
    assert json.loads(summary.read_text())["ok"]


@pytest.mark.slow
def test_line3_at_real_speed(tmp_path):
    """All three stations through ur-rtde with the controller simulator at 1x: wall-clock deadlines meet
    real durations (the default suite runs the job 10x faster)."""
    host = loopback(47)
    process = start_controller(host, "--speedup", "1")
    try:
        summary = tmp_path / "summary.json"
        result = subprocess.run([sys.executable, "-m", "executive.cli", str(ROOT / "tasks/line3.yaml"), "--robot", f"ur://{host}",
                                 "--summary-json", str(summary)], capture_output=True, text=True, timeout=1500, cwd=tmp_path,
                                env={**os.environ, "PYTHONPATH": str(ROOT)})
        assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-3000:]
        stations = json.loads(summary.read_text())["stations"]
        assert len(stations) == 3 and all(s["aligned"] for s in stations)
    finally:
        process.kill()
        process.wait(timeout=10)


class TestRealCellTask:
    """A task for a real cell: `cell: {kind: robot, robot: ur://HOST, cameras: {...}}`. A real cell's job
    asks an operator before its first motion; these runs have no terminal, so a file answers (Enter)."""

    def operator(self, tmp_path) -> list[str]:
        answers = tmp_path / "operator.txt"
        answers.write_text("\n")
        return ["--operator", str(answers)]

    def write(self, tmp_path, cameras: str) -> Path:
        text = (ROOT / "tasks/line3.yaml").read_text()
        text = text.replace("cell: {kind: sim, scene: line3.scene.yaml, seed: 3}", f"cell: {{kind: robot, robot: 'ur://{loopback(28)}', cameras: {cameras}}}")
        for name in ("rig.calibration.yaml", "line3.tasktable.yaml"):
            (tmp_path / name).write_text((ROOT / "tasks" / name).read_text())
        (tmp_path / "trees").mkdir()
        for tree in (ROOT / "trees").glob("*.yaml"):
            (tmp_path / "trees" / tree.name).write_text(tree.read_text())
        path = tmp_path / "real.yaml"
        path.write_text(text.replace("tree: ../trees/job.yaml", "tree: trees/job.yaml"))
        return path

    def test_missing_cameras_is_bad_input(self, tmp_path):
        """Without both cameras configured the job does not start: exit 2 and what is missing."""
        task = self.write(tmp_path, "{global: {device: 0}}")
        result = subprocess.run([sys.executable, "-m", "executive.cli", str(task), *self.operator(tmp_path)], capture_output=True,
                                text=True, timeout=60)
        assert result.returncode == 2 and "needs cameras ['local']" in result.stderr

    def test_genicam_cameras_feed_the_job(self, tmp_path):
        """GenICam cameras (the genicam wheel's demo producer, two devices of one producer) on a robot
        cell: the job runs its search on their frames (a bouncing ball: no target, so exit 1), without
        a traceback. (Timeouts are CameraFaults: tests/test_genicam_camera.py; the demo producer cannot
        be slowed below 1 frame/s, faster than the job captures.)"""
        genicam = pytest.importorskip("genicam", reason="GenICam extra not installed: pip install -e '.[genicam]'")
        pytest.importorskip("harvesters.core", reason="GenICam extra not installed: pip install -e '.[genicam]'")
        cti = Path(genicam.__file__).parent / "viky.cti"
        if not cti.is_file():
            pytest.skip(f"the genicam wheel ships no viky.cti here ({cti})")
        host = loopback(28)
        process = start_controller(host)
        try:
            camera = "{{genicam: {{cti: '{cti}', device: {device}, features: {{PixelFormat: Mono8}}}}}}"
            task = self.write(tmp_path, f"{{global: {camera.format(cti=cti, device=0)}, local: {camera.format(cti=cti, device=1)}}}")
            with hang_guard(120.0):
                result = subprocess.run([sys.executable, "-m", "executive.cli", str(task), "--only", "010812", *self.operator(tmp_path)],
                                        capture_output=True,
                                        text=True, timeout=90, cwd=tmp_path, env={**os.environ, "PYTHONPATH": str(ROOT)})
            assert result.returncode == 1, result.stdout[-1500:] + result.stderr[-2000:]
            assert "camera poses, saw nothing" in result.stdout and "Traceback" not in result.stderr
        finally:
            process.kill()
            process.wait(timeout=10)

    def test_recorded_cameras_and_no_controller_is_a_fault(self, tmp_path):
        """Cameras from recorded files are set up; the unreachable controller then exits 3 with a message."""
        import cv2
        import numpy as np

        (tmp_path / "session").mkdir()
        cv2.imwrite(str(tmp_path / "session" / "g_000.png"), np.zeros((2048, 2448), np.uint8))
        task = self.write(tmp_path, "{global: {files: 'session/g_*.png'}, local: {files: 'session/g_*.png'}}")
        result = subprocess.run([sys.executable, "-m", "executive.cli", str(task), *self.operator(tmp_path)], capture_output=True,
                                text=True, timeout=60)
        assert result.returncode == 3 and "run-tree: robot:" in result.stderr and "Traceback" not in result.stderr

    def test_no_operator_and_no_terminal_exits_2_before_connecting(self, tmp_path):
        """The same task without --operator, stdin not a terminal: exit 2 saying why and what to pass. It
        fails before connecting to the arm (no controller listens at the session's loopback 28: a connection attempt
        would be the robot fault of the test above, exit 3), so before any motion."""
        import cv2
        import numpy as np

        (tmp_path / "session").mkdir()
        cv2.imwrite(str(tmp_path / "session" / "g_000.png"), np.zeros((2048, 2448), np.uint8))
        task = self.write(tmp_path, "{global: {files: 'session/g_*.png'}, local: {files: 'session/g_*.png'}}")
        result = subprocess.run([sys.executable, "-m", "executive.cli", str(task)], capture_output=True, text=True, timeout=60,
                                stdin=subprocess.DEVNULL)
        assert result.returncode == 2, result.stderr
        assert "no operator can answer this real cell's prompts" in result.stderr and "--operator FILE" in result.stderr
        assert "run-tree: robot:" not in result.stderr and "Traceback" not in result.stderr
