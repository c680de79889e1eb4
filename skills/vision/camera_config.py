"""Checks for a task's ``cell.cameras.NAME`` settings, shared by every camera backend.

Each check names the camera and the key, says what was expected and what was found, and for an
unknown key the closest known one.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable, Mapping
from typing import Any

from skills.keys import Key

# The freshness settings a live camera takes (OpenCV sources and GenICam), with their defaults:
#   latency_ms         the longest delay from the start of an exposure to the frame's arrival on the host
#                      (exposure, readout, encoding, transfer), ms, 0-10000, default 0;
#   max_frame_age_ms   the oldest a returned frame may be (now less its exposure start), ms, above
#                      latency_ms and at most 60000, default latency_ms + 1000;
#   timeout_s          how long a capture waits for a fresh frame, s, 0.01-600 and above latency_ms,
#                      default 2;
#   reconnect_attempts how often a lost stream is reopened before captures fail for good (OpenCV
#                      sources), 0-100, default 5.
DEFAULT_TIMEOUT_S = 2.0
DEFAULT_RECONNECT_ATTEMPTS = 5
MAX_AGE_OVER_LATENCY_MS = 1000.0
TRIGGERS = ("auto", "software", "free_run")

# The keys of a task's cell.cameras.NAME entry, by backend; each backend refuses any other key.
_LATENCY = Key("latency_ms", "number", "the longest delay from the start of an exposure to the frame's arrival on the host",
               unit="ms", default=0.0, range_text="[0, 10000]")
_MAX_AGE = Key("max_frame_age_ms", "number", "the oldest a returned frame may be (now less its exposure start)", unit="ms",
               default=f"latency_ms + {MAX_AGE_OVER_LATENCY_MS:g}", range_text="in (0, 60000], above latency_ms")
_TIMEOUT = Key("timeout_s", "number", "how long a capture waits for a fresh frame", unit="s", default=DEFAULT_TIMEOUT_S,
               range_text="[0.01, 600], above latency_ms")
#: The slowest camera ``run-tree --check-cell`` passes, by default: the fine servo captures after every move.
DEFAULT_MIN_FRAME_RATE_HZ = 1.0
_MIN_RATE = Key("min_frame_rate_hz", "number", "the lowest frame rate run-tree --check-cell passes (a triggered camera, "
                "or a camera simulator on a busy machine, may need less); captures do not use it", unit="frames/s",
                default=DEFAULT_MIN_FRAME_RATE_HZ, range_text="(0, 1000]")
#: A recorded session: image files replayed in name order.
FILE_KEYS = (
    Key("files", "text (a glob)", "the image files, relative to the task file's folder", range_text="matches at least one file"),
    Key("loop", "boolean", "start again at the first file after the last", default=False),
    Key("timeout_s", "number", "the longest a file may take to read (a hung share)", unit="s", default=DEFAULT_TIMEOUT_S,
        range_text="[0.01, 600]"),
)
#: A source OpenCV opens: a device index or path, a network stream, a video file.
DEVICE_KEYS = (
    Key("device", "integer or text", "a device index, a device path, a URL or a video file"),
    Key("width", "integer", "the frame width set on the device", unit="px", default="the device's"),
    Key("height", "integer", "the frame height set on the device", unit="px", default="the device's"),
    Key("exposure", "number", "the exposure set on the device (OpenCV's CAP_PROP_EXPOSURE, the driver's unit)",
        default="the device's"),
    _LATENCY,
    _MAX_AGE,
    _TIMEOUT,
    Key("reconnect_attempts", "integer", "reopenings of a lost live source before captures fail for good",
        default=DEFAULT_RECONNECT_ATTEMPTS, range_text="[0, 100]"),
    _MIN_RATE,
)
#: A GenICam camera through a GenTL producer: the keys inside ``genicam:``.
GENICAM_KEYS = (
    Key("cti", "text (a path)", "the camera maker's GenTL producer (.cti), relative to the task file's folder"),
    Key("device", "text or integer", "which device: its id, serial number, user-defined name or index",
        default="the only one"),
    Key("features", "mapping", "GenICam device features and values, set in order before acquisition", default={}),
    Key("stream_features", "mapping", "data stream features and values (e.g. StreamBufferHandlingMode: NewestOnly)",
        default={}),
    Key("trigger", "text", "software: fire a trigger per capture; free_run: the first frame after the call; auto: "
        "software where the device has it", default="auto", range_text=", ".join(TRIGGERS)),
    _LATENCY,
    _MAX_AGE,
    _TIMEOUT,
    Key("software_trigger", "boolean", "the former switch: true is trigger: software, false is trigger: free_run",
        default=None),
    _MIN_RATE,
)
#: The key that selects the GenICam backend (its settings go inside it).
GENICAM = Key("genicam", "mapping", "a GenICam camera (USB3 Vision, GigE Vision); see its keys")


def check_keys(name: str, where: str, config: Mapping[str, Any], known: Iterable[str]) -> None:
    """Refuse keys outside ``known``, naming the closest known key for each."""
    known = sorted(known)
    unknown = sorted(str(key) for key in config if key not in known)
    if not unknown:
        return
    hints = []
    for key in unknown:
        close = difflib.get_close_matches(key, known, n=1)
        if close:
            hints.append(f"{key!r}: did you mean {close[0]!r}?")
    hint = f" ({'; '.join(hints)})" if hints else ""
    msg = f"{name} camera: {where}unknown keys {unknown}{hint}; expected some of {known}"
    raise ValueError(msg)


def number(name: str, key: str, value: Any, low: float, high: float, unit: str, *, integer: bool = False,
           low_open: bool = False) -> float:
    """``value`` as a number in ``[low, high]`` (``(low, high]`` with ``low_open``), or a ValueError that says so."""
    kind = "an integer" if integer else "a number"
    bracket = "(" if low_open else "["
    expected = f"{kind} in {bracket}{low:g}, {high:g}] {unit}".rstrip()
    if isinstance(value, bool) or not isinstance(value, (int, float)) or (integer and not float(value).is_integer()):
        msg = f"{name} camera: {key}: expected {expected}, found {value!r}"
        raise ValueError(msg)
    value = float(value)
    if not (low < value if low_open else low <= value) or not value <= high:
        msg = f"{name} camera: {key}: expected {expected}, found {value:g}"
        raise ValueError(msg)
    return value


def min_frame_rate(name: str, config: Mapping[str, Any]) -> float:
    """The checked ``min_frame_rate_hz`` of a camera's entry (inside ``genicam:`` for a GenICam camera), frames/s."""
    inner = config.get(GENICAM.name) if isinstance(config.get(GENICAM.name), Mapping) else config
    return number(name, "min_frame_rate_hz", inner.get("min_frame_rate_hz", DEFAULT_MIN_FRAME_RATE_HZ), 0.0, 1000.0,
                  "frames/s", low_open=True)


