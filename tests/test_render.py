"""The renderer: exact conic projection, distortion, defocus, noise, determinism, speed-free checks."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from skills.geometry import from_rotvec, invert, look_at
from skills.sim.render import (
    Disc,
    RenderSettings,
    clutter_discs,
    distort_pixels,
    ellipse_from_conic,
    pillbox_kernel,
    projected_centre,
    projected_ellipse,
    render,
    standard_normal_fast,
    target_discs,
    undistort_pixels,
)
from skills.sim.rig import default_rig
from skills.vision.camera import CameraModel
from skills.vision.targets import CodedTarget

QUIET = RenderSettings(read_noise=0.0, photon_gain=0.0, gradient=0.0, defocus=False)
IDENTITY = np.eye(4)


@pytest.fixture
def small_camera() -> CameraModel:
    """A 640 x 512 pinhole camera with the local camera's lens, without distortion."""
    return CameraModel.from_lens("small", 8.0, 300.0, width=640, height=512, principal_offset_px=(3.2, -2.1))


@pytest.fixture
def distorted_camera() -> CameraModel:
    """A 640 x 512 camera with strong distortion, to test that distortion is exact."""
    return CameraModel.from_lens("distorted", 4.0, 300.0, width=640, height=512, dist=(-0.3, 0.08, 0.001, -0.001, 0.0))


def facing_camera(centre: np.ndarray, tilt_deg: float = 0.0, azimuth: float = 0.0) -> np.ndarray:
    """A unit normal pointing back at a camera at the origin, tilted by ``tilt_deg`` about a direction."""
    towards = -centre / np.linalg.norm(centre)
    axis = np.cross(towards, (math.cos(azimuth), math.sin(azimuth), 0.0))
    axis /= np.linalg.norm(axis)
    return from_rotvec(axis * math.radians(tilt_deg), (0, 0, 0))[:3, :3] @ towards


def weighted_centroid(image: np.ndarray, background: float) -> np.ndarray:
    """Intensity-weighted centroid (x, y) after subtracting the background."""
    weights = np.clip(image.astype(np.float64) - background, 0.0, None)
    ys, xs = np.mgrid[: image.shape[0], : image.shape[1]]
    return np.array([(weights * xs).sum(), (weights * ys).sum()]) / weights.sum()


def radial_variance(image: np.ndarray, background: float) -> float:
    """Per-axis second moment (px^2) of the background-subtracted intensity about its centroid."""
    weights = np.clip(image.astype(np.float64) - background, 0.0, None)
    cx, cy = weighted_centroid(image, background)
    ys, xs = np.mgrid[: image.shape[0], : image.shape[1]]
    return float((weights * ((xs - cx) ** 2 + (ys - cy) ** 2)).sum() / weights.sum() / 2.0)


class TestOutput:
    def test_small_frame_is_uint8_of_camera_size(self, small_camera, rng):
        """A frame is a 2-D uint8 array with the camera's height and width."""
        disc = Disc(np.array([0.0, 0.0, 300.0]), np.array([0.0, 0.0, -1.0]), 2.5)
        image = render(small_camera, IDENTITY, [disc], rng)
        assert image.dtype == np.uint8
        assert image.shape == (512, 640)
        assert image[256, 320] > 150 > 40 > np.median(image)

    def test_full_size_frame_of_the_rig(self, rng):
        """A full 2448 x 2048 frame of the rig's local camera shows a coded target's 8 dots."""
        camera = default_rig().local_camera
        M2C = from_rotvec((math.pi, 0.0, 0.0), (-18.0, 18.0, 290.0))  # target +z faces the camera
        image = render(camera, IDENTITY, target_discs(CodedTarget.nominal("020812"), M2C), rng)
        assert image.shape == (2048, 2448) and image.dtype == np.uint8
        _, binary = cv2.threshold(image, 100, 255, cv2.THRESH_BINARY)
        count, _, stats, _ = cv2.connectedComponentsWithStats(binary)
        areas = stats[1:, cv2.CC_STAT_AREA]
        assert count - 1 == 8
        expected_area = math.pi * (2.5 * camera.focal_px / 290.0) ** 2
        assert np.all(np.abs(areas - expected_area) < 0.15 * expected_area)

    def test_background_has_the_set_level_and_noise(self, small_camera, rng):
        """Without dots the frame shows the background level with sigma^2 = read^2 + gain * level."""
        settings = RenderSettings(background=40.0, gradient=0.0, read_noise=2.0, photon_gain=0.1)
        image = render(small_camera, IDENTITY, [], rng, settings).astype(np.float64)
        assert image.mean() == pytest.approx(40.0, abs=0.1)
        assert image.std() == pytest.approx(math.sqrt(2.0**2 + 0.1 * 40.0), rel=0.05)

    def test_gradient_spans_its_relative_amplitude(self, small_camera, rng):
        """The illumination gradient makes the background run from (1 - g/2) to (1 + g/2) of its level."""
        settings = RenderSettings(background=100.0, gradient=0.4, read_noise=0.0, photon_gain=0.0)
        image = render(small_camera, IDENTITY, [], rng, settings).astype(np.float64)
        assert image.min() == pytest.approx(80.0, abs=1.0)
        assert image.max() == pytest.approx(120.0, abs=1.0)

    def test_saturation_clips_at_255(self, small_camera, rng):
        """An over-exposed dot saturates at 255 instead of wrapping around."""
        disc = Disc(np.array([0.0, 0.0, 300.0]), np.array([0.0, 0.0, -1.0]), 3.0)
        image = render(small_camera, IDENTITY, [disc], rng, RenderSettings(exposure=3.0))
        assert image.max() == 255
        assert np.count_nonzero(image == 255) > 0.8 * math.pi * (3.0 * small_camera.focal_px / 300.0) ** 2
        assert image[256, 320] == 255

    def test_fast_normal_has_unit_variance(self, rng):
        """The lookup-table Gaussian has mean 0, variance 1 and normal tails."""
        samples = standard_normal_fast(rng, (1000, 1000))
        assert samples.dtype == np.float32 and samples.shape == (1000, 1000)
        samples = samples.astype(np.float64)
        assert abs(samples.mean()) < 0.005
        assert samples.std() == pytest.approx(1.0, abs=0.005)
        assert np.mean(np.abs(samples) > 2.0) == pytest.approx(0.0455, abs=0.002)


