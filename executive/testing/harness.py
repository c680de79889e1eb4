"""Test support: scripted fake leaves, a registry of fakes named like the job's leaves, and the
tick-by-tick test API (:class:`Harness`).

``fake_leaf`` makes a Leaf class that plays a status script (one status per tick, the last one
repeating), writes every Write port when it succeeds, and records its terminate() calls, so
tests can tick a tree and assert on every node without a robot.

:class:`Harness` loads a tree or a task with fakes, stand-ins or the simulated cell and ticks it one
tick at a time on a clock the test controls::

    h = Harness.from_task("tasks/line3.yaml", only=["020812"])
    h.tick_until("job/station[020812]/align_or_record_failure/align/to_start", Status.SUCCESS, max_ticks=2000)
    h.expect("job/station[020812]", Status.RUNNING)
    h.expect_called("arm.move_linear")
    h.expect_blackboard("station/020812/waypoints")
"""

from __future__ import annotations

import textwrap
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import py_trees
from py_trees.common import Status

from executive.trees.declarations import Param, Read, Write
from executive.trees.leaf import Leaf
from executive.trees.problems import suggest
from executive.journal.recording import MemoryWriter
from executive.trees.registry import Registry
from executive.trees.runner import Runner
from executive.trees.loader import Tree, load_tree, loads_tree
from skills.clock import SimClock


__all__ = [
    "ExpectationFailed",
    "Harness",
    "TOY_TREE",
    "TestClock",
    "ToyArm",
    "ToyMotion",
    "ToyVision",
    "fake_leaf",
    "job_fakes",
    "toy_backends",
    "toy_registry",
]

def fake_leaf(params: Iterable[Param] = (), ports: Iterable[Read | Write] = (),
              script: Iterable[Status] = (Status.SUCCESS,), values: Mapping[str, Any] | None = None,
              name: str = "Fake") -> type[Leaf]:
    """A Leaf class with these declarations that returns ``script`` tick by tick.

    Args:
        values: what each Write port receives on success (default True).
    """
    script = tuple(script)
    values = dict(values or {})

    class Fake(Leaf):
        PARAMS = tuple(params)
        PORTS = tuple(ports)

        def __init__(self, *args: Any, **kwargs: Any) -> None:
            super().__init__(*args, **kwargs)
            self.ticks = 0
            self.initialised = 0
            self.terminated: list[Status] = []

        def initialise(self) -> None:
            self.initialised += 1

        def update(self) -> Status:
            status = script[min(self.ticks, len(script) - 1)]
            self.ticks += 1
            if status == Status.SUCCESS:
                for decl in self.PORTS:
                    if isinstance(decl, Write):
                        self.write(decl.port, values.get(decl.port, True))
            return status

        def terminate(self, new_status: Status) -> None:
            self.terminated.append(new_status)

    Fake.__name__ = Fake.__qualname__ = name
    return Fake


def job_fakes(registry: Registry | None = None, scripts: Mapping[str, Iterable[Status]] | None = None) -> Registry:
    """A registry with succeeding fakes named like the job's leaves (ports as in tests/data/trees)."""
    registry = registry or Registry()
    scripts = dict(scripts or {})
    declarations: dict[str, tuple[tuple[Param, ...], tuple[Read | Write, ...]]] = {
        "search_start_poses": ((), (Write("start_poses", "start_poses", "code -> start pose"),)),
        "move_to_start_pose": ((Param("code", str, description="the station's code"),),
                               (Read("start_poses", "start_poses"), Write("waypoints", "waypoints"))),
        "global_coarse_move": ((), (Write("waypoints", "waypoints"),)),
        "local_fine_servo": ((Param("theta_deg", float, 0.1, "deg", "rotation threshold"),
                              Param("L_mm", float, 0.2, "mm", "translation threshold")),
                             (Read("waypoints", "waypoints"), Write("aligned", "aligned"))),
        "retreat_to_waypoint": ((), (Read("waypoints", "waypoints"),)),
        "next_station": ((), ()),
    }
    for skill, (params, ports) in declarations.items():
        cls = fake_leaf(params, ports, scripts.get(skill, (Status.SUCCESS,)), name=f"Fake_{skill}")
        registry.add(skill, cls)
    return registry


