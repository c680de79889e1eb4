"""Show a loaded tree: unicode text for the console, dot (and svg when graphviz is installed) for files."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import py_trees


def show_tree(root: py_trees.behaviour.Behaviour, show_status: bool = False) -> str:
    """The expanded tree as unicode art (py_trees.display.unicode_tree)."""
    return py_trees.display.unicode_tree(root, show_status=show_status)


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