class TestDeterminism:
    def scene(self, rng_scene):
        target = target_discs(CodedTarget.nominal("061015"), from_rotvec((math.pi, 0.2, 0.0), (-10.0, 5.0, 320.0)))
        return target + clutter_discs(rng_scene, (0.0, 0.0, 330.0), (0.0, 0.0, -1.0), 10, 40.0)

    def test_same_seed_same_image(self, small_camera):
        """The same scene and seed render the same image bit for bit."""
        discs = self.scene(np.random.default_rng(5))
        first = render(small_camera, IDENTITY, discs, np.random.default_rng(11))
        second = render(small_camera, IDENTITY, self.scene(np.random.default_rng(5)), np.random.default_rng(11))
        assert np.array_equal(first, second)

    def test_different_seed_different_image(self, small_camera):
        """Another seed gives other noise and another gradient."""
        discs = self.scene(np.random.default_rng(5))
        first = render(small_camera, IDENTITY, discs, np.random.default_rng(11))
        second = render(small_camera, IDENTITY, discs, np.random.default_rng(12))
        assert np.count_nonzero(first != second) > 0.5 * first.size


class TestGeometry:
    @pytest.mark.parametrize("tilt_deg", [0.0, 40.0])
    def test_centroid_matches_ellipse_centre(self, small_camera, tilt_deg):
        """The rendered dot's weighted centroid is the exact projected ellipse centre within 0.05 px."""
        rng = np.random.default_rng(3)
        for trial in range(6):
            centre = np.array([rng.uniform(-15, 15), rng.uniform(-12, 12), rng.uniform(250, 350)])
            disc = Disc(centre, facing_camera(centre, tilt_deg, rng.uniform(0, 2 * math.pi)), rng.uniform(1.5, 3.0))
            image = render(small_camera, IDENTITY, [disc], rng, QUIET)
            ellipse = projected_ellipse(small_camera, IDENTITY, disc)
            error = np.linalg.norm(weighted_centroid(image, QUIET.background) - ellipse.centre_px)
            assert error < 0.05, f"trial {trial}: centroid off the ellipse centre by {error:.4f} px"

    @pytest.mark.parametrize(("tilt_deg", "radius_mm"), [(0.0, 0.4), (0.0, 3.0), (60.0, 1.0), (85.0, 0.5), (85.0, 3.0)])
    def test_dot_light_is_the_ellipse_area(self, small_camera, tilt_deg, radius_mm):
        """The dot's summed light is dot_level times the ellipse area, within 1 %, slivers included."""
        settings = RenderSettings(background=0.0, dot_level=100.0, read_noise=0.0, photon_gain=0.0, gradient=0.0)
        centre = np.array([4.0, -3.0, 300.0])
        disc = Disc(centre, facing_camera(centre, tilt_deg, 0.3), radius_mm)
        ellipse = projected_ellipse(small_camera, IDENTITY, disc)
        image = render(small_camera, IDENTITY, [disc], np.random.default_rng(0), settings).astype(np.float64)
        area = math.pi * float(np.prod(ellipse.semi_axes_px))
        assert image.sum() / 100.0 == pytest.approx(area, rel=0.01, abs=0.02)

    def test_centroid_matches_projected_centre_when_frontal(self, small_camera):
        """Near frontal, the centroid is also the projection of the 3D centre within 0.05 px."""
        rng = np.random.default_rng(4)
        for _ in range(6):
            centre = np.array([rng.uniform(-15, 15), rng.uniform(-12, 12), 300.0])
            disc = Disc(centre, facing_camera(centre, 5.0, rng.uniform(0, 2 * math.pi)), 2.5)
            image = render(small_camera, IDENTITY, [disc], rng, QUIET)
            error = np.linalg.norm(weighted_centroid(image, QUIET.background) - projected_centre(small_camera, IDENTITY, disc))
            assert error < 0.05

    def test_tilted_disc_shows_perspective_bias(self, small_camera):
        """A close, strongly tilted disc's ellipse centre differs from its projected 3D centre."""
        centre = np.array([20.0, 0.0, 100.0])
        disc = Disc(centre, facing_camera(centre, 60.0), 10.0)
        bias = np.linalg.norm(projected_ellipse(small_camera, IDENTITY, disc).centre_px - projected_centre(small_camera, IDENTITY, disc))
        assert bias > 1.0

    def test_conic_passes_through_projected_rim(self, small_camera):
        """Rim points of a tilted disc, projected by the pinhole, lie on the ellipse."""
        world_to_camera = invert(look_at((30.0, -40.0, -300.0), (0.0, 0.0, 0.0), up=(0.0, -1.0, 0.0)))
        normal = np.array([0.3, -0.2, -1.0]) / np.linalg.norm([0.3, -0.2, -1.0])
        disc = Disc(np.array([5.0, 3.0, 0.0]), normal, 6.0)
        ellipse = projected_ellipse(small_camera, world_to_camera, disc)
        u = np.cross(normal, (1.0, 0.0, 0.0))
        u /= np.linalg.norm(u)
        v = np.cross(normal, u)
        phi = np.linspace(0, 2 * math.pi, 50)
        rim_W = disc.centre_W + 6.0 * (np.cos(phi)[:, None] * u + np.sin(phi)[:, None] * v)
        rim_C = rim_W @ world_to_camera[:3, :3].T + world_to_camera[:3, 3]
        rim_px = (small_camera.K @ (rim_C / rim_C[:, 2:3]).T).T[:, :2]
        # Distance to the ellipse through its canonical form: (x'/a)^2 + (y'/b)^2 = 1.
        c, s = math.cos(ellipse.angle_rad), math.sin(ellipse.angle_rad)
        d = rim_px - ellipse.centre_px
        xr, yr = d @ np.array([c, s]), d @ np.array([-s, c])
        a, b = ellipse.semi_axes_px
        assert np.allclose((xr / a) ** 2 + (yr / b) ** 2, 1.0, atol=1e-9)
        assert a > b

    def test_ellipse_from_conic_rejects_hyperbola(self):
        """A conic that is no ellipse is refused with a message."""
        with pytest.raises(ValueError, match="expected an ellipse"):
            ellipse_from_conic(np.diag([1.0, -1.0, -1.0]))

    def test_disc_behind_camera_has_no_ellipse(self, small_camera):
        """projected_ellipse refuses a disc behind the camera."""
        disc = Disc(np.array([0.0, 0.0, -50.0]), np.array([0.0, 0.0, 1.0]), 2.0)
        with pytest.raises(ValueError, match="in front of the camera"):
            projected_ellipse(small_camera, IDENTITY, disc)

    def test_distortion_round_trip(self, distorted_camera, rng):
        """undistort_pixels inverts distort_pixels to 1e-9 px over the image."""
        uv = rng.uniform((0, 0), (640, 512), size=(200, 2))
        assert np.abs(distort_pixels(distorted_camera, undistort_pixels(distorted_camera, uv)) - uv).max() < 1e-9

    def test_distorted_dot_sits_at_distorted_centre(self, distorted_camera):
        """With strong distortion the dot is drawn where the lens images its ellipse centre."""
        rng = np.random.default_rng(6)
        shifts = []
        for _ in range(6):
            centre = np.array([rng.uniform(-60, 60), rng.uniform(-48, 48), 300.0])
            disc = Disc(centre, facing_camera(centre, 30.0, rng.uniform(0, 2 * math.pi)), 3.0)
            image = render(distorted_camera, IDENTITY, [disc], rng, QUIET)
            undistorted = projected_ellipse(distorted_camera, IDENTITY, disc).centre_px
            expected = distort_pixels(distorted_camera, undistorted)[0]
            shifts.append(np.linalg.norm(expected - undistorted))
            assert np.linalg.norm(weighted_centroid(image, QUIET.background) - expected) < 0.05
        assert max(shifts) > 2.0
        assert np.allclose(projected_centre(distorted_camera, IDENTITY, disc, distorted=True), distorted_camera.project(disc.centre_W)[0])


