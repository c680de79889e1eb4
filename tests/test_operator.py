"""The operator backends (skills/operator): prompts that never block, a file of answers read as it grows,
a console fed by a fake stdin, the simulated cell's automatic answers; the target catalogue and the
real teaching fixture built on them."""

from __future__ import annotations

import io
import threading

import pytest

from skills.clock import SimClock
from skills.operator import GO, SKIP, STOP, OperatorError, prompt_line
from skills.operator.automatic import AutomaticOperator
from skills.operator.console import ConsoleOperator
from skills.operator.scripted import ScriptedOperator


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
