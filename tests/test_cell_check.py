"""``run-tree --check-cell``: the checklist on the simulated cell and on a robot cell (the real ur-rtde
client against ur-sim-controller in its own process, cameras from recorded image files), the robot
judged from its status, and the image measures. Nothing may move in any case.

The session's loopback addresses 60-62 are this module's own (tests/addresses.py).
"""

from __future__ import annotations

import io
import shutil
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

import executive.cli as cli
from executive.run.cell_check import FAIL, NOTE, PASS, Checklist, _judge_robot
from executive.trees.task import load_task
from skills.robot.arm import ArmStatus
from skills.robot.sim_arm import SimArm
from skills.robot.ursim.testing import hang_guard
from skills.vision.image_quality import clipped_shares, edge_blur_px, image_quality, time_per_frame_s

from addresses import loopback

ROOT = Path(__file__).resolve().parents[1]
LINE3 = ROOT / "tasks" / "line3.yaml"
HOST = loopback(60)
LOCAL_CONTROL_HOST = loopback(61)
NOBODY_HOST = loopback(62)  # no controller listens here


def lines_of(text: str, status: str, item: str) -> list[str]:
    """The checklist lines with this status and item."""
    return [line for line in text.splitlines() if line.startswith(f"{status}  {item} ")]


def run_check(*arguments: str, capsys) -> tuple[int, str]:
    code = cli.main(["--check-cell", *arguments])
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err
    return code, captured.out


# --- the image measures ----------------------------------------------------------------------------
def dots_image(blur_px: float = 0.0, seed: int = 0) -> np.ndarray:
    """Bright dots on a dark background with grey-level noise sigma 2, blurred by ``blur_px``."""
    rng = np.random.default_rng(seed)
    image = np.full((480, 640), 20.0)
    for _ in range(30):
        centre = (int(rng.uniform(30, 610)), int(rng.uniform(30, 450)))
        cv2.circle(image, centre, int(rng.uniform(8, 18)), 200, -1, lineType=cv2.LINE_AA)
    if blur_px > 0:
        image = cv2.GaussianBlur(image, (0, 0), blur_px)
    return np.clip(image + rng.normal(0.0, 2.0, image.shape), 0, 255).astype(np.uint8)


class TestImageQuality:
    def test_clipped_shares_count_pixels_at_both_ends(self):
        """A quarter of the pixels at 0 and a tenth at 255 read as 0.25 and 0.10."""
        image = np.full((10, 20), 100, np.uint8)
        image[:, :5] = 0
        image[0, 5:] = 255
        image[1, 5:10] = 255
        assert clipped_shares(image) == pytest.approx((0.25, 0.10))

    def test_full_scale_of_a_12_bit_camera(self):
        """A 12-bit frame in 16 bits is clipped at 4095 when told, not at 65535."""
        image = np.array([[0, 4095, 2000, 65535]], np.uint16)
        assert clipped_shares(image, full_scale=4095) == pytest.approx((0.25, 0.5))
        assert clipped_shares(image) == pytest.approx((0.25, 0.25))

    def test_edge_blur_tells_sharp_from_blurred(self):
        """Sharp dots read below 1 px of blur; 2 and 4 px of Gaussian blur read near 2 and 4 px, in order."""
        sharp, _ = edge_blur_px(dots_image(0.0))
        two, _ = edge_blur_px(dots_image(2.0))
        four, _ = edge_blur_px(dots_image(4.0))
        assert sharp < 1.0
        assert 1.5 < two < 3.0 and 3.0 < four < 5.5
        assert sharp < two < four

    def test_no_edges_gives_no_focus_measure(self):
        """Noise alone, or a black frame (a lens cap), has no edges to judge focus on."""
        rng = np.random.default_rng(1)
        noise = np.clip(30 + rng.normal(0, 2, (300, 400)), 0, 255).astype(np.uint8)
        assert edge_blur_px(noise)[0] is None
        black = image_quality(np.zeros((300, 400), np.uint8))
        assert black.edge_blur_px is None and black.clipped_low_share == 1.0

    def test_a_colour_image_is_refused(self):
        """A 3-channel image is an error that says what was expected and what came."""
        with pytest.raises(ValueError, match=r"expected a 2-D grey image.*shape \(4, 4, 3\)"):
            clipped_shares(np.zeros((4, 4, 3), np.uint8))

    def test_time_per_frame_is_the_median_interval(self):
        """The median of the intervals between capture ends; None with one capture."""
        assert time_per_frame_s([0.0, 0.1, 0.2, 0.9]) == pytest.approx(0.1)
        assert time_per_frame_s([1.0]) is None


