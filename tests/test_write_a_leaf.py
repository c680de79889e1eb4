"""docs/how-to/write-a-leaf.md and its example package docs/examples/gauge_leaf cannot drift apart: every excerpt
in the page is in the file it names, and every command in the page runs (in a copy of the example) and prints
what the page shows. The full run installs the package into a new virtual environment (slow); the fast one runs
the commands that need no installing, and tests/test_leaf_plugins.py fakes an installed package."""

from __future__ import annotations

import importlib.util
import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import executive.cli as cli
from executive.trees.registry import REGISTRY, load_plugins

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "how-to" / "write-a-leaf.md"
EXAMPLE = ROOT / "docs" / "examples" / "gauge_leaf"
BLOCK = re.compile(r"^```(\w+)([^\n]*)\n(.*?)^```", re.MULTILINE | re.DOTALL)


def page_blocks() -> list[tuple[str, list[str], str]]:
    """The page's fenced blocks in order: language, the info string's other words, body."""
    return [(lang, words.split(), body) for lang, words, body in BLOCK.findall(PAGE.read_text(encoding="utf-8"))]


def blocks(language: str) -> list[str]:
    return [body for lang, _, body in page_blocks() if lang == language]


def commands() -> list[tuple[str, list[str], bool]]:
    """The page's commands (one per line of its ``sh`` blocks, as tests/test_doc_commands.py reads them), each
    with the lines of the ``text output`` block after its block (for the block's last command) and whether its
    block is marked ``no-run``."""
    found: list[tuple[str, list[str], bool]] = []
    for lang, words, body in page_blocks():
        if lang == "sh":
            lines = [line for line in body.splitlines() if line.strip() and not line.lstrip().startswith("#")]
            found.extend((line, [], "no-run" in words) for line in lines)
        elif lang == "text" and "output" in words and found and not found[-1][1]:
            found[-1][1].extend(body.splitlines())
    return found


def expect_output(command: str, shown: list[str], output: str) -> None:
    """Every line the page shows is printed, in that order; ``...`` stands for any lines, and a line ending
    in ``...`` for any line starting with the rest."""
    lines = output.splitlines()
    at = 0
    for want in shown:
        if want == "...":
            continue
        prefix = want[:-3] if want.endswith("...") else None
        while at < len(lines) and not (lines[at].startswith(prefix) if prefix is not None else lines[at] == want):
            at += 1
        assert at < len(lines), f"`{command}` did not print {want!r} (in the page's order); it printed:\n{output}"
        at += 1


def copy_example(directory: Path) -> Path:
    """The example where the page's commands expect it (docs/examples/gauge_leaf below ``directory``),
    without build or cache leftovers of earlier runs."""
    shutil.copytree(EXAMPLE, directory / "docs" / "examples" / "gauge_leaf",
                    ignore=shutil.ignore_patterns("__pycache__", "build", "*.egg-info", ".pytest_cache"))
    return directory


def python_env() -> dict[str, str]:
    """The environment of a subprocess: this checkout's executive first on the path."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), *filter(None, [env.get("PYTHONPATH")])])
    return env


class TestThePage:
    def test_every_excerpt_is_in_the_file_it_names(self):
        """Each python, yaml and toml block starts with `# docs/examples/...`, and the rest is in that file."""
        checked = 0
        for language in ("python", "yaml", "toml"):
            for body in blocks(language):
                first, _, excerpt = body.partition("\n")
                assert first.startswith("# docs/examples/gauge_leaf/"), f"a {language} block names no file: {first!r}"
                text = (ROOT / first[2:]).read_text(encoding="utf-8")
                assert excerpt in text, f"the page's excerpt of {first[2:]} is not in the file"
                checked += 1
        assert checked >= 6

    def test_the_commands_are_run_tree_python_and_pip(self):
        """The page's commands use only the programs the tests know how to run; from `pip install` on they are
        marked ``no-run`` (they would change the environment), and none before it is."""
        found = commands()
        programs = [shlex.split(command)[0] for command, _, _ in found]
        assert set(programs) == {"run-tree", "python", "pip"}
        first_pip = programs.index("pip")
        assert first_pip > 0  # something runs before installing (the fast test runs that part)
        assert [no_run for _, _, no_run in found] == [k >= first_pip for k in range(len(found))]

    def test_every_command_shows_its_output(self):
        """Each ``sh`` block of the page has one command and a ``text output`` block after it."""
        assert all(shown for _, shown, _ in commands())


@pytest.fixture
def forget_gauge_leaf():
    """The example's leaf, imported here from a temporary copy, is forgotten afterwards."""
    load_plugins()
    yield
    REGISTRY.remove("read_gauge")
    for name in [name for name in sys.modules if name == "gauge_leaf" or name.startswith("gauge_leaf.")]:
        del sys.modules[name]


