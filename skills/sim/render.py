"""Render camera frames of bright discs: exact conic projection, lens distortion, defocus, noise.

Each disc (a retro-reflective dot, a stray blob) is a flat circle in the world. Its image is the
exact conic that the plane homography maps the circle to, drawn with anti-aliased coverage at the
*undistorted* positions of the pixel samples (so lens distortion is exact), blurred by a thin-lens
pillbox of the diameter ``camera.blur_diameter_px(depth)`` for that disc's own depth, then scaled by
exposure and a smooth illumination gradient. Shot and read noise and 8-bit saturation finish the
frame. Only a small patch around each disc is touched; the whole frame costs a handful of
vectorised passes (about 40 ms for 2448 x 2048 with 30 discs on one core).

Discs add light; they do not occlude each other (a blob over a target dot brightens it).
Discs are compared by identity (``eq=False``): they hold arrays.

Pixel convention (OpenCV): pixel (row i, column j) has its centre at image coordinates (x=j, y=i).
"Undistorted pixels" are ideal pinhole pixels ``K @ (x/z, y/z, 1)``; "distorted pixels" are where the
camera really images a point (``CameraModel.project``).
"""

from __future__ import annotations

import math
import threading
import zlib
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property, lru_cache

import cv2
import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial.transform import Rotation
from scipy.special import ndtri

from skills.geometry import check_transform, transform_points
from skills.sim.depth_order import paint_order
from skills.sim.dot_texture import DotSurface, bead_brightness, rim_deviation, rim_deviation_bound
from skills.sim.optics import LensSpread
from skills.vision.camera import CameraModel
from skills.vision.targets import CodedTarget

NEAR_PLANE_MM = 1.0  # a disc with any rim point closer than this (or behind the camera) is not drawn
EDGE_MARGIN_PX = 1.5  # pixels within this estimated distance of the rim are supersampled
SMALL_ELLIPSE_PX = 3.0  # ellipses with a minor semi-axis below this are supersampled everywhere
THIN_ELLIPSE_PX = 0.75  # ellipses with a minor semi-axis below this get finer supersampling
RIM_SAMPLES = 48  # rim points used to bound a disc's patch
PATCH_PAD_PX = 2  # pixels added around the bounded rim (polygon sag, ramp width)
MAX_FIELD_FACTOR = 1.3  # discs beyond this factor of the image corners' field angle are culled
KERNEL_SUPERSAMPLE = 8  # samples per pixel side when rasterising the defocus pillbox
# A disc whose rim images stay within this of their mean over a blurred exposure is drawn once at the
# exposure's mean pose: the mean of its images differs from that image only at second order in the
# motion, at most (1/2) dev^2 |d2I/dx2|, under 0.1 DN here, far below the noise (tests/test_render_paths.py).
# The cell's BLUR_MIN_PX: motion it renders still anyway.
STEADY_DISC_PX = 0.05
NEWTON_BLOCK = 16384  # points undistorted at a time (a block's arrays stay in cache)
_RIM_PHI = np.linspace(0.0, 2.0 * math.pi, RIM_SAMPLES, endpoint=False)
_RIM_COS, _RIM_SIN = np.cos(_RIM_PHI), np.sin(_RIM_PHI)


@dataclass(frozen=True, eq=False)
class Disc:
    """A flat bright circle in the world (retro-reflective dot, stray blob, board dot).

    Attributes:
        centre_W: (3,) centre in mm, world frame.
        normal_W: (3,) unit normal; the disc is visible only from the side it points to.
        radius_mm: radius in mm.
        radiance: relative brightness; 1.0 is a retro-reflective target dot.
        surface_seed: the seed of a retro-reflective dot's own rim and bead texture (drawn when the
            settings' ``dot_surface`` asks for them); None: a uniform disc with an exact rim.
    """

    centre_W: np.ndarray
    normal_W: np.ndarray
    radius_mm: float
    radiance: float = 1.0
    surface_seed: int | None = None

    def __post_init__(self) -> None:
        centre = np.asarray(self.centre_W, dtype=np.float64).reshape(-1)
        normal = np.asarray(self.normal_W, dtype=np.float64).reshape(-1)
        if centre.shape != (3,) or not np.all(np.isfinite(centre)):
            msg = f"disc: expected centre_W with 3 finite values (mm), got {np.asarray(self.centre_W).tolist()}"
            raise ValueError(msg)
        norm = float(np.linalg.norm(normal)) if normal.shape == (3,) else 0.0
        if not abs(norm - 1.0) < 1e-6:
            msg = f"disc: expected a unit normal_W (3,), got {np.asarray(self.normal_W).tolist()} (norm {norm:.6g})"
            raise ValueError(msg)
        if not self.radius_mm > 0:
            msg = f"disc: expected a positive radius_mm, got {self.radius_mm}"
            raise ValueError(msg)
        if not self.radiance >= 0:
            msg = f"disc: expected a non-negative radiance, got {self.radiance}"
            raise ValueError(msg)
        object.__setattr__(self, "centre_W", centre)
        object.__setattr__(self, "normal_W", normal / norm)

    @cached_property
    def basis_W(self) -> tuple[np.ndarray, np.ndarray]:
        """Two unit vectors (3,) spanning the disc's plane, right-handed with its normal (kept: every pose uses them)."""
        return _plane_basis(self.normal_W)

    @cached_property
    def rim_W(self) -> np.ndarray:
        """RIM_SAMPLES points (RIM_SAMPLES, 3) on the rim, in the world (kept: every pose uses them)."""
        u, v = self.basis_W
        return self.centre_W + self.radius_mm * (_RIM_COS[:, None] * u + _RIM_SIN[:, None] * v)


@dataclass(frozen=True)
class RenderSettings:
    """How a frame is exposed and degraded (grey levels are 8-bit units before clipping).

    Attributes:
        background: grey level of the dark background.
        dot_level: grey level of a focused radiance-1 dot before the gradient.
        gradient: relative amplitude of a linear illumination gradient across the frame (the
            illumination runs from 1 - gradient/2 to 1 + gradient/2; direction drawn from the rng).
        read_noise: grey-level sigma of the read noise.
        photon_gain: shot-noise variance per grey level of signal.
        exposure: multiplies the whole signal (background and dots).
        supersample: anti-aliasing samples per pixel side at the ellipse edge.
        defocus: apply the thin-lens blur of each disc's depth.
        blur_floor_px: diameter of the in-focus spot (diffraction at f/4 is about 1.5 px on 3.45 um
            pixels), combined in quadrature with the defocus diameter; 0 gives ideal sharp edges.
        full_well_dn: a pixel's full-well charge in grey levels (source ``sensor_saturation``): the
            light and its shot noise clip there, before the read noise and the 8-bit clip; 0: no full well.
        lens_spread: the lens's point spread beyond defocus (source ``lens_point_spread``: diffraction and
            off-axis aberrations, ``skills.sim.optics``); it replaces ``blur_floor_px``. None: the floor.
        dot_surface: ragged rims and bead texture of the discs that have a ``surface_seed`` (sources
            ``dot_edge_roughness``, ``dot_bead_texture``); None: uniform discs with exact rims.
        blooming: the fraction of the charge above the full well that spills into the 4 neighbouring
            pixels (source ``sensor_blooming``); 0: the excess is drained.
    """

    background: float = 12.0
    dot_level: float = 200.0
    gradient: float = 0.25
    read_noise: float = 2.0
    photon_gain: float = 0.05
    exposure: float = 1.0
    supersample: int = 4
    defocus: bool = True
    blur_floor_px: float = 1.0
    full_well_dn: float = 0.0
    lens_spread: LensSpread | None = None
    dot_surface: DotSurface | None = None
    blooming: float = 0.0

    def __post_init__(self) -> None:
        if int(self.supersample) != self.supersample or self.supersample < 1:
            msg = f"render settings: expected supersample to be an integer >= 1, got {self.supersample}"
            raise ValueError(msg)
        for name in ("read_noise", "photon_gain", "exposure", "blur_floor_px", "full_well_dn", "blooming"):
            if not getattr(self, name) >= 0:
                msg = f"render settings: expected {name} >= 0, got {getattr(self, name)}"
                raise ValueError(msg)
        if not 0 <= self.gradient < 2:
            msg = f"render settings: expected 0 <= gradient < 2 (illumination stays positive), got {self.gradient}"
            raise ValueError(msg)


@dataclass(frozen=True, eq=False)
class Ellipse:
    """An image ellipse in undistorted pixel coordinates.

    Attributes:
        centre_px: (2,) centre (x, y).
        semi_axes_px: (2,) semi-major, semi-minor axis.
        angle_rad: direction of the major axis, from image +x towards +y, in (-pi/2, pi/2].
        conic: (3, 3) symmetric matrix C with ``[x, y, 1] C [x, y, 1]^T`` zero on the ellipse and
            negative inside, scaled to unit Frobenius norm.
    """

    centre_px: np.ndarray
    semi_axes_px: np.ndarray
    angle_rad: float
    conic: np.ndarray = field(repr=False)


# --------------------------------------------------------------------------------------------
# Scenes: targets and clutter as discs
# --------------------------------------------------------------------------------------------


