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

Where leaves come from (:func:`load_plugins`, in this order): the job's own package
(``executive.leaves``), then every module named by an entry point of the group
``station_align.leaves`` (sorted by entry-point name), then the modules a task names in its
``leaves:`` key (:func:`executive.trees.prepare.load_task_leaves`). The registry remembers each leaf's
origin for ``run-tree --skills``; a name taken twice is an error naming both.
"""

from __future__ import annotations

import importlib
import importlib.metadata
import importlib.util
import traceback
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

from executive.trees.declarations import REQUIRED, Param, Read, Write, coerce, normalise_key
from executive.trees.leaf import Leaf

# Re-exported so a leaf module needs one import line.
__all__ = ["ENTRY_POINT_GROUP", "REGISTRY", "REQUIRED", "Leaf", "Param", "PluginError", "Read", "Registry", "Write",
           "load_entry_points", "load_plugins", "register", "skills_text"]

RESERVED = frozenset({"subtree", "for_each"})

#: The entry-point group of leaf packages: each entry point names a module whose ``@register`` leaves
#: register on import (``[project.entry-points."station_align.leaves"] gauge = "gauge_leaf.leaves"``).
ENTRY_POINT_GROUP = "station_align.leaves"
#: The job's own leaves, imported directly rather than through an entry point of our own: first, so a
#: plugin cannot take one of their names; found in a checkout run without installing (PYTHONPATH) or
#: installed before the entry point existed (entry points are read from installed metadata only); and
#: the package also installs the task hooks (calibration, task table), which are not leaves.
OWN_LEAVES = "executive.leaves"
BUILT_IN = "built-in"
_OWN_ORIGIN = f"{OWN_LEAVES} (station-align)"


def _is_own(cls: type) -> bool:
    """A leaf of the job's own package (whoever's import happened to load it first)."""
    return cls.__module__ == OWN_LEAVES or cls.__module__.startswith(OWN_LEAVES + ".")


class PluginError(Exception):
    """A leaf plugin could not be loaded: which one, from which distribution, and why."""


class Registry:
    """Leaf classes by YAML name; starts with the built-in leaves unless ``builtins=False``."""

    def __init__(self, builtins: bool = True) -> None:
        self._leaves: dict[str, type[Leaf]] = {}
        self._origins: dict[str, str] = {}
        self._loading: str | None = None
        if builtins:
            from executive.trees.builtin import BUILTIN_LEAVES  # late: builtin imports leaf, not registry

            self._leaves.update(BUILTIN_LEAVES)
            self._origins.update(dict.fromkeys(BUILTIN_LEAVES, BUILT_IN))

    @contextmanager
    def loading(self, origin: str) -> Iterator[None]:
        """Leaves registered inside this block come from ``origin`` (as ``run-tree --skills`` says)."""
        previous, self._loading = self._loading, origin
        try:
            yield
        finally:
            self._loading = previous

    def origin(self, name: str) -> str:
        """Where the leaf ``name`` came from: ``built-in``, a package, an entry point, a task's module."""
        return self._origins.get(name, "")

    def claim(self, module: str, origin: str) -> list[str]:
        """Give ``origin`` to the leaves defined in ``module`` (or below it) that were registered before
        anyone said where from (a module imported directly, then named by an entry point or a task).

        Returns:
            the names of every leaf defined in ``module`` or below it.
        """
        names = []
        for name, cls in self._leaves.items():
            if cls.__module__ == module or cls.__module__.startswith(module + "."):
                names.append(name)
                if self._origins.get(name, "").startswith("module "):
                    self._origins[name] = origin
        return sorted(names)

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
        # The same class again (a module reloaded) is fine; another class, even of the same name, is not.
        if existing is not None and (existing.__module__, existing.__qualname__) != (cls.__module__, cls.__qualname__):
            origin = self._origins.get(name)
            msg = (f"register({name!r}): already registered to {existing.__module__}.{existing.__qualname__}"
                   + (f" (from {origin})" if origin else ""))
            raise ValueError(msg)
        check_declarations(cls)
        cls.skill = name
        self._leaves[name] = cls
        if existing is None or name not in self._origins:
            self._origins[name] = _OWN_ORIGIN if _is_own(cls) else self._loading or f"module {cls.__module__}"

    def remove(self, name: str) -> None:
        """Forget a registration (for tests)."""
        self._leaves.pop(name, None)
        self._origins.pop(name, None)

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
            try:
                normalise_key(decl.default_key)
            except ValueError as error:
                msg = f"{where}.PORTS: default key of {decl.port!r}: {error}"
                raise ValueError(msg) from None
    if not all(isinstance(b, str) for b in cls.BACKENDS):
        msg = f"{where}.BACKENDS: expected backend names, found {cls.BACKENDS!r}"
        raise ValueError(msg)


