"""The RTDE field names a UR controller knows, with UR's wire types (the RTDE guide's tables).

A recipe is a list of names; its wire layout is the concatenation of these types, big-endian.
"""

from __future__ import annotations

import struct

# Wire formats of UR's RTDE types (struct codes, big-endian when packed).
TYPE_FORMATS: dict[str, str] = {
    "BOOL": "?",
    "UINT8": "B",
    "UINT32": "I",
    "UINT64": "Q",
    "INT32": "i",
    "DOUBLE": "d",
    "VECTOR3D": "3d",
    "VECTOR6D": "6d",
    "VECTOR6INT32": "6i",
    "VECTOR6UINT32": "6I",
}

NOT_FOUND = "NOT_FOUND"
IN_USE = "IN_USE"


def _output_fields() -> dict[str, str]:
    fields = {
        "timestamp": "DOUBLE",
        "target_q": "VECTOR6D",
        "target_qd": "VECTOR6D",
        "target_qdd": "VECTOR6D",
        "target_current": "VECTOR6D",
        "target_moment": "VECTOR6D",
        "actual_q": "VECTOR6D",
        "actual_qd": "VECTOR6D",
        "actual_current": "VECTOR6D",
        "actual_current_window": "VECTOR6D",
        "actual_current_as_torque": "VECTOR6D",
        "joint_control_output": "VECTOR6D",
        "actual_TCP_pose": "VECTOR6D",
        "actual_TCP_speed": "VECTOR6D",
        "actual_TCP_force": "VECTOR6D",
        "target_TCP_pose": "VECTOR6D",
        "target_TCP_speed": "VECTOR6D",
        "actual_digital_input_bits": "UINT64",
        "joint_temperatures": "VECTOR6D",
        "actual_execution_time": "DOUBLE",
        "robot_mode": "INT32",
        "joint_mode": "VECTOR6INT32",
        "safety_mode": "INT32",
        "safety_status": "INT32",
        "actual_tool_accelerometer": "VECTOR3D",
        "speed_scaling": "DOUBLE",
        "target_speed_fraction": "DOUBLE",
        "actual_momentum": "DOUBLE",
        "actual_main_voltage": "DOUBLE",
        "actual_robot_voltage": "DOUBLE",
        "actual_robot_current": "DOUBLE",
        "actual_joint_voltage": "VECTOR6D",
        "actual_digital_output_bits": "UINT64",
        "runtime_state": "UINT32",
        "elbow_position": "VECTOR3D",
        "elbow_velocity": "VECTOR3D",
        "robot_status_bits": "UINT32",
        "safety_status_bits": "UINT32",
        "analog_io_types": "UINT32",
        "standard_analog_input0": "DOUBLE",
        "standard_analog_input1": "DOUBLE",
        "standard_analog_output0": "DOUBLE",
        "standard_analog_output1": "DOUBLE",
        "io_current": "DOUBLE",
        "euromap67_input_bits": "UINT32",
        "euromap67_output_bits": "UINT32",
        "euromap67_24V_voltage": "DOUBLE",
        "euromap67_24V_current": "DOUBLE",
        "tool_mode": "UINT32",
        "tool_analog_input_types": "UINT32",
        "tool_analog_input0": "DOUBLE",
        "tool_analog_input1": "DOUBLE",
        "tool_output_voltage": "INT32",
        "tool_output_current": "DOUBLE",
        "tool_temperature": "DOUBLE",
        "tcp_force_scalar": "DOUBLE",
        "output_bit_registers0_to_31": "UINT32",
        "output_bit_registers32_to_63": "UINT32",
        "input_bit_registers0_to_31": "UINT32",
        "input_bit_registers32_to_63": "UINT32",
        "tool_output_mode": "UINT8",
        "tool_digital_output0_mode": "UINT8",
        "tool_digital_output1_mode": "UINT8",
        "payload": "DOUBLE",
        "payload_cog": "VECTOR3D",
        "payload_inertia": "VECTOR6D",
        "tcp_offset": "VECTOR6D",  # the active TCP in the flange frame (m, rotation vector)
        "script_control_line": "UINT32",
        "ft_raw_wrench": "VECTOR6D",
        "joint_position_deviation_ratio": "DOUBLE",
        "collision_detection_ratio": "DOUBLE",
        "time_scale_source": "UINT32",
    }
    for index in range(64, 128):
        fields[f"output_bit_register_{index}"] = "BOOL"
        fields[f"input_bit_register_{index}"] = "BOOL"
    for index in range(48):
        fields[f"output_int_register_{index}"] = "INT32"
        fields[f"output_double_register_{index}"] = "DOUBLE"
        fields[f"input_int_register_{index}"] = "INT32"
        fields[f"input_double_register_{index}"] = "DOUBLE"
    return fields


def _input_fields() -> dict[str, str]:
    fields = {
        "speed_slider_mask": "UINT32",
        "speed_slider_fraction": "DOUBLE",
        "standard_digital_output_mask": "UINT8",
        "standard_digital_output": "UINT8",
        "configurable_digital_output_mask": "UINT8",
        "configurable_digital_output": "UINT8",
        "tool_digital_output_mask": "UINT8",
        "tool_digital_output": "UINT8",
        "standard_analog_output_mask": "UINT8",
        "standard_analog_output_type": "UINT8",
        "standard_analog_output_0": "DOUBLE",
        "standard_analog_output_1": "DOUBLE",
        "input_bit_registers0_to_31": "UINT32",
        "input_bit_registers32_to_63": "UINT32",
        "external_force_torque": "VECTOR6D",
    }
    for index in range(64, 128):
        fields[f"input_bit_register_{index}"] = "BOOL"
    for index in range(48):
        fields[f"input_int_register_{index}"] = "INT32"
        fields[f"input_double_register_{index}"] = "DOUBLE"
    return fields


OUTPUT_FIELDS: dict[str, str] = _output_fields()
INPUT_FIELDS: dict[str, str] = _input_fields()


def recipe_struct(types: list[str]) -> struct.Struct:
    """The wire layout of a data package: uint8 recipe id, then each field in order."""
    return struct.Struct(">B" + "".join(TYPE_FORMATS[name] for name in types))


def flatten(types: list[str], values: list[object]) -> list[object]:
    """Flatten a package's values (vectors as sequences) into the order ``struct`` packs them."""
    flat: list[object] = []
    for type_name, value in zip(types, values, strict=True):
        if type_name.startswith("VECTOR"):
            flat.extend(value)  # type: ignore[arg-type]
        else:
            flat.append(value)
    return flat


def unflatten(types: list[str], flat: tuple[object, ...]) -> list[object]:
    """Regroup values unpacked by ``struct`` into one value per field."""
    out: list[object] = []
    position = 0
    for type_name in types:
        count = int(TYPE_FORMATS[type_name][:-1]) if type_name.startswith("VECTOR") else 1
        chunk = flat[position : position + count]
        out.append(list(chunk) if count > 1 else chunk[0])
        position += count
    return out
