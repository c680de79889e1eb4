"""Tree loading: the YAML format, subtrees with parameters, for_each, and every kind of load error."""

from __future__ import annotations

import textwrap
from pathlib import Path

import py_trees
import pytest
from py_trees.common import Status

from executive.trees.builtin import CheckBlackboard
from executive.trees.problems import TreeError
from executive.testing import job_fakes
from executive.trees.loader import StandIn, find_node, load_tree, loads_tree
from skills.yamlsource import Where

DATA = Path(__file__).parent / "data" / "trees"
PARAMETERS = {"theta_deg": 0.1, "L_mm": 0.2}
STATIONS = [{"code": "020812"}, {"code": "061015"}, {"code": "030507"}]


@pytest.fixture
def registry():
    return job_fakes()


def write(directory: Path, name: str, text: str) -> Path:
    path = directory / name
    path.write_text(textwrap.dedent(text).lstrip("\n"), encoding="utf-8")
    return path


def problems_of(path: Path, registry, **options) -> list:
    with pytest.raises(TreeError) as info:
        load_tree(path, registry=registry, **options)
    return info.value.problems


def load_job(registry, stations=STATIONS, **options):
    return load_tree(DATA / "job.yaml", registry=registry, parameters=PARAMETERS,
                     context={"stations": stations}, **options)


class TestFormat:
    def test_job_expands_one_station_per_item(self, registry):
        """The test job expands to a station subtree per task-table entry, 58 nodes in all."""
        tree = load_job(registry)
        stations = [c.name for c in tree.root.children if c.name.startswith("station")]
        assert stations == ["station[020812]", "station[061015]", "station[030507]"]
        assert len(tree.nodes) == 58

    def test_added_station_appears_without_code_changes(self, registry):
        """A fourth item in the task context gives a fourth station subtree, nothing else changes."""
        three = load_job(registry)
        four = load_job(registry, stations=[*STATIONS, {"code": "091317"}])
        assert len(four.nodes) == len(three.nodes) + 18
        assert four.find("job/station[091317]/leave_anyway/leave").name == "leave"
        assert "/station/091317/waypoints" in four.writes

    def test_subtree_params_substitute_into_keys_names_and_options(self, registry):
        """{code} reaches names and keys; a whole-string placeholder keeps its type ({attempts} -> int)."""
        tree = load_job(registry)
        base = "job/station[061015]/skip_if_aligned/align"
        fine = tree.find(f"{base}/fine_with_retreat/servo_or_retreat/servo_time/fine_servo")
        assert fine.keys == {"waypoints": "/station/061015/waypoints", "aligned": "/station/061015/aligned"}
        assert fine.params == {"theta_deg": 0.1, "L_mm": 0.2}
        retry = tree.find(f"{base}/fine_with_retreat")
        assert isinstance(retry, py_trees.decorators.Retry)
        assert retry.num_failures == 3
        assert tree.find(f"{base}/fine_with_retreat/servo_or_retreat/servo_time").seconds == 30.0

    def test_nodes_have_stable_paths(self, registry):
        """Every node's path is its ancestors' names, identical on every load (no uuids)."""
        first = list(load_job(registry).nodes)
        second = load_job(registry)
        assert first == list(second.nodes)
        node = second.find("job/station[020812]/leave_anyway")
        assert node.path == "job/station[020812]/leave_anyway"
        assert find_node(second.root, node.path) is node
        with pytest.raises(KeyError, match=r"did you mean 'job/station\[020812\]/leave_anyway'"):
            second.find("job/station[020812]/leave_anyways")

    def test_options_build_the_right_py_trees_nodes(self, tmp_path, registry):
        """Composite and decorator options become the matching py_trees settings."""
        tree = loads_tree(textwrap.dedent("""
            format: tree/1
            root:
              parallel: both
              policy: success_on_one
              children:
                - selector: pick
                  memory: false
                  children: [failure, success]
                - one_shot: once
                  policy: on_completion
                  child: {repeat: thrice, n: 3, child: {inverter: flip, child: failure}}
                - force_failure: never
                  child: {force_success: always, child: running}
            """), base_dir=tmp_path, registry=registry)
        assert isinstance(tree.root.policy, py_trees.common.ParallelPolicy.SuccessOnOne)
        assert tree.find("both/pick").memory is False
        assert tree.find("both/once").policy == py_trees.common.OneShotPolicy.ON_COMPLETION
        assert tree.find("both/once/thrice").num_success == 3
        assert isinstance(tree.find("both/never"), py_trees.decorators.SuccessIsFailure)
        assert isinstance(tree.find("both/never/always"), py_trees.decorators.FailureIsSuccess)
        assert tree.find("both/never/always/running").path == "both/never/always/running"

    def test_stand_ins_keep_ports_and_builtins(self, registry):
        """stand_ins=True swaps registered leaves for RUNNING stand-ins with the same keys; built-ins stay."""
        tree = load_job(registry, stand_ins=True)
        fine = tree.find("job/station[020812]/skip_if_aligned/align/fine_with_retreat/servo_or_retreat/"
                         "servo_time/fine_servo")
        assert isinstance(fine, StandIn)
        assert fine.keys["aligned"] == "/station/020812/aligned"
        assert isinstance(tree.find("job/station[020812]/skip_if_aligned/aligned"), CheckBlackboard)
        fine.setup()
        fine.tick_once()
        assert fine.status == Status.RUNNING

    def test_data_flow_tables(self, registry):
        """Tree.reads / Tree.writes list the leaves on each key."""
        tree = load_job(registry)
        assert tree.writes["/start_poses"] == ["job/search_once/search"]
        assert len(tree.reads["/start_poses"]) == 6  # has_start_pose and to_start per station


