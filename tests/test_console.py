"""The console speaks to a person: stage lines and tables by default, the structured log in a file."""

from __future__ import annotations

import io
import json
from pathlib import Path

from executive.cli import main
from executive.run.console import CI_VARIABLES, Console, log_file_for, wants_progress
from executive.journal import RUNS_ENV

ROOT = Path(__file__).resolve().parents[1]


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


class TestLine3Console:
    def test_default_output_fits_a_screen_and_the_log_goes_to_a_file(self, tmp_path, capsys, monkeypatch):
        """run-tree tasks/line3.yaml: <= 60 lines of <= 120 characters, no log events; they are in the .log file."""
        monkeypatch.chdir(tmp_path)  # the journal goes to runs/ under the working directory, as for a user
        monkeypatch.setenv(RUNS_ENV, "runs")
        assert main([str(ROOT / "tasks/line3.yaml")]) == 0
        (journal,) = (tmp_path / "runs").glob("*.jsonl")
        captured = capsys.readouterr()
        lines = (captured.out + captured.err).splitlines()
        assert 10 < len(lines) <= 60, "\n".join(lines)
        assert max(len(line) for line in lines) <= 120
        assert "[info" not in captured.out + captured.err and "0.0699999" not in captured.out
        assert "search: " in captured.out and "station 020812: aligned" in captured.out
        assert "3/3 stations aligned" in captured.out
        events = [json.loads(line) for line in log_file_for(journal).read_text().splitlines()]
        names = [event["event"] for event in events]
        assert names.count("station_done") == 3 and "search_done" in names and "move" in names
        done = next(e for e in events if e["event"] == "station_done")
        assert isinstance(done["clearance_mm"], float)  # the file keeps full precision

    def test_verbose_puts_the_structured_log_on_stderr(self, tmp_path, capsys):
        """-v: the log events on stderr as well, in console format; --log-format json: JSON objects."""
        assert main([str(ROOT / "tasks/line3.yaml"), "--only", "020812", "-v", "--journal", str(tmp_path / "a.jsonl")]) == 0
        captured = capsys.readouterr()
        err = captured.err
        assert "station_done" in err and "[info" in err
        # One station: counted in the singular (not "1 stations").
        assert "line3: seed 3, 1 station\n" in captured.out and "line3: 1/1 station aligned" in captured.out
        assert main([str(ROOT / "tasks/line3.yaml"), "--only", "020812", "--log-format", "json",
                     "--journal", str(tmp_path / "b.jsonl")]) == 0
        err_lines = [line for line in capsys.readouterr().err.splitlines() if line.startswith("{")]
        assert any(json.loads(line)["event"] == "station_done" for line in err_lines)


class TestProgress:
    def test_progress_shows_n_of_total_with_eta_on_a_terminal(self, monkeypatch):
        """On a TTY: 'search: 2 of 4, 10 s, ETA 10 s' in place; a stage line clears it first."""
        for name in CI_VARIABLES:  # this test may itself run in CI
            monkeypatch.delenv(name, raising=False)
        times = iter([0.0, 10.0])
        out, err = io.StringIO(), _Terminal()
        console = Console(out, err, clock=lambda: next(times))
        assert console.progress_on
        console.event("search_view", {"view": 0, "of": 4, "codes": []})
        console.event("search_view", {"view": 1, "of": 4, "codes": []})
        assert "search: 2 of 4, 10 s, ETA 10 s" in err.getvalue()
        console.event("search_done", {"poses": 2, "found": ["010812"], "missing": []})
        assert err.getvalue().endswith("\r\x1b[K")
        assert out.getvalue() == "search: 2 views, found 010812\n"

    def test_no_progress_when_not_a_terminal_or_in_ci(self):
        """Piped output or CI: no progress line at all, stage lines still print."""
        assert not wants_progress(io.StringIO(), {})
        assert not wants_progress(_Terminal(), {"CI": "true"})
        assert wants_progress(_Terminal(), {})
        out, err = io.StringIO(), io.StringIO()
        console = Console(out, err)
        console.event("calibration_view", {"purpose": "local", "view": 3, "of": 12})
        console.event("calibration_views_captured", {"purpose": "local", "views": 11, "skipped": 1})
        assert err.getvalue() == ""
        assert out.getvalue() == "calibration local: 11 views captured, 1 skipped\n"

    def test_stage_lines_round_to_what_they_mean(self):
        """A station line: hundredths of a degree, micrometres, no float noise."""
        out = io.StringIO()
        Console(out, io.StringIO()).event("station_done", {
            "code": "020812", "aligned": True, "fine_steps": 2, "residual_deg": 0.0038343297727886478,
            "residual_tool_mm": 0.0661234567, "true_lateral_mm": 0.06299999999, "sim_time_s": 8.4123})
        assert out.getvalue() == ("station 020812: aligned after 2 fine steps, residual 0.00 deg, 0.066 mm at the "
                                  "pin tip (true 0.063 mm), 8.4 s\n")


