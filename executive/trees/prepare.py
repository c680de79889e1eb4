"""From a task to a checked, expanded tree: read the calibration and task table through hooks, take the
``for_each`` lists from the task table, load the tree; every problem of every file in one TreeError.

The executive does not know the calibration or task-table formats; whoever does installs hooks,
e.g. in ``executive/leaves/__init__.py``::

    set_task_hooks(TaskHooks(load_calibration=read_calibration, load_task_table=read_task_table,
                             context=lambda task, table: {"stations": table.stations},
                             seeded_keys=("calibration", "task_table")))

A hook raises :class:`~skills.yamlsource.SourceError` (file:line:column), a TreeError, or a
ValueError/OSError for a bad file. Without hooks the files only need to be readable YAML, and the
task table's top-level lists are the ``for_each`` lists (``stations: [...]`` gives ``stations``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from executive.trees.declarations import Param
from executive.trees.problems import Problem, TreeError, describe, flag
from executive.trees.registry import Registry
from executive.trees.task import Task, load_task
from executive.trees.loader import StandInFactory, Tree, load_tree
from skills import yamlsource
from skills.yamlsource import SourceError, Where


def _yaml(path: Path) -> Any:
    return yamlsource.load(path)


def _default_context(task: Task, table: Any) -> dict[str, Any]:
    if isinstance(table, dict):
        return {key: value for key, value in table.items() if isinstance(value, list)}
    return {}


@dataclass(frozen=True)
class TaskHooks:
    """How a task's side files are read (the executive only knows the task and tree files).

    Attributes:
        load_calibration: path -> calibration object (raise on a bad file).
        load_task_table: path -> task table object (raise on a bad file).
        context: (task, task table or None) -> for_each lists by name.
        seeded_keys: blackboard keys the job writes before the first tick (count as written).
        placeholder_context: task -> for_each lists to check the trees with when the task table is
            unreadable, so that ``--check`` still reports the problems inside the subtrees.
        parameters: task parameters the job itself reads (not through a tree), e.g. the payload sent
            to a real arm: each checked against its declaration when the task gives it.
    """

    load_calibration: Callable[[Path], Any] = _yaml
    load_task_table: Callable[[Path], Any] = _yaml
    context: Callable[[Task, Any], Mapping[str, Any]] = _default_context
    seeded_keys: tuple[str, ...] = ()
    placeholder_context: Callable[[Task], Mapping[str, Any]] | None = None
    parameters: tuple[Param, ...] = ()


_hooks = TaskHooks()


def set_task_hooks(hooks: TaskHooks) -> None:
    """Install the hooks :func:`prepare` (and ``run-tree --check``) use by default."""
    global _hooks
    _hooks = hooks


def get_task_hooks() -> TaskHooks:
    return _hooks


@dataclass
class Prepared:
    """A task with its side files read and its tree loaded (not yet set up: no backends)."""

    task: Task
    calibration: Any
    task_table: Any
    context: Mapping[str, Any]
    tree: Tree


def _read(hook: Callable[[Path], Any], path: Path, what: str, problems: list[Problem]) -> tuple[bool, Any]:
    try:
        return True, hook(path)
    except TreeError as error:
        problems.extend(error.problems)
    except SourceError as error:
        problems.append(Problem(error.where, "", f"bad {what} file", found=error.detail))
    except (ValueError, OSError, KeyError, TypeError) as error:
        problems.append(Problem(Where(str(path), 0, 0), "", f"bad {what} file", found=str(error)))
    return False, None


def check_task_parameters(task: Task, declared: Iterable[Param]) -> list[Problem]:
    """The task's parameters that break their declarations, each where it was written."""
    problems = []
    for param in declared:
        if param.name in task.parameters:
            expected, _ = param.check(task.parameters[param.name])
            if expected:
                where = task.parameter_sources.get(param.name, Where(str(task.path), 0, 0))
                message = f"bad task parameter {param.name!r}"
                if param.out_of_range(task.parameters[param.name]):
                    message, expected = f"task parameter {param.name!r} out of range", param.range_expected()
                problems.append(Problem(where, "", message, expected, describe(task.parameters[param.name])))
    return problems


def prepare(task: Task | str | Path, hooks: TaskHooks | None = None, *, registry: Registry | None = None,
            stand_ins: bool | StandInFactory = False, extra_seeded_keys: Iterable[str] = (),
            unused_parameters_ok: bool = False) -> Prepared:
    """Validate everything a task refers to and load its tree.

    A task parameter that no tree takes and the job does not read is a problem (a typo would otherwise
    be ignored), unless ``unused_parameters_ok`` (a what-if replay against an edited tree).

    Raises:
        TreeError: every problem in the task file, calibration, task table and trees.
    """
    if not isinstance(task, Task):
        task = load_task(task)
    hooks = hooks or _hooks
    problems: list[Problem] = check_task_parameters(task, hooks.parameters)
    calibration = task_table = None
    if task.calibration is not None:
        _, calibration = _read(hooks.load_calibration, task.calibration, "calibration", problems)
    table_ok = True
    if task.task_table is not None:
        table_ok, task_table = _read(hooks.load_task_table, task.task_table, "task table", problems)
    context: Mapping[str, Any] | None = None
    if table_ok:
        try:
            context = dict(hooks.context(task, task_table))
        except TreeError as error:  # a context that knows where its problem is (--only)
            problems.extend(error.problems)
        except (ValueError, KeyError, TypeError, AttributeError) as error:
            where = Where(str(task.task_table or task.path), 0, 0)
            problems.append(Problem(where, "", "cannot take the for_each lists from the task table",
                                    found=str(error)))
    if context is None and hooks.placeholder_context is not None:
        try:
            context = dict(hooks.placeholder_context(task))
        except (ValueError, KeyError, TypeError, AttributeError):
            context = None
    seeded = [*task.blackboard, *hooks.seeded_keys, *extra_seeded_keys]
    tree = None
    try:
        # With a broken task table the context is the hooks' placeholder (or, without one, unknown:
        # for_each then expands to nothing), and everything else in the trees is still checked.
        tree = load_tree(task.tree, registry=registry, parameters=task.parameters, context=context,
                         seeded_keys=seeded, stand_ins=stand_ins, parameter_sources=task.parameter_sources,
                         others_failed=bool(problems), read_by_task=None if unused_parameters_ok else [p.name for p in hooks.parameters])
    except TreeError as error:
        problems.extend(error.problems)
    if problems:
        raise TreeError(problems)
    assert tree is not None and context is not None
    return Prepared(task, calibration, task_table, context, tree)


def only_stations(codes: list[str]) -> TaskHooks:
    """The installed task hooks, with the for_each station list cut down to ``codes`` (all if empty)."""
    hooks = get_task_hooks()
    if not codes:
        return hooks

    def context(task: Task, table: Any) -> dict[str, Any]:
        full = dict(hooks.context(task, table))
        known = [item["code"] for item in full.get("stations", [])]
        unknown = [code for code in codes if code not in known]
        if unknown:
            raise TreeError([Problem(flag("--only", code), "", "station not in the task table",
                                     "one of " + ", ".join(known), repr(code)) for code in unknown])
        full["stations"] = [item for item in full["stations"] if item["code"] in codes]
        return full

    return dataclasses.replace(hooks, context=context)
