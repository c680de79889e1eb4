"""A journal as MCAP, for Foxglove, Lichtblick, ROS 2 bag tools and Rerun: ``run-tree --export-mcap out.mcap JOURNAL``.

Topics (JSON messages, Foxglove's well-known schemas, see :mod:`executive.view.foxglove_schemas`):

======================================  ===========================  ==============================================
``/tf``                                 foxglove.FrameTransforms     base -> flange at every reported arm pose;
                                                                     flange -> local_camera / global_camera (the
                                                                     calibration's P2F, G2F); camera -> target_CODE
                                                                     at every measurement that found it
``/camera/{local,global}/image``        foxglove.CompressedImage     the frame of each measurement (downscaled JPEG)
``/camera/{local,global}/annotations``  foxglove.ImageAnnotations    detected dots, decoded code, reprojected model
``/residual``                           station_align.Residual       one message per Table 2 row
``/tree/status``                        foxglove.Log                 every node status transition
``/events``                             foxglove.Log                 faults, retreats, failures, halts
======================================  ===========================  ==============================================

Times are the run's clock, offset to the journal's start time. Lengths go out in metres.
"""

from __future__ import annotations

import base64
import json
from collections.abc import Iterable, Mapping
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np
from mcap.writer import CompressionType, Writer
from scipy.spatial.transform import Rotation

from executive.view.foxglove_schemas import LOG_LEVEL, SCHEMAS
from executive.journal import Journal, decode, read_journal
from executive.view.frames import camera_models, prepared_of, rerender
from executive.view.run_data import RunData, run_data, steps_of
from skills.vision.snapshots import SnapshotCollector, encode_view, reproject

MM_PER_M = 1000.0
TOPICS = {
    "/tf": "foxglove.FrameTransforms",
    "/camera/local/image": "foxglove.CompressedImage",
    "/camera/global/image": "foxglove.CompressedImage",
    "/camera/local/annotations": "foxglove.ImageAnnotations",
    "/camera/global/annotations": "foxglove.ImageAnnotations",
    "/residual": "station_align.Residual",
    "/tree/status": "foxglove.Log",
    "/events": "foxglove.Log",
}
GREEN, BLUE, MAGENTA, YELLOW = ({"r": 0.3, "g": 0.86, "b": 0.3, "a": 1.0}, {"r": 0.16, "g": 0.63, "b": 1.0, "a": 1.0},
                                {"r": 0.9, "g": 0.24, "b": 0.9, "a": 1.0}, {"r": 1.0, "g": 0.9, "b": 0.24, "a": 1.0})
CLEAR = {"r": 0.0, "g": 0.0, "b": 0.0, "a": 0.0}


def _start_ns(header: Mapping[str, Any]) -> int:
    try:
        return round(datetime.fromisoformat(str(header["started"]).replace("Z", "+00:00")).timestamp()) * 1_000_000_000
    except (KeyError, ValueError):
        return 0


def _stamp(ns: int) -> dict[str, int]:
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def transform(A2B: np.ndarray, parent: str, child: str, ns: int) -> dict[str, Any]:
    """A foxglove.FrameTransform: the pose of ``child`` in ``parent`` (A2B with A = child, B = parent), metres."""
    x, y, z, w = Rotation.from_matrix(np.asarray(A2B, float)[:3, :3]).as_quat()
    tx, ty, tz = (float(v) / MM_PER_M for v in np.asarray(A2B, float)[:3, 3])
    return {"timestamp": _stamp(ns), "parent_frame_id": parent, "child_frame_id": child,
            "translation": {"x": tx, "y": ty, "z": tz}, "rotation": {"x": float(x), "y": float(y), "z": float(z), "w": float(w)}}


def _log(ns: int, level: str, message: str, name: str) -> dict[str, Any]:
    return {"timestamp": _stamp(ns), "level": LOG_LEVEL[level], "message": message, "name": name, "file": "", "line": 0}


def annotations(ns: int, scale: float, code: str | None, points_px: np.ndarray | None, model_px: np.ndarray | None,
                others: Mapping[str, np.ndarray]) -> dict[str, Any]:
    """foxglove.ImageAnnotations in the published (downscaled) image's pixels."""
    circles, points, texts = [], [], []

    def dots(pts: np.ndarray, colour_of) -> None:
        for k, (x, y) in enumerate(np.asarray(pts, float) * scale):
            circles.append({"timestamp": _stamp(ns), "position": {"x": float(x), "y": float(y)}, "diameter": 8.0,
                            "thickness": 1.5, "fill_color": CLEAR, "outline_color": colour_of(k)})

    for other, pts in others.items():
        if other != code:
            dots(pts, lambda k: {"r": 0.7, "g": 0.7, "b": 0.7, "a": 1.0})
    if points_px is not None:
        dots(points_px, lambda k: GREEN if k < 5 else BLUE)
        x, y = (np.asarray(points_px, float).min(axis=0) * scale)
        texts.append({"timestamp": _stamp(ns), "position": {"x": float(x), "y": float(y) - 8.0}, "text": str(code),
                      "font_size": 12.0, "text_color": YELLOW, "background_color": CLEAR})
    if model_px is not None:
        points.append({"timestamp": _stamp(ns), "type": 1, "points": [{"x": float(x), "y": float(y)} for x, y in model_px * scale],
                       "outline_color": MAGENTA, "outline_colors": [], "fill_color": MAGENTA, "thickness": 4.0})
    return {"circles": circles, "points": points, "texts": texts}


