"""The base class of every registered leaf: declared parameters and ports, stored backends, and
blackboard access by port name through a py_trees client.

Lifecycle (py_trees): ``__init__`` only stores things (trees load with no robot around), ``setup(**backends)``
receives the backends (arm, cameras, clock, rng, calibration, task_table, recorder, ...),
``initialise()`` starts work, ``update()`` does one non-blocking step, ``terminate()`` cancels motion.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar, Protocol

import py_trees

from executive.trees.declarations import REQUIRED, Param, Read, Write, normalise_key

_MISSING: Any = object()


class Recorder(Protocol):
    """What a leaf needs of a journal: told about every blackboard write."""

    def on_write(self, path: str, key: str, value: Any) -> None: ...


class Leaf(py_trees.behaviour.Behaviour):
    """A leaf with declared ``PARAMS``, ``PORTS`` and required ``BACKENDS``.

    Args:
        name: the node's name (the last segment of its stable path).
        params: parameter values by name; defaults fill the rest.
        ports: blackboard key by port name; unmapped ports use their declared default key.

    Attributes:
        path: the stable path (``job/station[020812]/fine_servo``), set by the loader.
        params: every parameter's value, defaults included.
        keys: the absolute blackboard key of every port.
        backends: what ``setup`` received.
        recorder: the ``recorder`` backend, if any; told about every write.
    """

    PARAMS: ClassVar[tuple[Param, ...]] = ()
    PORTS: ClassVar[tuple[Read | Write, ...]] = ()
    BACKENDS: ClassVar[tuple[str, ...]] = ()
    builtin: ClassVar[bool] = False
    skill: ClassVar[str] = ""

    def __init__(self, name: str, params: Mapping[str, Any] | None = None,
                 ports: Mapping[str, str] | None = None) -> None:
        super().__init__(name)
        self.path = name
        self.params = self._resolve_params(dict(params or {}))
        self.keys = self._resolve_ports(dict(ports or {}))
        self.backends: dict[str, Any] = {}
        self.recorder: Recorder | None = None
        self._writable = {decl.port for decl in self.PORTS if isinstance(decl, Write)}
        self._blackboard = self.attach_blackboard_client(name=name)
        for decl in self.PORTS:
            access = py_trees.common.Access.WRITE if isinstance(decl, Write) else py_trees.common.Access.READ
            self._blackboard.register_key(key=decl.port, access=access, remap_to=self.keys[decl.port])

    # -- declarations ----------------------------------------------------------------------------

    def _resolve_params(self, given: dict[str, Any]) -> dict[str, Any]:
        declared = {p.name: p for p in self.PARAMS}
        unknown = sorted(set(given) - set(declared))
        if unknown:
            msg = f"{type(self).__name__}: unknown parameters {unknown}; expected some of {sorted(declared)}"
            raise ValueError(msg)
        values = {}
        for param in self.PARAMS:
            if param.name not in given:
                if param.default is REQUIRED:
                    msg = f"{type(self).__name__}: parameter {param.name!r} is required ({param.expected()})"
                    raise ValueError(msg)
                values[param.name] = param.default
                continue
            expected, value = param.check(given[param.name])
            if expected is not None:
                msg = f"{type(self).__name__}: parameter {param.name!r}: expected {expected}, found {given[param.name]!r}"
                raise ValueError(msg)
            values[param.name] = value
        return values

    def _resolve_ports(self, given: dict[str, str]) -> dict[str, str]:
        declared = {decl.port: decl for decl in self.PORTS}
        unknown = sorted(set(given) - set(declared))
        if unknown:
            msg = f"{type(self).__name__}: unknown ports {unknown}; expected some of {sorted(declared)}"
            raise ValueError(msg)
        keys = {}
        for port, decl in declared.items():
            key = given.get(port, decl.default_key)
            if key is None:
                msg = f"{type(self).__name__}: port {port!r} has no default key; map it in ports"
                raise ValueError(msg)
            keys[port] = normalise_key(key)
        return keys

    # -- lifecycle -------------------------------------------------------------------------------

    def setup(self, **backends: Any) -> None:
        """Store the backends; fail clearly when one the leaf declares in ``BACKENDS`` is missing."""
        missing = [name for name in self.BACKENDS if backends.get(name) is None]
        if missing:
            msg = (f"{self.path}: leaf {self.skill or type(self).__name__!r} needs backends {missing}, "
                   f"got {sorted(k for k, v in backends.items() if v is not None)}")
            raise ValueError(msg)
        self.backends = dict(backends)
        self.recorder = backends.get("recorder")

    def backend(self, name: str) -> Any:
        """One backend by name; a clear error when ``setup`` did not receive it."""
        try:
            return self.backends[name]
        except KeyError:
            msg = f"{self.path}: no backend {name!r} (got {sorted(self.backends)}); was setup() called?"
            raise KeyError(msg) from None

    # -- blackboard ------------------------------------------------------------------------------

    def read(self, port: str, default: Any = _MISSING) -> Any:
        """The value at the port's key; ``default`` (when given) if the key is not written yet.

        Raises:
            KeyError: unknown port, or the key is not on the blackboard and no default was given.
        """
        if port not in self.keys:
            msg = f"{self.path}: no port {port!r}; declared ports: {sorted(self.keys)}"
            raise KeyError(msg)
        try:
            return self._blackboard.get(port)
        except KeyError:
            if default is not _MISSING:
                return default
            msg = f"{self.path}: blackboard key {self.keys[port]!r} (port {port!r}) has not been written"
            raise KeyError(msg) from None

    def write(self, port: str, value: Any) -> None:
        """Set the port's key and tell the recorder (if any).

        Raises:
            KeyError: when ``port`` is not a declared :class:`Write` port.
        """
        if port not in self._writable:
            msg = f"{self.path}: no write port {port!r}; declared write ports: {sorted(self._writable)}"
            raise KeyError(msg)
        self._blackboard.set(port, value)
        if self.recorder is not None:
            self.recorder.on_write(self.path, self.keys[port], value)

    @classmethod
    def check_prepared(cls, prepared: Any) -> list:
        """Problems (:class:`~executive.trees.problems.Problem`) with a prepared task that only this
        kind of leaf knows about, e.g. a task table it cannot use; called once per leaf kind in the
        tree by ``run-tree --check`` and before a run. None by default."""
        return []

    @classmethod
    def describe(cls) -> str:
        """A short text listing the leaf's parameters and ports (for help output)."""
        summary = (cls.__doc__ or "").strip().splitlines()[0:1]
        lines = [f"{cls.skill or cls.__name__}: {summary[0] if summary else ''}".rstrip()]
        for p in cls.PARAMS:
            default = "required" if p.required else f"default {p.default!r}"
            lines.append(f"  param {p.name}: {p.expected()}, {default}. {p.description}".rstrip())
        for d in cls.PORTS:
            kind = "write" if isinstance(d, Write) else "read"
            lines.append(f"  {kind} {d.port} -> {d.default_key or '(must be mapped)'}. {d.doc}".rstrip())
        return "\n".join(lines)