# --- the robot's lines from its status -------------------------------------------------------------
def ur_status(**changes) -> ArmStatus:
    values = dict(backend="ur-rtde", address="127.0.0.99", controller_version="5.11.1.108318", robot_mode="RUNNING",
                  safety_mode="NORMAL", powered=True, runtime_state="STOPPED", robot_model="UR10", remote_control=True,
                  speed_slider=1.0, payload_kg=1.6, payload_cog_mm=(0.0, 0.0, 70.0), tcp_offset_mm=(0.0, 0.0, 0.0),
                  tcp_rotation_deg=(0.0, 0.0, 0.0))
    values.update(changes)
    return ArmStatus(**values)


def judged(status: ArmStatus, **parameters) -> list[tuple[str, str]]:
    task = load_task(LINE3)
    task = type(task)(**{**task.__dict__, "parameters": {**task.parameters, **parameters}})
    checklist = Checklist(io.StringIO())
    _judge_robot(checklist, status, task)
    return [(line.status, line.text) for line in checklist.lines]


def line_about(lines: list[tuple[str, str]], prefix: str) -> tuple[str, str]:
    return next(line for line in lines if line[1].startswith(prefix))


class TestRobotLines:
    def test_a_ready_controller_passes_every_line(self):
        """Running, normal, remote, full slider, the task's payload, the flange as TCP: no FAIL."""
        lines = judged(ur_status())
        assert all(status != FAIL for status, _ in lines), lines
        assert line_about(lines, "payload")[0] == PASS and line_about(lines, "TCP")[0] == PASS

    @pytest.mark.parametrize(("change", "prefix", "text"), [
        ({"robot_mode": "IDLE"}, "robot mode", "expected RUNNING"),
        ({"powered": False, "robot_mode": "POWER_OFF"}, "power", "power: off"),
        ({"safety_mode": "PROTECTIVE_STOP"}, "safety mode", "expected NORMAL"),
        ({"remote_control": False}, "remote control", "remote control: off"),
        ({"speed_slider": 0.05}, "speed slider", "below the task's minimum 10%"),
        ({"payload_kg": 0.0}, "payload", "the controller has 0.00 kg at (0, 0, 70) mm, the task 1.60 kg"),
        ({"payload_cog_mm": (0.0, 0.0, 20.0)}, "payload", "one is wrong"),
    ])
    def test_each_unready_state_fails_its_line(self, change, prefix, text):
        """Each state a first job cannot start from (or should not) fails its own line, saying what to do."""
        status, message = line_about(judged(ur_status(**change)), prefix)
        assert status == FAIL and text in message

    def test_the_task_sets_the_slider_bounds(self):
        """speed_slider_min lets a cell run at 5 %; speed_slider_max refuses a full slider."""
        assert line_about(judged(ur_status(speed_slider=0.05), speed_slider_min=0.05), "speed slider")[0] == PASS
        assert line_about(judged(ur_status(), speed_slider_max=0.5), "speed slider")[0] == FAIL

    def test_what_the_controller_does_not_report_is_a_note(self):
        """A CB3 without payload fields and remote control: notes, not failures; another TCP is a note."""
        status = ur_status(controller_version="3.10.0.0", remote_control=None, payload_kg=None, payload_cog_mm=None,
                           tcp_offset_mm=(0.0, 0.0, 150.0),
                           notes=("remote control: a CB3 controller has no remote control mode",
                                  "payload: not reported by this controller (unable to get state data for specified key: payload)"))
        lines = judged(status)
        assert all(s != FAIL for s, _ in lines), lines
        assert line_about(lines, "remote control") == (NOTE, "remote control: a CB3 controller has no remote control mode")
        assert line_about(lines, "payload")[0] == NOTE and line_about(lines, "TCP")[0] == NOTE
        assert line_about(lines, "controller version")[0] == NOTE  # no inverse kinematics before 3.15


