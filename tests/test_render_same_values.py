"""Pieces of the renderer rewritten for speed give the values of their plain forms, bit for bit.

A frame's digest goes into the journal, so a faster piece may not move a single float: Newton's
undistortion stepped by blocks, a panel's layer computed in place, the bead texture of a dot drawn once
for many poses, and the kept work arrays of the read-out and the compositing are each checked against
the straightforward computation (written out here as the code had it).
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from skills import geometry
from skills.sim import render as render_module
from skills.sim import scenery
from skills.sim.dot_texture import DotSurface, bead_brightness
from skills.sim.render import NEAR_PLANE_MM, RenderSettings, _undistort_normalised, render, target_discs
from skills.sim.scenery import TEXTURE_MARGIN_TEXELS
from skills.sim.sensor import SensorPattern
from skills.vision.camera import CameraModel
from skills.vision.targets import CodedTarget

FACING = np.diag([1.0, -1.0, -1.0])
DIST = np.array([-0.25, 0.07, 0.001, -0.001, 0.0])


@pytest.fixture
def camera() -> CameraModel:
    return CameraModel.from_lens("small", 6.0, 600.0, width=640, height=512, dist=tuple(DIST))


def newton_in_one_block(dist, xd, yd, tolerance=1e-13):
    """Newton's method over all points at once (the undistortion as it was before the blocks)."""
    x, y = xd.copy(), yd.copy()
    for _ in range(20):
        fx, fy, j00, j01, j10, j11 = render_module._distort_with_jacobian(dist, x, y)
        ex, ey = fx - xd, fy - yd
        det = j00 * j11 - j01 * j10
        dx = (j11 * ex - j01 * ey) / det
        dy = (j00 * ey - j10 * ex) / det
        x -= dx
        y -= dy
        if max(float(np.max(np.abs(dx))), float(np.max(np.abs(dy)))) < tolerance:
            break
    return x, y, render_module._distort_with_jacobian(dist, x, y)[2:]


class TestNewtonByBlocks:
    def test_blocks_give_the_values_of_one_block(self, monkeypatch):
        """Points from the centre to far corners converge at different rates; stepped by blocks of 1000
        (the last one short) they end at the same values, and with the same Jacobian, as stepped together."""
        rng = np.random.default_rng(3)
        xd, yd = rng.uniform(-0.6, 0.6, 25_500), rng.uniform(-0.5, 0.5, 25_500)
        monkeypatch.setattr(render_module, "NEWTON_BLOCK", 1000)
        x, y, jacobian = _undistort_normalised(DIST, xd, yd)
        x1, y1, jacobian1 = newton_in_one_block(DIST, xd, yd)
        np.testing.assert_array_equal(x, x1)
        np.testing.assert_array_equal(y, y1)
        for m, m1 in zip(jacobian, jacobian1):
            np.testing.assert_array_equal(m, m1)
        assert float(np.max(np.hypot(x - xd, y - yd))) > 0.05  # the distortion is strong: a real inversion

    def test_without_the_jacobian_and_from_a_start(self, monkeypatch):
        """jacobian=False returns the same points (and no Jacobian); a start grid of another camera's is
        only where Newton begins: blocks or not, the same values."""
        xd, yd = np.meshgrid(np.linspace(-0.5, 0.5, 97), np.linspace(-0.4, 0.4, 61))
        full = _undistort_normalised(DIST, xd, yd)
        x, y, none = _undistort_normalised(DIST, xd, yd, jacobian=False)
        assert none is None and x.shape == xd.shape
        np.testing.assert_array_equal(x, full[0])
        np.testing.assert_array_equal(y, full[1])
        start = (full[0].astype(np.float32), full[1].astype(np.float32))
        drifted = DIST * 1.01
        one = _undistort_normalised(drifted, xd, yd, start=start)
        monkeypatch.setattr(render_module, "NEWTON_BLOCK", 500)
        blocked = _undistort_normalised(drifted, xd, yd, start=start)
        np.testing.assert_array_equal(one[0], blocked[0])
        np.testing.assert_array_equal(one[1], blocked[1])


