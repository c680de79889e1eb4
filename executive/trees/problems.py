"""Load-time problems: where, which node, what was expected and what was found, and a suggestion.

Loading a task or a tree collects every :class:`Problem` it finds and raises one :class:`TreeError`
holding them all, so a user fixes a file in one pass instead of one error per run.
"""

from __future__ import annotations

import dataclasses
import difflib
import sys
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from skills.yamlsource import Where, unquoted_number_note


@dataclass(frozen=True)
class Problem:
    """One thing wrong with an input file.

    Prints as ``file:line:col: message at node/path: expected X, found Y (did you mean 'Z'?)``.
    """

    where: Where
    path: str
    message: str
    expected: str = ""
    found: str = ""
    suggestion: str | None = None
    #: a problem that may only follow from another one (a key nothing writes, when the leaf that
    #: would write it is itself broken): listed after the root causes
    follow_on: bool = False
    #: how many other instances of one template (a subtree expanded per station) had the same problem
    repeats: int = 0
    #: what to do about it, when that is more than a closer name (``suggestion``)
    hint: str | None = None

    def __str__(self) -> str:
        text = f"{self.where}: {self.message}"
        if self.path:
            text += f" at {self.path}"
        if self.expected and self.found:
            text += f": expected {self.expected}, found {self.found}"
        elif self.expected or self.found:  # e.g. a hook's own message
            text += f": expected {self.expected}" if self.expected else f": {self.found}"
        if self.suggestion:
            text += f" (did you mean {self.suggestion!r}?)"
        if self.hint:
            text += f"; {self.hint}"
        if self.repeats:
            text += f"; the same in {self.repeats} other instance{'s' if self.repeats != 1 else ''}"
        if self.follow_on:
            text += " (perhaps because of the problems above)"
        return text


class TreeError(ValueError):
    """Loading failed; ``problems`` lists every problem found, root causes first, in file order."""

    def __init__(self, problems: Iterable[Problem]) -> None:
        self.problems = root_causes_first(problems)
        count = len(self.problems)
        lines = "\n".join(f"  {problem}" for problem in self.problems)
        super().__init__(f"{count} problem{'s' if count != 1 else ''}:\n{lines}")


def suggest(word: object, candidates: Iterable[str]) -> str | None:
    """The closest known name to ``word`` (difflib), or None when nothing is close."""
    if not isinstance(word, str):
        return None
    matches = difflib.get_close_matches(word, sorted(set(candidates)), n=1, cutoff=0.6)
    return matches[0] if matches else None


def dedupe(problems: Iterable[Problem]) -> list[Problem]:
    """One problem per template error seen in several subtree instances (the first kept, counting the
    others): the same message at the same file position is the same mistake, whatever instance-specific
    value (a station's code) it found."""
    first: dict[tuple, int] = {}
    out: list[Problem] = []
    for problem in problems:
        signature = (problem.where, problem.message, problem.expected) if problem.where.line > 0 else (
            problem.where, problem.message, problem.expected, problem.found)
        if signature in first:
            index = first[signature]
            out[index] = dataclasses.replace(out[index], repeats=out[index].repeats + 1)
            continue
        first[signature] = len(out)
        out.append(problem)
    return out


def root_causes_first(problems: Iterable[Problem]) -> list[Problem]:
    """The problems with the follow-on ones after the others (each group keeps its order)."""
    problems = list(problems)
    return [p for p in problems if not p.follow_on] + [p for p in problems if p.follow_on]


def in_file_order(problems: Iterable[Problem]) -> list[Problem]:
    """Sort by position within each file; files keep the order they were first reported in."""
    problems = list(problems)
    files: dict[str, int] = {}
    for problem in problems:
        files.setdefault(problem.where.file, len(files))
    return sorted(problems, key=lambda p: (files[p.where.file], p.where.line, p.where.column))


def describe(value: object) -> str:
    """A short 'found' text: the value and its YAML-ish type."""
    names = {bool: "boolean", int: "integer", float: "number", str: "string", type(None): "null"}
    kind = "list" if isinstance(value, list) else "mapping" if isinstance(value, dict) else None
    kind = kind or names.get(type(value)) or next(
        (name for kind_type, name in names.items() if isinstance(value, kind_type)), type(value).__name__)
    text = repr(value)
    if len(text) > 60:
        text = text[:57] + "..."
    if getattr(value, "written", None):  # an unquoted 040711, read as the octal number 16841
        return f"{text} ({kind}; {unquoted_number_note(value)})"
    return f"{text} ({kind})"


def plural(count: int, word: str, many: str | None = None) -> str:
    """``1 station``, ``3 stations``: the plural only when plural (``many`` for an irregular one)."""
    return f"{count} {word if count == 1 else many or word + 's'}"


def display_path(path: object) -> str:
    """A file name for messages: relative to the working directory when below it."""
    from pathlib import Path

    try:
        return str(Path(str(path)).resolve().relative_to(Path.cwd()))
    except (ValueError, OSError):
        return str(path)


def flag(option: str, value: object) -> Where:
    """The position of a problem on the command line: ``--set theta_deg=0`` (long values shortened)."""
    text = str(value)
    return Where(f"{option} {text if len(text) <= 60 else text[:40] + '...(' + str(len(text)) + ' characters)'}", 0, 0)


def print_problems(error: TreeError, source: str, stream: Any = None) -> None:
    """``run-tree: SOURCE: N problem(s)`` then one problem per line, root causes first (stderr)."""
    stream = stream or sys.stderr
    count = len(error.problems)
    print(f"run-tree: {source}: {count} problem{'s' if count != 1 else ''}", file=stream)
    for problem in error.problems:
        print(f"  {problem}", file=stream)
