"""View planning for the start-pose search: where to point the global camera next.

Two strategies, both pure functions of the start pose and the rig:
- :func:`pan_tilt_views` (ours): the global camera turns about its own optical centre in steps of its
  field of view less an overlap, ring by ring outwards from the start view. Turning covers the
  scene far faster than translating: one step sweeps ~60 deg, i.e. > 1 m at 1-1.5 m, with no reach
  spent on travel; the search leaf stops as soon as every task code has been seen.
- :func:`grid_views` (the paper's baseline): the camera translates on a grid of fixed steps (0.5 m for
  a 2 x 1.6 m field) in its image plane, centred on the start.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from skills import geometry
from skills.vision.camera import CameraModel


def field_of_view_rad(camera: CameraModel) -> tuple[float, float]:
    """Full horizontal and vertical angles of view of a camera."""
    return (
        float(2.0 * np.arctan(camera.width / 2.0 / camera.K[0, 0])),
        float(2.0 * np.arctan(camera.height / 2.0 / camera.K[1, 1])),
    )


def pan_tilt_views(
    F2B_start: np.ndarray,
    G2F: np.ndarray,
    camera: CameraModel,
    overlap: float = 0.15,
    max_pan_rad: float = np.radians(100.0),
    max_tilt_rad: float = np.radians(60.0),
) -> list[np.ndarray]:
    """Flange poses that turn the global camera about its centre, nearest views first.

    Args:
        F2B_start: (4, 4) flange pose at the start of the search.
        G2F: (4, 4) global camera in the flange frame.
        camera: the global camera (for its field of view).
        overlap: fraction of the field of view shared by neighbouring views.
        max_pan_rad, max_tilt_rad: how far the search may turn (left/right, up/down).

    Returns:
        Flange poses, the start pose first, then by increasing turn.
    """
    if not 0.0 <= overlap < 0.9:
        msg = f"pan_tilt_views: expected 0 <= overlap < 0.9, got {overlap}"
        raise ValueError(msg)
    fov_h, fov_v = field_of_view_rad(camera)
    step_pan, step_tilt = fov_h * (1.0 - overlap), fov_v * (1.0 - overlap)
    n_pan, n_tilt = int(max_pan_rad // step_pan), int(max_tilt_rad // step_tilt)
    offsets = [(i, j) for i in range(-n_pan, n_pan + 1) for j in range(-n_tilt, n_tilt + 1)]
    # Ring by ring; within a ring, pan before tilt: stations of a line mostly sit side by side.
    offsets.sort(key=lambda ij: (max(abs(ij[0]), abs(ij[1])), abs(ij[1]), abs(ij[0]), -ij[0], -ij[1]))
    G2B_start = F2B_start @ G2F
    F2G = geometry.invert(G2F)
    views = []
    for i, j in offsets:
        # Pan about the camera's y axis (image vertical), tilt about its x axis.
        turn = Rotation.from_euler("yx", (i * step_pan, -j * step_tilt))
        views.append(G2B_start @ geometry.make_transform(turn, (0.0, 0.0, 0.0)) @ F2G)
    return views


def grid_views(F2B_start: np.ndarray, G2F: np.ndarray, step_mm: float = 500.0, columns: int = 3, rows: int = 3) -> list[np.ndarray]:
    """Flange poses that translate the global camera on a grid in its image plane (the paper's sweep).

    The grid is centred on the start pose and visited row by row in a snake, starting at the centre
    view so that a target seen at the start counts at once.
    """
    if step_mm <= 0 or columns < 1 or rows < 1:
        msg = f"grid_views: expected a positive step and grid size, got step {step_mm} mm, {columns} x {rows}"
        raise ValueError(msg)
    G2B_start = F2B_start @ G2F
    F2G = geometry.invert(G2F)
    cells = []
    for r in range(rows):
        cols = range(columns) if r % 2 == 0 else range(columns - 1, -1, -1)
        cells += [(c - (columns - 1) / 2.0, r - (rows - 1) / 2.0) for c in cols]
    cells.sort(key=lambda cr: cr != (0.0, 0.0))
    return [G2B_start @ geometry.from_rotvec((0, 0, 0), (c * step_mm, r * step_mm, 0.0)) @ F2G for c, r in cells]
