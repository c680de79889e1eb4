"""The journal: values to JSON and back, lines flushed per tick, repair after a kill, resume state."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from py_trees.common import Status

from executive.journal import (
    FORMAT,
    Journal,
    JournalError,
    JournalWriter,
    Opaque,
    RecordedError,
    Unencodable,
    decode,
    decode_error,
    dumps,
    encode,
    encode_opaque,
    read_journal,
    resume_state,
    same,
    without_time_fields,
)
from executive.journal.recording import MemoryWriter, Recording
from executive.trees.runner import Runner
from executive.testing import TOY_TREE, toy_backends, toy_registry
from executive.trees.loader import loads_tree
from skills.robot.arm import ArmFault, MotionResult, MotionStatus, UnreachablePose
from skills.vision.frames import CameraFault
from skills.vision.service import SceneObservation, TargetObservation

ROOT = Path(__file__).resolve().parents[1]
HEADER = {"format": FORMAT, "task": "tasks/x.yaml", "tick_period_s": 0.1, "recorded": ["arm", "vision"],
          "started": "2026-01-01T00:00:00Z"}



def round_trip(value):
    """Encode, go through JSON text, decode."""
    return decode(json.loads(dumps(encode(value))))


def toy_run(ticks: int = 100):
    """Run the toy job with an in-memory journal; returns the records."""
    tree = loads_tree(TOY_TREE, registry=toy_registry())
    backends = toy_backends()
    writer = MemoryWriter(HEADER)
    recording = Recording(writer, tree.nodes)
    recording.setup_tree(tree.root, **backends)
    runner = Runner(tree.root, backends["clock"], 0.1)
    recording.attach(runner)
    runner.run(max_ticks=ticks)
    recording.finish(runner)
    return writer.records


class TestValues:
    def test_arrays_round_trip_exactly_with_dtype_and_shape(self):
        """Float, integer, empty and 0-d arrays come back equal, with their dtype and shape."""
        values = [np.array([[0.1, 1 / 3], [np.pi, -2.5e-300]]), np.arange(6, dtype=np.int32).reshape(2, 3),
                  np.zeros((0, 3)), np.array(7.25), np.array([True, False])]
        for value in values:
            back = round_trip(value)
            assert back.dtype == value.dtype and back.shape == value.shape
            np.testing.assert_array_equal(back, value)

    @settings(max_examples=60, deadline=None)
    @given(arrays(np.float64, st.tuples(st.integers(1, 4), st.integers(1, 4)),
                  elements=st.floats(allow_nan=False, width=64)))
    def test_any_float_array_round_trips_bit_for_bit(self, value):
        """The JSON text keeps every float64 exactly (repr round trip)."""
        assert round_trip(value).tobytes() == value.tobytes()

    def test_nan_survives_and_compares_equal_to_itself(self):
        """NaN goes through JSON and two encoded NaNs are the same."""
        back = round_trip(float("nan"))
        assert np.isnan(back)
        assert same(encode([1.0, float("nan")]), json.loads(dumps(encode([1.0, float("nan")]))))

    def test_dataclasses_enums_tuples_and_numpy_scalars(self):
        """A vision observation and a motion result come back as the same types with the same fields."""
        observation = TargetObservation("local", 1.5, "abc", "020812", True, np.eye(4), np.ones((8, 2)), 0.25,
                                        np.array([0.1, 0.2, 0.3]), None, np.array([320.0, 240.0]), ("010812",))
        back = round_trip(observation)
        assert isinstance(back, TargetObservation)
        assert back.others == ("010812",) and back.rotation_sigma_rad is None
        np.testing.assert_array_equal(back.M2C, np.eye(4))
        result = round_trip(MotionResult(MotionStatus.STOPPED_SHORT, np.eye(4), "short"))
        assert result.status is MotionStatus.STOPPED_SHORT
        assert round_trip(Status.RUNNING) is Status.RUNNING
        scalar = round_trip(np.float32(0.5))
        assert isinstance(scalar, np.float32) and scalar == 0.5
        scene = round_trip(SceneObservation("global", 0.0, "d", ("A",), ((1.0, 2.0),), (640, 480)))
        assert scene.centres_px == ((1.0, 2.0),) and scene.image_size == (640, 480)

    def test_mappings_sets_paths_and_bytes(self):
        """Dicts with non-string keys, sets, paths and bytes round trip."""
        value = {"a": {1: "x", (2, 3): "y"}, "s": {3, 1}, "f": frozenset({"q"}), "p": Path("a/b"), "b": b"\x00\xff"}
        assert round_trip(value) == value

    def test_exceptions_come_back_as_their_own_type(self):
        """Our faults are rebuilt as the same class; an unknown class becomes a RecordedError with its message."""
        for error in (ArmFault("protective stop"), UnreachablePose("too far"), CameraFault("no frame")):
            back = round_trip(error)
            assert type(back) is type(error) and str(back) == str(error)
        unknown = decode_error({"$": "exc", "type": "nowhere.module:Weird", "msg": "odd"})
        assert isinstance(unknown, RecordedError) and unknown.type_name == "nowhere.module:Weird"

    def test_objects_that_are_not_data_are_refused_or_tagged_by_type(self):
        """encode refuses an object; encode_opaque keeps only its type (no repr, so no memory address)."""
        with pytest.raises(Unencodable, match="not plain data"):
            encode(object())
        tagged = encode_opaque({"handle": object()})
        assert tagged == {"handle": {"$": "opaque", "type": "builtins:object"}}
        assert decode(tagged)["handle"] == Opaque("builtins:object")

    def test_a_journal_naming_a_missing_type_is_reported(self):
        """Decoding a dataclass whose type no longer exists says which type."""
        with pytest.raises(JournalError, match="skills.vision.service:Gone"):
            decode({"$": "dc", "type": "skills.vision.service:Gone", "v": {}})


class TestFile:
    def test_lines_are_flushed_as_they_are_written(self, tmp_path):
        """Another reader sees the header and each tick while the writer is still open."""
        path = tmp_path / "j.jsonl"
        writer = JournalWriter(path, HEADER)
        writer.write({"tick": 1, "t": 0.0})
        journal = read_journal(path)
        assert journal.header == HEADER and [t["tick"] for t in journal.ticks] == [1] and not journal.complete
        writer.write({"end": {"ticks": 1}})
        writer.close()
        assert read_journal(path).complete

    def test_a_partial_last_line_is_dropped_and_repaired(self, tmp_path):
        """A line cut by a kill is dropped on read and, with repair, cut from the file."""
        path = tmp_path / "j.jsonl"
        with JournalWriter(path, HEADER) as writer:
            for tick in range(1, 4):
                writer.write({"tick": tick, "t": tick * 0.1})
        whole = path.read_bytes()
        path.write_bytes(whole + b'{"tick": 4, "t": 0.4, "cal')
        journal = read_journal(path)
        assert [t["tick"] for t in journal.ticks] == [1, 2, 3]
        assert "partial last line" in journal.repaired
        assert path.read_bytes() != whole  # reading alone does not change the file
        read_journal(path, repair=True)
        assert path.read_bytes() == whole
        assert read_journal(path).repaired is None

    def test_a_broken_line_in_the_middle_is_an_error_with_its_line(self, tmp_path):
        """Only the end of a journal may be torn; a bad line before it names its line number."""
        path = tmp_path / "j.jsonl"
        path.write_text(dumps(HEADER) + "\n" + '{"tick": 1,' + "\n" + dumps({"tick": 2, "t": 0}) + "\n")
        with pytest.raises(JournalError, match=r"j.jsonl:2:12: not a journal line"):
            read_journal(path)

    @pytest.mark.parametrize(("ticks", "line", "message"), [
        ((0, 1, 3), 4, "expected tick 2 after tick 1, found tick 3"),
        ((0, 1, 2, 1), 5, "expected tick 3 after tick 2, found tick 1 (ticks out of order)"),
        ((0, 2), 3, "expected tick 1 after tick 0, found tick 2"),
        ((0, "x"), 3, "expected a tick number >= 0, found 'x'"),
    ])
    def test_a_tick_missing_or_out_of_order_names_its_line(self, tmp_path, ticks, line, message):
        """Every tick is written in order: a gap (a lost line) or a step back is an error at its line."""
        path = tmp_path / "j.jsonl"
        path.write_text("".join(dumps(r) + "\n" for r in [HEADER, *({"tick": t, "t": 0} for t in ticks)]))
        with pytest.raises(JournalError, match=re.escape(f"j.jsonl:{line}:1: {message}")):
            read_journal(path)

    def test_a_file_that_is_not_a_journal(self, tmp_path):
        """No header, or another format, is refused clearly."""
        empty = tmp_path / "empty.jsonl"
        empty.write_text("")
        with pytest.raises(JournalError, match="empty journal"):
            read_journal(empty)
        other = tmp_path / "other.jsonl"
        other.write_text('{"format": "tree/1"}\n')
        with pytest.raises(JournalError, match="expected a journal header with format 'journal/1'"):
            read_journal(other)

    def test_kill_9_leaves_every_completed_tick_readable(self, tmp_path):
        """A process killed with SIGKILL while journaling leaves a journal whose ticks all parse, in order."""
        path = tmp_path / "killed.jsonl"
        script = textwrap.dedent(f"""
            import sys
            sys.path.insert(0, {str(ROOT)!r})
            from py_trees.common import Status
            from executive.journal import JournalWriter, FORMAT
            from executive.journal.recording import Recording
            from executive.trees.runner import Runner
            from executive.testing import fake_leaf, toy_backends
            from executive.trees.registry import Registry
            from executive.trees.loader import loads_tree
            registry = Registry()
            registry.add("spin", fake_leaf(script=(Status.RUNNING,), name="Spin"))
            tree = loads_tree("format: tree/1\\nroot: spin\\n", registry=registry)
            backends = toy_backends()
            header = {{"format": FORMAT, "tick_period_s": 0.1, "recorded": ["arm"], "started": "x"}}
            recording = Recording(JournalWriter({str(path)!r}, header), tree.nodes)
            recording.setup_tree(tree.root, **backends)
            runner = Runner(tree.root, backends["clock"], 0.1)
            recording.attach(runner)
            runner.pre_tick.append(lambda r: [backends["arm"].F2B() for _ in range(20)])
            runner.run()
            """)
        process = subprocess.Popen([sys.executable, "-c", script])
        try:
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline and (not path.exists() or path.stat().st_size < 200_000):
                time.sleep(0.05)
        finally:
            os.kill(process.pid, signal.SIGKILL)
            process.wait()
        assert process.returncode == -signal.SIGKILL
        journal = read_journal(path, repair=True)
        ticks = [t["tick"] for t in journal.ticks]
        assert len(ticks) > 10 and ticks == list(range(ticks[0], ticks[0] + len(ticks)))
        assert not journal.complete
        assert path.read_bytes().endswith(b"\n")


class TestRecording:
    def test_a_tick_records_clock_status_changes_writes_and_calls(self):
        """The first tick holds the nodes that started, the move command and the handle it returned."""
        records = toy_run()
        ticks = [r for r in records if "tick" in r]
        first = next(r for r in ticks if r["tick"] == 1)
        assert first["t"] == 0.0
        assert first["status"] == {"job": "RUNNING", "job/out": "RUNNING"}
        command = first["calls"][0]
        assert command["n"] == "job/out" and command["c"] == "arm.move_linear"
        assert command["a"][1:] == [100.0, 500.0]
        assert command["r"]["$"] == "proxy" and command["r"]["id"] == "arm:1"
        assert first["calls"][1] == {"n": "job/out", "c": "arm:1.done", "r": False}
        writes = [w for r in ticks for w in r.get("writes", ())]
        assert writes[0] == ["job/out", "/moved", "reached"]
        seen = next(w for w in writes if w[1] == "/seen")
        assert seen[0] == "job/look" and seen[2] == [0.0, 0.0, 300.0]
        assert records[-1]["end"]["status"] == "SUCCESS"

    def test_only_changes_are_recorded(self):
        """While the move runs, ticks hold no status entry: only the poll of the motion."""
        ticks = [r for r in toy_run() if "tick" in r]
        middle = next(r for r in ticks if r["tick"] == 5)
        assert set(middle) == {"tick", "t", "calls"}

    def test_same_run_same_journal(self):
        """Two runs of the same tree on the same backends write the same records."""
        assert toy_run() == toy_run()

    def test_header_time_fields_are_the_only_difference(self):
        """without_time_fields drops 'started' and nothing else."""
        assert without_time_fields(HEADER) == {k: v for k, v in HEADER.items() if k != "started"}


class TestResume:
    def test_resume_state_holds_the_stations_completed(self, tmp_path):
        """Stations whose aligned key was last written True are resumed; others are not."""
        path = tmp_path / "j.jsonl"
        with JournalWriter(path, HEADER) as writer:
            writer.write({"tick": 0, "t": 0.0, "writes": [["", "/station/C/aligned", True]]})
            writer.write({"tick": 1, "t": 0.5, "writes": [["job/a", "/station/A/aligned", True],
                                                          ["job/b", "/station/B/aligned", True],
                                                          ["job/b", "/station/B/waypoints", []]]})
            writer.write({"tick": 2, "t": 0.9, "writes": [["job/b", "/station/B/aligned", False]]})
        assert resume_state(path) == {"/station/C/aligned": True, "/station/A/aligned": True}

    def test_resume_state_of_a_journal_cut_by_a_kill(self, tmp_path):
        """A journal without an end (and with a torn last line) still gives its completed stations."""
        path = tmp_path / "j.jsonl"
        with JournalWriter(path, HEADER) as writer:
            writer.write({"tick": 1, "t": 0.3, "writes": [["job/a", "/station/A/aligned", True]]})
        with open(path, "a") as handle:
            handle.write('{"tick": 2, "writes": [["job/b", "/station/B/ali')
        assert resume_state(path) == {"/station/A/aligned": True}

    def test_journal_from_records_matches_the_file(self, tmp_path):
        """A journal built from memory equals the same records read back from a file."""
        records = toy_run()
        path = tmp_path / "toy.jsonl"
        with JournalWriter(path, HEADER) as writer:
            for record in records:
                writer.write(record)
        from_file = read_journal(path)
        in_memory = Journal.from_records(HEADER, records)
        assert from_file.ticks == in_memory.ticks and from_file.end == in_memory.end
