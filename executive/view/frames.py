"""The frames a run report shows: from the run itself, or re-rendered from its journal in simulation.

A journal keeps each frame's digest, not its pixels. In simulation the same task, seed and options
run again give the same frames (the simulated cell renders them from its own truth, on its side);
each snapshot is matched to the journal by digest, so a frame that came out different (another
machine's floating point) is shown with a note rather than passed off as the run's.
"""

from __future__ import annotations

import dataclasses
import io
import tempfile
from contextlib import redirect_stdout
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import structlog

from executive.journal import Journal, decode, resolve_path
from executive.view.run_data import RunData, run_data
from skills.vision.snapshots import SnapshotCollector, saved_snapshots

log = structlog.get_logger("executive.run.report")


def load_task_of(journal: Journal) -> Any:
    """The journal's task, with the run's parameters (its --set overrides included)."""
    from executive.trees.task import load_task

    task = load_task(resolve_path(journal.header["task"]))
    if "parameters" in journal.header:
        task = dataclasses.replace(task, parameters=decode(journal.header["parameters"]))
    return task


# What a task that no longer loads raises: a bad or moved file (TreeError and SourceError are ValueErrors).
TASK_ERRORS = (OSError, ValueError, KeyError)


def prepared_of(journal: Journal) -> tuple[Any, str]:
    """The journal's task prepared again (its tree, calibration, task table), or (None, why not)."""
    from executive.run.replay import JobAdapter

    try:
        return JobAdapter().prepare(load_task_of(journal), dict(journal.header)), ""
    except TASK_ERRORS as error:
        return None, f"the task {journal.header.get('task')} does not load ({error})"


def camera_models(prepared: Any) -> dict[str, Any] | None:
    """Each camera's calibrated model (for reprojection), or None without a calibration."""
    calibration = None if prepared is None else prepared.calibration
    if calibration is None:
        return None
    return {name: camera.camera_model() for name, camera in calibration.cameras.items()}


def faults_file(journal: Journal) -> Path | None:
    """The faults/1 file a run injected: the header names its description, and lists the file among its files."""
    for name in journal.header.get("files") or {}:
        path = resolve_path(name)
        if path.suffix in (".yaml", ".yml") and path.is_file():
            with path.open(encoding="utf-8") as stream:
                if any(line.strip() == "format: faults/1" for line in stream.read(400).splitlines()):
                    return path
    return None


def journal_frames(journal: Journal, saved: str | Path | None = None) -> tuple[SnapshotCollector | None, str]:
    """The frames of a journal's measurements and where they come from: the folder the run saved them in
    (``--save-frames DIR``) when given, else re-rendered in simulation."""
    data = run_data(journal)
    if saved is None:
        return rerender(journal, data)
    targets = {m.digest: ([SimpleNamespace(code=m.code, points_px=m.points_px)] if m.found and m.points_px is not None else [])
               for m in data.measurements}
    collector = saved_snapshots(saved, targets)
    found = sum(m.digest in collector.snapshots for m in data.measurements)
    return collector, f"frames saved by the run in {saved} (with its detections drawn): {found} of {len(data.measurements)} found by digest"


def rerender(journal: Journal, data: RunData) -> tuple[SnapshotCollector | None, str]:
    """Run the journal's task again on the simulated cell (faults and all), keeping a snapshot of every frame.

    Returns:
        (the collector, a sentence saying where the frames come from); (None, why not) when the run
        was not simulated or its task no longer loads.
    """
    from executive.run import job

    if journal.header.get("clock") != "sim" or (journal.header.get("args") or {}).get("robot"):
        return None, "no frames: the run was not simulated and saved none"
    try:
        task = load_task_of(journal)
    except TASK_ERRORS as error:  # a moved or broken task file: the report still shows everything else
        return None, f"no frames: the task {journal.header.get('task')} does not load ({error})"
    if task.cell.kind != "sim":
        return None, "no frames: a real cell's run that saved none"
    recorded = dict(journal.header.get("args") or {})
    faults = faults_file(journal) if recorded.get("faults") else None
    if recorded.get("faults") and faults is None:
        return None, "no frames: the run injected faults whose file is not among the journal's files"
    # Faults are armed by the run's recording: the re-run journals too, into a directory thrown away after.
    collector = SnapshotCollector(limit=max(50, 2 * len(data.measurements)))
    with tempfile.TemporaryDirectory(prefix="rerender-") as scratch:
        args = SimpleNamespace(seed=journal.header.get("seed"), only=list(recorded.get("only") or []), overrides=[],
                               resume=None if not recorded.get("resume") else str(resolve_path(recorded["resume"])),
                               faults=None if faults is None else str(faults), robot=None, realtime=False,
                               save_frames=None, journal=str(Path(scratch) / "rerender.jsonl"), journal_directory=scratch,
                               max_sim_time_s=data.sim_time_s + 60.0)
        # Every frame, not only the digests the journal names: on another machine the re-run's pixels may
        # differ in the last bit, and the frame at the same call is then shown with a note.
        with redirect_stdout(io.StringIO()), structlog.testing.capture_logs():  # the re-run is silent
            run = job.execute(task, args, frame_sink=collector)
    if isinstance(run, int):
        return None, f"no frames: re-running the task in simulation failed (exit {run})"
    matched = sum(m.digest in collector.snapshots for m in data.measurements)
    return collector, (f"re-rendered in simulation from the journal: {matched} of {len(data.measurements)} "
                       f"frames identical to the run's (matched by digest; any other is the re-run's frame at the same call)")
