"""Calibration boards in the simulated cell: their dots as renderer discs, and the calibration scene.

The calibration scene has two fixed boards (ground truth, evaluation only): the local board
``local_distance_mm`` in front of the local camera and the global board ``global_distance_mm`` in
front of the global camera at a nominal flange pose, the global one turned off the global
camera's axis (by default 12 deg to the image left) so the local board, which the global camera
sees defocused at the right of its image, does not hide it. Each board's plate hides what lies
behind it; :meth:`CalibrationScene.discs_seen_from` drops those dots before rendering.
A scene file places the boards with a :class:`BoardPlacement` (its ``calibration_boards:`` block);
the cell builds the :class:`CalibrationScene` from it with its true rig.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from skills import geometry
from skills.sim.render import Disc
from skills.sim.rig import Rig
from skills.vision.calibration.board import GLOBAL_BOARD, LOCAL_BOARD, DotBoard, hidden_by_plate

# Camera x = board x, camera y = -board y: the camera looks at the board's dotted side.
_FACING = geometry.make_transform(np.diag([1.0, -1.0, -1.0]), (0.0, 0.0, 0.0))


def board_discs(board: DotBoard, board2W: np.ndarray, radiance: float = 1.0, offsets_mm: np.ndarray | None = None) -> list[Disc]:
    """The board's dots (board order) as discs in frame W; the normal is +z of the board.

    ``offsets_mm`` (N, 3) moves each dot off its nominal place (the board as manufactured).
    """
    board2W = geometry.check_transform(board2W, "board_discs board2W")
    points = board.points_mm() if offsets_mm is None else board.points_mm() + offsets_mm
    centres = geometry.transform_points(board2W, points)
    normal = board2W[:3, 2].copy()
    return [Disc(c, normal, float(r), radiance) for c, r in zip(centres, board.radii_mm())]


def board_facing(board: DotBoard, C2W: np.ndarray, distance_mm: float, aim: Rotation | None = None) -> np.ndarray:
    """``board2W`` of a board centred on a camera's (turned) axis at ``distance_mm``, facing it."""
    turn = geometry.make_transform(aim if aim is not None else Rotation.identity(), (0.0, 0.0, 0.0))
    centre_on_axis = geometry.make_transform(np.eye(3), (0.0, 0.0, distance_mm))
    C2board = geometry.make_transform(np.eye(3), board.centre_mm()) @ centre_on_axis @ _FACING
    # Move the camera's frame onto the turned axis, then put the board in front along it.
    return np.asarray(C2W, float) @ turn @ geometry.invert(C2board)


@dataclass(frozen=True)
class CalibrationScene:
    """Two fixed boards in the base frame (ground truth of the simulator)."""

    local_board: DotBoard
    local_board2B: np.ndarray = field(repr=False)
    global_board: DotBoard
    global_board2B: np.ndarray = field(repr=False)
    radiance: float = 1.0
    local_offsets_mm: np.ndarray | None = field(default=None, repr=False)   # manufacturing error of each dot
    global_offsets_mm: np.ndarray | None = field(default=None, repr=False)

    @property
    def boardG2boardP(self) -> np.ndarray:
        """The boards' true relation (global board to local board)."""
        return geometry.invert(self.local_board2B) @ self.global_board2B

    def discs_seen_from(self, C2B: np.ndarray) -> list[Disc]:
        """Both boards' dots, less those hidden from a camera at ``C2B`` by the other plate."""
        eye = np.asarray(C2B, float)[:3, 3]
        boards = ((self.local_board, self.local_board2B, self.local_offsets_mm),
                  (self.global_board, self.global_board2B, self.global_offsets_mm))
        out: list[Disc] = []
        for k, (board, board2B, offsets) in enumerate(boards):
            discs = board_discs(board, board2B, self.radiance, offsets)
            other, other2B, _ = boards[1 - k]
            hidden = hidden_by_plate(eye, [d.centre_W for d in discs], other, other2B)
            out += [d for d, h in zip(discs, hidden) if not h]
        return out


def manufacturing_offsets(board: DotBoard, rng: np.random.Generator, sigma_mm: float, bow_mm: float) -> np.ndarray:
    """Each dot's error off the nominal grid (N, 3): in-plane scatter and a bow of the plate."""
    points = board.points_mm()
    offsets = np.zeros_like(points)
    offsets[:, :2] = rng.normal(0.0, sigma_mm, (len(points), 2))
    radius = np.hypot(*(points[:, :2] - board.centre_mm()[:2]).T)
    offsets[:, 2] = bow_mm * (radius / max(float(radius.max()), 1e-9)) ** 2
    return offsets


def calibration_scene(
    rig: Rig,
    F2B_nominal: np.ndarray,
    local_board: DotBoard = LOCAL_BOARD,
    global_board: DotBoard = GLOBAL_BOARD,
    local_distance_mm: float = 300.0,
    global_distance_mm: float = 1500.0,
    global_aim_deg: tuple[float, float] = (-12.0, 0.0),
    radiance: float = 1.0,
) -> CalibrationScene:
    """Place the two boards for a rig at a nominal flange pose.

    ``global_aim_deg`` turns the global board's direction from the global camera's axis:
    (towards image +x, towards image +y) in degrees.
    """
    F2B_nominal = geometry.check_transform(F2B_nominal, "F2B_nominal")
    local = board_facing(local_board, F2B_nominal @ rig.P2F, local_distance_mm)
    yaw, pitch = np.radians(global_aim_deg)
    aim = Rotation.from_euler("yx", [yaw, -pitch])
    far = board_facing(global_board, F2B_nominal @ rig.G2F, global_distance_mm, aim)
    return CalibrationScene(local_board, local, global_board, far, radiance)


@dataclass(frozen=True)
class BoardPlacement:
    """Where a scene puts the two boards: the arguments of :func:`calibration_scene` but the rig."""

    F2B_nominal: np.ndarray = field(repr=False)
    local_board: DotBoard = LOCAL_BOARD
    global_board: DotBoard = GLOBAL_BOARD
    local_distance_mm: float = 300.0
    global_distance_mm: float = 1500.0
    global_aim_deg: tuple[float, float] = (-12.0, 0.0)

    def scene(self, rig: Rig, radiance: float = 1.0) -> CalibrationScene:
        """The boards placed in front of ``rig``'s (true) cameras at the nominal flange pose."""
        return calibration_scene(rig, self.F2B_nominal, self.local_board, self.global_board, self.local_distance_mm,
                                 self.global_distance_mm, self.global_aim_deg, radiance)
