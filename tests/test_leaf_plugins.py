"""Leaves from outside the package: installed leaf packages (entry points of ``station_align.leaves``) and a
task's own modules (``leaves:``), listed by --skills with their origin, checked by --check, usable in trees."""

from __future__ import annotations

import sys
import textwrap
from pathlib import Path

import pytest
from py_trees.common import Status

import executive.cli as cli
import executive.trees.prepare as prepare_module
from executive.testing import Harness
from executive.trees.prepare import TaskHooks, load_task_leaves, prepare
from executive.trees.problems import TreeError
from executive.trees.registry import ENTRY_POINT_GROUP, REGISTRY, PluginError, load_entry_points, load_plugins
from executive.trees.task import load_task

SAFETY = ("{workspace_mm: {min: [-1400, -1400, -200], max: [1400, 1400, 1600]}, max_step_mm: 600, "
          "max_step_deg: 60, max_speed_mm_s: 250, max_acc_mm_s2: 1000}")

#: A leaf module as a user writes one: counts ticks, then writes how many it took.
COUNTER_LEAVES = '''
from py_trees.common import Status

from executive.trees.registry import Leaf, Param, Write, register


@register("{name}")
class CountTicks(Leaf):
    """Run for `ticks` ticks, then write how many it counted."""

    PARAMS = (Param("ticks", int, 3, "", "how many ticks to run", minimum=1, maximum=100),)
    PORTS = (Write("count", "counter/count", "the ticks counted"),)

    def initialise(self):
        self.counted = 0

    def update(self):
        self.counted += 1
        if self.counted < self.params["ticks"]:
            return Status.RUNNING
        self.write("count", self.counted)
        return Status.SUCCESS
'''