def target_discs(target: CodedTarget, M2W: ArrayLike, radiance: float = 1.0) -> list[Disc]:
    """The 8 dots of a coded target placed at ``M2W``, in DOT_NAMES order; the normal is +z of {M}."""
    M2W = check_transform(M2W, "target_discs M2W")
    centres = transform_points(M2W, target.dots_mm)
    normal = M2W[:3, 2].copy()
    radius = target.dot_diameter_mm / 2.0
    # Each dot of a target has its own rim and beads: seeded from the target's code and the dot.
    code = getattr(target, "code", "")  # a layout without a code (tests) still gets dots of its own
    return [Disc(c, normal, radius, radiance, zlib.crc32(f"{code}/{k}".encode())) for k, c in enumerate(centres)]


def clutter_discs(
    rng: np.random.Generator,
    around_W: ArrayLike,
    normal_W: ArrayLike,
    count: int,
    spread_mm: float,
    radius_range_mm: tuple[float, float] = (1.0, 6.0),
) -> list[Disc]:
    """Stray bright blobs scattered around a point of a surface (reflections, screws, labels).

    Centres are uniform in a disc of radius ``spread_mm`` in the plane through ``around_W`` normal
    to ``normal_W``, lifted off it by up to 5 % of the spread; normals tilt up to 30 deg from
    ``normal_W`` (always towards its side); radii are uniform in ``radius_range_mm``; radiance is
    uniform in [0.3, 1.2] (some blobs are brighter than the targets).
    """
    around = np.asarray(around_W, dtype=np.float64).reshape(3)
    normal = np.asarray(normal_W, dtype=np.float64).reshape(3)
    normal = normal / np.linalg.norm(normal)
    lo, hi = float(radius_range_mm[0]), float(radius_range_mm[1])
    if not 0 < lo <= hi:
        msg = f"clutter_discs: expected 0 < radius_range_mm[0] <= radius_range_mm[1], got {radius_range_mm}"
        raise ValueError(msg)
    u, v = _plane_basis(normal)
    discs = []
    for _ in range(int(count)):
        rho = spread_mm * math.sqrt(rng.random())
        phi = rng.uniform(0.0, 2.0 * math.pi)
        lift = rng.uniform(-0.05, 0.05) * spread_mm
        centre = around + rho * (math.cos(phi) * u + math.sin(phi) * v) + lift * normal
        tilt = math.radians(30.0) * math.sqrt(rng.random())
        azimuth = rng.uniform(0.0, 2.0 * math.pi)
        tilted = math.cos(tilt) * normal + math.sin(tilt) * (math.cos(azimuth) * u + math.sin(azimuth) * v)
        discs.append(Disc(centre, tilted / np.linalg.norm(tilted), rng.uniform(lo, hi), rng.uniform(0.3, 1.2)))
    return discs


# --------------------------------------------------------------------------------------------
# Geometry: the exact image conic, projected centre, lens distortion
# --------------------------------------------------------------------------------------------


def _plane_basis(normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors spanning the plane normal to ``normal`` (right-handed with it)."""
    n0, n1, n2 = (float(c) for c in normal)
    # Cross with the axis least aligned with the normal (written out: np.cross is slow on 3-vectors).
    k = int(np.argmin(np.abs(normal)))
    if k == 0:
        u = np.array([0.0, n2, -n1])
    elif k == 1:
        u = np.array([-n2, 0.0, n0])
    else:
        u = np.array([n1, -n0, 0.0])
    u /= math.sqrt(float(u @ u))
    v = np.array([n1 * u[2] - n2 * u[1], n2 * u[0] - n0 * u[2], n0 * u[1] - n1 * u[0]])
    return u, v


def _disc_homography(camera: CameraModel, W2C: np.ndarray, disc: Disc) -> np.ndarray:
    """Homography (3, 3) from the disc's plane coordinates (a, b, 1), mm, to undistorted pixels."""
    u, v = disc.basis_W
    R, t = W2C[:3, :3], W2C[:3, 3]
    return camera.K @ np.column_stack([R @ u, R @ v, R @ disc.centre_W + t])


def _rim_points_C(W2C: np.ndarray, disc: Disc, count: int = RIM_SAMPLES) -> np.ndarray:
    """Points (count, 3) on the disc's rim in the camera frame."""
    if count == RIM_SAMPLES:
        return transform_points(W2C, disc.rim_W)
    u, v = disc.basis_W
    phi = np.linspace(0.0, 2.0 * math.pi, count, endpoint=False)
    rim_W = disc.centre_W + disc.radius_mm * (np.cos(phi)[:, None] * u + np.sin(phi)[:, None] * v)
    return transform_points(W2C, rim_W)


def ellipse_from_conic(conic: ArrayLike) -> Ellipse:
    """Centre, semi-axes and angle of the real ellipse described by a conic (3, 3).

    Raises:
        ValueError: if the conic is not a real, non-degenerate ellipse.
    """
    C = np.asarray(conic, dtype=np.float64)
    C = (C + C.T) / 2.0
    A = C[:2, :2]
    if np.linalg.det(A) <= 0:
        msg = f"ellipse_from_conic: expected an ellipse (det of the 2x2 part > 0), got det {np.linalg.det(A):.3g}"
        raise ValueError(msg)
    if np.trace(A) < 0:  # make the inside negative
        C = -C
        A = -A
    centre = -np.linalg.solve(A, C[:2, 2])
    value = float(C[2, 2] + C[:2, 2] @ centre)  # the conic at its centre
    if value >= 0:
        msg = f"ellipse_from_conic: the conic has no real points (value {value:.3g} at its centre)"
        raise ValueError(msg)
    eigenvalues, eigenvectors = np.linalg.eigh(A)  # ascending: the first belongs to the major axis
    semi_axes = np.sqrt(-value / eigenvalues)
    major = eigenvectors[:, 0]
    angle = math.atan2(major[1], major[0])
    if angle <= -math.pi / 2:
        angle += math.pi
    elif angle > math.pi / 2:
        angle -= math.pi
    return Ellipse(centre, semi_axes, angle, C / np.linalg.norm(C))


def _in_front(W2C: np.ndarray, disc: Disc) -> bool:
    return bool(np.min(_rim_points_C(W2C, disc)[:, 2]) > NEAR_PLANE_MM)


def _faces_camera(W2C: np.ndarray, disc: Disc) -> bool:
    """True when the camera centre is on the side the disc's normal points to."""
    camera_centre_W = -W2C[:3, :3].T @ W2C[:3, 3]
    return float(disc.normal_W @ (camera_centre_W - disc.centre_W)) > 0.0


def projected_ellipse(camera: CameraModel, W2C: ArrayLike, disc: Disc) -> Ellipse:
    """The exact image conic of the disc's rim, in undistorted pixel coordinates.

    The plane homography H maps the circle ``a^2 + b^2 = r^2`` to ``C = H^-T diag(1, 1, -r^2) H^-1``.

    Raises:
        ValueError: if part of the disc is behind the camera (its image is then no ellipse).
    """
    W2C = check_transform(W2C, "projected_ellipse W2C")
    if not _in_front(W2C, disc):
        msg = f"projected_ellipse: expected the whole disc in front of the camera (z > {NEAR_PLANE_MM} mm), it is not"
        raise ValueError(msg)
    return ellipse_from_conic(_image_conic(camera, W2C, disc))


def _image_conic(camera: CameraModel, W2C: np.ndarray, disc: Disc) -> np.ndarray:
    H_inv = np.linalg.inv(_disc_homography(camera, W2C, disc))
    return H_inv.T @ np.diag([1.0, 1.0, -disc.radius_mm**2]) @ H_inv


def projected_centre(camera: CameraModel, W2C: ArrayLike, disc: Disc, distorted: bool = False) -> np.ndarray:
    """The image (2,) of the disc's 3D centre; undistorted pixels (as Ellipse) unless ``distorted``.

    It differs from the ellipse centre by the perspective bias of a tilted circle.
    """
    W2C = check_transform(W2C, "projected_centre W2C")
    centre_C = transform_points(W2C, disc.centre_W)
    if distorted:
        return camera.project(centre_C)[0]
    h = camera.K @ centre_C[0]
    return h[:2] / h[2]


def _distort_with_jacobian(dist: np.ndarray, x: np.ndarray, y: np.ndarray):
    """Distorted normalised coordinates and the 2x2 Jacobian entries of OpenCV's (k1,k2,p1,p2,k3)."""
    k1, k2, p1, p2, k3 = dist
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    dradial = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)  # d radial / d r2
    xy = x * y
    xd = x * radial + 2.0 * p1 * xy + p2 * (r2 + 2.0 * x * x)
    yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * xy
    j00 = radial + 2.0 * x * x * dradial + 2.0 * p1 * y + 6.0 * p2 * x
    j01 = 2.0 * xy * dradial + 2.0 * p1 * x + 2.0 * p2 * y
    j11 = radial + 2.0 * y * y * dradial + 6.0 * p1 * y + 2.0 * p2 * x
    return xd, yd, j00, j01, j01, j11


