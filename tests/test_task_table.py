"""The task table (paper Table 1): exact round trip, a layout a person can read, clear load errors."""

from __future__ import annotations

import numpy as np
import pytest

from skills import geometry
from skills.vision.targets import DOT_NAMES, CodedTarget
from skills.vision.task_table import TaskEntry, TaskTable, load_task_table, save_task_table
from skills.yamlsource import SourceError

# Table 1's target 061015: the measured C dot is at (16.118, 15.979).
TABLE1_C = (16.118, 15.979, 0.0)


def table(rng) -> TaskTable:
    entries = []
    for code in ("061015", "020812", "031012"):
        target = CodedTarget.manufactured(code, rng)
        dots = target.dots_mm.copy()
        if code == "061015":
            dots[1] = TABLE1_C
        M2P = geometry.from_rotvec(rng.normal(0.0, 0.2, 3), (-20.0, 15.0, 290.0) + rng.normal(0.0, 5.0, 3))
        image = rng.uniform(800.0, 1600.0, (8, 2))
        entries.append(TaskEntry(code, dots, image, M2P, 5.0))
    return TaskTable(tuple(entries), "local", "2026-12-13T11:00:00", 20221213, "line 3")


def saved(tmp_path, rng) -> tuple:
    path = tmp_path / "line3.tasktable.yaml"
    original = table(rng)
    save_task_table(path, original)
    return path, original


class TestRoundTrip:
    def test_save_then_load_gives_the_same_table(self, tmp_path, rng):
        """Codes, dots, image points and expected poses come back to the written decimals, in order."""
        path, original = saved(tmp_path, rng)
        loaded = load_task_table(path)
        assert loaded.codes == original.codes
        for a, b in zip(loaded.entries, original.entries):
            np.testing.assert_allclose(a.dots_mm, b.dots_mm, atol=0.5e-4)
            np.testing.assert_allclose(a.image_points_px, b.image_points_px, atol=0.5e-4)
            np.testing.assert_allclose(a.M2P_expected[:3, :3], b.M2P_expected[:3, :3], atol=0.5e-12)
            np.testing.assert_allclose(a.M2P_expected[:3, 3], b.M2P_expected[:3, 3], atol=0.5e-6)
            assert a.dot_diameter_mm == b.dot_diameter_mm
        assert (loaded.camera, loaded.date, loaded.seed, loaded.notes) == ("local", original.date, 20221213, "line 3")

    def test_saving_a_loaded_table_writes_the_same_text(self, tmp_path, rng):
        """Load then save is a fixed point: a regenerated file shows no spurious diff."""
        path, _ = saved(tmp_path, rng)
        again = tmp_path / "again.yaml"
        save_task_table(again, load_task_table(path))
        assert again.read_text() == path.read_text()

    def test_layout_reads_like_table_1(self, tmp_path, rng):
        """Per target: the code, one line per dot with Q and q, then R, t and the rotation vector."""
        path, _ = saved(tmp_path, rng)
        text = path.read_text()
        assert "format: task-table/1" in text
        assert "  - code: '061015'" in text
        assert "      - {name: C,     Q_mm: [16.1180, 15.9790,  0.0000]," in text
        block = text.split("  - code: '061015'")[1].split("  - code:")[0]
        assert [line.split("name: ")[1].split(",")[0] for line in block.splitlines() if "name:" in line] == list(DOT_NAMES)
        for key in ("M2P_expected:", "R:", "t_mm:", "rotvec_deg:"):
            assert key in block

    def test_entry_gives_the_measured_target(self, tmp_path, rng):
        """An entry's target carries the measured dots, for PnP."""
        path, _ = saved(tmp_path, rng)
        target = load_task_table(path).entry("061015").target()
        np.testing.assert_array_equal(target.dots_mm[1], TABLE1_C)

    def test_unknown_code_is_a_clear_key_error(self, tmp_path, rng):
        """Asking for a code the table lacks lists what it holds."""
        path, _ = saved(tmp_path, rng)
        with pytest.raises(KeyError, match="no target '010203'; it holds 061015, 020812, 031012"):
            load_task_table(path).entry("010203")


