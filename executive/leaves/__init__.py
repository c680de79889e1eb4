"""The job's leaves, registered on import, and the hooks that read a task's calibration and task table.

``run-tree`` imports this package (``executive.registry.load_plugins``), so every leaf below is known
to the loader and ``--check`` validates the calibration and task-table files too.
"""

from __future__ import annotations

from executive.leaves import calibrate, search, station, teach  # noqa: F401  (registers the leaves)
from executive.prepare import TaskHooks, set_task_hooks
from skills.vision.calibration_file import load_calibration
from skills.vision.task_table import load_task_table


def _context(task, table):
    """The for_each lists: one station per task-table entry, in the table's order; a task without a
    table (teaching) lists its targets in ``parameters: {targets: [...]}``."""
    if table is None:
        return {"targets": [{"code": str(code)} for code in task.parameters.get("targets", [])]}
    return {"stations": [{"code": code} for code in table.codes]}


def _placeholder(task):
    """One stand-in station, so a task whose table is unreadable still has its station tree checked."""
    return {"stations": [{"code": "CODE"}]} if task.task_table is not None else _context(task, None)


set_task_hooks(TaskHooks(load_calibration=load_calibration, load_task_table=load_task_table, context=_context,
                         placeholder_context=_placeholder))
