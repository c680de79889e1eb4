"""``ur-sim-cameras``: the simulated cell's two cameras as network cameras, for the real-cell path.

A job on a robot cell (``cell: {kind: robot, robot: ur://HOST, cameras: {global: {device: URL},
local: {device: URL}}}``) talks to ``ur-sim-controller`` through the real ur-rtde client and reads
these streams through the real ``cv2.VideoCapture``: nothing in the job knows it is simulated. The
cameras render the scene from the true flange pose the controller simulator publishes (output double
registers 12-17), read here by a receive-only RTDE client, and stream it as MJPEG with a camera's
latency and buffering (:mod:`skills.sim.camera_stream`).

The simulated world also needs what a person does in it: ``POST /hold?code=CODE&mounting=K`` seats a
target on the teaching fixture on the tool, ``POST /hold`` takes it off. Truth stays here: with
``--truth-log FILE`` every true flange pose read is written as a JSON line (wall time, pose), so a
test can score the job's true error afterwards (:func:`pin_errors_at`), outside the job.

A frame is rendered again only when its camera's true pose moved (by more than a micrometre or a
microradian) or the held target changed; at rest the stream repeats the last render, so a job's
waits cost no CPU. (The repeated frame has the same noise: frames at rest are not independent.)
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from skills import yamlsource
from skills.clock import WallClock
from skills.robot.ur_rtde_arm import tcp_pose_to_transform
from skills.sim.camera_stream import CameraStream, StreamServer, StreamSettings
from skills.sim.cell import SimCell, build_sim_cell

TRUTH_REGISTERS = tuple(range(12, 18))


class PublishedTruth:
    """The true flange pose ``ur-sim-controller`` publishes, read by a receive-only RTDE client."""

    def __init__(self, host: str, frequency_hz: float = 100.0, log_path: Path | None = None) -> None:
        import rtde_receive

        variables = ["timestamp"] + [f"output_double_register_{k}" for k in TRUTH_REGISTERS]
        self._receive = rtde_receive.RTDEReceiveInterface(host, frequency_hz, variables)
        self._lock = threading.Lock()
        self._log = open(log_path, "a", encoding="utf-8") if log_path is not None else None  # noqa: SIM115

    def simulated_true_F2B(self) -> np.ndarray:
        with self._lock:
            pose = [self._receive.getOutputDoubleRegister(k) for k in TRUTH_REGISTERS]
            if self._log is not None:
                self._log.write(json.dumps({"wall": time.time(), "pose": pose}) + "\n")
                self._log.flush()
        return tcp_pose_to_transform(pose)

    def close(self) -> None:
        self._receive.disconnect()
        if self._log is not None:
            self._log.close()


class CellCameras:
    """Renders the simulated cell for one camera at a time, again only when something moved."""

    def __init__(self, cell: SimCell) -> None:
        self.cell = cell
        self._lock = threading.Lock()
        self._last: dict[str, tuple[np.ndarray, Any, np.ndarray]] = {}
        self.renders = {"global": 0, "local": 0}
        self._held: tuple[str | None, int] = (None, 0)  # what the tool holds, and its mounting

    def image(self, name: str) -> np.ndarray:
        with self._lock:  # one render at a time: the cell's frame counter and held target are shared
            C2B = self.cell.true_C2B(name)
            last = self._last.get(name)
            if last is not None and last[1] == self._held and _same_pose(last[2], C2B):
                return last[0]
            image = self.cell.cameras[name].capture().image
            self.renders[name] += 1
            self._last[name] = (image, self._held, C2B)
            return image

    def control(self, parts: list[str], query: dict[str, str]) -> tuple[int, str] | None:
        """``/hold?code=CODE&mounting=K``: the person seats a target on the tool; ``/hold``: takes it off."""
        if parts != ["hold"]:
            return None
        code = query.get("code")
        try:
            mounting = int(query.get("mounting", "1"))
            with self._lock:
                if code:
                    self.cell.world.station(code)
                self.cell.hold_on_tool(code or None, mounting)
                self._held = (code or None, mounting)
        except (KeyError, ValueError) as error:
            return 400, f"hold: {error}"
        return 200, f"holding {code} (mounting {mounting})" if code else "holding nothing"


def _same_pose(A: np.ndarray, B: np.ndarray) -> bool:
    return float(np.max(np.abs(A[:3, 3] - B[:3, 3]))) < 1e-3 and float(np.max(np.abs(A[:3, :3] - B[:3, :3]))) < 1e-6


def _scene_of(path: str) -> tuple[Path, int]:
    """A scene file and seed: the scene itself, or a task file's ``cell: {scene, seed}``."""
    data = yamlsource.load(path)
    if isinstance(data, dict) and isinstance(data.get("cell"), dict) and "scene" in data["cell"]:
        return Path(path).parent / str(data["cell"]["scene"]), int(data["cell"].get("seed", 0))
    return Path(path), 0


