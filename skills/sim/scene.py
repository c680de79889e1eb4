"""Scene files (YAML, ``format: scene/1``): the stations, decoys and clutter of a simulated cell.

Example (positions in mm in the robot base frame, ``facing`` is the surface's outward normal)::

    format: scene/1
    seed: 11                    # target manufacturing errors, decoy placement, stray blobs
    start_pose:                 # where the job starts: the flange, looking along its +z at a point
      position_mm: [150, 0, 650]
      look_at_mm: [1200, 0, 450]
    stations:
      - code: "020812"
        hole: {position_mm: [1000, -350, 450], facing: [-1, 0.6, 0.2], diameter_mm: 10.04, spin_deg: 0}
        target: {offset_mm: [62, -20], spin_deg: 15, tilt_deg: 3, manufacturing_sigma_mm: 0.05}
        decoys: [{code: "030912", offset_mm: [-250, 120], spin_deg: 40}]
        blobs: 6                # stray bright blobs around the station
        plate: {grey: 35}       # optional scenery (skills.sim.scenery.station_panels): backing plates,
        surface: {grey: 95}     # the part's surface (texture, a step edge) and occluders in front
    calibration_boards:         # optional: two fixed dot boards for calibrating the rig
      flange_pose: {position_mm: [600, 0, 700], look_at_mm: [1600, 0, 700]}  # default start_pose
      local_board: local        # board names (skills.vision.calibration.board.BOARDS)
      global_board: global
      local_distance_mm: 300    # in front of the local camera at that flange pose
      global_distance_mm: 1500  # in front of the global camera ...
      global_aim_deg: [-12, 0]  # ... turned off its axis (towards image +x, +y)

A scene with calibration boards may have no stations (``stations: []`` or none).

Every error names file:line:column, what was expected and what was found.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from skills import geometry
from skills.sim.boards import BoardPlacement
from skills.sim.scenery import STATION_KEYS, station_panels
from skills.sim.world import PlacedTarget, Station, StrayBlob, World, surface_frame, target_mount
from skills.vision.calibration.board import board_named
from skills.vision.targets import CodedTarget, parse_code
from skills.yamlsource import SourceError, field, load, reject_unknown_keys, vector, where_of

FORMAT = "scene/1"


def load_scene(path: str | Path) -> World:
    """Read and validate a scene file; raises SourceError with file:line:column on bad input."""
    data = load(path)
    return scene_from_data(data)


def scene_from_data(data) -> World:
    reject_unknown_keys(data, {"format", "seed", "start_pose", "stations", "calibration_boards"}, "scene")
    fmt = field(data, "format", str, context="scene")
    if fmt != FORMAT:
        raise SourceError(data.where_of("format"), f"scene: expected format {FORMAT!r}, found {fmt!r}")
    seed = field(data, "seed", int, 0, "scene")
    rng = np.random.default_rng(seed)
    # Scenery draws from its own stream, so adding it leaves the targets' manufacturing errors as they were.
    scenery_rng = np.random.default_rng([seed, 1])
    start = field(data, "start_pose", dict, context="scene")
    reject_unknown_keys(start, {"position_mm", "look_at_mm"}, "start_pose")
    start_F2B = _flange_pose(start, "start_pose")
    boards = None
    if "calibration_boards" in data:
        boards = _calibration_boards(field(data, "calibration_boards", dict, context="scene"), start_F2B)
    if boards is None:
        stations_data = field(data, "stations", list, context="scene")
    else:
        stations_data = field(data, "stations", list, [], "scene")
    if not stations_data and boards is None:
        raise SourceError(data.where_of("stations"), "scene: expected at least one station, found an empty list")
    stations, decoys, blobs, panels = [], [], [], []
    for index, item in enumerate(stations_data):
        station, station_decoys, station_blobs = _station(item, index, rng)
        placed = [(station.target, station.M2B)] + [(d.target, d.M2B) for d in station_decoys]
        panels += station_panels(item, f"station {station.code}", station.H2B, placed, scenery_rng)
        if any(s.code == station.code for s in stations):
            raise SourceError(where_of(item), f"station {index}: code {station.code} is used by another station")
        stations.append(station)
        decoys += station_decoys
        blobs += station_blobs
    return World(tuple(stations), tuple(decoys), tuple(blobs), start_F2B, boards, tuple(panels))


def _flange_pose(mapping, context: str) -> np.ndarray:
    """A flange pose looking along its +z from ``position_mm`` at ``look_at_mm``."""
    reject_unknown_keys(mapping, {"position_mm", "look_at_mm"}, context)
    return geometry.look_at(vector(mapping, "position_mm", 3, context=context), vector(mapping, "look_at_mm", 3, context=context))


def _calibration_boards(item, start_F2B: np.ndarray) -> BoardPlacement:
    context = "calibration_boards"
    reject_unknown_keys(item, {"flange_pose", "local_board", "global_board", "local_distance_mm", "global_distance_mm",
                               "global_aim_deg"}, context)
    F2B = _flange_pose(field(item, "flange_pose", dict, context=context), f"{context} flange_pose") if "flange_pose" in item else start_F2B
    defaults = BoardPlacement(F2B)
    boards = {}
    for key, default in (("local_board", defaults.local_board), ("global_board", defaults.global_board)):
        name = field(item, key, str, default.name, context)
        try:
            boards[key] = board_named(name)
        except ValueError as error:
            raise SourceError(item.where_of(key), f"{context}: {error}") from None
    distances = {}
    for key, default in (("local_distance_mm", defaults.local_distance_mm), ("global_distance_mm", defaults.global_distance_mm)):
        distances[key] = field(item, key, float, default, context)
        if not distances[key] > 0:
            raise SourceError(item.where_of(key), f"{context}: expected {key} > 0, found {distances[key]}")
    aim = vector(item, "global_aim_deg", 2, np.asarray(defaults.global_aim_deg), context)
    return BoardPlacement(F2B, boards["local_board"], boards["global_board"], distances["local_distance_mm"],
                          distances["global_distance_mm"], (float(aim[0]), float(aim[1])))


def _code(mapping, context: str) -> str:
    code = field(mapping, "code", str, context=context)
    try:
        parse_code(code)
    except ValueError as error:
        raise SourceError(mapping.where_of("code"), f"{context}: {error}") from None
    return code


def _station(item, index: int, rng: np.random.Generator):
    context = f"station {index}"
    reject_unknown_keys(item, {"code", "hole", "target", "decoys", "blobs", *STATION_KEYS}, context)
    code = _code(item, context)
    context = f"station {code}"
    hole = field(item, "hole", dict, context=context)
    reject_unknown_keys(hole, {"position_mm", "facing", "diameter_mm", "spin_deg"}, f"{context} hole")
    facing = vector(hole, "facing", 3, context=f"{context} hole")
    if np.linalg.norm(facing) < 1e-9:
        raise SourceError(hole.where_of("facing"), f"{context} hole: expected a non-zero 'facing' direction, found {facing.tolist()}")
    diameter = field(hole, "diameter_mm", float, context=f"{context} hole")
    if not 1.0 <= diameter <= 200.0:
        raise SourceError(hole.where_of("diameter_mm"), f"{context} hole: expected diameter_mm between 1 and 200, found {diameter}")
    H2B = surface_frame(vector(hole, "position_mm", 3, context=f"{context} hole"), facing, field(hole, "spin_deg", float, 0.0, context))
    target_data = field(item, "target", dict, context=context)
    reject_unknown_keys(target_data, {"offset_mm", "spin_deg", "tilt_deg", "manufacturing_sigma_mm", "dot_diameter_mm"}, f"{context} target")
    sigma = field(target_data, "manufacturing_sigma_mm", float, 0.05, f"{context} target")
    dot_diameter = field(target_data, "dot_diameter_mm", float, 5.0, f"{context} target")
    target = CodedTarget.manufactured(code, rng, sigma, dot_diameter)
    M2H = target_mount(
        vector(target_data, "offset_mm", 2, context=f"{context} target"),
        field(target_data, "spin_deg", float, 0.0, f"{context} target"),
        field(target_data, "tilt_deg", float, 0.0, f"{context} target"),
    )
    station = Station(code, H2B, diameter, target, M2H)
    decoys = []
    for j, decoy in enumerate(field(item, "decoys", list, [], context)):
        decoy_context = f"{context} decoy {j}"
        reject_unknown_keys(decoy, {"code", "offset_mm", "spin_deg"}, decoy_context)
        decoy_code = _code(decoy, decoy_context)
        mount = target_mount(vector(decoy, "offset_mm", 2, context=decoy_context), field(decoy, "spin_deg", float, 0.0, decoy_context), 0.0)
        decoys.append(PlacedTarget(CodedTarget.manufactured(decoy_code, rng, sigma, dot_diameter), H2B @ mount))
    count = field(item, "blobs", int, 0, context)
    normal = -H2B[:3, 2]
    blobs = []
    for _ in range(count):
        # Stray blobs scattered over the part's surface around the hole, a little proud of it.
        xy = rng.uniform(-300.0, 300.0, 2)
        centre = H2B @ np.array([xy[0], xy[1], -0.5, 1.0])
        blobs.append(StrayBlob(centre[:3], normal, float(rng.uniform(1.0, 5.0)), float(rng.uniform(0.3, 1.2))))
    return station, decoys, blobs