def layer_written_out(panel, camera, P2C, normal, distance, xs, ys):
    """Panel._layer as plain expressions (its values before it computed in place)."""
    origin = P2C[:3, 3]
    denominator = normal[0] * xs + normal[1] * ys + normal[2]
    with np.errstate(divide="ignore", invalid="ignore"):
        depth = distance / denominator
    valid = depth > NEAR_PLANE_MM
    depth[~valid] = 1e9
    u_axis, v_axis = [float(v) for v in P2C[:3, 0]], [float(v) for v in P2C[:3, 1]]
    a = depth * (u_axis[0] * xs + u_axis[1] * ys + u_axis[2]) - float(np.dot(u_axis, origin))
    b = depth * (v_axis[0] * xs + v_axis[1] * ys + v_axis[2]) - float(np.dot(v_axis, origin))
    half_w, half_h = panel.size_mm[0] / 2.0, panel.size_mm[1] / 2.0
    inside_mm = np.minimum(half_w - np.abs(a), half_h - np.abs(b))
    px_per_mm = float(camera.K[0, 0] / 2.0) / depth
    coverage = np.clip(0.5 + inside_mm * px_per_mm, 0.0, 1.0)
    coverage *= valid
    value = np.full(coverage.shape, np.float32(panel.grey))
    if panel.step_grey is not None:
        value += np.clip(0.5 + (a - np.float32(panel.step_x_mm)) * px_per_mm, 0.0, 1.0) * float(panel.step_grey - panel.grey)
    if panel._texture is not None:
        pattern, texel = panel._texture
        map_x = np.clip((a + half_w) / texel + TEXTURE_MARGIN_TEXELS, -1.0, pattern.shape[1])
        map_y = np.clip((b + half_h) / texel + TEXTURE_MARGIN_TEXELS, -1.0, pattern.shape[0])
        value += cv2.remap(pattern, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    return coverage, coverage * value


class TestPanelLayer:
    @pytest.mark.parametrize("which", ["surface_with_step", "plate", "wall_behind_the_camera"])
    def test_in_place_layer_gives_the_written_out_values(self, camera, which):
        """A textured surface with a step edge, a plain plate, a wall whose rays partly miss it: the same
        coverage and grey, bit for bit."""
        panels = {
            "surface_with_step": scenery.part_surface(geometry.make_transform(FACING, (10.0, 0.0, 640.0))
                                                      @ geometry.from_rotvec((0.2, 0.1, 0.3), (0, 0, 0)), (300.0, 200.0), 80.0,
                                                      texture_grey=3.0, step_grey=50.0, step_x_mm=40.0, seed=4),
            "plate": scenery.backing_plate(CodedTarget.nominal("061015"), geometry.make_transform(FACING, (-20.0, -25.0, 600.0)),
                                           30.0),
            "wall_behind_the_camera": scenery.part_surface(geometry.make_transform(
                np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]), (-60.0, 0.0, 200.0)), (1200.0, 600.0), 60.0,
                texture_grey=2.0, seed=6),
        }
        panel = panels[which]
        P2C = panel.P2W
        normal, distance = [float(v) for v in P2C[:3, 2]], float(np.dot(P2C[:3, 2], P2C[:3, 3]))
        xs, ys = scenery._normalised_half_grid(camera)
        coverage, grey = panel._layer(camera, P2C, normal, distance, xs, ys)
        coverage1, grey1 = layer_written_out(panel, camera, P2C, normal, distance, xs, ys)
        np.testing.assert_array_equal(coverage, coverage1)
        np.testing.assert_array_equal(grey, grey1)
        assert 0.0 < float(coverage.mean()) < 1.0 and coverage.dtype == np.float32  # partly covered: edges drawn
        assert xs.flags.writeable and np.array_equal(xs, scenery._normalised_half_grid(camera)[0])  # rays untouched


