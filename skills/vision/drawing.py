"""Frames with their detections drawn on them, for `run-tree --save-frames DIR`.

Beside the pictures, ``DIR/index.jsonl`` lists each file with its camera, clock time and the frame's
digest (the one the journal records), so a run report can find a journal's frames among them.
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from skills.vision.decode import Detection
from skills.vision.frames import Frame


def annotate(image: np.ndarray, detections: list[Detection]) -> np.ndarray:
    """A BGR copy of an 8-bit frame with each decoded target's dots, frame lines and code drawn."""
    # Stretch the dark frame so a person can see it; drawing happens on the copy only.
    out = cv2.cvtColor(cv2.normalize(image, None, 0, 255, cv2.NORM_MINMAX), cv2.COLOR_GRAY2BGR)
    thickness = max(1, image.shape[1] // 800)
    for detection in detections:
        points = np.round(detection.points_px).astype(int)
        cv2.polylines(out, [points[[0, 1, 2]]], False, (0, 200, 255), thickness)
        cv2.polylines(out, [points[[3, 0, 4]]], False, (0, 200, 255), thickness)
        for k, (x, y) in enumerate(points):
            cv2.circle(out, (int(x), int(y)), 6 * thickness, (0, 255, 0) if k < 5 else (255, 128, 0), thickness)
        x, y = points.min(axis=0)
        cv2.putText(out, detection.code, (int(x), int(y) - 10 * thickness), cv2.FONT_HERSHEY_SIMPLEX, thickness, (0, 255, 255), thickness)
    return out


INDEX = "index.jsonl"


class FrameSaver:
    """Writes every frame as ``NNNNN_<camera>.png`` with its detections drawn, and a line of ``index.jsonl``."""

    def __init__(self, directory: str | Path) -> None:
        self.directory = Path(directory)
        self.directory.mkdir(parents=True, exist_ok=True)
        self.count = 0
        (self.directory / INDEX).write_text("", encoding="utf-8")

    def __call__(self, frame: Frame, detections: list[Detection]) -> None:
        self.count += 1
        path = self.directory / f"{self.count:05d}_{frame.camera}.png"
        if not cv2.imwrite(str(path), annotate(frame.image, detections)):
            msg = f"--save-frames: could not write {path}"
            raise OSError(msg)
        entry = {"file": path.name, "camera": frame.camera, "timestamp": float(frame.timestamp), "digest": frame.digest}
        with (self.directory / INDEX).open("a", encoding="utf-8") as index:
            index.write(json.dumps(entry) + "\n")