class TestErrors:
    def test_unknown_skill(self, tmp_path, registry):
        """An unknown leaf name names file:line:col, the path, and the closest registered skill."""
        path = write(tmp_path, "t.yaml", """
            format: tree/1
            root:
              sequence: job
              children:
                - local_fine_sevro: fine
            """)
        (problem,) = problems_of(path, registry)
        assert (Path(problem.where.file), problem.where.line, problem.where.column) == (path, 5, 7)
        assert str(problem) == (
            f"{problem.where}: unknown node kind at job/fine: expected a composite, decorator, subtree, for_each "
            "or registered leaf, found 'local_fine_sevro' (did you mean 'local_fine_servo'?)")

    def test_unknown_parameter(self, tmp_path, registry):
        """A parameter the leaf does not declare is reported with the closest declared one."""
        path = write(tmp_path, "t.yaml", """
            format: tree/1
            root:
              local_fine_servo: fine
              params: {theta_dg: 0.1}
            """)
        (problem,) = problems_of(path, registry, seeded_keys=["waypoints"])
        assert problem.where.line == 4 and problem.where.column == 22
        assert problem.path == "fine"
        assert str(problem).endswith(
            "unknown parameter of 'local_fine_servo' at fine: expected one of theta_deg, L_mm, found 'theta_dg' "
            "(did you mean 'theta_deg'?)")

    def test_mistyped_parameter(self, tmp_path, registry):
        """A parameter of the wrong type says the expected type with its unit, and what was found."""
        path = write(tmp_path, "t.yaml", """
            format: tree/1
            root:
              local_fine_servo: fine
              params: {theta_deg: fast, L_mm: true}
            """)
        first, second = problems_of(path, registry, seeded_keys=["waypoints"])
        assert (first.where.line, first.where.column) == (4, 23)
        assert "mistyped parameter 'theta_deg'" in str(first)
        assert str(first).endswith("expected number (deg), found 'fast' (string)")
        assert str(second).endswith("expected number (mm), found True (boolean)")

    def test_missing_required_parameter(self, tmp_path, registry):
        """A required parameter left out is reported at the node."""
        path = write(tmp_path, "t.yaml", """
            format: tree/1
            root:
              sequence: job
              children:
                - search_start_poses
                - move_to_start_pose: to_start
            """)
        (problem,) = problems_of(path, registry)
        assert (problem.where.line, problem.where.column) == (6, 7)
        assert str(problem).endswith(
            "missing required parameter 'code' of 'move_to_start_pose' at job/to_start: expected string, found no value")

    def test_key_read_that_nothing_writes(self, tmp_path, registry):
        """A read key no leaf writes is reported with the closest written key; seeded keys count as written."""
        path = write(tmp_path, "t.yaml", """
            format: tree/1
            root:
              sequence: job
              children:
                - global_coarse_move: coarse
                  ports: {waypoints: station/A/waypoints}
                - retreat_to_waypoint: retreat
                  ports: {waypoints: station/A/waypionts}
            """)
        (problem,) = problems_of(path, registry)
        assert (problem.where.line, problem.where.column) == (8, 26)
        assert str(problem).endswith(
            "blackboard key read that nothing writes (port 'waypoints') at job/retreat: expected a key written by a "
            "leaf or seeded by the task, found 'station/A/waypionts' (did you mean 'station/A/waypoints'?)")
        tree = load_tree(path, registry=registry, seeded_keys=["station/A/waypionts"])
        assert tree.reads["/station/A/waypionts"] == ["job/retreat"]

    def test_subtree_file_that_does_not_exist(self, tmp_path, registry):
        """A missing subtree file is reported at the reference, with the closest existing file."""
        write(tmp_path, "station.yaml", "format: tree/1\nroot: success\n")
        path = write(tmp_path, "t.yaml", """
            format: tree/1
            root:
              sequence: job
              children:
                - subtree: statoin.yaml
            """)
        (problem,) = problems_of(path, registry)
        assert (problem.where.line, problem.where.column) == (5, 7)
        assert str(problem).endswith(
            "subtree file does not exist at job/statoin: expected an existing tree file, found 'statoin.yaml' "
            "(did you mean 'station.yaml'?)")

    def test_cycle_of_subtrees(self, tmp_path, registry):
        """Subtrees that include each other are reported as a cycle, naming the loop."""
        write(tmp_path, "a.yaml", "format: tree/1\nroot:\n  sequence: a\n  children:\n    - subtree: b.yaml\n")
        write(tmp_path, "b.yaml", "format: tree/1\nroot:\n  sequence: b\n  children:\n    - subtree: a.yaml\n")
        (problem,) = problems_of(tmp_path / "a.yaml", registry)
        assert (problem.where.file.endswith("b.yaml"), problem.where.line) == (True, 5)
        assert str(problem).endswith(
            "cycle of subtrees at a/b/a: expected a subtree that does not include itself, found a.yaml -> b.yaml -> a.yaml")

    def test_bad_composite_options(self, tmp_path, registry):
        """A misspelt option, a wrong value and an unknown policy are all reported, with suggestions."""
        path = write(tmp_path, "t.yaml", """
            format: tree/1
            root:
              sequence: job
              memroy: true
              children:
                - selector: pick
                  memory: "yes"
                  children: [success]
                - parallel: both
                  policy: success_on_al
                  children: [success]
            """)
        unknown, value, policy = problems_of(path, registry)
        assert (unknown.where.line, unknown.where.column) == (4, 11)
        assert str(unknown).endswith(
            "unknown option for sequence at job: expected one of memory, children, found 'memroy' "
            "(did you mean 'memory'?)")
        assert str(value).endswith("bad option 'memory' of selector at job/pick: expected boolean, found 'yes' (string)")
        assert (policy.where.line, policy.suggestion) == (10, "success_on_all")
        assert "expected one of 'success_on_all', 'success_on_one'" in str(policy)

    def test_bad_decorator_options(self, tmp_path, registry):
        """retry n below 1, a timeout without seconds and a decorator without its child are reported."""
        path = write(tmp_path, "t.yaml", """
            format: tree/1
            root:
              sequence: job
              children:
                - retry: again
                  n: 0
                  child: success
                - timeout: limit
                  child: running
                - inverter: flip
                  children: [success]
            """)
        low, missing, no_child, misplaced = problems_of(path, registry)
        assert str(low).endswith("option 'n' of retry out of range at job/again: expected 1-1000000, found 0 (integer)")
        assert (missing.where.line, str(missing).split(" at ")[0].split(": ", 1)[1]) == (8, "missing option 'seconds' of timeout")
        assert (misplaced.where.line, misplaced.suggestion) == (11, "child")
        assert "inverter without a child" in str(no_child)

    def test_unknown_port(self, tmp_path, registry):
        """A port the leaf does not declare is reported with the closest declared port."""
        path = write(tmp_path, "t.yaml", """
            format: tree/1
            root:
              global_coarse_move: coarse
              ports: {waypoint: w}
            """)
        (problem,) = problems_of(path, registry)
        assert str(problem).endswith(
            "unknown port of 'global_coarse_move' at coarse: expected one of waypoints, found 'waypoint' "
            "(did you mean 'waypoints'?)")

    def test_unmapped_port_and_bad_key(self, tmp_path, registry):
        """A port without a default key must be mapped; a key with a space is refused."""
        path = write(tmp_path, "t.yaml", """
            format: tree/1
            root:
              sequence: job
              children:
                - check_blackboard: has_pose
                - global_coarse_move: coarse
                  ports: {waypoints: "station A/waypoints"}
            """)
        unmapped, bad_key = problems_of(path, registry)
        assert str(unmapped).endswith(
            "unmapped port 'key' of 'check_blackboard' at job/has_pose: expected ports: {key: KEY} "
            "(it has no default key), found no mapping")
        assert (bad_key.where.line, bad_key.where.column) == (7, 26)
        assert str(bad_key).endswith("expected a blackboard key without spaces, dots or braces, "
                                     "found 'station A/waypoints' (string)")

    def test_bad_substitution(self, tmp_path, registry):
        """An unknown {name} lists the names in scope and suggests the closest."""
        write(tmp_path, "s.yaml", """
            format: tree/1
            params:
              code: {type: str}
            root:
              global_coarse_move: "coarse[{cdoe}]"
            """)
        path = write(tmp_path, "t.yaml", "format: tree/1\nroot:\n  subtree: s.yaml\n  params: {code: A}\n")
        (problem,) = problems_of(path, registry, parameters={"theta_deg": 0.1})
        assert (Path(problem.where.file).name, problem.where.line) == ("s.yaml", 5)
        assert str(problem).endswith("expected a name in scope (code, theta_deg), found {cdoe} (did you mean 'code'?)")

    def test_subtree_parameters_checked(self, tmp_path, registry):
        """A subtree call with a misspelt, a mistyped or a missing parameter is reported at the call."""
        write(tmp_path, "s.yaml", """
            format: tree/1
            params:
              code: {type: str}
              attempts: {type: int, default: 3}
            root: success
            """)
        path = write(tmp_path, "t.yaml", """
            format: tree/1
            root:
              sequence: job
              children:
                - subtree: s.yaml
                  params: {cod: A}
                - subtree: s.yaml
                  name: second
                  params: {code: B, attempts: many}
            """)
        missing, unknown, mistyped = problems_of(path, registry)
        assert str(unknown).endswith(
            "unknown parameter of s.yaml at job/s: expected one of its declared params (code, attempts), found 'cod' "
            "(did you mean 'code'?)")
        assert str(missing).endswith("missing parameter 'code' of s.yaml at job/s: expected a value (string), found none given")
        assert (mistyped.where.line, mistyped.path) == (9, "job/second")
        assert str(mistyped).endswith("expected integer, found 'many' (string)")

    def test_unknown_for_each_list(self, tmp_path, registry):
        """for_each over a list the task context lacks names the lists it has."""
        write(tmp_path, "s.yaml", "format: tree/1\nroot: success\n")
        path = write(tmp_path, "t.yaml", """
            format: tree/1
            root:
              sequence: job
              children:
                - for_each: station
                  as: s
                  subtree: s.yaml
                  params: {}
            """)
        (problem,) = problems_of(path, registry, context={"stations": []})
        assert str(problem).endswith(
            "unknown for_each list at job/for_each: expected a list of the task context (stations), found 'station' "
            "(did you mean 'stations'?)")

    def test_duplicate_station_codes(self, registry):
        """Two task-table entries with one code would share a path: reported at the for_each."""
        problems = problems_of(DATA / "job.yaml", registry, parameters=PARAMETERS,
                               context={"stations": [{"code": "A"}, {"code": "A"}]})
        assert [(Path(p.where.file).name, p.where.line, p.path) for p in problems] == [
            ("job.yaml", 10, "job/station[A]")]
        assert "duplicate sibling name" in str(problems[0])

    def test_every_problem_is_reported_at_once(self, tmp_path, registry):
        """Several mistakes in one file give one TreeError listing them all, root causes first, in file order."""
        path = write(tmp_path, "t.yaml", """
            format: tree/2
            root:
              sequence: job
              children:
                - serch_start_poses: search
                - local_fine_servo: fine
                  params: {theta_deg: x}
                - bogus: thing
            """)
        problems = problems_of(path, registry)
        assert [p.where.line for p in problems] == [1, 5, 7, 8, 6]
        assert problems[0].message == "unknown tree format"
        assert problems[1].suggestion == "search_start_poses"
        # the misspelt search would have written the key: a follow-on problem, listed after the causes
        assert "nothing writes" in problems[4].message and problems[4].follow_on
        assert not any(p.follow_on for p in problems[:4])

    def test_yaml_syntax_error(self, tmp_path, registry):
        """Broken YAML is a problem with its position, not a traceback."""
        path = write(tmp_path, "t.yaml", "format: tree/1\nroot: [unclosed\n")
        (problem,) = problems_of(path, registry)
        assert problem.message == "unreadable tree file"
        assert problem.where.line >= 2

    def test_kind_must_come_first(self, tmp_path, registry):
        """A node written with an option before its kind is explained, not taken for a skill."""
        path = write(tmp_path, "t.yaml", "format: tree/1\nroot:\n  memory: true\n  sequence: job\n  children: []\n")
        (problem,) = problems_of(path, registry)
        assert str(problem).endswith("expected a kind first, e.g. 'sequence: NAME', found option 'memory' first")

    def test_for_each_outside_children(self, tmp_path, registry):
        """for_each must splice into a children list; as a decorator's child it is refused."""
        write(tmp_path, "s.yaml", "format: tree/1\nroot: success\n")
        path = write(tmp_path, "t.yaml", """
            format: tree/1
            root:
              retry: again
              n: 2
              child: {for_each: [a, b], as: s, subtree: s.yaml}
            """)
        (problem,) = problems_of(path, registry)
        assert "for_each outside a children list" in str(problem)

    def test_leaf_name_option_hint(self, tmp_path, registry):
        """Writing 'name:' under a leaf explains where the name goes."""
        path = write(tmp_path, "t.yaml", "format: tree/1\nroot:\n  next_station:\n  name: leave\n")
        (problem,) = problems_of(path, registry)
        assert "(the name goes after the kind: 'KIND: NAME')" in str(problem)


