"""A network camera as a real cell has one: MJPEG over HTTP, with latency and buffered frames.

Each camera is a free-running producer: every ``1/fps`` seconds it exposes a frame (asks its
source for the image at that instant), encodes it, and hands it to every connected client once
``latency_s`` after the exposure started. A frame that is not ready by then (its source took longer
than the latency, as a render on a loaded machine may) is dropped, as a camera with a fixed latency
drops what it cannot send in time: a delivered frame was always exposed ``latency_s`` before it
arrived, the contract a reader's ``latency_ms`` relies on (``drop_late=False`` delivers late frames
when ready instead, for a source whose timing does not matter). A client connection buffers at most ``buffer_frames``
frames that it has not yet read; when full, newer frames are dropped (a camera in ``OldestFirst``
buffer mode), so a reader that pauses gets old frames first, exactly as a V4L2 device or an
FFmpeg network stream hands them out. A reader that wants the present must drain them.

The stream of ``NAME`` is at ``http://HOST:PORT/NAME`` (``multipart/x-mixed-replace``, one
``image/jpeg`` part a frame, which OpenCV's ``VideoCapture`` opens). For fault tests a stream can
be set with ``POST /control/NAME?state=live|hang|closed``: ``hang`` keeps the connections open and
sends nothing, ``closed`` drops every connection and refuses new ones until ``live`` again.
"""

from __future__ import annotations

import collections
import socket
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from urllib.parse import parse_qs, urlparse

import cv2
import numpy as np

BOUNDARY = "frame"
STATES = ("live", "hang", "closed")


@dataclass(frozen=True)
class StreamSettings:
    """How one camera streams: rate, latency from exposure to delivery, client-side buffer, JPEG quality."""

    fps: float = 10.0
    latency_s: float = 0.0
    buffer_frames: int = 4
    jpeg_quality: int = 95
    drop_late: bool = True

    def __post_init__(self) -> None:
        if not 0.1 <= self.fps <= 120.0:
            msg = f"stream fps: expected 0.1-120, found {self.fps}"
            raise ValueError(msg)
        if not 0.0 <= self.latency_s <= 10.0:
            msg = f"stream latency: expected 0-10 s, found {self.latency_s}"
            raise ValueError(msg)
        if not 1 <= self.buffer_frames <= 1000:
            msg = f"stream buffer: expected 1-1000 frames, found {self.buffer_frames}"
            raise ValueError(msg)
        if not 1 <= self.jpeg_quality <= 100:
            msg = f"stream JPEG quality: expected 1-100, found {self.jpeg_quality}"
            raise ValueError(msg)


class _Client:
    """One connection's unread frames (oldest first; full means newer frames are dropped)."""

    def __init__(self, capacity: int) -> None:
        self.frames: collections.deque[bytes] = collections.deque()
        self.capacity = capacity
        self.ready = threading.Condition()
        self.closed = False

    def offer(self, jpeg: bytes) -> None:
        with self.ready:
            if len(self.frames) < self.capacity:
                self.frames.append(jpeg)
                self.ready.notify()

    def close(self) -> None:
        with self.ready:
            self.closed = True
            self.ready.notify_all()

    def next_frame(self, timeout_s: float) -> bytes | None:
        with self.ready:
            if not self.frames and not self.closed:
                self.ready.wait(timeout_s)
            return self.frames.popleft() if self.frames and not self.closed else None


class CameraStream:
    """One free-running camera: exposes frames from ``source`` and delivers them to its clients."""

    def __init__(self, name: str, source: Callable[[], np.ndarray], settings: StreamSettings) -> None:
        self.name = name
        self.source = source
        self.settings = settings
        self.state = "live"
        self.frames_exposed = 0
        self.frames_dropped = 0
        self._clients: list[_Client] = []
        self._lock = threading.Lock()
        self._pending: collections.deque[tuple[float, bytes]] = collections.deque()
        self._stop = threading.Event()
        self._threads = [threading.Thread(target=self._expose, name=f"{name} exposure", daemon=True),
                         threading.Thread(target=self._deliver, name=f"{name} delivery", daemon=True)]

    def start(self) -> None:
        for thread in self._threads:
            thread.start()

    def stop(self) -> None:
        self._stop.set()
        self.set_state("closed")

    def set_state(self, state: str) -> None:
        if state not in STATES:
            msg = f"stream {self.name}: expected a state among {STATES}, found {state!r}"
            raise ValueError(msg)
        with self._lock:
            self.state = state
            clients = list(self._clients) if state == "closed" else []
            if state == "closed":
                self._clients.clear()
        for client in clients:
            client.close()

    def connect(self) -> _Client | None:
        with self._lock:
            if self.state == "closed":
                return None
            client = _Client(self.settings.buffer_frames)
            self._clients.append(client)
            return client

    def disconnect(self, client: _Client) -> None:
        with self._lock:
            if client in self._clients:
                self._clients.remove(client)
        client.close()

    def _expose(self) -> None:
        period = 1.0 / self.settings.fps
        next_at = time.monotonic()
        while not self._stop.is_set():
            exposed = time.monotonic()
            image = self.source()
            ok, jpeg = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, self.settings.jpeg_quality])
            due = exposed + self.settings.latency_s
            if ok and self.settings.drop_late and time.monotonic() > due:
                self.frames_dropped += 1
            elif ok:
                with self._lock:
                    self._pending.append((due, jpeg.tobytes()))
            self.frames_exposed += 1
            next_at = max(next_at + period, time.monotonic())
            self._stop.wait(max(0.0, next_at - time.monotonic()))

    def _deliver(self) -> None:
        while not self._stop.is_set():
            now = time.monotonic()
            due: list[bytes] = []
            with self._lock:
                while self._pending and self._pending[0][0] <= now:
                    due.append(self._pending.popleft()[1])
                clients = list(self._clients) if self.state == "live" else []
            for jpeg in due:
                for client in clients:
                    client.offer(jpeg)
            self._stop.wait(0.002)


