"""Realistic scenery for the renderer: backing plates, part surfaces, step edges, texture, occluders.

A :class:`Panel` is a flat rectangle in the world with its own grey level (diffuse, lit by the same
illumination gradient as the rest of the frame): a target's backing plate, the part's surface around a
hole (brighter or darker than the plate, with a step edge where a second face begins), or an object in
front of the targets (a cable, a clamp, the pin) that hides what lies behind it. The renderer paints
panels and dots far to near (``skills.sim.depth_order``): a panel replaces what it covers, the dots on
a plate add their light on top of it (as a retro-reflector outshines its plate), and a nearer plate or
an occluder (``over_discs``: it carries no dots) hides what lies behind it.

Each panel is rasterised exactly (ray-plane intersection of every pixel's undistorted ray, so lens
distortion is exact) at half resolution, anti-aliased over its edge, blurred by the thin-lens blur of
its own depth, and stretched to full size; a texture is a seeded smooth random field in the panel's own
plane (it moves with the part, not with the camera). The renderer calls :meth:`Panel.paint`; it knows
nothing else of this module.

Builders here place the usual things: :func:`backing_plate` under a target, :func:`part_surface`
around a hole, :func:`occluder_bar`; :func:`dot_grid_discs` and :func:`mirrored_target_discs` give
clutter that looks like targets. :func:`hidden_fraction` tells the evaluation how much of a dot an
occluder hides (truth side only).

Grey levels are 8-bit units under unit illumination and exposure, like ``RenderSettings.background``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import cv2
import numpy as np
from numpy.typing import ArrayLike

from skills import geometry
from skills.keys import Key, names
from skills.sim.image_extent import NEAR_PLANE_MM, outline_extent_px
from skills.sim.render import Disc, RenderSettings, _undistort_normalised, target_discs
from skills.vision.camera import CameraModel
from skills.vision.targets import CANDIDATES_MM, FRAME_DOTS_MM, CodedTarget
from skills.yamlsource import SourceError, reject_unknown_keys, vector
from skills.yamlsource import field as yaml_field

TEXTURE_MARGIN_TEXELS = 4
# Half-resolution rows a bounded raster computes at a time: its half-dozen float32 arrays stay in a core's
# L2 cache (32 rows of a 1224-pixel half frame: 6 x 157 KB, within 1 MB; 64 rows spilled to L3).
RASTER_BLOCK_ROWS = 32
_OUTLINE_SAMPLES = 16  # points per panel edge when bounding its image

# The dot pattern's extent in {M} (every candidate and frame dot), for sizing backing plates.
_PATTERN_XY = np.array(list(FRAME_DOTS_MM.values()) + list(CANDIDATES_MM.values()), dtype=np.float64)
PATTERN_MIN_MM = _PATTERN_XY.min(axis=0)
PATTERN_MAX_MM = _PATTERN_XY.max(axis=0)


@dataclass(frozen=True, eq=False)
class Panel:
    """A flat grey rectangle in the world.

    Attributes:
        P2W: (4, 4) the panel's frame: the rectangle spans x and y about its origin; +z is the side
            it is seen from (a panel seen from behind is not drawn).
        size_mm: (width along x, height along y).
        grey: grey level under unit illumination.
        texture_grey: standard deviation of a smooth random texture, grey levels (0: none).
        texture_mm: correlation length of the texture.
        step_grey: when set, the part of the panel with x > ``step_x_mm`` has this grey level instead
            (a second face: a step edge across the panel).
        step_x_mm: where the step is, along x.
        seed: seeds the texture.
        over_discs: True for an occluder, painted over the dots.
    """

    P2W: np.ndarray = field(repr=False)
    size_mm: tuple[float, float]
    grey: float
    texture_grey: float = 0.0
    texture_mm: float = 3.0
    step_grey: float | None = None
    step_x_mm: float = 0.0
    seed: int = 0
    over_discs: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "P2W", geometry.check_transform(self.P2W, "panel P2W"))
        width, height = (float(v) for v in self.size_mm)
        if not (width > 0 and height > 0):
            msg = f"panel: expected a positive size_mm (width, height), got {self.size_mm}"
            raise ValueError(msg)
        object.__setattr__(self, "size_mm", (width, height))
        if not 0 <= self.grey <= 255 or (self.step_grey is not None and not 0 <= self.step_grey <= 255):
            msg = f"panel: expected grey levels in [0, 255], got grey {self.grey} and step_grey {self.step_grey}"
            raise ValueError(msg)
        if not (self.texture_grey >= 0 and self.texture_mm > 0):
            msg = f"panel: expected texture_grey >= 0 and texture_mm > 0, got {self.texture_grey} and {self.texture_mm}"
            raise ValueError(msg)

    @cached_property
    def _texture(self) -> tuple[np.ndarray, float] | None:
        """A smooth zero-mean random field (float32) over the panel and its texel size in mm."""
        if self.texture_grey <= 0:
            return None
        texel = self.texture_mm / 2.0
        shape = [int(math.ceil(s / texel)) + 2 * TEXTURE_MARGIN_TEXELS for s in self.size_mm]
        if shape[0] * shape[1] > 4_000_000:  # a vast wall: coarser texels rather than a huge array
            texel *= math.sqrt(shape[0] * shape[1] / 4_000_000)
            shape = [int(math.ceil(s / texel)) + 2 * TEXTURE_MARGIN_TEXELS for s in self.size_mm]
        field_ = np.random.default_rng(self.seed).standard_normal((shape[1], shape[0])).astype(np.float32)
        field_ = cv2.GaussianBlur(field_, (0, 0), 1.0, borderType=cv2.BORDER_REFLECT)
        field_ *= np.float32(self.texture_grey / max(float(field_.std()), 1e-6))
        return field_, texel

    def paint(self, signal: np.ndarray, camera: CameraModel, W2C: np.ndarray, illumination: tuple[float, float, float],
              settings: RenderSettings) -> None:
        """Composite the panel into ``signal`` (height, width) float32, in place.

        ``illumination`` is (a, bx, by): the light at pixel (x, y) is a + bx x + by y.
        """
        layer = self.raster(camera, W2C, settings)
        if layer is not None:
            coverage, premultiplied, origin = layer
            _composite(signal, coverage, premultiplied, origin, illumination, settings.exposure)

    def raster(self, camera: CameraModel, W2C: np.ndarray, settings: RenderSettings, bounded: bool = False):
        """The panel at half resolution: its blurred coverage, its blurred coverage times grey (both float32)
        and the full-resolution pixel (x, y) of their top-left corner; None when it draws nothing.

        ``bounded``: a panel whose outline reaches behind the camera or far out of the field is
        rasterised only over the half pixels whose rays can meet it (:func:`_ray_box`), not over the
        whole frame; the values are the same.
        """
        P2C = W2C @ self.P2W
        # Python floats, so that float32 arrays stay float32 (numpy float64 scalars would promote them).
        normal, origin = [float(v) for v in P2C[:3, 2]], P2C[:3, 3]
        distance = float(np.dot(normal, origin))  # the plane is n . X = distance in the camera frame
        if distance >= 0.0:
            return None  # seen from behind (or edge on)
        # Thin-lens blur of the panel's own depth (a pillbox of diameter D has per-axis sigma D / 4).
        centre_depth = float(origin[2])
        diameter = float(camera.blur_diameter_px(max(centre_depth, NEAR_PLANE_MM))) if settings.defocus else 0.0
        sigma_half = math.hypot(diameter, settings.blur_floor_px) / 4.0 / 2.0
        box = _image_box(camera, P2C, self.size_mm)
        if bounded and box == (0, 0, (camera.width + 1) // 2, (camera.height + 1) // 2):
            box = _ray_box(camera, P2C, self.size_mm, sigma_half if sigma_half > 0.3 else 0.0)
        if box is None:
            return None
        hx0, hy0, hx1, hy1 = box
        xn, yn = _normalised_half_grid(camera)
        xs, ys = xn[hy0:hy1, hx0:hx1], yn[hy0:hy1, hx0:hx1]
        if not bounded:
            coverage, premultiplied = self._layer(camera, P2C, normal, distance, xs, ys)
        else:  # by blocks of rows, each block's arrays in cache: the same values
            blocks = [self._layer(camera, P2C, normal, distance, xs[r0 : r0 + RASTER_BLOCK_ROWS], ys[r0 : r0 + RASTER_BLOCK_ROWS])
                      for r0 in range(0, xs.shape[0], RASTER_BLOCK_ROWS)]
            coverage = np.concatenate([c for c, _ in blocks])
            premultiplied = np.concatenate([p for _, p in blocks])
            del blocks
        if not np.any(coverage > 0):
            return None
        if sigma_half > 0.3:
            coverage = cv2.GaussianBlur(coverage, (0, 0), sigma_half, borderType=cv2.BORDER_REPLICATE)
            premultiplied = cv2.GaussianBlur(premultiplied, (0, 0), sigma_half, borderType=cv2.BORDER_REPLICATE)
        return coverage, premultiplied, (2 * hx0, 2 * hy0)


    def _layer(self, camera: CameraModel, P2C: np.ndarray, normal: list[float], distance: float, xs: np.ndarray,
               ys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The unblurred coverage and coverage times grey at the half pixels of normalised rays (xs, ys)."""
        # In place where a temporary would do (the same operations in the same order, the same values).
        origin = P2C[:3, 3]
        depth = xs * normal[0]
        scratch = ys * normal[1]
        depth += scratch
        depth += normal[2]
        with np.errstate(divide="ignore", invalid="ignore"):
            np.divide(distance, depth, out=depth)  # z of the ray's hit point
        valid = depth > NEAR_PLANE_MM
        depth[~valid] = 1e9  # rays that miss the plane (or hit it behind the camera): far away, masked below
        u_axis, v_axis = [float(v) for v in P2C[:3, 0]], [float(v) for v in P2C[:3, 1]]
        a = xs * u_axis[0]
        a += np.multiply(ys, u_axis[1], out=scratch)
        a += u_axis[2]
        a *= depth
        a -= float(np.dot(u_axis, origin))
        b = xs * v_axis[0]
        b += np.multiply(ys, v_axis[1], out=scratch)
        b += v_axis[2]
        b *= depth
        b -= float(np.dot(v_axis, origin))
        half_w, half_h = self.size_mm[0] / 2.0, self.size_mm[1] / 2.0
        inside_mm = np.subtract(half_w, np.abs(a, out=scratch), out=scratch)
        across = np.abs(b)
        np.subtract(half_h, across, out=across)
        np.minimum(inside_mm, across, out=inside_mm)
        del across
        # Anti-aliasing ramp one half-resolution pixel wide (mm per half pixel = 2 z / f).
        px_per_mm = np.divide(float(camera.K[0, 0] / 2.0), depth, out=depth)
        inside_mm *= px_per_mm
        inside_mm += 0.5
        coverage = np.clip(inside_mm, 0.0, 1.0, out=inside_mm)
        coverage *= valid
        value = np.full(coverage.shape, np.float32(self.grey))
        if self.step_grey is not None:
            step = a - np.float32(self.step_x_mm)
            step *= px_per_mm
            step += 0.5
            np.clip(step, 0.0, 1.0, out=step)
            step *= float(self.step_grey - self.grey)
            value += step
            del step
        texture = self._texture
        if texture is not None:
            pattern, texel = texture
            a += half_w
            a /= texel
            a += TEXTURE_MARGIN_TEXELS
            map_x = np.clip(a, -1.0, pattern.shape[1], out=a)
            b += half_h
            b /= texel
            b += TEXTURE_MARGIN_TEXELS
            map_y = np.clip(b, -1.0, pattern.shape[0], out=b)
            value += cv2.remap(pattern, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
        value *= coverage
        return coverage, value


def _composite(signal, coverage_half, premultiplied_half, origin, illumination, exposure) -> None:
    """signal = signal (1 - alpha) + alpha grey * light, with alpha and grey stretched to full size."""
    height, width = signal.shape
    x0, y0 = origin
    full_w = min(2 * coverage_half.shape[1], width - x0)
    full_h = min(2 * coverage_half.shape[0], height - y0)
    size = (2 * coverage_half.shape[1], 2 * coverage_half.shape[0])
    alpha = cv2.resize(coverage_half, size, interpolation=cv2.INTER_LINEAR)[:full_h, :full_w]
    grey = cv2.resize(premultiplied_half, size, interpolation=cv2.INTER_LINEAR)[:full_h, :full_w]
    a, bx, by = illumination
    xx = np.arange(x0, x0 + full_w, dtype=np.float32)[None, :]
    yy = np.arange(y0, y0 + full_h, dtype=np.float32)[:, None]
    light = (np.float32(a * exposure) + np.float32(bx * exposure) * xx) + np.float32(by * exposure) * yy
    part = signal[y0 : y0 + full_h, x0 : x0 + full_w]
    part *= 1.0 - alpha
    part += grey * light


def _image_box(camera: CameraModel, P2C: np.ndarray, size_mm) -> tuple[int, int, int, int] | None:
    """Half-resolution bounding box (x0, y0, x1, y1) of the panel's image, or None when off the frame."""
    half_shape = ((camera.width + 1) // 2, (camera.height + 1) // 2)
    extent = outline_extent_px(camera, P2C, size_mm, _OUTLINE_SAMPLES)
    if extent is None:
        return (0, 0, half_shape[0], half_shape[1])  # behind the camera or far out: test every pixel
    pad = 6
    x0 = max(int(math.floor(extent[0] / 2.0)) - pad, 0)
    y0 = max(int(math.floor(extent[1] / 2.0)) - pad, 0)
    x1 = min(int(math.ceil(extent[2] / 2.0)) + pad, half_shape[0])
    y1 = min(int(math.ceil(extent[3] / 2.0)) + pad, half_shape[1])
    if x1 <= x0 or y1 <= y0:
        return None
    return x0, y0, x1, y1


def _ray_box(camera: CameraModel, P2C: np.ndarray, size_mm, sigma_half: float) -> tuple[int, int, int, int] | None:
    """Half-resolution box (x0, y0, x1, y1) of every half pixel the panel can cover, blur included, or None.

    For a panel whose outline reaches behind the camera or far out of the field (where
    :func:`_image_box` gives the whole frame). :meth:`Panel.raster` covers a half pixel only where
    its ray meets the rectangle grown by its anti-aliasing ramp, ``z / f`` mm at the hit's depth z;
    within a growth g the depth grows by at most sqrt(2) g, so g < z_max / (f - sqrt(2)) for the
    corners' deepest z_max. The grown rectangle, cut at the near plane, projects to a convex polygon
    of undistorted normalised coordinates; the rows and columns of the half grid whose rays can fall
    in its bounding box, padded by the Gaussian blur's reach, bound what the panel paints.
    """
    half_w, half_h = size_mm[0] / 2.0, size_mm[1] / 2.0
    corners = np.array([[-half_w, -half_h], [half_w, -half_h], [half_w, half_h], [-half_w, half_h]])
    z_max = float(np.max(corners @ P2C[2, :2] + P2C[2, 3]))
    if z_max <= NEAR_PLANE_MM:
        return None
    grow = 1.01 * z_max / (float(camera.K[0, 0]) - 2.0) + 0.01  # with room for float32 rounding
    grown = corners + np.sign(corners) * grow
    points = grown @ P2C[:3, :2].T + P2C[:3, 3]
    kept = []  # the polygon cut at the near plane (Sutherland-Hodgman against z >= NEAR_PLANE_MM)
    for k in range(4):
        p, q = points[k], points[(k + 1) % 4]
        if p[2] >= NEAR_PLANE_MM:
            kept.append(p)
        if (p[2] >= NEAR_PLANE_MM) != (q[2] >= NEAR_PLANE_MM):
            kept.append(p + (q - p) * ((NEAR_PLANE_MM - p[2]) / (q[2] - p[2])))
    polygon = np.array(kept)
    x, y = polygon[:, 0] / polygon[:, 2], polygon[:, 1] / polygon[:, 2]
    slack = 1e-5  # normalised units (float32 rays)
    column_min, column_max, row_min, row_max = _half_grid_bounds(camera)
    columns = np.flatnonzero((column_max >= x.min() - slack) & (column_min <= x.max() + slack))
    rows = np.flatnonzero((row_max >= y.min() - slack) & (row_min <= y.max() + slack))
    if len(columns) == 0 or len(rows) == 0:
        return None
    # OpenCV's Gaussian kernel for float images spans cvRound(8 sigma + 1) | 1 taps.
    pad = (int(round(8.0 * sigma_half + 1.0)) | 1) // 2 + 1 if sigma_half > 0 else 1
    half_shape = ((camera.width + 1) // 2, (camera.height + 1) // 2)
    return (max(int(columns[0]) - pad, 0), max(int(rows[0]) - pad, 0),
            min(int(columns[-1]) + 1 + pad, half_shape[0]), min(int(rows[-1]) + 1 + pad, half_shape[1]))


def _half_grid_bounds(camera: CameraModel) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per column of the half grid the least and greatest normalised x of its rays; per row, of y."""
    xn, yn = _normalised_half_grid(camera)
    key = (camera.width, camera.height, camera.K.tobytes(), camera.dist.tobytes())
    if key not in _HALF_GRID_BOUNDS:
        while len(_HALF_GRID_BOUNDS) >= _HALF_GRIDS_KEPT:
            del _HALF_GRID_BOUNDS[next(iter(_HALF_GRID_BOUNDS))]
        _HALF_GRID_BOUNDS[key] = (xn.min(axis=0), xn.max(axis=0), yn.min(axis=1), yn.max(axis=1))
    return _HALF_GRID_BOUNDS[key]


_HALF_GRID_BOUNDS: dict[tuple, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = {}
_HALF_GRIDS: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}
# A camera drifting as it warms up (camera_thermal) has new intrinsics every frame: keep the last few
# grids only (each is ~10 MB for a 5 MP sensor), not one per frame for the whole job.
_HALF_GRIDS_KEPT = 4


def _normalised_half_grid(camera: CameraModel) -> tuple[np.ndarray, np.ndarray]:
    """Undistorted normalised ray coordinates (x, y) of each half-resolution pixel (cached per camera).

    Half pixel (i, j) covers full pixels 2i..2i+1, 2j..2j+1: its centre is at full (2j + 0.5, 2i + 0.5).
    """
    key = (camera.width, camera.height, camera.K.tobytes(), camera.dist.tobytes())
    if key not in _HALF_GRIDS:
        hw, hh = (camera.width + 1) // 2, (camera.height + 1) // 2
        gx, gy = np.meshgrid(2.0 * np.arange(hw) + 0.5, 2.0 * np.arange(hh) + 0.5)
        K = camera.K
        yd = (gy.ravel() - K[1, 2]) / K[1, 1]
        xd = (gx.ravel() - K[0, 2] - K[0, 1] * yd) / K[0, 0]
        if not np.any(camera.dist):
            x, y = xd, yd
        else:
            # A camera drifting as it warms (camera_thermal) gets new intrinsics each frame: Newton starts
            # from its last grid, a few micro-radians away, and reaches the same tolerance in fewer steps.
            start = next((grid for (w, h, _, dist), grid in reversed(_HALF_GRIDS.items())
                          if (w, h, dist) == (camera.width, camera.height, key[3])), None)
            x, y, _ = _undistort_normalised(camera.dist, xd, yd, start=start, jacobian=False)
        while len(_HALF_GRIDS) >= _HALF_GRIDS_KEPT:
            del _HALF_GRIDS[next(iter(_HALF_GRIDS))]  # the oldest (dicts keep insertion order)
        _HALF_GRIDS[key] = (x.reshape(hh, hw).astype(np.float32), y.reshape(hh, hw).astype(np.float32))
    return _HALF_GRIDS[key]


# --------------------------------------------------------------------------------------------
# Builders
# --------------------------------------------------------------------------------------------


def backing_plate(target: CodedTarget, M2W: ArrayLike, grey: float, margin_mm: float = 8.0, texture_grey: float = 0.0,
                  seed: int = 0) -> Panel:
    """The plate a target is printed on: the dot pattern's extent plus ``margin_mm`` beyond the dots' rims."""
    M2W = geometry.check_transform(M2W, "backing_plate M2W")
    reach = margin_mm + target.dot_diameter_mm / 2.0
    low, high = PATTERN_MIN_MM - reach, PATTERN_MAX_MM + reach
    centre = geometry.make_transform(np.eye(3), ((low[0] + high[0]) / 2.0, (low[1] + high[1]) / 2.0, 0.0))
    return Panel(M2W @ centre, (float(high[0] - low[0]), float(high[1] - low[1])), grey, texture_grey, 2.0, seed=seed)


def part_surface(S2W: ArrayLike, size_mm, grey: float, texture_grey: float = 0.0, texture_mm: float = 6.0,
                 step_grey: float | None = None, step_x_mm: float = 0.0, seed: int = 0) -> Panel:
    """The part's surface around a hole: ``S2W`` has +z pointing out of the part, towards the robot."""
    return Panel(S2W, tuple(size_mm), grey, texture_grey, texture_mm, step_grey, step_x_mm, seed)


def occluder_bar(B2W: ArrayLike, length_mm: float, width_mm: float, grey: float = 15.0) -> Panel:
    """A bar (cable, clamp edge, the pin) in front of the targets, along x of ``B2W``, facing +z of it."""
    return Panel(B2W, (length_mm, width_mm), grey, over_discs=True)


def dot_grid_discs(G2W: ArrayLike, rows: int, columns: int, pitch_mm: float, diameter_mm: float,
                   radiance: float = 1.0) -> list[Disc]:
    """A calibration-board-like grid of dots in the x-y plane of ``G2W``, centred on its origin."""
    G2W = geometry.check_transform(G2W, "dot_grid_discs G2W")
    xs = (np.arange(columns) - (columns - 1) / 2.0) * pitch_mm
    ys = (np.arange(rows) - (rows - 1) / 2.0) * pitch_mm
    grid = np.array([(x, y, 0.0) for y in ys for x in xs])
    centres = geometry.transform_points(G2W, grid)
    return [Disc(c, G2W[:3, 2].copy(), diameter_mm / 2.0, radiance) for c in centres]


def mirrored_target_discs(target: CodedTarget, M2W: ArrayLike) -> list[Disc]:
    """The target's dots mirrored across its O-C-D diagonal (x, y) -> (y, x): a target printed mirrored."""
    mirrored = target.dots_mm[:, [1, 0, 2]]
    return target_discs(CodedTarget(target.code, mirrored, target.dot_diameter_mm), M2W)


def hidden_fraction(disc: Disc, panels, W2C: ArrayLike, samples: int = 24) -> float:
    """Fraction of a disc's area that occluders hide from a camera (evaluation only).

    The disc is sampled on a polar grid of equal-area cells; a sample is hidden when the ray from the
    camera to it crosses an occluder panel in front of it.
    """
    W2C = geometry.check_transform(W2C, "hidden_fraction W2C")
    camera_W = -W2C[:3, :3].T @ W2C[:3, 3]
    normal = disc.normal_W
    k = int(np.argmin(np.abs(normal)))
    u = np.cross(normal, np.eye(3)[k])
    u /= np.linalg.norm(u)
    v = np.cross(normal, u)
    rings = (np.arange(samples) + 0.5) / samples
    phi = np.linspace(0.0, 2.0 * math.pi, 2 * samples, endpoint=False)
    rho = disc.radius_mm * np.sqrt(rings)[:, None]
    points = (disc.centre_W + (rho * np.cos(phi))[..., None] * u + (rho * np.sin(phi))[..., None] * v).reshape(-1, 3)
    hidden = np.zeros(len(points), dtype=bool)
    for panel in panels:
        if not panel.over_discs:
            continue
        W2P = geometry.invert(panel.P2W)
        start = geometry.transform_points(W2P, camera_W[None])[0]
        ends = geometry.transform_points(W2P, points)
        direction = ends - start
        with np.errstate(divide="ignore", invalid="ignore"):
            t = -start[2] / direction[:, 2]
        hit = start[None, :2] + t[:, None] * direction[:, :2]
        hidden |= (t > 0) & (t < 1) & (np.abs(hit[:, 0]) <= panel.size_mm[0] / 2) & (np.abs(hit[:, 1]) <= panel.size_mm[1] / 2)
    return float(np.mean(hidden))


# --------------------------------------------------------------------------------------------
# Scene files: a station's plate, surface and occluders
# --------------------------------------------------------------------------------------------

_GREY = "[0, 255]"
#: A station's scenery keys in a scene file, and the keys of each.
SCENERY_KEYS = (
    Key("plate", "mapping", "a backing plate behind the station's target and each decoy", default=None),
    Key("surface", "mapping", "the part's surface around the hole (texture, a step edge)", default=None),
    Key("occluders", "list of occluders", "bars in front of the targets (a cable, a clamp edge)", default=[]),
)
STATION_KEYS = names(SCENERY_KEYS)
SURFACE_KEYS = (
    Key("grey", "number", "the surface's grey level", unit="grey level", default=90.0, range_text=_GREY),
    Key("size_mm", "[width, height] numbers", "the surface's extent around the hole", unit="mm", default=[700.0, 700.0],
        range_text="each > 0 and <= 10000"),
    Key("texture_grey", "number", "amplitude of the surface's smooth random texture", unit="grey level", default=0.0,
        range_text=_GREY),
    Key("texture_mm", "number", "size of the texture's grain", unit="mm", default=6.0, range_text="in (0, 10000]"),
    Key("step_grey", "number", "grey level of a second face beyond a step edge", unit="grey level",
        default="none (no step)", range_text=_GREY),
    Key("step_x_mm", "number", "where the step edge lies along the surface's x", unit="mm", default=0.0,
        range_text="[-10000, 10000]"),
)
PLATE_KEYS = (
    Key("grey", "number", "the plate's grey level", unit="grey level", default=35.0, range_text=_GREY),
    Key("margin_mm", "number", "how far the plate reaches beyond the dots' rims", unit="mm", default=8.0,
        range_text="[0, 1000]"),
    Key("texture_grey", "number", "amplitude of the plate's texture", unit="grey level", default=0.0, range_text=_GREY),
)
OCCLUDER_KEYS = (
    Key("offset_mm", "[x, y] numbers", "the bar's centre on the surface, in the hole frame", unit="mm",
        range_text="each within +/-10000"),
    Key("spin_deg", "number", "the bar's turn about the surface normal", unit="deg", default=0.0, range_text="[-360, 360]"),
    Key("lift_mm", "number", "the bar's height above the surface", unit="mm", default=10.0, range_text="in (0, 10000]"),
    Key("length_mm", "number", "the bar's length", unit="mm", default=200.0, range_text="in (0, 10000]"),
    Key("width_mm", "number", "the bar's width", unit="mm", default=6.0, range_text="in (0, 10000]"),
    Key("grey", "number", "the bar's grey level", unit="grey level", default=15.0, range_text=_GREY),
)


def station_panels(item, context: str, H2B: np.ndarray, placed: list[tuple[CodedTarget, np.ndarray]],
                   rng: np.random.Generator) -> list[Panel]:
    """The panels a scene file's station asks for (its ``plate``, ``surface`` and ``occluders`` keys).

    Example::

        plate: {grey: 35, margin_mm: 8, texture_grey: 1.5}     # behind the station's target and decoys
        surface: {grey: 95, size_mm: [700, 700], texture_grey: 4, texture_mm: 6, step_grey: 60, step_x_mm: 150}
        occluders: [{offset_mm: [40, 10], spin_deg: 30, lift_mm: 20, length_mm: 300, width_mm: 6, grey: 15}]

    Positions are in the hole frame's surface (x, y in mm); ``lift_mm`` is the height above the surface.

    Raises:
        SourceError: naming file:line:column, what was expected and what was found.
    """
    def grey_of(mapping, key, default, where_context):
        value = yaml_field(mapping, key, float, default, where_context)
        if value is not None and not 0.0 <= value <= 255.0:
            raise SourceError(mapping.where_of(key), f"{where_context}: expected {key} between 0 and 255 (grey levels), found {value}")
        return value

    def number(mapping, key, default, where_context, low, high, positive=False):
        """A finite number in [low, high] (> low when ``positive``): bounds a real cell's scenery."""
        value = yaml_field(mapping, key, float, default, where_context)
        if not ((value > low if positive else value >= low) and value <= high):
            raise SourceError(mapping.where_of(key), f"{where_context}: expected {key} {'>' if positive else '>='} {low:g} "
                                                     f"and <= {high:g}, found {value}")
        return value

    def non_negative(mapping, key, default, where_context, positive=False, high=10_000.0):
        return number(mapping, key, default, where_context, 0.0, high, positive)

    def bounded_vector(mapping, key, count, where_context, *default, limit=10_000.0):
        value = vector(mapping, key, count, *default, context=where_context)
        if not np.all(np.abs(value) <= limit):
            raise SourceError(mapping.where_of(key), f"{where_context}: expected {key} within +/-{limit:g} mm, "
                                                     f"found {value.tolist()}")
        return value

    # The part's surface: +z out of the part (the hole frame's +z points into it).
    S2B = H2B @ geometry.make_transform(np.diag([1.0, -1.0, -1.0]), (0.0, 0.0, 0.0))
    panels = []
    if "surface" in item:
        data = yaml_field(item, "surface", dict, context=context)
        where = f"{context} surface"
        reject_unknown_keys(data, names(SURFACE_KEYS), where)
        size = bounded_vector(data, "size_mm", 2, where, np.array([700.0, 700.0]))
        if not np.all(size > 0):
            raise SourceError(data.where_of("size_mm"), f"{where}: expected a positive size_mm, found {size.tolist()}")
        # 1 mm under the plates, so a plate always lies in front of its surface.
        panels.append(part_surface(S2B @ geometry.make_transform(np.eye(3), (0.0, 0.0, -1.0)), size, grey_of(data, "grey", 90.0, where),
                                   non_negative(data, "texture_grey", 0.0, where, high=255.0),
                                   non_negative(data, "texture_mm", 6.0, where, positive=True),
                                   grey_of(data, "step_grey", None, where), number(data, "step_x_mm", 0.0, where, -10_000.0, 10_000.0),
                                   int(rng.integers(2**31))))
    if "plate" in item:
        data = yaml_field(item, "plate", dict, context=context)
        where = f"{context} plate"
        reject_unknown_keys(data, names(PLATE_KEYS), where)
        grey, margin = grey_of(data, "grey", 35.0, where), non_negative(data, "margin_mm", 8.0, where, high=1000.0)
        texture = non_negative(data, "texture_grey", 0.0, where, high=255.0)
        for target, M2B in placed:
            # 0.2 mm behind the dots: the plate's thickness under the printed layer.
            behind = M2B @ geometry.make_transform(np.eye(3), (0.0, 0.0, -0.2))
            panels.append(backing_plate(target, behind, grey, margin, texture, int(rng.integers(2**31))))
    for j, data in enumerate(yaml_field(item, "occluders", list, [], context)):
        where = f"{context} occluder {j}"
        reject_unknown_keys(data, names(OCCLUDER_KEYS), where)
        offset = bounded_vector(data, "offset_mm", 2, where)
        spin = math.radians(number(data, "spin_deg", 0.0, where, -360.0, 360.0))
        lift = non_negative(data, "lift_mm", 10.0, where, positive=True)
        rotation = np.array([[math.cos(spin), -math.sin(spin), 0.0], [math.sin(spin), math.cos(spin), 0.0], [0.0, 0.0, 1.0]])
        B2B = S2B @ geometry.make_transform(rotation, (offset[0], -offset[1], lift))
        panels.append(occluder_bar(B2B, non_negative(data, "length_mm", 200.0, where, positive=True),
                                   non_negative(data, "width_mm", 6.0, where, positive=True), grey_of(data, "grey", 15.0, where)))
    return panels
