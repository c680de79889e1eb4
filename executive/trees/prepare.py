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
import hashlib
import importlib
import importlib.util
import re
import sys
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

from executive.trees.declarations import Param
from executive.trees.problems import Problem, TreeError, describe, flag
from executive.trees.registry import REGISTRY, Registry, import_error_text
from executive.trees.task import LeafModule, Task, load_task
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


def _display(path: Path) -> str:
    """A file name for messages: relative to the working directory when below it."""
    try:
        return str(path.relative_to(Path.cwd()))
    except ValueError:
        return str(path)


def _import_leaf_module(source: LeafModule, task_directory: Path) -> ModuleType:
    """The module a task's ``leaves:`` entry names, imported once per process.

    A ``.py`` file is loaded on its own under a name made from its path (two tasks' ``leaves.py`` do
    not clash); a module name is imported from the Python path, then from beside the task file.
    """
    if source.path is not None:
        # Named after the file, marked so it cannot be a real module's name: my_leaves@1a2b3c
        digest = hashlib.sha1(str(source.path).encode()).hexdigest()[:6]
        name = f"{re.sub(r'[^0-9A-Za-z_]', '_', source.path.stem)}@{digest}"
        if name in sys.modules:
            return sys.modules[name]
        spec = importlib.util.spec_from_file_location(name, source.path)
        if spec is None or spec.loader is None:
            msg = f"{source.path}: not a Python module"
            raise ImportError(msg)
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        try:
            spec.loader.exec_module(module)
        except BaseException:
            del sys.modules[name]
            raise
        return module
    added = str(task_directory) not in sys.path
    if added:
        sys.path.append(str(task_directory))  # after the installed packages: never shadows one
    try:
        return importlib.import_module(source.name)
    finally:
        if added:
            sys.path.remove(str(task_directory))


def load_task_leaves(task: Task, registry: Registry | None = None) -> list[Problem]:
    """Import the modules the task names in ``leaves:``, so their ``@register`` leaves register.

    Their leaves go into the default registry (where ``@register`` puts them) and, when ``registry`` is
    another one, into it too. Each leaf remembers the task line that named it (``run-tree --skills``).

    Returns:
        a problem at the entry's line of the task file for a module that does not import (a missing
        module, an error in its code, a leaf with bad declarations, a name already taken) or that
        registers no leaf.
    """
    problems = []
    for source in task.leaves:
        named = _display(source.path) if source.path else source.name
        origin = f"{named}, named in {_display(task.path)}:{source.where.line} (leaves:)"
        before = set(REGISTRY.names())
        try:
            with REGISTRY.loading(origin):
                module = _import_leaf_module(source, task.path.parent)
        except Exception as error:  # the module's own code failed: report it at the task's line
            problems.append(Problem(source.where, "", f"cannot import leaf module {source.name!r}",
                                    "a module whose @register(...) leaves load", import_error_text(error)))
            continue
        names = sorted(set(REGISTRY.claim(module.__name__, origin)) | (set(REGISTRY.names()) - before))
        if not names:
            problems.append(Problem(source.where, "", f"leaf module {source.name!r} registers no leaf",
                                    "at least one class decorated with @register('name')",
                                    f"none in {getattr(module, '__file__', module.__name__)}"))
        if registry is not None and registry is not REGISTRY:
            with registry.loading(origin):
                for name in names:
                    try:
                        registry.add(name, REGISTRY.get(name))
                    except ValueError as error:
                        problems.append(Problem(source.where, "", f"cannot use leaf module {source.name!r}",
                                                "leaf names not registered yet", str(error)))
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
    problems: list[Problem] = load_task_leaves(task, registry)  # first: the trees may use them
    problems += check_task_parameters(task, hooks.parameters)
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
