"""Every command in README.md and docs/ runs as written; the pages tell no history and name no commit.

The conventions (docs/index.md, "Commands in these pages"):

- A fenced block marked ``sh`` holds commands, one per line (a line ending in ``\\`` goes on), run
  with bash from the root of a fresh copy of the repository. A page's commands run in page order in
  one copy, so a later command may use an earlier one's files. Each must exit 0, or the code a
  trailing ``# exit N`` names. Lines starting with ``#`` are comments.
- ``sh slow`` blocks run only under ``pytest -m slow`` (then with the rest of their page, in order).
- ``sh no-run`` blocks need a real cell, a camera or a running service, or install a package into the
  environment: never run, but marked.
- Any other block that looks like a shell (``bash``, ``shell``, ``console``, ``zsh``, or no language)
  is an error, and so is a command in an indented code block: every command is either run or marked.
- ``pip install`` is not run (it would change the environment these tests run in); each extra it
  names must exist in pyproject.toml. ``python -m pytest -q`` alone is the whole suite, this test
  among it: CI runs it, this test does not run it again.
- A block whose info string has ``file=PATH`` shows part of that file: its text must be in the file.
- A ``text output`` block shows what the sh block before it printed: its lines must appear in that
  output, in order (``...`` skips lines; a line ending in ``...`` matches by its beginning). After a
  block that did not run (``no-run``, or ``slow`` in the default run) it is not checked.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
COMMAND_PAGES = sorted([ROOT / "README.md", *(ROOT / "docs").rglob("*.md")])
PROSE_PAGES = sorted({*COMMAND_PAGES, ROOT / "CHANGELOG.md"})
SHELL_LANGUAGES = {"", "sh", "bash", "shell", "console", "zsh", "shell-session"}
MARKERS = {"slow", "no-run"}
TEXT_MARKERS = {"output"}
# Pages other parts of the documentation provide (generated, or written beside these): a link to one
# that does not exist yet is not an error; once it exists it is checked like every other.
PROVIDED_ELSEWHERE = {"docs/how-to/bring-up.md", "docs/how-to/write-a-leaf.md", "docs/examples/gauge_leaf"} | {
    f"docs/reference/{name}.md" for name in (
        "cli", "task-file", "tree-format", "leaves", "scene-file", "task-table", "calibration-file",
        "target-catalogue", "cameras", "faults-file", "journal-format", "error-model", "exit-codes")}
COPY_IGNORE = shutil.ignore_patterns(".git", "__pycache__", "*.egg-info", "runs", "out", "bench-out",
                                     ".pytest_cache", "*.pyc")
EXIT = re.compile(r"\s#\s*exit\s+(\d+)\s*$")
FENCE = re.compile(r"^(\s*)(`{3,}|~{3,})(.*)$")


@dataclass
class Block:
    page: Path
    line: int                     # of the opening fence, 1-based
    language: str
    words: list[str]              # the info string's other words
    text: str
    options: dict[str, str] = field(default_factory=dict)

    @property
    def where(self) -> str:
        page = self.page.relative_to(ROOT) if self.page.is_relative_to(ROOT) else self.page
        return f"{page}:{self.line}"


@dataclass
class Command:
    where: str
    text: str
    exit_code: int
    slow: bool


def blocks(page: Path) -> list[Block]:
    """The fenced code blocks of a Markdown page."""
    found, lines = [], page.read_text(encoding="utf-8").splitlines()
    k = 0
    while k < len(lines):
        match = FENCE.match(lines[k])
        if not match:
            k += 1
            continue
        indent, fence, info = match.groups()
        words = info.split()
        body, j = [], k + 1
        while j < len(lines) and not (lines[j].strip().startswith(fence) and lines[j].strip().strip(fence[0]) == ""):
            body.append(lines[j][len(indent):] if lines[j].startswith(indent) else lines[j])
            j += 1
        options = dict(w.split("=", 1) for w in words[1:] if "=" in w)
        found.append(Block(page, k + 1, words[0] if words else "", [w for w in words[1:] if "=" not in w],
                           "\n".join(body) + "\n", options))
        k = j + 1
    return found


def commands(block: Block) -> list[Command]:
    """The commands of an ``sh`` block, continuation lines joined, comments left out."""
    out, pending, start = [], "", 0
    for offset, line in enumerate(block.text.splitlines(), start=1):
        if not pending and (not line.strip() or line.lstrip().startswith("#")):
            continue
        if not pending:
            start = offset
        if line.endswith("\\"):
            pending += line[:-1] + " "
            continue
        text = pending + line
        pending = ""
        match = EXIT.search(text)
        out.append(Command(f"{block.where}+{start}", text, int(match.group(1)) if match else 0, "slow" in block.words))
    return out


def page_commands(page: Path, include_slow: bool) -> list[Command]:
    return [c for b in blocks(page) if b.language == "sh" and "no-run" not in b.words
            for c in commands(b) if include_slow or not c.slow]


def extras() -> set[str]:
    """The extras pyproject.toml declares (read by hand: tomllib needs Python 3.11)."""
    text = (ROOT / "pyproject.toml").read_text(encoding="utf-8")
    section = text.split("[project.optional-dependencies]", 1)[1].split("\n[", 1)[0]
    return set(re.findall(r"^([A-Za-z0-9_.-]+)\s*=", section, re.M))


def runnable(command: Command) -> str | None:
    """The part of the line this test runs (None: nothing): ``pip install`` parts are checked, not run."""
    parts = [p.strip() for p in command.text.split("&&")]
    kept = []
    for part in parts:
        if part.startswith("pip install"):
            for named in re.findall(r"\.\[([^\]]*)\]", part):
                unknown = {e.strip() for e in named.split(",")} - extras()
                assert not unknown, f"{command.where}: extra(s) {sorted(unknown)} not in pyproject.toml"
            continue
        if re.fullmatch(r"python -m pytest -q", part):
            continue  # the whole suite, this test among it
        kept.append(part)
    return " && ".join(kept) if kept else None


def fresh_copy(tmp_path: Path) -> Path:
    copy = tmp_path / "repo"
    shutil.copytree(ROOT, copy, ignore=COPY_IGNORE)
    return copy


def environment(copy: Path) -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(copy), *filter(None, [env.get("PYTHONPATH")])])
    env.pop("RUN_TREE_RUNS", None)  # journals go to the copy's runs/, as they would for a user
    env["PYTHONDONTWRITEBYTECODE"] = "1"
    return env


TIMESTAMP = re.compile(r"\d{8}T\d{6}Z")
HOME = "/home/me/station-align"  # what an absolute path into the repository reads like in a page


def shown_output_problems(block: Block, output: str, copy: Path) -> list[str]:
    """Where a ``text output`` block differs from what its commands printed.

    The block's lines must appear in the output in order; a line ``...`` skips output lines, a line
    ending in ``...`` matches any output line that starts with the rest. Journal timestamps and the
    repository's path are not compared."""
    def normal(text: str) -> str:
        return TIMESTAMP.sub("<time>", text.replace(str(copy), HOME)).rstrip()

    lines = [normal(line) for line in output.splitlines()]
    problems, position = [], 0
    for offset, wanted in enumerate(block.text.splitlines(), start=1):
        wanted = normal(wanted)
        if wanted == "..." or not wanted:
            continue
        prefix = wanted[:-3] if wanted.endswith("...") else None
        for k in range(position, len(lines)):
            if (lines[k].startswith(prefix) if prefix is not None else lines[k] == wanted):
                position = k + 1
                break
        else:
            problems.append(f"{block.where}+{offset}: shown output {wanted!r} is not in what the commands printed "
                            f"(after line {position})")
            break
    return problems


