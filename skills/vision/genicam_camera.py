"""GenICam cameras (USB3 Vision, GigE Vision: the paper's Daheng MER-502 and most industrial cameras)
through a GenTL producer, with ``harvesters``.

OpenCV's VideoCapture does not speak GenICam; a GenTL producer (a ``.cti`` file from the camera maker)
does. Features are set by their GenICam names (``ExposureTime``, ``Gain``, ``PixelFormat``, ...) in the
order given, on the device (``features:``) or on the data stream (``stream_features:``, e.g.
``StreamBufferHandlingMode: NewestOnly``); a name the device does not have, or a value it refuses, is
bad input (ValueError, with the closest names or what it offers). Frames are converted to 2-D 8- or
16-bit grey.

A capture returns a frame whose exposure started after the call, or a CameraFault:

- ``trigger: software`` (the default, ``auto``, where the device has ``TriggerMode``, ``TriggerSource:
  Software`` and ``TriggerSoftware``): stray buffered frames are dropped, the trigger is fired, and the
  frame it exposes is returned (``exposed_at`` = the trigger's time).
- ``trigger: free_run`` (``auto`` on a device without a software trigger): every buffered frame is
  dropped (the producer hands out the oldest first), then the first frame that arrives at least
  ``max(latency_ms, ExposureTime)`` after the call and whose device frame id and timestamp (when the
  producer gives them) are newer than every dropped one is returned (``exposed_at`` = its arrival less
  ``latency_ms``). Set ``latency_ms`` to the device's longest delay from exposure start to delivery.

No such frame within ``timeout_s``, an incomplete frame (lost packets), or a frame older than
``max_frame_age_ms`` when returned, is a :class:`~skills.vision.frames.CameraFault`.

Optional: ``pip install -e '.[genicam]'`` (harvesters and the genicam wheel).
"""

from __future__ import annotations

import difflib
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from skills.clock import Clock
from skills.keys import names
from skills.vision import camera_config
from skills.vision.frames import CameraFault, Frame

# Pixel formats (GenICam SFNC names) and how they become grey: (channels, dtype, OpenCV conversion).
_FORMATS: dict[str, tuple[int, Any, int | None]] = {
    "Mono8": (1, np.uint8, None),
    "Mono10": (1, np.uint16, None),
    "Mono12": (1, np.uint16, None),
    "Mono16": (1, np.uint16, None),
    "RGB8": (3, np.uint8, cv2.COLOR_RGB2GRAY),
    "BGR8": (3, np.uint8, cv2.COLOR_BGR2GRAY),
    "RGBa8": (4, np.uint8, cv2.COLOR_RGBA2GRAY),
    "BGRa8": (4, np.uint8, cv2.COLOR_BGRA2GRAY),
    "BayerRG8": (1, np.uint8, cv2.COLOR_BayerRG2GRAY),
    "BayerGR8": (1, np.uint8, cv2.COLOR_BayerGR2GRAY),
    "BayerGB8": (1, np.uint8, cv2.COLOR_BayerGB2GRAY),
    "BayerBG8": (1, np.uint8, cv2.COLOR_BayerBG2GRAY),
}
CONFIG_KEYS = names(camera_config.GENICAM_KEYS)
TRIGGERS = camera_config.TRIGGERS
_SOFTWARE_TRIGGER = (("TriggerMode", "On"), ("TriggerSource", "Software"))
# How long a drain waits for one more buffered frame (s): buffered frames are there at once.
_DRAIN_WAIT_S = 0.0005


def _optional(source: Any, key: str, kind: type = str) -> Any:
    """A field a GenTL producer may not offer (reading it raises), as ``kind``; None when it is not there:
    a device's information (serial, model), a buffer's frame id or device timestamp."""
    try:
        value = getattr(source, key)
    except Exception:  # genicam's NotAvailableException and kin
        return None
    return None if value is None else kind(value)


def _info(info: Any, key: str) -> str | None:
    """A device-information field, or None when the producer does not offer it."""
    return _optional(info, key, str)


