"""The real-cell path run against the simulated cell: ur-rtde to ur-sim-controller, cv2.VideoCapture to
ur-sim-cameras' MJPEG streams (with a camera's latency and buffers), an operator; the true error is
scored outside the job, from the camera server's truth log. The session's loopback addresses 80-98 are this module's (tests/addresses.py).
"""

from __future__ import annotations

import re
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from skills.sim.hil import HILCell, station_done_times
from skills.vision.calibration_file import load_calibration
from skills.vision.frames import Frame
from skills.vision.service import VisionService

from addresses import loopback

pytest.importorskip("rtde_control")

ROOT = Path(__file__).resolve().parents[1]
#: The project's task files, copied with the floor's vibration off (set by _quiet_floor_tasks).
TASKS = ROOT / "tasks"
SCENE = TASKS / "line3.scene.yaml"


@pytest.fixture(scope="module", autouse=True)
def _quiet_floor_tasks(tmp_path_factory):
    """The real-cell path on a floor that does not vibrate (``arm_ambient_vibration: false``), for the
    embedded comparison as well. ur-sim-cameras renders a frame again only when the pose moved; a
    vibrating pose moves always, so every frame is a fresh render of 100-300 ms, more than the 150 ms
    latency these tests declare on a loaded 2-core machine, and each late frame is dropped, as a
    fixed-latency camera drops it: no frame would arrive. What these tests check (the protocol, fresh
    frames, the operator) does not depend on the vibration; the embedded cell keeps it."""
    global TASKS, SCENE
    import shutil

    root = tmp_path_factory.mktemp("quiet_floor")
    shutil.copytree(ROOT / "tasks", root / "tasks")
    (root / "trees").symlink_to(ROOT / "trees")  # the task files name ../trees/
    for name in ("line3.scene.yaml", "calibration.scene.yaml"):
        scene = root / "tasks" / name
        text, count = re.subn(r"^error_model: \{profile: realistic\}$", "error_model: {profile: realistic, arm_ambient_vibration: false}",
                              scene.read_text(), flags=re.M)
        assert count == 1, f"{scene}: expected one 'error_model: {{profile: realistic}}' line"
        scene.write_text(text)
    TASKS, SCENE = root / "tasks", root / "tasks" / "line3.scene.yaml"
    yield
    TASKS, SCENE = ROOT / "tasks", ROOT / "tasks" / "line3.scene.yaml"


class _OneFrame:
    def __init__(self, name: str, image: np.ndarray) -> None:
        self.name, self.image = name, image

    def capture(self) -> Frame:
        return Frame(self.image, self.name, 0.0, Frame.digest_of(self.image))


def _grab(url: str, reads: int = 3) -> np.ndarray:
    capture = cv2.VideoCapture(url, cv2.CAP_FFMPEG, [cv2.CAP_PROP_OPEN_TIMEOUT_MSEC, 10000, cv2.CAP_PROP_READ_TIMEOUT_MSEC, 10000])
    try:
        assert capture.isOpened(), url
        image = None
        for _ in range(reads):
            ok, image = capture.read()
            assert ok
        return cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    finally:
        capture.release()


class TestCameraServer:
    """ur-sim-cameras renders the scene from the pose ur-sim-controller publishes, and streams it."""

    def test_streams_show_the_cell_where_the_arm_truly_is(self, tmp_path):
        """From the start pose the global stream shows line 3's targets, decoded by the job's own vision;
        a target seated on the tool appears in the local stream; the truth log scores a pin error."""
        with HILCell(tmp_path, SCENE, 3, loopback(80), loopback(81), latency_ms=0.0) as cell:
            calibration = load_calibration(TASKS / "rig.calibration.yaml")
            models = {name: calibration.cameras[name].camera_model() for name in ("global", "local")}
            image = _grab(cell.url("global"))
            assert image.shape == (2048, 2448)
            seen = VisionService({"global": _OneFrame("global", image)}, models).survey("global")
            assert "010812" in seen.codes
            assert "holding 020812" in cell.hold("020812")
            local = _grab(cell.url("local"), reads=8)
            seen = VisionService({"local": _OneFrame("local", local)}, models).survey("local")
            assert seen.codes == ("020812",)
            assert cell.hold(None) == "holding nothing"
            errors = cell.pin_errors({"020812": time.time()})
            assert np.isfinite(errors["020812"].lateral_mm) and errors["020812"].lateral_mm > 100.0  # the arm is far from it

    def test_a_stream_can_hang_and_close(self, tmp_path):
        """The fault controls a test uses: hang keeps the connection and sends nothing, closed refuses."""
        with HILCell(tmp_path, SCENE, 3, loopback(82), loopback(83), latency_ms=0.0) as cell:
            assert cell.set_stream("local", "closed") == "local: closed"
            capture = cv2.VideoCapture(cell.url("local"), cv2.CAP_FFMPEG, [cv2.CAP_PROP_OPEN_TIMEOUT_MSEC, 3000])
            assert not capture.isOpened()
            with pytest.raises(RuntimeError, match="expected a state among"):
                cell.set_stream("local", "sleepy")


