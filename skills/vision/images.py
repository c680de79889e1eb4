"""Input checks for the vision functions: one clear error for an image that cannot be measured."""

from __future__ import annotations

import numpy as np

from skills.vision.camera import CameraModel

SUPPORTED_DTYPES = (np.uint8, np.uint16)
MIN_SIDE_PX = 8


def check_image(image: object, name: str = "image") -> np.ndarray:
    """Return ``image`` as a 2-D uint8 or uint16 array after checking it.

    Raises:
        ValueError: if it is not a numpy array, not 2-D (one channel), not 8- or 16-bit, or empty.
    """
    if not isinstance(image, np.ndarray):
        msg = f"{name}: expected a 2-D numpy array of uint8 or uint16 pixels, got {type(image).__name__}"
        raise ValueError(msg)
    if image.ndim != 2:
        msg = f"{name}: expected a 2-D (single-channel) image, got an array with shape {image.shape}"
        raise ValueError(msg)
    if image.dtype not in SUPPORTED_DTYPES:
        msg = f"{name}: expected uint8 or uint16 pixels, got dtype {image.dtype}"
        raise ValueError(msg)
    if image.size == 0 or min(image.shape) < MIN_SIDE_PX:
        msg = f"{name}: expected a non-empty image at least {MIN_SIDE_PX} x {MIN_SIDE_PX} pixels, got shape {image.shape}"
        raise ValueError(msg)
    return image


def check_image_for_camera(image: object, camera: CameraModel, name: str = "image") -> np.ndarray:
    """Check an image as :func:`check_image` and that its size matches the camera's intrinsics.

    Raises:
        ValueError: as :func:`check_image`, or if the image is not ``camera.height x camera.width``.
    """
    array = check_image(image, name)
    if array.shape != (camera.height, camera.width):
        msg = (
            f"{name}: expected {camera.height} x {camera.width} pixels (rows x columns) to match camera "
            f"{camera.name!r}, got {array.shape[0]} x {array.shape[1]}"
        )
        raise ValueError(msg)
    return array
