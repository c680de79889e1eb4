"""What the error sources of :mod:`skills.sim.error_model` do to the cell's geometry (pure functions).

Frames as in :mod:`skills.sim.rig`: the pin and both camera brackets stand along +z of the flange {F}.
Lengths in mm inside, beam formulas in SI units.
"""

from __future__ import annotations

import math

import numpy as np

from skills import geometry
from skills.sim.error_model import BracketFlex, FixtureRegistration, LensModelMismatch, ToolSag

GRAVITY_M_S2 = 9.81
DOWN_B = np.array([0.0, 0.0, -1.0])


def _gravity_across(F2B: np.ndarray) -> np.ndarray:
    """Gravity's unit direction in {F}, less its component along the flange's +z (what bends a beam on z)."""
    g = np.asarray(F2B, float)[:3, :3].T @ DOWN_B
    return g - g[2] * np.array([0.0, 0.0, 1.0])


def _bent(offset_mm: np.ndarray, across: np.ndarray, deflection_mm: float, slope_rad: float) -> np.ndarray:
    """A frame at ``offset_mm`` on a cantilever along +z, moved and turned by its bending towards ``across``."""
    turn = slope_rad * np.cross([0.0, 0.0, 1.0], across)
    return geometry.from_rotvec(turn, np.asarray(offset_mm, float) + deflection_mm * across)


def sagging_T2F(T2F: np.ndarray, F2B: np.ndarray, pin_diameter_mm: float, sag: ToolSag) -> np.ndarray:
    """The true pin tip: a solid pin clamped at the flange, bent by its own weight (w L^4 / 8EI, w L^3 / 6EI)."""
    length_m = float(T2F[2, 3]) / 1000.0
    radius_m = pin_diameter_mm / 2000.0
    area = math.pi * radius_m**2
    inertia = math.pi * radius_m**4 / 4.0
    load = sag.density_kg_m3 * area * GRAVITY_M_S2  # N/m
    stiffness = sag.youngs_modulus_gpa * 1e9 * inertia
    deflection_mm = 1000.0 * load * length_m**4 / (8.0 * stiffness)
    slope = load * length_m**3 / (6.0 * stiffness)
    bent = _bent(T2F[:3, 3], _gravity_across(F2B), deflection_mm, slope)
    bent[:3, :3] = bent[:3, :3] @ T2F[:3, :3]
    return bent


def flexed_C2F(C2F: np.ndarray, F2B: np.ndarray, flex: BracketFlex) -> np.ndarray:
    """A camera on an aluminium bracket standing off the flange, bent by the camera's weight."""
    length_m = max(float(C2F[2, 3]), 0.0) / 1000.0
    width, height = (v / 1000.0 for v in flex.section_mm)
    stiffness = flex.youngs_modulus_gpa * 1e9 * width * height**3 / 12.0
    force = flex.camera_mass_kg * GRAVITY_M_S2
    deflection_mm = 1000.0 * force * length_m**3 / (3.0 * stiffness)
    slope = force * length_m**2 / (2.0 * stiffness)
    bent = _bent(C2F[:3, 3], _gravity_across(F2B), deflection_mm, slope)
    bent[:3, :3] = bent[:3, :3] @ C2F[:3, :3]
    return bent


def registration_error(rng: np.random.Generator, registration: FixtureRegistration) -> np.ndarray:
    """One mounting's error of a target on its fixture, in the target frame: in-plane offset, small turn."""
    turn = rng.normal(0.0, math.radians(registration.sigma_deg), 3)
    offset = np.array([*rng.normal(0.0, registration.sigma_mm, 2), 0.0])
    return geometry.from_rotvec(turn, offset)


def warm_up(time_s: float, time_constant_s: float) -> float:
    """The fraction of a warm-up drift reached ``time_s`` after power-on (first order)."""
    return 1.0 - math.exp(-max(time_s, 0.0) / time_constant_s)


def retro_shifted(centres_W: np.ndarray, normals_W: np.ndarray, eye_W: np.ndarray, depth_mm: float) -> np.ndarray:
    """Where retro-reflective dots appear: their bead layer ``depth_mm`` under the surface, seen from ``eye_W``."""
    view = np.asarray(eye_W, float)[None, :] - centres_W
    view /= np.linalg.norm(view, axis=1, keepdims=True)
    along = np.sum(view * normals_W, axis=1, keepdims=True)
    across = view - along * normals_W
    return centres_W + depth_mm * across / np.maximum(along, 0.05)


def thin_prism_shifted(centres_C: np.ndarray, lens: LensModelMismatch) -> np.ndarray:
    """Points in a camera frame moved as the lens's thin-prism term moves their images (OpenCV's s1..s4)."""
    x = centres_C[:, 0] / centres_C[:, 2]
    y = centres_C[:, 1] / centres_C[:, 2]
    r2 = x * x + y * y
    out = centres_C.copy()
    out[:, 0] += centres_C[:, 2] * (lens.s1 * r2 + lens.s2 * r2 * r2)
    out[:, 1] += centres_C[:, 2] * (lens.s3 * r2 + lens.s4 * r2 * r2)
    return out