def run_job(task: Path, *arguments: str, timeout: float = 600.0, cwd: Path | None = None):
    import os
    import subprocess
    import sys

    return subprocess.run([sys.executable, "-m", "executive.cli", str(task), *arguments], capture_output=True, text=True,
                          timeout=timeout, cwd=cwd or task.parent, env={**os.environ, "PYTHONPATH": str(ROOT)})


def embedded_lateral(tmp_path: Path, only: list[str]) -> dict[str, float]:
    import json

    summary = tmp_path / "embedded.json"
    arguments = [a for code in only for a in ("--only", code)]
    result = run_job(TASKS / "line3.yaml", *arguments, "--summary-json", str(summary), "--journal", str(tmp_path / "embedded.jsonl"),
                     cwd=tmp_path)
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-2000:]
    return {s["code"]: s["true_lateral_mm"] for s in json.loads(summary.read_text())["stations"]}


def line3_on_the_real_path(tmp_path: Path, hosts: tuple[str, str], only: list[str]) -> None:
    """Line 3 (or some of its stations) on the real-cell path with 150 ms camera latency and 4 buffered
    frames: every station aligns, the line's true lateral error within 1.5x of the embedded run's on the
    same seed (each station under 0.25 mm and 0.1 deg), and no observation was exposed before the motion
    it follows ended."""
    import json

    from executive.campaign.invariants import check_journal
    from executive.run.job import safety_envelope
    from executive.trees.task import load_task

    embedded = embedded_lateral(tmp_path, only)
    with HILCell(tmp_path / "hil", SCENE, 3, *hosts, latency_ms=150.0, buffer_frames=4) as cell:
        task = cell.task_file(TASKS / "line3.yaml", cameras={name: {"latency_ms": 150, "timeout_s": 10} for name in ("global", "local")})
        answers = tmp_path / "operator.txt"
        answers.write_text("\n")  # Enter: go on with the first motion
        summary, journal = tmp_path / "summary.json", tmp_path / "real.jsonl"
        arguments = [a for code in only for a in ("--only", code)]
        result = run_job(task, *arguments, "--operator", str(answers), "--summary-json", str(summary), "--journal", str(journal))
        assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
        stations = json.loads(summary.read_text())["stations"]
        assert [s["aligned"] for s in stations] == [True] * len(only)
        assert all("true_lateral_mm" not in s for s in stations)  # the job knows no truth
        errors = cell.pin_errors(station_done_times(journal))
    assert sorted(errors) == sorted(only)
    real = {code: error.lateral_mm for code, error in errors.items()}
    # The same seed's cell both ways: the errors agree closely (bench/real_path.py); 0.02 mm of room for a
    # station whose embedded error is itself tiny.
    assert sum(real.values()) <= 1.5 * sum(embedded.values()) + 0.02, (real, embedded)
    assert max(real.values()) < 0.25 and max(error.angle_deg for error in errors.values()) < 0.1, (real, embedded)
    found = check_journal(journal, safety_envelope(load_task(task)))
    assert found.observations >= 4 * len(only) and found.stale_frames == [], found.stale_frames[:3]
    assert found.unsafe_commands == []


class TestLine3:
    """Line 3 on the real-cell path."""

    def test_a_station(self, tmp_path):
        """One station (CI's short version of the line)."""
        line3_on_the_real_path(tmp_path, (loopback(84), loopback(85)), ["010812"])

    @pytest.mark.slow
    def test_the_line(self, tmp_path):
        """All three stations."""
        line3_on_the_real_path(tmp_path, (loopback(86), loopback(87)), ["020812", "010812", "031012"])