# --- the simulated cell ------------------------------------------------------------------------------
def test_simulated_line3_passes_and_moves_nothing(monkeypatch, capsys):
    """run-tree --check-cell tasks/line3.yaml: exit 0, passing lines for the robot, both cameras and the
    files, said to be simulated; the arm is never commanded."""

    def refuse(*args, **kwargs):
        raise AssertionError("the cell check commanded the arm")

    for method in ("move_linear", "move_joint", "start_joint_path", "stop"):
        monkeypatch.setattr(SimArm, method, refuse)
    code, out = run_check(str(LINE3), capsys=capsys)
    assert code == 0, out
    assert "simulated cell" in out.splitlines()[0] and "the simulated cell is ready" in out.splitlines()[-1]
    assert not [line for line in out.splitlines() if line.startswith(FAIL)], out
    for item, check in (("robot", "robot mode: RUNNING"), ("global camera", "frames:"), ("local camera", "frames:"),
                        ("files", "calibration:"), ("files", "task table:")):
        assert any(check in line for line in lines_of(out, PASS, item)), (item, check, out)
    assert any("in view: coded targets" in line for line in lines_of(out, PASS, "global camera"))


class TestCameraLines:
    @staticmethod
    def check_local_camera(monkeypatch, camera) -> list[tuple[str, str]]:
        """The lines of the local camera's check on a robot cell whose camera opens as ``camera``, with the
        check's own capture bound at 0.2 s."""
        import executive.run.cell_check as cell_check

        monkeypatch.setattr(cell_check, "camera_from_config", lambda name, config, base, clock: camera)
        monkeypatch.setattr(cell_check, "CAPTURE_TIMEOUT_S", 0.2)
        task = load_task(LINE3)
        cell = type(task.cell)("robot", robot="ur://127.0.0.99", cameras={"local": {"device": "http://127.0.0.99:8080/stream"}})
        task = type(task)(**{**task.__dict__, "cell": cell})
        checklist = Checklist(io.StringIO())
        cell_check._check_camera(checklist, "local", task, None, None, cell_check.WallClock())
        return [(line.status, line.text) for line in checklist.lines]

    def test_a_camera_that_gives_no_frame_in_time_fails_by_name(self, monkeypatch):
        """A camera that opens but whose capture hangs: one FAIL line naming the camera, its source and
        the timeout; the check does not wait for it."""
        released = threading.Event()

        class Hanging:
            def capture(self):
                released.wait(5.0)

            def close(self):
                released.set()

        assert self.check_local_camera(monkeypatch, Hanging()) == [
            (PASS, "opens: device http://127.0.0.99:8080/stream"),
            (FAIL, "frames: no frame within 0.2 s (device http://127.0.0.99:8080/stream)"),
        ]
        assert released.is_set()  # closed after the failure

    def test_a_capture_within_the_cameras_own_timeout_is_not_a_hang(self, monkeypatch):
        """A camera with ``timeout_s`` 2 whose frames take 0.4 s passes the frames line although the check's
        own bound is 0.2 s: a slow camera (or a camera simulator on a busy machine) is not a hung one."""
        from executive.run import cell_check

        class Slow:
            timeout_s = 2.0

            def capture(self):
                time.sleep(0.4)
                return type("Frame", (), {"image": np.zeros((8, 8), np.uint8)})()

        monkeypatch.setattr(cell_check, "CAPTURES", 1)
        assert (PASS, "frames: 1 of 1 delivered") in self.check_local_camera(monkeypatch, Slow())