def messages(data: RunData, collector: SnapshotCollector | None, rig: Mapping[str, np.ndarray] | None,
             models: Mapping[str, Any] | None, start_ns: int) -> Iterable[tuple[str, int, dict[str, Any]]]:
    """(topic, log time ns, message) for every message of the export, in time order within each topic."""

    def at(t: float) -> int:
        return start_ns + round(float(t) * 1e9)

    t_of_tick = {int(r["tick"]): float(r.get("t", 0.0)) for r in data.ticks}
    if rig:
        yield "/tf", start_ns, {"transforms": [transform(A2B, "flange", child, start_ns) for child, A2B in rig.items()]}
    for tick, _node, F2B in data.poses:
        ns = at(t_of_tick.get(tick, 0.0))
        yield "/tf", ns, {"transforms": [transform(F2B, "base", "flange", ns)]}
    for m in data.measurements:
        ns = at(m.t)
        camera_frame = f"{m.camera}_camera"
        if m.found and m.M2C is not None:
            yield "/tf", ns, {"transforms": [transform(m.M2C, camera_frame, f"target_{m.code}", ns)]}
        snapshot, _ = (None, False) if collector is None else collector.find(m.digest, m.index)
        if snapshot is None:
            continue
        yield f"/camera/{m.camera}/image", ns, {"timestamp": _stamp(ns), "frame_id": camera_frame,
                                               "data": base64.b64encode(encode_view(snapshot)).decode("ascii"), "format": "jpeg"}
        model_px = None
        if m.found and models and m.camera in models and m.dots_mm is not None:
            model_px = reproject(models[m.camera], m.M2C, m.dots_mm)
        yield f"/camera/{m.camera}/annotations", ns, annotations(ns, snapshot.scale, m.code, m.points_px, model_px,
                                                                 snapshot.detections)
    published: dict[str, int] = {}
    for record in data.ticks:
        ns = at(record.get("t", 0.0))
        for path, key, value in record.get("writes") or ():
            if key.startswith("/station/") and key.endswith("/steps") and isinstance(value, list):
                code = key.split("/")[2]
                done = published.get(code, 0) if len(value) >= published.get(code, 0) else 0
                for step in steps_of(decode(value))[done:]:
                    rx, ry, rz, x, y, z = step.row
                    yield "/residual", ns, {"timestamp": _stamp(ns), "station": code, "step": step.step, "stage": step.stage,
                                            "rotation_deg": step.rotation_deg, "translation_mm": step.translation_mm,
                                            "rx_deg": rx, "ry_deg": ry, "rz_deg": rz, "x_mm": x, "y_mm": y, "z_mm": z}
                published[code] = len(value)
        for path, status in (record.get("status") or {}).items():
            level = "WARNING" if status == "FAILURE" else "INFO"
            yield "/tree/status", ns, _log(ns, level, f"{path}: {status}", path)
    for event in data.events:
        ns = at(t_of_tick.get(event.tick, 0.0))
        yield "/events", ns, _log(ns, "WARNING" if event.kind in ("fault", "retreat") else "ERROR", event.text, event.kind)


def write_mcap(out: str | Path, stream: Iterable[tuple[str, int, dict[str, Any]]], header: Mapping[str, Any]) -> dict[str, int]:
    """Write ``(topic, ns, message)`` as JSON messages; returns the message count per topic."""
    counts = {topic: 0 for topic in TOPICS}
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with out.open("wb") as file:
        writer = Writer(file, compression=CompressionType.ZSTD)
        writer.start(profile="", library="station-align run-tree --export-mcap")
        schema_ids = {name: writer.register_schema(name=name, encoding="jsonschema", data=json.dumps(schema).encode())
                      for name, schema in SCHEMAS.items()}
        channels = {topic: writer.register_channel(topic=topic, message_encoding="json", schema_id=schema_ids[name])
                    for topic, name in TOPICS.items()}
        writer.add_metadata("journal", {k: str(header.get(k, "")) for k in ("task", "task_name", "seed", "started", "clock")})
        for topic, ns, message in stream:
            writer.add_message(channels[topic], log_time=ns, publish_time=ns, data=json.dumps(message).encode(),
                               sequence=counts[topic])
            counts[topic] += 1
        writer.finish()
    return counts


def export_mcap(journal: Journal | str | Path, out: str | Path, collector: SnapshotCollector | None = None,
                frames_note: str | None = None) -> dict[str, int]:
    """Export ``journal`` to ``out``; frames from ``collector``, else re-rendered in simulation (unless
    ``frames_note`` already says why there are none). Returns the message count per topic."""
    journal = journal if isinstance(journal, Journal) else read_journal(journal, repair=True)
    prepared, _ = prepared_of(journal)  # a task that no longer loads: no camera mounts, no reprojection
    tree = None if prepared is None else prepared.tree
    models = camera_models(prepared)
    rig = None
    if prepared is not None and prepared.calibration is not None:
        P2F = np.linalg.inv(np.asarray(prepared.calibration.F2P.matrix, float))
        rig = {"local_camera": P2F, "global_camera": P2F @ np.asarray(prepared.calibration.G2P.matrix, float)}
    data = run_data(journal, tree)
    note = frames_note or ""
    if collector is None and frames_note is None:
        collector, note = rerender(journal, data)
    # One time-ordered stream (stable: a tick's messages keep their order), as players read it.
    ordered = sorted(messages(data, collector, rig, models, _start_ns(journal.header)), key=lambda item: item[1])
    counts = write_mcap(out, ordered, journal.header)
    total = sum(counts.values())
    print(f"mcap: {out} ({total} messages on {sum(1 for n in counts.values() if n)} topics"
          + (f"; {note}" if note else "") + ")")
    return counts
