"""The operator backends (skills/operator): prompts that never block, a file of answers read as it grows,
a console fed by a fake stdin, the simulated cell's automatic answers; the target catalogue and the
real teaching fixture built on them."""

from __future__ import annotations

import io
import threading

import numpy as np
import pytest

from skills.clock import SimClock
from skills.operator import GO, SKIP, STOP, OperatorError, prompt_line
from skills.operator.automatic import AutomaticOperator
from skills.operator.console import ConsoleOperator
from skills.operator.fixture import OperatorFixture
from skills.operator.scripted import ScriptedOperator
from skills.sim.catalogue import main as catalogue_main
from skills.vision.target_catalogue import MeasuredTarget, load_catalogue, load_target, save_target
from skills.vision.targets import CodedTarget
from skills.yamlsource import SourceError


def wait_for(prompt, polls: int = 2000):
    """Poll a prompt as a leaf does each tick, until it is answered (a console reader is a thread)."""
    done = threading.Event()
    for _ in range(polls):
        answer = prompt.answer()
        if answer is not None:
            return answer
        done.wait(0.001)
    raise AssertionError(f"{prompt} not answered after {polls} polls")


class TestPromptLine:
    def test_the_line_a_person_reads(self):
        """One line: the text, then Enter, and the other keys offered."""
        assert prompt_line("seat target 020812 on the teaching fixture (mounting 2 of 4)", (GO, SKIP, STOP)) == (
            "operator: seat target 020812 on the teaching fixture (mounting 2 of 4), then Enter [s: skip, q: stop]")
        assert prompt_line("place the boards", (GO,)) == "operator: place the boards, then Enter"

    def test_a_prompt_without_go_is_refused(self):
        """Every prompt can be answered Enter."""
        with pytest.raises(ValueError, match="including 'go'"):
            prompt_line("x", (STOP,))


class TestScripted:
    def test_answers_in_order_and_printed(self, tmp_path, capsys):
        """Each prompt takes the next line: empty = Enter, s = skip, q = stop; prompts and answers are printed."""
        answers = tmp_path / "answers.txt"
        answers.write_text("\ns\nq\n")
        operator = ScriptedOperator(answers, SimClock())
        got = [operator.ask(f"p{k}", f"step {k}", (GO, SKIP, STOP)).answer() for k in range(3)]
        assert [a.choice for a in got] == [GO, SKIP, STOP]
        assert [a.by for a in got] == [f"{answers}:1", f"{answers}:2", f"{answers}:3"]
        assert operator.stop_requested
        out = capsys.readouterr().out
        assert "operator: step 1, then Enter [s: skip, q: stop]" in out and f"operator: s (skip), from {answers}:2" in out

    def test_a_prompt_waits_for_a_line_another_process_appends(self, tmp_path):
        """No next line yet: the prompt stays pending, and takes the line once it is appended."""
        answers = tmp_path / "answers.txt"
        answers.write_text("\n")
        clock = SimClock()
        operator = ScriptedOperator(answers, clock, timeout_s=60.0)
        assert operator.ask("first", "one").answer().choice == GO
        second = operator.ask("second", "two", (GO, SKIP, STOP))
        for _ in range(5):
            clock.advance(1.0)
            assert second.answer() is None
        with answers.open("a") as stream:
            stream.write("s")  # no newline yet: an answer is one key, written at once
        assert second.answer().choice == SKIP
        with answers.open("a") as stream:
            stream.write("\n\n")  # the owed newline belongs to the answer above; then one Enter
        assert operator.ask("third", "three").answer().by == f"{answers}:3"

    def test_no_answer_within_the_timeout_is_a_clear_failure(self, tmp_path):
        """After timeout_s on the injected clock: which file, which prompt, which line was expected."""
        answers = tmp_path / "answers.txt"
        answers.write_text("")
        clock = SimClock()
        prompt = ScriptedOperator(answers, clock, timeout_s=10.0).ask("place_boards", "place the calibration boards")
        clock.advance(9.0)
        assert prompt.answer() is None
        clock.advance(2.0)
        with pytest.raises(OperatorError, match=rf"the operator file {answers} has no answer for prompt 'place_boards'.*line 1"):
            prompt.answer()

    def test_an_answer_the_prompt_does_not_offer_names_its_line(self, tmp_path):
        """``s`` where only Enter or q are offered, or a word: file:line, expected, found."""
        answers = tmp_path / "answers.txt"
        answers.write_text("\nyes\n")
        operator = ScriptedOperator(answers, SimClock())
        operator.ask("start", "start the job").answer()
        with pytest.raises(OperatorError, match=rf"{answers}:2: expected Enter \(an empty line\) or q for prompt 'seat' \(seat it\), found 'yes'"):
            operator.ask("seat", "seat it").answer()

    def test_a_withdrawn_prompt_takes_no_line(self, tmp_path):
        """A prompt cancelled before its answer (the leaf was halted) leaves the line to the next prompt."""
        answers = tmp_path / "answers.txt"
        answers.write_text("")
        operator = ScriptedOperator(answers, SimClock())
        first = operator.ask("first", "one")
        assert first.answer() is None
        first.cancel()
        answers.write_text("q\n")
        assert first.answer() is None
        assert operator.ask("second", "two").answer().choice == STOP


