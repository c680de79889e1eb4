"""Picklable factories of simulated arms for :class:`skills.robot.ursim.process.SimulatorProcess`."""

from __future__ import annotations

import numpy as np

from skills.clock import SimClock
from skills.robot.sim_arm import SimArm

#: An elbow-up pose with the flange looking down, about 0.5 m in front of the base.
DEFAULT_Q_START = (0.0, -1.9, 1.9, -1.57, -1.57, 0.0)


def ur10_sim_arm(clock: SimClock, seed: int = 0, q_start: tuple[float, ...] = DEFAULT_Q_START, **options: object) -> SimArm:
    """A simulated UR10 (perturbed true arm and joint noise drawn from ``seed``)."""
    return SimArm(clock, np.random.default_rng(seed), np.asarray(q_start, dtype=np.float64), **options)  # type: ignore[arg-type]
