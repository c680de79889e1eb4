"""Decorators that read the injected clock (py_trees' own Timeout reads wall time)."""

from __future__ import annotations

import typing
from typing import Any

import py_trees
from py_trees.common import Status


class ClockTimeout(py_trees.decorators.Decorator):
    """Fail, cancelling the child, once it has run ``seconds`` on the injected clock.

    The deadline is checked before the child is ticked, so an expired child is not stepped again
    (no new motion command after the deadline), and again after it, like py_trees' Timeout.
    The clock arrives through ``setup(clock=...)``.
    """

    def __init__(self, name: str, child: py_trees.behaviour.Behaviour, seconds: float) -> None:
        super().__init__(name=name, child=child)
        self.seconds = float(seconds)
        self.clock: Any = None
        self.deadline = 0.0

    def setup(self, **backends: Any) -> None:
        clock = backends.get("clock")
        if clock is None:
            path = getattr(self, "path", self.name)
            msg = f"{path}: timeout needs a 'clock' backend, got {sorted(backends)}"
            raise ValueError(msg)
        self.clock = clock

    def initialise(self) -> None:
        self.deadline = self.clock.now() + self.seconds
        self.feedback_message = ""

    def tick(self) -> typing.Iterator[py_trees.behaviour.Behaviour]:
        if self.status == Status.RUNNING and self.clock.now() >= self.deadline:
            self.feedback_message = f"timed out after {self.seconds:g} s"
            self.stop(Status.FAILURE)  # Decorator.stop cancels the RUNNING child
            yield self
            return
        yield from super().tick()

    def update(self) -> Status:
        if self.decorated.status == Status.RUNNING and self.clock.now() >= self.deadline:
            self.feedback_message = f"timed out after {self.seconds:g} s"
            return Status.FAILURE
        return self.decorated.status