class TestCorruptedFiles:
    def edited(self, tmp_path, rng, old: str, new: str):
        path, _ = saved(tmp_path, rng)
        text = path.read_text()
        assert old in text, old
        path.write_text(text.replace(old, new, 1))
        return path

    def test_non_orthonormal_rotation_is_refused_with_key_and_found(self, tmp_path, rng):
        """A rotation with a stretched row is refused at R's line with what was expected and found."""
        path, _ = saved(tmp_path, rng)
        lines = path.read_text().splitlines()
        k = next(i for i, line in enumerate(lines) if line.strip() == "R:")
        lines[k + 1] = "        - [1.5, 0.0, 0.0]"
        path.write_text("\n".join(lines) + "\n")
        with pytest.raises(SourceError, match=rf":{k + 2}:\d+: key 'targets\[0\]\.M2P_expected\.R': expected an orthonormal rotation .* found \|R R\^T - I\| = 1\.25"):
            load_task_table(path)

    def test_wrong_point_shape_is_refused(self, tmp_path, rng):
        """An image point with three numbers is refused: expected 2, found 3."""
        path, _ = saved(tmp_path, rng)
        lines = path.read_text().splitlines()
        k = next(i for i, line in enumerate(lines) if "name: D," in line)
        lines[k] = lines[k].replace("q_px: [", "q_px: [1.0, ")
        path.write_text("\n".join(lines) + "\n")
        with pytest.raises(SourceError, match=r"key 'targets\[0\]\.dots\[2\]\.q_px': expected 2 numbers, found 3"):
            load_task_table(path)

    def test_missing_key_is_named(self, tmp_path, rng):
        """Without t_mm the error names the full key."""
        bad = self.edited(tmp_path, rng, "      t_mm:", "      t:")
        with pytest.raises(SourceError, match=r"key 'targets\[0\]\.M2P_expected\.t_mm': expected it here, found only R, t, rotvec_deg"):
            load_task_table(bad)

    def test_dots_out_of_order_are_refused(self, tmp_path, rng):
        """The dots must come in DOT_NAMES order."""
        bad = self.edited(tmp_path, rng, "{name: C,", "{name: X,")
        with pytest.raises(SourceError, match=r"key 'targets\[0\]\.dots\[1\]\.name': expected C \(order O, C, D, B, A, code1, code2, code3\), found 'X'"):
            load_task_table(bad)

    def test_rotvec_that_disagrees_with_r_is_refused(self, tmp_path, rng):
        """An edited rotation vector that no longer matches R says which to edit."""
        path, _ = saved(tmp_path, rng)
        lines = path.read_text().splitlines()
        k = next(i for i, line in enumerate(lines) if "rotvec_deg:" in line)
        lines[k] = "      rotvec_deg: [1.0, 2.0, 3.0]"
        path.write_text("\n".join(lines) + "\n")
        with pytest.raises(SourceError, match=r"rotvec_deg': expected the rotation vector of R, .* \(edit R, not this\), found \[1\.0, 2\.0, 3\.0\]"):
            load_task_table(path)

    def test_unquoted_code_is_refused(self, tmp_path, rng):
        """A code written as a number would lose its leading zero: refused."""
        bad = self.edited(tmp_path, rng, "code: '020812'", "code: 20812")
        with pytest.raises(SourceError, match=r"key 'targets\[1\]\.code': expected six digits in quotes"):
            load_task_table(bad)

    def test_duplicate_code_is_refused(self, tmp_path, rng):
        """Each target appears once."""
        bad = self.edited(tmp_path, rng, "code: '020812'", "code: '061015'")
        with pytest.raises(SourceError, match=r"found 061015 again \(first at targets\[0\]\)"):
            load_task_table(bad)

    def test_seven_dots_are_refused(self, tmp_path, rng):
        """A target has eight dots."""
        path, _ = saved(tmp_path, rng)
        lines = [line for line in path.read_text().splitlines() if "name: code3," not in line or "061015" in line]
        path.write_text("\n".join(lines) + "\n")
        with pytest.raises(SourceError, match=r"key 'targets\[0\]\.dots': expected 8 dots .* found 7 dots"):
            load_task_table(path)


def test_entry_validates_its_shapes():
    """A TaskEntry with 7 dots is refused at construction."""
    with pytest.raises(ValueError, match=r"expected dots \(8, 3\) and image points \(8, 2\), found \(7, 3\)"):
        TaskEntry("061015", np.zeros((7, 3)), np.zeros((8, 2)), np.eye(4), 5.0)