def _undistort_normalised(dist: np.ndarray, xd: np.ndarray, yd: np.ndarray, tolerance: float = 1e-13, start=None,
                          jacobian: bool = True):
    """Invert the distortion by Newton's method; returns x, y and the distortion Jacobian there (None
    when not ``jacobian``).

    ``start``: (x, y) near the answer (e.g. the same grid of a slightly drifted camera), fewer steps
    to the same tolerance; None: from the distorted coordinates. Many points are stepped by blocks
    of NEWTON_BLOCK (each block's arrays stay in cache), every block the same number of steps, until
    the largest step of all is below ``tolerance``: the same arithmetic per point, the same values."""
    shape = np.shape(xd)
    if start is None:
        x, y = np.array(xd, np.float64).reshape(-1), np.array(yd, np.float64).reshape(-1)
    else:
        x, y = np.array(start[0], np.float64).reshape(-1), np.array(start[1], np.float64).reshape(-1)
    xd, yd = np.asarray(xd, np.float64).reshape(-1), np.asarray(yd, np.float64).reshape(-1)
    blocks = [slice(k, k + NEWTON_BLOCK) for k in range(0, x.size, NEWTON_BLOCK)] or [slice(0, 0)]
    for _ in range(20):
        largest = 0.0
        for block in blocks:
            bx, by = x[block], y[block]  # views: the steps land in x and y
            dx, dy = _newton_step(dist, bx, by, xd[block], yd[block])
            bx -= dx
            by -= dy
            largest = max(largest, float(np.max(np.abs(dx), initial=0.0)), float(np.max(np.abs(dy), initial=0.0)))
        if largest < tolerance:
            break
    x, y = x.reshape(shape), y.reshape(shape)
    if not jacobian:
        return x, y, None
    _, _, j00, j01, j10, j11 = _distort_with_jacobian(dist, x, y)
    return x, y, (j00, j01, j10, j11)


