"""The teaching fixture of the simulated cell: a target held pre-aligned on the tool, and the
optical instrument that measured its dots (paper section 3)."""

from __future__ import annotations

import zlib

import numpy as np

from skills.sim.cell import SimCell


class SimFixture:
    """Holds a station's target on the pin (``hold``) and reports its measured dots."""

    def __init__(self, cell: SimCell, seed: int) -> None:
        self._cell = cell
        self._seed = seed

    def hold(self, code: str, mounting: int = 1) -> None:
        """Seat ``code``'s target on the tool, for the ``mounting``-th time (each seating its own
        registration error). On a real cell this step is the operator's: remount the target by hand on
        the teaching fixture, then confirm (see executive/leaves/teach.py)."""
        self._cell.hold_on_tool(code, mounting)

    def release(self) -> None:
        self._cell.hold_on_tool(None)

    def measured_dots(self, code: str) -> np.ndarray:
        """The target's dots as the instrument measured them: the printed positions plus its small error
        (source ``target_print``; exact when the source is off)."""
        printing = self._cell.errors.target_print
        sigma = printing.measurement_sigma_mm if printing.enabled else 0.0
        rng = np.random.default_rng((self._seed, zlib.crc32(code.encode())))
        return self._cell.world.station(code).target.dots_mm + rng.normal(0.0, sigma, (8, 3))

    def dot_diameter_mm(self, code: str) -> float:
        return self._cell.world.station(code).target.dot_diameter_mm
