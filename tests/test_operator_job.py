"""The operator in the job: teaching through an operator-seated fixture (Enter, s, q) with a scripted
operator, journaled and replayed; the calibration tree's board prompt; the go-ahead before a real cell's
first motion; run-tree --check on a robot cell's teaching task; which operator a run gets."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from types import SimpleNamespace

import pytest
from py_trees.common import Status

import executive.run.job as job
from executive.cli import main
from executive.journal import read_journal
from executive.run.replay import replay
from executive.trees.task import load_task
from skills.operator import GO
from skills.operator.automatic import AutomaticOperator
from skills.operator.console import ConsoleOperator
from skills.operator.fixture import OperatorFixture
from skills.operator.scripted import ScriptedOperator
from skills.sim.catalogue import write_catalogue
from skills.vision.target_catalogue import load_catalogue
from skills.vision.task_table import load_task_table

ROOT = Path(__file__).resolve().parents[1]
SEED = 20221213


class SimSeatedFixture(OperatorFixture):
    """The real cell's fixture over the simulated cell, as a hardware-in-the-loop world would be: the
    operator is asked (the prompt the leaf polls), the simulated target rides on the tool meanwhile."""

    def __init__(self, operator, catalogue, mountings, cell) -> None:
        super().__init__(operator, catalogue, mountings)
        self._cell = cell

    def hold(self, code, mounting=1):
        self._cell.hold_on_tool(code, mounting)
        return super().hold(code, mounting)

    def release(self) -> None:
        super().release()
        self._cell.hold_on_tool(None)


@pytest.fixture
def teach_task(tmp_path, monkeypatch) -> Path:
    """Teach 020812 then 010812 (one mounting, two frames each) on a copy of line 3, its fixture seated
    by the operator, the dots from a catalogue the sim instrument wrote."""
    shutil.copytree(ROOT / "tasks", tmp_path / "tasks")
    shutil.copytree(ROOT / "trees", tmp_path / "trees")
    (tmp_path / "tasks" / "line3.tasktable.yaml").unlink()
    task = tmp_path / "tasks" / "teach_line3.yaml"
    text = task.read_text().replace('targets: ["020812", "010812", "031012"]', 'targets: ["020812", "010812"]')
    task.write_text(text.replace("frames: 5", "frames: 2"))
    write_catalogue(tmp_path / "tasks" / "line3.scene.yaml", SEED, tmp_path / "catalogue")
    original = job.build_backends

    def operator_seated(prepared, seed, *args, **kwargs):
        built = original(prepared, seed, *args, **kwargs)
        built.values["fixture"] = SimSeatedFixture(built.values["operator"], load_catalogue(tmp_path / "catalogue"),
                                                   job.teach_mountings(prepared), built.cell)
        return built

    monkeypatch.setattr(job, "build_backends", operator_seated)
    return task


def answers(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "answers.txt"
    path.write_text(text)
    return path


def journal_calls(path: Path, call: str) -> list[dict]:
    return [c for record in read_journal(path).ticks for c in record.get("calls", ()) if c["c"] == call]


class TestTeachingWithAnOperator:
    def test_s_skips_a_target_and_the_run_replays(self, teach_task, tmp_path, capsys):
        """Enter seats 020812, s skips 010812: the table holds 020812 alone; each prompt and answer is on
        stdout and in the journal; the journal replays without a person, and --resume runs from it."""
        journal = tmp_path / "teach.jsonl"
        file = answers(tmp_path, "\ns\n")
        assert main([str(teach_task), "--set", "teach_mountings=1", "--operator", str(file), "--journal", str(journal)]) == 0
        assert load_task_table(teach_task.parent / "line3.tasktable.yaml").codes == ("020812",)
        out = capsys.readouterr().out
        assert "operator: seat target 020812 on the teaching fixture (mounting 1 of 1), then Enter [s: skip, q: stop]" in out
        assert f"operator: s (skip), from {file}:2" in out
        assert "target 010812: skipped by the operator, not taught" in out
        assert "teach 010812: SUCCESS: target 010812 skipped by the operator" in out
        # The prompts are the fixture's (hold -> the prompt proxied as fixture:N); their answers come back as data.
        answered = [c["r"]["v"] for c in journal_calls(journal, "fixture:1.answer") + journal_calls(journal, "fixture:2.answer")
                    if c["r"] is not None]
        assert answered == [{"choice": "go", "by": f"{file}:1"}, {"choice": "skip", "by": f"{file}:2"}]
        assert read_journal(journal).header["args"]["operator"] == str(file)
        result = replay(journal)
        assert result.identical, result.summary()
        # Resuming it asks the operator again (teaching carries nothing over): the same answers, the same table.
        again = tmp_path / "again.jsonl"
        assert main([str(teach_task), "--set", "teach_mountings=1", "--operator", str(file), "--resume", str(journal),
                     "--journal", str(again)]) == 0
        assert load_task_table(teach_task.parent / "line3.tasktable.yaml").codes == ("020812",)
        assert read_journal(again).header["args"]["resume"] == str(journal)

    def test_q_stops_the_job_cleanly_like_ctrl_c(self, teach_task, tmp_path, capsys):
        """q at the second target: halted at that tick's end, exit 130, "stopped by the operator", no table
        written; the journal ends with the halt and replays."""
        journal = tmp_path / "teach.jsonl"
        code = main([str(teach_task), "--set", "teach_mountings=1", "--operator", str(answers(tmp_path, "\nq\n")),
                     "--journal", str(journal)])
        assert code == 130
        captured = capsys.readouterr()
        assert "run-tree: stopped by the operator; the arm was stopped" in captured.err
        assert "teach_line3: stopped; " in captured.out
        assert not (teach_task.parent / "line3.tasktable.yaml").exists()
        recorded = read_journal(journal)
        assert recorded.end["halt"] == "operator" and recorded.end["status"] == "INVALID"
        assert replay(journal).identical

    def test_an_operator_file_that_runs_out_fails_with_file_and_prompt(self, teach_task, tmp_path, capsys):
        """No line for the second seating within operator_timeout_s: the leaf fails saying which file and prompt."""
        file = answers(tmp_path, "\n")
        code = main([str(teach_task), "--set", "teach_mountings=1", "--set", "operator_timeout_s=0.3", "--operator", str(file)])
        assert code == 1
        out = capsys.readouterr().out
        assert f"the operator file {file} has no answer for prompt 'seat:010812:1'" in out and "line 2" in out


class TestCalibrationBoards:
    TREE = """
        format: tree/1
        root:
          locate_calibration_boards: boards
          params: {nominal_rig: "{nominal_rig}"}
        """

    def harness(self, operator):
        from executive.testing import Harness
        from executive.trees.prepare import prepare
        from executive.trees.registry import load_plugins

        load_plugins()
        task = load_task(ROOT / "tasks" / "calibrate.yaml")
        backends = job.build_backends(prepare(task), SEED, operator=operator)
        return Harness.from_tree(self.TREE, parameters={"nominal_rig": task.parameters["nominal_rig"]},
                                 backends=backends.values, cell=backends.cell, tick_period_s=task.tick_period_s)

    def test_the_simulated_cell_answers_at_once(self, capsys):
        """The automatic operator: the boards are located in as many ticks as before the prompt existed."""
        harness = self.harness(None)
        harness.tick_until("boards", Status.SUCCESS, max_ticks=2)
        asked = harness.expect_called("operator.ask", 1, node="boards")
        assert asked[0]["a"][0] == "place_boards" and "place the calibration boards" in asked[0]["a"][1]
        assert "answered automatically (simulated cell)" in capsys.readouterr().out

    def test_the_leaf_waits_for_the_operator_and_q_stops(self, tmp_path):
        """A scripted operator with no line yet: the leaf stays RUNNING and nothing is captured; q requests the stop."""
        from skills.clock import SimClock

        file = answers(tmp_path, "")
        operator = ScriptedOperator(file, SimClock())
        harness = self.harness(operator)
        harness.tick(3)
        assert harness.status("boards") == Status.RUNNING and not harness.calls("vision.board")
        file.write_text("q\n")
        harness.tick(2)
        assert harness.status("boards") == Status.RUNNING and operator.stop_requested
        assert not harness.calls("vision.board")


class FakeArm:
    """Stands in for the UR arm of a robot cell the test has no controller for: it must never move."""

    def __init__(self) -> None:
        self.commands: list[str] = []

    def __getattr__(self, name):
        def command(*args, **kwargs):
            self.commands.append(name)
            raise AssertionError(f"the arm was asked to {name} before the operator's go-ahead")
        return command

    def stop(self) -> None:
        self.commands.append("stop")

    def is_moving(self) -> bool:
        return False

    def close(self) -> None:
        self.commands.append("close")


def robot_line3(tmp_path: Path) -> Path:
    """line3 on a robot cell whose cameras replay a recorded (black) frame."""
    import cv2
    import numpy as np

    (tmp_path / "session").mkdir()
    cv2.imwrite(str(tmp_path / "session" / "g_000.png"), np.zeros((64, 64), np.uint8))
    text = (ROOT / "tasks/line3.yaml").read_text().replace(
        "cell: {kind: sim, scene: line3.scene.yaml, seed: 3}",
        "cell: {kind: robot, robot: 'ur://127.0.0.62', cameras: {global: {files: 'session/g_*.png'}, local: {files: 'session/g_*.png'}}}")
    for name in ("rig.calibration.yaml", "line3.tasktable.yaml"):
        shutil.copy(ROOT / "tasks" / name, tmp_path / name)
    shutil.copytree(ROOT / "trees", tmp_path / "trees")
    path = tmp_path / "real.yaml"
    path.write_text(text.replace("tree: ../trees/job.yaml", "tree: trees/job.yaml"))
    return path


class TestRealCellGoAhead:
    def test_q_at_the_go_ahead_stops_before_the_first_tick(self, tmp_path, monkeypatch, capsys):
        """The job says what it will do (task, robot, limits) and waits; q: exit 130, the arm never
        commanded (stopped and closed only), the prompt and answer in the journal's setup record."""
        arm = FakeArm()
        monkeypatch.setattr(job, "ur_arm", lambda task, robot, clock: arm)
        journal = tmp_path / "real.jsonl"
        file = answers(tmp_path, "q\n")
        assert main([str(robot_line3(tmp_path)), "--operator", str(file), "--journal", str(journal)]) == 130
        captured = capsys.readouterr()
        assert ("operator: job line3 will move the arm at ur://127.0.0.62: speed up to 300 mm/s, acceleration up to "
                "1200 mm/s^2") in captured.out
        assert "run-tree: stopped by the operator" in captured.err and "before the first motion" in captured.err
        assert arm.commands == ["stop", "close"]
        recorded = read_journal(journal)
        assert recorded.tick_count == 0 and recorded.header["clock"] == "wall"
        (wait,) = journal_calls(journal, "operator.wait")
        assert wait["n"] == "" and wait["a"][0] == "start" and wait["r"]["v"] == {"choice": "stop", "by": f"{file}:1"}
        assert replay(journal).identical