# -- the tick-by-tick test API ---------------------------------------------------------------------

_NO_DEFAULT: Any = object()


class ExpectationFailed(AssertionError):
    """An ``expect...`` helper of :class:`Harness` failed; the message says what, when and why."""


class TestClock(SimClock):
    """A simulated clock a test moves itself: ``advance(dt)`` and ``set(t)`` (the harness's runner also
    advances it one period per tick unless ``auto_advance=False``)."""

    __test__ = False  # not a pytest test class

    def set(self, t: float) -> None:
        """Jump to time ``t`` (forwards or backwards)."""
        self._now = float(t)


class _NowOnly:
    """A view of a clock without ``advance``, so the runner leaves the time to the test."""

    def __init__(self, clock: Any) -> None:
        self._clock = clock

    def now(self) -> float:
        return self._clock.now()


class Harness:
    """Tick a tree one tick at a time and look inside: statuses by path, the blackboard, backend calls.

    Build one with :meth:`from_tree` (a tree file or YAML text, fakes or stand-ins) or :meth:`from_task`
    (a task, on the simulated cell or stand-ins). Every backend call is journaled in memory, so a test
    can assert on the commands the tree sent (:meth:`calls`).

    Args:
        tree: a loaded :class:`~executive.trees.loader.Tree` (not set up yet).
        backends: what every node's ``setup()`` receives; ``clock`` defaults to :attr:`clock`.
        clock: default a new :class:`TestClock` (or the ``clock`` backend when one is given).
        tick_period_s: the runner's period.
        auto_advance: the runner advances the clock by one period after each tick; False leaves
            the time to the test (:meth:`advance`).
        blackboard: keys to write before the first tick.
        faults: an :class:`executive.faults.FaultPlan` (or faults YAML file) to inject.
        cell: the simulated cell, when the backends are one (faults flip its switches).

    Attributes:
        tree, runner, clock, backends, recording: the parts, for anything the helpers do not cover.
        history: every status change as ``(tick, path, old, new)``.
    """

    def __init__(self, tree: Tree, backends: Mapping[str, Any] | None = None, *, clock: Any = None,
                 tick_period_s: float = 0.02, auto_advance: bool = True,
                 blackboard: Mapping[str, Any] | None = None, faults: Any = None, cell: Any = None) -> None:
        from executive.faults import FaultPlan, load_faults
        from executive.journal.recording import Recording

        backends = dict(backends or {})
        self.clock = clock or backends.get("clock") or TestClock()
        backends["clock"] = self.clock
        self.tree = tree
        self.cell = cell
        plan = None
        if faults is not None:
            plan = faults if isinstance(faults, FaultPlan) else load_faults(faults)
            if cell is None:
                backends = plan.wrap(backends)
        self.backends = backends
        self.history: list[tuple[int, str, Status, Status]] = []
        py_trees.blackboard.Blackboard.storage.clear()  # as a job starts: an empty blackboard
        self.recording = Recording(MemoryWriter(), tree.nodes)
        self.recording.listeners.append(lambda tick, path, old, new: self.history.append((tick, path, old, new)))
        for key, value in (blackboard or {}).items():
            self.recording.seed_blackboard(key, value)
        self.recording.setup_tree(tree.root, **backends)
        self.runner = Runner(tree.root, self.clock if auto_advance else _NowOnly(self.clock), tick_period_s)
        self.recording.attach(self.runner)
        self._tick_time: float | None = None
        self.runner.post_tick.append(self._note_time)
        self.faults = plan
        if plan is not None:
            plan.attach(self.runner, tree, backends=backends, cell=cell, recording=self.recording)

    def _note_time(self, runner: Any) -> None:
        self._tick_time = self.clock.now()  # post-tick hooks run before the clock advances

    def when(self) -> str:
        """``after tick 12 (t = 0.220 s)``: where the run is, for messages."""
        if self._tick_time is None:
            return f"before the first tick (t = {self.clock.now():.3f} s)"
        return f"after tick {self.ticks} (t = {self._tick_time:.3f} s)"

    # -- building --------------------------------------------------------------------------------

    @classmethod
    def from_tree(cls, tree: Tree | str | Path, *, registry: Registry | None = None,
                  parameters: Mapping[str, Any] | None = None, context: Mapping[str, Any] | None = None,
                  seeded_keys: Iterable[str] = (), stand_ins: Any = False, base_dir: str | Path = ".",
                  **options: Any) -> Harness:
        """A harness for a tree: a loaded Tree, a tree file, or YAML text (subtrees from ``base_dir``).

        Other keyword arguments go to :class:`Harness` (``backends``, ``clock``, ``blackboard``...).
        """
        if not isinstance(tree, Tree):
            seeded = [*seeded_keys, *(options.get("blackboard") or {})]
            common = dict(registry=registry, parameters=parameters, context=context, seeded_keys=seeded,
                          stand_ins=stand_ins)
            if isinstance(tree, str) and "\n" in tree:
                tree = loads_tree(textwrap.dedent(tree), base_dir=base_dir, **common)
            else:
                tree = load_tree(tree, **common)
        return cls(tree, **options)

    @classmethod
    def from_task(cls, task: Any, *, backends: str | Mapping[str, Any] = "sim", seed: int | None = None,
                  only: Iterable[str] = (), stand_ins: Any = False, **options: Any) -> Harness:
        """A harness for a task file: its tree, calibration and task table, on the simulated cell.

        Args:
            backends: ``"sim"`` the task's simulated cell (the job's own backends); ``"none"`` only the
                static ones (calibration, task table, safety) for trees of stand-ins; or a mapping
                added to the static ones.
            seed: the cell's seed (default the task's).
            only: run only these stations (``run-tree --only``).
            stand_ins: replace registered leaves by stand-ins (see ``load_tree``).
        """
        from executive.trees.prepare import prepare
        from executive.trees.registry import load_plugins
        from executive.run.replay import JobAdapter
        from executive.trees.task import load_task

        load_plugins()
        if not hasattr(task, "tree"):
            task = load_task(task)
        adapter = JobAdapter()
        job = _job()
        hooks = job.only_stations(list(only)) if only and job is not None else None
        prepared = prepare(task, hooks, stand_ins=stand_ins)
        static = adapter.static_backends(prepared, {})
        options.setdefault("tick_period_s", task.tick_period_s)
        options.setdefault("blackboard", dict(task.blackboard))
        if backends == "sim":
            if job is None:
                msg = "Harness.from_task(backends='sim'): no executive.run.job to build the simulated cell"
                raise ValueError(msg)
            built = job.build_backends(prepared, seed if seed is not None else (task.cell.seed or 0))
            harness = cls(prepared.tree, built.values, cell=built.cell, **options)
        elif backends == "none":
            harness = cls(prepared.tree, static, **options)
        elif isinstance(backends, Mapping):
            harness = cls(prepared.tree, {**static, **backends}, **options)
        else:
            msg = f"Harness.from_task: expected backends 'sim', 'none' or a mapping, found {backends!r}"
            raise ValueError(msg)
        harness.prepared = prepared
        return harness

    prepared: Any = None

    # -- ticking ---------------------------------------------------------------------------------

    @property
    def ticks(self) -> int:
        """Ticks done so far."""
        return self.runner.tick_count

    @property
    def root_status(self) -> Status:
        return self.tree.root.status

    def tick(self, count: int = 1) -> Status:
        """Tick ``count`` times (fewer if the root finishes); returns the root's status."""
        for _ in range(count):
            self.runner.tick()
            if self.tree.root.status != Status.RUNNING:
                break
        return self.tree.root.status

    def run(self, max_ticks: int = 100_000) -> Status:
        """Tick until the root is no longer RUNNING (at most ``max_ticks``)."""
        return self.runner.run(max_ticks=max_ticks)

    def tick_until(self, path: str, status: Status, max_ticks: int = 1000) -> int:
        """Tick until the node at ``path`` (or the one a glob matches) has ``status``.

        Returns:
            how many ticks it took (0 when it already had it).

        Raises:
            ExpectationFailed: not within ``max_ticks``, or the root finished first.
        """
        path = self.path(path)
        node = self.tree.nodes[path]
        for done in range(max_ticks + 1):
            if node.status == status:
                return done
            if done == max_ticks:
                break
            if done > 0 and self.tree.root.status != Status.RUNNING:
                raise ExpectationFailed(self._explain(
                    path, f"the tree finished ({self.tree.root.status.value}) before {path} became {status.value}"))
            self.runner.tick()
        raise ExpectationFailed(self._explain(path, f"{path} did not become {status.value} within {max_ticks} ticks"))

    def advance(self, seconds: float) -> None:
        """Move the clock on (the test's own time step)."""
        self.clock.advance(seconds)

    # -- looking -----------------------------------------------------------------------------------

    def path(self, path: str) -> str:
        """The full path for ``path``: itself, or the one node a glob matches (``*/fine_servo``; only
        ``*`` is special).

        Raises:
            KeyError: no node (the closest path is named) or, for a glob, several.
        """
        if path in self.tree.nodes or "*" not in path:
            self.tree.find(path)
            return path
        from executive.faults import path_pattern

        pattern = path_pattern(path)
        matched = [p for p in self.tree.nodes if pattern.fullmatch(p)]
        if len(matched) != 1:
            shown = ", ".join(matched[:4]) + (", ..." if len(matched) > 4 else "")
            msg = f"{path!r} matches {len(matched)} nodes{': ' + shown if matched else ''}; expected exactly one"
            raise KeyError(msg)
        return matched[0]

    def node(self, path: str) -> py_trees.behaviour.Behaviour:
        """The node at ``path`` or the one a glob matches (KeyError naming the closest path when none)."""
        return self.tree.nodes[self.path(path)]

    def status(self, path: str) -> Status:
        """The status of the node at ``path`` (or the one a glob matches)."""
        return self.node(path).status

    def blackboard(self, key: str, default: Any = _NO_DEFAULT) -> Any:
        """The value at ``key`` (``station/A/aligned`` or ``/station/A/aligned``).

        Raises:
            KeyError: the key is not written and no default was given (the closest key is named).
        """
        storage = py_trees.blackboard.Blackboard.storage
        absolute = "/" + key.strip("/")
        if absolute in storage:
            return storage[absolute]
        if default is not _NO_DEFAULT:
            return default
        close = suggest(absolute, storage)
        hint = f"; did you mean {close.lstrip('/')!r}?" if close else ""
        msg = f"blackboard key {key!r} is not written (tick {self.ticks}){hint}"
        raise KeyError(msg)

    def calls(self, call: str | None = None, node: str | None = None) -> list[dict[str, Any]]:
        """The backend calls so far, as journal entries with their ``tick``, oldest first.

        Args:
            call: keep calls named like this: ``arm.move_linear``, ``vision.locate``; a backend
                (``arm``: its calls and its motion handles'); or one returned object (``arm:1``).
            node: keep calls made by the node at this path.
        """
        records = [*self.recording.writer.records]
        if self.recording._open:  # the tick in flight (an exception stopped it)
            records.append(self.recording.record)
        out = []
        for record in records:
            if "tick" not in record:
                continue
            for entry in record.get("calls", ()):
                name = entry["c"]
                target = name.split(".")[0]
                if call is not None and call not in (name, target, target.split(":")[0]):
                    continue
                if node is not None and entry["n"] != node:
                    continue
                out.append({**entry, "tick": record["tick"]})
        return out

    def changes(self, path: str) -> list[tuple[int, Status, Status]]:
        """Every status change of the node at ``path`` as ``(tick, old, new)``."""
        path = self.path(path)
        return [(tick, old, new) for tick, p, old, new in self.history if p == path]

    # -- expectations --------------------------------------------------------------------------------

    def expect(self, path: str, status: Status) -> None:
        """Fail with a readable message unless the node at ``path`` (or glob) has ``status`` now."""
        path = self.path(path)
        found = self.tree.nodes[path].status
        if found != status:
            raise ExpectationFailed(self._explain(path, f"{path} is {found.value}, expected {status.value}"))

    def expect_blackboard(self, key: str, value: Any = _NO_DEFAULT, *, tolerance: float | None = None) -> None:
        """Fail unless ``key`` is written (and equals ``value``; numbers and arrays within ``tolerance``)."""
        try:
            found = self.blackboard(key)
        except KeyError as error:
            raise ExpectationFailed(f"{self.when()}: {error.args[0]}") from None
        if value is _NO_DEFAULT:
            return
        if tolerance is not None:
            good = bool(np.all(np.abs(np.asarray(found, float) - np.asarray(value, float)) <= tolerance))
        else:
            try:
                good = bool(np.all(found == value)) if isinstance(found, np.ndarray) or isinstance(value, np.ndarray) \
                    else found == value
            except (TypeError, ValueError):
                good = False
        if not good:
            writers = [w for w in self._writers(key)]
            who = f"; last written by {writers[-1][1]} at tick {writers[-1][0]}" if writers else ""
            within = f" within {tolerance:g}" if tolerance is not None else ""
            raise ExpectationFailed(f"{self.when()}: blackboard {key} is "
                                    f"{_short(found)}, expected {_short(value)}{within}{who}")

    def expect_called(self, call: str, times: int | None = None, *, node: str | None = None) -> list[dict[str, Any]]:
        """Fail unless ``call`` (``arm.move_linear``, ``vision.locate``...) was made (exactly ``times`` times).

        Returns:
            the matching calls (journal entries with ``tick``, ``a`` arguments and ``r`` result).
        """
        found = self.calls(call, node)
        if (times is None and not found) or (times is not None and len(found) != times):
            made = sorted({entry["c"] for entry in self.calls()})
            by = f" by {node}" if node else ""
            want = "at least once" if times is None else f"{times} times"
            raise ExpectationFailed(f"{self.when()}: expected {call}{by} {want}, found {len(found)}; "
                                    f"calls made: {', '.join(made) or 'none'}")
        return found

    def _writers(self, key: str) -> list[tuple[int, str]]:
        absolute = "/" + key.strip("/")
        records = [*self.recording.writer.records, self.recording.record]
        return [(r.get("tick", -1), path) for r in records if "tick" in r
                for path, k, _ in r.get("writes", ()) if k == absolute]

    def _explain(self, path: str, headline: str) -> str:
        """The failure headline, then what a person needs to see why: history, feedback, the parents."""
        lines = [f"{self.when()}: {headline}"]
        node = self.tree.nodes[path]
        changes = self.changes(path)
        if changes:
            shown = ", ".join(f"tick {t} {old.value} -> {new.value}" for t, old, new in changes[-6:])
            lines.append(f"  its history: {shown}")
        else:
            lines.append("  its history: never ticked")
        if node.feedback_message:
            lines.append(f"  its feedback: {node.feedback_message}")
        parts = path.split("/")
        chain = []
        for k in range(1, len(parts)):
            parent = "/".join(parts[:k])
            if parent in self.tree.nodes:
                chain.append(f"{parts[k - 1]} {self.tree.nodes[parent].status.value}")
        if chain:
            lines.append("  above it: " + " > ".join(chain))
        recent = [(t, p, new) for t, p, _, new in self.history[-5:]]
        if recent:
            lines.append("  last changes: " + "; ".join(f"tick {t} {p} {s.value}" for t, p, s in recent))
        return "\n".join(lines)


