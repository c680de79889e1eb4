"""The whole calibration on rendered frames of the simulated cell (a short run of bench/calibration.py, i.e. the calibration tree)."""

from __future__ import annotations

import importlib.util
import pathlib

import pytest

BENCH = pathlib.Path(__file__).resolve().parents[1] / "bench" / "calibration.py"


def load_bench():
    spec = importlib.util.spec_from_file_location("bench_calibration", BENCH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.slow
def test_short_simulated_calibration_meets_the_targets():
    """Ten poses per step: G2P within 0.02 deg and 0.3 mm and better than LI; focal lengths within 0.1 %."""
    result = load_bench().run(seed=5, n_poses=10, n_intrinsic=12)
    assert result["G2P_rot_deg"] <= 0.02 and result["G2P_trans_mm"] <= 0.3
    assert result["G2P_trans_mm"] < result["G2P_trans_mm_initial"]
    assert result["focal_rel_err_local"] <= 1e-3 and result["focal_rel_err_global"] <= 1e-3
    # The method itself, fed the arm's true poses; the reported ones carry the arm's model error.
    assert result["F2P_rot_deg_true_poses"] <= 0.02 and result["F2P_trans_mm_true_poses"] <= 0.3
    assert result["F2P_trans_mm"] < 3.0  # off by about the arm's model error, no more