# One Harvester per GenTL producer in a process: a producer is loaded once, and a second Harvester on
# the same .cti finds no device (both cameras of a cell often come from the same maker).
_PRODUCERS: dict[str, list[Any]] = {}  # cti path -> [harvester, users]


def _open_producer(cti: str) -> Any:
    entry = _PRODUCERS.get(cti)
    if entry is None:
        harvester = _harvester_class()()
        try:
            harvester.add_file(cti)
            harvester.update()
        except Exception:
            harvester.reset()
            raise
        entry = _PRODUCERS[cti] = [harvester, 0]
    entry[1] += 1
    return entry[0]


def _close_producer(cti: str) -> None:
    entry = _PRODUCERS.get(cti)
    if entry is None:
        return
    entry[1] -= 1
    if entry[1] <= 0:
        del _PRODUCERS[cti]
        entry[0].reset()


def _buffer_info(buffer: Any, key: str) -> int | None:
    """A buffer's frame id or device timestamp, or None when the producer does not give it."""
    return _optional(buffer, key, int)


def _newer(arrival: float, threshold: float, frame_id: int | None, dropped_id: int | None, stamp: int | None,
           dropped_stamp: int | None) -> bool:
    """Whether a free-running frame counts as exposed after the call: it arrived late enough, and its device
    frame id and timestamp (when known) come after every frame dropped at the call."""
    if arrival < threshold:
        return False
    if frame_id is not None and dropped_id is not None and frame_id <= dropped_id:
        return False
    return not (stamp is not None and dropped_stamp is not None and stamp <= dropped_stamp)


def _harvester_class() -> Any:
    try:
        from harvesters.core import Harvester
    except ImportError:
        msg = "GenICam cameras need harvesters and genicam: pip install -e '.[genicam]'"
        raise ValueError(msg) from None
    return Harvester