def run_page(page: Path, tmp_path: Path, include_slow: bool) -> None:
    """Run the page's commands in order in a fresh copy; check exit codes and the output it shows."""
    copy = fresh_copy(tmp_path)
    env = environment(copy)
    output: str | None = None  # what the last sh block that ran printed
    for block in blocks(page):
        if block.language == "text" and "output" in block.words:
            if output is not None:
                problems = shown_output_problems(block, output, copy)
                assert not problems, "\n".join(problems) + "\n--- printed:\n" + output[-3000:]
            continue
        if block.language != "sh":
            continue
        if "no-run" in block.words or ("slow" in block.words and not include_slow):
            output = None  # what it prints may be shown; it is not what the block before printed
            continue
        printed, ran = [], False
        for command in commands(block):
            line = runnable(command)
            if line is None:
                continue
            ran = True
            done = subprocess.run(["bash", "-c", line], cwd=copy, env=env, capture_output=True, text=True,
                                  timeout=1800)
            printed.append(done.stdout + done.stderr)
            if done.returncode != command.exit_code:
                tail = "\n".join((done.stdout + done.stderr).splitlines()[-25:])
                pytest.fail(f"{command.where}: `{command.text}` exited {done.returncode}, expected "
                            f"{command.exit_code}; its last output:\n{tail}")
        if ran:
            output = "".join(printed)


