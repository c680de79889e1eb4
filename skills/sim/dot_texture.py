"""Retro-reflective dots as they are made: a ragged rim and a bead texture, the same for a dot in every frame.

A dot cut or printed from glass-bead sheeting is no uniform flat disc: its rim deviates from the circle by
a few micrometres at the scale of the beads, and the light it returns varies from bead to bead. Both are
drawn from the dot's own seed (``Disc.surface_seed``) in the dot's plane, so a dot looks the same in every
frame and from every pose; what changes from frame to frame is only the noise. Sources ``dot_edge_roughness``
and ``dot_bead_texture`` of :mod:`skills.sim.error_model`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.special import ndtri

RIM_TABLE = 4096  # samples of a rim's deviation around the dot (interpolated)


@dataclass(frozen=True)
class DotSurface:
    """How ragged and how grainy a dot is (what ``RenderSettings.dot_surface`` carries); 0 turns a part off.

    Attributes:
        edge_sigma_mm: rms radial deviation of the rim from the circle.
        edge_correlation_mm: the length along the rim over which the deviation changes (a bead's size).
        bead_pitch_mm: distance between neighbouring beads.
        bead_contrast: relative standard deviation of the light one bead returns.
    """

    edge_sigma_mm: float = 0.0
    edge_correlation_mm: float = 0.05
    bead_pitch_mm: float = 0.1
    bead_contrast: float = 0.0


@lru_cache(maxsize=4096)
def rim_table(seed: int, radius_mm: float, sigma_mm: float, correlation_mm: float) -> np.ndarray:
    """The rim's radial deviation (mm) at RIM_TABLE angles from 0 to 2 pi: a random Fourier series.

    Harmonics 2 .. circumference / correlation, equal power, random phases, scaled to rms ``sigma_mm``;
    harmonics 0 and 1 are left out (a dot's size and position error belong to the target's print).
    """
    top = max(2, int(round(2.0 * math.pi * radius_mm / max(correlation_mm, 1e-6))))
    rng = np.random.default_rng((0xD07E, seed))
    orders = np.arange(2, top + 1)
    amplitudes = rng.standard_normal((2, len(orders)))
    if top < RIM_TABLE // 2:
        # The series at RIM_TABLE equally spaced angles is an inverse real FFT (the same values to 1e-15
        # relative, a hundred times faster than summing cosines): a k cos + b k sin has the spectrum (a - i b) N / 2.
        spectrum = np.zeros(RIM_TABLE // 2 + 1, complex)
        spectrum[orders] = (amplitudes[0] - 1j * amplitudes[1]) * (RIM_TABLE / 2.0)
        deviation = np.fft.irfft(spectrum, RIM_TABLE)
    else:
        phi = np.linspace(0.0, 2.0 * math.pi, RIM_TABLE, endpoint=False)
        angles = np.outer(orders, phi)
        deviation = amplitudes[0] @ np.cos(angles) + amplitudes[1] @ np.sin(angles)
    rms = float(np.sqrt(np.mean(deviation**2)))
    return (deviation * (sigma_mm / rms if rms > 0 else 0.0)).astype(np.float64)


def rim_deviation(seed: int, radius_mm: float, surface: DotSurface, phi: np.ndarray) -> np.ndarray:
    """The rim's radial deviation (mm) at angles ``phi`` (rad) around the dot."""
    table = rim_table(seed, round(radius_mm, 6), surface.edge_sigma_mm, surface.edge_correlation_mm)
    index = np.mod(phi, 2.0 * math.pi) * (RIM_TABLE / (2.0 * math.pi))
    lower = np.floor(index).astype(np.int64) % RIM_TABLE
    frac = index - np.floor(index)
    return table[lower] * (1.0 - frac) + table[(lower + 1) % RIM_TABLE] * frac


def rim_deviation_bound(seed: int, radius_mm: float, surface: DotSurface) -> float:
    """The largest radial deviation (mm) of the rim anywhere around the dot: ``rim_deviation`` interpolates
    its table linearly, so no angle exceeds the table's largest magnitude."""
    return _table_bound(seed, round(radius_mm, 6), surface.edge_sigma_mm, surface.edge_correlation_mm)


@lru_cache(maxsize=4096)
def _table_bound(seed: int, radius_mm: float, sigma_mm: float, correlation_mm: float) -> float:
    # Kept beside rim_table's cache: each dot's patch asks for it at every pose of every frame.
    return float(np.max(np.abs(rim_table(seed, radius_mm, sigma_mm, correlation_mm))))


def bead_brightness(seed: int, a_mm: np.ndarray, b_mm: np.ndarray, footprint_mm: float | np.ndarray,
                    surface: DotSurface) -> np.ndarray:
    """Relative brightness (mean 1) of the dot at its plane coordinates, as a pixel of ``footprint_mm`` sees it.

    Each cell of a grid of the bead pitch (or of the pixel's footprint, when that is larger) has its own
    brightness, drawn from the seed and the cell; a pixel spanning n beads sees their mean, whose spread is
    the bead contrast over sqrt(n).
    """
    if surface.bead_contrast <= 0:
        return np.ones(np.shape(a_mm), np.float32)
    cell = np.maximum(surface.bead_pitch_mm, footprint_mm)  # footprint_mm: a number, or one per row of a_mm
    contrast = surface.bead_contrast * surface.bead_pitch_mm / cell
    i = np.floor(np.asarray(a_mm) / cell).astype(np.int64)
    j = np.floor(np.asarray(b_mm) / cell).astype(np.int64)
    uniform = (_hash(seed, i, j) >> np.uint64(11)).astype(np.float64) * (1.0 / 2.0**53)
    return (1.0 + contrast * ndtri(np.clip(uniform, 1e-7, 1.0 - 1e-7))).clip(0.0, None).astype(np.float32)


def _hash(seed: int, i: np.ndarray, j: np.ndarray) -> np.ndarray:
    """A 64-bit mix (splitmix64 finaliser) of a seed and two cell indices: deterministic, well spread."""
    with np.errstate(over="ignore"):
        x = (i.astype(np.uint64) * np.uint64(0x9E3779B97F4A7C15)) ^ (j.astype(np.uint64) * np.uint64(0xC2B2AE3D27D4EB4F))
        x ^= np.uint64(seed & 0xFFFFFFFFFFFFFFFF)
        x ^= x >> np.uint64(30)
        x *= np.uint64(0xBF58476D1CE4E5B9)
        x ^= x >> np.uint64(27)
        x *= np.uint64(0x94D049BB133111EB)
        x ^= x >> np.uint64(31)
    return x
