"""The executive's rooms and the one direction imports flow between them, read from the source with ``ast``.

Every ``import`` counts, at module level or inside a function (a lazy import that gets round a cycle
is still the cycle), and so does ``importlib.import_module("executive....")`` with a literal name.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: The rooms in import order: a room may import only rooms before it in this list (and itself).
ROOMS = ["trees", ("leaves", "faults"), "journal", "run", ("view", "campaign"), "testing"]
#: Modules above every room: the command line may import any room, and no room may import it.
FRONT_DOOR = {"executive.cli"}
RANK = {}
for rank, entry in enumerate(ROOMS):
    for room in (entry,) if isinstance(entry, str) else entry:
        RANK[room] = rank


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def modules(package: str) -> dict[str, Path]:
    return {module_name(p): p for p in sorted((ROOT / package).rglob("*.py"))}


def imported_names(path: Path, name: str) -> set[str]:
    """Every module name the file imports (relative imports resolved), anywhere in it."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    is_package = path.name == "__init__.py"
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = name.split(".") if is_package else name.split(".")[:-1]
                base = base[: len(base) - (node.level - 1)]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            found.add(module)
            found.update(f"{module}.{alias.name}" for alias in node.names)  # `from pkg import submodule`
        elif (isinstance(node, ast.Call) and getattr(node.func, "attr", getattr(node.func, "id", "")) == "import_module"
              and node.args and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str)):
            found.add(node.args[0].value)
    return found


EXECUTIVE = modules("executive")


def graph() -> dict[str, set[str]]:
    """Module -> the executive modules it imports (a name that is a package means its __init__)."""
    out = {}
    for name, path in EXECUTIVE.items():
        targets = set()
        for imported in imported_names(path, name):
            while imported and imported not in EXECUTIVE:
                imported = imported.rpartition(".")[0]
            if imported and imported != name and imported != "executive":
                targets.add(imported)
        out[name] = targets
    return out


def room(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and module not in FRONT_DOOR else None


def test_every_module_is_in_a_room():
    """executive/ holds only its rooms (and the package's own __init__)."""
    loose = [m for m in EXECUTIVE if m != "executive" and m not in FRONT_DOOR and room(m) not in RANK]
    assert not loose, f"modules outside the rooms {sorted(RANK)}: {loose}"


def test_each_room_opens_with_a_docstring_that_says_what_it_may_import():
    """Each room's __init__ says what it holds and what it may import."""
    for name in RANK:
        path = ROOT / "executive" / name / "__init__.py"
        doc = ast.get_docstring(ast.parse(path.read_text(encoding="utf-8"))) or ""
        assert len(doc.splitlines()) >= 2, f"{path}: expected a docstring of a few lines"
        assert "import" in doc, f"{path}: the docstring should say what the room may import"


def test_imports_flow_one_way_between_rooms():
    """A room imports only the rooms before it in ROOMS (trees, leaves|faults, journal, run, view|campaign,
    testing); none imports the command line."""
    wrong = []
    for module, targets in graph().items():
        here = room(module)
        wrong += [f"{module} imports the command line {t}" for t in targets if t in FRONT_DOOR]
        if module in FRONT_DOOR:
            continue
        for target in targets:
            there = room(target)
            if here is None or there is None or here == there:
                continue
            if RANK[there] >= RANK[here]:
                wrong.append(f"{module} imports {target} ({here} may not import {there})")
    assert not wrong, "\n".join(wrong)


def test_no_import_cycle_between_modules():
    """No module reaches itself through imports (lazy imports inside functions included)."""
    edges = graph()
    cycles = []
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> None:
        state[node] = 1
        stack.append(node)
        for target in sorted(edges.get(node, ())):
            if state.get(target) == 1:
                cycles.append(" -> ".join(stack[stack.index(target):] + [target]))
            elif target not in state:
                visit(target)
        stack.pop()
        state[node] = 2

    for node in sorted(edges):
        if node not in state:
            visit(node)
    assert not cycles, "import cycles:\n" + "\n".join(cycles)


@pytest.mark.parametrize("forbidden", ["cv2", "rtde_control", "rtde_receive", "rtde_io"])
def test_the_executive_never_imports_cv2_or_rtde(forbidden):
    """executive/ speaks to cameras and arms only through skills."""
    users = [m for m, p in EXECUTIVE.items() if any(i.split(".")[0] == forbidden for i in imported_names(p, m))]
    assert not users, f"{forbidden} imported by {users}"


def test_skills_never_import_the_executive():
    """Data flows one way: the skill libraries work without the executive."""
    users = [m for m, p in modules("skills").items() if any(i.split(".")[0] == "executive" for i in imported_names(p, m))]
    assert not users, f"skills modules importing the executive: {users}"


def test_leaves_do_not_import_the_job():
    """Leaves are thin: they never reach the job, the journal or the test API."""
    wrong = [f"{m} imports {t}" for m, ts in graph().items() if room(m) == "leaves"
             for t in ts if room(t) not in ("leaves", "trees")]
    assert not wrong, "\n".join(wrong)
