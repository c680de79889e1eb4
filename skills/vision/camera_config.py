"""Checks for a task's ``cell.cameras.NAME`` settings, shared by every camera backend.

Each check names the camera and the key, says what was expected and what was found, and for an
unknown key the closest known one.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable, Mapping
from typing import Any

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
