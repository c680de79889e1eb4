"""Follow a tree's status changes without looking at every node every tick.

A py_trees node changes status only inside its own ``tick()`` or in ``stop()`` (a parent stopping
its children, a halt stopping the root). :class:`StatusWatch` hooks those two methods on every node
of the tree (on the instance, so the classes stay untouched) and keeps the nodes they touched since
the last :meth:`StatusWatch.changes`; only those are compared with their last status. On a long line
a tick visits a handful of nodes, while the tree holds thousands (line 100: ~4000), so the cost of a
tick no longer grows with the line's length.

The result is the same as comparing every node: the same paths, in tree order.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import py_trees
from py_trees.common import Status

class StatusWatch:
    """The nodes of a tree whose status changed since the last call, by path, in tree order.

    Args:
        nodes: the tree's nodes by stable path (``Tree.nodes``), in tree order.
    """

    def __init__(self, nodes: Mapping[str, py_trees.behaviour.Behaviour]) -> None:
        self.order = {path: index for index, path in enumerate(nodes)}
        self.last = {path: node.status for path, node in nodes.items()}
        self._nodes = dict(nodes)
        self._touched: set[str] = set()
        for path, node in nodes.items():
            _hook(node, path, self._touched)

    def changes(self) -> list[tuple[str, Status, Status]]:
        """``(path, old, new)`` for every node whose status changed since the last call, in tree order."""
        if not self._touched:
            return []
        touched = sorted(self._touched, key=self.order.__getitem__)
        self._touched.clear()
        changed = []
        last = self.last
        for path in touched:
            status = self._nodes[path].status
            old = last[path]
            if status is not old:
                changed.append((path, old, status))
                last[path] = status
        return changed


def _hook(node: Any, path: str, touched: set[str]) -> None:
    """Make ``node.tick()`` and ``node.stop()`` add ``path`` to ``touched`` before doing their work."""
    tick, stop = node.tick, node.stop
    add = touched.add

    def watched_tick() -> Any:
        add(path)
        return tick()

    def watched_stop(new_status: Status = Status.INVALID) -> None:
        add(path)
        stop(new_status)

    node.tick = watched_tick
    node.stop = watched_stop
