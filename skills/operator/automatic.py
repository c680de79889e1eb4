"""The simulated cell's operator: the simulated world needs no person, so every prompt is answered
Enter at once (and said so on the console and in the journal's answer)."""

from __future__ import annotations

from skills.operator.prompt import GO, Answer, Operator, Prompt

BY = "automatic (the simulated cell needs no person)"


class AutomaticOperator(Operator):
    """Answers GO to every prompt on its first poll; one console line per prompt."""

    def _announce(self, prompt: Prompt) -> None:
        pass  # said once it is answered, on one line

    def _poll(self, prompt: Prompt) -> Answer:
        return Answer(GO, BY)

    def _answered(self, prompt: Prompt, answer: Answer) -> None:
        self.answers.append((prompt.prompt_id, answer))
        if self.pending is prompt:
            self.pending = None
        self.say(f"operator: {prompt.text}: done, answered automatically (simulated cell)")
