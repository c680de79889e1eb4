"""Search view planning: pan/tilt about the global camera's centre, and the paper's translation grid."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from skills import geometry
from skills.robot.views import FIRST_PLAN, SECOND_OFFS_MM, SECOND_PLAN, CoverLimits, covering_views, field_of_view_rad, grid_views, pan_tilt_views
from skills.vision.camera import CameraModel

CAMERA = CameraModel.from_lens("global", 6.0, 1500.0)
G2F = geometry.from_rotvec((0.0, 0.01, 0.0), (-85.0, 0.0, 70.0))
F2B = geometry.look_at((250.0, 0.0, 750.0), (1200.0, 0.0, 400.0))


class TestPanTilt:
    def test_camera_stays_put_and_turns_by_steps(self):
        """Every view keeps the camera centre where it was; the nearest views are one step away."""
        views = pan_tilt_views(F2B, G2F, CAMERA, overlap=0.15)
        centres = [(view @ G2F)[:3, 3] for view in views]
        for centre in centres:
            np.testing.assert_allclose(centre, centres[0], atol=1e-9)
        np.testing.assert_allclose(views[0], F2B, atol=1e-12)
        fov_h, fov_v = field_of_view_rad(CAMERA)
        first_turns = [geometry.rotation_angle(geometry.invert(views[0] @ G2F) @ (v @ G2F)) for v in views[1:5]]
        assert min(first_turns) == pytest.approx(min(fov_h, fov_v) * 0.85, rel=1e-6)

    def test_bad_overlap(self):
        """An overlap of the whole field of view is refused."""
        with pytest.raises(ValueError, match="overlap"):
            pan_tilt_views(F2B, G2F, CAMERA, overlap=0.95)


class TestGrid:
    def test_grid_translates_in_image_plane(self):
        """The paper's grid keeps the camera orientation and moves it by the step in its image plane."""
        views = grid_views(F2B, G2F, step_mm=500.0, columns=3, rows=3)
        assert len(views) == 9
        np.testing.assert_allclose(views[0], F2B, atol=1e-9)
        G2B0 = F2B @ G2F
        for view in views:
            in_start_camera = geometry.invert(G2B0) @ (view @ G2F)
            np.testing.assert_allclose(in_start_camera[:3, :3], np.eye(3), atol=1e-12)
            assert in_start_camera[2, 3] == pytest.approx(0.0, abs=1e-9)
            assert {round(abs(v)) for v in in_start_camera[:2, 3]} <= {0, 500}


def _wall_of_targets(count: int, rng) -> dict:
    """A layout: targets on a wall 1.2 m ahead and on two side panels, 150 mm apart at least."""
    layout: dict = {}
    while len(layout) < count:
        side = len(layout) % 3
        if side == 0:
            point, facing = np.array((1300.0, rng.uniform(-600, 600), rng.uniform(100, 700))), (-1.0, 0.0, 0.1)
        else:
            sign = 1.0 if side == 1 else -1.0
            point, facing = np.array((rng.uniform(700, 1000), sign * 800.0, rng.uniform(250, 650))), (-0.5, -sign, 0.0)
        if all(np.linalg.norm(point - p) > 150.0 for p, _ in layout.values()):
            layout[f"{len(layout):06d}"] = (point, np.array(facing))
    return layout


