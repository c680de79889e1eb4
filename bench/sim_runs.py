"""What the accuracy benches share: a cell under a chosen error model, taught and run in-process, and
the statistics of the true pin-to-hole errors (the simulator's truth, read after the fact).

A run teaches the task table on a cell with the same error model (a fresh teaching mounting per
run: the teaching fixture's registration error, the pin's sag at the teaching pose and the camera's
warm-up state vary from run to run as they would between two teachings), then runs the job on a cell
with another seed. The rig calibration is the committed file (made on the realistic cell).
"""

from __future__ import annotations

import dataclasses
import io
import logging
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import structlog
import yaml

from executive.run.job import execute, station_results
from executive.trees.registry import load_plugins
from executive.trees.task import load_task

ROOT = Path(__file__).resolve().parents[1]
JOB_TASK = ROOT / "tasks" / "line3.yaml"
TEACH_TASK = ROOT / "tasks" / "teach_line3.yaml"


def quiet() -> None:
    structlog.configure(wrapper_class=structlog.make_filtering_bound_logger(logging.CRITICAL))
    load_plugins()


def scene_variant(error_model: dict, scratch: Path, name: str) -> Path:
    """The job's scene with its ``error_model:`` section replaced (validated when the cell loads it)."""
    base = load_task(JOB_TASK).cell.scene
    document = yaml.safe_load(Path(base).read_text())
    document["error_model"] = error_model
    path = scratch / f"{name}.scene.yaml"
    path.write_text(yaml.safe_dump(document, sort_keys=False))
    return path


def _args(seed: int, only: list[str]) -> SimpleNamespace:
    return SimpleNamespace(seed=seed, realtime=False, summary_json=None, save_frames=None, journal=None, only=only)


def teach(scene: Path, seed: int, table: Path) -> Path:
    """Teach the task table on a cell of ``scene`` (seed ``seed``), written to ``table``."""
    task = load_task(TEACH_TASK)
    task = dataclasses.replace(task, cell=dataclasses.replace(task.cell, scene=scene),
                               parameters={**task.parameters, "output": str(table)})
    with redirect_stdout(io.StringIO()), redirect_stderr(io.StringIO()):
        run = execute(task, _args(seed, []), journal=False)
    if isinstance(run, int) or not table.exists():
        msg = f"teaching on {scene} (seed {seed}) did not write {table}"
        raise RuntimeError(msg)
    return table


def run_job(scene: Path, table: Path, seed: int, parameters: dict, only: list[str] | None = None) -> list[dict]:
    """Run line3 on a cell of ``scene`` with the task table ``table``; the stations' results."""
    task = load_task(JOB_TASK)
    task = dataclasses.replace(task, cell=dataclasses.replace(task.cell, scene=scene), task_table=table,
                               parameters={**task.parameters, **parameters})
    with redirect_stdout(io.StringIO()), redirect_stderr(io.StringIO()):
        run = execute(task, _args(seed, only or []), journal=False)
    if isinstance(run, int):
        msg = f"line3 on {scene} (seed {seed}) did not start (exit {run})"
        raise RuntimeError(msg)
    return station_results(run.prepared)


def taught_run(scene: Path, scratch: Path, seed: int, parameters: dict, only: list[str] | None = None) -> list[dict]:
    """Teach (seed 100000 + seed), then run the job (seed), on cells of ``scene``."""
    table = teach(scene, 100_000 + seed, scratch / f"{scene.stem}.{seed}.tasktable.yaml")
    return run_job(scene, table, seed, parameters, only)


def _percentile(values: list[float], q: float) -> float | None:
    return float(np.percentile(values, q)) if values else None


def statistics(stations: list[dict]) -> dict:
    """Success rate over every station; true errors over every station with a truth, aligned or not."""
    known = [s for s in stations if s.get("true_lateral_mm") is not None]
    lateral = [float(s["true_lateral_mm"]) for s in known]
    tilt = [float(s["true_tilt_deg"]) for s in known]
    return {
        "success_rate": float(np.mean([bool(s["aligned"]) for s in stations])) if stations else None,
        "lateral_mm_median": _percentile(lateral, 50),
        "lateral_mm_p95": _percentile(lateral, 95),
        "tilt_deg_median": _percentile(tilt, 50),
        "tilt_deg_p95": _percentile(tilt, 95),
        "std_lateral_mm": float(np.std(lateral, ddof=1)) if len(lateral) > 1 else None,
        "std_tilt_deg": float(np.std(tilt, ddof=1)) if len(tilt) > 1 else None,
        "residual_mm_median": _percentile([float(s["residual_mm"]) for s in stations if s.get("residual_mm") is not None], 50),
        "residual_tool_mm_median": _percentile([float(s["residual_tool_mm"]) for s in stations
                                                if s.get("residual_tool_mm") is not None], 50),
        "fine_steps_median": _percentile([float(s["fine_steps"]) for s in stations], 50),
        "insertable_rate": float(np.mean([bool(s.get("insertable")) for s in known])) if known else None,
        "runs": len(stations),
    }
