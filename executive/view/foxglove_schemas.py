"""JSON schemas of the Foxglove message types the MCAP export writes (names as Foxglove requires them).

Field names and meanings follow Foxglove's published schema reference
(docs.foxglove.dev/docs/visualization/message-schemas): FrameTransform(s), CompressedImage,
ImageAnnotations (circles, points, texts), Log. JSON encoding: ``bytes`` fields are base64 strings,
times are ``{sec, nsec}``, lengths in metres.
"""

from __future__ import annotations

from typing import Any

TIME = {"type": "object", "title": "time", "properties": {"sec": {"type": "integer", "minimum": 0},
                                                           "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}}}
VECTOR3 = {"type": "object", "properties": {k: {"type": "number"} for k in ("x", "y", "z")}}
QUATERNION = {"type": "object", "properties": {k: {"type": "number"} for k in ("x", "y", "z", "w")}}
POINT2 = {"type": "object", "properties": {k: {"type": "number"} for k in ("x", "y")}}
COLOR = {"type": "object", "properties": {k: {"type": "number", "minimum": 0, "maximum": 1} for k in ("r", "g", "b", "a")}}

FRAME_TRANSFORM = {
    "type": "object", "title": "foxglove.FrameTransform", "description": "A transform between two reference frames in 3D space",
    "properties": {"timestamp": TIME, "parent_frame_id": {"type": "string"}, "child_frame_id": {"type": "string"},
                   "translation": VECTOR3, "rotation": QUATERNION},
}
FRAME_TRANSFORMS = {
    "type": "object", "title": "foxglove.FrameTransforms", "description": "An array of FrameTransform messages",
    "properties": {"transforms": {"type": "array", "items": FRAME_TRANSFORM}},
}
COMPRESSED_IMAGE = {
    "type": "object", "title": "foxglove.CompressedImage", "description": "A compressed image",
    "properties": {"timestamp": TIME, "frame_id": {"type": "string"},
                   "data": {"type": "string", "contentEncoding": "base64"}, "format": {"type": "string"}},
}
CIRCLE = {"type": "object", "properties": {"timestamp": TIME, "position": POINT2, "diameter": {"type": "number"},
                                           "thickness": {"type": "number"}, "fill_color": COLOR, "outline_color": COLOR}}
POINTS = {"type": "object", "properties": {
    "timestamp": TIME, "type": {"type": "integer", "description": "0 UNKNOWN, 1 POINTS, 2 LINE_LOOP, 3 LINE_STRIP, 4 LINE_LIST"},
    "points": {"type": "array", "items": POINT2}, "outline_color": COLOR,
    "outline_colors": {"type": "array", "items": COLOR}, "fill_color": COLOR, "thickness": {"type": "number"}}}
TEXT = {"type": "object", "properties": {"timestamp": TIME, "position": POINT2, "text": {"type": "string"},
                                         "font_size": {"type": "number"}, "text_color": COLOR, "background_color": COLOR}}
IMAGE_ANNOTATIONS = {
    "type": "object", "title": "foxglove.ImageAnnotations", "description": "Array of annotations for a 2D image",
    "properties": {"circles": {"type": "array", "items": CIRCLE}, "points": {"type": "array", "items": POINTS},
                   "texts": {"type": "array", "items": TEXT}},
}
LOG = {
    "type": "object", "title": "foxglove.Log", "description": "A log message",
    "properties": {"timestamp": TIME, "level": {"type": "integer", "description": "0 UNKNOWN, 1 DEBUG, 2 INFO, 3 WARNING, 4 ERROR, 5 FATAL"},
                   "message": {"type": "string"}, "name": {"type": "string"}, "file": {"type": "string"},
                   "line": {"type": "integer", "minimum": 0}},
}
# Ours: one row of the paper's Table 2 per step (plotted in Foxglove's Plot panel).
RESIDUAL = {
    "type": "object", "title": "station_align.Residual", "description": "The measured deviation dT at one alignment step",
    "properties": {"timestamp": TIME, "station": {"type": "string"}, "step": {"type": "integer"}, "stage": {"type": "string"},
                   "rotation_deg": {"type": "number"}, "translation_mm": {"type": "number"},
                   **{k: {"type": "number"} for k in ("rx_deg", "ry_deg", "rz_deg", "x_mm", "y_mm", "z_mm")}},
}

SCHEMAS: dict[str, dict[str, Any]] = {s["title"]: s for s in (FRAME_TRANSFORMS, COMPRESSED_IMAGE, IMAGE_ANNOTATIONS, LOG, RESIDUAL)}

LOG_LEVEL = {"DEBUG": 1, "INFO": 2, "WARNING": 3, "ERROR": 4, "FATAL": 5}
