"""The run report: what it reads from a journal, and the page itself opened in headless Chromium, offline."""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

import numpy as np
import pytest
import structlog

from executive.cli import main
from executive.journal import read_journal
from executive.run.job import record_job
from executive.trees.registry import load_plugins
from executive.view.run_data import run_data, status_at

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run"]
RETREAT = "job/station[020812]/align_or_record_failure/align/relocalise/attempt/servo_or_retreat/recover/retreat"


@pytest.fixture(scope="module")
def lost_target_journal(tmp_path_factory):
    """One station whose local camera loses the target as the fine servo starts: a fault and a retreat."""
    load_plugins()
    directory = tmp_path_factory.mktemp("journal")
    plan = ROOT / "tests/replays/fine_servo_target_lost.faults.yaml"  # a file: the re-render reads it again
    run = record_job(ROOT / "tasks/line3.yaml", only=["020812"], faults=plan, journal=directory / "lost.jsonl",
                     directory=directory)
    return run.journal


@pytest.fixture(scope="module")
def report(lost_target_journal, tmp_path_factory):
    """run-tree --report FILE JOURNAL: the frames re-rendered from the journal in simulation."""
    out = tmp_path_factory.mktemp("report") / "report.html"
    assert main(["--report", str(out), str(lost_target_journal)]) == 0
    structlog.reset_defaults()
    return out


class TestRunData:
    def test_journal_gives_stations_steps_measurements_and_marks(self, lost_target_journal):
        """The station's Table 2 rows, every vision call, arm poses, and the fault and retreat as marks."""
        data = run_data(read_journal(lost_target_journal))
        (station,) = data.stations
        assert station.code == "020812" and station.result["aligned"]
        stages = [s.stage for s in station.steps]  # the retreat re-localises: a second initial, coarse pair
        assert stages[0] == "initial" and "coarse" in stages and stages[-1] == "fine"
        assert station.steps[0].rotation_deg > 1.0 > station.steps[-1].rotation_deg
        lost = [m for m in data.measurements if m.camera == "local" and not m.found]
        assert len(lost) == 2 and all(m.station == "020812" for m in lost)
        assert {e.kind for e in data.events} >= {"fault", "retreat"}
        assert len(data.poses) > 5

    def test_status_at_replays_the_changes(self, lost_target_journal):
        """A node's status at a tick is its last change at or before it; absent before it first ticks."""
        journal = read_journal(lost_target_journal)
        changes = [(r["tick"], r["status"][RETREAT]) for r in journal.ticks if RETREAT in (r.get("status") or {})]
        assert changes and changes[0][1] == "RUNNING"
        first_tick = changes[0][0]
        assert RETREAT not in status_at(journal.ticks, first_tick - 1)
        assert status_at(journal.ticks, first_tick)[RETREAT] == "RUNNING"