class GenICamCamera:
    """One GenICam device of a GenTL producer.

    Args:
        name: ``global`` or ``local`` (for messages).
        cti: path of the GenTL producer (``.cti``).
        clock: stamps the frames; it must follow wall time (WallClock) for the freshness checks.
        device: which device: its id, serial number, user-defined name, or index; None for the only one.
        features: GenICam feature names and values of the device, set in order before acquisition starts.
        stream_features: feature names and values of the data stream (the producer's side, e.g.
            ``StreamBufferHandlingMode: NewestOnly``), set in order before acquisition starts.
        trigger: ``auto`` (software where the device has it, else free run), ``software`` (refused when the
            device has no software trigger) or ``free_run``; see the module's docstring.
        latency_ms: the longest delay from exposure start to the frame's arrival (ms, 0-10000, default 0).
        max_frame_age_ms: the oldest a returned frame may be (ms, above latency_ms, default latency_ms + 1000).
        timeout_s: how long a capture waits for a fresh frame before it is a CameraFault (s, 0.01-600, default 2).
        software_trigger: the former switch, kept for old task files: true is ``trigger: software``, false
            ``trigger: free_run``.
    """

    def __init__(self, name: str, cti: str | Path, clock: Clock, device: str | int | None = None,
                 features: Mapping[str, Any] | None = None, timeout_s: float = camera_config.DEFAULT_TIMEOUT_S,
                 software_trigger: bool | None = None, *, stream_features: Mapping[str, Any] | None = None,
                 trigger: str = "auto", latency_ms: float = 0.0, max_frame_age_ms: float | None = None) -> None:
        self.name = name
        self._clock = clock
        self.latency_s, self.max_frame_age_s, self.timeout_s = camera_config.freshness(name, latency_ms, max_frame_age_ms, timeout_s)
        if trigger not in TRIGGERS:
            close = difflib.get_close_matches(str(trigger), TRIGGERS, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            msg = f"{name} camera: trigger: expected one of {', '.join(TRIGGERS)}, found {trigger!r}{hint}"
            raise ValueError(msg)
        if software_trigger is not None:
            legacy = "software" if software_trigger else "free_run"
            if trigger not in ("auto", legacy):
                msg = f"{name} camera: software_trigger: {bool(software_trigger)} contradicts trigger: {trigger} (use trigger alone)"
                raise ValueError(msg)
            trigger = legacy
        path = Path(cti)
        if not path.is_file():
            msg = f"{name} camera: no GenTL producer at {path} (expected the camera maker's .cti file)"
            raise ValueError(msg)
        self._cti = str(path.resolve())
        self._harvester = _open_producer(self._cti)
        self._acquirer = None
        self._last_arrival: float | None = None
        try:
            index = self._select(device)
            self.source = f"{path.name} device {_info(self._harvester.device_info_list[index], 'id_')}"
            self._acquirer = self._harvester.create(index)
            node_map = self._acquirer.remote_device.node_map
            for feature, value in (features or {}).items():
                self._set(node_map, str(feature), value)
            if stream_features:
                stream_map = self._acquirer.data_streams[0].node_map
                for feature, value in stream_features.items():
                    self._set(stream_map, str(feature), value, "data stream")
            if trigger == "auto":
                trigger = "software" if self._has_software_trigger(node_map) else "free_run"
            self.trigger = trigger
            self.software_trigger = trigger == "software"
            if self.software_trigger:
                for feature, value in _SOFTWARE_TRIGGER:
                    self._set(node_map, feature, value)
                if not node_map.has_node("TriggerSoftware"):
                    msg = f"{name} camera: the device has no feature 'TriggerSoftware' (needed for trigger: software)"
                    raise ValueError(msg)
            self._node_map = node_map
            self._acquirer.start()
        except Exception:
            self.close()
            raise

    @staticmethod
    def _has_software_trigger(node_map: Any) -> bool:
        if not all(node_map.has_node(n) for n in ("TriggerMode", "TriggerSource", "TriggerSoftware")):
            return False
        try:
            return "Software" in node_map.TriggerSource.symbolics
        except Exception:  # a TriggerSource that is not an enumeration
            return False

    def _select(self, device: str | int | None) -> int:
        devices = list(self._harvester.device_info_list)
        described = [f"{_info(d, 'id_')} (serial {_info(d, 'serial_number')})" for d in devices]
        if not devices:
            msg = f"{self.name} camera: the GenTL producer finds no device"
            raise ValueError(msg)
        if device is None:
            if len(devices) > 1:
                msg = f"{self.name} camera: the GenTL producer finds {len(devices)} devices; name one with device: ({', '.join(described)})"
                raise ValueError(msg)
            return 0
        if isinstance(device, int) and not isinstance(device, bool):
            if not 0 <= device < len(devices):
                msg = f"{self.name} camera: device index {device} out of range; devices: {', '.join(described)}"
                raise ValueError(msg)
            return device
        for index, info in enumerate(devices):
            if str(device) in (_info(info, "id_"), _info(info, "serial_number"), _info(info, "user_defined_name")):
                return index
        msg = f"{self.name} camera: no device {device!r}; devices: {', '.join(described)}"
        raise ValueError(msg)

    def _set(self, node_map: Any, feature: str, value: Any, owner: str = "device") -> None:
        if not node_map.has_node(feature):
            names = [n for n in dir(node_map) if n[:1].isupper()]
            close = difflib.get_close_matches(feature, names, n=3)
            hint = f"; did you mean {', '.join(close)}?" if close else ""
            msg = f"{self.name} camera: the {owner} has no feature {feature!r}{hint}"
            raise ValueError(msg)
        node = getattr(node_map, feature)
        try:
            node.value = value
        except Exception as error:  # genicam raises its own types; all are bad input here
            offers = ""
            if hasattr(node, "symbolics"):
                offers = f" (it offers {', '.join(node.symbolics)})"
            elif hasattr(node, "min") and hasattr(node, "max"):
                offers = f" (range {node.min} to {node.max})"
            msg = f"{self.name} camera: {owner} feature {feature} = {value!r} refused{offers}: {str(error).splitlines()[0][:200]}"
            raise ValueError(msg) from None

    def feature(self, name: str) -> Any:
        """A device feature's current value."""
        return getattr(self._node_map, name).value

    def stream_feature(self, name: str) -> Any:
        """A data stream feature's current value."""
        return getattr(self._acquirer.data_streams[0].node_map, name).value

    def _exposure_s(self) -> float | None:
        """The device's ExposureTime (s), when it has one (SFNC: microseconds)."""
        try:
            return float(self._node_map.ExposureTime.value) / 1e6 if self._node_map.has_node("ExposureTime") else None
        except Exception:  # not readable now
            return None

    def _drain(self) -> tuple[int | None, int | None]:
        """Drop every buffered frame; the newest dropped (frame id, device timestamp), each None when unknown."""
        newest_id = newest_stamp = None
        while (buffer := self._acquirer.try_fetch(timeout=_DRAIN_WAIT_S)) is not None:
            frame_id, stamp = _buffer_info(buffer, "frame_id"), _buffer_info(buffer, "timestamp_ns")
            buffer.queue()
            newest_id = frame_id if frame_id is not None else newest_id
            newest_stamp = stamp if stamp is not None else newest_stamp
        return newest_id, newest_stamp

    def capture(self) -> Frame:
        """One frame exposed after the call, as 2-D grey; CameraFault on a timeout, an incomplete or a stale frame."""
        if self._acquirer is None:
            msg = f"{self.name} camera: closed"
            raise CameraFault(msg)
        called = self._clock.now()
        deadline = time.monotonic() + self.timeout_s  # the device's physical time; stamps are the clock's
        try:
            dropped_id, dropped_stamp = self._drain()
            triggered = None
            if self.software_trigger:
                triggered = self._clock.now()
                self._node_map.TriggerSoftware.execute()
            threshold = called + max(self.latency_s, self._exposure_s() or 0.0)
            while True:
                remaining = deadline - time.monotonic()
                buffer = self._acquirer.try_fetch(timeout=remaining) if remaining > 0 else None
                if buffer is None:
                    raise CameraFault(self._timeout_message(called))
                arrival = self._last_arrival = self._clock.now()
                with buffer:
                    frame_id, stamp = _buffer_info(buffer, "frame_id"), _buffer_info(buffer, "timestamp_ns")
                    if triggered is None and not _newer(arrival, threshold, frame_id, dropped_id, stamp, dropped_stamp):
                        continue  # free run: exposed before the call, or buffered before the drain
                    image = self._image(buffer)
                break
        except CameraFault:
            raise
        except Exception as error:  # harvesters' transport errors
            msg = f"{self.name} camera: no frame from {self.source} (fetch failed: {type(error).__name__}: {str(error).splitlines()[0][:200]})"
            raise CameraFault(msg) from None
        exposed_at = triggered if triggered is not None else arrival - self.latency_s
        now = self._clock.now()
        if now - exposed_at > self.max_frame_age_s:
            msg = (f"{self.name} camera: the frame from {self.source} was {1000 * (now - exposed_at):.0f} ms old when returned, "
                   f"over max_frame_age_ms {1000 * self.max_frame_age_s:g}")
            raise CameraFault(msg)
        return Frame(image, self.name, now, Frame.digest_of(image), exposed_at=exposed_at, exposure_s=self._exposure_s(),
                     device_timestamp_ns=stamp, frame_id=frame_id)

    def _timeout_message(self, called: float) -> str:
        now = self._clock.now()
        last = ("no frame has arrived yet" if self._last_arrival is None
                else f"the last frame arrived {now - self._last_arrival:.2f} s ago")
        return (f"{self.name} camera: no frame within {self.timeout_s:g} s (fetch timed out; {self.trigger.replace('_', ' ')}, "
                f"from {self.source}; waited {now - called:.2f} s; {last})")

    def _image(self, buffer: Any) -> np.ndarray:
        components = buffer.payload.components if buffer.payload is not None else []
        if not components:
            msg = f"{self.name} camera: an empty frame (lost packets)"
            raise CameraFault(msg)
        component = components[0]
        pixel_format = str(component.data_format)
        if pixel_format not in _FORMATS:
            msg = f"{self.name} camera: pixel format {pixel_format} is not supported; set PixelFormat to one of {', '.join(_FORMATS)}"
            raise CameraFault(msg)
        channels, dtype, conversion = _FORMATS[pixel_format]
        width, height = int(component.width), int(component.height)
        data = np.asarray(component.data)
        expected = width * height * channels
        if data.size != expected:
            msg = f"{self.name} camera: an incomplete frame ({data.size} of {expected} values, lost packets)"
            raise CameraFault(msg)
        image = data.astype(dtype, copy=False).reshape(height, width, channels) if channels > 1 else data.astype(dtype, copy=False).reshape(height, width)
        image = cv2.cvtColor(image, conversion) if conversion is not None else image
        return np.array(image, copy=True)  # the buffer goes back to the producer after the with-block

    def close(self) -> None:
        acquirer, self._acquirer = self._acquirer, None
        if acquirer is not None:
            try:
                acquirer.stop()
            finally:
                acquirer.destroy()
        if self._harvester is not None:
            self._harvester = None
            _close_producer(self._cti)


def genicam_from_config(name: str, config: Mapping[str, Any], base_dir: Path, clock: Clock) -> GenICamCamera:
    """From a task's ``cell.cameras.NAME.genicam`` entry (``cti`` relative to the task file's folder)::

        genicam:
          cti: PATH                 # the GenTL producer
          device: ID                # id, serial number, user-defined name or index; omit for the only one
          features: {ExposureTime: 10000, PixelFormat: Mono8}     # device node map, in order
          stream_features: {StreamBufferHandlingMode: NewestOnly}  # data stream node map, in order
          trigger: auto             # auto | software | free_run (see the module's docstring)
          latency_ms: 0             # ms, 0-10000: longest delay from exposure start to arrival
          max_frame_age_ms: 1000    # ms, above latency_ms, up to 60000; default latency_ms + 1000
          timeout_s: 2              # s, 0.01-600, above latency_ms
          software_trigger: false   # the former switch: true = trigger: software, false = free_run
    """
    if not isinstance(config, Mapping):
        msg = f"{name} camera: genicam: expected a mapping with {', '.join(CONFIG_KEYS)}, found {config!r}"
        raise ValueError(msg)
    camera_config.check_keys(name, "genicam: ", config, CONFIG_KEYS)
    if "cti" not in config:
        msg = f"{name} camera: genicam: expected 'cti' (the GenTL producer) and some of {list(CONFIG_KEYS[1:])}, found {sorted(config)}"
        raise ValueError(msg)
    maps = {}
    for key in ("features", "stream_features"):
        maps[key] = config.get(key) or {}
        if not isinstance(maps[key], Mapping):
            owner = "device" if key == "features" else "data stream"
            msg = f"{name} camera: genicam.{key}: expected a mapping of GenICam feature names to values (the {owner}'s), found {maps[key]!r}"
            raise ValueError(msg)
    software_trigger = config.get("software_trigger")
    if software_trigger is not None and not isinstance(software_trigger, bool):
        msg = f"{name} camera: genicam.software_trigger: expected true or false, found {software_trigger!r}"
        raise ValueError(msg)
    return GenICamCamera(name, Path(base_dir) / str(config["cti"]), clock, config.get("device"), maps["features"],
                         config.get("timeout_s", camera_config.DEFAULT_TIMEOUT_S), software_trigger,
                         stream_features=maps["stream_features"], trigger=config.get("trigger", "auto"),
                         latency_ms=config.get("latency_ms", 0.0), max_frame_age_ms=config.get("max_frame_age_ms"))