def _short(value: Any, limit: int = 120) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _job() -> Any:
    import importlib
    import importlib.util

    if importlib.util.find_spec("executive.run.job") is None:
        return None
    return importlib.import_module("executive.run.job")


# -- stand-in backends and a toy job ---------------------------------------------------------------

class ToyMotion:
    """A :class:`~skills.robot.arm.MotionHandle` of :class:`ToyArm`."""

    def __init__(self, arm: ToyArm, start: np.ndarray, target: np.ndarray, t0: float, duration: float) -> None:
        self.arm = arm
        self.start = start
        self.target = target
        self.t0 = t0
        self.t1 = t0 + duration
        self.status: Any = None
        self.message = ""

    def pose(self, t: float) -> np.ndarray:
        s = 1.0 if self.t1 <= self.t0 else min(1.0, max(0.0, (t - self.t0) / (self.t1 - self.t0)))
        pose = (self.target if s >= 1.0 else self.start).copy()
        pose[:3, 3] = self.start[:3, 3] + s * (self.target[:3, 3] - self.start[:3, 3])
        return pose

    def done(self) -> bool:
        return self.status is not None or self.arm.clock.now() >= self.t1

    def cancel(self) -> None:
        if not self.done():
            self.target = self.pose(self.arm.clock.now())
            self.t1 = self.arm.clock.now()
            self.status, self.message = "cancelled", "cancelled"

    def result(self) -> Any:
        from skills.robot.arm import MotionResult, MotionStatus

        if not self.done():
            msg = "ToyMotion.result: the move is still under way; poll done() first"
            raise RuntimeError(msg)
        status = MotionStatus(self.status) if self.status else MotionStatus.REACHED
        return MotionResult(status, self.target.copy(), self.message)