class TestReportFile:
    def test_the_page_is_self_contained(self, report):
        """No external script, style, image or link: everything inline (data URIs, inline SVG)."""
        html = report.read_text(encoding="utf-8")
        assert not re.search(r"""(src|href)\s*=\s*["']?(https?:|//)""", html)
        assert "@import" not in html and "<link" not in html
        assert html.count("data:image/jpeg;base64,") >= 6  # views and crops
        assert html.count("<svg") >= 3

    def test_report_after_a_run(self, tmp_path, capsys, monkeypatch):
        """run-tree TASK --report FILE: the frames come from the run itself (no re-render)."""
        monkeypatch.chdir(tmp_path)
        out = tmp_path / "run.html"
        assert main([str(ROOT / "tasks/line3.yaml"), "--only", "031012", "--report", str(out)]) == 0
        structlog.reset_defaults()
        assert "frames from the run" in out.read_text(encoding="utf-8")
        assert f"report: {out}" in capsys.readouterr().out

    def test_report_from_the_frames_a_run_saved(self, tmp_path, capsys):
        """--save-frames DIR during the run, then --report FILE --frames DIR JOURNAL: no re-render needed."""
        journal, frames = tmp_path / "run.jsonl", tmp_path / "frames"
        assert main([str(ROOT / "tasks/line3.yaml"), "--only", "031012", "--journal", str(journal),
                     "--save-frames", str(frames)]) == 0
        out = tmp_path / "saved.html"
        assert main(["--report", str(out), "--frames", str(frames), str(journal)]) == 0
        structlog.reset_defaults()
        data = run_data(read_journal(journal))
        html = out.read_text(encoding="utf-8")
        assert f"{len(data.measurements)} of {len(data.measurements)} found by digest" in html
        assert html.count('class="view frame"') == len(data.measurements)

    def test_a_journal_whose_task_is_gone_still_reports(self, lost_target_journal, tmp_path):
        """The task file moved: everything from the journal is shown, the tree from its paths, no frames."""
        lines = Path(lost_target_journal).read_text().splitlines()
        header = json.loads(lines[0]) | {"task": str(tmp_path / "moved.yaml")}
        moved = tmp_path / "moved.jsonl"
        moved.write_text("\n".join([json.dumps(header), *lines[1:]]) + "\n")
        out = tmp_path / "moved.html"
        assert main(["--report", str(out), str(moved)]) == 0
        html = out.read_text(encoding="utf-8")
        assert "does not load" in html and "data:image/jpeg" not in html
        assert f'data-path="{RETREAT}"' in html and "Station 020812" in html

    def test_a_missing_extra_is_named_before_anything_runs(self, tmp_path, capsys, monkeypatch):
        """Without the mcap package: exit 2 and the pip command, no run, no traceback."""
        import importlib.util

        real = importlib.util.find_spec
        monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "mcap" else real(name, *a))
        assert main([str(ROOT / "tasks/line3.yaml"), "--export-mcap", str(tmp_path / "x.mcap")]) == 2
        captured = capsys.readouterr()
        assert "mcap is missing" in captured.err and "station-align[report,mcap]" in captured.err
        assert "journal:" not in captured.out and not (tmp_path / "x.mcap").exists()

    def test_a_journal_that_is_not_there_exits_2(self, tmp_path, capsys):
        """A missing journal: one line on stderr, exit 2, no traceback."""
        assert main(["--report", str(tmp_path / "r.html"), str(tmp_path / "missing.jsonl")]) == 2
        assert "missing.jsonl" in capsys.readouterr().err


def _browser():
    if not CHROMIUM.exists() and os.environ.get("CI"):
        pytest.fail(f"{CHROMIUM} is absent in CI: .ci/run installs Debian's chromium package")
    if not CHROMIUM.exists():
        pytest.skip(f"{CHROMIUM} is absent: install Debian's chromium package (.ci/run does)")
    playwright = pytest.importorskip("playwright.sync_api", reason="the test extra installs playwright")
    return playwright


