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


def test_line100_stations_are_laid_out_clear_of_singularities_and_of_each_other():
    """Every aligned pose (and its approach along the pin axis) keeps the UR10's wrist and elbow 15 deg
    from straight, and no station's target overlaps another's target or hole (the generator's rules)."""
    from skills.robot.reach import MIN_SINGULARITY_DEG
    from skills.robot.ur_kinematics import DHParameters, inverse
    from skills.sim.cell import ELBOW_UP_SEED
    from skills import geometry
    from skills.sim.rig import PIN_LENGTH_MM

    world = load_scene(TASKS / "line100.scene.yaml")
    dh = DHParameters.ur10()
    q_start = inverse(dh, world.start_F2B, ELBOW_UP_SEED)
    F2T = geometry.invert(geometry.make_transform(np.eye(3), (0.0, 0.0, PIN_LENGTH_MM)))
    bends = []
    for station in world.stations:
        for back in (0.0, 150.0):
            q = inverse(dh, station.H2B @ geometry.make_transform(np.eye(3), (0.0, 0.0, -back)) @ F2T, q_start)
            bends.append(min(abs(np.sin(q[4])), abs(np.sin(q[2]))))
    assert np.degrees(np.arcsin(min(bends))) >= MIN_SINGULARITY_DEG - 1.0
    middles = np.array([geometry.transform_points(s.M2B, [(18.25, 18.25, 0.0)])[0] for s in world.stations])
    holes = np.array([s.H2B[:3, 3] for s in world.stations])
    between = np.linalg.norm(middles[:, None] - middles[None], axis=2) + np.eye(len(middles)) * 1e6
    assert between.min() > 80.0  # a target spans ~60 mm: none overlaps another
    to_holes = np.linalg.norm(middles[:, None] - holes[None], axis=2) + np.eye(len(middles)) * 1e6
    assert to_holes.min() > 40.0


def test_line100_search_plans_at_most_half_the_grids_views():
    """The start-pose search plans its first views from the drawing: on line 100 at most 4 views (the
    paper's 0.5 m grid takes 9) cover all but at most one code (which the views or the second plan then
    find; bench/scale.py runs the whole search)."""
    from py_trees.common import Status
    from structlog.testing import capture_logs

    from executive.testing import Harness

    def first_plan(view_back_mm=None):
        h = Harness.from_task(TASKS / "line100.yaml", seed=3, only=["010812"])
        if view_back_mm is not None:
            h.node(h.path("*/search")).params["view_back_mm"] = view_back_mm
        with capture_logs() as logs:
            h.tick_until(h.path("*/search"), Status.RUNNING, max_ticks=100)
        (plan,) = [entry for entry in logs if entry["event"] == "search_plan"]
        return plan

    plan = first_plan()
    assert plan["wanted"] == 100
    assert plan["views"] <= 4 and plan["covered"] >= 99
    # Views no farther back than 450 mm (start poses nearer their targets, fewer closer looks): 5 views.
    assert first_plan(450.0)["views"] == 5
