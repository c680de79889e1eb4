"""A question put to the operator, its answer, and the line a person reads.

Three answers exist: :data:`GO` (Enter: done, go on), :data:`SKIP` (``s``: leave this target out) and
:data:`STOP` (``q``: stop the job cleanly). A prompt offers GO and some of the others. Asking never
waits: :meth:`Operator.ask` prints the prompt and returns a :class:`Prompt` whose
:meth:`~Prompt.answer` is None while the person (or the file of answers) has not answered.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TextIO

GO, SKIP, STOP = "go", "skip", "stop"
#: What a person types for each answer (Enter is the empty line).
KEYS = {GO: "", SKIP: "s", STOP: "q"}
_WORDS = {GO: "Enter (go on)", SKIP: "s (skip)", STOP: "q (stop)"}


class OperatorError(Exception):
    """The operator cannot answer: a file of answers ran out or holds an answer the prompt does not offer."""


@dataclass(frozen=True)
class Answer:
    """What the operator answered and who did: ``console``, ``FILE:LINE`` or ``automatic (...)``."""

    choice: str
    by: str


def check_choices(choices: Sequence[str]) -> tuple[str, ...]:
    """``choices`` as a tuple, GO first; a ValueError for an unknown answer or one without GO."""
    choices = tuple(choices)
    unknown = [c for c in choices if c not in KEYS]
    if unknown or GO not in choices:
        msg = f"operator prompt: expected choices among {', '.join(KEYS)} including {GO!r}, found {list(choices)}"
        raise ValueError(msg)
    return (GO, *(c for c in (SKIP, STOP) if c in choices))


def prompt_line(text: str, choices: Sequence[str]) -> str:
    """``operator: TEXT, then Enter [s: skip, q: stop]``: the one line a person reads."""
    others = ", ".join(f"{KEYS[c]}: {c}" for c in check_choices(choices)[1:])
    return f"operator: {text}, then Enter" + (f" [{others}]" if others else "")


def expected_keys(choices: Sequence[str]) -> str:
    """``Enter (an empty line), s or q``: what an answer to such a prompt may be."""
    keys = ["Enter (an empty line)", *(KEYS[c] for c in check_choices(choices)[1:])]
    return keys[0] if len(keys) == 1 else ", ".join(keys[:-1]) + " or " + keys[-1]


def choice_for(typed: str, choices: Sequence[str]) -> str | None:
    """The answer a typed line gives (surrounding blanks ignored, any case), or None when not offered."""
    typed = typed.strip().lower()
    return next((c for c in check_choices(choices) if KEYS[c] == typed), None)


class Prompt:
    """One question; :meth:`answer` polls its operator until the answer comes, then keeps it.

    Attributes:
        prompt_id: a stable name (``start``, ``place_boards``, ``seat:020812:2``).
        text: what the person is asked to do.
        choices: the answers offered (GO first).
        asked_at: the operator's clock when it was asked (for a timeout), or None.
    """

    def __init__(self, operator: Operator, prompt_id: str, text: str, choices: Sequence[str],
                 asked_at: float | None = None) -> None:
        self.prompt_id = prompt_id
        self.text = text
        self.choices = check_choices(choices)
        self.asked_at = asked_at
        self.cancelled = False
        self._operator = operator
        self._answer: Answer | None = None

    def answer(self) -> Answer | None:
        """The answer, or None while pending (or after :meth:`cancel`).

        Raises:
            OperatorError: the operator cannot answer (see the operator's class).
        """
        if self._answer is None and not self.cancelled:
            answer = self._operator._poll(self)
            if answer is not None:
                self._answer = answer
                self._operator._answered(self, answer)
        return self._answer

    def cancel(self) -> None:
        """Withdraw an unanswered prompt (the leaf that asked was halted): it takes no answer any more."""
        if self._answer is None and not self.cancelled:
            self.cancelled = True
            self._operator._withdrawn(self)

    def __repr__(self) -> str:
        return f"<Prompt {self.prompt_id}: {self._answer.choice if self._answer else 'pending'}>"


class Operator:
    """What every operator does: print each prompt and its answer, keep one prompt pending at a time,
    and remember a STOP (:attr:`stop_requested`) for the job to halt on.

    Subclasses implement :meth:`_poll` (one non-blocking look for the pending prompt's answer).

    Args:
        out: where the prompts are printed (default: ``sys.stdout`` at the time of printing).
    """

    def __init__(self, out: TextIO | None = None) -> None:
        self._out = out
        self.pending: Prompt | None = None
        self.stop_requested = False
        self.answers: list[tuple[str, Answer]] = []  # (prompt_id, answer), in order

    def now(self) -> float | None:
        """The operator's clock (None when it keeps no time)."""
        return None

    def ask(self, prompt_id: str, text: str, choices: Sequence[str] = (GO, STOP)) -> Prompt:
        """Put a question; returns at once with its :class:`Prompt` (a pending one is withdrawn)."""
        if self.pending is not None:
            self.pending.cancel()
        prompt = Prompt(self, prompt_id, text, choices, self.now())
        self.pending = prompt
        self._announce(prompt)
        return prompt

    def wait(self, prompt_id: str, text: str, choices: Sequence[str] = (GO, STOP), poll_s: float = 0.05) -> Answer:
        """Ask and wait for the answer: for a caller outside the tree (the job before its first tick);
        a leaf asks and polls instead, so that no tick blocks.

        Raises:
            OperatorError: as :meth:`Prompt.answer`. KeyboardInterrupt: the prompt is withdrawn first.
        """
        prompt = self.ask(prompt_id, text, choices)
        try:
            while (answer := prompt.answer()) is None:
                time.sleep(poll_s)
        except BaseException:
            prompt.cancel()
            raise
        return answer

    def say(self, text: str) -> None:
        print(text, file=self._out or sys.stdout, flush=True)

    # -- what subclasses refine ----------------------------------------------------------------

    def _announce(self, prompt: Prompt) -> None:
        self.say(prompt_line(prompt.text, prompt.choices))

    def _poll(self, prompt: Prompt) -> Answer | None:
        raise NotImplementedError

    def _answered(self, prompt: Prompt, answer: Answer) -> None:
        self.answers.append((prompt.prompt_id, answer))
        if self.pending is prompt:
            self.pending = None
        if answer.choice == STOP:
            self.stop_requested = True
        self.say(f"operator: {_WORDS[answer.choice]}, from {answer.by}")

    def _withdrawn(self, prompt: Prompt) -> None:
        if self.pending is prompt:
            self.pending = None
