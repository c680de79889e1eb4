"""A file of answers for unattended runs and hardware-in-the-loop tests (``run-tree --operator FILE``).

One answer per line, in the order the prompts come: an empty line is Enter, ``s`` skips, ``q`` stops.
The file is read lazily: a prompt takes the next line when it is asked about; while the file has no
next line the prompt stays pending and the file is looked at again on the next poll, so another
process may append the answer as it sees the prompt on the job's stdout. After ``timeout_s`` on the
injected clock without a line, the prompt fails with a message saying which file and which prompt.
"""

from __future__ import annotations

from pathlib import Path
from typing import TextIO

from skills.clock import Clock
from skills.operator.prompt import Answer, Operator, OperatorError, Prompt, choice_for, expected_keys

DEFAULT_TIMEOUT_S = 600.0


class ScriptedOperator(Operator):
    """Answers prompts from the lines of ``path``, waiting up to ``timeout_s`` for each.

    Args:
        path: the file of answers (it may grow while the job runs).
        clock: the injected clock the timeout is measured on.
        timeout_s: how long a prompt waits for its line.
        out: where prompts and answers are printed.
    """

    def __init__(self, path: str | Path, clock: Clock, timeout_s: float = DEFAULT_TIMEOUT_S,
                 out: TextIO | None = None) -> None:
        super().__init__(out)
        if not timeout_s > 0:
            msg = f"ScriptedOperator: expected timeout_s > 0, found {timeout_s!r}"
            raise ValueError(msg)
        self.path = Path(path)
        self.clock = clock
        self.timeout_s = float(timeout_s)
        self._offset = 0          # bytes of the file already taken
        self._lines_read = 0      # answers taken so far (the next one is on line _lines_read + 1)
        self._newline_owed = False  # the last answer had no newline yet: the one that follows belongs to it

    def now(self) -> float:
        return self.clock.now()

    def _poll(self, prompt: Prompt) -> Answer | None:
        line = self._next_line()
        if line is None:
            waited = self.clock.now() - (prompt.asked_at if prompt.asked_at is not None else self.clock.now())
            if waited > self.timeout_s:
                where = "does not exist" if not self.path.is_file() else f"holds {self._lines_read} answers"
                msg = (f"the operator file {self.path} has no answer for prompt {prompt.prompt_id!r} ({prompt.text}) after "
                       f"{self.timeout_s:g} s (the file {where}); expected line {self._lines_read + 1}: "
                       f"{expected_keys(prompt.choices)}")
                raise OperatorError(msg)
            return None
        number, text = line
        choice = choice_for(text, prompt.choices)
        if choice is None:
            msg = (f"{self.path}:{number}: expected {expected_keys(prompt.choices)} for prompt {prompt.prompt_id!r} "
                   f"({prompt.text}), found {text.strip()!r}")
            raise OperatorError(msg)
        return Answer(choice, f"{self.path}:{number}")

    def _next_line(self) -> tuple[int, str] | None:
        """The next answer line and its number, or None when the file holds none yet."""
        try:
            with self.path.open("rb") as stream:
                stream.seek(self._offset)
                data = stream.read()
        except OSError:
            return None  # not there (yet): the timeout says so
        if self._newline_owed and data:
            self._newline_owed = False
            if data.startswith(b"\n"):
                self._offset += 1
                data = data[1:]
        end = data.find(b"\n")
        if end < 0:
            # A last line without its newline counts once it holds a key (an answer is one character,
            # written at once); an empty one may be a line still being written.
            if not data.strip():
                return None
            end, self._newline_owed = len(data), True
            taken = end
        else:
            taken = end + 1
        raw = data[:end]
        number = self._lines_read + 1
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError:
            msg = f"{self.path}:{number}: expected a UTF-8 line (an empty line, s or q), found bytes {raw[:20]!r}"
            raise OperatorError(msg) from None
        self._offset += taken
        self._lines_read = number
        return number, text