def run_with_person(cell: HILCell, task: Path, tmp_path: Path, *arguments: str, answers: list[str] | None = None,
                    timeout: float = 600.0):
    """Run a job on the real-cell path with the simulated person answering its operator file."""
    import os
    import subprocess
    import sys

    from skills.sim.hil import SimulatedPerson

    person = SimulatedPerson(cell, tmp_path / "operator.txt", answers)
    with open(tmp_path / "stderr.txt", "w", encoding="utf-8") as stderr:
        process = subprocess.Popen([sys.executable, "-m", "executive.cli", str(task), "--operator", str(person.answers_path), *arguments],
                                   stdout=subprocess.PIPE, stderr=stderr, text=True, cwd=task.parent,
                                   env={**os.environ, "PYTHONPATH": str(ROOT)})
        person.follow(process.stdout)  # the person alone reads the job's console
        try:
            process.wait(timeout=timeout)
        finally:
            process.kill()
            process.wait()
    person.join()
    return process.returncode, "".join(person.lines), (tmp_path / "stderr.txt").read_text(encoding="utf-8"), person


class TestTeaching:
    """Teaching on the real-cell path: a person seats each target, the catalogue gives its measured dots."""

    def test_a_target_is_taught_with_the_operator(self, tmp_path):
        """Two mountings of one target, each seated by the person at its prompt: the entry is close to the
        true aligned pose (scored on the simulator's side), the prompts came in order."""
        from skills import geometry
        from skills.sim.catalogue import write_catalogue
        from skills.sim.cell import build_sim_cell
        from skills.vision.task_table import load_task_table

        scene, seed = TASKS / "line3.scene.yaml", 20221213
        write_catalogue(scene, seed, tmp_path / "catalogue")
        output = tmp_path / "taught.yaml"
        with HILCell(tmp_path / "hil", scene, seed, loopback(88), loopback(89), latency_ms=150.0, buffer_frames=4) as cell:
            task = cell.task_file(TASKS / "teach_line3.yaml", parameters={"targets": ["010812"], "frames": 3, "output": str(output)},
                                  cameras={name: {"latency_ms": 150, "timeout_s": 10} for name in ("global", "local")},
                                  target_catalogue=str(tmp_path / "catalogue"))
            code, out, err, person = run_with_person(cell, task, tmp_path, "--set", "teach_mountings=2")
        assert code == 0, out[-2000:] + err[-2000:]
        seats = [p for p in person.prompts if "seat target" in p]
        assert [("010812" in p, f"mounting {k} of 2" in p) for k, p in enumerate(seats, 1)] == [(True, True)] * 2
        entry = load_task_table(output).entries[0]
        ideal = build_sim_cell(scene, seed).truth_M2P_expected("010812")
        assert np.linalg.norm(entry.M2P_expected[:3, 3] - ideal[:3, 3]) < 1.0
        assert np.degrees(geometry.rotation_angle(geometry.invert(ideal) @ entry.M2P_expected)) < 0.3

    def test_without_an_operator_nothing_moves(self, tmp_path):
        """A teaching task on a robot cell with no operator (no terminal, no file): exit 2 before it connects."""
        import os
        import subprocess
        import sys

        cell = HILCell(tmp_path, TASKS / "line3.scene.yaml", 20221213, loopback(80), loopback(81))  # never started
        task = cell.task_file(TASKS / "teach_line3.yaml", target_catalogue=str(tmp_path))
        result = subprocess.run([sys.executable, "-m", "executive.cli", str(task)], capture_output=True, text=True, timeout=120,
                                stdin=subprocess.DEVNULL, cwd=tmp_path, env={**os.environ, "PYTHONPATH": str(ROOT)})
        assert result.returncode == 2, result.stderr[-2000:]
        assert "--operator" in result.stderr and "Traceback" not in result.stderr


