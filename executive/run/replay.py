"""Replay a job's journal file: rebuild its task, tree and static backends the way the job built them, and
re-execute it with :func:`executive.journal.replay.replay_tree` (``run-tree --replay JOURNAL``)."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from executive.journal import Journal, decode, read_journal, resolve_path
from executive.journal.replay import ReplayResult, check_files, replay_tree
from executive.journal.tolerance import DEFAULT, Tolerance
from executive.run import job
from executive.trees.prepare import prepare
from executive.trees.problems import plural
from executive.trees.task import load_task, with_overrides


def default_static_backends(prepared: Any) -> dict[str, Any]:
    """The backends a job gives its leaves that are configuration, not observations."""
    return {"calibration": prepared.calibration, "task_table": prepared.task_table,
            "safety": prepared.task.safety}


class JobAdapter:
    """How replay rebuilds what the job built around the tree (the parts a journal does not record): the
    task hooks of ``--only`` and the job's safety envelope (:mod:`executive.run.job`). A job of another
    kind subclasses it."""

    def prepare(self, task: Any, header: Mapping[str, Any], registry: Any = None) -> Any:
        only = (header.get("args") or {}).get("only") or []
        hooks = job.only_stations(list(only)) if only else None
        # A what-if tree may hard-code what the journal's parameters gave: unused ones are no problem here.
        return prepare(task, hooks, registry=registry, extra_seeded_keys=_header_seeded(header),
                       unused_parameters_ok=True)

    def static_backends(self, prepared: Any, header: Mapping[str, Any]) -> dict[str, Any]:
        out = default_static_backends(prepared)
        out["task"] = prepared.task
        out["seed"] = header.get("seed")
        out["safety"] = job.safety_envelope(prepared.task)
        return out


def _header_seeded(header: Mapping[str, Any]) -> list[str]:
    return list(header.get("seeded_keys", ()))


def replay(journal_path: str | Path, *, tree: str | Path | None = None, registry: Any = None,
           adapter: JobAdapter | None = None, fast_forward: bool = True,
           tolerance: Tolerance = DEFAULT, overrides: Sequence[str] = ()) -> ReplayResult:
    """Replay a journal file: rebuild its task's tree (or ``tree``) and re-execute it.

    Args:
        journal_path: the journal.
        tree: an edited tree file for a what-if replay (default: the task's own tree, exact replay).
        overrides: ``NAME=VALUE`` task parameters changed from the recorded run's (``--set``): a
            what-if replay too (the recorded tree, with these parameters).
        registry: leaf kinds (default: the global registry; the caller loads the job's plugins).
        adapter: how the job's tree and static backends are rebuilt (default :class:`JobAdapter`).
        fast_forward, tolerance: see :func:`replay_tree`.

    Raises:
        JournalError: an unreadable journal. TreeError: the task or tree no longer loads.
        OSError: the journal or the task file cannot be read.
    """
    adapter = adapter or JobAdapter()
    journal = read_journal(journal_path)
    warnings = []
    if journal.repaired:
        warnings.append(f"{journal_path}: {journal.repaired}")
    warnings += check_files(journal)
    header = journal.header
    task = load_task(resolve_path(header["task"]))
    if "parameters" in header:  # the run's parameters, --set overrides included
        task = dataclasses.replace(task, parameters=decode(header["parameters"]))
    if tree is not None:
        task = dataclasses.replace(task, tree=Path(tree).resolve())
    recorded = dict(task.parameters)
    if overrides:
        task = with_overrides(task, overrides)  # checked against the trees' declarations by prepare
        if set(task.parameters) - set(recorded):
            # A name the recorded run did not set must be one a tree takes, or the what-if changes nothing.
            prepare(task, registry=registry, extra_seeded_keys=_seeded_keys(journal))
    header = dict(header, seeded_keys=_seeded_keys(journal))
    prepared = adapter.prepare(task, header, registry)
    static = adapter.static_backends(prepared, header)
    exact = tree is None and not overrides
    result = replay_tree(journal, prepared.tree, static, exact=exact, fast_forward=fast_forward,
                         tolerance=tolerance)
    if tree is None and overrides:
        result.subject = "the tree with the changed parameters"
    result.changed = {name: (recorded.get(name), value) for name, value in task.parameters.items()
                      if name not in recorded or recorded[name] != value}
    result.warnings = warnings + result.warnings
    return result


def _seeded_keys(journal: Journal) -> list[str]:
    setup = next((r for r in journal.ticks if r["tick"] == 0), {})
    return [key for path, key, _ in setup.get("writes", ()) if path == ""]


def main(journal_path: str | Path, *, tree: str | Path | None = None, every_tick: bool = False,
         tolerance: Tolerance = DEFAULT, out: Any = None, err: Any = None, overrides: Sequence[str] = ()) -> int:
    """``run-tree --replay JOURNAL [--tree FILE] [--set NAME=VALUE ...] [--every-tick] [--rtol R --atol A |
    --bit-exact]``: print the outcome, return the exit code.

    With ``--set`` the replay is a what-if: the recorded tree with those task parameters changed from
    the recorded run's, on the recorded observations; the output names the changed parameters and the
    first tick where a node's status differs (or where the tree asks for an observation the journal
    does not have).

    Returns:
        0 identical (or, what-if, the edited tree ran on recorded observations only), 1 diverged
        (or left the recorded run), 2 an unreadable journal, a bad --set, or a task or tree that no
        longer loads.
    """
    import sys

    from executive.journal import JournalError
    from executive.trees.problems import TreeError

    out = out or sys.stdout
    err = err or sys.stderr
    what = f"what-if replay of {journal_path} against {tree}" if tree else f"replay of {journal_path}"
    if overrides:
        what = (what if tree else f"what-if replay of {journal_path}") + " with " + ", ".join(
            f"--set {item}" for item in overrides)
    try:
        result = replay(journal_path, tree=tree, fast_forward=not every_tick, tolerance=tolerance,
                        overrides=overrides)
    except TreeError as error:
        count = len(error.problems)
        bad_set = all(problem.where.file.startswith("--set") for problem in error.problems)
        why = "bad --set" if bad_set else "the tree no longer loads"
        print(f"run-tree: {what}: {why} ({count} problem{'s' if count != 1 else ''})", file=err)
        for problem in error.problems:
            print(f"  {problem}", file=err)
        return 2
    except (JournalError, OSError, KeyError) as error:
        print(f"run-tree: {what}: {error}", file=err)
        return 2
    for warning in result.warnings:
        print(f"run-tree: warning: {warning}", file=err)
    if overrides:
        changes = "; ".join(f"{name} {_value(old)} -> {_value(new)}" for name, (old, new) in result.changed.items())
        print(f"run-tree: what-if: the recorded run's observations, {changes or 'no parameter changed'}", file=out)
    if result.identical:
        detail = f"{result.ticks - result.skipped} re-executed, {plural(result.skipped, 'repeated wait')} fast-forwarded; " \
            if result.skipped else ""
        floats = "bit-exact" if tolerance.is_exact else f"floats within {tolerance.describe()}"
        print(f"run-tree: {what}: {result.summary()} ({detail}{floats}; {result.wall_s:.2f} s, "
              f"root {result.status.value})", file=out)
        return 0
    print(f"run-tree: {what}: {result.summary()}", file=out)
    return 1


def _value(value: Any) -> str:
    return "(the tree's default)" if value is None else repr(value)