class ToyArm:
    """A stand-in arm: straight moves of the flange position at the commanded speed on the injected
    clock (the orientation switches at the end), no kinematics, never unreachable."""

    def __init__(self, clock: Any, F2B: np.ndarray | None = None) -> None:
        self.clock = clock
        self._pose = np.eye(4) if F2B is None else np.array(F2B, float)
        self._move: ToyMotion | None = None
        self.moves = 0

    def move_linear(self, F2B_target: np.ndarray, speed_mm_s: float, acc_mm_s2: float, then=()) -> ToyMotion:
        """A straight move (no kinematics: ``then``, the approach that follows, is always possible)."""
        if self.is_moving():
            msg = "ToyArm.move_linear: a move is still under way; wait for done() or cancel() it first"
            raise RuntimeError(msg)
        start = self.F2B()
        target = np.array(F2B_target, float)
        distance = float(np.linalg.norm(target[:3, 3] - start[:3, 3]))
        self._move = ToyMotion(self, start, target, self.clock.now(), distance / float(speed_mm_s))
        self.moves += 1
        return self._move

    def stop(self) -> None:
        if self._move is not None:
            self._move.cancel()

    def F2B(self) -> np.ndarray:
        if self._move is not None:
            self._pose = self._move.pose(self.clock.now())
            if self._move.done():
                self._pose, self._move = self._move.target.copy(), None
        return self._pose.copy()

    def is_moving(self) -> bool:
        self.F2B()
        return self._move is not None


