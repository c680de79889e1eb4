"""Report pictures: a downscaled view and full-resolution crops per frame, drawn with detections and model."""

from __future__ import annotations

from types import SimpleNamespace

import cv2
import numpy as np

from skills.vision.frames import Frame
from skills.vision.snapshots import MODEL, SnapshotCollector, crop_box, draw_snapshot, encode_view, snapshot_of

SIZE = (2448, 2048)


def _frame(rng, points, digest="d1"):
    """A dark noisy frame with bright dots at ``points`` (pixels)."""
    image = rng.normal(12.0, 2.0, (SIZE[1], SIZE[0])).clip(0, 255).astype(np.uint8)
    for x, y in points:
        cv2.circle(image, (int(x), int(y)), 6, 230, -1, cv2.LINE_AA)
    return Frame(image, "local", 1.5, digest)


def _points(centre=(1200.0, 900.0), spacing=40.0):
    offsets = np.array([[0, 0], [1, 1], [2.3, 2.3], [0, 1], [1, 0], [-0.5, 0.9], [-0.5, 1.9], [0.5, 2.5]])
    return np.asarray(centre) + spacing * offsets


class TestSnapshots:
    def test_view_is_downscaled_and_crops_hold_the_target_at_full_resolution(self, rng):
        """640 px wide view; the crop contains every dot, unscaled, inside the frame."""
        points = _points()
        snapshot = snapshot_of(_frame(rng, points), [SimpleNamespace(code="061015", points_px=points)])
        assert snapshot.view.shape[1] == 640 and abs(snapshot.scale - 640 / SIZE[0]) < 1e-9
        x0, y0, crop = snapshot.crops["061015"]
        inside = points - (x0, y0)
        assert (inside > 0).all() and (inside < crop.shape[::-1]).all()
        assert crop.max() >= 200  # the dots themselves, at full brightness

    def test_crop_box_stays_inside_the_image(self):
        """A target at the corner: the box is clipped to the frame."""
        x0, y0, x1, y1 = crop_box([[5.0, 5.0], [30.0, 40.0]], SIZE)
        assert (x0, y0) == (0, 0) and 30 < x1 <= SIZE[0] and 40 < y1 <= SIZE[1]

    def test_drawing_puts_the_model_where_it_was_reprojected(self, rng):
        """The model's crosses are drawn at the reprojected pixels (magenta) in the crop."""
        points = _points()
        snapshot = snapshot_of(_frame(rng, points), [SimpleNamespace(code="061015", points_px=points)])
        model = points + (3.0, -2.0)
        view_bytes, crop_bytes = draw_snapshot(snapshot, "061015", points, model)
        view = cv2.imdecode(np.frombuffer(view_bytes, np.uint8), cv2.IMREAD_COLOR)
        crop = cv2.imdecode(np.frombuffer(crop_bytes, np.uint8), cv2.IMREAD_COLOR)
        assert view.shape[:2] == snapshot.view.shape
        x0, y0, raw = snapshot.crops["061015"]
        assert crop.shape[:2] == raw.shape
        u, v = np.round(model[2] - (x0, y0)).astype(int)
        near = crop[v - 3:v + 4, u - 3:u + 4].reshape(-1, 3).astype(int)
        assert (np.abs(near - MODEL).sum(axis=1) < 120).any()  # JPEG: close to the colour, not equal
        far = crop[2:8, 2:8].reshape(-1, 3).astype(int)
        assert not (np.abs(far - MODEL).sum(axis=1) < 120).any()

    def test_a_target_not_found_has_no_crop(self, rng):
        """Looked for but not decoded: the view only."""
        snapshot = snapshot_of(_frame(rng, []), [])
        view_bytes, crop_bytes = draw_snapshot(snapshot, "061015", None, None)
        assert crop_bytes is None and view_bytes[:2] == b"\xff\xd8"
        assert encode_view(snapshot)[:2] == b"\xff\xd8"

    def test_collector_keeps_wanted_frames_and_falls_back_to_call_order(self, rng):
        """By digest when it matches; else the frame captured at the same position (marked not identical)."""
        collector = SnapshotCollector(limit=2)
        for digest in ("a", "b", "c"):
            collector(_frame(rng, [], digest), [])
        assert list(collector.snapshots) == ["a", "b"] and collector.dropped == 1
        assert collector.find("b", 0)[0].digest == "b" and collector.find("b", 0)[1]
        snapshot, identical = collector.find("zz", 1)
        assert snapshot.digest == "b" and not identical


class TestSavedFrames:
    def test_frames_saved_by_a_run_are_found_by_digest(self, rng, tmp_path):
        """--save-frames writes pictures and index.jsonl; the report reads them back by the journal's digest."""
        from skills.vision.drawing import FrameSaver
        from skills.vision.snapshots import saved_snapshots

        points = _points()
        saver = FrameSaver(tmp_path / "frames")
        for digest in ("first", "second"):
            saver(_frame(rng, points, digest), [])
        target = SimpleNamespace(code="061015", points_px=points)
        collector = saved_snapshots(tmp_path / "frames", {"second": [target], "absent": []})
        assert list(collector.snapshots) == ["second"]
        snapshot, identical = collector.find("second", 0)
        assert identical and snapshot.view.ndim == 3 and "061015" in snapshot.crops
        assert collector.find("absent", 1) == (None, False)  # no guessing by position among saved frames
        view, crop = draw_snapshot(snapshot, "061015", points, points)
        assert view[:2] == crop[:2] == b"\xff\xd8"
