"""The rig calibration file: exact round trip, readable layout, and clear errors for corrupted files."""

from __future__ import annotations

import re

import numpy as np
import pytest

from skills import geometry
from skills.vision.calibration.refine import TransformStd
from skills.vision.calibration_file import (
    CalibratedTransform, CameraCalibration, RigCalibration, load_calibration, make_rig_calibration, save_calibration,
)
from skills.yamlsource import SourceError


def calibration(rng) -> RigCalibration:
    """A calibration with awkward floats (no short decimal forms)."""
    cameras = {}
    for name, f in (("global", 1753.6), ("local", 2354.0)):
        K = np.array([[f + rng.normal(), 0.0, 1223.5 + rng.normal()], [0.0, f + rng.normal(), 1023.5 + rng.normal()], [0.0, 0.0, 1.0]])
        cameras[name] = CameraCalibration(name, 2448, 2048, K, rng.normal(0.0, 0.01, 5), float(rng.uniform(0.005, 0.05)))
    G2P = geometry.from_rotvec(rng.normal(0.0, 0.01, 3), (160.0, 0.0, -10.0) + rng.normal(0.0, 1.0, 3))
    F2P = geometry.from_rotvec(rng.normal(0.0, 0.01, 3), (-75.0, 0.0, -60.0) + rng.normal(0.0, 1.0, 3))
    std = TransformStd(np.radians([0.001, 0.002, 0.0015]), np.array([0.01, 0.02, 0.03]))
    return RigCalibration(
        cameras, CalibratedTransform(G2P, std, 0.0081), CalibratedTransform(F2P, std, 0.0056),
        "2026-12-13T11:00:00", 20221213, "simulated cell, it's a test",
    )


def write(tmp_path, text: str):
    path = tmp_path / "rig.calibration.yaml"
    path.write_text(text, encoding="utf-8")
    return path


class TestRoundTrip:
    def test_save_then_load_gives_the_same_numbers(self, tmp_path, rng):
        """Every matrix, coefficient and uncertainty comes back bit for bit."""
        original = calibration(rng)
        path = tmp_path / "rig.calibration.yaml"
        save_calibration(path, original)
        loaded = load_calibration(path)
        for name in ("global", "local"):
            np.testing.assert_array_equal(loaded.cameras[name].K, original.cameras[name].K)
            np.testing.assert_array_equal(loaded.cameras[name].dist, original.cameras[name].dist)
            assert loaded.cameras[name].rms_px == original.cameras[name].rms_px
            assert (loaded.cameras[name].width, loaded.cameras[name].height) == (2448, 2048)
        for key in ("G2P", "F2P"):
            np.testing.assert_array_equal(getattr(loaded, key).matrix, getattr(original, key).matrix)
            np.testing.assert_allclose(getattr(loaded, key).std.rotation_rad, getattr(original, key).std.rotation_rad, rtol=1e-15)
        assert (loaded.date, loaded.seed, loaded.notes) == (original.date, original.seed, original.notes)

    def test_file_is_versioned_and_readable(self, tmp_path, rng):
        """The file names its format, and a matrix is written one row per line."""
        path = tmp_path / "rig.calibration.yaml"
        save_calibration(path, calibration(rng))
        text = path.read_text()
        assert "format: rig-calibration/1" in text
        assert re.search(r"G2P:.*\n  matrix:\n    - \[.*\]\n    - \[.*\]\n    - \[.*\]\n    - \[ *0\.0, +0\.0, +0\.0, +1\.0\]", text)

    def test_camera_model_from_the_file(self, tmp_path, rng):
        """A loaded camera becomes a CameraModel with the calibrated K."""
        path = tmp_path / "rig.calibration.yaml"
        save_calibration(path, calibration(rng))
        model = load_calibration(path).cameras["local"].camera_model()
        assert model.width == 2448 and model.K[0, 0] > 2300