class TestBeadsOverPoses:
    def test_all_poses_at_once_give_the_pose_by_pose_mean(self):
        """The bead texture of a dot drawn once for 16 poses: one call over all poses (footprints one per
        row) sums to the same float32 mean as calling pose by pose."""
        surface = DotSurface(edge_sigma_mm=0.01, edge_correlation_mm=0.2, bead_contrast=0.3, bead_pitch_mm=0.05)
        rng = np.random.default_rng(5)
        a, b = rng.uniform(-3.0, 3.0, (16, 400)), rng.uniform(-3.0, 3.0, (16, 400))
        footprints = np.linspace(0.03, 0.09, 16)  # some below the bead pitch, some above it
        rows = bead_brightness(77, a, b, footprints[:, None], surface)
        total, total1 = np.zeros(400, np.float32), np.zeros(400, np.float32)
        for k in range(16):
            total += rows[k]
            total1 += bead_brightness(77, a[k], b[k], float(footprints[k]), surface)
        np.testing.assert_array_equal(total, total1)
        assert float(np.std(total1)) > 0.01  # a texture, not a constant


class TestKeptWorkArrays:
    def test_frames_do_not_leak_into_each_other(self, camera):
        """The read-out's and the compositing's kept work arrays hold nothing from an earlier frame: a
        frame rendered after a different one (another camera size, other panels) is the frame rendered
        first in a fresh thread state."""
        target = CodedTarget.nominal("020812")
        M2C = geometry.make_transform(FACING, (0.0, 0.0, 500.0))
        discs = target_discs(target, M2C)
        panels = [scenery.backing_plate(target, M2C @ geometry.make_transform(np.eye(3), (0, 0, -0.2)), 35.0, texture_grey=1.0),
                  scenery.part_surface(geometry.make_transform(FACING, (0.0, 0.0, 520.0)), (700.0, 700.0), 90.0, texture_grey=4.0)]
        settings = RenderSettings(full_well_dn=150.0)
        sensor = SensorPattern(camera, np.random.default_rng(2), prnu=0.01, dsnu_dn=0.5, vignetting=0.5)
        render_module._WORK.__dict__.clear()
        first = render(camera, np.eye(4), discs, np.random.default_rng(4), settings, sensor, panels=panels)
        bigger = CameraModel.from_lens("big", 6.0, 600.0, width=800, height=640, dist=tuple(DIST))
        render(bigger, np.eye(4), discs, np.random.default_rng(9), settings, panels=panels[::-1])
        again = render(camera, np.eye(4), discs, np.random.default_rng(4), settings, sensor, panels=panels)
        np.testing.assert_array_equal(first, again)
        assert int(first.max()) >= 150 and float(first.mean()) > 50.0  # dots and the surface are in the frame


class TestTilesTogether:
    """A blurred exposure's disc takes its undistorted pixels over the box of all its poses' patches at once:
    its missing tiles undistorted in one call, then sliced; the values of the tiles computed one by one."""

    BOXES = [(-5, -7, 120, 90), (300, 200, 64, 64), (560, 430, 100, 100), (1, 1, 33, 17)]  # off the frame's corners too

    def test_grouped_newton_gives_each_group_alone(self):
        """Runs of 256 points, some converging in fewer steps than others: stepped together, each run ends
        at the values (and Jacobian) it has when undistorted by itself."""
        rng = np.random.default_rng(8)
        xd, yd = rng.uniform(-0.7, 0.7, 256 * 12), rng.uniform(-0.6, 0.6, 256 * 12)
        xd[: 256 * 3] *= 0.05  # near the centre: fewer steps than the far runs
        yd[: 256 * 3] *= 0.05
        x, y, jacobian = render_module._undistort_normalised_by_groups(DIST, xd, yd, 256)
        for k in range(12):
            run = slice(256 * k, 256 * (k + 1))
            x1, y1, jacobian1 = _undistort_normalised(DIST, xd[run], yd[run])
            np.testing.assert_array_equal(x[run], x1)
            np.testing.assert_array_equal(y[run], y1)
            for m, m1 in zip(jacobian, jacobian1):
                np.testing.assert_array_equal(m[run], m1)
        # The far runs needed more steps than the near ones: a run alone would stop earlier than all together.
        assert not np.array_equal(_undistort_normalised(DIST, xd, yd)[0][:256], x[:256])

    @pytest.mark.parametrize("box", BOXES)
    def test_prefetched_and_boxed_pixels_are_the_tiles(self, camera, box):
        """Tiles computed together (prefetch) and a patch sliced from a box's gathered pixels (_BoxRays):
        bit for bit what PixelRays gives tile by tile."""
        one_by_one = render_module.PixelRays(camera).patch(*box)
        together = render_module.PixelRays(camera)
        together.prefetch(*box)
        x0, y0, width, height = box
        boxed = render_module._BoxRays(render_module.PixelRays(camera), (x0 - 3, y0 - 5, x0 + width + 7, y0 + height + 2))
        for other in (together.patch(*box), boxed.patch(*box)):
            for m, m1 in zip((one_by_one[0], one_by_one[1], *one_by_one[2]), (other[0], other[1], *other[2])):
                np.testing.assert_array_equal(m, m1)
        assert len(together._tiles) >= 4  # the box spans tiles: they were computed together
        # A patch reaching out of the box is served by the tiles, with the same values.
        beyond = boxed.patch(x0 - 10, y0, width, height)
        np.testing.assert_array_equal(beyond[0], render_module.PixelRays(camera).patch(x0 - 10, y0, width, height)[0])


