"""The registry of leaf kinds: YAML names mapped to :class:`~executive.trees.leaf.Leaf` classes.

Declare a leaf like this (``executive/leaves/`` holds the job's)::

    @register("local_fine_servo")
    class LocalFineServo(Leaf):
        \"\"\"Servo with the local camera until eq. 5 holds.\"\"\"
        PARAMS = (Param("theta_deg", float, 0.1, "deg", "rotation threshold"),)
        PORTS = (Read("expected", "station/M2P_expected", "M2P_e"),
                 Write("waypoints", "waypoints", "poses reached"))
        BACKENDS = ("arm", "cameras", "clock")

``register`` checks the declarations when the class is defined, so a typo in a leaf shows at import.
The built-in leaves (``success``, ``failure``, ``running``, ``wait``, ``check_blackboard``) are in
every registry.
"""

from __future__ import annotations

import importlib
import importlib.util
from collections.abc import Callable, Iterator

from executive.trees.declarations import REQUIRED, Param, Read, Write, coerce, normalise_key
from executive.trees.leaf import Leaf

# Re-exported so a leaf module needs one import line.
__all__ = ["REGISTRY", "REQUIRED", "Leaf", "Param", "Read", "Registry", "Write", "load_plugins", "register"]

RESERVED = frozenset({"subtree", "for_each"})


class Registry:
    """Leaf classes by YAML name; starts with the built-in leaves unless ``builtins=False``."""

    def __init__(self, builtins: bool = True) -> None:
        self._leaves: dict[str, type[Leaf]] = {}
        if builtins:
            from executive.trees.builtin import BUILTIN_LEAVES  # late: builtin imports leaf, not registry

            self._leaves.update(BUILTIN_LEAVES)

    def register(self, name: str) -> Callable[[type[Leaf]], type[Leaf]]:
        """Class decorator: register the class under ``name``."""

        def decorate(cls: type[Leaf]) -> type[Leaf]:
            self.add(name, cls)
            return cls

        return decorate

    def add(self, name: str, cls: type[Leaf]) -> None:
        """Register ``cls`` under ``name`` after checking its declarations.

        Raises:
            ValueError: reserved or taken name, or bad declarations.
            TypeError: ``cls`` is not a Leaf subclass.
        """
        from executive.trees.builtin import KINDS

        if not isinstance(cls, type) or not issubclass(cls, Leaf):
            msg = f"register({name!r}): expected a subclass of executive.trees.leaf.Leaf, found {cls!r}"
            raise TypeError(msg)
        if not name.isidentifier():
            msg = f"register({name!r}): expected a name like 'fine_servo' (letters, digits, _), found {name!r}"
            raise ValueError(msg)
        if name in KINDS or name in RESERVED:
            msg = f"register({name!r}): the name is a built-in node kind; pick another"
            raise ValueError(msg)
        existing = self._leaves.get(name)
        if existing is not None and existing.__qualname__ != cls.__qualname__:
            msg = f"register({name!r}): already registered to {existing.__module__}.{existing.__qualname__}"
            raise ValueError(msg)
        check_declarations(cls)
        cls.skill = name
        self._leaves[name] = cls

    def remove(self, name: str) -> None:
        """Forget a registration (for tests)."""
        self._leaves.pop(name, None)

    def get(self, name: str) -> type[Leaf] | None:
        return self._leaves.get(name)

    def names(self) -> list[str]:
        return sorted(self._leaves)

    def __contains__(self, name: object) -> bool:
        return name in self._leaves

    def __iter__(self) -> Iterator[str]:
        return iter(self.names())


def check_declarations(cls: type[Leaf]) -> None:
    """Raise ValueError when a leaf's PARAMS, PORTS or BACKENDS are malformed."""
    where = f"{cls.__module__}.{cls.__qualname__}"
    names = set()
    for param in cls.PARAMS:
        if not isinstance(param, Param):
            msg = f"{where}.PARAMS: expected Param(...) entries, found {param!r}"
            raise ValueError(msg)
        if not param.name.isidentifier() or param.name in names:
            msg = f"{where}.PARAMS: expected unique identifier names, found {param.name!r}"
            raise ValueError(msg)
        names.add(param.name)
        if not param.required and param.default is not None and not coerce(param.type, param.default)[0]:
            msg = f"{where}.PARAMS: default of {param.name!r}: expected {param.expected()}, found {param.default!r}"
            raise ValueError(msg)
    ports = set()
    for decl in cls.PORTS:
        if not isinstance(decl, (Read, Write)):
            msg = f"{where}.PORTS: expected Read(...) or Write(...) entries, found {decl!r}"
            raise ValueError(msg)
        if not decl.port.isidentifier() or decl.port in ports:
            msg = f"{where}.PORTS: expected unique identifier port names, found {decl.port!r}"
            raise ValueError(msg)
        ports.add(decl.port)
        if decl.default_key is not None and "{" not in decl.default_key:
            normalise_key(decl.default_key)
    if not all(isinstance(b, str) for b in cls.BACKENDS):
        msg = f"{where}.BACKENDS: expected backend names, found {cls.BACKENDS!r}"
        raise ValueError(msg)


REGISTRY = Registry()


def register(name: str) -> Callable[[type[Leaf]], type[Leaf]]:
    """Class decorator: register a leaf in the default :data:`REGISTRY`."""
    return REGISTRY.register(name)


def load_plugins(package: str = "executive.leaves") -> bool:
    """Import the package holding the job's leaves (so they register); False when it does not exist."""
    try:
        spec = importlib.util.find_spec(package)
    except ModuleNotFoundError:
        return False
    if spec is None:
        return False
    importlib.import_module(package)
    return True
