"""What a camera backend returns, and the interface every backend (simulated, files, real) offers."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np


@dataclass(frozen=True)
class Frame:
    """One captured image: 2-D uint8 pixels, the camera's name, the clock time, a content digest."""

    image: np.ndarray = field(repr=False)
    camera: str
    timestamp: float
    digest: str = ""

    @staticmethod
    def digest_of(image: np.ndarray) -> str:
        """A short, stable digest of the pixels (blake2b, 16 hex digits)."""
        return hashlib.blake2b(np.ascontiguousarray(image).tobytes(), digest_size=8).hexdigest()


class CameraFault(RuntimeError):
    """The camera did not deliver a frame (timeout, disconnected)."""


class CameraBackend(Protocol):
    name: str

    def capture(self) -> Frame:
        """Capture one frame now. Raises CameraFault when no frame comes."""
