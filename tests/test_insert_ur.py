"""Insertion through ur-rtde: the real ur-rtde client against the controller simulator (the session's loopback 100-101, tests/addresses.py).

The simulator's arm stands with its pin at a hole's entrance (skills.sim.contact.arm_before_hole); the
backend's forceMode, speedL, zeroFtSensor and actual_TCP_force carry the insertion, on the wall clock.
"""

from __future__ import annotations

import functools
import time

import numpy as np
import pytest

from skills.clock import WallClock
from skills.robot.arm import ArmFault
from skills.robot.insertion import InsertSettings, Insertion
from skills.robot.safety import SafetyEnvelope
from skills.robot.ur_rtde_arm import URRTDEArm
from skills.robot.ursim.process import SimulatorProcess
from skills.robot.ursim.testing import BUSY_MACHINE_COMMAND_TIMEOUT_S, hang_guard, run_bounded
from skills.sim.contact import arm_before_hole

from addresses import loopback

pytest.importorskip("rtde_control")

HOST, HOST_LOW_LIMIT = loopback(100), loopback(101)


@pytest.fixture(autouse=True)
def _hang_guard():
    with hang_guard(90.0):
        yield


def envelope() -> SafetyEnvelope:
    return SafetyEnvelope(np.array([-2000.0] * 3), np.array([2000.0] * 3), 1500.0, 1.5, 300.0, 1200.0)


def insert(arm, settings=None, timeout_s: float = 30.0) -> Insertion:
    clock = WallClock()
    insertion = Insertion(arm, clock, envelope(), settings or InsertSettings())
    deadline = clock.now() + timeout_s
    while insertion.step() == "running" and clock.now() < deadline:
        time.sleep(0.02)
    return insertion


def test_a_pin_goes_in_through_ur_rtde():
    """0.8 mm off a 0.07 mm clearance: forceMode guides it in along the chamfer; the controller's contact
    saw the pin at the depth, and force mode is off at the end."""
    factory = functools.partial(arm_before_hole, lateral_mm=(0.8, 0.0))
    with SimulatorProcess(HOST, factory) as sim:
        arm = run_bounded(lambda: URRTDEArm(HOST, command_timeout_s=BUSY_MACHINE_COMMAND_TIMEOUT_S), 15.0, "URRTDEArm()")
        try:
            reading = arm.tcp_force()
            assert reading.shape == (6,) and np.all(np.isfinite(reading))
            insertion = insert(arm)
            assert insertion.phase == "inserted", insertion.result.reason
            assert insertion.result.depth_mm >= 10.0
            record = sim.call_arm("environment").records["H"]
            assert record.deepest_mm >= 9.5 and record.peak_force_n < InsertSettings().max_force_n
            assert not sim.call_arm("is_moving")
        finally:
            run_bounded(arm.close, 10.0, "close()")


def test_a_protective_stop_on_force_is_a_robot_fault():
    """The controller's tool force limit below the push: it stops the arm in force mode (protective
    stop); the backend raises ArmFault and refuses motion until reset."""
    factory = functools.partial(arm_before_hole, lateral_mm=(5.0, 0.0), force_limit_n=15.0)
    with SimulatorProcess(HOST_LOW_LIMIT, factory):
        arm = run_bounded(lambda: URRTDEArm(HOST_LOW_LIMIT, command_timeout_s=BUSY_MACHINE_COMMAND_TIMEOUT_S), 15.0, "URRTDEArm()")
        try:
            with pytest.raises(ArmFault, match="(?i)protective stop"):
                insert(arm)
            assert arm.fault is not None
            with pytest.raises(ArmFault):
                arm.move_linear(arm.F2B(), 10.0, 100.0)
        finally:
            run_bounded(arm.close, 10.0, "close()")