class TestReadableLines:
    """Console lines name what a person needs and keep the cause; counts are plural only when plural."""

    REASON = ("target 020812: no nearer view of it to measure from: arm: move_linear target unreachable: F2B "
              "unreachable: t = (1170.4123, 860.1, 589.8) mm, rotvec = (-92.21, 25.61, -23.56) deg: out of reach by 85.4 mm")
    PATH = "job/station[020812]/align_or_record_failure/align/relocalise/attempt/coarse"

    def test_a_long_warning_keeps_its_cause(self):
        """The pose text and the middle go, the station, the leaf and the end of the reason stay."""
        out = io.StringIO()
        Console(out, io.StringIO()).event("leaf_failed", {"level": "warning", "path": self.PATH, "reason": self.REASON})
        line = out.getvalue().rstrip("\n")
        assert len(line) <= 120
        assert line.startswith("warning: station 020812 / coarse: failed: target 020812: ")
        assert line.endswith("out of reach by 85.4 mm") and " ... " in line and "rotvec" not in line

    def test_node_paths_are_shortened_to_station_and_leaf(self):
        """A 70-character path reads 'station 020812 / coarse'; other paths keep their last two names."""
        from executive.run.console import short_path

        assert short_path(self.PATH) == "station 020812 / coarse"
        assert short_path("job/station[020812]") == "station 020812"
        assert short_path("teach/teach[031012]/measure") == "teach 031012 / measure"
        assert short_path("calibrate/local_intrinsics/capture") == "local_intrinsics / capture"
        out = io.StringIO()
        Console(out, io.StringIO()).event("retreat", {"path": "job/station[010812]/a/b/c/retreat", "camera": "local"})
        assert out.getvalue() == "station 010812 / retreat: target lost, retreat to the nearest waypoint (local camera)\n"

    def test_the_full_path_stays_in_the_log_file(self, tmp_path):
        """The structured log keeps the whole path; only the console shortens it."""
        from executive.run.console import LogSinks

        sinks = LogSinks()
        sinks.console = Console(io.StringIO(), io.StringIO())
        sinks.open_file(tmp_path / "run.log")
        import pytest
        import structlog

        with pytest.raises(structlog.DropEvent):
            sinks(None, "warning", {"event": "leaf_failed", "level": "warning", "path": self.PATH, "reason": "x"})
        sinks.close_file()
        assert json.loads((tmp_path / "run.log").read_text())["path"] == self.PATH

    def test_counts_are_plural_only_when_plural(self):
        """'1 station', '1 view', '1 frame', but '2 views'."""
        out = io.StringIO()
        console = Console(out, io.StringIO())
        console.event("job_started", {"task": "tasks/line3.yaml", "seed": 3, "lists": {"stations": 1}})
        console.event("search_done", {"poses": 1, "found": ["020812"], "missing": []})
        console.event("taught", {"code": "020812", "frames": 1})
        console.event("calibration_views_captured", {"purpose": "local", "views": 2})
        assert out.getvalue().splitlines() == ["line3: seed 3, 1 station", "search: 1 view, found 020812",
                                               "taught 020812 from 1 frame", "calibration local: 2 views captured"]