REGISTRY = Registry()


def register(name: str) -> Callable[[type[Leaf]], type[Leaf]]:
    """Class decorator: register a leaf in the default :data:`REGISTRY`."""
    return REGISTRY.register(name)


def load_plugins(package: str = OWN_LEAVES, group: str | None = ENTRY_POINT_GROUP) -> bool:
    """Import the package holding the job's leaves, then every leaf plugin of the entry-point ``group``
    (:func:`load_entry_points`; none when ``group`` is None), so their leaves register.

    Returns:
        False when ``package`` does not exist (the plugins are loaded all the same).

    Raises:
        PluginError: a plugin failed to import or took a name already registered.
    """
    found = _import_own(package)
    if group is not None:
        load_entry_points(group)
    return found


def _import_own(package: str) -> bool:
    try:
        spec = importlib.util.find_spec(package)
    except ModuleNotFoundError:
        return False
    if spec is None:
        return False
    importlib.import_module(package)
    return True


def distribution_of(point: importlib.metadata.EntryPoint) -> str:
    """``name version`` of the distribution that declares the entry point."""
    dist = getattr(point, "dist", None)
    if dist is None:
        return "an unknown distribution"
    return f"{dist.name} {dist.version}"


def load_entry_points(group: str = ENTRY_POINT_GROUP) -> list[str]:
    """Import the module each entry point of ``group`` names, in the order of the entry points' names
    (then their distributions'), so that a run loads the same plugins the same way every time.

    Returns:
        the modules imported, in order.

    Raises:
        PluginError: naming the distribution, the entry point and the cause, for a module that fails
            to import (a leaf with bad declarations fails there too) or registers a name already taken.
    """
    points = sorted(importlib.metadata.entry_points(group=group),
                    key=lambda point: (point.name, distribution_of(point), point.value))
    loaded = []
    for point in points:
        where = f"entry point {point.name!r} = {point.value!r} of distribution {distribution_of(point)} (group {group})"
        if point.attr:
            msg = f"cannot load leaf plugin: {where}: expected a module to import (such as 'gauge_leaf.leaves'), found {point.value!r}"
            raise PluginError(msg)
        origin = f"{point.module}, entry point {point.name!r} of {distribution_of(point)}"
        try:
            with REGISTRY.loading(origin):
                importlib.import_module(point.module)
        except Exception as error:  # whatever the plugin's code raised: say so, never skip it
            msg = f"cannot load leaf plugin: {where}: {import_error_text(error)}"
            raise PluginError(msg) from error
        REGISTRY.claim(point.module, origin)
        loaded.append(point.module)
    return loaded


_EXECUTIVE = Path(__file__).resolve().parents[1]
_IMPORTLIB = Path(importlib.__file__).resolve().parent


def import_error_text(error: BaseException) -> str:
    """What went wrong importing a leaf module, where in its own code: ``FILE:LINE: Type: message``."""
    if isinstance(error, SyntaxError) and error.filename:
        return f"{error.filename}:{error.lineno}: SyntaxError: {error.msg}"
    # The innermost frame in the plugin's own code (not in the executive, not in importlib); none when
    # the module itself was not found.
    frames = [frame for frame in traceback.extract_tb(error.__traceback__) if not frame.filename.startswith("<")
              and not any(Path(frame.filename).resolve().is_relative_to(ours) for ours in (_EXECUTIVE, _IMPORTLIB))]
    place = f"{frames[-1].filename}:{frames[-1].lineno}: " if frames else ""
    return f"{place}{type(error).__name__}: {error}"


def skills_text(registry: Registry | None = None) -> str:
    """Every leaf a tree can use: ``describe()`` of each, with where it comes from (``run-tree --skills``)."""
    registry = registry or REGISTRY
    blocks = []
    for name in registry.names():
        first, *rest = registry.get(name).describe().splitlines()
        origin = registry.origin(name)
        blocks.append("\n".join([first, *([f"  from: {origin}"] if origin else []), *rest]))
    return "\n\n".join(blocks) + "\n"