class TestRaggedRimOnlyNearTheRim:
    """The ragged rim's offset is computed only for pixels near the smooth rim (the rest are decided without
    it): each pixel off the sub-sampled edge is inside or outside as the ragged conic says, and the bound the
    skip relies on holds. The rim is far more ragged than a real dot's (0.5 mm rms on a 2.5 mm radius,
    several pixels here), so that the offset decides pixels beyond the edge and a wrong skip shows."""

    SURFACE = DotSurface(edge_sigma_mm=0.5, edge_correlation_mm=1.0, bead_contrast=0.0, bead_pitch_mm=0.05)

    def plan(self, camera, tilt: float):
        target = CodedTarget.nominal("020812")
        M2C = geometry.make_transform(FACING, (5.0, -3.0, 420.0)) @ geometry.from_rotvec((tilt, 0.2 * tilt, 0.0), (0, 0, 0))
        disc = target_discs(target, M2C)[0]
        disc = disc.__class__(**{**disc.__dict__, "surface_seed": 1234})
        return render_module._disc_plan(camera, np.eye(4), disc, RenderSettings(dot_surface=self.SURFACE, supersample=4))

    @pytest.mark.parametrize("tilt", [0.0, 0.6])
    def test_pixels_off_the_edge_are_inside_or_outside_the_ragged_rim(self, camera, tilt):
        plan = self.plan(camera, tilt)
        x0, y0, x1, y1 = plan.box
        coverage = render_module._coverage(camera, plan.conic, x0, y0, x1 - x0, y1 - y0, 4, False, plan.surface).ravel()
        # The ragged conic at every pixel, written out here: its value and its distance to the rim.
        gx, gy = np.meshgrid(np.arange(x0, x1, dtype=np.float64), np.arange(y0, y1, dtype=np.float64))
        u, v, (m00, m01, m10, m11) = render_module._undistort_pixel_grid(camera, gx.ravel(), gy.ravel())
        value, gu, gv = render_module._conic_terms(plan.conic, u, v)
        value = value + plan.surface.rim_offset(u, v)
        distance = value / np.hypot(m00 * gu + m10 * gv, m01 * gu + m11 * gv)
        off_edge = np.abs(distance) > render_module.EDGE_MARGIN_PX
        np.testing.assert_array_equal(coverage[off_edge], (value[off_edge] < 0).astype(np.float32))
        smooth = render_module._conic_terms(plan.conic, u, v)[0]
        flipped = off_edge & ((smooth < 0) != (value < 0))
        assert np.count_nonzero(flipped) > 5  # the ragged rim, not the smooth one, decides some of them

    def test_the_bound_bounds_the_offset(self):
        rng = np.random.default_rng(11)
        H_inv = np.linalg.inv(np.array([[600.0, 20.0, 320.0], [-15.0, 590.0, 250.0], [0.02, -0.01, 1.0]]))
        drawing = render_module._DotSurfaceDrawing(H_inv, -2.5e-4, 1.5, 77, self.SURFACE, 0.05)
        u, v = rng.uniform(0.0, 640.0, 20_000), rng.uniform(0.0, 512.0, 20_000)
        offset, bound = np.abs(drawing.rim_offset(u, v)), drawing.rim_offset_bound(u, v)
        assert np.all(offset <= bound)
        assert float(np.max(offset / bound)) > 0.9  # and is close: the rim's largest deviation is met somewhere
