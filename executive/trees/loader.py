"""Behaviour trees as YAML: load, expand subtrees, check everything, then build py_trees nodes.

A tree file (full reference: ``docs/reference/tree-format.md``)::

    format: tree/1
    doc: One station, instantiated once per task-table entry.
    params:                                   # what the file accepts when used as a subtree
      code: {type: str, doc: the station's target code}
      attempts: {type: int, default: 3}
    root:
      sequence: "station[{code}]"             # first key = the node's kind, its value = the name
      memory: true                            # options follow
      children:
        - move_to_start_pose: to_start        # a registered leaf
          ports: {start_pose: "station/{code}/start_pose"}
        - retry: servo
          n: "{attempts}"
          child:
            local_fine_servo: fine_servo
            params: {theta_deg: "{theta_deg}"}      # task-wide parameter
        - next_station                        # bare kind: the name is the kind

Node kinds: composites ``sequence`` / ``selector`` (``memory``), ``parallel`` (``policy``,
``synchronise``); decorators (one ``child``) ``retry`` (``n``), ``timeout`` (``seconds``, injected
clock), ``inverter``, ``one_shot`` (``on``), ``repeat`` (``n``), ``force_success``, ``force_failure``;
leaves by registered name (``params``, ``ports``), including the built-ins ``success``, ``failure``,
``running``, ``wait`` and ``check_blackboard``; ``subtree: FILE`` (``params``, ``name``) and
``for_each: LIST`` (``as``, ``subtree``, ``params``, ``name``) which, inside a ``children`` list,
expands to one subtree instance per item of a task-context list (e.g. the task table's stations).

Strings anywhere (names, options, params, keys) may use ``{name}`` from the file's params and the
task's parameters. Each node gets a stable ``path`` (``job/station[020812]/fine_servo``).

Loading reports every problem at once in a :class:`~executive.trees.problems.TreeError`, each with
file:line:column, the node's path, what was expected and found, and the closest known name.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import py_trees
from py_trees.common import Status

from executive.trees.builtin import KINDS, Kind
from executive.trees.declarations import REQUIRED, Param, Read, Write, normalise_key
from executive.trees.leaf import Leaf
from executive.trees.problems import Problem, TreeError, dedupe, describe, in_file_order, suggest
from executive.trees.registry import REGISTRY, RESERVED, Registry
from executive.trees.substitute import SubstitutionError, placeholder_name, placeholder_names, substitute
from skills import yamlsource
from skills.keys import Key, names as key_names
from skills.yamlsource import SourceError, Where

__all__ = ["TREE_FORMAT", "Problem", "StandIn", "Tree", "TreeError", "find_node", "load_tree", "loads_tree",
           "stand_in_class"]

TREE_FORMAT = "tree/1"
_TYPES: dict[str, type] = {"str": str, "int": int, "float": float, "bool": bool, "list": list, "dict": dict,
                           "any": object}
# The keys of a tree file and of its structural nodes; the loader refuses any other (the reference lists these).
TREE_KEYS = (
    Key("format", "text", "the file's format", range_text=TREE_FORMAT),
    Key("doc", "text", "what the tree does, for a reader", default=""),
    Key("params", "mapping name -> declaration", "what the file takes when used as a subtree", default={},
        range_text="names are identifiers"),
    Key("root", "a node", "the tree's one root node"),
)
#: One declaration under ``params:``.
PARAM_KEYS = (
    Key("type", "text", "the value's type (ints pass as floats)", default="any", range_text=", ".join(_TYPES)),
    Key("default", "a value of the type", "the value when neither the caller nor the task gives one",
        default="none: the parameter is required"),
    Key("unit", "text", "the unit, for readers", default=""),
    Key("doc", "text", "what the parameter is for", default=""),
)
#: The options of a registered leaf.
LEAF_OPTIONS = (
    Key("params", "mapping name -> value", "values of the leaf's parameters (see the leaves reference)", default={}),
    Key("ports", "mapping port -> blackboard key", "keys replacing the ports' default keys", default={},
        range_text="keys without spaces or dots"),
)
#: The options of ``subtree: FILE`` (the file is relative to the tree file that names it).
SUBTREE_OPTIONS = (
    Key("name", "text", "renames the subtree's root", default="the root's own name"),
    Key("params", "mapping name -> value", "values of the file's declared params", default={}),
)
#: The options of ``for_each: LIST`` (a list of the task context, e.g. ``stations``, or an inline list).
FOR_EACH_OPTIONS = (
    Key("as", "text", "the item's name while instantiating ({as.field} reads a field)", range_text="an identifier"),
    Key("subtree", "text (a path)", "the tree file instantiated once per item, relative to this file"),
    Key("params", "mapping name -> value", "values of the subtree's params", default="{AS: the item}"),
    Key("name", "text", "each instance's name", default="the subtree root's own name"),
)
_TREE_KEYS = key_names(TREE_KEYS)
_PARAM_KEYS = key_names(PARAM_KEYS)
_OPTION_WORDS = frozenset({"name", "params", "ports", "children", "child", "memory", "policy", "synchronise",
                           "n", "seconds", "as", "doc"})

StandInFactory = Callable[[str, type[Leaf], dict[str, Any], dict[str, str]], py_trees.behaviour.Behaviour]


# -- stand-ins -------------------------------------------------------------------------------------

class StandIn(Leaf):
    """Replaces a registered leaf: same ports and params, no backends, returns ``stand_in_status``."""

    stand_in_status = Status.RUNNING
    original: type[Leaf] | None = None

    def setup(self, **backends: Any) -> None:
        self.backends = dict(backends)
        self.recorder = backends.get("recorder")

    def update(self) -> Status:
        return self.stand_in_status


_STAND_IN_CLASSES: dict[type[Leaf], type[StandIn]] = {}


def stand_in_class(cls: type[Leaf]) -> type[StandIn]:
    """A (cached) :class:`StandIn` subclass declaring the same params and ports as ``cls``."""
    if cls not in _STAND_IN_CLASSES:
        _STAND_IN_CLASSES[cls] = type(f"StandIn_{cls.__name__}", (StandIn,), {
            "PARAMS": cls.PARAMS, "PORTS": cls.PORTS, "skill": cls.skill, "original": cls,
            "__doc__": f"Stand-in for {cls.skill or cls.__name__}.",
        })
    return _STAND_IN_CLASSES[cls]


# -- results ---------------------------------------------------------------------------------------

@dataclass
class Tree:
    """A loaded tree: the py_trees root, every node by stable path, and its blackboard data flow.

    Attributes:
        root: the root behaviour.
        nodes: path -> behaviour, depth first (parents before children).
        reads: absolute key -> paths of the leaves reading it.
        writes: absolute key -> paths of the leaves writing it.
        files: every tree file used.
    """

    root: py_trees.behaviour.Behaviour
    nodes: dict[str, py_trees.behaviour.Behaviour]
    reads: dict[str, list[str]]
    writes: dict[str, list[str]]
    files: list[Path]

    def find(self, path: str) -> py_trees.behaviour.Behaviour:
        """The node at ``path``; KeyError naming the closest path when there is none."""
        try:
            return self.nodes[path]
        except KeyError:
            close = suggest(path, self.nodes)
            hint = f"; did you mean {close!r}?" if close else ""
            msg = f"no node at path {path!r}{hint}"
            raise KeyError(msg) from None


def find_node(root: py_trees.behaviour.Behaviour, path: str) -> py_trees.behaviour.Behaviour:
    """The node under ``root`` whose stable ``path`` is ``path`` (KeyError if none)."""
    paths = {}
    for node in root.iterate():
        paths[getattr(node, "path", node.name)] = node
    return Tree(root, paths, {}, {}, []).find(path)


# -- the expanded, checked form ---------------------------------------------------------------------

@dataclass
class _Spec:
    kind: str
    category: str  # composite | decorator | leaf
    name: str
    path: str
    where: Where
    origin: Where  # the referencing node for a subtree's root, else ``where``
    options: dict[str, Any] = field(default_factory=dict)
    children: list[_Spec] = field(default_factory=list)
    leaf_cls: type[Leaf] | None = None
    params: dict[str, Any] = field(default_factory=dict)
    ports: dict[str, str] = field(default_factory=dict)
    port_where: dict[str, Where] = field(default_factory=dict)


@dataclass
class _TreeFile:
    path: Path
    params: dict[str, Param]
    root: Any
    root_where: Where


def _where(container: Any, key: Any, fallback: Where) -> Where:
    if hasattr(container, "where_of"):
        return container.where_of(key)
    return fallback


def _display(path: Path) -> str:
    """A file name for messages: relative to the working directory when below it."""
    try:
        return str(path.relative_to(Path.cwd()))
    except ValueError:
        return str(path)


def _join(parent: str, name: str) -> str:
    return f"{parent}/{name}" if parent else name


class _Loader:
    def __init__(self, registry: Registry, parameters: Mapping[str, Any],
                 context: Mapping[str, Any] | None, seeded_keys: Iterable[str],
                 preloaded: Mapping[Path, Any] | None = None,
                 parameter_sources: Mapping[str, Where] | None = None, others_failed: bool = False) -> None:
        self.registry = registry
        self.others_failed = others_failed
        self.parameters = dict(parameters)
        self.parameter_sources = dict(parameter_sources or {})
        self.context = context
        self.seeded_keys = list(seeded_keys)
        self.preloaded = dict(preloaded or {})
        self.problems: list[Problem] = []
        self.cache: dict[Path, _TreeFile | None] = {}
        self.stack: list[Path] = []
        self.expanded: set[Path] = set()  # tree files instantiated at least once
        self.used: set[str] = set()  # task parameters something took its value from

    # -- helpers ---------------------------------------------------------------------------------

    def problem(self, where: Where, path: str, message: str, expected: str = "", found: str = "",
                suggestion: str | None = None) -> None:
        self.problems.append(Problem(where, path, message, expected, found, suggestion))

    def subst(self, value: Any, scope: Mapping[str, Any], where: Where, path: str, what: str) -> tuple[bool, Any]:
        for name in placeholder_names(value):
            if name in self.parameters and scope.get(name) is self.parameters[name]:
                self.used.add(name)
        try:
            return True, substitute(value, scope)
        except SubstitutionError as error:
            self.problem(where, path, f"bad substitution in {what}", error.expected, error.found, error.suggestion)
            return False, value

    def source_of(self, raw_value: Any, at: Where, scope: Mapping[str, Any], what: str) -> tuple[Where, str]:
        """Where a bad value was written: a whole ``{name}`` naming a task parameter points at the task
        file line (or the ``--set``) that gave it, with the tree line that uses it in the message."""
        name = placeholder_name(raw_value)
        if name in self.parameter_sources and scope.get(name) is self.parameters.get(name):
            if what.endswith(" out of range"):
                return self.parameter_sources[name], f"task parameter {name!r} out of range ({what[:-13]}, {at})"
            return self.parameter_sources[name], f"bad task parameter {name!r} ({what}, {at})"
        return at, what

    def kinds(self) -> list[str]:
        return [*KINDS, *RESERVED, *self.registry.names()]

    def unknown_options(self, raw: Any, keys: Iterable[Any], allowed: Iterable[str], where: Where, path: str,
                        kind: str) -> None:
        allowed = list(allowed)
        for key in keys:
            if key in allowed:
                continue
            hint = "" if key != "name" else " (the name goes after the kind: 'KIND: NAME')"
            self.problem(_where(raw, key, where), path, f"unknown option for {kind}{hint}",
                         "one of " + ", ".join(allowed) if allowed else "no options",
                         repr(key), suggest(key, allowed))

    # -- files -----------------------------------------------------------------------------------

    def tree_file(self, path: Path) -> _TreeFile | None:
        if path in self.cache:
            return self.cache[path]
        self.cache[path] = None
        try:
            doc = self.preloaded[path] if path in self.preloaded else yamlsource.load(_display(path))
        except SourceError as error:
            self.problem(error.where, "", "unreadable tree file", "a YAML tree file", error.detail)
            return None
        top = Where(_display(path), 1, 1)
        if not isinstance(doc, dict):
            self.problem(top, "", "not a tree file", f"a mapping with {', '.join(_TREE_KEYS)}", describe(doc))
            return None
        where = doc.where
        self.unknown_options(doc, list(doc), _TREE_KEYS, where, "", "a tree file")
        if doc.get("format") != TREE_FORMAT:
            found = describe(doc["format"]) if "format" in doc else "no format key"
            self.problem(_where(doc, "format", where), "", "unknown tree format", f"format: {TREE_FORMAT}", found)
        if "root" not in doc:
            self.problem(where, "", "tree file without a root", "a 'root:' node", "no root key")
            return None
        params = self.param_declarations(doc.get("params"), _where(doc, "params", where))
        tree = _TreeFile(path, params, doc["root"], _where(doc, "root", where))
        self.cache[path] = tree
        return tree

    def param_declarations(self, raw: Any, where: Where) -> dict[str, Param]:
        declared: dict[str, Param] = {}
        if raw is None:
            return declared
        if not isinstance(raw, dict):
            self.problem(where, "", "bad params declaration", "a mapping name -> {type, default, doc}",
                         describe(raw))
            return declared
        for name, decl in raw.items():
            at = _where(raw, name, where)
            if not isinstance(name, str) or not name.isidentifier():
                self.problem(at, "", "bad parameter name", "an identifier such as 'code'", describe(name))
                continue
            if not isinstance(decl, dict):
                self.problem(at, "", f"bad declaration of parameter {name!r}", "{type: ..., default: ...}",
                             describe(decl))
                continue
            self.unknown_options(decl, list(decl), _PARAM_KEYS, at, "", f"parameter {name!r}")
            type_text = decl.get("type", "any")
            if not isinstance(type_text, str) or type_text not in _TYPES:
                self.problem(_where(decl, "type", at), "", f"unknown type of parameter {name!r}",
                             "one of " + ", ".join(_TYPES), describe(type_text), suggest(type_text, _TYPES))
                continue
            param = Param(name, _TYPES[type_text], decl.get("default", REQUIRED), str(decl.get("unit", "")),
                          str(decl.get("doc", "")))
            if "default" in decl and decl["default"] is not None:
                expected, _ = param.check(decl["default"])
                if expected:
                    self.problem(_where(decl, "default", at), "", f"bad default of parameter {name!r}",
                                 expected, describe(decl["default"]))
            declared[name] = param
        return declared

    # -- instances -------------------------------------------------------------------------------

    def instantiate(self, target: Path, args: Mapping[str, Any], args_raw: Any, where: Where, parent: str,
                    name: str | None, reference: str, arg_scope: Mapping[str, Any] | None = None) -> _Spec | None:
        """Expand ``target`` with ``args`` as the subtree rooted at ``parent/name``."""
        err_path = _join(parent, name or target.stem)
        if not target.is_file() and target not in self.preloaded:
            siblings = [p.name for p in target.parent.glob("*.yaml")] if target.parent.is_dir() else []
            what = ("is a directory" if target.is_dir() else "is not a regular file (a device or a pipe)"
                    if target.exists() else "does not exist")
            self.problem(where, err_path, f"subtree file {what}", "an existing tree file",
                         repr(reference), suggest(Path(reference).name, siblings) if what == "does not exist" else None)
            return None
        if target in self.stack:
            loop = self.stack[self.stack.index(target):] + [target]
            self.problem(where, err_path, "cycle of subtrees", "a subtree that does not include itself",
                         " -> ".join(p.name for p in loop))
            return None
        tree = self.tree_file(target)
        if tree is None:
            return None
        scope = self.bind(tree, args, args_raw, where, err_path, arg_scope)
        if scope is None:
            return None
        self.expanded.add(target)
        self.stack.append(target)
        try:
            specs = self.node(tree.root, tree.root_where, scope, parent, tree, False, name)
        finally:
            self.stack.pop()
        if not specs:
            return None
        specs[0].origin = where
        return specs[0]

    def bind(self, tree: _TreeFile, args: Mapping[str, Any], args_raw: Any, where: Where,
             path: str, arg_scope: Mapping[str, Any] | None = None) -> dict[str, Any] | None:
        """The subtree's scope: task parameters and its declared params from ``args`` (substituted in
        ``arg_scope``, the caller's scope)."""
        scope = dict(self.parameters)
        ok = True
        for name in args:
            if name not in tree.params:
                declared = ", ".join(tree.params) or "none"
                self.problem(_where(args_raw, name, where), path, f"unknown parameter of {tree.path.name}",
                             f"one of its declared params ({declared})", repr(name), suggest(name, tree.params))
                ok = False
        for name, param in tree.params.items():
            if name in args:
                expected, value = param.check(args[name])
                if expected:
                    raw = args_raw.get(name) if isinstance(args_raw, dict) else None
                    what, expected = _value_problem(param, args[name], f"parameter {name!r} of {tree.path.name}", expected)
                    source, message = self.source_of(raw, _where(args_raw, name, where), arg_scope or self.parameters,
                                                     what)
                    self.problem(source, path, message, expected, describe(args[name]))
                    ok = False
                scope[name] = value
            elif name in self.parameters:
                # A task parameter of the same name wins over the tree's default (and is checked here).
                expected, value = param.check(self.parameters[name])
                if expected:
                    source = self.parameter_sources.get(name, where)
                    self.problem(source, path, f"bad task parameter {name!r} (parameter of {tree.path.name})",
                                 expected, describe(self.parameters[name]))
                    ok = False
                scope[name] = value
                self.used.add(name)
            elif param.required:
                self.problem(where, path, f"missing parameter {name!r} of {tree.path.name}",
                             f"a value ({param.expected()})", "none given")
                ok = False
            else:
                scope[name] = param.default
        return scope if ok else None

    def unused_parameters(self, read_by_task: Iterable[str]) -> None:
        """A task parameter that no tree takes a value from and the job does not read itself would be
        ignored silently: most often a typo, or a name only a leaf's own default knows (a tree must
        pass it: ``params: {transit: "{transit}"}``)."""
        used = self.used | set(read_by_task)
        settable = set(read_by_task)
        for path, tree in self.cache.items():
            if tree is None:
                continue
            names = set(placeholder_names(tree.root)) | set(tree.params)
            settable |= names
            if path not in self.expanded:  # a for_each over no items: its file's names count as used
                used |= names
        for name in sorted(set(self.parameters) - used):
            where = self.parameter_sources.get(name, Where("<task>", 0, 0))
            self.problem(where, "", f"task parameter {name!r} is used by no tree",
                         "a name the trees take as {NAME} or as a tree parameter (" + ", ".join(sorted(settable)) + ")",
                         repr(name), suggest(name, settable - {name}))

    # -- nodes -----------------------------------------------------------------------------------

    def node(self, raw: Any, where: Where, scope: Mapping[str, Any], parent: str, tree: _TreeFile,
             in_children: bool, name_override: str | None = None) -> list[_Spec]:
        if isinstance(raw, str):
            kind, value, options = raw, None, yamlsource.MarkedDict()
            options.where = where
        elif isinstance(raw, dict) and raw:
            kind = next(iter(raw))
            value = raw[kind]
            where = raw.where
            options = raw
        else:
            self.problem(where, parent, "not a node", "a mapping whose first key is its kind (e.g. 'sequence: job')",
                         describe(raw))
            return []
        keys = [k for k in options if k != kind]
        guess = value if isinstance(value, str) else str(kind)
        if not isinstance(kind, str):
            self.problem(where, _join(parent, guess), "unknown node kind", "a kind name", describe(kind))
            return []
        if kind == "for_each":
            if not in_children:
                self.problem(where, _join(parent, guess), "for_each outside a children list",
                             "for_each as an item of a composite's children", "for_each as a single node")
                return []
            return self.for_each(options, keys, value, where, scope, parent, tree)
        if kind == "subtree":
            spec = self.subtree(options, keys, value, where, scope, parent, tree, name_override)
            return [spec] if spec else []
        if kind in KINDS or kind in self.registry:
            name = self.node_name(value, kind, where, scope, parent, name_override)
            if name is None:
                return []
            path = _join(parent, name)
            if kind in KINDS:
                spec = self.composite_or_decorator(KINDS[kind], options, keys, name, path, where, scope, tree)
            else:
                spec = self.leaf(self.registry.get(kind), kind, options, keys, name, path, where, scope)
            return [spec] if spec else []
        if kind in _OPTION_WORDS:
            self.problem(where, _join(parent, guess), "the node's kind must be its first key",
                         "a kind first, e.g. 'sequence: NAME'", f"option {kind!r} first")
        else:
            self.problem(where, _join(parent, guess), "unknown node kind",
                         "a composite, decorator, subtree, for_each or registered leaf", repr(kind),
                         suggest(kind, self.kinds()))
        return []

    def node_name(self, value: Any, kind: str, where: Where, scope: Mapping[str, Any], parent: str,
                  override: str | None) -> str | None:
        if override is not None:
            return override
        if value is None:
            return kind
        ok, name = self.subst(value, scope, where, _join(parent, str(value)), "the node name")
        if not ok:
            return None
        if not isinstance(name, str) or not name or "/" in name:
            self.problem(where, _join(parent, kind), "bad node name",
                         "a non-empty string without '/' (quote names such as '020812')", describe(name))
            return None
        return name

    def option_values(self, declared: tuple[Param, ...], raw: Any, keys: list[str], structural: tuple[str, ...],
                      where: Where, path: str, scope: Mapping[str, Any], kind: str) -> dict[str, Any] | None:
        names = [p.name for p in declared]
        self.unknown_options(raw, keys, [*names, *structural], where, path, kind)
        values = {}
        ok = True
        for param in declared:
            if param.name not in raw or param.name not in keys:
                if param.required:
                    self.problem(where, path, f"missing option {param.name!r} of {kind}", param.expected(),
                                 "no value")
                    ok = False
                values[param.name] = param.default
                continue
            at = _where(raw, param.name, where)
            good, value = self.subst(raw[param.name], scope, at, path, f"option {param.name!r}")
            if not good:
                ok = False
                continue
            checked = value
            expected, value = param.check(value)
            if expected:
                what, expected = _value_problem(param, checked, f"option {param.name!r} of {kind}", expected, "bad")
                source, message = self.source_of(raw[param.name], at, scope, what)
                self.problem(source, path, message, expected, describe(value), suggest(value, param.choices or ()))
                ok = False
            values[param.name] = value
        return values if ok else None

    def composite_or_decorator(self, kind: Kind, raw: Any, keys: list[str], name: str, path: str, where: Where,
                               scope: Mapping[str, Any], tree: _TreeFile) -> _Spec | None:
        structural = ("children",) if kind.category == "composite" else ("child",)
        for key in keys:  # report mistakes in misplaced keys too
            if key in ("children", "child") and key not in structural:
                self.problem(_where(raw, key, where), path, f"{kind.name} takes {structural[0]!r}",
                             f"{structural[0]}:", f"{key}:", structural[0])
        options = self.option_values(kind.options, raw, [k for k in keys if k not in ("children", "child")],
                                     structural, where, path, scope, kind.name)
        spec = _Spec(kind.name, kind.category, name, path, where, where, options or {})
        if kind.name == "parallel" and options and options["policy"] == "success_on_one" and "synchronise" in keys:
            self.problem(_where(raw, "synchronise", where), path, "option 'synchronise' of parallel",
                         "synchronise only with policy success_on_all", "policy success_on_one")
        if kind.category == "composite":
            children = raw.get("children") if "children" in keys else None
            if not isinstance(children, list):
                self.problem(_where(raw, "children", where) if "children" in keys else where, path,
                             f"{kind.name} without a children list", "children: [node, ...]",
                             describe(children) if "children" in keys else "no children key")
                return spec
            for index, child in enumerate(children):
                spec.children.extend(self.node(child, _where(children, index, where), scope, path, tree, True))
            self.check_siblings(spec)
        else:
            if "child" not in keys:
                self.problem(where, path, f"{kind.name} without a child", "child: NODE", "no child key")
                return spec
            spec.children = self.node(raw["child"], _where(raw, "child", where), scope, path, tree, False)
        return spec  # even with bad options: its children still get checked, nothing is built

    def check_siblings(self, spec: _Spec) -> None:
        seen: set[str] = set()
        for child in spec.children:
            if child.name in seen:
                self.problem(child.origin, child.path, "duplicate sibling name",
                             "names unique among siblings (stable paths)", repr(child.name))
            seen.add(child.name)

    def leaf(self, cls: type[Leaf] | None, kind: str, raw: Any, keys: list[str], name: str, path: str,
             where: Where, scope: Mapping[str, Any]) -> _Spec:
        assert cls is not None
        self.unknown_options(raw, keys, key_names(LEAF_OPTIONS), where, path, f"leaf {kind!r}")
        spec = _Spec(kind, "leaf", name, path, where, where, leaf_cls=cls)
        declared = {p.name: p for p in cls.PARAMS}
        given = raw.get("params") if "params" in keys else None
        at_params = _where(raw, "params", where)
        if given is not None and not isinstance(given, dict):
            self.problem(at_params, path, f"params of {kind!r}", "a mapping name -> value", describe(given))
            given = None
        given = given or {}
        for pname, value in given.items():
            at = _where(given, pname, at_params)
            if pname not in declared:
                self.problem(at, path, f"unknown parameter of {kind!r}",
                             "one of " + (", ".join(declared) or "(it takes none)"), repr(pname),
                             suggest(pname, declared))
                continue
            good, value = self.subst(value, scope, at, path, f"parameter {pname!r}")
            if not good:
                continue
            expected, converted = declared[pname].check(value)
            if expected:
                what, expected = _value_problem(declared[pname], value, f"parameter {pname!r} of {kind!r}", expected)
                source, message = self.source_of(given[pname], at, scope, what)
                self.problem(source, path, message, expected, describe(value),
                             suggest(value, declared[pname].choices or ()))
            spec.params[pname] = converted
        for param in cls.PARAMS:
            if param.name not in given:
                if param.required:
                    self.problem(at_params if given else where, path,
                                 f"missing required parameter {param.name!r} of {kind!r}",
                                 param.expected(), "no value")
                else:
                    spec.params[param.name] = param.default
        self.leaf_ports(cls, kind, raw, keys, spec, where, scope)
        return spec  # even when invalid: its ports still count in the data-flow check

    def leaf_ports(self, cls: type[Leaf], kind: str, raw: Any, keys: list[str], spec: _Spec, where: Where,
                   scope: Mapping[str, Any]) -> None:
        declared = {d.port: d for d in cls.PORTS}
        mapped = raw.get("ports") if "ports" in keys else None
        at_ports = _where(raw, "ports", where)
        if mapped is not None and not isinstance(mapped, dict):
            self.problem(at_ports, spec.path, f"ports of {kind!r}", "a mapping port -> blackboard key",
                         describe(mapped))
            mapped = None
        mapped = mapped or {}
        for port in mapped:
            if port not in declared:
                self.problem(_where(mapped, port, at_ports), spec.path, f"unknown port of {kind!r}",
                             "one of " + (", ".join(declared) or "(it has none)"), repr(port),
                             suggest(port, declared))
        for port, decl in declared.items():
            if port in mapped:
                at, text, what = _where(mapped, port, at_ports), mapped[port], f"port {port!r}"
            elif decl.default_key is None:
                self.problem(where, spec.path, f"unmapped port {port!r} of {kind!r}",
                             f"ports: {{{port}: KEY}} (it has no default key)", "no mapping")
                continue
            else:
                at, text, what = where, decl.default_key, f"the default key of port {port!r}"
            good, key = self.subst(text, scope, at, spec.path, what)
            if not good:
                continue
            try:
                spec.ports[port] = normalise_key(key)
            except ValueError as error:
                self.problem(at, spec.path, f"bad blackboard key for {what}", str(error).split(", found")[0]
                             .removeprefix("expected "), describe(key))
                continue
            spec.port_where[port] = at

    def subtree(self, raw: Any, keys: list[str], value: Any, where: Where, scope: Mapping[str, Any], parent: str,
                tree: _TreeFile, name_override: str | None) -> _Spec | None:
        self.unknown_options(raw, keys, key_names(SUBTREE_OPTIONS), where, parent, "subtree")
        ok, file = self.subst(value, scope, where, parent, "the subtree file")
        if not ok:
            return None
        if not isinstance(file, str) or not file:
            self.problem(where, parent, "bad subtree reference", "subtree: FILE.yaml", describe(file))
            return None
        name = name_override
        if "name" in keys and name is None:
            name = self.node_name(raw["name"], "subtree", _where(raw, "name", where), scope, parent, None)
            if name is None:
                return None
        args_raw = raw.get("params") if "params" in keys else {}
        args = self.args(args_raw, scope, _where(raw, "params", where), _join(parent, name or Path(file).stem))
        if args is None:
            return None
        return self.instantiate((tree.path.parent / file).resolve(), args, args_raw, where, parent, name, file, scope)

    def args(self, raw: Any, scope: Mapping[str, Any], where: Where, path: str) -> dict[str, Any] | None:
        if raw is None:
            return {}
        if not isinstance(raw, dict):
            self.problem(where, path, "bad subtree params", "a mapping name -> value", describe(raw))
            return None
        args = {}
        ok = True
        for name, value in raw.items():
            good, args[name] = self.subst(value, scope, _where(raw, name, where), path, f"parameter {name!r}")
            ok = ok and good
        return args if ok else None

    def for_each(self, raw: Any, keys: list[str], value: Any, where: Where, scope: Mapping[str, Any], parent: str,
                 tree: _TreeFile) -> list[_Spec]:
        path = _join(parent, "for_each")
        self.unknown_options(raw, keys, key_names(FOR_EACH_OPTIONS), where, path, "for_each")
        ok = True
        alias = raw.get("as") if "as" in keys else None
        if not isinstance(alias, str) or not alias.isidentifier():
            self.problem(_where(raw, "as", where), path, "for_each needs 'as'", "as: NAME (an identifier)",
                         describe(alias) if "as" in keys else "no 'as' key")
            ok = False
        file = raw.get("subtree") if "subtree" in keys else None
        if not isinstance(file, str) or not file:
            self.problem(_where(raw, "subtree", where), path, "for_each needs 'subtree'", "subtree: FILE.yaml",
                         describe(file) if "subtree" in keys else "no 'subtree' key")
            ok = False
        items = self.items(value, where, scope, path)
        if not ok or items is None:
            return []
        target = (tree.path.parent / file).resolve()
        if not items and target.is_file():
            self.tree_file(target)  # still report problems in the subtree file itself
        specs = []
        for index, item in enumerate(items):
            item_scope = {**scope, alias: item}
            if "params" in keys:
                args_raw = raw["params"]
                args = self.args(args_raw, item_scope, _where(raw, "params", where), f"{path}[{index}]")
            else:
                args_raw, args = None, {alias: item}
            name = None
            if "name" in keys:
                name = self.node_name(raw["name"], "for_each", _where(raw, "name", where), item_scope, parent, None)
                if name is None:
                    continue
            if args is None:
                continue
            spec = self.instantiate(target, args, args_raw, where, parent, name, file, item_scope)
            if spec is not None:
                specs.append(spec)
        return specs

    def items(self, value: Any, where: Where, scope: Mapping[str, Any], path: str) -> list[Any] | None:
        if isinstance(value, str) and "{" in value:
            ok, value = self.subst(value, scope, where, path, "the for_each list")
            if not ok:
                return None
        elif isinstance(value, str):
            if self.context is None:
                return []  # the task context is unknown (its task table failed): nothing to expand
            if value not in self.context:
                names = ", ".join(sorted(self.context)) or "none"
                self.problem(where, path, "unknown for_each list", f"a list of the task context ({names})",
                             repr(value), suggest(value, self.context))
                return None
            value = self.context[value]
        if not isinstance(value, (list, tuple)):
            self.problem(where, path, "for_each over a non-list", "a list of items", describe(value))
            return None
        return list(value)

    # -- data flow -------------------------------------------------------------------------------

    def check_data_flow(self, root: _Spec) -> tuple[dict[str, list[str]], dict[str, list[str]]]:
        """Every blackboard key a leaf reads can have been written before it, in tick order.

        The expanded tree is walked depth first, which is tick order: a sequence's children in order,
        a selector's children as alternatives in order (a later alternative runs after the earlier
        ones failed, and sees what they wrote before failing), decorators pass through, and a
        parallel's children see each other's writes. Keys the task seeds (``blackboard:``, the hooks'
        seeded keys, a resumed journal's) are written before the first tick. A leaf's own writes do
        not count for its own reads. A read of key K is then a problem when:

        - K is written only by nodes after the reader, and they meet in a sequence: the reader runs
          first on every path (its first tick comes before any write; a retry around both does not
          help its first attempt). Where they meet in a selector, the read is a guard ("already
          done?") in front of the alternative that does the work, and where they meet in a parallel
          they run side by side: both are fine.
        - nothing writes K and the port is required. A ``Read(..., optional=True)`` port (the leaf
          reads it with a default) may read a key nothing writes: an input the task may give in its
          ``blackboard:``. It must still not come before the node that writes it.
        """
        reads: dict[str, list[str]] = {}
        writes: dict[str, list[str]] = {}
        leaves: list[tuple[_Spec, tuple[_Spec, ...]]] = []  # each leaf in tick order, with its ancestors

        def visit(spec: _Spec, ancestors: tuple[_Spec, ...]) -> None:
            if spec.category == "leaf":
                leaves.append((spec, ancestors))
            for child in spec.children:
                visit(child, (*ancestors, spec))

        visit(root, ())
        order = {id(spec): index for index, (spec, _) in enumerate(leaves)}
        writers: dict[str, list[tuple[_Spec, tuple[_Spec, ...]]]] = {}
        for spec, ancestors in leaves:
            for decl in spec.leaf_cls.PORTS:
                if decl.port in spec.ports:
                    table = writes if isinstance(decl, Write) else reads
                    table.setdefault(spec.ports[decl.port], []).append(spec.path)
                    if isinstance(decl, Write):
                        writers.setdefault(spec.ports[decl.port], []).append((spec, ancestors))
        seeded = {normalise_key(key) for key in self.seeded_keys}
        written = set(writes) | seeded
        # A broken leaf (or a bad task parameter it takes) writes nothing: its readers' problems follow from it.
        follow_on = bool(self.problems) or self.others_failed
        for spec, ancestors in leaves:
            too_early: list[tuple] = []  # port, key, writer, the node where they meet, their branches under it
            for decl in spec.leaf_cls.PORTS:
                key = spec.ports.get(decl.port)
                if key is None or not isinstance(decl, Read) or key in seeded:
                    continue
                others = [(w, a) for w, a in writers.get(key, ()) if w is not spec]
                if not others:
                    if not decl.optional:
                        self.problems.append(Problem(
                            spec.port_where.get(decl.port, spec.where), spec.path,
                            f"blackboard key read that nothing writes (port {decl.port!r})",
                            "a key written by a leaf or seeded by the task", repr(key.lstrip("/")),
                            (suggest(key, written) or "").lstrip("/") or None, follow_on=follow_on))
                    continue
                if any(order[id(w)] < order[id(spec)] for w, _ in others):
                    continue
                meetings = [(_meeting((*ancestors, spec), (*a, w)), w, a) for w, a in others]
                if any(kind in ("selector", "parallel") for (kind, *_), _, _ in meetings):
                    continue
                (_, node, own, theirs), writer, _ = meetings[0]
                too_early.append((decl.port, key, writer, node, own, theirs))
            if too_early:
                self.problems.append(self._read_too_early(spec, too_early, follow_on))
        return reads, writes

    def _read_too_early(self, spec: _Spec, too_early: list, follow_on: bool) -> Problem:
        """One problem for a leaf whose reads all come before their writers (in one sequence)."""
        port, key, writer, node, own, theirs = too_early[0]
        below = writer.path[len(node.path) + 1:] if writer.path.startswith(node.path + "/") else writer.path
        found = f"{key.lstrip('/')!r} (port {port!r}) written only later, by {writer.kind} at {below}"
        if len(too_early) > 1:
            found += f"; also read too early: port{'s' if len(too_early) > 2 else ''} " + ", ".join(
                repr(p) for p, *_ in too_early[1:])
        if own is spec:
            reader = f"{spec.kind} {spec.name!r}"
        else:
            reader = f"{own.name!r} (which holds {spec.kind} {spec.name!r})"
        hint = f"in sequence {node.name!r}, move {reader} after {theirs.name!r}"
        return Problem(spec.where, spec.path, "blackboard key read before any node can have written it",
                       "a node that writes it earlier in tick order (sequences run in order), or a key "
                       "seeded by the task", found, follow_on=follow_on, hint=hint)