class TestCulling:
    def test_disc_facing_away_is_not_drawn(self, small_camera):
        """A disc whose normal points away from the camera leaves the frame untouched."""
        away = Disc(np.array([0.0, 0.0, 300.0]), np.array([0.0, 0.0, 1.0]), 3.0)
        with_disc = render(small_camera, IDENTITY, [away], np.random.default_rng(1))
        without = render(small_camera, IDENTITY, [], np.random.default_rng(1))
        assert np.array_equal(with_disc, without)

    @pytest.mark.parametrize(
        "centre",
        [(5000.0, 0.0, 300.0), (0.0, -900.0, 300.0), (0.0, 0.0, -300.0), (3.0, 0.0, 0.5), (400.0, 0.0, 10.0)],
    )
    def test_off_image_disc_does_not_crash(self, small_camera, centre):
        """Discs far off the image, behind or beside the camera are skipped without error."""
        disc = Disc(np.array(centre), np.array([0.0, 0.0, -1.0]), 3.0)
        image = render(small_camera, IDENTITY, [disc], np.random.default_rng(1), QUIET)
        assert image.max() <= QUIET.background + 1

    def test_disc_across_the_border_is_drawn_in_part(self, small_camera):
        """A dot half outside the image is drawn on the inside part only."""
        x_edge = (0.0 - small_camera.K[0, 2]) / small_camera.focal_px * 300.0  # world x of the left border
        disc = Disc(np.array([x_edge, 0.0, 300.0]), np.array([0.0, 0.0, -1.0]), 3.0)
        image = render(small_camera, IDENTITY, [disc], np.random.default_rng(1), QUIET)
        row = int(round(small_camera.K[1, 2]))
        assert image[row, 0] > 100 and image[row, 15] > 150 and image[row, 30] < 20