def write(path: Path, text: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(textwrap.dedent(text).lstrip("\n"), encoding="utf-8")
    return path


@pytest.fixture
def cleanup(monkeypatch):
    """The job's leaves and default hooks; afterwards, forget the leaves and modules a test brought in."""
    load_plugins(group=None)
    monkeypatch.setattr(prepare_module, "_hooks", TaskHooks())
    names, modules = set(REGISTRY.names()), set(sys.modules)
    yield
    for name in set(REGISTRY.names()) - names:
        REGISTRY.remove(name)
    for module in set(sys.modules) - modules:
        del sys.modules[module]


def task_file(directory: Path, leaves: str | None, skill: str = "count_ticks", params: str = "{ticks: 3}") -> Path:
    """A simulated-cell task whose tree is one leaf (``skill``), with ``leaves: LEAVES`` when given."""
    write(directory / "count.tree.yaml", f"""
        format: tree/1
        root:
          {skill}: count
          params: {params}
          ports: {{count: "station/count"}}
        """)
    lines = ["format: task/1", "name: count", "tree: count.tree.yaml", "cell: {kind: sim, seed: 1}",
             f"safety: {SAFETY}"]
    if leaves is not None:
        lines.insert(3, f"leaves: {leaves}")
    return write(directory / "count.yaml", "\n".join(lines) + "\n")


class TestTaskLeaves:
    """``leaves: [my_leaves.py]`` and ``leaves: [mycell.leaves]`` in a task file."""

    def test_a_local_file_is_listed_checked_and_runs(self, tmp_path, cleanup, capsys):
        """A .py file beside the task: --skills names it with the task's line, --check passes, the tree runs."""
        write(tmp_path / "my_leaves.py", COUNTER_LEAVES.format(name="count_ticks"))
        task = task_file(tmp_path, "[my_leaves.py]")
        assert cli.main(["--skills", str(task)]) == 0
        out = capsys.readouterr().out
        assert "\ncount_ticks: Run for `ticks` ticks, then write how many it counted.\n" in "\n" + out
        assert f"  from: {tmp_path / 'my_leaves.py'}, named in {task}:4 (leaves:)\n" in out
        assert "  param ticks: integer in [1, 100], default 3. how many ticks to run" in out
        assert "\nwait: " in out and "  from: built-in" in out  # everything else is still listed
        assert cli.main(["--check", str(task)]) == 0
        assert "ok (1 node from 1 tree file)" in capsys.readouterr().out
        harness = Harness.from_task(task, backends="none")
        assert harness.tick(2) == Status.RUNNING
        assert harness.tick() == Status.SUCCESS
        harness.expect_blackboard("station/count", 3)

    def test_a_module_name_beside_the_task(self, tmp_path, cleanup, capsys):
        """A module name is imported from the Python path, then from beside the task file."""
        write(tmp_path / "mycell" / "__init__.py", "")
        write(tmp_path / "mycell" / "leaves.py", COUNTER_LEAVES.format(name="count_ticks"))
        task = task_file(tmp_path, "[mycell.leaves]")
        assert str(tmp_path) not in sys.path
        assert cli.main(["--skills", str(task)]) == 0
        assert f"  from: mycell.leaves, named in {task}:4 (leaves:)" in capsys.readouterr().out
        assert str(tmp_path) not in sys.path  # only while importing
        prepared = prepare(task)
        assert type(prepared.tree.find("count")).__module__ == "mycell.leaves"

    def test_leaves_are_checked_like_the_jobs(self, tmp_path, cleanup, capsys):
        """A tree giving the task's leaf a bad parameter fails --check with the declared range."""
        write(tmp_path / "my_leaves.py", COUNTER_LEAVES.format(name="count_ticks"))
        task = task_file(tmp_path, "[my_leaves.py]", params="{ticks: 0, tick: 2}")
        assert cli.main(["--check", str(task)]) == 2
        err = capsys.readouterr().err
        assert "Traceback" not in err
        assert f"{tmp_path / 'count.tree.yaml'}:4:19: parameter 'ticks' of 'count_ticks' out of range at count: " \
               "expected 1-100, found 0 (integer)" in err
        assert "unknown parameter of 'count_ticks' at count: expected one of ticks, found 'tick' (did you mean 'ticks'?)" in err

    def test_a_missing_file_is_a_problem_at_the_tasks_line(self, tmp_path, cleanup, capsys):
        """A leaves file that does not exist: the task's file:line, expected, found, the closest file."""
        write(tmp_path / "my_leaves.py", COUNTER_LEAVES.format(name="count_ticks"))
        task = task_file(tmp_path, "[my_leafs.py]")
        assert cli.main(["--check", str(task)]) == 2
        err = capsys.readouterr().err
        assert "Traceback" not in err
        assert (f"{task}:4:10: leaves file does not exist: expected an existing .py file (relative to the task file), "
                "found 'my_leafs.py' (did you mean 'my_leaves.py'?)") in err
        assert cli.main(["--skills", str(task)]) == 2  # --skills with the task says the same
        assert "leaves file does not exist" in capsys.readouterr().err

    @pytest.mark.parametrize(("leaves", "message"), [
        ("my_leaves.py", "4:9: bad leaves: expected a list, each a .py file (relative to the task file) or a module "
                         "name such as 'mycell.leaves', found 'my_leaves.py' (string)"),
        ("[42]", "4:10: bad leaves entry: expected a .py file (relative to the task file) or a module name such as "
                 "'mycell.leaves', found 42 (integer)"),
        ("[my-cell.leaves]", "4:10: bad leaves entry: expected a .py file"),
        ("[.]", "4:10: bad leaves entry: expected a .py file"),
    ])
    def test_bad_leaves_values(self, tmp_path, cleanup, leaves, message):
        """The key's value is validated like the other task keys, at its line and column."""
        task = task_file(tmp_path, leaves)
        with pytest.raises(TreeError) as info:
            load_task(task)
        assert f"{task}:{message}" in str(info.value)

    def test_a_mistyped_key_suggests_leaves(self, tmp_path, cleanup):
        """`leaf:` is an unknown task key, with `leaves` suggested."""
        task = task_file(tmp_path, "[my_leaves.py]")
        task.write_text(task.read_text().replace("leaves:", "leafs:"))
        with pytest.raises(TreeError, match=r"found 'leafs' \(did you mean 'leaves'\?\)"):
            load_task(task)

    def test_bad_declarations_are_a_problem_at_the_tasks_line(self, tmp_path, cleanup, capsys):
        """A leaf whose declarations are malformed: the task line, the module's line and what is wrong."""
        bad = COUNTER_LEAVES.format(name="count_ticks").replace('Param("ticks", int, 3,', 'Param("ticks", int, "three",')
        write(tmp_path / "bad_leaves.py", bad)
        task = task_file(tmp_path, "[bad_leaves.py]")
        assert cli.main(["--check", str(task)]) == 2
        err = capsys.readouterr().err
        assert "Traceback" not in err
        assert (f"{task}:4:10: cannot import leaf module 'bad_leaves.py': expected a module whose @register(...) leaves "
                f"load, found {tmp_path / 'bad_leaves.py'}:6: ValueError: ") in err
        assert "CountTicks.PARAMS: default of 'ticks': expected integer in [1, 100], found 'three'" in err

    @pytest.mark.parametrize(("source", "found"), [
        ("import no_such_driver\n", "ModuleNotFoundError: No module named 'no_such_driver'"),
        ("def broken(:\n", "SyntaxError: "),
        ("x = 1\n", None),
    ])
    def test_modules_that_do_not_import_or_register_nothing(self, tmp_path, cleanup, source, found):
        """An import error (with the module's file:line) or a module without leaves: a problem at the task line."""
        write(tmp_path / "my_leaves.py", source)
        task = task_file(tmp_path, "[my_leaves.py]")
        problems = load_task_leaves(load_task(task))
        assert len(problems) == 1
        text = str(problems[0])
        assert text.startswith(f"{task}:4:10: ")
        if found:
            assert f"found {tmp_path / 'my_leaves.py'}:1: {found}" in text
        else:
            assert "leaf module 'my_leaves.py' registers no leaf: expected at least one class decorated with " \
                   "@register('name')" in text

    def test_a_name_already_taken(self, tmp_path, cleanup):
        """A task leaf cannot take the name of one of the job's leaves: the problem names the holder."""
        write(tmp_path / "my_leaves.py", COUNTER_LEAVES.format(name="local_fine_servo"))
        task = task_file(tmp_path, "[my_leaves.py]", skill="local_fine_servo")
        with pytest.raises(TreeError) as info:
            prepare(task)
        assert ("register('local_fine_servo'): already registered to executive.leaves.station.LocalFineServo "
                "(from executive.leaves (station-align))") in str(info.value)

    def test_loading_twice_registers_once(self, tmp_path, cleanup):
        """prepare() again (a replay, a second check) reuses the imported module: no name clash."""
        write(tmp_path / "my_leaves.py", COUNTER_LEAVES.format(name="count_ticks"))
        task = task_file(tmp_path, "[my_leaves.py]")
        first = type(prepare(task).tree.find("count"))
        assert type(prepare(task).tree.find("count")) is first

    def test_another_registry_gets_the_tasks_leaves_too(self, tmp_path, cleanup):
        """prepare(registry=...) (a test's own registry) can use the task's leaves."""
        from executive.trees.registry import Registry

        write(tmp_path / "my_leaves.py", COUNTER_LEAVES.format(name="count_ticks"))
        registry = Registry()
        prepared = prepare(task_file(tmp_path, "[my_leaves.py]"), registry=registry)
        assert registry.get("count_ticks") is type(prepared.tree.find("count"))
        assert registry.origin("count_ticks").endswith(":4 (leaves:)")


# -- installed leaf packages, faked: a .dist-info directory with an entry_points.txt on sys.path ----------------

def fake_distribution(site: Path, name: str, version: str, entry_points: dict[str, str]) -> None:
    """What pip leaves in site-packages for a package declaring ``entry_points`` in ``station_align.leaves``."""
    info = site / f"{name.replace('-', '_')}-{version}.dist-info"
    write(info / "METADATA", f"Metadata-Version: 2.1\nName: {name}\nVersion: {version}\n")
    lines = "\n".join(f"{key} = {value}" for key, value in entry_points.items())
    write(info / "entry_points.txt", f"[{ENTRY_POINT_GROUP}]\n{lines}\n")


@pytest.fixture
def site(tmp_path, monkeypatch, cleanup):
    """A site-packages directory on sys.path for fake installed distributions."""
    directory = tmp_path / "site"
    directory.mkdir()
    monkeypatch.syspath_prepend(str(directory))
    return directory


class TestEntryPoints:
    """Leaf packages found through the entry-point group ``station_align.leaves``."""

    def test_plugin_leaves_are_listed_with_their_entry_point(self, site, tmp_path, capsys):
        """An installed package's leaves: in --skills with the entry point and distribution, usable by a task."""
        write(site / "counter_plugin" / "__init__.py", "")
        write(site / "counter_plugin" / "leaves.py", COUNTER_LEAVES.format(name="count_ticks"))
        fake_distribution(site, "counter-plugin", "1.2.0", {"counter": "counter_plugin.leaves"})
        assert cli.main(["--skills"]) == 0
        out = capsys.readouterr().out
        assert ("count_ticks: Run for `ticks` ticks, then write how many it counted.\n"
                "  from: counter_plugin.leaves, entry point 'counter' of counter-plugin 1.2.0\n") in out
        assert "local_fine_servo: " in out and "  from: executive.leaves (station-align)" in out
        task = task_file(tmp_path / "task", leaves=None)
        assert cli.main(["--check", str(task)]) == 0
        harness = Harness.from_task(task, backends="none")
        assert harness.run(max_ticks=10) == Status.SUCCESS
        harness.expect_blackboard("station/count", 3)

    def test_plugins_load_in_the_order_of_their_names(self, site):
        """Entry points are imported sorted by name, whatever the distributions' order on the path."""
        write(site / "plugin_order.py", "LOADED = []\n")
        for module in ("alpha_leaves", "beta_leaves", "gamma_leaves"):
            write(site / f"{module}.py", f"import plugin_order\nplugin_order.LOADED.append({module!r})\n")
        fake_distribution(site, "zz-first-on-disk", "1.0", {"b_second": "beta_leaves", "c_third": "gamma_leaves"})
        fake_distribution(site, "aa-second-on-disk", "1.0", {"a_first": "alpha_leaves"})
        assert load_entry_points() == ["alpha_leaves", "beta_leaves", "gamma_leaves"]
        assert sys.modules["plugin_order"].LOADED == ["alpha_leaves", "beta_leaves", "gamma_leaves"]

    def test_a_plugin_that_fails_to_import(self, site, capsys):
        """A plugin whose import fails: one line naming the distribution, the entry point and the cause; exit 2."""
        write(site / "gauge_driver_leaves.py", "import serial_port_driver  # not installed\n")
        fake_distribution(site, "broken-gauge", "0.3.1", {"gauge": "gauge_driver_leaves"})
        with pytest.raises(PluginError) as info:
            load_plugins()
        assert str(info.value) == (
            "cannot load leaf plugin: entry point 'gauge' = 'gauge_driver_leaves' of distribution broken-gauge 0.3.1 "
            f"(group station_align.leaves): {site / 'gauge_driver_leaves.py'}:1: ModuleNotFoundError: "
            "No module named 'serial_port_driver'")
        assert cli.main(["--skills"]) == 2
        captured = capsys.readouterr()
        assert "Traceback" not in captured.err and captured.out == ""
        assert captured.err.startswith("run-tree: cannot load leaf plugin: entry point 'gauge'")

    def test_a_plugin_that_takes_a_name_already_registered(self, site, capsys):
        """A plugin registering a name the job (or an earlier plugin) has: an error naming both, exit 2."""
        write(site / "clash_leaves.py", COUNTER_LEAVES.format(name="local_fine_servo"))
        fake_distribution(site, "clash", "2.0", {"clash": "clash_leaves"})
        assert cli.main(["--check", "anything.yaml"]) == 2
        err = capsys.readouterr().err
        assert "Traceback" not in err
        assert "run-tree: cannot load leaf plugin: entry point 'clash' = 'clash_leaves' of distribution clash 2.0" in err
        assert (f"{site / 'clash_leaves.py'}:6: ValueError: register('local_fine_servo'): already registered to "
                "executive.leaves.station.LocalFineServo (from executive.leaves (station-align))") in err

    def test_two_plugins_with_one_name(self, site):
        """The second of two plugins registering one name (even with equal class names) is refused."""
        for module in ("first_counter", "second_counter"):
            write(site / f"{module}.py", COUNTER_LEAVES.format(name="count_ticks"))
        fake_distribution(site, "first", "1.0", {"a": "first_counter"})
        fake_distribution(site, "second", "1.0", {"b": "second_counter"})
        with pytest.raises(PluginError, match=r"entry point 'b' = 'second_counter' of distribution second 1\.0 .*"
                                              r"already registered to first_counter\.CountTicks \(from first_counter, "
                                              r"entry point 'a' of first 1\.0\)"):
            load_entry_points()

    def test_a_plugin_with_bad_declarations(self, site):
        """Malformed declarations fail the plugin's import: the error says which leaf and what is wrong."""
        write(site / "bad_counter.py", COUNTER_LEAVES.format(name="count_ticks").replace('"counter/count"', '"counter count"'))
        fake_distribution(site, "bad-counter", "0.1", {"bad": "bad_counter"})
        with pytest.raises(PluginError, match=r"bad_counter\.CountTicks\.PORTS.*without spaces"):
            load_entry_points()

    def test_an_entry_point_must_name_a_module(self, site):
        """``module:object`` is refused: the group's entry points name modules to import."""
        write(site / "object_leaves.py", "LEAVES = []\n")
        fake_distribution(site, "objects", "1.0", {"objects": "object_leaves:LEAVES"})
        with pytest.raises(PluginError, match=r"expected a module to import .*found 'object_leaves:LEAVES'"):
            load_entry_points()

    def test_a_module_imported_before_its_entry_point_keeps_the_entry_points_origin(self, site):
        """A leaf module imported directly first (a test did) is still listed as its entry point's."""
        write(site / "early_counter.py", COUNTER_LEAVES.format(name="count_ticks"))
        fake_distribution(site, "early", "1.0", {"early": "early_counter"})
        import early_counter  # noqa: F401

        assert REGISTRY.origin("count_ticks") == "module early_counter"
        load_entry_points()
        assert REGISTRY.origin("count_ticks") == "early_counter, entry point 'early' of early 1.0"