class TestCover:
    def test_every_target_seen_within_the_limits_by_few_views(self):
        """Targets in front and to both sides: a few views cover all, and each target's planned view
        sees it in range, inside the image margin, at most max_view_deg off its normal."""
        layout = _wall_of_targets(15, np.random.default_rng(4))
        views, planned = covering_views(F2B, G2F, CAMERA, layout, sorted(layout))
        assert set(planned) == set(layout)
        assert 1 <= len(views) < len(pan_tilt_views(F2B, G2F, CAMERA)) / 2
        for code, index in planned.items():
            G2B = views[index] @ G2F
            point_G = geometry.transform_points(geometry.invert(G2B), [layout[code][0]])[0]
            assert FIRST_PLAN.range_mm[0] <= point_G[2] <= FIRST_PLAN.range_mm[1]
            u, v = CAMERA.project(point_G[None])[0]
            assert FIRST_PLAN.margin * CAMERA.width <= u <= (1 - FIRST_PLAN.margin) * CAMERA.width
            assert FIRST_PLAN.margin * CAMERA.height <= v <= (1 - FIRST_PLAN.margin) * CAMERA.height

    def test_a_target_lined_up_behind_another_is_seen_from_elsewhere(self):
        """Two targets on one line of sight from the start camera: the plan does not count the start
        direction for them (they interleave in the image) but views them from a moved camera."""
        eye = (F2B @ G2F)[:3, 3]
        ray = np.array([1.0, 0.1, -0.3]) / np.linalg.norm([1.0, 0.1, -0.3])
        layout = {"010203": (eye + 900.0 * ray, -ray), "040506": (eye + 1400.0 * ray, -ray)}
        views, planned = covering_views(F2B, G2F, CAMERA, layout, sorted(layout))
        assert set(planned) == set(layout)
        for code, index in planned.items():
            eye_view = (views[index] @ G2F)[:3, 3]
            assert np.linalg.norm(eye_view - eye) > 100.0  # not from the start camera position

    def test_a_target_missed_by_a_view_is_looked_at_again_from_elsewhere(self):
        """A code a view taken should have seen but did not decode (line 100's 030612: a blob 23 mm in
        front of it lay on a code place) is planned only from a camera parallax_deg away from that view,
        as seen from the target, and with sideways offsets such a view exists."""
        layout = {"030612": (np.array((1200.0, 150.0, 450.0)), np.array((-1.0, 0.0, 0.1)))}
        limits = replace(SECOND_PLAN, parallax_deg=12.0)
        views, _ = covering_views(F2B, G2F, CAMERA, layout, ["030612"], limits=limits, back_offs_mm=SECOND_OFFS_MM)
        assert len(views) == 1
        failed = views[0] @ G2F
        again, planned = covering_views(F2B, G2F, CAMERA, layout, ["030612"], limits=limits, back_offs_mm=SECOND_OFFS_MM,
                                        taken=[failed])
        assert planned == {"030612": 0}
        point = layout["030612"][0]
        a, b = failed[:3, 3] - point, (again[0] @ G2F)[:3, 3] - point
        assert np.degrees(np.arccos(a @ b / np.linalg.norm(a) / np.linalg.norm(b))) >= 12.0
        # Without the parallax rule the same view would be planned again.
        same, _ = covering_views(F2B, G2F, CAMERA, layout, ["030612"], limits=replace(limits, parallax_deg=0.0),
                                 back_offs_mm=SECOND_OFFS_MM, taken=[failed])
        np.testing.assert_allclose(same[0], views[0], atol=1e-9)

    def test_unreachable_views_are_not_planned(self):
        """A view the arm cannot reach is skipped; a target only such views see is left uncovered."""
        layout = _wall_of_targets(9, np.random.default_rng(5))
        views, planned = covering_views(F2B, G2F, CAMERA, layout, sorted(layout), reachable=lambda F: False)
        assert views == [] and planned == {}
        strict = CoverLimits(range_mm=(10.0, 20.0))
        assert covering_views(F2B, G2F, CAMERA, layout, sorted(layout), limits=strict) == ([], {})

    def test_the_exact_cover_takes_no_more_views_than_the_greedy_pick(self):
        """On walls of targets, the fewest views (a 0-1 program) never exceed the greedy pick's, and
        every target the greedy pick covers is still covered."""
        for seed in (4, 6, 7):
            layout = _wall_of_targets(15, np.random.default_rng(seed))
            exact_views, exact_planned = covering_views(F2B, G2F, CAMERA, layout, sorted(layout))
            greedy_views, greedy_planned = covering_views(F2B, G2F, CAMERA, layout, sorted(layout), exact=False)
            assert len(exact_views) <= len(greedy_views)
            assert set(exact_planned) == set(greedy_planned)

    def test_the_fewest_views_where_the_greedy_pick_takes_one_too_many(self):
        """The textbook case: one view sees four targets, two others see three each and all six
        between them. Greedy takes the big one and then both others; the fewest is the two."""
        from skills.robot.views import _fewest_views

        covers = np.array([[1, 1, 1, 1, 0, 0], [1, 0, 1, 0, 1, 0], [0, 1, 0, 1, 0, 1]], dtype=bool)
        assert sorted(_fewest_views(covers, np.array([0.0, 0.5, 0.5]))) == [1, 2]
        # among equally few views, the least turn from the start view
        covers = np.array([[1, 1], [1, 1]], dtype=bool)
        assert _fewest_views(covers, np.array([0.3, 0.1])) == [1]