def _meeting(reader: tuple[_Spec, ...], writer: tuple[_Spec, ...]) -> tuple[str, _Spec, _Spec, _Spec]:
    """Where two different leaves meet, each given as its ancestors then itself: (the meeting node's
    kind, the node, the reader's branch under it, the writer's branch under it). Two leaves meet in a
    composite (a decorator has one child)."""
    depth = 0
    while reader[depth] is writer[depth]:
        depth += 1
    node = reader[depth - 1]
    return node.kind, node, reader[depth], writer[depth]


def _value_problem(param: Param, value: Any, what: str, expected: str, wrong: str = "mistyped") -> tuple[str, str]:
    """The message and expected text for a value its declaration refuses: a number outside the bounds
    is ``... out of range`` (expected ``MIN-MAX``), anything else ``mistyped ...`` (or ``bad ...``)."""
    if param.out_of_range(value):
        return f"{what} out of range", param.range_expected()
    return f"{wrong} {what}", expected


# -- building ----------------------------------------------------------------------------------------

def _build(spec: _Spec, stand_ins: bool | StandInFactory) -> py_trees.behaviour.Behaviour:
    if spec.category == "leaf":
        cls = spec.leaf_cls
        assert cls is not None
        if stand_ins and not cls.builtin:
            if callable(stand_ins):
                node = stand_ins(spec.path, cls, dict(spec.params), dict(spec.ports))
            else:
                node = stand_in_class(cls)(spec.name, spec.params, spec.ports)
        else:
            node = cls(spec.name, spec.params, spec.ports)
    else:
        children = [_build(child, stand_ins) for child in spec.children]
        kind = KINDS[spec.kind]
        node = kind.build(spec.name, children if kind.category == "composite" else children[0], spec.options)
    node.path = spec.path
    return node


