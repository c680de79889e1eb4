"""A simulated cell reached the way a real one is: for tests and benches of the real-cell path.

:class:`HILCell` starts ``ur-sim-controller`` (the arm, behind the real ur-rtde protocol) and
``ur-sim-cameras`` (both cameras as MJPEG network streams rendered from that arm's true pose, with
latency and buffering) in their own processes, and writes robot-cell tasks that name them
(``cell: {kind: robot, robot: ur://HOST, cameras: {global: {device: URL}, local: {device: URL}}}``).
A job run on such a task uses the real ur-rtde client, the real ``cv2.VideoCapture`` and an
operator, and knows nothing of the simulation. What a person does in the simulated world (seat a
target on the teaching fixture) goes through :meth:`HILCell.hold`; the true error is scored here,
afterwards, from the truth log the camera server keeps (:meth:`HILCell.pin_errors`).
"""

from __future__ import annotations

import json
import os
import re
import socket
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.parse
import urllib.request
from pathlib import Path
from typing import IO, Any

import yaml

from skills import yamlsource
from skills.sim.stream_cameras import pin_errors_at

RTDE_PORT = 30004
STREAM_PORT = 8080


class HILCell:
    """Controller and camera-stream processes for one simulated scene (a context manager).

    Args:
        workdir: where task files, logs and the truth log go.
        scene, seed: the simulated cell (the controller's arm and the cameras' world).
        controller_host, camera_host: loopback addresses of their own (127.x.y.z).
        speedup: simulated seconds per wall second of the controller.
        latency_ms, buffer_frames, fps: how the cameras stream.
        payload_kg, payload_cog_mm: the controller installation's payload, as set on its pendant (the
            rig of the shipped tasks by default).
    """

    def __init__(self, workdir: Path, scene: Path, seed: int, controller_host: str, camera_host: str, *,
                 speedup: float = 10.0, latency_ms: float = 150.0, buffer_frames: int = 4, fps: float = 5.0,
                 payload_kg: float = 1.6, payload_cog_mm: tuple[float, float, float] = (0.0, 0.0, 70.0),
                 controller_options: tuple[str, ...] = ()) -> None:
        self.workdir = Path(workdir)
        self.scene = Path(scene).resolve()
        self.seed = int(seed)
        self.controller_host = controller_host
        self.camera_host = camera_host
        self.truth_log = self.workdir / "truth.jsonl"
        self._controller_command = [sys.executable, "-m", "skills.sim.ur_controller", "--host", controller_host,
                                    "--scene", str(self.scene), "--seed", str(self.seed), "--speedup", f"{speedup:g}",
                                    "--payload", f"{payload_kg:g}", "--payload-cog", ",".join(f"{v:g}" for v in payload_cog_mm),
                                    *controller_options]
        self._cameras_command = [sys.executable, "-m", "skills.sim.stream_cameras", str(self.scene), "--seed", str(self.seed),
                                 "--controller", controller_host, "--host", camera_host, "--port", str(STREAM_PORT),
                                 "--latency-ms", f"{latency_ms:g}", "--buffer", str(buffer_frames), "--fps", f"{fps:g}",
                                 "--truth-log", str(self.truth_log)]
        self._processes: list[subprocess.Popen] = []

    @property
    def robot(self) -> str:
        return f"ur://{self.controller_host}"

    def url(self, camera: str) -> str:
        return f"http://{self.camera_host}:{STREAM_PORT}/{camera}"

    def __enter__(self) -> "HILCell":
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def start(self, deadline_s: float = 60.0) -> None:
        self.workdir.mkdir(parents=True, exist_ok=True)
        env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2])}
        self._processes.append(self._spawn(self._controller_command, "controller.log", env))
        _wait_for(lambda: _listening(self.controller_host, RTDE_PORT), deadline_s, f"ur-sim-controller on {self.controller_host}",
                  self._processes[0], self.workdir / "controller.log")
        self._processes.append(self._spawn(self._cameras_command, "cameras.log", env))
        _wait_for(lambda: _listening(self.camera_host, STREAM_PORT), deadline_s, f"ur-sim-cameras on {self.camera_host}",
                  self._processes[1], self.workdir / "cameras.log")

    def _spawn(self, command: list[str], log_name: str, env: dict[str, str]) -> subprocess.Popen:
        log = open(self.workdir / log_name, "w", encoding="utf-8")  # noqa: SIM115 (closed with the process)
        return subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT, env=env)

    def stop(self) -> None:
        for process in reversed(self._processes):
            process.terminate()
        for process in self._processes:
            try:
                process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait(timeout=10)
        self._processes.clear()

    def post(self, path: str, **query: Any) -> str:
        url = f"http://{self.camera_host}:{STREAM_PORT}/{path.strip('/')}"
        if query:
            url += "?" + urllib.parse.urlencode({k: v for k, v in query.items() if v is not None})
        request = urllib.request.Request(url, data=b"", method="POST")
        try:
            with urllib.request.urlopen(request, timeout=10) as answer:
                return answer.read().decode()
        except urllib.error.HTTPError as error:
            msg = f"camera server {url}: {error.code} {error.read().decode()}"
            raise RuntimeError(msg) from error

    def hold(self, code: str | None, mounting: int = 1) -> str:
        """The person seats ``code``'s target on the teaching fixture on the tool (None: takes it off)."""
        return self.post("hold", code=code, mounting=mounting) if code else self.post("hold")

    def set_stream(self, camera: str, state: str) -> str:
        """``live``, ``hang`` (connection open, no frames) or ``closed``."""
        return self.post(f"control/{camera}", state=state)

    def task_file(self, base_task: Path, name: str = "real.yaml", parameters: dict[str, Any] | None = None,
                  cameras: dict[str, dict[str, Any]] | None = None, **keys: Any) -> Path:
        """A robot-cell copy of ``base_task`` in the work folder: its files by absolute path, its cell this one's.

        ``cameras`` adds settings to each camera's ``{device: URL}``; ``keys`` set other top-level keys.
        """
        base_task = Path(base_task).resolve()
        data = yamlsource.plain(yamlsource.load(base_task))
        for key in ("tree", "calibration", "task_table", "target_catalogue"):
            if key in data and data[key]:
                data[key] = str((base_task.parent / str(data[key])).resolve())
        settings = cameras or {}
        data["cell"] = {"kind": "robot", "robot": self.robot,
                        "cameras": {camera: {"device": self.url(camera), **settings.get(camera, {})} for camera in ("global", "local")}}
        if parameters:
            data.setdefault("parameters", {}).update(parameters)
        data.update(keys)
        path = self.workdir / name
        path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
        return path

    def pin_errors(self, at: dict[str, float]) -> dict[str, Any]:
        """Evaluation only: each station's true pin-to-hole error with the arm where it truly was at wall
        time ``at[code]`` (s since the epoch)."""
        return pin_errors_at(self.scene, self.seed, self.truth_log, at)