def _newton_step(dist: np.ndarray, x: np.ndarray, y: np.ndarray, xd: np.ndarray, yd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One Newton step of undistortion: the correction to subtract from ``x, y`` so that their distorted
    image moves towards ``xd, yd``."""
    fx, fy, j00, j01, j10, j11 = _distort_with_jacobian(dist, x, y)
    ex, ey = fx - xd, fy - yd
    det = j00 * j11 - j01 * j10
    return (j11 * ex - j01 * ey) / det, (j00 * ey - j10 * ex) / det


def _undistort_normalised_by_groups(dist: np.ndarray, xd: np.ndarray, yd: np.ndarray, group: int, tolerance: float = 1e-13):
    """``_undistort_normalised`` of each run of ``group`` consecutive points as if alone, all runs at once:
    each run is stepped until its own largest step is below ``tolerance`` (the same steps, the same values
    as one call per run); returns x, y and the distortion Jacobian there."""
    xd, yd = np.asarray(xd, np.float64).reshape(-1, group), np.asarray(yd, np.float64).reshape(-1, group)
    x, y = xd.copy(), yd.copy()
    active = np.arange(x.shape[0])
    for _ in range(20):
        bx, by = x[active], y[active]
        dx, dy = _newton_step(dist, bx, by, xd[active], yd[active])
        bx -= dx
        by -= dy
        x[active], y[active] = bx, by
        largest = np.maximum(np.max(np.abs(dx), axis=1), np.max(np.abs(dy), axis=1))
        active = active[~(largest < tolerance)]
        if not len(active):
            break
    x, y = x.reshape(-1), y.reshape(-1)
    _, _, j00, j01, j10, j11 = _distort_with_jacobian(dist, x, y)
    return x, y, (j00, j01, j10, j11)


def distort_pixels(camera: CameraModel, uv: ArrayLike) -> np.ndarray:
    """Map undistorted pixels (N, 2) to where the camera images them (distorted pixels, (N, 2))."""
    uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    K = camera.K
    y = (uv[:, 1] - K[1, 2]) / K[1, 1]
    x = (uv[:, 0] - K[0, 2] - K[0, 1] * y) / K[0, 0]
    return camera.normalised_to_pixels(np.column_stack([x, y]))


def undistort_pixels(camera: CameraModel, uv: ArrayLike) -> np.ndarray:
    """Map distorted image pixels (N, 2) to undistorted pixels (N, 2) (Newton, to ~1e-10 px)."""
    uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    u, v, _ = _undistort_pixel_grid(camera, uv[:, 0], uv[:, 1])
    return np.column_stack([u, v])


def _undistort_pixel_grid(camera: CameraModel, px: np.ndarray, py: np.ndarray, group: int | None = None):
    """Undistorted pixels of distorted pixels and the Jacobian d(undistorted)/d(distorted) (4 arrays).

    ``group``: the points are runs of this many, each undistorted as if alone (``_undistort_normalised_by_groups``)."""
    K = camera.K
    fx, fy, skew, cx, cy = K[0, 0], K[1, 1], K[0, 1], K[0, 2], K[1, 2]
    yd = (py - cy) / fy
    xd = (px - cx - skew * yd) / fx
    if not np.any(camera.dist):
        x, y = xd, yd
        j = (np.ones_like(x), np.zeros_like(x), np.zeros_like(x), np.ones_like(x))
    elif group is not None:
        x, y, j = _undistort_normalised_by_groups(camera.dist, xd, yd, group)
    else:
        x, y, j = _undistort_normalised(camera.dist, xd, yd)
    u = fx * x + skew * y + cx
    v = fy * y + cy
    # d(undistorted normalised)/d(distorted normalised) is the inverse of the distortion Jacobian;
    # in pixels: K2 @ inv(Jd) @ inv(K2), with K2 the upper-left 2x2 of K.
    j00, j01, j10, j11 = j
    det = j00 * j11 - j01 * j10
    i00, i01, i10, i11 = j11 / det, -j01 / det, -j10 / det, j00 / det
    K2 = np.array([[fx, skew], [0.0, fy]])
    K2_inv = np.linalg.inv(K2)
    # M = K2 @ I @ K2_inv, element-wise for arrays of I.
    a00 = K2[0, 0] * i00 + K2[0, 1] * i10
    a01 = K2[0, 0] * i01 + K2[0, 1] * i11
    a10 = K2[1, 1] * i10
    a11 = K2[1, 1] * i11
    m00 = a00 * K2_inv[0, 0]
    m01 = a00 * K2_inv[0, 1] + a01 * K2_inv[1, 1]
    m10 = a10 * K2_inv[0, 0]
    m11 = a10 * K2_inv[0, 1] + a11 * K2_inv[1, 1]
    return u, v, (m00, m01, m10, m11)


class PixelRays:
    """A camera's undistorted pixels and the Jacobian d(undistorted)/d(distorted) (``_undistort_pixel_grid``),
    computed once per tile of TILE_PX x TILE_PX pixels and kept: a disc's patch at each pose of a
    blurred exposure, and in the next frames of a station, falls on the same pixels. Values agree
    with a patch's own undistortion to Newton's tolerance (1e-13 in normalised units)."""

    TILE_PX = 16
    MAX_TILES = 4096  # 12 kB each (six float64 maps): at most ~50 MB per camera

    def __init__(self, camera: CameraModel) -> None:
        self.camera = camera
        self._tiles: dict[tuple[int, int], np.ndarray] = {}

    def _tile(self, tx: int, ty: int) -> np.ndarray:
        tile = self._tiles.pop((tx, ty), None)
        if tile is None:
            size = self.TILE_PX
            gx, gy = np.meshgrid(np.arange(tx * size, (tx + 1) * size, dtype=np.float64),
                                 np.arange(ty * size, (ty + 1) * size, dtype=np.float64))
            u, v, jacobian = _undistort_pixel_grid(self.camera, gx.ravel(), gy.ravel())
            tile = np.stack([u, v, *jacobian]).reshape(6, size, size)
            if len(self._tiles) >= self.MAX_TILES:
                del self._tiles[next(iter(self._tiles))]  # the least recently used
        self._tiles[(tx, ty)] = tile
        return tile

    def prefetch(self, x0: int, y0: int, width: int, height: int) -> None:
        """Compute the tiles of a box that are not kept yet together (not one call per tile), each stepped
        by Newton as if alone: the values ``patch`` computes tile by tile."""
        size = self.TILE_PX
        missing = [(tx, ty) for ty in range(y0 // size, (y0 + height - 1) // size + 1)
                   for tx in range(x0 // size, (x0 + width - 1) // size + 1) if (tx, ty) not in self._tiles]
        if len(missing) < 2 or len(missing) > self.MAX_TILES // 2:
            return
        steps = np.arange(size, dtype=np.float64)
        gx, gy = np.meshgrid(steps, steps)
        corners = np.array(missing, dtype=np.float64) * size
        px = (corners[:, 0, None] + gx.ravel()[None, :]).ravel()
        py = (corners[:, 1, None] + gy.ravel()[None, :]).ravel()
        u, v, jacobian = _undistort_pixel_grid(self.camera, px, py, group=size * size)
        tiles = np.stack([u, v, *jacobian]).reshape(6, len(missing), size, size)
        for k, key in enumerate(missing):
            if len(self._tiles) >= self.MAX_TILES:
                del self._tiles[next(iter(self._tiles))]  # the least recently used
            self._tiles[key] = tiles[:, k].copy()

    def patch(self, x0: int, y0: int, width: int, height: int):
        """u, v and (m00, m01, m10, m11), each (height * width,), of the pixels of a patch (row-major)."""
        size = self.TILE_PX
        out = np.empty((6, height, width))
        for ty in range(y0 // size, (y0 + height - 1) // size + 1):
            r0, r1 = max(y0, ty * size), min(y0 + height, (ty + 1) * size)
            for tx in range(x0 // size, (x0 + width - 1) // size + 1):
                c0, c1 = max(x0, tx * size), min(x0 + width, (tx + 1) * size)
                out[:, r0 - y0 : r1 - y0, c0 - x0 : c1 - x0] = self._tile(tx, ty)[:, r0 - ty * size : r1 - ty * size,
                                                                                  c0 - tx * size : c1 - tx * size]
        flat = out.reshape(6, -1)
        return flat[0], flat[1], (flat[2], flat[3], flat[4], flat[5])


def pixel_rays(camera: CameraModel) -> PixelRays:
    """The kept undistorted pixels of ``camera`` (the last few cameras' are kept)."""
    key = (camera.width, camera.height, camera.K.tobytes(), camera.dist.tobytes())
    rays = _PIXEL_RAYS.pop(key, None) or PixelRays(camera)
    while len(_PIXEL_RAYS) >= 4:
        del _PIXEL_RAYS[next(iter(_PIXEL_RAYS))]
    _PIXEL_RAYS[key] = rays
    return rays


_PIXEL_RAYS: dict[tuple, PixelRays] = {}


def forget_pixel_rays() -> None:
    """Drop every camera's kept undistorted pixels (a benchmark timing a frame as if it were the first)."""
    _PIXEL_RAYS.clear()


def _field_limit(camera: CameraModel) -> float:
    """Largest undistorted normalised radius of the image corners (for culling far-off discs)."""
    key = (camera.width, camera.height, camera.K.tobytes(), camera.dist.tobytes())
    if key not in _FIELD_LIMITS:
        if len(_FIELD_LIMITS) >= 64:  # a drifting camera (camera_thermal) has new intrinsics every frame
            _FIELD_LIMITS.clear()
        _FIELD_LIMITS[key] = _field_limit_uncached(camera)
    return _FIELD_LIMITS[key]


_FIELD_LIMITS: dict[tuple, float] = {}


def _field_limit_uncached(camera: CameraModel) -> float:
    corners = np.array([[0, 0], [camera.width - 1, 0], [0, camera.height - 1], [camera.width - 1, camera.height - 1]], float)
    undistorted = undistort_pixels(camera, corners)
    K_inv = np.linalg.inv(camera.K)
    normalised = (K_inv @ np.column_stack([undistorted, np.ones(4)]).T).T
    return float(np.max(np.hypot(normalised[:, 0], normalised[:, 1])))


# --------------------------------------------------------------------------------------------
# Rasterising: anti-aliased coverage, pillbox blur
# --------------------------------------------------------------------------------------------


@lru_cache(maxsize=32)
def _subsample_offsets(count: int) -> np.ndarray:
    """Offsets (count^2, 2) of a regular grid of sub-pixel samples, symmetric about the centre (kept, read-only)."""
    steps = (np.arange(count) + 0.5) / count - 0.5
    sx, sy = np.meshgrid(steps, steps)
    offsets = np.column_stack([sx.ravel(), sy.ravel()])
    offsets.flags.writeable = False
    return offsets


def _conic_terms(conic: np.ndarray, u: np.ndarray, v: np.ndarray):
    """The conic's value and its gradient (d/du, d/dv) at points (u, v)."""
    a, b, c = conic[0, 0], conic[0, 1], conic[1, 1]
    d, e, f = conic[0, 2], conic[1, 2], conic[2, 2]
    gu = a * u + b * v + d
    gv = b * u + c * v + e
    value = gu * u + gv * v + d * u + e * v + f
    return value, 2.0 * gu, 2.0 * gv


@dataclass(frozen=True, eq=False)
class _DotSurfaceDrawing:
    """What ``_coverage`` needs to draw one dot's ragged rim and bead texture (``skills.sim.dot_texture``)."""

    H_inv: np.ndarray  # undistorted pixels (u, v, 1) -> the dot's plane (a, b, 1) up to scale, mm
    conic_scale: float  # the drawn conic over H^-T diag(1, 1, -r^2) H^-1
    radius_mm: float
    seed: int
    surface: DotSurface
    footprint_mm: float  # a pixel's size on the dot

    def plane(self, u: np.ndarray, v: np.ndarray):
        H = self.H_inv
        a = H[0, 0] * u + H[0, 1] * v + H[0, 2]
        b = H[1, 0] * u + H[1, 1] * v + H[1, 2]
        w = H[2, 0] * u + H[2, 1] * v + H[2, 2]
        return a, b, w

    def rim_offset(self, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """What the ragged rim adds to the conic's value at (u, v): -scale w^2 (2 r d + d^2)."""
        a, b, w = self.plane(u, v)
        deviation = rim_deviation(self.seed, self.radius_mm, self.surface, np.arctan2(b, a))
        return -self.conic_scale * w * w * (2.0 * self.radius_mm * deviation + deviation * deviation)

    def rim_offset_bound(self, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """An upper bound of ``rim_offset``'s magnitude at (u, v), from the rim's largest deviation: cheap
        (no angle, no table)."""
        H = self.H_inv
        w = H[2, 0] * u + H[2, 1] * v + H[2, 2]
        largest = rim_deviation_bound(self.seed, self.radius_mm, self.surface)
        return abs(self.conic_scale) * w * w * (2.0 * self.radius_mm * largest + largest * largest)

    # The same dot seen from each pose of an exposure it is drawn once for (``_compose_unlit``): the bead
    # texture, constant per bead cell, is then the mean of what each pose's pixel centre falls on
    # (each pose's homography and pixel footprint).
    H_inv_poses: tuple[np.ndarray, ...] = ()
    footprint_poses_mm: tuple[float, ...] = ()

    def brightness(self, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        if not self.H_inv_poses:
            a, b, w = self.plane(u, v)
            return bead_brightness(self.seed, a / w, b / w, self.footprint_mm, self.surface)
        # Every pose at once, one row each (the same arithmetic per pixel as pose by pose), summed in pose order.
        H = np.asarray(self.H_inv_poses)[:, :, :, None]  # (poses, 3, 3, 1): each entry a column over the pixels
        w = H[:, 2, 0] * u + H[:, 2, 1] * v + H[:, 2, 2]
        a = (H[:, 0, 0] * u + H[:, 0, 1] * v + H[:, 0, 2]) / w
        b = (H[:, 1, 0] * u + H[:, 1, 1] * v + H[:, 1, 2]) / w
        footprints = np.asarray(self.footprint_poses_mm, np.float64)[:, None]
        total = np.zeros(np.shape(u), np.float32)
        for row in bead_brightness(self.seed, a, b, footprints, self.surface):
            total += row
        return total / np.float32(len(self.H_inv_poses))


def _coverage(camera: CameraModel | None, conic: np.ndarray, x0: int, y0: int, width: int, height: int,
              supersample: int, everywhere: bool, surface: _DotSurfaceDrawing | None = None,
              rays: "PixelRays | None" = None) -> np.ndarray:
    """Fraction (height, width) float32 of each patch pixel covered by the conic's inside.

    ``camera`` None means no distortion and identity pixel mapping (used for the blur kernel).
    ``rays``: the camera's undistorted pixels, kept between calls (:class:`PixelRays`); None: computed here.
    Each sub-sample's coverage is a linear ramp of its signed distance to the rim over the
    sub-sample's width (box-filter anti-aliasing); pixels far from the rim are 0 or 1 outright.
    ``surface``: the dot's ragged rim moves the conic's zero, and its bead texture scales each
    pixel's coverage by the brightness at the pixel's centre.
    """
    if camera is not None and rays is not None:
        u, v, (m00, m01, m10, m11) = rays.patch(x0, y0, width, height)
    else:
        px = np.arange(x0, x0 + width, dtype=np.float64)
        py = np.arange(y0, y0 + height, dtype=np.float64)
        gx, gy = np.meshgrid(px, py)
        gx, gy = gx.ravel(), gy.ravel()
        if camera is None:
            u, v = gx, gy
            m00 = m11 = np.ones_like(u)
            m01 = m10 = np.zeros_like(u)
        else:
            u, v, (m00, m01, m10, m11) = _undistort_pixel_grid(camera, gx, gy)
    value, gu, gv = _conic_terms(conic, u, v)
    # Gradient with respect to distorted pixels: J^T grad, J = d(undistorted)/d(distorted).
    gpx = m00 * gu + m10 * gv
    gpy = m01 * gu + m11 * gv
    gradient = np.hypot(gpx, gpy)
    rough = surface is not None and surface.surface.edge_sigma_mm > 0
    if rough and not everywhere:
        # The ragged rim moves the conic's value by at most its bound: a pixel farther than that and the
        # edge margin from the smooth rim is inside or outside, and off the edge, with the rim or without
        # it. Only the others pay for the rim's angle and table: the same coverage and edge (with
        # ``everywhere`` every pixel is sub-sampled, and this value is not used).
        bound = surface.rim_offset_bound(u, v)
        bound *= 1.001
        bound += (EDGE_MARGIN_PX * 1.000001) * gradient
        near = ~(np.abs(value) > bound)  # NaN: near, decided as before
        del bound
        value[near] += surface.rim_offset(u[near], v[near])
    with np.errstate(divide="ignore", invalid="ignore"):
        distance = value / gradient
    coverage = (value < 0).astype(np.float32)
    edge = np.ones(value.shape, bool) if everywhere else ~(np.abs(distance) > EDGE_MARGIN_PX)
    if np.any(edge):
        offsets = _subsample_offsets(supersample)  # (S, 2) in distorted pixels
        ox, oy = offsets[:, 0][None, :], offsets[:, 1][None, :]
        e00, e01, e10, e11 = (m[edge][:, None] for m in (m00, m01, m10, m11))
        us = u[edge][:, None] + e00 * ox + e01 * oy
        vs = v[edge][:, None] + e10 * ox + e11 * oy
        value_s, gu_s, gv_s = _conic_terms(conic, us, vs)
        if rough:
            value_s = value_s + surface.rim_offset(us, vs)
        with np.errstate(divide="ignore", invalid="ignore"):
            distance_s = value_s / np.hypot(e00 * gu_s + e10 * gv_s, e01 * gu_s + e11 * gv_s)
        distance_s = np.nan_to_num(distance_s, nan=-1.0, posinf=1.0, neginf=-1.0)
        coverage[edge] = np.clip(0.5 - distance_s * supersample, 0.0, 1.0).mean(axis=1)
    if surface is not None and surface.surface.bead_contrast > 0:
        lit = coverage > 0
        coverage[lit] *= surface.brightness(u[lit], v[lit])
    return coverage.reshape(height, width)


@lru_cache(maxsize=512)
def _pillbox_kernel_cached(diameter_key: int) -> np.ndarray:
    if diameter_key == 0:
        return np.ones((1, 1), np.float32)
    diameter = diameter_key / 1000.0
    radius = diameter / 2.0
    half = int(math.ceil(radius + 0.5))
    conic = np.diag([1.0, 1.0, -(radius**2)])
    kernel = _coverage(None, conic, -half, -half, 2 * half + 1, 2 * half + 1, KERNEL_SUPERSAMPLE, everywhere=True)
    kernel = kernel.astype(np.float64) / float(kernel.sum())
    # Area sampling loses the spread of a pillbox narrower than ~2 px (below 1 px it is a delta);
    # a 4-neighbour cross restores the pillbox's per-axis variance D^2/16, so the blur grows
    # smoothly with the diameter from zero.
    offsets = np.arange(-half, half + 1, dtype=np.float64)
    deficit = diameter**2 / 16.0 - float(kernel.sum(axis=0) @ offsets**2)
    if deficit > 0:
        weight = deficit / 2.0  # a cross with weight w per neighbour adds 2 w per axis
        cross = np.array([[0.0, weight, 0.0], [weight, 1.0 - 4.0 * weight, weight], [0.0, weight, 0.0]])
        kernel = cv2.filter2D(kernel, cv2.CV_64F, cross, borderType=cv2.BORDER_CONSTANT)
    return kernel.astype(np.float32)


def pillbox_kernel(diameter_px: float) -> np.ndarray:
    """Anti-aliased thin-lens blur kernel (odd square, sums to 1) of a disc of ``diameter_px``."""
    return _pillbox_kernel_cached(_diameter_key(diameter_px)).copy()


@lru_cache(maxsize=1024)
def _lens_kernel(diameter_key: int, spread_key: tuple) -> np.ndarray:
    """The defocus pillbox convolved with the lens's spread (``skills.sim.optics``), full size."""
    spread = LensSpread.kernel_from_key(spread_key)
    pillbox = _pillbox_kernel_cached(diameter_key)
    if pillbox.shape[0] == 1:
        return spread
    # Imported here: scipy.signal (and the scipy.stats it imports) takes 0.6 s, which every run-tree
    # command paid at start-up, --check and the others that render nothing included.
    from scipy.signal import convolve2d

    return convolve2d(pillbox, spread, mode="full").astype(np.float32)


def _diameter_key(diameter_px: float) -> int:
    # Quantised to 1/1000 px so kernels can be cached; the diameter error is below 0.0005 px.
    return int(round(max(float(diameter_px), 0.0) * 1000.0))


# --------------------------------------------------------------------------------------------
# The frame
# --------------------------------------------------------------------------------------------


_NORMAL_LEVELS = 65536
# Equiprobable quantiles of the standard normal: a 16-bit uniform integer indexes its Gaussian value.
_NORMAL_QUANTILES = ndtri((np.arange(_NORMAL_LEVELS) + 0.5) / _NORMAL_LEVELS).astype(np.float32)


def standard_normal_fast(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    """Standard normal float32 samples by inverse-CDF lookup of 16-bit uniform integers.

    Exact to 1/65536 in probability, tails cut at 4.3 sigma; about 4x faster than
    ``rng.standard_normal(dtype=np.float32)``, which dominated the frame time.
    """
    return _NORMAL_QUANTILES[rng.integers(0, _NORMAL_LEVELS, size=shape, dtype=np.uint16)]


def _standard_normal_raw(rng: np.random.Generator, shape: tuple[int, ...], out: np.ndarray | None = None) -> np.ndarray:
    """``standard_normal_fast``'s samples, the same values and the same rng state after, faster: the 16-bit
    integers read straight from the bit generator's 64-bit words (as ``rng.integers`` splits them, four to a
    word, when no 32-bit half is left over from an earlier draw; else ``standard_normal_fast``).
    ``out``: a float32 array of ``shape`` to write them into."""
    count = math.prod(shape)
    state = getattr(rng.bit_generator, "state", {})
    if count % 4 or state.get("bit_generator") != "PCG64" or state.get("has_uint32", 1):
        samples = standard_normal_fast(rng, shape)
        if out is None:
            return samples
        out[...] = samples
        return out
    words = rng.bit_generator.random_raw(count // 4)
    # mode "clip": every 16-bit index is in the table, so no index is clipped, and take writes straight to out.
    return np.take(_NORMAL_QUANTILES, words.view(np.uint16).reshape(shape), out=out, mode="clip")


def _illumination_plane(settings: RenderSettings, camera: CameraModel, direction: float) -> tuple[float, float, float]:
    """Coefficients (a, bx, by) of the illumination a + bx x + by y, 1 -/+ gradient/2 over the frame."""
    c, s = math.cos(direction), math.sin(direction)
    extent = abs(c) * (camera.width - 1) + abs(s) * (camera.height - 1)
    xc, yc = (camera.width - 1) / 2.0, (camera.height - 1) / 2.0
    scale = settings.gradient / max(extent, 1.0)
    return 1.0 - scale * (c * xc + s * yc), scale * c, scale * s


def _pose_homographies(camera: CameraModel, poses: Sequence[np.ndarray], disc: Disc):
    """For each pose: the inverse (3, 3) of the disc's homography (``_disc_homography``) and a pixel's
    footprint on the disc (mm: the radius over the root of the image ellipse's semi-axes' product)."""
    u, v = disc.basis_W
    stack = np.asarray(poses)
    R, t = stack[:, :3, :3], stack[:, :3, 3]
    columns = np.stack([R @ u, R @ v, R @ disc.centre_W + t], axis=-1)  # (poses, 3, 3)
    H_inv = np.linalg.inv(camera.K @ columns)
    conic = np.swapaxes(H_inv, 1, 2) @ np.diag([1.0, 1.0, -disc.radius_mm**2]) @ H_inv
    A = conic[:, :2, :2]
    det = A[:, 0, 0] * A[:, 1, 1] - A[:, 0, 1] * A[:, 1, 0]
    centre = -np.linalg.solve(A, conic[:, :2, 2:3])[..., 0]
    value = conic[:, 2, 2] + np.einsum("ki,ki->k", conic[:, :2, 2], centre)
    semi_axes_product = np.abs(value) / np.sqrt(det)
    return tuple(H_inv), tuple((disc.radius_mm / np.sqrt(semi_axes_product)).tolist())


def _disc_patch(camera: CameraModel, W2C: np.ndarray, disc: Disc, settings: RenderSettings, rays: "PixelRays | None" = None,
                poses: Sequence[np.ndarray] = ()):
    """The disc's blurred coverage patch and its top-left pixel, or None when nothing is drawn.

    ``poses``: drawn once at ``W2C``, the mean of these poses, for all of them (its bead texture is their mean)."""
    plan = _disc_plan(camera, W2C, disc, settings, poses)
    return None if plan is None else _draw_disc(camera, plan, rays)


@dataclass(frozen=True, eq=False)
class _DiscPlan:
    """What ``_draw_disc`` needs to draw one disc from one pose: its conic, patch box, sampling and kernel."""

    conic: np.ndarray
    box: tuple[int, int, int, int]  # x0, y0, x1, y1 (exclusive), full-resolution pixels
    supersample: int
    everywhere: bool
    surface: "_DotSurfaceDrawing | None"
    kernel: np.ndarray


def _draw_disc(camera: CameraModel, plan: _DiscPlan, rays: "PixelRays | _BoxRays | None"):
    """The planned disc's blurred coverage patch and its top-left pixel."""
    x0, y0, x1, y1 = plan.box
    coverage = _coverage(camera, plan.conic, x0, y0, x1 - x0, y1 - y0, plan.supersample, plan.everywhere, plan.surface, rays)
    if plan.kernel.shape[0] > 1:
        coverage = cv2.filter2D(coverage, cv2.CV_32F, plan.kernel, borderType=cv2.BORDER_CONSTANT)
    return coverage, x0, y0


def _disc_plan(camera: CameraModel, W2C: np.ndarray, disc: Disc, settings: RenderSettings,
               poses: Sequence[np.ndarray] = ()) -> _DiscPlan | None:
    """How ``_disc_patch`` draws the disc from ``W2C`` (None: nothing is drawn)."""
    if disc.radiance <= 0 or not _faces_camera(W2C, disc):
        return None
    rim_C = _rim_points_C(W2C, disc)
    if np.min(rim_C[:, 2]) <= NEAR_PLANE_MM:
        return None
    field_radius = np.hypot(rim_C[:, 0] / rim_C[:, 2], rim_C[:, 1] / rim_C[:, 2])
    if np.min(field_radius) > MAX_FIELD_FACTOR * _field_limit(camera):
        return None  # far outside the field: distortion polynomials are meaningless out there
    conic = _image_conic(camera, W2C, disc)
    ellipse = ellipse_from_conic(conic)
    rim_px = camera.project(rim_C)
    depth = float(transform_points(W2C, disc.centre_W)[0, 2])
    diameter = float(camera.blur_diameter_px(depth)) if settings.defocus else 0.0
    if settings.lens_spread is None:
        kernel = _pillbox_kernel_cached(_diameter_key(math.hypot(diameter, settings.blur_floor_px)))
    else:  # the lens's own spread at the dot's place in the field, in place of the floor
        centre_px = np.mean(rim_px, axis=0)
        kernel = _lens_kernel(_diameter_key(diameter), settings.lens_spread.kernel_key_at(float(centre_px[0]), float(centre_px[1])))
    half = kernel.shape[0] // 2
    pad = PATCH_PAD_PX + half
    x0 = int(math.floor(np.min(rim_px[:, 0]))) - pad
    y0 = int(math.floor(np.min(rim_px[:, 1]))) - pad
    x1 = int(math.ceil(np.max(rim_px[:, 0]))) + pad + 1
    y1 = int(math.ceil(np.max(rim_px[:, 1]))) + pad + 1
    # Clip to the image plus the kernel's reach, so blur from just outside still lands inside.
    x0, y0 = max(x0, -half), max(y0, -half)
    x1, y1 = min(x1, camera.width + half), min(y1, camera.height + half)
    if x1 <= x0 or y1 <= y0 or x1 <= 0 or y1 <= 0 or x0 >= camera.width or y0 >= camera.height:
        return None
    minor = float(ellipse.semi_axes_px[1])
    supersample = settings.supersample
    if minor < THIN_ELLIPSE_PX:  # a sliver narrower than the sub-samples: sample finer
        supersample = max(supersample, min(16, math.ceil(3.0 / max(minor, 1e-3))))
    surface = None
    if settings.dot_surface is not None and disc.surface_seed is not None:
        scale = float(np.sum(ellipse.conic * conic) / np.sum(conic * conic))
        footprint = disc.radius_mm / math.sqrt(float(ellipse.semi_axes_px[0] * ellipse.semi_axes_px[1]))
        H_inv_poses, footprints = _pose_homographies(camera, poses, disc) if len(poses) else ((), ())
        surface = _DotSurfaceDrawing(np.linalg.inv(_disc_homography(camera, W2C, disc)), scale, disc.radius_mm,
                                     disc.surface_seed, settings.dot_surface, footprint, H_inv_poses, footprints)
    return _DiscPlan(ellipse.conic, (x0, y0, x1, y1), supersample, minor < SMALL_ELLIPSE_PX, surface, kernel)


def render(
    camera: CameraModel,
    W2C: ArrayLike,
    discs: Sequence[Disc],
    rng: np.random.Generator,
    settings: RenderSettings = RenderSettings(),
    sensor=None,
    panels: Sequence = (),
    W2C_exposure: Sequence[ArrayLike] = (),
    reference: bool = False,
) -> np.ndarray:
    """Render the discs as a camera frame (height, width) uint8.

    Args:
        camera: intrinsics, distortion and lens (for the blur of each disc's depth).
        W2C: (4, 4) world (mm) to camera frame (OpenCV axes: x right, y down, z forward).
        discs: what to draw; discs facing away, behind the camera or off the image are skipped.
        rng: the only source of randomness (gradient direction, then the noise): same seed, same image.
        settings: exposure, noise and blur.
        sensor: the sensor's fixed pattern (``skills.sim.sensor.SensorPattern``: PRNU, DSNU, vignetting),
            applied to the light before the noise; None for an ideal sensor.
        panels: scenery (``skills.sim.scenery.Panel``: plates, surfaces, occluders), each with
            ``raster(camera, W2C, settings, bounded)`` (its half-resolution coverage and grey),
            ``paint(signal, camera, W2C, illumination, settings)``, ``P2W``, ``size_mm`` and
            ``over_discs``; painted with the discs far to near (``skills.sim.depth_order``), so a
            nearer panel hides what lies behind it and a target's dots go with its plate.
        W2C_exposure: the camera's poses spread over the exposure when it moves during it (motion
            blur): the discs' light is the mean of their images at these poses; empty: still at ``W2C``.
        reference: the full path, which the default path is checked against (``bench/render.py``,
            ``tests/test_render_paths.py``): every panel rasterised over its whole outline box (the
            whole frame when the outline reaches behind the camera), every disc tested at every
            pose, the illumination multiplied into each layer. The default path rasterises only
            what can reach the frame, tests all discs of a layer at once, composites the layers
            unlit, multiplying the illumination in once (every layer's light is proportional to
            it), draws a dot that moves by less than STEADY_DISC_PX over a blurred exposure once at
            the mean pose, and clips at the full well only near full pixels; the frames agree to
            float32 rounding and a second-order blur difference, far below the noise.
    """
    W2C = check_transform(W2C, "render W2C")
    direction = float(rng.uniform(0.0, 2.0 * math.pi))
    illumination = _illumination_plane(settings, camera, direction)
    poses = [check_transform(pose, "render W2C_exposure") for pose in W2C_exposure] or [W2C]
    gain = settings.dot_level * settings.exposure / len(poses)
    layers = paint_order(camera, W2C, panels, discs) if panels else [(None, list(discs))]
    if reference:
        signal = _compose_lit(camera, W2C, layers, poses, settings, gain, illumination)
        if sensor is not None:
            signal = sensor.expose(signal)
        return _read_out(signal, rng, settings)
    signal = _compose_unlit(camera, W2C, layers, poses, settings, gain)
    return _read_out_by_rows(signal, rng, settings, sensor, illumination)


def _read_out(signal: np.ndarray, rng: np.random.Generator, settings: RenderSettings) -> np.ndarray:
    """Shot and read noise, the full well, then 8 bits: the frame (uint8) from the light on each pixel."""
    if settings.read_noise > 0 or settings.photon_gain > 0:
        noise = standard_normal_fast(rng, signal.shape)
        if _reaches_full_well(float(signal.max()), settings):
            _clip_full_well(signal, noise, settings)
            return cv2.convertScaleAbs(cv2.threshold(signal, 0.0, 0.0, cv2.THRESH_TOZERO)[1])
        _add_noise(signal, noise, settings)
        del noise
    # Saturate: clip below at 0, then convertScaleAbs rounds and clips at 255.
    cv2.threshold(signal, 0.0, 0.0, cv2.THRESH_TOZERO, dst=signal)
    return cv2.convertScaleAbs(signal)


def _reaches_full_well(peak: float, settings: RenderSettings) -> bool:
    """Whether a frame can reach the full well (only such a frame pays for its clip; most never come near it)."""
    full_well = settings.full_well_dn
    return full_well > 0 and peak + 6.0 * math.sqrt(settings.photon_gain * full_well + settings.read_noise**2) > full_well


def _add_noise(signal: np.ndarray, noise: np.ndarray, settings: RenderSettings, work: np.ndarray | None = None) -> None:
    """Shot noise as Gaussian with variance photon_gain * signal, plus read noise, in place (``noise`` standard
    normal; ``work``: an array of the signal's shape to hold the sigma)."""
    sigma = np.multiply(signal, np.float32(settings.photon_gain), out=work)
    sigma += np.float32(settings.read_noise**2)
    np.sqrt(sigma, out=sigma)
    noise *= sigma
    del sigma
    signal += noise


# Rows read out at a time (even: see _read_out_by_rows). A block's three float32 arrays (the signal, the
# noise, its sigma) stay in a core's L2 cache: 32 rows of a 2448-pixel frame are 3 x 313 KB, within the
# 1 MB per core of current x86 server and desktop cores; 64 rows (1.9 MB) spilled to L3.
_BLOCK_ROWS = 32


def _read_out_by_rows(signal: np.ndarray, rng: np.random.Generator, settings: RenderSettings, sensor,
                      illumination: tuple[float, float, float]) -> np.ndarray:
    """``_read_out`` of the unlit ``signal`` after the illumination and the sensor pattern, by blocks of rows.

    The noise comes from the same draws: numpy draws 16-bit integers two per 32-bit word, so blocks
    of an even number of rows continue one stream exactly as one draw of the whole frame. Only the
    blocks near a dot at the full well pay for the clip.
    """
    a, bx, by = illumination
    height, width = signal.shape
    columns = (a + bx * np.arange(width, dtype=np.float64)).astype(np.float32)
    rows = (by * np.arange(height, dtype=np.float64)).astype(np.float32)
    blocks = [slice(r0, min(r0 + _BLOCK_ROWS, height)) for r0 in range(0, height, _BLOCK_ROWS)]
    peaks = []
    # A block's temporaries go into two kept work arrays (fresh ones would be paged in for every block).
    work = (_work_array("read_out_a", (_BLOCK_ROWS, width)), _work_array("read_out_b", (_BLOCK_ROWS, width)))
    for block in blocks:
        part = signal[block]
        light = work[0][: block.stop - block.start]
        np.add.outer(rows[block], columns, out=light)
        part *= light
        if sensor is not None:
            sensor.expose(part, block)
        peaks.append(float(part.max()))
    if not (settings.read_noise > 0 or settings.photon_gain > 0):
        return _read_out(signal, rng, settings)
    # Blocks that can reach the full well, and the blocks beside them (blooming spills at most 3 rows
    # on), take the clip path; the others cannot reach it and read out as without it (the same values).
    near_well = np.array([_reaches_full_well(p, settings) for p in peaks], bool)
    near_well[:-1] |= near_well[1:]
    near_well[1:] |= near_well[:-1].copy()
    frame = np.empty((height, width), np.uint8)
    held = []  # (block, its noise) of a run of blocks next to each other that take the clip path
    for block, near in zip(blocks, near_well):
        count = block.stop - block.start
        if near:  # held until the run of such blocks ends: its own array
            held.append((block, _standard_normal_raw(rng, (count, width))))
            continue
        noise = _standard_normal_raw(rng, (count, width), out=work[0][:count])
        _clip_held(signal, frame, held, settings)
        held = []
        part = signal[block]
        _add_noise(part, noise, settings, work[1][:count])
        cv2.threshold(part, 0.0, 0.0, cv2.THRESH_TOZERO, dst=part)
        frame[block] = cv2.convertScaleAbs(part)
    _clip_held(signal, frame, held, settings)
    return frame


def _clip_held(signal: np.ndarray, frame: np.ndarray, held: list, settings: RenderSettings) -> None:
    """Read out a run of adjacent row blocks through the full-well clip and blooming, into ``frame``."""
    if not held:
        return
    rows = slice(held[0][0].start, held[-1][0].stop)
    part = signal[rows]
    _clip_full_well(part, np.concatenate([noise for _, noise in held]), settings)
    frame[rows] = cv2.convertScaleAbs(cv2.threshold(part, 0.0, 0.0, cv2.THRESH_TOZERO)[1])


def _compose_lit(camera: CameraModel, W2C: np.ndarray, layers, poses, settings: RenderSettings, gain: float,
                 illumination: tuple[float, float, float]) -> np.ndarray:
    """The light reaching the sensor (height, width) float32, the reference way: each layer lit as it is painted."""
    a, bx, by = illumination
    base = settings.background * settings.exposure
    columns = (base * (a + bx * np.arange(camera.width, dtype=np.float64))).astype(np.float32)
    rows = (base * by * np.arange(camera.height, dtype=np.float64)).astype(np.float32)
    signal = np.add.outer(rows, columns)  # background * illumination, (height, width) float32
    for panel, on_it in layers:  # far to near: each panel, then the discs that lie on it
        if panel is not None:
            panel.paint(signal, camera, W2C, illumination, settings)
        for pose in poses:
            _add_discs(signal, camera, pose, on_it, settings, gain, illumination)
    return signal


def _compose_unlit(camera: CameraModel, W2C: np.ndarray, layers, poses, settings: RenderSettings, gain: float) -> np.ndarray:
    """The light reaching the sensor under unit illumination (height, width) float32, layers far to near."""
    signal = np.full((camera.height, camera.width), np.float32(settings.background * settings.exposure))
    # Kept undistorted pixels pay when patches fall on the same pixels again: at the poses of a blurred
    # exposure, in a station's next frames. A still frame's patches undistort only their own pixels.
    rays = pixel_rays(camera) if len(poses) > 1 else None
    for panel, on_it in layers:
        if panel is not None:
            layer = panel.raster(camera, W2C, settings, bounded=True)
            if layer is not None:
                _composite_unlit(signal, *layer, settings.exposure)
        if not on_it:
            continue
        if len(poses) == 1:
            _add_discs(signal, camera, poses[0], _DiscRims(on_it).in_view(camera, poses[0], settings), settings, gain, None)
            continue
        steady, moving = _split_by_motion(camera, poses, on_it, STEADY_DISC_PX)
        if steady:
            mean_pose = _mean_pose(poses)
            _add_discs(signal, camera, mean_pose, _DiscRims(steady).in_view(camera, mean_pose, settings), settings,
                       gain * len(poses), None, poses=poses)
        if moving:
            _add_moving_discs(signal, camera, poses, _DiscRims(moving), settings, gain, rays)
    return signal


def _add_moving_discs(signal: np.ndarray, camera: CameraModel, poses: Sequence[np.ndarray], rims: "_DiscRims",
                      settings: RenderSettings, gain: float, rays: PixelRays) -> None:
    """Add the discs drawn at every pose of a blurred exposure (unlit), pose by pose as ``_add_discs`` would.

    A disc's patches at the poses fall on nearby pixels: their undistorted pixels are gathered from the
    kept tiles once, over the box that holds all of them (:class:`_BoxRays`), not tile by tile per pose
    (the same values)."""
    plans = [[(disc, _disc_plan(camera, pose, disc, settings)) for disc in rims.in_view(camera, pose, settings)]
             for pose in poses]
    boxes: dict[int, list[int]] = {}
    areas: dict[int, int] = {}
    for per_pose in plans:
        for disc, plan in per_pose:
            if plan is None:
                continue
            x0, y0, x1, y1 = plan.box
            box = boxes.setdefault(id(disc), [x0, y0, x1, y1])
            box[:] = min(box[0], x0), min(box[1], y0), max(box[2], x1), max(box[3], y1)
            areas[id(disc)] = areas.get(id(disc), 0) + (x1 - x0) * (y1 - y0)
    # A disc whose box over the poses is larger than its patches together (a long smear) is served tile by tile.
    box_rays = {key: _BoxRays(rays, box) for key, box in boxes.items()
                if (box[2] - box[0]) * (box[3] - box[1]) <= areas[key]}
    for per_pose in plans:
        for disc, plan in per_pose:
            if plan is not None:
                _add_patch(signal, camera, disc, _draw_disc(camera, plan, box_rays.get(id(disc), rays)), gain, None)


class _BoxRays:
    """A :class:`PixelRays`' undistorted pixels over one box, gathered once; ``patch`` of any patch inside it
    gives the values ``PixelRays.patch`` gives (a patch reaching out of the box is served by the tiles)."""

    def __init__(self, rays: PixelRays, box: Sequence[int]) -> None:
        self.rays = rays
        self.x0, self.y0, x1, y1 = (int(v) for v in box)
        rays.prefetch(self.x0, self.y0, x1 - self.x0, y1 - self.y0)
        u, v, jacobian = rays.patch(self.x0, self.y0, x1 - self.x0, y1 - self.y0)
        self.grid = np.stack([u, v, *jacobian]).reshape(6, y1 - self.y0, x1 - self.x0)

    def patch(self, x0: int, y0: int, width: int, height: int):
        """u, v and (m00, m01, m10, m11), each (height * width,), of the pixels of a patch (row-major)."""
        c0, r0 = x0 - self.x0, y0 - self.y0
        if c0 < 0 or r0 < 0 or c0 + width > self.grid.shape[2] or r0 + height > self.grid.shape[1]:
            return self.rays.patch(x0, y0, width, height)
        flat = self.grid[:, r0 : r0 + height, c0 : c0 + width].reshape(6, -1)
        return flat[0], flat[1], (flat[2], flat[3], flat[4], flat[5])


def _mean_pose(poses: Sequence[np.ndarray]) -> np.ndarray:
    """The mean (4, 4) of nearby rigid poses: mean rotation (chordal) and mean translation."""
    stack = np.asarray(poses)
    mean = np.eye(4)
    mean[:3, :3] = Rotation.from_matrix(stack[:, :3, :3]).mean().as_matrix()
    mean[:3, 3] = stack[:, :3, 3].mean(axis=0)
    return mean


def _split_by_motion(camera: CameraModel, poses: Sequence[np.ndarray], discs: Sequence[Disc],
                     tolerance_px: float) -> tuple[list[Disc], list[Disc]]:
    """The discs whose rim images (ideal pinhole) stay within ``tolerance_px`` of their mean over the
    poses (drawn once at the mean pose), and the others (drawn at every pose)."""
    rims_W = np.array([d.rim_W for d in discs])  # (N, RIM_SAMPLES, 3)
    images = []
    for pose in poses:
        rim_C = rims_W @ pose[:3, :3].T + pose[:3, 3]
        z = rim_C[..., 2]
        ahead = np.maximum(z, NEAR_PLANE_MM)
        images.append(np.stack([rim_C[..., 0] / ahead, rim_C[..., 1] / ahead], axis=-1) * camera.focal_px)
    images = np.asarray(images)  # (poses, N, RIM_SAMPLES, 2)
    deviation = np.max(np.linalg.norm(images - images.mean(axis=0), axis=-1), axis=(0, 2))
    near = np.min(np.array([np.min(rims_W @ pose[:3, :3].T[:, 2] + pose[2, 3], axis=1) for pose in poses]), axis=0)
    # Behind or at the near plane at some pose: the exact per-pose test decides.
    steady = (deviation <= tolerance_px) & (near > NEAR_PLANE_MM)
    return [d for d, s in zip(discs, steady) if s], [d for d, s in zip(discs, steady) if not s]


def _composite_unlit(signal: np.ndarray, coverage_half: np.ndarray, premultiplied_half: np.ndarray, origin: tuple[int, int],
                     exposure: float) -> None:
    """signal = signal (1 - alpha) + alpha grey exposure, alpha and grey stretched to full size (in place)."""
    height, width = signal.shape
    x0, y0 = origin
    full_w = min(2 * coverage_half.shape[1], width - x0)
    full_h = min(2 * coverage_half.shape[0], height - y0)
    size = (2 * coverage_half.shape[1], 2 * coverage_half.shape[0])
    part = signal[y0 : y0 + full_h, x0 : x0 + full_w]
    # Into this thread's kept work arrays: a panel filling the frame would otherwise page in two fresh
    # full-size temporaries per layer and frame (the same values either way).
    stretched = _work_array("composite", (size[1], size[0]))
    half = _work_array("composite_half", coverage_half.shape)  # the half-size operands likewise
    np.subtract(np.float32(1.0), coverage_half, out=half)
    stretched = cv2.resize(half, size, dst=stretched, interpolation=cv2.INTER_LINEAR)
    part *= stretched[:full_h, :full_w]
    np.multiply(premultiplied_half, np.float32(exposure), out=half)
    stretched = cv2.resize(half, size, dst=stretched, interpolation=cv2.INTER_LINEAR)
    part += stretched[:full_h, :full_w]


_WORK = threading.local()


def _work_array(name: str, shape: tuple[int, int]) -> np.ndarray:
    """A float32 array of ``shape`` over this thread's kept buffer ``name`` (grown when too small), for a
    temporary that is written whole before it is read; each thread has its own (cameras may stream)."""
    buffers = _WORK.__dict__.setdefault("buffers", {})
    size = shape[0] * shape[1]
    buffer = buffers.get(name)
    if buffer is None or buffer.size < size:
        buffer = buffers[name] = np.empty(size, np.float32)
    return buffer[:size].reshape(shape)


class _DiscRims:
    """The discs of a layer as arrays, with their rim points in the world, shared by the exposure's poses."""

    CULL_SLACK_PX = 8.0  # the cheap test keeps discs this much farther out than the patch could reach

    def __init__(self, discs: Sequence[Disc]) -> None:
        self.discs = list(discs)
        self.centres = np.array([d.centre_W for d in self.discs])
        self.normals = np.array([d.normal_W for d in self.discs])
        self.radiance = np.array([d.radiance for d in self.discs])
        self.rims_W = np.array([d.rim_W for d in self.discs])  # (N, RIM_SAMPLES, 3)

    def in_view(self, camera: CameraModel, W2C: np.ndarray, settings: RenderSettings) -> list[Disc]:
        """The discs ``_disc_patch`` may draw from ``W2C``, by its own tests on all discs at once with
        margins (those it keeps still go through ``_disc_patch``, which decides)."""
        R, t = W2C[:3, :3], W2C[:3, 3]
        camera_W = -R.T @ t
        facing = np.einsum("ij,ij->i", self.normals, camera_W - self.centres) > -1e-6
        index = np.flatnonzero(facing & (self.radiance > 0))
        if len(index) == 0:
            return []
        rim_C = self.rims_W[index] @ R.T + t
        z = rim_C[..., 2]
        ahead = np.min(z, axis=1) > NEAR_PLANE_MM - 1e-6
        index, rim_C = index[ahead], rim_C[ahead]
        if len(index) == 0:
            return []
        z = rim_C[..., 2]
        field_radius = np.min(np.hypot(rim_C[..., 0] / z, rim_C[..., 1] / z), axis=1)
        near_field = field_radius <= MAX_FIELD_FACTOR * _field_limit(camera) * (1.0 + 1e-9)
        index, rim_C = index[near_field], rim_C[near_field]
        if len(index) == 0:
            return []
        rim_px = camera.project(rim_C.reshape(-1, 3)).reshape(len(index), RIM_SAMPLES, 2)
        depth = self.centres[index] @ R[2] + t[2]
        diameter = camera.blur_diameter_px(depth) if settings.defocus else np.zeros(len(index))
        reach = np.hypot(diameter, settings.blur_floor_px) / 2.0 + 1.5 + PATCH_PAD_PX + self.CULL_SLACK_PX
        low, high = np.min(rim_px, axis=1), np.max(rim_px, axis=1)
        seen = ((high[:, 0] + reach > 0) & (low[:, 0] - reach < camera.width)
                & (high[:, 1] + reach > 0) & (low[:, 1] - reach < camera.height))
        return [self.discs[k] for k in index[seen].tolist()]


def _add_discs(signal: np.ndarray, camera: CameraModel, W2C: np.ndarray, discs: Sequence[Disc], settings: RenderSettings,
               gain: float, illumination: tuple[float, float, float] | None, rays: PixelRays | None = None,
               poses: Sequence[np.ndarray] = ()) -> None:
    """Add the discs' light, seen from ``W2C``, to ``signal`` (in place); ``illumination`` None: unlit.
    ``poses``: ``W2C`` is their mean, the discs drawn once for all of them (``_disc_patch``)."""
    for disc in discs:
        patch = _disc_patch(camera, W2C, disc, settings, rays, poses)
        if patch is not None:
            _add_patch(signal, camera, disc, patch, gain, illumination)


def _add_patch(signal: np.ndarray, camera: CameraModel, disc: Disc, patch, gain: float,
               illumination: tuple[float, float, float] | None) -> None:
    """Add a disc's coverage patch (coverage, x0, y0) times its light to ``signal`` (in place); ``illumination`` None: unlit."""
    width, height = camera.width, camera.height
    coverage, x0, y0 = patch
    # Keep the part of the patch that is inside the image.
    cx0, cy0 = max(x0, 0), max(y0, 0)
    cx1, cy1 = min(x0 + coverage.shape[1], width), min(y0 + coverage.shape[0], height)
    if cx1 <= cx0 or cy1 <= cy0:
        return
    part = coverage[cy0 - y0 : cy1 - y0, cx0 - x0 : cx1 - x0]
    if illumination is None:
        signal[cy0:cy1, cx0:cx1] += part * np.float32(gain * disc.radiance)
        return
    a, bx, by = illumination
    yy = np.arange(cy0, cy1, dtype=np.float64)[:, None]
    xx = np.arange(cx0, cx1, dtype=np.float64)[None, :]
    light = (gain * disc.radiance) * (a + bx * xx + by * yy)
    signal[cy0:cy1, cx0:cx1] += (part * light).astype(np.float32)


def _clip_full_well(signal: np.ndarray, noise: np.ndarray, settings: RenderSettings) -> None:
    """Shot noise, the full-well clip (and blooming), then read noise, in place (``noise``: one standard
    normal per pixel, shared by the two noises so that a frame far from the full well reads as without the clip)."""
    gain, read = np.float32(settings.photon_gain), np.float32(settings.read_noise)
    shot = signal * gain
    shot += read * read
    np.sqrt(shot, out=shot)
    shot *= noise
    signal += shot  # the charge: shot and read noise together, as in the unclipped path
    del shot
    well = np.float32(settings.full_well_dn)
    full = signal > well
    if settings.blooming > 0 and np.any(full):
        # Spill only in the box around the full pixels (and as far as three passes reach).
        rows, cols = np.flatnonzero(full.any(axis=1)), np.flatnonzero(full.any(axis=0))
        y0, y1 = max(int(rows[0]) - 3, 0), int(rows[-1]) + 4
        x0, x1 = max(int(cols[0]) - 3, 0), int(cols[-1]) + 4
        box = signal[y0:y1, x0:x1]
        _bloom(box, well, np.float32(settings.blooming))
        full[y0:y1, x0:x1] = box >= well
    # A full pixel holds the full well; only the read noise is added after it.
    signal[full] = well + read * noise[full]


def _bloom(electrons: np.ndarray, well: np.float32, spill: np.float32, passes: int = 3) -> None:
    """Charge above the full well: the fraction ``spill`` of it flows into the 4 neighbouring pixels
    (symmetric, as in a CMOS pixel array), the rest drains; a neighbour filled in turn spills on, in place."""
    height, width = electrons.shape
    for _ in range(passes):
        ys, xs = np.nonzero(electrons > well)
        if not len(ys):
            return
        share = (electrons[ys, xs] - well) * (spill / np.float32(4.0))
        electrons[ys, xs] = well
        for dy, dx in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            ny, nx = ys + dy, xs + dx
            inside = (ny >= 0) & (ny < height) & (nx >= 0) & (nx < width)
            np.add.at(electrons, (ny[inside], nx[inside]), share[inside])
