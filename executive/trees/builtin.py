"""Built-in node kinds: composites, decorators and simple leaves, each with its YAML options.

Composites and decorators are py_trees' own classes (plus :class:`ClockTimeout`); the loader checks
their options against the :class:`Param` tuples here, then calls ``build``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import py_trees
from py_trees.common import OneShotPolicy, ParallelPolicy, Status

from executive.trees.clock_decorators import ClockTimeout
from executive.trees.declarations import REQUIRED, Param, Read
from executive.trees.leaf import Leaf


def _repeat_count(value: int) -> str | None:
    return None if 1 <= value <= 10**6 or value == -1 else "an integer in [1, 1000000], or -1 for forever"


@dataclass(frozen=True)
class Kind:
    """A composite or decorator kind: its options and how to build it.

    ``build(name, children_or_child, options)`` gets a list of children for composites and one
    child for decorators.
    """

    name: str
    category: str  # "composite" or "decorator"
    options: tuple[Param, ...]
    build: Callable[[str, Any, dict[str, Any]], py_trees.behaviour.Behaviour]
    doc: str


def _parallel(name: str, children: list, options: dict[str, Any]) -> py_trees.composites.Parallel:
    if options["policy"] == "success_on_one":
        policy: ParallelPolicy.Base = ParallelPolicy.SuccessOnOne()
    else:
        policy = ParallelPolicy.SuccessOnAll(synchronise=options["synchronise"])
    return py_trees.composites.Parallel(name, policy=policy, children=children)


_MEMORY = Param("memory", bool, True, "", "resume at the RUNNING child (true) or re-tick from the first (false)")

KINDS: dict[str, Kind] = {
    kind.name: kind
    for kind in (
        Kind("sequence", "composite", (_MEMORY,),
             lambda n, c, o: py_trees.composites.Sequence(n, memory=o["memory"], children=c),
             "tick children in order while they succeed"),
        Kind("selector", "composite", (_MEMORY,),
             lambda n, c, o: py_trees.composites.Selector(n, memory=o["memory"], children=c),
             "tick children in order until one does not fail"),
        Kind("parallel", "composite",
             (Param("policy", str, "success_on_all", "", "when the parallel succeeds",
                    choices=("success_on_all", "success_on_one")),
              Param("synchronise", bool, True, "", "success_on_all: do not re-tick children that succeeded")),
             _parallel, "tick every child every tick; any failure fails"),
        Kind("retry", "decorator", (Param("n", int, REQUIRED, "", "attempts: fails on the n-th failure", minimum=1, maximum=10**6),),
             lambda n, c, o: py_trees.decorators.Retry(n, c, num_failures=o["n"]),
             "re-run a failed child, up to n attempts"),
        Kind("timeout", "decorator",
             (Param("seconds", float, REQUIRED, "s", "time allowed on the injected clock", above=0.0, maximum=86400.0),),
             lambda n, c, o: ClockTimeout(n, c, seconds=o["seconds"]),
             "fail and cancel the child when it runs longer than seconds (injected clock)"),
        Kind("inverter", "decorator", (), lambda n, c, o: py_trees.decorators.Inverter(n, c),
             "swap success and failure"),
        Kind("one_shot", "decorator",
             (Param("policy", str, "on_success", "", "latch on success only, or on any completion",
                    choices=("on_success", "on_completion")),),
             lambda n, c, o: py_trees.decorators.OneShot(
                 n, c, policy=OneShotPolicy.ON_SUCCESSFUL_COMPLETION if o["policy"] == "on_success"
                 else OneShotPolicy.ON_COMPLETION),
             "run the child to completion once, then keep returning its result"),
        Kind("repeat", "decorator", (Param("n", int, REQUIRED, "", "successes needed; -1 repeats forever",
                                           validate=_repeat_count),),
             lambda n, c, o: py_trees.decorators.Repeat(n, c, num_success=o["n"]),
             "re-run a succeeding child until it has succeeded n times"),
        Kind("force_success", "decorator", (), lambda n, c, o: py_trees.decorators.FailureIsSuccess(n, c),
             "failure becomes success (running stays running)"),
        Kind("force_failure", "decorator", (), lambda n, c, o: py_trees.decorators.SuccessIsFailure(n, c),
             "success becomes failure (running stays running)"),
    )
}


# -- simple leaves -------------------------------------------------------------------------------

class Success(Leaf):
    """Always succeed."""

    builtin = True

    def update(self) -> Status:
        return Status.SUCCESS


class Failure(Leaf):
    """Always fail."""

    builtin = True

    def update(self) -> Status:
        return Status.FAILURE


class Running(Leaf):
    """Always run (a placeholder or a test stand-in)."""

    builtin = True

    def update(self) -> Status:
        return Status.RUNNING


class Wait(Leaf):
    """Run for ``seconds`` on the injected clock, then succeed."""

    builtin = True
    PARAMS = (Param("seconds", float, REQUIRED, "s", "how long to wait", minimum=0.0, maximum=86400.0),)
    BACKENDS = ("clock",)

    def initialise(self) -> None:
        self.until = self.backends["clock"].now() + self.params["seconds"]

    def update(self) -> Status:
        return Status.SUCCESS if self.backends["clock"].now() >= self.until else Status.RUNNING


class _AnyValue:
    def __repr__(self) -> str:
        return "(not given: only check the key exists)"


ANY_VALUE: Any = _AnyValue()


class CheckBlackboard(Leaf):
    """Succeed when the key exists (and, with ``equals``, holds that value); else fail."""

    builtin = True
    PARAMS = (Param("equals", object, ANY_VALUE, "", "the value to compare with"),)
    PORTS = (Read("key", None, "the key to check"),)

    def update(self) -> Status:
        value = self.read("key", default=ANY_VALUE)
        self.feedback_message = ""
        if value is ANY_VALUE:
            self.feedback_message = f"{self.keys['key']} not written"
            return Status.FAILURE
        if self.params["equals"] is ANY_VALUE:
            return Status.SUCCESS
        try:
            same = bool(value == self.params["equals"])
        except (TypeError, ValueError):  # e.g. numpy arrays compare element-wise
            same = False
        return Status.SUCCESS if same else Status.FAILURE


BUILTIN_LEAVES: dict[str, type[Leaf]] = {
    "success": Success,
    "failure": Failure,
    "running": Running,
    "wait": Wait,
    "check_blackboard": CheckBlackboard,
}

for _name, _cls in BUILTIN_LEAVES.items():
    _cls.skill = _name