def _load(entry: Path, registry: Registry | None, parameters: Mapping[str, Any] | None,
          context: Mapping[str, Any] | None, seeded_keys: Iterable[str], stand_ins: bool | StandInFactory,
          preloaded: Mapping[Path, Any] | None = None, parameter_sources: Mapping[str, Where] | None = None,
          others_failed: bool = False, read_by_task: Iterable[str] | None = None) -> Tree:
    loader = _Loader(registry or REGISTRY, parameters or {}, context, seeded_keys, preloaded, parameter_sources,
                     others_failed)
    if not entry.is_file() and entry not in loader.preloaded:
        what = ("is a directory" if entry.is_dir() else "is not a regular file (a device or a pipe)" if entry.exists()
                else "does not exist")
        loader.problem(Where(_display(entry), 0, 0), "", f"tree file {what}", "an existing tree file",
                       repr(_display(entry)))
        raise TreeError(loader.problems)
    spec = loader.instantiate(entry, {}, None, Where(_display(entry), 1, 1), "", None, _display(entry))
    reads: dict[str, list[str]] = {}
    writes: dict[str, list[str]] = {}
    if spec is not None:
        reads, writes = loader.check_data_flow(spec)
    if read_by_task is not None and not loader.problems and not others_failed:
        loader.unused_parameters(read_by_task)  # a broken tree cannot tell what it would have used
    if loader.problems or spec is None:
        problems = in_file_order(dedupe(loader.problems)) or [Problem(Where(_display(entry), 1, 1), "", "empty tree",
                                                       "a root node", "nothing")]
        raise TreeError(problems)
    root = _build(spec, stand_ins)
    nodes = {getattr(node, "path"): node for node in _depth_first(root)}
    files = [path for path, tree in loader.cache.items() if tree is not None]
    return Tree(root, nodes, reads, writes, files)