class TestConsole:
    def test_lines_from_stdin_answer_in_turn(self, capsys):
        """A fake stdin: Enter, a bad key (asked again), s; the end of input answers stop."""
        operator = ConsoleOperator(stdin=io.StringIO("\nx\ns\n"))
        assert wait_for(operator.ask("a", "first", (GO, SKIP, STOP))).choice == GO
        assert wait_for(operator.ask("b", "second", (GO, SKIP, STOP))).choice == SKIP
        end = wait_for(operator.ask("c", "third"))
        assert end.choice == STOP and "end of input" in end.by and operator.stop_requested
        out = capsys.readouterr().out
        assert "operator: expected Enter (an empty line), s or q, found 'x'" in out
        assert out.count("operator: second, then Enter") == 2

    def test_polling_does_not_block_while_nobody_types(self):
        """A pending console prompt answers None at once (the reader thread waits, not the tick)."""
        blocked = threading.Event()

        class Silent(io.StringIO):
            def readline(self, *args):
                blocked.wait(5.0)  # a person who has not typed yet
                return "\n"

        operator = ConsoleOperator(stdin=Silent())
        prompt = operator.ask("a", "first")
        assert prompt.answer() is None and prompt.answer() is None
        blocked.set()
        assert wait_for(prompt).choice == GO


def test_the_automatic_operator_answers_at_once_and_says_so(capsys):
    """The simulated cell's prompts: Enter on the first poll, one console line saying it was automatic."""
    answer = AutomaticOperator().ask("place_boards", "place the calibration boards").answer()
    assert answer.choice == GO and answer.by.startswith("automatic")
    assert capsys.readouterr().out == "operator: place the calibration boards: done, answered automatically (simulated cell)\n"


class TestCatalogue:
    def target(self, code="020812") -> MeasuredTarget:
        dots = CodedTarget.nominal(code).dots_mm + 0.01
        return MeasuredTarget(code, 5.0, dots, "CMM", "2025-01-02")

    def test_round_trip(self, tmp_path):
        """A written target reads back: code, diameter, dots (to 0.1 um), provenance."""
        save_target(tmp_path / "020812.yaml", self.target())
        catalogue = load_catalogue(tmp_path)
        got = catalogue.target("020812")
        assert catalogue.codes == ("020812",) and got.dot_diameter_mm == 5.0 and got.instrument == "CMM"
        np.testing.assert_allclose(got.dots_mm, self.target().dots_mm, atol=1e-4)
        with pytest.raises(KeyError, match=r"no target 031012 \(expected the file .*031012.yaml\); it holds 020812"):
            catalogue.target("031012")

    @pytest.mark.parametrize(("edit", "message"), [
        (("name: C,", "name: A,"), r":7:\d+: key 'dots\[1\].name': expected C \(order O, C, D, B, A, code1, code2, code3\), found 'A'"),
        (("code: '020812'", "code: '010812'"), r":3:\d+: key 'code': expected '020812' \(the file is named after its target\)"),
        (("dot_diameter_mm: 5.0", "dot_diameter_mm: -1"), r":4:\d+: key 'dot_diameter_mm': expected a number >= 0.0, found -1"),
        (("format: target/1", "format: target/2"), r":2:\d+: key 'format': expected target/1, found 'target/2'"),
        (("instrument:", "instrumnet:"), r":14:\d+: key 'instrumnet': expected one of format, code"),
    ])
    def test_errors_say_file_line_expected_found(self, tmp_path, edit, message):
        """A bad target file: file:line:column, the key, what was expected and what was found."""
        path = tmp_path / "020812.yaml"
        save_target(path, self.target())
        path.write_text(path.read_text().replace(*edit, 1))
        with pytest.raises(SourceError, match=rf"{path}{message}"):
            load_target(path)

    def test_the_sim_tool_writes_what_the_sim_instrument_measures(self, tmp_path, capsys):
        """skills.sim.catalogue: one file per station of the task's scene, the SimFixture's measured dots."""
        from pathlib import Path

        from skills.sim.cell import build_sim_cell
        from skills.sim.fixture import SimFixture

        root = Path(__file__).resolve().parents[1]
        assert catalogue_main([str(root / "tasks/teach_line3.yaml"), "--seed", "7", "--out", str(tmp_path / "cat")]) == 0
        catalogue = load_catalogue(tmp_path / "cat")
        assert catalogue.codes == ("010812", "020812", "031012")
        fixture = SimFixture(build_sim_cell(root / "tasks/line3.scene.yaml", 7), 7)
        for code in catalogue.codes:
            np.testing.assert_allclose(catalogue.target(code).dots_mm, fixture.measured_dots(code), atol=6e-5)
        assert "wrote 3 targets" in capsys.readouterr().out


def test_the_real_fixture_asks_the_operator_and_reads_the_catalogue(tmp_path, capsys):
    """hold() returns the operator's seating prompt (mounting k of N); dots and diameter come from the catalogue."""
    save_target(tmp_path / "020812.yaml", TestCatalogue().target())
    answers = tmp_path / "answers.txt"
    answers.write_text("")
    operator = ScriptedOperator(answers, SimClock())
    fixture = OperatorFixture(operator, load_catalogue(tmp_path), {"020812": 4})
    prompt = fixture.hold("020812", 2)
    assert prompt.prompt_id == "seat:020812:2" and prompt.answer() is None
    assert "operator: seat target 020812 on the teaching fixture (mounting 2 of 4), then Enter [s: skip, q: stop]" in capsys.readouterr().out
    fixture.release()
    assert prompt.cancelled
    np.testing.assert_allclose(fixture.measured_dots("020812"), TestCatalogue().target().dots_mm, atol=1e-4)
    assert fixture.dot_diameter_mm("020812") == 5.0