class TestReportInChromium:
    def test_the_page_works_offline(self, report, lost_target_journal, tmp_path):
        """Offline Chromium: no console errors or failed requests; the scrubber shows the journal's status at
        tick N; frames and plots are drawn (not blank); a screenshot is written."""
        sync_api = _browser()
        journal = read_journal(lost_target_journal)
        retreat_ticks = [r["tick"] for r in journal.ticks if (r.get("status") or {}).get(RETREAT) == "RUNNING"]
        tick = retreat_ticks[0] + 1
        expected = status_at(journal.ticks, tick)[RETREAT]
        errors, failed, blocked = [], [], []
        with sync_api.sync_playwright() as p:
            browser = p.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
            try:
                page = browser.new_page(viewport={"width": 1400, "height": 1000})

                def route(r):
                    if r.request.url.startswith(("file://", "data:")):
                        r.continue_()
                    else:
                        blocked.append(r.request.url)
                        r.abort()

                page.route("**/*", route)
                page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
                page.on("pageerror", lambda e: errors.append(str(e)))
                page.on("requestfailed", lambda r: failed.append(r.url))
                page.goto(report.as_uri())
                page.wait_for_load_state("load")

                page.locator("#tick-slider").fill(str(tick))
                assert page.locator("#tick-label").inner_text().startswith(f"tick {tick}")
                node = page.locator(f'#tree .node[data-path="{RETREAT}"]')
                assert node.get_attribute("data-status") == expected == "RUNNING"
                # Keys: with "only ticks where something changed", -> jumps to the next tick that changed.
                changed = [r["tick"] for r in journal.ticks if r.get("status") or r.get("writes") or r.get("notes")]
                page.locator("#tick-slider").focus()
                page.keyboard.press("ArrowRight")
                after = min(t for t in changed if t > tick)
                assert page.locator("#tick-label").inner_text().startswith(f"tick {after}")
                assert node.get_attribute("data-status") == status_at(journal.ticks, after).get(RETREAT, "-")
                page.locator("#jump-running").click()
                assert page.locator("#tree .node.focus").get_attribute("data-status") == "RUNNING"

                spreads = page.evaluate("""() => Array.from(document.querySelectorAll('img.frame')).map(img => {
                    const c = document.createElement('canvas'); c.width = 64; c.height = 64;
                    const g = c.getContext('2d'); g.drawImage(img, 0, 0, 64, 64);
                    const d = g.getImageData(0, 0, 64, 64).data; let lo = 255, hi = 0;
                    for (let k = 0; k < d.length; k += 4) { lo = Math.min(lo, d[k + 1]); hi = Math.max(hi, d[k + 1]); }
                    return img.naturalWidth > 0 ? hi - lo : -1; })""")
                assert len(spreads) >= 4 and min(spreads) > 20, spreads
                plots = page.evaluate("""() => Array.from(document.querySelectorAll('.plot svg')).map(svg => {
                    const box = svg.getBoundingClientRect();
                    return [box.width, box.height, svg.querySelectorAll('path, use').length]; })""")
                assert len(plots) >= 3 and all(w > 150 and h > 100 and n > 10 for w, h, n in plots), plots
                shot = tmp_path / "report.png"
                page.screenshot(path=str(shot), full_page=True)
            finally:
                browser.close()
        assert not errors, errors
        assert not failed and not blocked, (failed, blocked)
        assert shot.stat().st_size > 50_000


class TestMcapExport:
    def test_mcap_reads_back_with_its_topics_schemas_and_counts(self, lost_target_journal, tmp_path):
        """run-tree --export-mcap: Foxglove schemas per topic; one transform per arm pose and measured target,
        one image and one annotation set per frame, one residual per Table 2 row, one log per status change."""
        from mcap.reader import make_reader

        from executive.view.mcap import TOPICS

        out = tmp_path / "run.mcap"
        assert main(["--export-mcap", str(out), str(lost_target_journal)]) == 0
        structlog.reset_defaults()
        journal = read_journal(lost_target_journal)
        data = run_data(journal)
        with out.open("rb") as stream:
            reader = make_reader(stream)
            summary = reader.get_summary()
            schemas = {channel.topic: summary.schemas[channel.schema_id].name for channel in summary.channels.values()}
            counts = {channel.topic: summary.statistics.channel_message_counts.get(cid, 0)
                      for cid, channel in summary.channels.items()}
            first_tf = next(m for _, c, m in reader.iter_messages(topics=["/tf"]))
        assert schemas == TOPICS
        assert schemas["/tf"] == "foxglove.FrameTransforms" and schemas["/tree/status"] == "foxglove.Log"
        found = sum(m.found for m in data.measurements if m.call == "vision.locate")  # a pose of the target
        assert counts["/tf"] == 1 + len(data.poses) + found  # the camera mounts once, then every pose
        for camera in ("local", "global"):
            frames = sum(m.camera == camera for m in data.measurements)
            assert counts[f"/camera/{camera}/image"] == counts[f"/camera/{camera}/annotations"] == frames > 0
        assert counts["/residual"] == sum(len(s.steps) for s in data.stations)
        assert counts["/tree/status"] == sum(len(r.get("status") or {}) for r in journal.ticks)
        assert counts["/events"] == len(data.events) >= 2
        mounts = {t["child_frame_id"]: t for t in json.loads(first_tf.data)["transforms"]}
        assert set(mounts) == {"local_camera", "global_camera"}
        assert 0.01 < np.linalg.norm([mounts["local_camera"]["translation"][k] for k in "xyz"]) < 1.0  # metres