class TestDefocus:
    @pytest.mark.parametrize("diameter", [2.6, 3.3, 7.1, 13.1])
    def test_pillbox_kernel_is_the_area_sampled_disc(self, diameter):
        """Each kernel pixel holds the disc's area inside that pixel (brute force: 200 x 200 samples)."""
        kernel = pillbox_kernel(diameter).astype(np.float64)
        half = kernel.shape[0] // 2
        fine = (np.arange(200) + 0.5) / 200 - 0.5
        expected = np.zeros_like(kernel)
        for i in range(kernel.shape[0]):
            for j in range(kernel.shape[1]):
                y, x = np.meshgrid(i - half + fine, j - half + fine, indexing="ij")
                expected[i, j] = np.mean(x**2 + y**2 < (diameter / 2) ** 2)
        expected /= expected.sum()
        assert kernel.sum() == pytest.approx(1.0, abs=1e-5)
        assert np.abs(kernel - expected).max() < 0.003

    def test_pillbox_kernel_grows_smoothly_from_zero(self):
        """The kernel's variance grows with every sub-pixel step of D from a delta, close to D^2/16."""
        assert np.array_equal(pillbox_kernel(0.0), np.ones((1, 1)))
        variances = []
        for diameter in np.linspace(0.1, 4.0, 40):
            kernel = pillbox_kernel(diameter).astype(np.float64)
            half = kernel.shape[0] // 2
            xs = np.arange(-half, half + 1)[None, :]
            assert (kernel * xs).sum() == pytest.approx(0.0, abs=1e-7)
            variances.append(float((kernel * xs**2).sum()))
            # Exactly the pillbox's D^2/16 while it sits inside one pixel; area sampling adds a little after.
            assert diameter**2 / 16.0 - 1e-4 <= variances[-1] <= diameter**2 / 16.0 + 0.15
            if diameter < 1.2:
                assert variances[-1] == pytest.approx(diameter**2 / 16.0, rel=1e-3)
        assert np.all(np.diff(variances) > 0)

    def test_blur_grows_with_distance_from_focus(self, small_camera):
        """A dot of constant image size spreads more the further it is from the focus distance."""
        settings = RenderSettings(read_noise=0.0, photon_gain=0.0, gradient=0.0, blur_floor_px=0.0)
        image_radius_px = 8.0
        variances = {}
        for distance in (200.0, 300.0, 400.0, 700.0, 1500.0):
            disc = Disc(np.array([0.0, 0.0, distance]), np.array([0.0, 0.0, -1.0]), image_radius_px * distance / small_camera.focal_px)
            image = render(small_camera, IDENTITY, [disc], np.random.default_rng(0), settings)
            variances[distance] = radial_variance(image, settings.background)
            blur = float(small_camera.blur_diameter_px(distance))
            # Disc of radius a: a^2/4 per axis; pillbox of diameter D: D^2/16; pixel box: 1/12.
            assert variances[distance] == pytest.approx(image_radius_px**2 / 4 + blur**2 / 16 + 1 / 12, rel=0.05)
        assert variances[300.0] < variances[400.0] < variances[700.0] < variances[1500.0]
        assert variances[300.0] < variances[200.0]

    def test_rig_cameras_defocus_at_the_other_distance(self, rng):
        """Rig cameras blur dots at the other camera's distance: soft blobs for the local camera at 1.5 m."""
        rig = default_rig()
        settings = RenderSettings(read_noise=0.0, photon_gain=0.0, gradient=0.0)
        camera = CameraModel("local_crop", 640, 512, rig.local_camera.K - np.array([[0, 0, 904], [0, 0, 768], [0, 0, 0]]),
                             rig.local_camera.dist, focal_length_mm=rig.local_camera.focal_length_mm,
                             f_number=rig.local_camera.f_number, focus_distance_mm=rig.local_camera.focus_distance_mm)
        peaks = {}
        for distance in (300.0, 1500.0):
            disc = Disc(np.array([0.0, 0.0, distance]), np.array([0.0, 0.0, -1.0]), 2.5)
            peaks[distance] = int(render(camera, IDENTITY, [disc], rng, settings).max())
        assert peaks[300.0] > 200 and peaks[1500.0] < 0.6 * peaks[300.0]
        assert float(rig.local_camera.blur_diameter_px(1500.0)) > 10.0
        assert float(rig.global_camera.blur_diameter_px(300.0)) > 5.0


