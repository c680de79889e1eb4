"""Line 100: the generated scene, its taught task table and its task file agree and load."""

from __future__ import annotations

import importlib.util
import pathlib

import numpy as np
import pytest

from executive.trees.prepare import prepare
from executive.trees.registry import load_plugins
from executive.trees.task import load_task
from skills.sim.scene import load_scene

TASKS = pathlib.Path(__file__).resolve().parents[1] / "tasks"


def test_line100_has_100_taught_stations_on_several_surfaces():
    """The scene's 100 stations (distinct codes) are all in the task table the job iterates over."""
    load_plugins()
    world = load_scene(TASKS / "line100.scene.yaml")
    codes = [s.code for s in world.stations]
    assert len(codes) == 100 == len(set(codes))
    prepared = prepare(load_task(TASKS / "line100.yaml"))
    assert sorted(item["code"] for item in prepared.context["stations"]) == sorted(codes)
    normals = np.array([-s.H2B[:3, 2] for s in world.stations])  # the surfaces' outward normals
    assert len({tuple(np.round(n, 0)) for n in normals}) >= 4  # several surfaces, not one wall
    positions = np.array([s.H2B[:3, 3] for s in world.stations])
    nearest = np.sort(np.linalg.norm(positions[:, None] - positions[None], axis=2), axis=1)[:, 1]
    assert nearest.min() < 130.0  # some stations close together


@pytest.mark.slow
def test_the_generator_reproduces_the_committed_scene(tmp_path, monkeypatch):
    """make_line100.py with its default seed writes the scene in the repository, byte for byte."""
    spec = importlib.util.spec_from_file_location("make_line100", TASKS / "make_line100.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    text = module.scene_text(module.generate(100, 100), 100)
    assert text == (TASKS / "line100.scene.yaml").read_text()