def _ids(pages: list[Path]) -> list[str]:
    return [str(p.relative_to(ROOT)) for p in pages]


PAGES_WITH_COMMANDS = [p for p in COMMAND_PAGES if page_commands(p, include_slow=False)]
PAGES_WITH_SLOW = [p for p in COMMAND_PAGES if any(c.slow for c in page_commands(p, include_slow=True))]


@pytest.mark.parametrize("page", PAGES_WITH_COMMANDS, ids=_ids(PAGES_WITH_COMMANDS))
def test_the_commands_of_a_page_run_as_written(page, tmp_path):
    """Every command of the page's ``sh`` blocks exits as it should, in a fresh copy of the repository."""
    run_page(page, tmp_path, include_slow=False)


@pytest.mark.slow
@pytest.mark.parametrize("page", PAGES_WITH_SLOW, ids=_ids(PAGES_WITH_SLOW))
def test_the_slow_commands_of_a_page_run_as_written(page, tmp_path):
    """The page again, its ``sh slow`` blocks included (a calibration, a campaign)."""
    run_page(page, tmp_path, include_slow=True)


class TestConventions:
    @pytest.mark.parametrize("page", COMMAND_PAGES, ids=_ids(COMMAND_PAGES))
    def test_every_shell_block_is_run_or_marked(self, page):
        """A block that looks like a shell is ``sh`` (run), ``sh slow`` or ``sh no-run``; no other marker."""
        bad = []
        for block in blocks(page):
            if block.language in SHELL_LANGUAGES and block.language != "sh":
                bad.append(f"{block.where}: a ```{block.language} block: mark it ```sh, ```sh slow or ```sh no-run "
                           f"(or ```text for output)")
            elif block.language == "text" and set(block.words) - TEXT_MARKERS:
                bad.append(f"{block.where}: unknown marker(s) {sorted(set(block.words) - TEXT_MARKERS)} on a text "
                           f"block; expected {sorted(TEXT_MARKERS)}")
            elif block.language == "sh" and set(block.words) - MARKERS:
                bad.append(f"{block.where}: unknown marker(s) {sorted(set(block.words) - MARKERS)}; "
                           f"expected {sorted(MARKERS)}")
        assert not bad, "\n".join(bad)

    @pytest.mark.parametrize("page", COMMAND_PAGES, ids=_ids(COMMAND_PAGES))
    def test_no_command_hides_outside_a_fenced_block(self, page):
        """Commands in indented code blocks or in text blocks would never be run: fence them as ``sh``."""
        looks_like_a_command = re.compile(r"^(?:\$ )?(?:run-tree|python|pip|ur-sim-\w+|mkdir|dask)\s")
        bad = []
        in_fence, previous_blank = False, True
        for number, line in enumerate(page.read_text(encoding="utf-8").splitlines(), start=1):
            if FENCE.match(line):
                in_fence = not in_fence
                previous_blank = False
                continue
            if not in_fence and line.startswith("    ") and previous_blank and looks_like_a_command.match(line.strip()):
                bad.append(f"{page.relative_to(ROOT)}:{number}: an indented command: put it in a ```sh block")
            previous_blank = not line.strip() or (previous_blank and line.startswith("    "))
        for block in blocks(page):
            if block.language == "text":
                for offset, line in enumerate(block.text.splitlines(), start=1):
                    if line.startswith("$ ") or re.match(r"^(?:run-tree|pip install|python) ", line):
                        bad.append(f"{block.where}+{offset}: a command in a ```text block: move it to ```sh")
        assert not bad, "\n".join(bad)

    @pytest.mark.parametrize("page", COMMAND_PAGES, ids=_ids(COMMAND_PAGES))
    def test_excerpts_are_part_of_their_file(self, page):
        """A block with ``file=PATH`` shows text that is in that file, as it is there."""
        bad = []
        for block in blocks(page):
            path = block.options.get("file")
            if path is None:
                continue
            target = ROOT / path
            if not target.is_file():
                bad.append(f"{block.where}: file={path} does not exist")
            elif block.text not in target.read_text(encoding="utf-8"):
                bad.append(f"{block.where}: the excerpt is not in {path} as written (the file changed?)")
        assert not bad, "\n".join(bad)

    def test_pip_lines_name_extras_that_exist(self):
        """Every ``pip install -e '.[EXTRA]'`` in the pages names an extra of pyproject.toml."""
        known, bad = extras(), []
        for page in COMMAND_PAGES:
            for number, line in enumerate(page.read_text(encoding="utf-8").splitlines(), start=1):
                for named in re.findall(r"pip install -e '?\.\[([^\]]*)\]", line):
                    unknown = {e.strip() for e in named.split(",")} - known
                    if unknown:
                        bad.append(f"{page.relative_to(ROOT)}:{number}: unknown extra(s) {sorted(unknown)}")
        assert not bad, "\n".join(bad)


