"""The operator at a terminal: each prompt is printed, a thread reads the person's line from stdin.

The reader thread reads a line only while a prompt waits for one, so polling never blocks a tick.
On a terminal, what was typed before a prompt appeared is discarded (an Enter pressed early must not
confirm a step not yet asked for). The end of input (Ctrl-D, a closed pipe) answers STOP.
"""

from __future__ import annotations

import queue
import sys
import threading
from typing import TextIO

from skills.operator.prompt import STOP, Answer, Operator, Prompt, choice_for, expected_keys, prompt_line


class ConsoleOperator(Operator):
    """Prompts on ``out``, answers from ``stdin`` (default: the process's, looked up when first read).

    Args:
        stdin: the stream lines are read from.
        out: where prompts and answers are printed.
    """

    def __init__(self, stdin: TextIO | None = None, out: TextIO | None = None) -> None:
        super().__init__(out)
        self._stdin = stdin
        self._lines: queue.Queue[str] = queue.Queue()
        self._wanted = threading.Event()
        self._thread: threading.Thread | None = None
        self._ended = False

    def _announce(self, prompt: Prompt) -> None:
        stream = self._stdin or sys.stdin
        self._discard_typed_ahead(stream)
        super()._announce(prompt)
        if self._thread is None:
            self._thread = threading.Thread(target=self._read, args=(stream,), name="operator-console", daemon=True)
            self._thread.start()
        self._wanted.set()

    def _read(self, stream: TextIO) -> None:
        """The reader thread: one line each time a prompt wants one, until the input ends."""
        while True:
            self._wanted.wait()
            self._wanted.clear()
            try:
                line = stream.readline()
            except (OSError, ValueError):  # closed under us
                line = ""
            self._lines.put(line)
            if line == "":
                return

    def _poll(self, prompt: Prompt) -> Answer | None:
        if self._ended:
            return Answer(STOP, "console (end of input)")
        try:
            line = self._lines.get_nowait()
        except queue.Empty:
            return None
        if line == "":
            self._ended = True
            return Answer(STOP, "console (end of input)")
        choice = choice_for(line, prompt.choices)
        if choice is None:
            self.say(f"operator: expected {expected_keys(prompt.choices)}, found {line.strip()!r}")
            self.say(prompt_line(prompt.text, prompt.choices))
            self._wanted.set()
            return None
        return Answer(choice, "console")

    @staticmethod
    def _discard_typed_ahead(stream: TextIO) -> None:
        try:
            if not stream.isatty():
                return
            import termios

            termios.tcflush(stream.fileno(), termios.TCIFLUSH)
        except (ImportError, OSError, ValueError, AttributeError):
            pass  # not a POSIX terminal: nothing to discard
