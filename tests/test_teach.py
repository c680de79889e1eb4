"""Teaching the task table as a tree: run-tree tasks/teach_line3.yaml writes a table the job uses."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from executive.cli import main
from skills import geometry
from skills.sim.cell import build_sim_cell
from skills.vision.service import TargetObservation
from skills.vision.targets import CodedTarget
from skills.vision.task_table import load_task_table
from skills.vision.teaching import entry_from_mountings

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


def _observation(M2C: np.ndarray, points: np.ndarray, found: bool = True) -> TargetObservation:
    return TargetObservation("local", 0.0, "", "020812", found, M2C if found else None, points if found else None)


def test_several_mountings_give_their_mean_and_spread():
    """Two mountings turned and shifted symmetrically about a pose: the entry is that pose, the spread their offset."""
    base = geometry.from_rotvec((0.02, -0.01, 0.3), (1.0, -2.0, 300.0))
    turn, shift = np.radians(0.05), 0.04
    poses = [base @ geometry.from_rotvec((s * turn, 0.0, 0.0), (s * shift, 0.0, 0.0)) for s in (1, -1)]
    points = [np.full((8, 2), 100.0), np.full((8, 2), 102.0)]
    mountings = [[_observation(p, q)] * 2 for p, q in zip(poses, points)]
    dots = CodedTarget.nominal("020812").dots_mm
    entry, spread = entry_from_mountings("020812", dots, mountings, 5.0)
    np.testing.assert_allclose(entry.M2P_expected, base, atol=1e-9)
    np.testing.assert_allclose(entry.image_points_px, 101.0)
    assert spread.mountings == 2
    assert spread.rms_deg == pytest.approx(0.05, rel=1e-6) and spread.max_deg == pytest.approx(0.05, rel=1e-6)
    assert spread.rms_mm == pytest.approx(shift, rel=1e-3)
    one, alone = entry_from_mountings("020812", dots, mountings[:1], 5.0)
    np.testing.assert_allclose(one.M2P_expected, poses[0], atol=1e-9)
    assert alone.mountings == 1 and alone.rms_mm == pytest.approx(0.0, abs=1e-9) and alone.max_deg == pytest.approx(0.0, abs=1e-6)
    with pytest.raises(ValueError, match="none of 1 frames \\(mounting 2 of 2\\)"):
        entry_from_mountings("020812", dots, [mountings[0], [_observation(base, points[0], found=False)]], 5.0)


def _teach_one(tmp_path: Path, error_model: str, mountings: int) -> str:
    """Teach 020812 alone with ``mountings`` mountings on a copy of line 3 under ``error_model``; the table's notes."""
    shutil.copytree(ROOT / "tasks", tmp_path / "tasks")
    shutil.copytree(ROOT / "trees", tmp_path / "trees")
    scene = tmp_path / "tasks" / "line3.scene.yaml"
    scene.write_text(scene.read_text().replace("error_model: {profile: realistic}", f"error_model: {error_model}"))
    task = tmp_path / "tasks" / "teach_line3.yaml"
    task.write_text(task.read_text().replace('targets: ["020812", "010812", "031012"]', 'targets: ["020812"]'))
    assert main([str(task), "--set", f"teach_mountings={mountings}"]) == 0
    return load_task_table(tmp_path / "tasks" / "line3.tasktable.yaml").notes


def test_remounting_shows_the_fixtures_registration_in_the_spread(tmp_path, capsys):
    """Each mounting on the simulated tool draws its own registration: with the source on, the taught
    mountings spread by about its sigma (0.025 deg per axis); with it off, only by the pixel noise."""

    def spread(notes: str) -> tuple[float, float]:
        found = re.search(r"020812 4x: rms ([0-9.]+) mm ([0-9.]+) deg", notes)
        assert found, notes
        return float(found[1]), float(found[2])

    mm_on, deg_on = spread(_teach_one(tmp_path / "on", "{profile: ideal, fixture_registration: true}", 4))
    mm_off, deg_off = spread(_teach_one(tmp_path / "off", "{profile: ideal}", 4))
    assert 0.01 < deg_on < 0.1 and deg_off < deg_on / 2
    assert 0.005 < mm_on < 0.2 and mm_off < mm_on / 2
    assert "4 mountings, spread rms" in capsys.readouterr().out