def station_done_times(journal_path: Path) -> dict[str, float]:
    """When each station of a robot-cell run was done, as wall time (s since the epoch), read from its
    journal (JSON lines): the start of the tick after the one that wrote the station's result (that
    tick's capture may end after the tick began; the arm leaves the station in a later tick). When the
    job ended in the tick that wrote it (the last station's leave had nothing to move), the last clock
    reading of that tick."""
    lines = Path(journal_path).read_text(encoding="utf-8").splitlines()
    header = json.loads(lines[0])
    origin = float(header["cell"]["wall_clock_origin_epoch_s"])
    records = [json.loads(line) for line in lines[1:] if line.strip()]
    timed = [r for r in records if "tick" in r and r.get("t") is not None]  # in tick order
    out = {}
    for index, record in enumerate(timed):
        for _, key, _ in record.get("writes", ()):
            parts = key.strip("/").split("/")
            if len(parts) != 3 or parts[0] != "station" or parts[2] != "result":
                continue
            if index + 1 < len(timed):
                out[parts[1]] = origin + float(timed[index + 1]["t"])
                continue
            readings = [float(c["r"]) for c in record.get("calls", ()) if c.get("c") == "clock.now" and c.get("r") is not None]
            if readings:
                out[parts[1]] = origin + max(readings)
    return out


SEAT = re.compile(r"seat target (\d{6}) on the teaching fixture \(mounting (\d+) of (\d+)\)")


class SimulatedPerson:
    """The person at the simulated cell: follows a job's console, does in the simulated world what each
    operator prompt asks (seats a target on the teaching fixture; the calibration boards and the clear
    cell need nothing), then answers it by appending a line to the job's ``--operator`` file.

    ``answers``: what to type at each prompt, in order (default Enter for every one), e.g. ``["", "s"]``.
    """

    def __init__(self, cell: HILCell, answers_path: Path, answers: list[str] | None = None) -> None:
        self.cell = cell
        self.answers_path = Path(answers_path)
        self.answers_path.write_text("", encoding="utf-8")
        self._answers = list(answers or [])
        self.prompts: list[str] = []
        self.lines: list[str] = []
        self._thread: threading.Thread | None = None

    def follow(self, stream: IO[str]) -> None:
        """Read the job's standard output on a thread until it closes."""
        self._thread = threading.Thread(target=self._read, args=(stream,), name="simulated person", daemon=True)
        self._thread.start()

    def join(self, timeout_s: float = 30.0) -> None:
        if self._thread is not None:
            self._thread.join(timeout_s)

    def _read(self, stream: IO[str]) -> None:
        for line in stream:
            self.lines.append(line)
            if not line.startswith("operator: ") or ", then Enter" not in line:
                continue  # not a prompt (the echo of an answer, or the job's own lines)
            self.prompts.append(line.strip())
            seat = SEAT.search(line)
            answer = self._answers.pop(0) if self._answers else ""
            if seat is not None and answer == "":
                self.cell.hold(seat.group(1), int(seat.group(2)))
            with self.answers_path.open("a", encoding="utf-8") as answers:
                answers.write(answer + "\n")


def _listening(host: str, port: int) -> bool:
    try:
        with socket.create_connection((host, port), timeout=0.5):
            return True
    except OSError:
        return False


def _wait_for(ready, deadline_s: float, what: str, process: subprocess.Popen, log: Path) -> None:
    end = time.monotonic() + deadline_s
    while time.monotonic() < end:
        if process.poll() is not None:
            msg = f"{what} exited with {process.returncode}: {log.read_text(encoding='utf-8')[-2000:]}"
            raise RuntimeError(msg)
        if ready():
            return
        time.sleep(0.1)
    msg = f"{what} not ready within {deadline_s:.0f} s: {log.read_text(encoding='utf-8')[-2000:]}"
    raise TimeoutError(msg)