class ToyVision:
    """A stand-in vision service: exact target poses from where the targets are and where the arm is.

    Args:
        arm: gives the flange pose (``F2B()``).
        targets: code -> target pose in the base frame (``M2B``, 4x4).
        cameras: camera name -> camera pose on the flange (``C2F``); default identity for both.
        range_mm: targets farther than this, or behind the camera, are not seen.
    """

    def __init__(self, arm: Any, targets: Mapping[str, np.ndarray], cameras: Mapping[str, np.ndarray] | None = None,
                 range_mm: float = 3000.0, clock: Any = None) -> None:
        self.arm = arm
        self.targets = {code: np.array(M2B, float) for code, M2B in targets.items()}
        self.cameras = {name: np.array(C2F, float) for name, C2F in (cameras or {"global": np.eye(4),
                                                                                 "local": np.eye(4)}).items()}
        self.range_mm = range_mm
        self.clock = clock or getattr(arm, "clock", None)
        self.frames = 0

    def _visible(self, camera: str) -> dict[str, np.ndarray]:
        if camera not in self.cameras:
            msg = f"ToyVision: no camera {camera!r}; cameras are {sorted(self.cameras)}"
            raise KeyError(msg)
        self.frames += 1
        B2C = np.linalg.inv(self.arm.F2B() @ self.cameras[camera])
        seen = {}
        for code, M2B in self.targets.items():
            M2C = B2C @ M2B
            if 0.0 < M2C[2, 3] <= self.range_mm:
                seen[code] = M2C
        return seen

    def locate(self, camera: str, code: str, dots_mm: Any = None, dot_diameter_mm: float = 5.0, M2C_expected: Any = None,
               taught_px: Any = None, M2C_taught: Any = None) -> Any:
        from skills.vision.service import TargetObservation

        seen = self._visible(camera)
        now = self.clock.now() if self.clock is not None else 0.0
        others = tuple(c for c in seen if c != code)
        if code not in seen:
            return TargetObservation(camera, now, f"toy{self.frames}", code, False, others=others)
        M2C = seen[code]
        return TargetObservation(camera, now, f"toy{self.frames}", code, True, M2C, None, 0.0, np.zeros(3), np.zeros(3),
                                 M2C[:2, 3].copy(), others, n_dots_used=8)

    def survey(self, camera: str) -> Any:
        from skills.vision.service import SceneObservation

        seen = self._visible(camera)
        now = self.clock.now() if self.clock is not None else 0.0
        return SceneObservation(camera, now, f"toy{self.frames}", tuple(seen),
                                tuple((float(M[0, 3]), float(M[1, 3])) for M in seen.values()), (0, 0))


