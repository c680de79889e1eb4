"""Tick a tree on an injected clock: lean ticks, per-tick hooks, a safe halt, and Ctrl-C handling.

``Runner.tick`` calls ``root.tick_once()`` directly; py_trees' ``BehaviourTree.tick`` also walks the
whole tree every tick for its visitors, which costs more than the tick itself on a memory tree.
"""

from __future__ import annotations

import contextlib
import signal
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import py_trees
import structlog
from py_trees.common import Status

log = structlog.get_logger("executive.trees.runner")

Hook = Callable[["Runner"], None]


def setup_tree(root: py_trees.behaviour.Behaviour, **backends: Any) -> None:
    """Give every node the backends (``setup(**backends)``), children first like py_trees."""
    for node in root.iterate():
        node.setup(**backends)


def shutdown_tree(root: py_trees.behaviour.Behaviour) -> None:
    """Call ``shutdown()`` on every node (the antithesis of :func:`setup_tree`)."""
    for node in root.iterate():
        node.shutdown()


class Runner:
    """Tick ``root`` every ``tick_period_s`` of the injected clock.

    After each tick a clock with ``advance()`` (a SimClock) is advanced by the period; with
    ``realtime=True`` the runner also sleeps so ticks keep pace with the wall clock (needed when the
    clock is a WallClock).

    Args:
        root: the tree's root behaviour (already set up).
        clock: the injected clock (``now()``, optionally ``advance(dt)``).
        tick_period_s: seconds between ticks (1 / tick_hz).
        realtime: pace ticks to the wall clock.
        collect_visited: keep the nodes each tick visited in ``visited`` (for a journal).
        wall, sleep: the pacing clock and sleep, injectable for tests.

    Attributes:
        pre_tick, post_tick: hooks ``hook(runner)`` called before / after every tick; post-tick
            hooks run before the clock advances, so ``clock.now()`` is the tick's time.
        tick_count: ticks done so far.
        status: the root's status after the last tick.
        visited: nodes visited by the last tick, when ``collect_visited``.
        halted, halt_reason: whether and why :meth:`halt` ran.
    """

    def __init__(self, root: py_trees.behaviour.Behaviour, clock: Any, tick_period_s: float,
                 realtime: bool = False, *, collect_visited: bool = False,
                 wall: Callable[[], float] = time.monotonic, sleep: Callable[[float], None] = time.sleep) -> None:
        if not tick_period_s > 0:
            msg = f"Runner: expected tick_period_s > 0, found {tick_period_s!r}"
            raise ValueError(msg)
        self.root = root
        self.clock = clock
        self.tick_period_s = float(tick_period_s)
        self.realtime = realtime
        self.collect_visited = collect_visited
        self.pre_tick: list[Hook] = []
        self.post_tick: list[Hook] = []
        self.tick_count = 0
        self.status = root.status
        self.visited: list[py_trees.behaviour.Behaviour] = []
        self.halted = False
        self.halt_reason: str | None = None
        self._halt_request: str | None = None
        self._advance = getattr(clock, "advance", None)
        self._wall = wall
        self._sleep = sleep
        self._deadline: Any = None

    # -- ticking ---------------------------------------------------------------------------------

    def tick(self) -> Status:
        """One tick: pre hooks, the tree, post hooks, then the clock moves on.

        An exception inside the tick or a hook halts the tree (so RUNNING leaves cancel motion) and
        re-raises.
        """
        if self.realtime and self._deadline is None:
            self._deadline = self._wall()
        try:
            for hook in self.pre_tick:
                hook(self)
            if self.collect_visited:
                self.visited = list(self.root.tick())
            else:
                self.root.tick_once()
            self.status = self.root.status
            self.tick_count += 1
            for hook in self.post_tick:
                hook(self)
        except BaseException as error:  # KeyboardInterrupt included: never leave motion running
            self.halt(f"exception during tick: {type(error).__name__}")
            raise
        if self._advance is not None:
            self._advance(self.tick_period_s)
        if self.realtime:
            self._pace()
        return self.status

    def _pace(self) -> None:
        self._deadline += self.tick_period_s
        delay = self._deadline - self._wall()
        if delay > 0:
            self._sleep(delay)
        elif delay < -self.tick_period_s:  # overran by a tick or more: re-anchor, do not burst
            self._deadline = self._wall()

    def run(self, max_ticks: int | None = None) -> Status:
        """Tick until the root is not RUNNING, a halt is requested, or ``max_ticks`` ticks are done.

        Returns:
            the root's final status; INVALID after a halt; RUNNING when ``max_ticks`` ran out (the
            tree is left as it is, so the caller may continue or :meth:`halt`).
        """
        ticks = 0
        while True:
            if self._halt_request is not None:
                self.halt(self._halt_request)
                return self.status
            if max_ticks is not None and ticks >= max_ticks:
                return self.status
            ticks += 1
            if self.tick() != Status.RUNNING:
                return self.status

    # -- halting ---------------------------------------------------------------------------------

    @property
    def halt_requested(self) -> bool:
        return self._halt_request is not None

    def request_halt(self, reason: str = "halt requested") -> None:
        """Ask for a halt at the next tick boundary (safe to call from a signal handler)."""
        if self._halt_request is None:
            self._halt_request = reason

    def halt(self, reason: str = "halt") -> None:
        """Stop the tree now: every non-INVALID node is stopped, so RUNNING leaves get ``terminate()``."""
        was = self.root.status
        self.root.stop(Status.INVALID)
        self.status = self.root.status
        self.halted = True
        self.halt_reason = reason
        self._halt_request = None
        log.info("tree halted", reason=reason, tick=self.tick_count, was=was.value)

    @contextlib.contextmanager
    def sigint_halts(self) -> Iterator[Runner]:
        """Within the block, Ctrl-C requests a safe halt at the next tick boundary.

        A second Ctrl-C before that boundary raises KeyboardInterrupt (the tick then halts the tree
        on its way out). The previous handler is restored on exit. Signals reach only the main
        thread: run in another one (a Dask worker's task thread), the block installs nothing.
        """
        if threading.current_thread() is not threading.main_thread():
            yield self
            return

        def handler(signum: int, frame: Any) -> None:
            if self.halt_requested:
                raise KeyboardInterrupt
            self.request_halt("SIGINT")

        previous = signal.signal(signal.SIGINT, handler)
        try:
            yield self
        finally:
            signal.signal(signal.SIGINT, previous)
