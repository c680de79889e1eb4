"""Where a panel's rectangle falls in a camera's image: the pixel extent of its projected outline.

The renderer bounds the pixels it paints a panel on with it, and the paint order bounds the rays it
compares two panels along. Both need the outline's extent (distortion included), or to know that
only the whole frame bounds it: the panel reaches behind the camera or far outside the field, where
the distortion polynomial means nothing. Each then pads and clips the extent to its own grid (an
extent clipped away lies off the frame).
"""

from __future__ import annotations

import numpy as np

from skills import geometry

NEAR_PLANE_MM = 1.0
FAR_FIELD = 2.0  # beyond this |x / z| or |y / z| the projection of an outline point is not trusted


def outline_extent_px(camera, P2C: np.ndarray, size_mm, samples_per_edge: int) -> tuple[float, float, float, float] | None:
    """(x_min, y_min, x_max, y_max) in full-resolution pixels of a panel's rectangle (``size_mm``, centred
    on its frame P, which ``P2C`` places in the camera frame), from ``samples_per_edge`` points along each
    edge (2: the corners). None when the panel reaches behind the camera or far out of the field: then
    only the whole frame bounds it. The extent is not clipped to the frame."""
    half_w, half_h = size_mm[0] / 2.0, size_mm[1] / 2.0
    t = np.linspace(-1.0, 1.0, samples_per_edge)
    one = np.ones_like(t)
    outline = np.concatenate([np.column_stack([t * half_w, -one * half_h]), np.column_stack([t * half_w, one * half_h]),
                              np.column_stack([-one * half_w, t * half_h]), np.column_stack([one * half_w, t * half_h])])
    points_C = geometry.transform_points(P2C, np.column_stack([outline, np.zeros(len(outline))]))
    if np.any(points_C[:, 2] <= NEAR_PLANE_MM):
        return None
    if np.max(np.abs(points_C[:, :2] / points_C[:, 2:3])) > FAR_FIELD:
        return None
    px = camera.project(points_C)
    return float(px[:, 0].min()), float(px[:, 1].min()), float(px[:, 0].max()), float(px[:, 1].max())
