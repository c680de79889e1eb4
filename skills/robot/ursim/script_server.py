"""The script socket on port 30003: URScript programs arrive as text; each complete one is run."""

from __future__ import annotations

import logging
import re
from typing import Protocol

from skills.robot.ursim.session import SocketSession

log = logging.getLogger(__name__)

PROGRAM_START = re.compile(r"^(def|sec)\s+([A-Za-z_][A-Za-z0-9_]*)\s*\(\s*\)\s*:", re.MULTILINE)
PROGRAM_END = re.compile(r"^end\b[^\n]*(\n|$)", re.MULTILINE)


class ScriptHost(Protocol):
    def run_program(self, name: str, text: str, secondary: bool) -> None: ...


def split_programs(buffer: str) -> tuple[list[tuple[str, str, bool]], str]:
    """Complete programs in ``buffer`` as (name, text, secondary), and the unfinished rest."""
    programs = []
    while True:
        start = PROGRAM_START.search(buffer)
        if start is None:
            return programs, buffer[-4096:]
        end = PROGRAM_END.search(buffer, start.end())
        if end is None:
            return programs, buffer[start.start() :]
        programs.append((start.group(2), buffer[start.start() : end.end()], start.group(1) == "sec"))
        buffer = buffer[end.end() :]


class ScriptSession(SocketSession):
    """Reads programs sent by one client and hands each to the controller."""

    KIND = "script"
    host: ScriptHost

    def _serve(self) -> None:
        buffer = ""
        try:
            while not self.closed:
                chunk = self.sock.recv(65536)
                if not chunk:
                    break
                buffer += chunk.decode("utf-8", "replace")
                programs, buffer = split_programs(buffer)
                for name, text, secondary in programs:
                    self.host.run_program(name, text, secondary)
        except OSError as error:
            log.info("script socket: connection ended (%s)", error)
        finally:
            self.close()
