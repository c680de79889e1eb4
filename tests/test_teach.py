"""Teaching the task table as a tree: run-tree tasks/teach_line3.yaml writes a table the job uses."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np

from executive.cli import main
from skills import geometry
from skills.sim.cell import build_sim_cell
from skills.vision.task_table import load_task_table

ROOT = Path(__file__).resolve().parents[1]


def test_teach_writes_a_table_close_to_the_ideal(tmp_path, capsys):
    """Each taught M2P_expected is near the ideal aligned pose; dots and image points are stored."""
    shutil.copytree(ROOT / "tasks", tmp_path / "tasks")
    shutil.copytree(ROOT / "trees", tmp_path / "trees")
    (tmp_path / "tasks" / "line3.tasktable.yaml").unlink()
    assert main([str(tmp_path / "tasks" / "teach_line3.yaml")]) == 0
    table = load_task_table(tmp_path / "tasks" / "line3.tasktable.yaml")
    assert table.codes == ("020812", "010812", "031012")
    cell = build_sim_cell(ROOT / "tasks" / "line3.scene.yaml", 1)
    for entry in table.entries:
        ideal = cell.truth_M2P_expected(entry.code)
        # The instrument's 5 um dot errors move a near-frontal PnP pose by ~0.1 mm in depth and ~0.1 deg
        # in tilt (size/distance ~ 1/8), the realistic calibration's ~0.1 % focal length and ~2 px principal
        # point by ~0.3 mm more; the same dots and camera model serve at the station, so alignment cancels it.
        assert np.linalg.norm(entry.M2P_expected[:3, 3] - ideal[:3, 3]) < 1.0
        assert np.degrees(geometry.rotation_angle(geometry.invert(ideal) @ entry.M2P_expected)) < 0.3
        assert np.all((entry.image_points_px > 0) & (entry.image_points_px < 2448))
    assert "wrote" in capsys.readouterr().out
