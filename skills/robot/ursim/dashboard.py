"""The dashboard server on port 29999: one text command per line, one reply line each."""

from __future__ import annotations

import logging
from typing import Protocol

from skills.robot.ursim.session import SocketSession

log = logging.getLogger(__name__)

WELCOME = "Connected: Universal Robots Dashboard Server"


class DashboardHost(Protocol):
    """The controller operations the dashboard commands reach."""

    def dashboard_command(self, command: str) -> str: ...


class DashboardSession(SocketSession):
    """Serves one dashboard client; replies come from the controller."""

    KIND = "dashboard"
    host: DashboardHost

    def _serve(self) -> None:
        buffer = b""
        try:
            self.sock.sendall((WELCOME + "\n").encode())
            while not self.closed:
                chunk = self.sock.recv(4096)
                if not chunk:
                    break
                buffer += chunk
                while b"\n" in buffer:
                    line, buffer = buffer.split(b"\n", 1)
                    command = line.decode("utf-8", "replace").strip()
                    if not command:
                        continue
                    reply = self.host.dashboard_command(command)
                    self.sock.sendall((reply + "\n").encode())
                    if command == "quit":
                        self.close()
                        return
        except OSError as error:
            log.info("dashboard: connection ended (%s)", error)
        finally:
            self.close()