def _translation(values: Any) -> np.ndarray:
    pose = np.eye(4)
    pose[:3, 3] = np.asarray(values, float)
    return pose


#: A small tree over the toy leaves (out, look, back), for tests of journals and replay.
TOY_TREE = """
format: tree/1
root:
  sequence: job
  children:
    - toy_move: out
      params: {to_mm: [0, 0, 200], speed_mm_s: 100}
    - toy_look: look
      params: {code: A}
    - toy_move: back
      params: {to_mm: [0, 0, 0], speed_mm_s: 100}
"""


def toy_registry(registry: Registry | None = None) -> Registry:
    """A registry with two leaves that use real backends, for tests of the executive's machinery.

    - ``toy_move`` (``to_mm: [x, y, z]``, ``speed_mm_s``): move the flange there; writes ``moved``
      (the motion's status); fails unless it was reached.
    - ``toy_look`` (``camera``, ``code``): locate the target; writes ``seen`` (its position in the
      camera, mm); fails when it is not found or the camera gives no frame.
    """
    from skills.robot.arm import ArmFault, MotionStatus
    from skills.vision.frames import CameraFault

    registry = registry or Registry()

    class ToyMove(Leaf):
        """Move the flange to ``to_mm`` and wait until the move ends."""

        PARAMS = (Param("to_mm", list, [0.0, 0.0, 0.0], "mm", "where to"),
                  Param("speed_mm_s", float, 100.0, "mm/s", "how fast"))
        PORTS = (Write("moved", "moved", "how the move ended"),)
        BACKENDS = ("arm",)

        def initialise(self) -> None:
            self.handle = None
            self.error = None
            try:
                self.handle = self.backend("arm").move_linear(_translation(self.params["to_mm"]),
                                                              self.params["speed_mm_s"], 500.0)
            except ArmFault as error:
                self.error = str(error)

        def update(self) -> Status:
            if self.handle is None:
                self.feedback_message = f"arm: {self.error}"
                return Status.FAILURE
            if not self.handle.done():
                return Status.RUNNING
            result = self.handle.result()
            self.write("moved", result.status.value)
            self.handle = None
            return Status.SUCCESS if result.status == MotionStatus.REACHED else Status.FAILURE

        def terminate(self, new_status: Status) -> None:
            if getattr(self, "handle", None) is not None and not self.handle.done():
                self.handle.cancel()

    class ToyLook(Leaf):
        """Locate ``code`` with ``camera``; succeed with its position when found."""

        PARAMS = (Param("camera", str, "local", "", "which camera", choices=("global", "local")),
                  Param("code", str, description="the target code"))
        PORTS = (Write("seen", "seen", "the target's position in the camera (mm)"),)
        BACKENDS = ("vision",)

        def update(self) -> Status:
            try:
                observation = self.backend("vision").locate(self.params["camera"], self.params["code"], None, 5.0)
            except CameraFault as error:
                self.feedback_message = str(error)
                return Status.FAILURE
            if not observation.found:
                self.feedback_message = f"{self.params['code']} not found"
                return Status.FAILURE
            self.write("seen", [round(float(v), 6) for v in observation.M2C[:3, 3]])
            return Status.SUCCESS

    registry.add("toy_move", ToyMove)
    registry.add("toy_look", ToyLook)
    return registry


def toy_backends(clock: Any = None, targets: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """A :class:`ToyArm` at the origin and a :class:`ToyVision` with target ``A`` 500 mm ahead (``clock``,
    ``arm``, ``vision``)."""
    clock = clock or TestClock()
    arm = ToyArm(clock)
    targets = targets if targets is not None else {"A": _translation([0.0, 0.0, 500.0])}
    return {"clock": clock, "arm": arm, "vision": ToyVision(arm, targets, clock=clock)}
