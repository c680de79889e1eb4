"""GenICam cameras (USB3 Vision, GigE Vision: the paper's Daheng MER-502 and most industrial cameras)
through a GenTL producer, with ``harvesters``.

OpenCV's VideoCapture does not speak GenICam; a GenTL producer (a ``.cti`` file from the camera maker)
does. Features are set by their GenICam names (``ExposureTime``, ``Gain``, ``PixelFormat``,
``TriggerMode``, ...) in the order given; a name the device does not have, or a value it refuses, is
bad input (ValueError, with what it offers). Acquisition runs continuously (or on a software trigger
per capture); a frame that does not come in time, or comes incomplete (lost packets), is a
:class:`~skills.vision.frames.CameraFault`. Frames are converted to 2-D 8- or 16-bit grey.

Optional: ``pip install -e '.[genicam]'`` (harvesters and the genicam wheel).
"""

from __future__ import annotations

import difflib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from skills.clock import Clock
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
CONFIG_KEYS = ("cti", "device", "features", "timeout_s", "software_trigger")


def _info(info: Any, key: str) -> str | None:
    """A device-information field, or None when the producer does not offer it (GenTL raises)."""
    try:
        value = getattr(info, key)
    except Exception:  # genicam's NotAvailableException and kin
        return None
    return None if value is None else str(value)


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
        clock: stamps the frames.
        device: which device: its id, serial number, user-defined name, or index; None for the only one.
        features: GenICam feature names and values, set in order before acquisition starts.
        timeout_s: how long a capture waits for a frame before it is a CameraFault.
        software_trigger: set ``TriggerMode=On``, ``TriggerSource=Software`` and fire ``TriggerSoftware``
            on each capture (so each frame is taken after the arm has settled).
    """

    def __init__(self, name: str, cti: str | Path, clock: Clock, device: str | int | None = None,
                 features: Mapping[str, Any] | None = None, timeout_s: float = 2.0, software_trigger: bool = False) -> None:
        self.name = name
        self._clock = clock
        self.timeout_s = float(timeout_s)
        if not self.timeout_s > 0:
            msg = f"{name} camera: expected a positive timeout_s, got {timeout_s!r}"
            raise ValueError(msg)
        path = Path(cti)
        if not path.is_file():
            msg = f"{name} camera: no GenTL producer at {path} (expected the camera maker's .cti file)"
            raise ValueError(msg)
        self._cti = str(path.resolve())
        self._harvester = _open_producer(self._cti)
        self._acquirer = None
        try:
            self._acquirer = self._harvester.create(self._select(device))
            node_map = self._acquirer.remote_device.node_map
            for feature, value in (features or {}).items():
                self._set(node_map, str(feature), value)
            self.software_trigger = bool(software_trigger)
            if self.software_trigger:
                for feature, value in (("TriggerMode", "On"), ("TriggerSource", "Software")):
                    self._set(node_map, feature, value)
            self._node_map = node_map
            self._acquirer.start()
        except Exception:
            self.close()
            raise

    def _select(self, device: str | int | None) -> dict[str, Any] | int:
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

    def _set(self, node_map: Any, feature: str, value: Any) -> None:
        if not node_map.has_node(feature):
            names = [n for n in dir(node_map) if n[:1].isupper()]
            close = difflib.get_close_matches(feature, names, n=3)
            hint = f"; did you mean {', '.join(close)}?" if close else ""
            msg = f"{self.name} camera: the device has no feature {feature!r}{hint}"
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
            msg = f"{self.name} camera: feature {feature} = {value!r} refused{offers}: {str(error).splitlines()[0][:200]}"
            raise ValueError(msg) from None

    def feature(self, name: str) -> Any:
        """A feature's current value."""
        return getattr(self._node_map, name).value

    def capture(self) -> Frame:
        """One frame as 2-D grey; CameraFault on a timeout or an incomplete frame."""
        if self._acquirer is None:
            msg = f"{self.name} camera: closed"
            raise CameraFault(msg)
        if self.software_trigger:
            self._node_map.TriggerSoftware.execute()
        try:
            with self._acquirer.fetch(timeout=self.timeout_s) as buffer:
                image = self._image(buffer)
        except CameraFault:
            raise
        except Exception as error:  # harvesters' timeout and transport errors
            kind = "timed out" if "timeout" in type(error).__name__.lower() or "timeout" in str(error).lower() else "failed"
            msg = f"{self.name} camera: no frame within {self.timeout_s:g} s (fetch {kind}: {type(error).__name__})"
            raise CameraFault(msg) from None
        return Frame(image, self.name, self._clock.now(), Frame.digest_of(image))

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
    """From a task's ``cameras: {NAME: {genicam: {cti: PATH, device: ID, features: {...}, timeout_s: 2,
    software_trigger: false}}}`` entry (``cti`` relative to the task file's folder)."""
    if not isinstance(config, Mapping):
        msg = f"{name} camera: genicam: expected a mapping with {', '.join(CONFIG_KEYS)}, found {config!r}"
        raise ValueError(msg)
    unknown = sorted(set(config) - set(CONFIG_KEYS))
    if unknown or "cti" not in config:
        msg = f"{name} camera: genicam: expected 'cti' (the GenTL producer) and some of {list(CONFIG_KEYS[1:])}, found {sorted(config)}"
        raise ValueError(msg)
    features = config.get("features") or {}
    if not isinstance(features, Mapping):
        msg = f"{name} camera: genicam.features: expected a mapping of GenICam feature names to values, found {features!r}"
        raise ValueError(msg)
    return GenICamCamera(name, Path(base_dir) / str(config["cti"]), clock, config.get("device"), features,
                         float(config.get("timeout_s", 2.0)), bool(config.get("software_trigger", False)))
