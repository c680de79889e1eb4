"""One RTDE client connection on port 30004: version negotiation, recipes, start/pause, data packages."""

from __future__ import annotations

import logging
import socket
import struct
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

from skills.robot.ursim import packets
from skills.robot.ursim.session import SocketSession
from skills.robot.ursim.rtde_fields import (
    IN_USE,
    INPUT_FIELDS,
    NOT_FOUND,
    OUTPUT_FIELDS,
    TYPE_FORMATS,
    flatten,
    recipe_struct,
    unflatten,
)

log = logging.getLogger(__name__)

SUPPORTED_PROTOCOL_VERSIONS = (1, 2)


class SessionHost(Protocol):
    """What a session needs of the controller."""

    controller_version: tuple[int, int, int, int]

    def claim_inputs(self, session: RTDESession, names: list[str]) -> list[str]: ...

    def write_inputs(self, names: list[str], values: list[object]) -> None: ...

    def session_closed(self, session: RTDESession) -> None: ...


@dataclass
class Recipe:
    names: list[str]
    types: list[str]
    layout: struct.Struct


def default_value(type_name: str) -> object:
    """A zero of the right shape for fields the simulator does not model."""
    if type_name.startswith("VECTOR"):
        count = int(TYPE_FORMATS[type_name][:-1])
        return [0.0 if type_name.endswith("D") else 0] * count
    if type_name == "DOUBLE":
        return 0.0
    if type_name == "BOOL":
        return False
    return 0


class RTDESession(SocketSession):
    """Serves one client socket; the controller's cycle calls :meth:`send_data` on started sessions."""

    KIND = "rtde"
    host: SessionHost

    def __init__(self, sock: socket.socket, host: SessionHost, name: str) -> None:
        super().__init__(sock, host, name)
        self.protocol_version = 1
        self.output: Recipe | None = None
        self.frequency = 125.0
        self.inputs: dict[int, Recipe] = {}
        self.started = False
        self._send_lock = threading.Lock()

    # --- sending ---------------------------------------------------------------------------------
    def _send(self, kind: int, payload: bytes = b"") -> None:
        data = packets.pack_packet(kind, payload)
        with self._send_lock:
            self.sock.sendall(data)

    def send_data(self, value_of: Callable[[str], object]) -> None:
        """Send one data package built from the controller's current values."""
        recipe = self.output
        if recipe is None or not self.started or self.closed:
            return
        values = []
        for name, type_name in zip(recipe.names, recipe.types, strict=True):
            value = value_of(name)
            values.append(default_value(type_name) if value is None else value)
        body = recipe.layout.pack(1, *flatten(recipe.types, values))
        if self.protocol_version < 2:
            body = body[1:]
        try:
            self._send(packets.DATA_PACKAGE, body)
        except OSError as error:
            log.info("rtde %s: send failed (%s); closing", self.name, error)
            self.close()

    # --- serving ---------------------------------------------------------------------------------
    def _serve(self) -> None:
        try:
            while not self.closed:
                kind, payload = packets.read_packet(self.sock)
                self._handle(kind, payload)
        except (OSError, packets.ConnectionClosed, struct.error) as error:
            log.info("rtde %s: connection ended (%s)", self.name, error)
        finally:
            self.close()

    def _handle(self, kind: int, payload: bytes) -> None:
        if kind == packets.REQUEST_PROTOCOL_VERSION:
            (version,) = struct.unpack(">H", payload[:2])
            accepted = version in SUPPORTED_PROTOCOL_VERSIONS
            if accepted:
                self.protocol_version = version
            self._send(kind, struct.pack(">B", int(accepted)))
        elif kind == packets.GET_URCONTROL_VERSION:
            self._send(kind, struct.pack(">IIII", *self.host.controller_version))
        elif kind == packets.CONTROL_PACKAGE_SETUP_OUTPUTS:
            self._setup_outputs(payload)
        elif kind == packets.CONTROL_PACKAGE_SETUP_INPUTS:
            self._setup_inputs(payload)
        elif kind == packets.CONTROL_PACKAGE_START:
            self.started = self.output is not None
            self._send(kind, struct.pack(">B", int(self.started)))
        elif kind == packets.CONTROL_PACKAGE_PAUSE:
            self.started = False
            self._send(kind, struct.pack(">B", 1))
        elif kind == packets.DATA_PACKAGE:
            self._receive_inputs(payload)
        elif kind == packets.TEXT_MESSAGE:
            log.info("rtde %s: client message %r", self.name, payload)
        else:
            log.warning("rtde %s: ignoring unknown packet type %r", self.name, chr(kind))

    def _setup_outputs(self, payload: bytes) -> None:
        if self.protocol_version >= 2:
            (self.frequency,) = struct.unpack(">d", payload[:8])
            payload = payload[8:]
        names = [n for n in payload.decode("ascii").split(",") if n]
        types = [OUTPUT_FIELDS.get(name, NOT_FOUND) for name in names]
        ok = NOT_FOUND not in types and bool(names)
        self.output = Recipe(names, types, recipe_struct(types)) if ok else None
        if not ok:
            log.warning("rtde %s: output recipe refused: %s", self.name, [n for n, t in zip(names, types) if t == NOT_FOUND])
        self._reply_setup(packets.CONTROL_PACKAGE_SETUP_OUTPUTS, 1 if ok else 0, types)

    def _setup_inputs(self, payload: bytes) -> None:
        names = [n for n in payload.decode("ascii").split(",") if n]
        types = [INPUT_FIELDS.get(name, NOT_FOUND) for name in names]
        if NOT_FOUND not in types:
            types = self.host.claim_inputs(self, names)
        ok = NOT_FOUND not in types and IN_USE not in types and bool(names)
        recipe_id = 0
        if ok:
            recipe_id = len(self.inputs) + 1
            self.inputs[recipe_id] = Recipe(names, types, recipe_struct(types))
        self._reply_setup(packets.CONTROL_PACKAGE_SETUP_INPUTS, recipe_id, types)

    def _reply_setup(self, kind: int, recipe_id: int, types: list[str]) -> None:
        text = ",".join(types).encode("ascii")
        self._send(kind, (struct.pack(">B", recipe_id) if self.protocol_version >= 2 else b"") + text)

    def _receive_inputs(self, payload: bytes) -> None:
        recipe_id = payload[0] if self.protocol_version >= 2 else 1
        recipe = self.inputs.get(recipe_id)
        if recipe is None:
            log.warning("rtde %s: data package for unknown input recipe %d", self.name, recipe_id)
            return
        flat = recipe.layout.unpack(bytes([recipe_id]) + payload[1:] if self.protocol_version >= 2 else bytes([1]) + payload)
        self.host.write_inputs(recipe.names, unflatten(recipe.types, flat[1:]))

    def _before_close(self) -> None:
        self.started = False

    def _after_close(self) -> None:
        self.host.session_closed(self)
