"""Record a run: per-node proxies around the backends, blackboard writes and node statuses per tick.

Each node gets its own proxy of every recorded backend (``arm``, ``vision``, ``rng``, ``truth``), so
every call is journaled with the path of the node that made it: method, arguments (the commands) and
the returned value or raised exception (the observations). An object returned that is not plain
data (a motion handle) is wrapped in a proxy of its own, named ``arm:1``, ``arm:2``, ...

How a job uses it::

    writer = JournalWriter(path, make_header(prepared, seed=seed, recorded=RECORDED))
    recording = Recording(writer, tree.nodes)
    recording.seed_blackboard("/task_table", table)        # keys the job writes before tick 1
    recording.setup_tree(tree.root, **backends)            # instead of runner.setup_tree
    runner = Runner(tree.root, clock, task.tick_period_s)
    recording.attach(runner)                               # one line per tick, flushed
    try:
        status = runner.run()
    except Exception as error:
        recording.finish(runner, error=error)
        raise
    recording.finish(runner)                               # the end line; closes the journal

The job's own calls (a report, evaluation against ground truth) should use the raw backends: only the
tree's calls belong in the journal, since replay re-executes the tree alone.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

import py_trees
from py_trees.common import Status

from executive.journal import (
    JournalWriter,
    Unencodable,
    default_journal_path,
    encode,
    encode_opaque,
    make_header,
    carried_state,
    resume_state,
    type_name,
)
from executive.journal.status_watch import StatusWatch

RECORDED = ("arm", "vision", "rng", "truth", "fixture", "operator")
WALL_CLOCK_RECORDED = (*RECORDED, "clock")  # on a wall clock every now() is an observation too


class _Proxy:
    """Marker base of recording and replay proxies (so one can be passed as an argument)."""

    _proxy_id: str


def encode_argument(value: Any) -> Any:
    """Encode a call argument: a proxy by its id, anything else by value (or its type when opaque)."""
    if isinstance(value, _Proxy):
        return {"$": "proxy", "id": value._proxy_id}
    return encode_opaque(value)


class RecordingProxy(_Proxy):
    """Forwards attribute reads and calls to ``target``, telling ``recording`` about each.

    Args:
        target: the real backend (or an object it returned).
        name: the name calls are journaled under (``arm``, ``arm:1``).
        recording: the :class:`Recording`.
        node: the path of the node this proxy was given to.
    """

    def __init__(self, target: Any, name: str, recording: Recording, node: str) -> None:
        set_ = object.__setattr__
        set_(self, "_target", target)
        set_(self, "_proxy_id", name)
        set_(self, "_recording", recording)
        set_(self, "_node", node)

    def __getattr__(self, attr: str) -> Any:
        if attr.startswith("__"):
            raise AttributeError(attr)
        value = getattr(self._target, attr)
        if callable(value):
            method = _RecordedMethod(self, attr, value)
            object.__setattr__(self, attr, method)  # cached: later reads skip __getattr__
            return method
        return self._recording.returned(self._node, f"{self._proxy_id}.{attr}", None, None, value, get=True)

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        # A backend that is a function (``truth(code)``): journaled as ``truth.__call__``.
        return _RecordedMethod(self, "__call__", self._target)(*args, **kwargs)

    def __setattr__(self, attr: str, value: Any) -> None:
        setattr(self._target, attr, value)

    def __repr__(self) -> str:
        return f"<recording {self._proxy_id} for {self._node}: {self._target!r}>"


class _RecordedMethod:
    __slots__ = ("_proxy", "_name", "_method")

    def __init__(self, proxy: RecordingProxy, name: str, method: Callable[..., Any]) -> None:
        self._proxy = proxy
        self._name = name
        self._method = method

    @property
    def __wrapped__(self) -> Callable[..., Any]:
        """The backend's own method (``inspect.signature`` shows its parameters, not ``*args``)."""
        return self._method

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        proxy = self._proxy
        recording = proxy._recording
        call = f"{proxy._proxy_id}.{self._name}"
        # Encode the arguments before the call: the callee may change them in place.
        encoded_args = [encode_argument(a) for a in args]
        encoded_kwargs = {k: encode_argument(v) for k, v in kwargs.items()}
        try:
            result = self._method(*args, **kwargs)
        except Exception as error:
            recording.raised(proxy._node, call, encoded_args, encoded_kwargs, error)
            raise
        return recording.returned(proxy._node, call, encoded_args, encoded_kwargs, result)