class TestPages:
    @pytest.mark.parametrize("page", COMMAND_PAGES, ids=_ids(COMMAND_PAGES))
    def test_links_to_files_lead_somewhere(self, page):
        """A relative link names a file or folder of the repository (or a page another part of the docs provides)."""
        bad = []
        text = re.sub(r"```.*?```", "", page.read_text(encoding="utf-8"), flags=re.S)
        for target in re.findall(r"\]\(([^)\s]+)\)", text):
            if re.match(r"^[a-z]+:", target) or target.startswith("#"):
                continue
            path = (page.parent / target.split("#")[0]).resolve()
            relative = os.path.relpath(path, ROOT).replace(os.sep, "/")
            if not path.exists() and relative.rstrip("/") not in PROVIDED_ELSEWHERE:
                bad.append(f"{page.relative_to(ROOT)}: link to {target}: no such file")
        assert not bad, "\n".join(bad)

    @pytest.mark.parametrize("page", PROSE_PAGES, ids=_ids(PROSE_PAGES))
    def test_no_commit_is_named(self, page):
        """Users read what the project does, not which commit did it: no word of the pages is a commit."""
        if shutil.which("git") is None or not (ROOT / ".git").exists():
            pytest.skip("not a git checkout")
        words = set(re.findall(r"\b[0-9a-f]{7,40}\b", page.read_text(encoding="utf-8")))
        words = {w for w in words if re.search(r"[a-f]", w) and re.search(r"[0-9]", w)}
        commits = sorted(w for w in words if subprocess.run(["git", "cat-file", "-e", f"{w}^{{commit}}"], cwd=ROOT,
                                                            capture_output=True).returncode == 0)
        assert not commits, f"{page.relative_to(ROOT)} names commits: {', '.join(commits)}"

    @pytest.mark.parametrize("page", PROSE_PAGES, ids=_ids(PROSE_PAGES))
    def test_no_story_of_past_work(self, page):
        """The pages say what is, not how it came to be: no sessions, issue numbers or measured-on-commit notes."""
        story = re.compile(r"\b(?:this|last|previous|the previous) session\b|\bsession before\b|\bissue \d+\b"
                           r"|\bmeasured on (?:main|commit)\b|\bon commit\b", re.I)
        bad = [f"{page.relative_to(ROOT)}:{n}: {m.group(0)!r}"
               for n, line in enumerate(page.read_text(encoding="utf-8").splitlines(), start=1)
               for m in story.finditer(line)]
        assert not bad, "\n".join(bad)

    def test_the_readme_is_short(self):
        """The README is read in five minutes: at most 220 lines."""
        lines = (ROOT / "README.md").read_text(encoding="utf-8").count("\n")
        assert lines <= 220, f"README.md has {lines} lines; move detail to docs/"

    def test_the_readme_links_the_results(self):
        """Figures live in docs/results.md, made from bench JSON; the README links there."""
        assert "docs/results.md" in (ROOT / "README.md").read_text(encoding="utf-8")

    def test_the_changelog_is_in_released_versions(self):
        """The newest released version of the changelog is the package's version, and each has a date."""
        text = (ROOT / "CHANGELOG.md").read_text(encoding="utf-8")
        versions = re.findall(r"^## \[(\d+\.\d+\.\d+)\] - (\d{4}-\d{2}-\d{2})$", text, re.M)
        assert versions, "CHANGELOG.md: no '## [X.Y.Z] - YYYY-MM-DD' heading"
        package = re.search(r'^version = "([^"]+)"', (ROOT / "pyproject.toml").read_text(encoding="utf-8"), re.M)
        assert versions[0][0] == package.group(1), f"CHANGELOG.md's newest version {versions[0][0]} is not " \
                                                   f"pyproject.toml's {package.group(1)}"

    def test_the_results_page_is_made_from_the_bench_json(self):
        """docs/results.md is what ``python docs/make_results.py`` writes from bench/results/."""
        done = subprocess.run([sys.executable, "docs/make_results.py", "--check"], cwd=ROOT, capture_output=True,
                              text=True)
        assert done.returncode == 0, done.stderr + done.stdout