def test_the_commands_before_installing(tmp_path, monkeypatch, capsys, forget_gauge_leaf):
    """Up to `pip install` (the blocks not marked ``no-run``): run-tree --skills, --check and the run (in this
    process), the example's tests."""
    monkeypatch.chdir(copy_example(tmp_path))
    ran = 0
    for command, shown, no_run in commands():
        program, *args = shlex.split(command)
        if no_run:
            break
        if program == "run-tree":
            code = cli.main(args)
            captured = capsys.readouterr()
            output = captured.out + captured.err
        else:
            result = subprocess.run([sys.executable, *args, "-p", "no:cacheprovider"], capture_output=True, text=True,
                                    env=python_env(), timeout=300)
            code, output = result.returncode, result.stdout + result.stderr
        assert code == 0, f"`{command}` exited {code}:\n{output}"
        expect_output(command, shown, output)
        ran += 1
    assert ran == 4


def offline_wheel_builds() -> bool:
    """setuptools builds a wheel without downloading anything: it has bdist_wheel (>= 70.1) or wheel is there."""
    import setuptools

    major, minor = (int(part) for part in setuptools.__version__.split(".")[:2])
    return (major, minor) >= (70, 1) or importlib.util.find_spec("wheel") is not None


@pytest.mark.slow
@pytest.mark.skipif(not offline_wheel_builds(), reason="building the example offline needs setuptools >= 70.1 or "
                                                        "wheel (pip install wheel; the test extra has it)")
def test_every_command_in_a_new_environment(tmp_path):
    """Every command of the page, in order, in a new virtual environment: the package installs, its entry
    point makes read_gauge known to --skills and to a task without `leaves:`, and the tree runs."""
    work = copy_example(tmp_path / "work")
    venv = tmp_path / "venv"
    # The system's packages (station-align's dependencies, pip, setuptools): nothing is downloaded.
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", "--system-site-packages", str(venv)], check=True)
    python = str(venv / "bin" / "python")
    programs = {"run-tree": [python, "-m", "executive.cli"], "python": [python],
                # --no-deps: station-align is this checkout (PYTHONPATH); no isolation, no index: offline
                "pip": [python, "-m", "pip", "--disable-pip-version-check"]}
    for command, shown, _ in commands():
        program, *args = shlex.split(command)
        if program == "pip":
            args = [*args, "--no-deps", "--no-build-isolation", "--no-index", "--no-cache-dir"]
        if program == "python":
            args = [*args, "-p", "no:cacheprovider"]
        result = subprocess.run([*programs[program], *args], cwd=work, capture_output=True, text=True,
                                env=python_env(), timeout=300)
        output = result.stdout + result.stderr
        assert result.returncode == 0, f"`{command}` exited {result.returncode}:\n{output}"
        assert "Traceback" not in output
        expect_output(command, shown, output)
    installed = subprocess.run([python, "-c", "import gauge_leaf; print(gauge_leaf.__file__)"], cwd=tmp_path,
                               capture_output=True, text=True, env=python_env(), check=True)
    assert Path(installed.stdout.strip()).is_relative_to(venv)  # the run used the installed copy