def build_streams(scene: Path, seed: int, controller_host: str, settings: StreamSettings, host: str, port: int,
                  truth_log: Path | None = None) -> tuple[StreamServer, CellCameras, PublishedTruth]:
    truth = PublishedTruth(controller_host, log_path=truth_log)
    cell = build_sim_cell(scene, seed, arm=truth, clock=WallClock())
    cameras = CellCameras(cell)
    for name in ("global", "local"):  # the first render is the slowest: done before anyone connects
        cameras.image(name)
    streams = {name: CameraStream(name, lambda name=name: cameras.image(name), settings) for name in ("global", "local")}
    server = StreamServer(host, port, streams, extra_control=cameras.control)
    return server, cameras, truth


def _sample_truth(truth: PublishedTruth, done: threading.Event, period_s: float) -> None:
    while not done.wait(period_s):
        try:
            truth.simulated_true_F2B()
        except RuntimeError:  # the controller went away; the job will say so
            return


def read_truth_log(path: Path) -> tuple[np.ndarray, list[np.ndarray]]:
    """The wall times (s since the epoch) and true flange poses of a ``--truth-log`` file."""
    times, poses = [], []
    for line in Path(path).read_text(encoding="utf-8").splitlines():
        if line.strip():
            entry = json.loads(line)
            times.append(float(entry["wall"]))
            poses.append(tcp_pose_to_transform(entry["pose"]))
    return np.asarray(times), poses


class _PoseAt:
    def __init__(self, F2B: np.ndarray) -> None:
        self.F2B = F2B

    def true_F2B(self) -> np.ndarray:
        return self.F2B


def pin_errors_at(scene: Path, seed: int, truth_log: Path, at: dict[str, float]) -> dict[str, Any]:
    """Evaluation only: the true pin-to-hole error of each station ``code`` with the flange where the
    truth log had it at wall time ``at[code]`` (the last pose read at or before it)."""
    times, poses = read_truth_log(truth_log)
    cell = build_sim_cell(scene, seed)
    errors = {}
    for code, wall in at.items():
        index = int(np.searchsorted(times, wall, side="right")) - 1
        if index < 0:
            msg = f"truth log {truth_log}: no pose at or before {wall:.3f} (first at {times[0]:.3f})"
            raise ValueError(msg)
        cell.pose_source = _PoseAt(poses[index])
        errors[code] = cell.true_pin_error(code)
    return errors


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="ur-sim-cameras", description=__doc__.splitlines()[0])
    parser.add_argument("scene", help="scene file, or a task file whose cell names one (and its seed)")
    parser.add_argument("--controller", required=True, metavar="HOST", help="the ur-sim-controller to read the true pose from")
    parser.add_argument("--seed", type=int, help="the cell's seed (instead of the task's cell.seed); use the controller's")
    parser.add_argument("--host", default="127.0.0.3", help="address to serve on (default 127.0.0.3)")
    parser.add_argument("--port", type=int, default=8080, help="port (default 8080; 0: any free port, printed)")
    parser.add_argument("--fps", type=float, default=5.0, help="frames per second each camera exposes (default 5)")
    parser.add_argument("--latency-ms", type=float, default=0.0, help="delay from exposure to delivery; frames not ready "
                        "by then are dropped (default 0: each frame goes out when rendered)")
    parser.add_argument("--buffer", type=int, default=4, help="unread frames a connection keeps, oldest first (default 4)")
    parser.add_argument("--jpeg-quality", type=int, default=95, help="JPEG quality 1-100 (default 95)")
    parser.add_argument("--truth-log", type=Path, help="append every true flange pose read here (JSON lines)")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        scene, seed = _scene_of(args.scene)
        if args.seed is not None:
            seed = args.seed
        # With no latency to keep, every frame goes out when ready (it cannot be on time).
        settings = StreamSettings(args.fps, args.latency_ms / 1000.0, args.buffer, args.jpeg_quality, drop_late=args.latency_ms > 0)
        server, _, truth = build_streams(scene, seed, args.controller, settings, args.host, args.port, args.truth_log)
    except (ValueError, OSError, RuntimeError, yamlsource.SourceError) as error:
        print(f"ur-sim-cameras: {error}", file=sys.stderr)
        return 2
    server.start()
    done = threading.Event()
    if args.truth_log is not None:  # the log samples the truth on its own too, not only when a frame is exposed
        threading.Thread(target=_sample_truth, args=(truth, done, 0.05), name="truth log", daemon=True).start()
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: done.set())
    print(f"ur-sim-cameras: streaming {server.url('global')} and {server.url('local')} "
          f"({args.fps:g} fps, {args.latency_ms:g} ms latency, {args.buffer} buffered) from the controller at {args.controller}",
          file=sys.stderr, flush=True)
    done.wait()
    server.stop()
    truth.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