class _Handler(BaseHTTPRequestHandler):
    server: "_Server"

    def log_message(self, format: str, *args) -> None:  # the stream server is quiet; its owner logs
        pass

    def do_GET(self) -> None:
        stream = self.server.streams.get(urlparse(self.path).path.strip("/"))
        if stream is None:
            self.send_error(404, f"no camera stream here; expected one of {sorted(self.server.streams)}")
            return
        client = stream.connect()
        if client is None:
            self.send_error(503, f"camera stream {stream.name} is closed")
            return
        try:
            self.connection.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 64 * 1024)
            self.send_response(200)
            self.send_header("Content-Type", f"multipart/x-mixed-replace; boundary={BOUNDARY}")
            self.send_header("Cache-Control", "no-cache")
            self.end_headers()
            while not client.closed and not self.server.stopping:
                jpeg = client.next_frame(0.5)
                if jpeg is None:
                    continue
                self.wfile.write(f"--{BOUNDARY}\r\nContent-Type: image/jpeg\r\nContent-Length: {len(jpeg)}\r\n\r\n".encode())
                self.wfile.write(jpeg)
                self.wfile.write(b"\r\n")
                self.wfile.flush()
        except (BrokenPipeError, ConnectionResetError, OSError):
            pass
        finally:
            stream.disconnect(client)
            self.close_connection = True

    def do_POST(self) -> None:
        url = urlparse(self.path)
        parts = url.path.strip("/").split("/")
        query = {key: values[-1] for key, values in parse_qs(url.query).items()}
        status, text = self.server.control(parts, query)
        body = text.encode()
        self.send_response(status)
        self.send_header("Content-Type", "text/plain")
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        self.wfile.write(body)


class _Server(ThreadingHTTPServer):
    daemon_threads = True
    allow_reuse_address = True

    def __init__(self, address, streams: Mapping[str, CameraStream], control) -> None:
        self.streams = dict(streams)
        self.control = control
        self.stopping = False
        super().__init__(address, _Handler)


class StreamServer:
    """Serves several camera streams, and control requests, on one HTTP port.

    ``extra_control(parts, query) -> (status, text) | None`` answers ``POST`` paths other than
    ``/control/NAME`` (the simulated cell's own, e.g. a person seating a target).
    """

    def __init__(self, host: str, port: int, streams: Mapping[str, CameraStream], extra_control=None) -> None:
        self.streams = dict(streams)
        self._extra = extra_control
        self._server = _Server((host, port), self.streams, self._control)
        self.host, self.port = self._server.server_address[:2]
        self._thread = threading.Thread(target=self._server.serve_forever, kwargs={"poll_interval": 0.1},
                                        name="camera streams", daemon=True)

    def url(self, name: str) -> str:
        return f"http://{self.host}:{self.port}/{name}"

    def start(self) -> None:
        for stream in self.streams.values():
            stream.start()
        self._thread.start()

    def stop(self) -> None:
        self._server.stopping = True
        for stream in self.streams.values():
            stream.stop()
        self._server.shutdown()
        self._server.server_close()

    def _control(self, parts: list[str], query: dict[str, str]) -> tuple[int, str]:
        if len(parts) == 2 and parts[0] == "control":
            stream = self.streams.get(parts[1])
            if stream is None:
                return 404, f"no camera stream {parts[1]!r}; expected one of {sorted(self.streams)}"
            try:
                stream.set_state(query.get("state", ""))
            except ValueError as error:
                return 400, str(error)
            return 200, f"{stream.name}: {stream.state}"
        if self._extra is not None:
            answer = self._extra(parts, query)
            if answer is not None:
                return answer
        return 404, f"unknown control /{'/'.join(parts)}"