def test_for_each_inline_list_and_name_template(tmp_path, registry):
    """for_each over an inline list with a name template and default params {as: item}."""
    write(tmp_path, "s.yaml", """
        format: tree/1
        params:
          item: {type: str}
        root:
          check_blackboard: "has_{item}"
          ports: {key: "flags/{item}"}
        """)
    tree = loads_tree(textwrap.dedent("""
        format: tree/1
        root:
          sequence: all
          children:
            - for_each: [x, y]
              as: item
              subtree: s.yaml
              name: "flag[{item}]"
        """), base_dir=tmp_path, registry=registry, seeded_keys=["flags/x", "flags/y"])
    assert [c.path for c in tree.root.children] == ["all/flag[x]", "all/flag[y]"]
    assert tree.find("all/flag[y]").keys == {"key": "/flags/y"}


class TestTaskParameters:
    """Task parameters against tree parameters: who wins, and a name nothing takes."""

    def subtree_with_default(self, tmp_path):
        write(tmp_path, "s.yaml", """
            format: tree/1
            params:
              code: {type: str}
              attempts: {type: int, default: 3}
            root:
              retry: "station[{code}]"
              n: "{attempts}"
              child: success
            """)
        return write(tmp_path, "t.yaml", """
            format: tree/1
            root:
              sequence: job
              children:
                - subtree: s.yaml
                  params: {code: A}
                - subtree: s.yaml
                  name: second
                  params: {code: B, attempts: 7}
            """)

    def test_task_parameter_wins_over_tree_default_but_not_over_an_argument(self, tmp_path, registry):
        """A task parameter named like a tree parameter replaces its default; an explicit argument still wins."""
        path = self.subtree_with_default(tmp_path)
        default = load_tree(path, registry=registry)
        assert default.find("job/station[A]").num_failures == 3
        tree = load_tree(path, registry=registry, parameters={"attempts": 5}, read_by_task=())
        assert tree.find("job/station[A]").num_failures == 5
        assert tree.find("job/second").num_failures == 7

    def test_task_parameter_checked_against_the_tree_declaration(self, tmp_path, registry):
        """A task value that the tree parameter's type refuses is reported at the task's own line."""
        path = self.subtree_with_default(tmp_path)
        where = Where("task.yaml", 12, 3)
        (problem,) = problems_of(path, registry, parameters={"attempts": "many"}, parameter_sources={"attempts": where})
        assert problem.where == where
        assert "bad task parameter 'attempts' (parameter of s.yaml)" in str(problem)
        assert "found 'many'" in str(problem)

    def test_a_parameter_no_tree_takes_is_a_problem(self, tmp_path, registry):
        """A misspelt task parameter would be ignored silently: it is reported where it was written."""
        path = self.subtree_with_default(tmp_path)
        where = Where("task.yaml", 9, 3)
        (problem,) = problems_of(path, registry, parameters={"atempts": 5}, parameter_sources={"atempts": where},
                                 read_by_task=("payload_kg",))
        assert problem.where == where
        assert "task parameter 'atempts' is used by no tree" in str(problem)
        assert problem.suggestion == "attempts"
        # read by the job itself, or no check asked for: fine
        load_tree(path, registry=registry, parameters={"payload_kg": 1.0}, read_by_task=("payload_kg",))
        load_tree(path, registry=registry, parameters={"atempts": 5})

    def test_a_tree_parameter_always_given_explicitly_does_not_count_as_used(self, tmp_path, registry):
        """``code`` is passed at every call, so a task parameter ``code`` would reach nothing."""
        path = self.subtree_with_default(tmp_path)
        (problem,) = problems_of(path, registry, parameters={"code": "Z"}, read_by_task=())
        assert "task parameter 'code' is used by no tree" in str(problem)


