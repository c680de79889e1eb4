"""One client connection of the controller simulator, served on its own thread."""

from __future__ import annotations

import socket
import threading
from typing import Any


class SocketSession:
    """A client socket and its serving thread; :meth:`close` shuts the socket exactly once.

    Subclasses implement ``_serve`` (the thread's loop) and may extend ``_before_close`` and
    ``_after_close``; ``KIND`` names the thread (``rtde-<name>``, ``dashboard-<name>``, ...).
    """

    KIND = "session"

    def __init__(self, sock: socket.socket, host: Any, name: str) -> None:
        self.sock = sock
        self.host = host
        self.name = name
        self.closed = False
        self.thread = threading.Thread(target=self._serve, name=f"{self.KIND}-{name}", daemon=True)

    def _serve(self) -> None:
        raise NotImplementedError

    def _before_close(self) -> None:
        """Called once, before the socket is shut."""

    def _after_close(self) -> None:
        """Called once, after the socket is closed."""

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        self._before_close()
        try:
            self.sock.shutdown(socket.SHUT_RDWR)
        except OSError:
            pass
        self.sock.close()
        self._after_close()