class TestScene:
    def test_target_discs_follow_the_target(self):
        """target_discs places the 8 dots at M2W with the target's +z as normal and its dot size."""
        target = CodedTarget.nominal("020812", dot_diameter_mm=4.0)
        M2W = from_rotvec((0.1, -0.2, 0.3), (10.0, 20.0, 30.0))
        discs = target_discs(target, M2W, radiance=0.8)
        assert len(discs) == 8
        expected = target.dots_mm @ M2W[:3, :3].T + M2W[:3, 3]
        assert np.allclose([d.centre_W for d in discs], expected)
        assert all(np.allclose(d.normal_W, M2W[:3, 2]) and d.radius_mm == 2.0 and d.radiance == 0.8 for d in discs)

    def test_clutter_discs_are_seeded_and_bounded(self):
        """Clutter is reproducible by seed, within its spread, radius range and 30 deg of the normal."""
        normal = np.array([0.0, 0.0, -1.0])
        first = clutter_discs(np.random.default_rng(2), (0, 0, 500), normal, 40, 100.0, (2.0, 4.0))
        second = clutter_discs(np.random.default_rng(2), (0, 0, 500), normal, 40, 100.0, (2.0, 4.0))
        assert len(first) == 40
        assert all(np.array_equal(a.centre_W, b.centre_W) for a, b in zip(first, second, strict=True))
        centres = np.array([d.centre_W for d in first])
        assert np.all(np.hypot(centres[:, 0], centres[:, 1]) <= 100.0) and np.all(np.abs(centres[:, 2] - 500) <= 5.0)
        assert all(2.0 <= d.radius_mm <= 4.0 and d.normal_W @ normal >= math.cos(math.radians(30.0)) - 1e-12 for d in first)

    def test_bad_inputs_are_refused(self):
        """Bad discs and settings raise with what was expected."""
        with pytest.raises(ValueError, match="unit normal_W"):
            Disc(np.zeros(3), np.array([0.0, 0.0, 2.0]), 1.0)
        with pytest.raises(ValueError, match="positive radius_mm"):
            Disc(np.zeros(3), np.array([0.0, 0.0, 1.0]), 0.0)
        with pytest.raises(ValueError, match="supersample"):
            RenderSettings(supersample=0)
        with pytest.raises(ValueError, match="radius_range_mm"):
            clutter_discs(np.random.default_rng(0), (0, 0, 0), (0, 0, 1), 3, 10.0, (5.0, 1.0))
