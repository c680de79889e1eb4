"""RTDE packet framing: a ``>HB`` header (uint16 size including the header, uint8 type), then the payload."""

from __future__ import annotations

import socket
import struct

HEADER = struct.Struct(">HB")

REQUEST_PROTOCOL_VERSION = ord("V")
GET_URCONTROL_VERSION = ord("v")
TEXT_MESSAGE = ord("M")
DATA_PACKAGE = ord("U")
CONTROL_PACKAGE_SETUP_OUTPUTS = ord("O")
CONTROL_PACKAGE_SETUP_INPUTS = ord("I")
CONTROL_PACKAGE_START = ord("S")
CONTROL_PACKAGE_PAUSE = ord("P")


class ConnectionClosed(ConnectionError):
    """The peer closed the socket."""


def read_exact(sock: socket.socket, count: int) -> bytes:
    """Read exactly ``count`` bytes or raise ConnectionClosed."""
    chunks = []
    remaining = count
    while remaining:
        chunk = sock.recv(remaining)
        if not chunk:
            msg = f"peer closed the connection with {remaining} of {count} bytes unread"
            raise ConnectionClosed(msg)
        chunks.append(chunk)
        remaining -= len(chunk)
    return b"".join(chunks)


def read_packet(sock: socket.socket) -> tuple[int, bytes]:
    """Read one packet; returns (type, payload)."""
    size, kind = HEADER.unpack(read_exact(sock, HEADER.size))
    if size < HEADER.size:
        msg = f"RTDE packet: expected a size >= {HEADER.size} in the header, got {size}"
        raise ConnectionError(msg)
    return kind, read_exact(sock, size - HEADER.size)


def pack_packet(kind: int, payload: bytes = b"") -> bytes:
    """Frame a payload as an RTDE packet of the given type."""
    return HEADER.pack(HEADER.size + len(payload), kind) + payload
