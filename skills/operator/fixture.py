"""The teaching fixture of a real cell: the operator seats the target on the tool, the target catalogue
gives its measured dots (the simulated cell's counterpart is :class:`skills.sim.fixture.SimFixture`).

``hold`` does not wait: it returns the operator's prompt, which the teaching leaf polls; on Enter the
target is seated (the leaf then settles and measures), ``s`` skips the target, ``q`` stops the job.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from skills.operator.prompt import GO, SKIP, STOP, Operator, Prompt
from skills.vision.target_catalogue import TargetCatalogue


def seat_prompt_id(code: str, mounting: int) -> str:
    return f"seat:{code}:{mounting}"


class OperatorFixture:
    """Holds a target on the tool through the operator; dots from the catalogue.

    Args:
        operator: who seats the target.
        catalogue: the targets' measured dots.
        mountings: how many times each code will be seated (for the prompt's ``mounting k of N``).
    """

    def __init__(self, operator: Operator, catalogue: TargetCatalogue, mountings: Mapping[str, int] | None = None) -> None:
        self._operator = operator
        self._catalogue = catalogue
        self._mountings = dict(mountings or {})
        self._prompt: Prompt | None = None

    def hold(self, code: str, mounting: int = 1) -> Prompt:
        """Ask the operator to seat ``code`` on the teaching fixture for the ``mounting``-th time."""
        self._catalogue.target(code)  # a KeyError naming the missing file, before anyone is asked
        of = self._mountings.get(code)
        text = f"seat target {code} on the teaching fixture (mounting {mounting}" + (f" of {of})" if of else ")")
        self._prompt = self._operator.ask(seat_prompt_id(code, mounting), text, (GO, SKIP, STOP))
        return self._prompt

    def release(self) -> None:
        """The leaf is done (or halted): an unanswered seating prompt is withdrawn."""
        if self._prompt is not None:
            self._prompt.cancel()
            self._prompt = None

    def measured_dots(self, code: str) -> np.ndarray:
        return self._catalogue.target(code).dots_mm.copy()

    def dot_diameter_mm(self, code: str) -> float:
        return self._catalogue.target(code).dot_diameter_mm