class MemoryWriter:
    """A journal writer that keeps the lines in memory (tests, the tick-by-tick API)."""

    def __init__(self, header: Mapping[str, Any] | None = None) -> None:
        self.header = dict(header or {})
        self.records: list[dict[str, Any]] = []
        self.bytes_written = 0

    def write(self, record: Mapping[str, Any]) -> None:
        self.records.append(dict(record))

    def close(self) -> None:
        pass

    @property
    def closed(self) -> bool:
        return False


class Recording:
    """Journal a run: what the tree's nodes asked of the backends, wrote, and how their statuses changed.

    Args:
        writer: a :class:`~executive.journal.JournalWriter` (or :class:`MemoryWriter`).
        nodes: the tree's nodes by stable path (``Tree.nodes``); their status changes are followed by a
            :class:`~executive.journal.status_watch.StatusWatch` (only the nodes a tick touched are looked at).
        recorded: backend names to record (those present in ``setup_tree``'s backends).

    Attributes:
        record: the tick record being filled (tick 0 is the setup before the first tick).
        tick: the tick being recorded.
    """

    def __init__(self, writer: JournalWriter | MemoryWriter, nodes: Mapping[str, py_trees.behaviour.Behaviour],
                 recorded: Iterable[str] = RECORDED) -> None:
        self.writer = writer
        self.nodes = list(nodes.items())
        self.recorded = tuple(recorded)
        self._watch = StatusWatch(nodes)
        self._counters: dict[str, int] = {}
        self.clock: Any = None
        self.tick = 0
        self.record: dict[str, Any] = {"tick": 0}
        self._open = True  # the current record is a tick (or the setup) not yet written
        self._after: dict[str, Any] = {}  # calls and writes between ticks, after the last one
        self._halt: str | None = None
        self._halting: dict[str, Any] | None = None  # what a halt between ticks does
        self._halt_record: dict[str, Any] = {}
        self._nodes_map = dict(nodes)
        self.plan: Any = None  # an executive.faults.FaultPlan armed by attach()
        self.seeded: dict[str, Any] = {}  # keys written before the first tick (a resumed run's carry-over)
        self.finished = False
        self.listeners: list[Callable[[int, str, Status, Status], None]] = []

    # -- setting up ----------------------------------------------------------------------------

    def proxies(self, backends: Mapping[str, Any], node: str) -> dict[str, Any]:
        """``backends`` with each recorded one replaced by a proxy reporting calls as made by ``node``."""
        out = dict(backends)
        for name in self.recorded:
            if out.get(name) is not None:
                out[name] = RecordingProxy(out[name], name, self, node)
        out["recorder"] = self
        return out

    def setup_tree(self, root: py_trees.behaviour.Behaviour, **backends: Any) -> None:
        """Like :func:`executive.trees.runner.setup_tree`, each node with its own proxies and this recorder."""
        self.clock = backends.get("clock", self.clock)
        for node in root.iterate():
            node.setup(**self.proxies(backends, getattr(node, "path", node.name)))

    def seed_blackboard(self, key: str, value: Any) -> None:
        """Write a key before the first tick, as the job seeds it, and journal the write (node path ``""``)."""
        self.seeded[key if key.startswith("/") else "/" + key] = value
        py_trees.blackboard.Blackboard.set(key, value)
        self.on_write("", key if key.startswith("/") else "/" + key, value)

    def attach(self, runner: Any, *, cell: Any = None, backends: Mapping[str, Any] | None = None) -> None:
        """Record every tick of ``runner``: a pre-tick hook opens the tick, a post-tick hook writes it.

        When :attr:`plan` holds faults they are armed too (on the simulated ``cell``, or on
        ``backends`` from ``FaultPlan.wrap``).
        """
        if self.clock is None:
            self.clock = runner.clock
        runner.pre_tick.append(self._pre_tick)
        runner.post_tick.append(self._post_tick)
        halt = runner.halt

        def recorded_halt(reason: str = "halt") -> None:
            if self._open or self.finished:
                halt(reason)
                return
            # Between ticks (Ctrl-C, the job stopping the tree): replay halts the same way.
            self._halt = reason
            self._halting = self._halt_record
            try:
                halt(reason)
            finally:
                self._halting = None
                self._halt_record["status"] = self._scan()

        runner.halt = recorded_halt
        if self.plan is not None:
            from types import SimpleNamespace

            self.plan.attach(runner, SimpleNamespace(nodes=self._nodes_map), backends=backends, cell=cell,
                             recording=self)

    # -- the recorder protocol -----------------------------------------------------------------

    @property
    def path(self) -> Any:
        """The journal file (None for an in-memory journal)."""
        return getattr(self.writer, "path", None)

    def _target(self) -> dict[str, Any]:
        if self.finished:
            return {}  # after the end record (shutdown, the job's own clean-up): not journaled
        if self._halting is not None:
            return self._halting
        return self.record if self._open else self._after

    def on_write(self, path: str, key: str, value: Any) -> None:
        """A blackboard write by the node at ``path``."""
        self._target().setdefault("writes", []).append([path, key, encode_opaque(value)])

    def note(self, text: str) -> None:
        """A line of information in the current tick's record (a fault injected...); replay ignores it."""
        self._target().setdefault("notes", []).append(text)

    def returned(self, node: str, call: str, args: list | None, kwargs: dict | None, result: Any,
                 get: bool = False) -> Any:
        """Journal a call that returned; returns ``result``, wrapped in a proxy when it is not plain data."""
        entry: dict[str, Any] = {"n": node, "c": call}
        if get:
            entry["get"] = 1
        if args:
            entry["a"] = args
        if kwargs:
            entry["k"] = kwargs
        try:
            entry["r"] = encode(result)
        except Unencodable:
            base = call.split(".", 1)[0].split(":", 1)[0]
            count = self._counters[base] = self._counters.get(base, 0) + 1
            name = f"{base}:{count}"
            entry["r"] = {"$": "proxy", "id": name, "type": type_name(type(result))}
            result = RecordingProxy(result, name, self, node)
        self._target().setdefault("calls", []).append(entry)
        return result

    def raised(self, node: str, call: str, args: list, kwargs: dict, error: BaseException) -> None:
        """Journal a call that raised."""
        entry: dict[str, Any] = {"n": node, "c": call}
        if args:
            entry["a"] = args
        if kwargs:
            entry["k"] = kwargs
        entry["e"] = encode(error)
        self._target().setdefault("calls", []).append(entry)

    # -- ticks ---------------------------------------------------------------------------------

    def _scan(self) -> dict[str, str]:
        """Nodes whose status changed since the last scan (path -> status name), in tree order."""
        changed = {}
        for path, old, new in self._watch.changes():
            changed[path] = new.value
            for listener in self.listeners:
                listener(self.tick, path, old, new)
        return changed

    def _write_record(self) -> None:
        record = self.record
        changed = self._scan()
        if changed:
            # Keep the key order of the journal format: tick, t, status, writes, calls, notes.
            ordered = {"tick": record.pop("tick"), "t": record.pop("t", None), "status": changed}
            ordered.update(record)
            record = ordered
        self.writer.write(record)
        self._open = False

    def _pre_tick(self, runner: Any) -> None:
        if self._open:  # the setup record (tick 0)
            self.record["t"] = self.clock.now() if self.clock is not None else None
            self._write_record()
        self.tick = runner.tick_count + 1
        self.record = {"tick": self.tick, "t": self.clock.now()}
        if self._after:
            # Nodes called between ticks (a halt by the job): kept, but not re-executed by replay.
            self.record["between"] = self._after
            self._after = {}
        self._open = True

    def _post_tick(self, runner: Any) -> None:
        self._write_record()

    def finish(self, runner: Any = None, *, error: BaseException | None = None) -> dict[str, Any]:
        """Write the tick in flight (when a tick raised) and the end record, then close the journal.

        Returns:
            the end record.
        """
        if self.finished:
            msg = "Recording.finish: already finished"
            raise RuntimeError(msg)
        if self._open and self.tick > 0:
            if error is not None:
                self.record["error"] = encode_opaque(error)
            self._write_record()
        elif self._open:
            self.record["t"] = self.clock.now() if self.clock is not None else None
            self._write_record()
        end: dict[str, Any] = {"ticks": self.tick}
        if runner is not None:
            end["status"] = runner.root.status.value
        if self._halt is not None:
            end["halt"] = self._halt
            end["halt_record"] = self._halt_record
        if error is not None:
            end["error"] = encode_opaque(error)
        changed = self._scan()
        if changed:
            end["status_changes"] = changed
        end.update(self._after)
        self.writer.write({"end": end})
        self.writer.close()
        self.finished = True
        return end