# --- a robot cell: ur-sim-controller in its own process -------------------------------------------
class Controller:
    """ur-sim-controller for line3's cell on ``host`` (debug log: every command and move is logged),
    its output read as it comes so the pipe never fills."""

    def __init__(self, host: str, *options: str) -> None:
        self.host = host
        self.output: list[str] = []
        self.process = subprocess.Popen(
            [sys.executable, "-m", "skills.sim.ur_controller", "--host", host, str(LINE3), "--speedup", "10",
             "--log-level", "debug", *options],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=ROOT)
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in self.process.stdout:
            self.output.append(line.rstrip("\n"))

    def wait_until_listening(self, timeout_s: float = 30.0) -> Controller:
        """Poll the RTDE port until it accepts (a deadline, no fixed sleep); returns self."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.process.poll() is not None:
                break
            try:
                socket.create_connection((self.host, 30004), timeout=0.2).close()
                return self
            except OSError:
                time.sleep(0.05)
        self.stop()
        msg = f"ur-sim-controller on {self.host} did not listen within {timeout_s} s: {self.output[-5:]}"
        raise RuntimeError(msg)

    def commands(self) -> list[str]:
        """The log lines that show a program, a command or a move reached the controller."""
        markers = ("program", "inputs: command", "control script", "move ", "speed slider", "power", "brake")
        return [line for line in self.output if any(marker in line for marker in markers)]

    def stop(self) -> None:
        self.process.kill()
        self.process.wait(timeout=10)


@pytest.fixture(scope="module")
def controllers():
    """A ready controller and one in local control with no payload in its installation, started together."""
    started = {"ready": Controller(HOST), "local control": Controller(LOCAL_CONTROL_HOST, "--local-control", "--payload", "0")}
    try:
        yield {name: process.wait_until_listening() for name, process in started.items()}
    finally:
        for process in started.values():
            process.stop()


@pytest.fixture
def controller(controllers):
    return controllers["ready"]


@pytest.fixture(scope="module")
def session(tmp_path_factory) -> Path:
    """Frames of the simulated cell at line3's start pose, recorded as PNG files (three per camera)."""
    from skills.sim.cell import build_sim_cell

    folder = tmp_path_factory.mktemp("session")
    cell = build_sim_cell(ROOT / "tasks" / "line3.scene.yaml", 3)
    for name in ("global", "local"):
        first = folder / f"{name}_000.png"
        cv2.imwrite(str(first), cell.cameras[name].capture().image)
        for k in (1, 2):
            shutil.copy(first, folder / f"{name}_{k:03d}.png")
    return folder


def robot_task(tmp_path: Path, host: str, cameras: str) -> Path:
    """line3 as a real-cell task on ``host`` with these cameras, its files copied into ``tmp_path``."""
    text = LINE3.read_text()
    text = text.replace("cell: {kind: sim, scene: line3.scene.yaml, seed: 3}", f"cell: {{kind: robot, robot: 'ur://{host}', cameras: {cameras}}}")
    for name in ("rig.calibration.yaml", "line3.tasktable.yaml"):
        shutil.copy(ROOT / "tasks" / name, tmp_path / name)
    shutil.copytree(ROOT / "trees", tmp_path / "trees")
    path = tmp_path / "cell.yaml"
    path.write_text(text.replace("tree: ../trees/job.yaml", "tree: trees/job.yaml"))
    return path


def recorded_cameras(session: Path, tmp_path: Path, local: str | None = None) -> str:
    """Both cameras from the recorded session, linked beside the task (file patterns are relative to it)."""
    (tmp_path / "session").symlink_to(session, target_is_directory=True)
    local = local or "{files: 'session/local_*.png'}"
    return f"{{global: {{files: 'session/global_*.png'}}, local: {local}}}"


@pytest.fixture(autouse=True)
def _bounded():
    with hang_guard(60.0):
        yield


class TestRobotCell:
    def test_a_ready_cell_passes(self, controller, session, tmp_path, capsys):
        """Controller ready, recorded frames of the right size: exit 0, every robot and camera line passes
        or notes, and no command, program or move reached the controller."""
        pytest.importorskip("rtde_receive")
        task = robot_task(tmp_path, HOST, recorded_cameras(session, tmp_path))
        code, out = run_check(str(task), capsys=capsys)
        assert code == 0, out
        assert lines_of(out, PASS, "robot") and not [line for line in out.splitlines() if line.startswith(FAIL)], out
        assert any("remote control: on" in line for line in lines_of(out, PASS, "robot"))
        assert any("payload: 1.60 kg at (0, 0, 70) mm" in line for line in lines_of(out, PASS, "robot"))
        assert any("frames: 3 of 3 delivered" in line for line in lines_of(out, PASS, "local camera"))
        assert any("frame rate:" in line for line in lines_of(out, PASS, "global camera"))
        assert controller.commands() == []

    def test_a_camera_that_cannot_be_opened_fails_by_name(self, controller, session, tmp_path, capsys):
        """A local camera whose source does not open: exit 2, a FAIL line naming the local camera; the
        robot and the global camera are still checked."""
        pytest.importorskip("rtde_receive")
        missing = tmp_path / "no-such-video.avi"
        task = robot_task(tmp_path, HOST, recorded_cameras(session, tmp_path, f"{{device: '{missing}'}}"))
        code, out = run_check(str(task), capsys=capsys)
        assert code == 2, out
        failed = lines_of(out, FAIL, "local camera")
        assert len(failed) == 1 and "opens: no:" in failed[0] and str(missing) in failed[0], out
        assert lines_of(out, PASS, "global camera") and any("remote control: on" in line for line in lines_of(out, PASS, "robot"))
        assert "fix what the FAIL lines say" in out.splitlines()[-1]
        assert controller.commands() == []

    def test_local_control_fails_the_remote_control_line(self, controllers, session, tmp_path, capsys):
        """ur-sim-controller --local-control (and no payload set in the installation): the remote control
        and payload lines fail, exit 2, and nothing reached the controller."""
        pytest.importorskip("rtde_receive")
        task = robot_task(tmp_path, LOCAL_CONTROL_HOST, recorded_cameras(session, tmp_path))
        code, out = run_check(str(task), capsys=capsys)
        assert code == 2, out
        failed = lines_of(out, FAIL, "robot")
        assert any("remote control: off (local control)" in line for line in failed), out
        assert any("payload: the controller has 0.00 kg" in line for line in failed), out
        assert controllers["local control"].commands() == []

    def test_no_controller_is_a_failed_line_not_a_traceback(self, session, tmp_path, capsys):
        """Nothing listens at the address: the reachable line fails, the cameras are still checked, exit 2."""
        task = robot_task(tmp_path, NOBODY_HOST, recorded_cameras(session, tmp_path))
        code, out = run_check(str(task), capsys=capsys)
        assert code == 2
        assert any("reachable: no:" in line and NOBODY_HOST in line for line in lines_of(out, FAIL, "robot")), out
        assert lines_of(out, PASS, "local camera") and lines_of(out, PASS, "files")


