"""Re-execute a tree against a journal: recorded observations in, statuses and commands compared.

The rebuilt tree's nodes get replay proxies instead of the recorded backends (``arm``, ``vision``, ...):
each call is checked against the journal (same node, method and arguments) and answered with the
recorded value, or the recorded exception is raised again. Nothing renders and nothing moves, so a
replay runs much faster than the simulated run that recorded it.

Two modes:

- **exact** (the journal's own tree): tick by tick, every call, status change and blackboard write
  must match; the first difference is reported as a :class:`Divergence`.
- **what-if** (an edited tree, ``tree=FILE``): the recorded calls form one stream, ticks aside; the
  edited tree runs as long as it asks for exactly the observations the journal has, and stops with
  a clear message (:class:`OffRecord`) when it asks for one the journal does not have.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import py_trees
from py_trees.common import Status

from executive.journal import (
    Journal,
    Opaque,
    RecordedError,
    code_digest,
    decode,
    decode_error,
    dumps,
    encode_opaque,
    file_digest,
    resolve_path,
)
from executive.journal.recording import _Proxy, encode_argument
from executive.journal.status_watch import StatusWatch
from executive.trees.runner import Runner
from executive.journal.tolerance import DEFAULT, Difference, Tolerance, first_difference

class Divergence(BaseException):
    """The replay differs from the journal (a BaseException, so a leaf's ``except Exception`` cannot hide it).

    Attributes:
        tick: the tick (0: setup; -1: after the last tick).
        node: the path of the node concerned ('' when none).
        what: what differs (``command arm.move_linear``, ``status``, ``blackboard /station/A/aligned``...).
        recorded, replayed: short texts of both sides.
        difference: where the two values first differ (a field, an element index) with both elements
            in full, when the values could be compared element by element.
        tolerance: the float tolerance the comparison used.
    """

    def __init__(self, tick: int, node: str, what: str, recorded: str, replayed: str, t: float | None = None,
                 difference: Difference | None = None, tolerance: Tolerance = DEFAULT) -> None:
        super().__init__(f"tick {tick}: {node or '(no node)'}: {what}")
        self.tick = tick
        self.node = node
        self.what = what
        self.recorded = recorded
        self.replayed = replayed
        self.t = t
        self.difference = difference
        self.tolerance = tolerance

    def describe(self) -> str:
        when = f"tick {self.tick}" if self.tick >= 0 else "after the last tick"
        if self.t is not None:
            when += f" (t = {self.t:.3f} s)"
        text = (f"diverged at {when}\n  node:     {self.node or '(none)'}\n  what:     {self.what}\n"
                f"  recorded: {self.recorded}\n  replayed: {self.replayed}")
        if self.difference is not None:
            text += f"\n  differs:  {self.difference.describe(self.tolerance)}"
        return text


class OffRecord(BaseException):
    """What-if replay: the edited tree asks for an observation the journal does not have."""

    def __init__(self, tick: int, node: str, message: str) -> None:
        super().__init__(message)
        self.tick = tick
        self.node = node
        self.message = message


def _short(value: Any, limit: int = 240) -> str:
    text = value if isinstance(value, str) else dumps(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def describe_call(entry: Mapping[str, Any]) -> str:
    """``arm.move_linear([...], 250.0, 1000.0)`` for a journal call entry."""
    if entry.get("get"):
        return entry["c"]
    parts = [_short(a, 120) for a in entry.get("a", ())]
    parts += [f"{k}={_short(v, 120)}" for k, v in entry.get("k", {}).items()]
    return f"{entry['c']}({', '.join(parts)})"


# -- the recorded observations ---------------------------------------------------------------------

class ReplaySource:
    """Answers the replay proxies' calls from the journal, checking each against the record.

    Args:
        journal: the journal.
        exact: tick by tick (True) or one stream of calls (what-if).
        tolerance: how far a replayed float may be from the recorded one (see :mod:`executive.journal.tolerance`).
    """

    def __init__(self, journal: Journal, exact: bool = True, tolerance: Tolerance = DEFAULT) -> None:
        self.journal = journal
        self.exact = exact
        self.tolerance = tolerance
        self.tick = 0
        self.t: float | None = None
        self.calls: list[dict[str, Any]] = []
        self.index = 0
        self.stopped = False  # after a divergence: answer None, check nothing (the tree is being halted)
        self.failure: BaseException | None = None  # the first Divergence / OffRecord raised
        self.calls_made = 0
        if not exact:
            self.calls = [dict(c, _tick=r["tick"]) for r in journal.ticks for c in r.get("calls", ())]
            if journal.end:
                self.calls += [dict(c, _tick=-1) for c in journal.end.get("calls", ())]

    def begin(self, tick: int, calls: list[dict[str, Any]], t: float | None) -> None:
        """Exact mode: the calls the next tick must make."""
        self.tick = tick
        self.t = t
        if self.exact:
            self.calls = calls
            self.index = 0

    def remaining(self) -> list[dict[str, Any]]:
        return self.calls[self.index:]

    def _diverge(self, node: str, what: str, recorded: str, replayed: str,
                 difference: Difference | None = None) -> Divergence:
        return self.fail(Divergence(self.tick, node, what, recorded, replayed, self.t, difference, self.tolerance))

    def fail(self, failure: Any) -> Any:
        """Stop answering and keep the first failure (an exception while halting must not hide it)."""
        self.stopped = True
        if self.failure is None:
            self.failure = failure
        return failure

    def peek_get(self, target: str, attr: str) -> tuple[bool, Any]:
        """If the next recorded call reads attribute ``target.attr``: consume it and return its value."""
        if self.stopped or self.index >= len(self.calls):
            return False, None
        entry = self.calls[self.index]
        if entry.get("get") and entry["c"] == f"{target}.{attr}":
            self.index += 1
            self.calls_made += 1
            return True, self._result(entry, entry["n"])
        return False, None

    def call(self, node: str, target: str, method: str, args: tuple, kwargs: dict) -> Any:
        """The recorded answer to a call (or its recorded exception, raised again)."""
        if self.stopped:
            return None
        name = f"{target}.{method}"
        encoded_args = [encode_argument(a) for a in args]
        encoded_kwargs = {k: encode_argument(v) for k, v in kwargs.items()}
        made = {"c": name, "a": encoded_args, "k": encoded_kwargs}
        if self.index >= len(self.calls):
            if self.exact:
                raise self._diverge(node, f"call {name}", "no further call in this tick", describe_call(made))
            raise self.fail(OffRecord(self.tick, node, f"tick {self.tick}: {node} asks {describe_call(made)}, "
                                                       "but the journal has no further observations"))
        entry = self.calls[self.index]
        difference = None
        if entry["c"] == name and not entry.get("get"):
            difference = (first_difference(entry.get("a", []), encoded_args, self.tolerance, "args")
                          or first_difference(entry.get("k", {}), encoded_kwargs, self.tolerance, "kwargs"))
            matches = difference is None
        else:
            matches = False
        if self.exact and (not matches or entry["n"] != node):
            what = f"command {name}" if entry["c"] == name else f"call {name}"
            recorded = describe_call(entry) + ("" if entry["n"] == node else f" by {entry['n']}")
            raise self._diverge(node, what, recorded, describe_call(made), difference)
        if not matches:
            raise self.fail(OffRecord(self.tick, node, (
                f"tick {self.tick}: {node} asks {describe_call(made)}, but the journal's next observation is "
                f"{describe_call(entry)} (asked by {entry['n']} at recorded tick {entry['_tick']}): "
                "the edited tree has left the recorded run")))
        self.index += 1
        self.calls_made += 1
        return self._result(entry, node)

    def _result(self, entry: Mapping[str, Any], node: str) -> Any:
        if "e" in entry:
            raise decode_error(entry["e"])
        result = entry.get("r")
        if type(result) is dict and result.get("$") == "proxy":
            return ReplayProxy(result["id"], self, node)
        return decode(result)


class ReplayProxy(_Proxy):
    """Stands in for a recorded backend: attribute reads and calls are answered by a :class:`ReplaySource`."""

    def __init__(self, name: str, source: ReplaySource, node: str) -> None:
        object.__setattr__(self, "_proxy_id", name)
        object.__setattr__(self, "_source", source)
        object.__setattr__(self, "_node", node)

    def __getattr__(self, attr: str) -> Any:
        if attr.startswith("__"):
            raise AttributeError(attr)
        found, value = self._source.peek_get(self._proxy_id, attr)
        if found:
            return value
        source, node, target = self._source, self._node, self._proxy_id

        def method(*args: Any, **kwargs: Any) -> Any:
            return source.call(node, target, attr, args, kwargs)

        return method

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        return self._source.call(self._node, self._proxy_id, "__call__", args, kwargs)

    def __setattr__(self, attr: str, value: Any) -> None:
        pass  # configuration of a backend that is not there

    def __repr__(self) -> str:
        return f"<replay {self._proxy_id} for {self._node}>"


class ReplayClock:
    """The clock of a replay: each tick's recorded time (no ``advance``: the runner does not move it)."""

    def __init__(self, t: float = 0.0) -> None:
        self.t = t

    def now(self) -> float:
        return self.t


# -- the result ----------------------------------------------------------------------------------------

@dataclass
class ReplayResult:
    """How a replay went.

    Attributes:
        identical: every tick matched (exact mode), or the edited tree ran on recorded observations
            only (what-if).
        ticks: ticks replayed.
        divergence: the first difference (exact mode), or the first status difference seen (what-if).
        off_record: what-if only: the message when the edited tree left the recorded run.
        status: the root's status at the end of the replay.
        warnings: changed files, a journal repaired on read, an incomplete journal.
        wall_s: wall time of the replay (ticks only).
        skipped: ticks fast-forwarded (they repeated the previous tick's calls and answers).
    """

    identical: bool
    ticks: int
    status: Status
    divergence: Divergence | None = None
    off_record: str | None = None
    warnings: list[str] = field(default_factory=list)
    wall_s: float = 0.0
    recorded_ticks: int = 0
    skipped: int = 0
    exact: bool = True
    #: what ran in a what-if replay, for the summary
    subject: str = "the edited tree"
    #: task parameters changed from the recorded run's (``--set``): name -> (recorded, replayed)
    changed: dict = field(default_factory=dict)

    def summary(self) -> str:
        """One or a few lines for a person."""
        if self.off_record:
            return f"stopped after {self.ticks} ticks: {self.off_record}"
        if self.divergence is not None and not self.identical:
            return self.divergence.describe()
        if self.exact:
            return f"identical, {self.ticks} ticks"
        text = (f"{self.subject} ran {self.ticks} ticks on the recorded observations only and ended "
                f"{self.status.value} (recorded: {self.recorded_ticks} ticks)")
        if self.divergence is not None:
            text += "; its first status difference with the recording " + self.divergence.describe()
        return text


def check_files(journal: Journal) -> list[str]:
    """Warnings for files whose hash changed (or that are gone) since the journal was recorded."""
    warnings = []
    for name, digest in journal.header.get("files", {}).items():
        path = resolve_path(name)
        if not path.is_file():
            warnings.append(f"{name}: no longer exists (recorded sha256 {digest[:12]})")
        elif file_digest(path) != digest:
            warnings.append(f"{name}: changed since the journal was recorded (sha256 {digest[:12]} -> "
                            f"{file_digest(path)[:12]})")
    code = journal.header.get("code")
    if code and code != code_digest():
        warnings.append("the project's code (executive/, skills/) changed since the journal was recorded")
    return warnings


# -- the engine --------------------------------------------------------------------------------------

def _replay_backends(static: Mapping[str, Any], recorded: list[str], source: ReplaySource, clock: Any,
                     node: str) -> dict[str, Any]:
    out = dict(static)
    out["clock"] = clock
    for name in recorded:
        out[name] = ReplayProxy(name, source, node)
    out.pop("recorder", None)
    return out


class _Checker:
    """Collects what the replayed tree does in a tick (status changes, writes) to compare with the record."""

    def __init__(self, nodes: Mapping[str, py_trees.behaviour.Behaviour]) -> None:
        self.nodes = list(nodes.items())
        self.watch = StatusWatch(nodes)
        self.writes: list[list[Any]] = []

    def on_write(self, path: str, key: str, value: Any) -> None:
        self.writes.append([path, key, encode_opaque(value)])

    def scan(self) -> dict[str, str]:
        return {path: new.value for path, _, new in self.watch.changes()}


def _compare_statuses(tick: int, t: float | None, recorded: Mapping[str, str], replayed: Mapping[str, str],
                      order: list[str]) -> Divergence | None:
    if recorded == replayed:
        return None
    index = {path: i for i, path in enumerate(order)}
    paths = sorted(set(recorded) | set(replayed), key=lambda p: index.get(p, len(index)))
    for path in paths:
        a, b = recorded.get(path), replayed.get(path)
        if a != b:
            return Divergence(tick, path, "status", a or "(unchanged)", b or "(unchanged)", t)
    return None


def _compare_writes(tick: int, t: float | None, recorded: list, replayed: list,
                    tolerance: Tolerance = DEFAULT) -> Divergence | None:
    for k in range(max(len(recorded), len(replayed))):
        a = recorded[k] if k < len(recorded) else None
        b = replayed[k] if k < len(replayed) else None
        difference = None
        if a is not None and b is not None and a[0] == b[0] and a[1] == b[1]:
            difference = first_difference(a[2], b[2], tolerance, "value")
            if difference is None:
                continue
        node = (a or b)[0]
        key = (a or b)[1]
        return Divergence(tick, node, f"blackboard {key}",
                          "(no write)" if a is None else f"{a[0]} wrote {a[1]} = {_short(a[2])}",
                          "(no write)" if b is None else f"{b[0]} wrote {b[1]} = {_short(b[2])}", t,
                          difference, tolerance)
    return None


def replay_tree(journal: Journal, tree: Any, static_backends: Mapping[str, Any] | None = None, *,
                exact: bool = True, fast_forward: bool = True, max_extra_ticks: int = 10_000,
                tolerance: Tolerance = DEFAULT) -> ReplayResult:
    """Replay ``journal`` on an already loaded (not set up) tree.

    The blackboard is seeded from the journal's setup writes (node path ``""``) unless a value was not
    plain data; those keys must be seeded by the caller (e.g. with the job's own seeding).

    Args:
        journal: the journal read back.
        tree: an :class:`executive.trees.loader.Tree` (``root`` and ``nodes``).
        static_backends: the backends that are not recorded (calibration, task_table, safety...).
        exact: compare tick by tick (the journal's tree) or run what-if (an edited tree).
        fast_forward: exact mode: do not re-execute a tick whose record repeats the previous tick's
            calls and results exactly (none raising) with no status change and no write: the tree
            is waiting on a motion. Sound when nodes decide from their inputs (observations, clock,
            blackboard), not from how often they were ticked; False re-executes every tick.
        max_extra_ticks: what-if: ticks allowed after the journal's last one while the tree still runs
            without asking for observations.
        tolerance: how far replayed floats (command arguments, blackboard values) may be from the
            recorded ones; :meth:`Tolerance.exact` compares bits. Statuses, strings and structure
            always compare exactly.
    """
    header = journal.header
    recorded = list(header.get("recorded", ()))
    source = ReplaySource(journal, exact=exact, tolerance=tolerance)
    static = dict(static_backends or {})
    period = float(header["tick_period_s"])
    records = [r for r in journal.ticks if r["tick"] > 0]
    setup = next((r for r in journal.ticks if r["tick"] == 0), {"tick": 0})
    if exact:
        clock: Any = ReplayClock(setup.get("t") or 0.0)
    else:
        clock = _WhatIfClock(setup.get("t") or 0.0)
    checker = _Checker(tree.nodes)
    py_trees.blackboard.Blackboard.storage.clear()  # a job starts on an empty blackboard
    if any("between" in r for r in records):
        warnings_between = ("the journal holds calls made between ticks (a halt by the job); "
                            "replay does not re-execute them")
    else:
        warnings_between = None
    for path, key, value in setup.get("writes", ()):
        if path == "":
            decoded = decode(value)
            if not isinstance(decoded, Opaque):
                py_trees.blackboard.Blackboard.set(key, decoded)
    order = list(tree.nodes)
    # Setup: each node with its own proxies, tick 0's calls expected. Calls by node "" are the job's own
    # before the first tick (the operator's go-ahead on a real cell): journaled, not re-executed.
    source.begin(0, [c for c in setup.get("calls", ()) if c.get("n") != ""], setup.get("t"))
    result = ReplayResult(identical=True, ticks=0, status=tree.root.status, recorded_ticks=len(records), exact=exact)
    if warnings_between:
        result.warnings.append(warnings_between)
    started = time.perf_counter()
    try:
        for node in tree.root.iterate():
            path = getattr(node, "path", node.name)
            backends = _replay_backends(static, recorded, source, clock, path)
            backends["recorder"] = checker
            node.setup(**backends)
        if exact:
            _finish_tick(source, checker, setup, order, setup_only=True)
        runner = Runner(tree.root, clock, period)
        if exact:
            _run_exact(journal, records, runner, source, checker, clock, order, result, fast_forward)
        else:
            _run_what_if(journal, records, runner, source, checker, clock, order, result, max_extra_ticks)
    except (Divergence, OffRecord, Exception) as failure:
        failure = source.failure or failure
        result.identical = False
        if isinstance(failure, Divergence):
            result.divergence = failure
        elif isinstance(failure, OffRecord):
            result.off_record = failure.message
        else:
            raise
    result.wall_s = time.perf_counter() - started
    result.status = tree.root.status
    return result


class _WhatIfClock:
    """What-if replay: a simulated clock (ticks move it by the period), since ticks no longer line up."""

    def __init__(self, t: float) -> None:
        self.t = t

    def now(self) -> float:
        return self.t

    def advance(self, dt: float) -> None:
        self.t += dt


def _finish_tick(source: ReplaySource, checker: _Checker, record: Mapping[str, Any], order: list[str],
                 setup_only: bool = False) -> None:
    tick, t = record["tick"], record.get("t")
    left = source.remaining()
    if left:
        entry = left[0]
        raise Divergence(tick, entry["n"], f"call {entry['c']}", describe_call(entry), "(not made)", t)
    writes = checker.writes
    checker.writes = []
    if setup_only:
        writes_recorded = [w for w in record.get("writes", ()) if w[0] != ""]
    else:
        writes_recorded = list(record.get("writes", ()))
    divergence = _compare_writes(tick, t, writes_recorded, writes, source.tolerance)
    if divergence is None and not setup_only:
        divergence = _compare_statuses(tick, t, record.get("status", {}), checker.scan(), order)
    if divergence is not None:
        source.stopped = True
        raise divergence


def _run_exact(journal: Journal, records: list, runner: Runner, source: ReplaySource, checker: _Checker,
               clock: ReplayClock, order: list[str], result: ReplayResult, fast_forward: bool) -> None:
    previous: list | None = None
    repeatable = False  # the previous tick's calls all returned (none raised)
    for record in records:
        # A repeat holds exactly tick, t and the same calls as the tick before: nothing else happened.
        if fast_forward and repeatable and len(record) == 3 and record.get("calls") == previous:
            result.ticks += 1
            result.skipped += 1
            continue
        tick, t = record["tick"], record.get("t")
        previous = record.get("calls")
        repeatable = bool(previous) and all("e" not in c for c in previous)
        clock.t = t
        source.begin(tick, list(record.get("calls", ())), t)
        recorded_error = record.get("error")
        try:
            runner.tick()
        except Exception as error:
            if source.failure is not None:
                raise source.failure from None
            if recorded_error is None or not _same_error(recorded_error, error):
                raise source.fail(Divergence(tick, "", "exception", _error_text(recorded_error),
                                             f"{type(error).__name__}: {error}", t)) from None
        else:
            if recorded_error is not None:
                raise source.fail(Divergence(tick, "", "exception", _error_text(recorded_error), "(none)", t))
        result.ticks += 1
        _finish_tick(source, checker, record, order)
    end = journal.end
    if end is None:
        result.warnings.append(f"the journal has no end record (the run was killed or crashed after "
                               f"{len(records)} ticks); replayed the ticks it has")
        return
    if end.get("halt") is not None:
        halted = end.get("halt_record", {})
        source.begin(-1, list(halted.get("calls", ())), clock.t)
        runner.halt(end["halt"])
        _finish_tick(source, checker, {"tick": -1, "t": None, "status": halted.get("status", {}),
                                       "writes": halted.get("writes", [])}, order)
    if "status" in end and end["status"] != runner.root.status.value:
        raise Divergence(-1, order[0] if order else "", "final status", end["status"], runner.root.status.value)


def _error_text(recorded: Mapping[str, Any] | None) -> str:
    if recorded is None:
        return "(none)"
    return f"{recorded.get('type', '?').split(':')[-1]}: {recorded.get('msg', '')}"


def _same_error(recorded: Mapping[str, Any], error: BaseException) -> bool:
    """Whether a raised exception is the one a tick record holds (type name and message)."""
    if isinstance(error, RecordedError):
        return recorded.get("type") == error.type_name and recorded.get("msg") == error.message
    return _error_text(recorded) == f"{type(error).__qualname__}: {error}"


def _run_what_if(journal: Journal, records: list, runner: Runner, source: ReplaySource, checker: _Checker,
                 clock: _WhatIfClock, order: list[str], result: ReplayResult, max_extra_ticks: int) -> None:
    recorded_status = {r["tick"]: r.get("status", {}) for r in records}
    limit = len(records) + max_extra_ticks
    known = set(order)
    while result.ticks < limit:
        tick = result.ticks + 1
        source.begin(tick, [], clock.now())
        status = runner.tick()
        result.ticks += 1
        changes = checker.scan()
        checker.writes = []
        if result.divergence is None:
            expected = {p: s for p, s in recorded_status.get(tick, {}).items() if p in known}
            divergence = _compare_statuses(tick, clock.now(), expected, changes, order)
            if divergence is not None:
                result.divergence = divergence
        if status != Status.RUNNING:
            break
    else:
        result.off_record = f"the edited tree is still running {max_extra_ticks} ticks after the journal's last"
        result.identical = False


# -- from a journal file -------------------------------------------------------------------------------