def start_journal(prepared: Any, *, seed: int | None, path: str | Path | None = None,
                  args: Mapping[str, Any] | None = None, recorded: Iterable[str] = RECORDED,
                  directory: str | Path | None = None, extra_files: Iterable[str | Path] = (),
                  clock: str = "sim", cell: Mapping[str, Any] | None = None) -> Recording:
    """Open a journal for a prepared task (header written) and return its :class:`Recording`.

    Args:
        path: the journal file; default ``runs/<task>-<start time>.jsonl`` under ``directory``.
        args: run options that change what runs (``resume``, ``faults``...), kept in the header.
    """
    task = prepared.task
    header = make_header(prepared, seed=seed, recorded=recorded, clock=clock, args=args, extra_files=extra_files)
    header["parameters"] = encode(dict(task.parameters))
    if cell is not None:
        header["cell"] = dict(cell)
    writer = JournalWriter(path or default_journal_path(task.name, directory=directory), header)
    return Recording(writer, prepared.tree.nodes, recorded)


def seed_resumed(recording: Recording, journal_path: str | Path) -> dict[str, Any]:
    """Seed the blackboard with what a previous run's journal completed (see :func:`resume_state`).

    Returns:
        the keys seeded.
    """
    state = {**carried_state(journal_path), **resume_state(journal_path)}
    for key, value in state.items():
        recording.seed_blackboard(key, value)
    return state