class TestCorruptedFiles:
    def corrupt(self, tmp_path, rng, old: str, new: str, count: int = 1):
        path = tmp_path / "good.yaml"
        save_calibration(path, calibration(rng))
        text = path.read_text()
        assert old in text, old
        return write(tmp_path, text.replace(old, new, count))

    def test_non_orthonormal_rotation_names_file_line_key_expected_and_found(self, tmp_path, rng):
        """A scaled rotation row is refused at the matrix's line with what was expected and found."""
        path = tmp_path / "good.yaml"
        save_calibration(path, calibration(rng))
        lines = path.read_text().splitlines()
        row = next(i for i, line in enumerate(lines) if line.startswith("F2P:")) + 2
        lines[row] = "    - [1.02, 0.0, 0.0, -75.0]"
        bad = write(tmp_path, "\n".join(lines) + "\n")
        with pytest.raises(SourceError, match=r"rig\.calibration\.yaml:\d+:\d+: key 'F2P\.matrix': expected an orthonormal rotation .* found \|R R\^T - I\| = ") as error:
            load_calibration(bad)
        assert error.value.where.line == row + 1  # 1-based: the matrix's first row, the one corrupted

    def test_wrong_shape_says_what_it_found(self, tmp_path, rng):
        """A 2-row camera matrix is refused: expected 3 x 3, found 2 x 3."""
        path = tmp_path / "good.yaml"
        save_calibration(path, calibration(rng))
        lines = path.read_text().splitlines()
        k = next(i for i, line in enumerate(lines) if line.strip() == "K:")
        del lines[k + 3]
        bad = write(tmp_path, "\n".join(lines) + "\n")
        with pytest.raises(SourceError, match=r"key 'cameras\.global\.K': expected 3 x 3 numbers, found 2 x 3"):
            load_calibration(bad)

    def test_missing_key_is_named(self, tmp_path, rng):
        """Without the distortion line the error names the full key and what the mapping holds."""
        bad = self.corrupt(tmp_path, rng, "    distortion:", "    distortion_gone:")
        with pytest.raises(SourceError, match=r"key 'cameras\.global\.distortion': expected it here, found only image_size, K, distortion_gone"):
            load_calibration(bad)

    def test_wrong_format_version_is_refused(self, tmp_path, rng):
        """A future format is not read as this one."""
        bad = self.corrupt(tmp_path, rng, "format: rig-calibration/1", "format: rig-calibration/2")
        with pytest.raises(SourceError, match=r":3:\d+: key 'format': expected rig-calibration/1, found 'rig-calibration/2'"):
            load_calibration(bad)

    def test_missing_camera_is_refused(self, tmp_path, rng):
        """Both cameras must be there."""
        bad = self.corrupt(tmp_path, rng, "  local:", "  near:")
        with pytest.raises(SourceError, match=r"key 'cameras\.local': expected it here, found only global, near"):
            load_calibration(bad)

    def test_bad_camera_matrix_is_refused(self, tmp_path, rng):
        """A last row other than (0, 0, 1) is not a camera matrix."""
        path = tmp_path / "good.yaml"
        save_calibration(path, calibration(rng))
        text = re.sub(r"      - \[ *0\.0, +0\.0, +1\.0\]", "      - [0.0, 0.1, 1.0]", path.read_text(), count=1)
        bad = write(tmp_path, text)
        with pytest.raises(SourceError, match=r"key 'cameras\.global\.K': expected a camera matrix"):
            load_calibration(bad)

    def test_negative_uncertainty_is_refused(self, tmp_path, rng):
        """A standard deviation cannot be negative."""
        bad = self.corrupt(tmp_path, rng, "std_translation_mm: [0.01", "std_translation_mm: [-0.01")
        with pytest.raises(SourceError, match=r"key 'G2P\.std_translation_mm': expected numbers >= 0\.0"):
            load_calibration(bad)

    def test_not_yaml_mapping_is_refused(self, tmp_path):
        """A file that is a list is refused at its first line."""
        with pytest.raises(SourceError, match=r":1:1: file: expected a mapping"):
            load_calibration(write(tmp_path, "- 1\n- 2\n"))

    def test_save_refuses_a_non_rigid_transform(self, tmp_path, rng):
        """Nothing invalid is written in the first place."""
        good = calibration(rng)
        bad = RigCalibration(good.cameras, CalibratedTransform(np.diag([1.0, 1.0, -1.0, 1.0]), good.G2P.std, 0.0), good.F2P, good.date, good.seed)
        with pytest.raises(ValueError, match="G2P: expected an orthonormal"):
            save_calibration(tmp_path / "x.yaml", bad)


def test_make_rig_calibration_from_results(tmp_path, rng):
    """Calibration results become a file whose G2P RMS pools both cameras' points."""
    from types import SimpleNamespace

    good = calibration(rng)
    intrinsics = {
        name: SimpleNamespace(image_size=(2448, 2048), K=c.K, dist=c.dist, rms_px=c.rms_px) for name, c in good.cameras.items()
    }
    g2p = SimpleNamespace(G2P=good.G2P.matrix, G2P_std=good.G2P.std, rms_px_local=0.006, rms_px_global=0.008,
                          per_view_rms_px_local=np.zeros(10), per_view_rms_px_global=np.zeros(10))
    f2p = SimpleNamespace(F2P=good.F2P.matrix, F2P_std=good.F2P.std, rms_px=0.0056)
    made = make_rig_calibration(intrinsics["local"], intrinsics["global"], g2p, f2p, "2026-12-13", 7)
    save_calibration(tmp_path / "r.yaml", made)
    loaded = load_calibration(tmp_path / "r.yaml")
    assert loaded.G2P.rms_px == pytest.approx(np.sqrt((0.006**2 + 0.008**2) / 2))
    np.testing.assert_array_equal(loaded.cameras["global"].K, good.cameras["global"].K)
    assert loaded.seed == 7