def _depth_first(node: py_trees.behaviour.Behaviour) -> Iterable[py_trees.behaviour.Behaviour]:
    yield node
    for child in node.children:
        yield from _depth_first(child)


def load_tree(path: str | Path, *, registry: Registry | None = None, parameters: Mapping[str, Any] | None = None,
              context: Mapping[str, Any] | None = None, seeded_keys: Iterable[str] = (),
              stand_ins: bool | StandInFactory = False, parameter_sources: Mapping[str, Where] | None = None,
              others_failed: bool = False, read_by_task: Iterable[str] | None = None) -> Tree:
    """Load, expand and check a tree file, then build it.

    Args:
        path: the tree file.
        registry: leaf kinds (default: the global :data:`~executive.trees.registry.REGISTRY`).
        parameters: task-wide parameters, usable as ``{name}`` in every file.
        context: lists for ``for_each`` by name (e.g. ``{"stations": [...]}``); None means unknown
            (``for_each`` over a named list then expands to nothing, without an error).
        seeded_keys: blackboard keys the task writes before the first tick.
        stand_ins: True replaces every registered (non built-in) leaf by a RUNNING :class:`StandIn`
            with the same ports; a callable ``(path, cls, params, ports) -> Behaviour`` picks its own.
        parameter_sources: where each task parameter was written; a bad one is reported there.
        others_failed: the task's other files had problems: a key nothing writes is a follow-on one.
        read_by_task: the task parameters the job reads itself; given, every other task parameter must
            be used by a tree file (as ``{name}`` or a declared tree parameter), else it is a problem.

    Raises:
        TreeError: listing every problem found.
    """
    return _load(Path(path).resolve(), registry, parameters, context, seeded_keys, stand_ins,
                 parameter_sources=parameter_sources, others_failed=others_failed, read_by_task=read_by_task)


def loads_tree(text: str, *, base_dir: str | Path = ".", file: str = "<tree>.yaml",
               registry: Registry | None = None, parameters: Mapping[str, Any] | None = None,
               context: Mapping[str, Any] | None = None, seeded_keys: Iterable[str] = (),
               stand_ins: bool | StandInFactory = False) -> Tree:
    """Like :func:`load_tree` for YAML text; subtree files resolve from ``base_dir``."""
    entry = (Path(base_dir) / file).resolve()
    try:
        doc = yamlsource.loads(text, _display(entry))
    except SourceError as error:
        raise TreeError([Problem(error.where, "", "unreadable tree", "a YAML tree", error.detail)]) from None
    return _load(entry, registry, parameters, context, seeded_keys, stand_ins, {entry: doc})