class TestFrameRateThreshold:
    """A camera's ``min_frame_rate_hz`` sets the rate the check passes (a triggered camera, a camera
    simulator on a busy machine); without it, 1 frame/s."""

    def judge(self, per_frame_s: float, min_rate: float | None = None) -> list:
        from executive.run.cell_check import _judge_rate

        checklist = Checklist(io.StringIO())
        if min_rate is None:
            _judge_rate(checklist, "global camera", per_frame_s, 3, simulated=False)
        else:
            _judge_rate(checklist, "global camera", per_frame_s, 3, simulated=False, min_rate_hz=min_rate)
        return [(line.status, line.text) for line in checklist.lines]

    def test_the_default_fails_a_camera_below_one_frame_a_second(self):
        [(status, text)] = self.judge(1.25)
        assert status == FAIL and text.startswith("frame rate: 0.8 frames/s (1250 ms a frame over 2 captures), below 1 frame/s")
        [(status, _)] = self.judge(0.9)
        assert status == PASS

    def test_the_camera_sets_its_own_threshold(self):
        assert self.judge(1.25, min_rate=0.5)[0][0] == PASS
        [(status, text)] = self.judge(0.1, min_rate=20.0)
        assert status == FAIL and "10.0 frames/s" in text and "below 20 frame/s" in text

    def test_the_setting_is_read_and_checked_where_the_camera_keeps_its_settings(self):
        from skills.vision import camera_config

        assert camera_config.min_frame_rate("local", {"device": 0}) == 1.0
        assert camera_config.min_frame_rate("local", {"device": 0, "min_frame_rate_hz": 0.2}) == 0.2
        assert camera_config.min_frame_rate("local", {"genicam": {"cti": "x.cti", "min_frame_rate_hz": 5}}) == 5.0
        with pytest.raises(ValueError, match=r"^local camera: min_frame_rate_hz: expected a number in \(0, 1000\] frames/s, found 0$"):
            camera_config.min_frame_rate("local", {"device": 0, "min_frame_rate_hz": 0})

    def test_a_bad_value_is_refused_where_the_camera_opens(self):
        """As every other value of the entry: the job and the cell check both refuse it before any capture."""
        from skills.vision.camera_backends import camera_from_config

        with pytest.raises(ValueError, match=r"^local camera: min_frame_rate_hz: expected a number in \(0, 1000\] frames/s, found 'fast'$"):
            camera_from_config("local", {"device": 0, "min_frame_rate_hz": "fast"}, Path("."), None)

    def test_a_misspelt_key_is_named_with_the_setting(self):
        from skills.vision.camera_backends import camera_from_config

        with pytest.raises(ValueError, match="'min_frame_rat': did you mean 'min_frame_rate_hz'"):
            camera_from_config("local", {"device": 0, "min_frame_rat": 1}, Path("."), None)
