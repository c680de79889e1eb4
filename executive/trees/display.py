"""Show a loaded tree: text for the console (with a legend), dot (and svg when graphviz is installed) for files."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import py_trees


#: py_trees' glyphs (its ASCII set) by node family, and what each means, for the legend.
GLYPHS = (
    (py_trees.composites.Sequence, "{-}", "sequence", "ticks its children in order while they succeed"),
    (py_trees.composites.Selector, "{o}", "selector", "ticks its children in order until one does not fail"),
    (py_trees.composites.Parallel, "/_/", "parallel", "ticks every child every tick"),
    (py_trees.decorators.Decorator, "-^-", "decorator", "changes how its one child runs or what it returns"),
    (py_trees.behaviour.Behaviour, "-->", "leaf", "does the work: NAME: SKILL (parameters, defaults left out)"),
)
# A decorator's options, read back from py_trees' attributes: kind -> ((option, attribute), ...).
_DECORATOR_OPTIONS = {"Retry": (("n", "num_failures"),), "Repeat": (("n", "num_success"),),
                      "ClockTimeout": (("seconds", "seconds"),)}
_KIND_NAMES = {"Retry": "retry", "Repeat": "repeat", "ClockTimeout": "timeout", "Inverter": "inverter",
               "OneShot": "one_shot", "FailureIsSuccess": "force_success", "SuccessIsFailure": "force_failure"}


def _glyph(node: py_trees.behaviour.Behaviour) -> str:
    return next(glyph for kind, glyph, _, _ in GLYPHS if isinstance(node, kind))


def _value(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)


def node_details(node: py_trees.behaviour.Behaviour) -> str:
    """What a node is beyond its name: a leaf's skill and the parameters set to other than their
    defaults (and ports the tree must map), a decorator's kind and options, a composite's memory
    when off."""
    if isinstance(node, py_trees.decorators.Decorator):
        kind = type(node).__name__
        options = [f"{option}={_value(getattr(node, attribute))}" for option, attribute in _DECORATOR_OPTIONS.get(kind, ())
                   if hasattr(node, attribute)]
        return " ".join([_KIND_NAMES.get(kind, kind), *options])
    if isinstance(node, py_trees.composites.Composite):
        return "" if getattr(node, "memory", True) else "memory=false"
    skill = getattr(type(node), "skill", "") or type(node).__name__
    params = getattr(node, "params", {})
    shown = [f"{param.name}={_value(params[param.name])}" for param in getattr(type(node), "PARAMS", ())
             if param.name in params and (param.required or params[param.name] != param.default)]
    shown += [f"{decl.port}={node.keys[decl.port].lstrip('/')}" for decl in getattr(type(node), "PORTS", ())
              if decl.default_key is None and decl.port in getattr(node, "keys", {})]
    return f"{skill}" + (f" ({', '.join(shown)})" if shown else "")


def show_tree(root: py_trees.behaviour.Behaviour, show_status: bool = False, legend: bool = True) -> str:
    """The expanded tree, one node a line: py_trees' glyph, the name, then what the node is (a leaf's
    skill and parameters as set, a decorator's options), and a legend of the glyphs.

    ``show_status`` keeps py_trees' own rendering (glyphs and statuses, no details).
    """
    if show_status:
        return py_trees.display.unicode_tree(root, show_status=True)
    lines: list[str] = []

    def visit(node: py_trees.behaviour.Behaviour, depth: int) -> None:
        details = node_details(node)
        lines.append(f"{'    ' * depth}{_glyph(node)} {node.name}" + (f": {details}" if details else ""))
        for child in node.children:
            visit(child, depth + 1)

    visit(root, 0)
    if legend:
        lines += ["", "legend:"] + [f"  {glyph} {name:<10} {meaning}" for _, glyph, name, meaning in GLYPHS]
    return "\n".join(lines)


def dot_text(root: py_trees.behaviour.Behaviour) -> str:
    """The tree in graphviz dot. Repeated names (one per station) keep plain labels."""
    graph = py_trees.display.dot_tree(root)
    for node in graph.get_nodes():
        # py_trees makes node ids unique by appending '*'; the label need not show that.
        label = node.get("label")
        if isinstance(label, str):
            node.set("label", label.replace("*", ""))
    graph.set_name(root.name.replace('"', ""))
    return graph.to_string()


def render_tree(root: py_trees.behaviour.Behaviour, file: str | Path) -> tuple[list[Path], str | None]:
    """Write ``FILE.dot`` (and ``FILE.svg`` when graphviz ``dot`` is on PATH).

    Args:
        file: the output name; a ``.dot`` or ``.svg`` suffix is replaced.

    Returns:
        the files written, and why there is no svg (with the command that makes it), or None.
    """
    file = Path(file)
    base = file.with_suffix("") if file.suffix in (".dot", ".svg") else file
    base.parent.mkdir(parents=True, exist_ok=True)
    dot_file = base.with_name(base.name + ".dot")
    dot_file.write_text(dot_text(root), encoding="utf-8")
    svg_file = base.with_name(base.name + ".svg")
    command = f"dot -Tsvg {dot_file} -o {svg_file}"
    dot = shutil.which("dot")
    if dot is None:
        return [dot_file], (f"no {svg_file}: Graphviz's dot was not found on PATH; install Graphviz "
                            f"(e.g. apt install graphviz), then run: {command}")
    try:
        subprocess.run([dot, "-Tsvg", str(dot_file), "-o", str(svg_file)], check=True, capture_output=True)
    except (subprocess.CalledProcessError, OSError) as error:
        detail = (getattr(error, "stderr", b"") or b"").decode(errors="replace").strip() or str(error)
        return [dot_file], f"no {svg_file}: Graphviz's dot failed ({detail.splitlines()[-1][:200]}); try: {command}"
    return [dot_file, svg_file], None