class TestCalibration:
    """Calibration on the real-cell path: the person places the boards, the tree visits its views."""

    def test_a_small_calibration(self, tmp_path):
        """Six views per stage through ur-rtde and the streams: the file is close to the simulator's truth
        (the bounds of the embedded six-view test, tests/test_calibrate_tree.py)."""
        from test_calibrate_tree import check_against_truth

        scene, seed = TASKS / "calibration.scene.yaml", 20221213
        output = tmp_path / "rig.calibration.yaml"
        with HILCell(tmp_path / "hil", scene, seed, loopback(90), loopback(91), latency_ms=150.0, buffer_frames=4) as cell:
            task = cell.task_file(TASKS / "calibrate.yaml", parameters={"intrinsic_views": 6, "extrinsic_poses": 6, "output": str(output)},
                                  cameras={name: {"latency_ms": 150, "timeout_s": 10} for name in ("global", "local")})
            code, out, err, person = run_with_person(cell, task, tmp_path)
        assert code == 0, out[-2000:] + err[-2000:]
        assert any("place the calibration boards" in p for p in person.prompts)
        check_against_truth(output, G2P_bounds=(0.05, 1.0), F2P_bounds=(0.1, 3.0), focal_bound=2e-3, seed=0, task_file="real.yaml")


class TestCellCheck:
    """run-tree --check-cell on the real-cell path."""

    # The camera server renders every frame it streams: well below 1 frame/s on a busy machine, so the
    # frame-rate line would fail on how busy the machine is, not on the cell.
    CAMERAS = {name: {"latency_ms": 150, "timeout_s": 10, "min_frame_rate_hz": 0.05} for name in ("global", "local")}

    def run_check(self, task: Path):
        return run_job(task, "--check-cell", timeout=300)

    def test_the_cell_passes_then_fails_with_a_stream_stopped(self, tmp_path):
        """A ready cell passes; with the local stream closed, the check fails on a line naming that camera."""
        with HILCell(tmp_path / "hil", SCENE, 3, loopback(92), loopback(93), latency_ms=150.0) as cell:
            task = cell.task_file(TASKS / "line3.yaml", cameras=self.CAMERAS)
            ready = self.run_check(task)
            assert ready.returncode == 0, ready.stdout[-3000:] + ready.stderr[-2000:]
            assert "PASS  robot" in ready.stdout and "PASS  local camera" in ready.stdout
            cell.set_stream("local", "closed")
            stopped = self.run_check(task)
        assert stopped.returncode == 2, stopped.stdout[-3000:]
        failed = [line for line in stopped.stdout.splitlines() if line.startswith("FAIL")]
        assert failed and all("local camera" in line for line in failed), failed

    def test_local_control_fails(self, tmp_path):
        """The pendant in local control: the check fails on the remote-control line."""
        with HILCell(tmp_path / "hil", SCENE, 3, loopback(94), loopback(95), latency_ms=150.0,
                     controller_options=("--local-control",)) as cell:
            task = cell.task_file(TASKS / "line3.yaml", cameras=self.CAMERAS)
            result = self.run_check(task)
        assert result.returncode == 2, result.stdout[-3000:]
        failed = [line for line in result.stdout.splitlines() if line.startswith("FAIL")]
        assert failed and all("remote control" in line for line in failed), failed


class TestStationDoneTimes:
    @staticmethod
    def journal(tmp_path: Path, ticks: list[dict]) -> Path:
        import json

        path = tmp_path / "j.jsonl"
        header = {"cell": {"kind": "robot", "wall_clock_origin_epoch_s": 1000.0}}
        path.write_text("\n".join(json.dumps(r) for r in [header, *ticks, {"end": {"ticks": len(ticks)}}]) + "\n")
        return path

    def test_the_start_of_the_tick_after_the_result(self, tmp_path):
        """A station is scored where the arm was as the tick after its result began."""
        ticks = [{"tick": 0, "t": 1.0, "writes": [["n", "/station/010812/result", {}]]}, {"tick": 1, "t": 1.5}]
        assert station_done_times(self.journal(tmp_path, ticks)) == {"010812": 1001.5}

    def test_a_result_in_the_last_tick_is_scored_at_its_last_clock_reading(self, tmp_path):
        """The job ended in the tick that wrote the result (nothing left to move): its last clock reading."""
        calls = [{"n": "x", "c": "clock.now", "r": 2.25}, {"n": "x", "c": "arm.F2B", "r": None}, {"n": "y", "c": "clock.now", "r": 2.5}]
        ticks = [{"tick": 0, "t": 1.0}, {"tick": 1, "t": 2.0, "calls": calls, "writes": [["n", "/station/010812/result", {}]]}]
        assert station_done_times(self.journal(tmp_path, ticks)) == {"010812": 1002.5}