class TestTheConventionsThemselves:
    def test_blocks_and_commands_are_read_as_documented(self, tmp_path):
        """Markers, continuation lines, comments and expected exit codes are parsed as the docstring says."""
        page = tmp_path / "page.md"
        page.write_text("text\n\n```sh\n# a comment\nrun-tree --check a.yaml  # exit 2\npython x.py \\\n"
                        "  --json y\n```\n\n```sh slow\nrun-tree tasks/calibrate.yaml\n```\n\n"
                        "```sh no-run\nrun-tree t.yaml --robot ur://HOST\n```\n\n"
                        "```python file=x.py\nx = 1\n```\n", encoding="utf-8")
        found = blocks(page)
        assert [(b.language, b.words, b.options) for b in found] == [
            ("sh", [], {}), ("sh", ["slow"], {}), ("sh", ["no-run"], {}), ("python", [], {"file": "x.py"})]
        first = commands(found[0])
        assert [(c.text, c.exit_code, c.slow) for c in first] == [
            ("run-tree --check a.yaml  # exit 2", 2, False), ("python x.py    --json y", 0, False)]
        assert [c.text for c in page_commands(page, include_slow=True)][-1] == "run-tree tasks/calibrate.yaml"
        assert len(page_commands(page, include_slow=False)) == 2

    def test_pip_parts_are_checked_not_run(self):
        """``pip install -e . && run-tree X`` runs ``run-tree X``; the full suite is not run from here."""
        assert runnable(Command("x", "pip install -e . && run-tree tasks/line3.yaml", 0, False)) == "run-tree tasks/line3.yaml"
        assert runnable(Command("x", "pip install -e '.[test]' && python -m pytest -q", 0, False)) is None
        assert runnable(Command("x", "python -m pytest -q docs/examples/t.py", 0, False)) == "python -m pytest -q docs/examples/t.py"
        with pytest.raises(AssertionError, match="not in pyproject.toml"):
            runnable(Command("x", "pip install -e '.[nonesuch]'", 0, False))

    def test_shown_output_is_compared_line_by_line(self, tmp_path):
        """Shown lines appear in order; '...' skips; a trailing '...' matches a beginning; timestamps do not count."""
        page = tmp_path / "page.md"
        page.write_text("```text output\nline3: seed 3\n...\njournal: runs/line3-20261224T184421Z.jsonl\n"
                        "done in ...\n```\n", encoding="utf-8")
        block = blocks(page)[0]
        printed = "line3: seed 3\nsearch: 3 views\njournal: runs/line3-20990101T000000Z.jsonl\ndone in 9.3 s\n"
        assert shown_output_problems(block, printed, tmp_path) == []
        problems = shown_output_problems(block, printed.replace("seed 3", "seed 4"), tmp_path)
        assert len(problems) == 1 and "'line3: seed 3' is not in what the commands printed" in problems[0]

    def test_output_shown_after_a_block_not_run_is_not_checked(self, tmp_path):
        """Output shown after an ``sh no-run`` block (or, in the default run, an ``sh slow`` one) is not compared
        with what an earlier block printed; output shown after a block that ran is."""
        page = tmp_path / "page.md"
        page.write_text("```sh\necho ran\n```\n\n```text output\nran\n```\n\n"
                        "```sh no-run\nrun-tree tasks/my_cell.yaml --robot ur://HOST\n```\n\n"
                        "```text output\nmy_cell: seed 3, 3 stations\n```\n\n"
                        "```sh slow\necho slow\n```\n\n```text output\nslow\n```\n", encoding="utf-8")
        run_page(page, tmp_path / "default", include_slow=False)
        run_page(page, tmp_path / "slow", include_slow=True)
        page.write_text(page.read_text(encoding="utf-8").replace("echo slow", "echo fast"), encoding="utf-8")
        with pytest.raises(AssertionError, match="shown output 'slow' is not in what the commands printed"):
            run_page(page, tmp_path / "fast", include_slow=True)
