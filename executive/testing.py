"""Test support: scripted fake leaves, and a registry of fakes named like the job's leaves.

``fake_leaf`` makes a Leaf class that plays a status script (one status per tick, the last one
repeating), writes every Write port when it succeeds, and records its terminate() calls, so
tests can tick a tree and assert on every node without a robot.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

from py_trees.common import Status

from executive.declarations import Param, Read, Write
from executive.leaf import Leaf
from executive.registry import Registry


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