class TestDataFlowOrder:
    """A key must be writable before it is read, in tick order: sequences in order, selectors' children as
    alternatives, parallel children side by side; seeded keys count as written before the first tick."""

    @pytest.fixture
    def flow(self):
        from executive.testing import fake_leaf
        from executive.trees.declarations import Read, Write
        from executive.trees.registry import Registry

        registry = Registry()
        registry.add("make", fake_leaf((), (Write("out", "k"),), name="Make"))
        registry.add("need", fake_leaf((), (Read("in", "k"),), name="Need"))
        registry.add("maybe", fake_leaf((), (Read("in", "k", optional=True),), name="Maybe"))
        return registry

    def load(self, tmp_path, registry, composite: str, first: str, second: str, **options):
        path = write(tmp_path, "t.yaml", f"""
            format: tree/1
            root:
              {composite}: job
              children:
                - {first}: a
                - {second}: b
            """)
        return load_tree(path, registry=registry, **options)

    @pytest.mark.parametrize("reader", ["need", "maybe"])
    def test_a_read_before_its_writer_in_a_sequence(self, tmp_path, flow, reader):
        """Required or optional, a read whose only writer comes later in the same sequence is refused, with
        where, what, and which way to move it."""
        with pytest.raises(TreeError) as info:
            self.load(tmp_path, flow, "sequence", reader, "make")
        (problem,) = info.value.problems
        assert (problem.where.line, problem.path) == (5, "job/a")
        assert str(problem).endswith(
            "blackboard key read before any node can have written it at job/a: expected a node that writes it "
            "earlier in tick order (sequences run in order), or a key seeded by the task, found 'k' (port 'in') "
            f"written only later, by make at b; in sequence 'job', move {reader} 'a' after 'b'")

    @pytest.mark.parametrize("composite", ["sequence", "selector"])
    def test_a_read_after_its_writer(self, tmp_path, flow, composite):
        """After the writer (in a sequence, or as a later alternative of a selector) the read is fine."""
        self.load(tmp_path, flow, composite, "make", "need")

    def test_a_guard_in_front_of_the_alternative_that_writes(self, tmp_path, flow):
        """A selector's first child reading what a later alternative writes is the 'already done?' guard."""
        self.load(tmp_path, flow, "selector", "maybe", "make")

    def test_parallel_children_see_each_other(self, tmp_path, flow):
        """Parallel children run side by side: a read in the first of what the second writes is fine."""
        self.load(tmp_path, flow, "parallel", "need", "make")

    def test_seeded_keys_count_as_written(self, tmp_path, flow):
        """A key the task seeds (blackboard:, a resumed journal) is written before the first tick."""
        self.load(tmp_path, flow, "sequence", "need", "make", seeded_keys=["k"])

    def test_an_optional_read_nothing_writes(self, tmp_path, flow):
        """An optional port may read a key nothing writes (an input the task may give); a required one may not."""
        self.load(tmp_path, flow, "sequence", "maybe", "success")
        with pytest.raises(TreeError, match="blackboard key read that nothing writes"):
            self.load(tmp_path, flow, "sequence", "need", "success")

    def test_a_retry_around_both_does_not_help_the_first_attempt(self, tmp_path, flow):
        """Inside a retry the reader's first attempt still comes before the writer: refused."""
        path = write(tmp_path, "t.yaml", """
            format: tree/1
            root:
              retry: again
              n: 3
              child:
                sequence: attempt
                children:
                  - maybe: a
                  - make: b
            """)
        with pytest.raises(TreeError, match="in sequence 'attempt', move maybe 'a' after 'b'"):
            load_tree(path, registry=flow)
