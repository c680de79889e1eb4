"""Pinhole camera model with OpenCV's distortion (k1, k2, p1, p2, k3) and the optics of its lens."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike


@dataclass(frozen=True)
class CameraModel:
    """Intrinsics of one camera, plus the lens facts the renderer needs for defocus.

    Attributes:
        name: 'global' or 'local' (or any label).
        width, height: image size in pixels.
        K: (3, 3) camera matrix in pixels.
        dist: (5,) OpenCV distortion coefficients k1, k2, p1, p2, k3.
        pixel_pitch_mm: sensor pixel size (3.45 um on the MER-502-79U3M).
        focal_length_mm: lens focal length.
        f_number: aperture, for the thin-lens blur circle.
        focus_distance_mm: object distance that is in focus.
    """

    name: str
    width: int
    height: int
    K: np.ndarray = field(repr=False)
    dist: np.ndarray = field(repr=False)
    pixel_pitch_mm: float = 0.00345
    focal_length_mm: float = 8.0
    f_number: float = 4.0
    focus_distance_mm: float = 300.0

    def __post_init__(self) -> None:
        K = np.asarray(self.K, dtype=np.float64)
        dist = np.asarray(self.dist, dtype=np.float64).ravel()
        if K.shape != (3, 3) or not np.allclose(K[2], (0, 0, 1)) or K[0, 0] <= 0 or K[1, 1] <= 0:
            msg = f"camera {self.name}: expected K (3, 3) with positive focal lengths and last row (0, 0, 1), got {K.tolist()}"
            raise ValueError(msg)
        if dist.shape != (5,):
            msg = f"camera {self.name}: expected 5 distortion coefficients (k1, k2, p1, p2, k3), got {dist.size}"
            raise ValueError(msg)
        if self.width <= 0 or self.height <= 0:
            msg = f"camera {self.name}: expected a positive image size, got {self.width} x {self.height}"
            raise ValueError(msg)
        object.__setattr__(self, "K", K)
        object.__setattr__(self, "dist", dist)

    @classmethod
    def from_lens(
        cls,
        name: str,
        focal_length_mm: float,
        focus_distance_mm: float,
        width: int = 2448,
        height: int = 2048,
        pixel_pitch_mm: float = 0.00345,
        f_number: float = 4.0,
        principal_offset_px: tuple[float, float] = (0.0, 0.0),
        dist: ArrayLike = (0.0, 0.0, 0.0, 0.0, 0.0),
    ) -> "CameraModel":
        """A camera from its lens and sensor: f in pixels is focal length over pixel pitch."""
        f_px = focal_length_mm / pixel_pitch_mm
        K = np.array(
            [
                [f_px, 0.0, (width - 1) / 2.0 + principal_offset_px[0]],
                [0.0, f_px, (height - 1) / 2.0 + principal_offset_px[1]],
                [0.0, 0.0, 1.0],
            ]
        )
        return cls(name, width, height, K, np.asarray(dist, float), pixel_pitch_mm, focal_length_mm, f_number, focus_distance_mm)

    @property
    def focal_px(self) -> float:
        return float((self.K[0, 0] + self.K[1, 1]) / 2.0)

    def distort_normalised(self, xy: ArrayLike) -> np.ndarray:
        """Apply the distortion model to normalised image coordinates (N, 2)."""
        k1, k2, p1, p2, k3 = self.dist
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        x, y = xy[:, 0], xy[:, 1]
        r2 = x * x + y * y
        radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
        yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
        return np.column_stack([xd, yd])

    def normalised_to_pixels(self, xy: ArrayLike) -> np.ndarray:
        """Distort normalised coordinates (N, 2) and map them to pixels."""
        d = self.distort_normalised(xy)
        return np.column_stack([self.K[0, 0] * d[:, 0] + self.K[0, 1] * d[:, 1] + self.K[0, 2], self.K[1, 1] * d[:, 1] + self.K[1, 2]])

    def project(self, points_C: ArrayLike) -> np.ndarray:
        """Project points (N, 3) given in the camera frame (mm) to distorted pixels (N, 2)."""
        points = np.asarray(points_C, dtype=np.float64).reshape(-1, 3)
        return self.normalised_to_pixels(points[:, :2] / points[:, 2:3])

    def blur_diameter_px(self, distance_mm: ArrayLike) -> np.ndarray:
        """Thin-lens blur-circle diameter (pixels) for objects at ``distance_mm`` along the axis."""
        f = self.focal_length_mm
        aperture = f / self.f_number
        s = np.asarray(distance_mm, dtype=np.float64)
        blur_mm = aperture * f * np.abs(s - self.focus_distance_mm) / (s * (self.focus_distance_mm - f))
        return blur_mm / self.pixel_pitch_mm