def _cell_header(kind: str, robot: str | None, clock: Any) -> dict[str, Any]:
    """What the cell really was: simulated or a robot cell, the robot's URI, and for a wall clock the
    wall time (s since the epoch) its zero stands for, so that its times can be set beside other logs."""
    out: dict[str, Any] = {"kind": kind, "robot": robot}
    origin = getattr(clock, "origin_epoch_s", None)
    if origin is not None:
        out["wall_clock_origin_epoch_s"] = float(origin)
    return out


def journal_job(prepared: Any, args: Any, seed: int | None, *, directory: str | Path | None = None,
                clock: Any = None) -> Recording:
    """The journal of a ``run-tree`` run, from its options: header written, ``--resume`` seeded.

    ``args`` may hold ``journal`` (the file; default under ``directory``), ``resume`` (a previous
    journal: its completed stations are seeded), ``faults`` (a faults file, armed by
    :meth:`Recording.attach`), ``only``, ``overrides``, ``robot`` and ``realtime`` (kept in the header;
    with a wall clock every ``now()`` is journaled too). ``clock``: the backends' clock, whose epoch a
    wall clock's header records. A robot cell (``cell.kind: robot``) runs on the wall clock.

    Use in a job::

        recording = journal_job(prepared, args, seed)
        recording.setup_tree(root, **backends)          # instead of setup_tree(root, **backends)
        runner = Runner(root, clock, period)
        recording.attach(runner, cell=cell)             # ticks journaled; --faults armed
        ... run; on an exception from a tick: recording.finish(runner, error=error) ...
        ... after any final runner.halt(...): recording.finish(runner) ...
    """
    def option(name: str) -> Any:
        return getattr(args, name, None)

    plan = None
    extra_files: list[Path] = []
    if option("faults") is not None:
        from executive.faults import FaultPlan, load_faults

        plan = option("faults") if isinstance(option("faults"), FaultPlan) else load_faults(option("faults"))
        if plan.source is not None:
            extra_files.append(plan.source)
    catalogue = getattr(prepared.task, "target_catalogue", None)
    if catalogue is not None:  # the measured dots a real cell's teaching reads
        extra_files += sorted(Path(catalogue).glob("*.yaml"))
    cell = prepared.task.cell
    wall = bool(option("robot") or option("realtime") or cell.kind == "robot")
    header_args = {
        "only": list(option("only") or []),
        "overrides": list(option("overrides") or []),
        "resume": None if option("resume") is None else str(option("resume")),
        "faults": None if plan is None else plan.describe(),
        "robot": option("robot"),
        "realtime": bool(option("realtime")),
        "operator": None if option("operator") is None else str(option("operator")),
    }
    recording = start_journal(prepared, seed=seed, path=option("journal"), args=header_args, directory=directory,
                              extra_files=extra_files, clock="wall" if wall else "sim",
                              recorded=WALL_CLOCK_RECORDED if wall else RECORDED,
                              cell=_cell_header(cell.kind, option("robot") or cell.robot, clock))
    recording.plan = plan
    if option("resume") is not None:
        seed_resumed(recording, option("resume"))
    return recording


