"""The controller's general-purpose RTDE registers (48 int and 48 double, inputs and outputs)."""

from __future__ import annotations

from dataclasses import dataclass, field

REGISTER_COUNT = 48


def _ints() -> list[int]:
    return [0] * REGISTER_COUNT


def _doubles() -> list[float]:
    return [0.0] * REGISTER_COUNT


@dataclass
class RegisterFile:
    """Input registers are written by RTDE clients, output registers by the running program."""

    input_int: list[int] = field(default_factory=_ints)
    input_double: list[float] = field(default_factory=_doubles)
    output_int: list[int] = field(default_factory=_ints)
    output_double: list[float] = field(default_factory=_doubles)
    input_bits: int = 0
    output_bits: int = 0

    def write_input(self, name: str, value: object) -> bool:
        """Store an input field sent by a client; returns False for names that are not registers."""
        if name.startswith("input_int_register_"):
            self.input_int[int(name.rsplit("_", 1)[1])] = int(value)  # type: ignore[call-overload]
        elif name.startswith("input_double_register_"):
            self.input_double[int(name.rsplit("_", 1)[1])] = float(value)  # type: ignore[arg-type]
        elif name == "input_bit_registers0_to_31":
            self.input_bits = (self.input_bits & ~0xFFFFFFFF) | int(value)  # type: ignore[call-overload]
        elif name == "input_bit_registers32_to_63":
            self.input_bits = (self.input_bits & 0xFFFFFFFF) | (int(value) << 32)  # type: ignore[call-overload]
        else:
            return False
        return True

    def read(self, name: str) -> object | None:
        """The value of a register field by its RTDE name, or None if it is not a register."""
        for prefix, bank in (
            ("output_int_register_", self.output_int),
            ("output_double_register_", self.output_double),
            ("input_int_register_", self.input_int),
            ("input_double_register_", self.input_double),
        ):
            if name.startswith(prefix):
                return bank[int(name[len(prefix) :])]
        if name == "output_bit_registers0_to_31":
            return self.output_bits & 0xFFFFFFFF
        if name == "output_bit_registers32_to_63":
            return (self.output_bits >> 32) & 0xFFFFFFFF
        if name == "input_bit_registers0_to_31":
            return self.input_bits & 0xFFFFFFFF
        if name == "input_bit_registers32_to_63":
            return (self.input_bits >> 32) & 0xFFFFFFFF
        return None