def freshness(name: str, latency_ms: Any = 0.0, max_frame_age_ms: Any = None, timeout_s: Any = DEFAULT_TIMEOUT_S) -> tuple[float, float, float]:
    """The checked ``(latency_s, max_frame_age_s, timeout_s)`` of a live camera (see the module's comment)."""
    latency = number(name, "latency_ms", latency_ms, 0.0, 10000.0, "ms")
    if max_frame_age_ms is None:
        max_age = latency + MAX_AGE_OVER_LATENCY_MS
    else:
        max_age = number(name, "max_frame_age_ms", max_frame_age_ms, 0.0, 60000.0, "ms", low_open=True)
        if not max_age > latency:
            msg = (f"{name} camera: max_frame_age_ms: expected more than latency_ms ({latency:g} ms: every frame is at "
                   f"least that old when it arrives), found {max_age:g}")
            raise ValueError(msg)
    timeout = number(name, "timeout_s", timeout_s, 0.01, 600.0, "s")
    if not timeout * 1000.0 > latency:
        msg = (f"{name} camera: timeout_s: expected more than latency_ms ({latency:g} ms: no fresh frame can arrive "
               f"sooner), found {timeout:g} s")
        raise ValueError(msg)
    return latency / 1000.0, max_age / 1000.0, timeout


def attempts(name: str, value: Any = DEFAULT_RECONNECT_ATTEMPTS) -> int:
    """The checked ``reconnect_attempts``."""
    return int(number(name, "reconnect_attempts", value, 0, 100, "", integer=True))
