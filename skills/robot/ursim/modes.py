"""Which safety status bits the simulated controller reports in each safety mode."""

from __future__ import annotations

from skills.robot.ur_codes import (
    SAFETY_EMERGENCY_STOP,
    SAFETY_FAULT,
    SAFETY_NORMAL,
    SAFETY_PROTECTIVE_STOP,
    SAFETY_REDUCED,
    SAFETY_ROBOT_EMERGENCY_STOP,
    SAFETY_STOPPED_DUE_TO_SAFETY,
    SAFETY_SYSTEM_EMERGENCY_STOP,
    SAFETY_VIOLATION,
    SafetyMode,
)


def safety_status_bits(mode: SafetyMode) -> int:
    """The safety status bits a controller reports in a given safety mode."""
    if mode == SafetyMode.NORMAL:
        return SAFETY_NORMAL
    if mode == SafetyMode.REDUCED:
        return SAFETY_REDUCED
    if mode == SafetyMode.PROTECTIVE_STOP:
        return SAFETY_PROTECTIVE_STOP | SAFETY_STOPPED_DUE_TO_SAFETY
    if mode == SafetyMode.SYSTEM_EMERGENCY_STOP:
        return SAFETY_SYSTEM_EMERGENCY_STOP | SAFETY_EMERGENCY_STOP | SAFETY_STOPPED_DUE_TO_SAFETY
    if mode == SafetyMode.ROBOT_EMERGENCY_STOP:
        return SAFETY_ROBOT_EMERGENCY_STOP | SAFETY_EMERGENCY_STOP | SAFETY_STOPPED_DUE_TO_SAFETY
    if mode == SafetyMode.VIOLATION:
        return SAFETY_VIOLATION | SAFETY_STOPPED_DUE_TO_SAFETY
    if mode == SafetyMode.FAULT:
        return SAFETY_FAULT | SAFETY_STOPPED_DUE_TO_SAFETY
    return SAFETY_STOPPED_DUE_TO_SAFETY