class TestCheck:
    def robot_teach(self, tmp_path: Path, catalogue: bool) -> Path:
        shutil.copytree(ROOT / "tasks", tmp_path / "tasks")
        shutil.copytree(ROOT / "trees", tmp_path / "trees")
        task = tmp_path / "tasks" / "teach_line3.yaml"
        text = task.read_text().replace(
            "cell: {kind: sim, scene: line3.scene.yaml, seed: 20221213}",
            "cell: {kind: robot, robot: 'ur://127.0.0.63', cameras: {global: {device: 0}, local: {device: 1}}}")
        if catalogue:
            text = text.replace("calibration: rig.calibration.yaml", "calibration: rig.calibration.yaml\ntarget_catalogue: catalogue")
            write_catalogue(tmp_path / "tasks" / "line3.scene.yaml", SEED, tmp_path / "tasks" / "catalogue")
            (tmp_path / "tasks" / "catalogue" / "031012.yaml").unlink()
        task.write_text(text)
        return task

    def test_a_robot_cells_teaching_without_a_catalogue(self, tmp_path, capsys):
        """No target_catalogue: one problem at the cell, saying which targets need measured dots and the key to add."""
        assert main(["--check", str(self.robot_teach(tmp_path, catalogue=False))]) == 2
        err = capsys.readouterr().err
        assert "teach_line3.yaml:6:7: teaching on a robot cell needs the measured dots of 020812, 010812, 031012" in err
        assert "expected target_catalogue: DIR" in err

    def test_targets_missing_from_the_catalogue_and_the_operator_note(self, tmp_path, capsys):
        """A code with no file: a problem at the targets parameter naming the file expected; once it is
        there, --check is ok and notes that an operator will be needed."""
        task = self.robot_teach(tmp_path, catalogue=True)
        assert main(["--check", str(task)]) == 2
        err = capsys.readouterr().err
        assert "teach_line3.yaml:15:12: target 031012 has no catalogue entry: expected the file" in err
        assert ": 1 problem\n" in err and "found a catalogue holding 010812, 020812" in err
        write_catalogue(tmp_path / "tasks" / "line3.scene.yaml", SEED, tmp_path / "tasks" / "catalogue")
        assert main(["--check", str(task)]) == 0
        out = capsys.readouterr().out
        assert ("run-tree: note: the cell is a robot cell: an operator will be asked to confirm the first motion, seat each "
                "of the 3 targets on the teaching fixture; run the job at a terminal or pass --operator FILE") in out
        assert main(["--check", str(task), "--operator", str(tmp_path / "missing.txt")]) == 2
        assert "--operator file not found" in capsys.readouterr().err


def test_which_operator_a_run_gets(tmp_path):
    """--operator FILE: the scripted one (timeout from operator_timeout_s); else the terminal on a robot
    cell and automatic answers on a simulated one."""
    sim = load_task(ROOT / "tasks" / "line3.yaml")
    robot = SimpleNamespace(cell=SimpleNamespace(kind="robot"), parameters={"operator_timeout_s": 5.0})
    assert isinstance(job.make_operator(sim, SimpleNamespace()), AutomaticOperator)
    assert isinstance(job.make_operator(robot, SimpleNamespace(operator=None)), ConsoleOperator)
    scripted = job.make_operator(robot, SimpleNamespace(operator=str(tmp_path / "a.txt")))
    assert isinstance(scripted, ScriptedOperator) and scripted.timeout_s == 5.0
    assert json.loads(json.dumps({"go": GO}))["go"] == "go"
