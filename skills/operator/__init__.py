"""The person in the loop of a real cell: prompts a leaf or the job asks, answered without blocking a tick.

One concept per module: :mod:`~skills.operator.prompt` (the prompt handle, its answers and the line a
person reads), :mod:`~skills.operator.console` (a terminal), :mod:`~skills.operator.scripted` (a file
of answers, read as it grows), :mod:`~skills.operator.automatic` (the simulated cell, which needs no
person) and :mod:`~skills.operator.fixture` (the teaching fixture on a real cell: the operator seats
the target, a target catalogue gives its measured dots).

Usage (a leaf: ask once, poll every tick)::

    prompt = operator.ask("place_boards", "place the calibration boards", (GO, STOP))
    ...
    answer = prompt.answer()      # None while pending; then an Answer (choice GO, SKIP or STOP)
"""

from skills.operator.prompt import GO, SKIP, STOP, Answer, Operator, OperatorError, Prompt, prompt_line

__all__ = ["GO", "SKIP", "STOP", "Answer", "Operator", "OperatorError", "Prompt", "prompt_line"]
