"""The rig calibration as steps: what the calibration tree's leaves (and the benchmark) call.

1. :func:`locate_board`: from the start pose, each camera's board found with the NOMINAL lens and
   mounting gives its rough pose in the base (what a person knows: the drawings, not the truth);
2. :func:`plan_views` per stage (:data:`STAGES`: local intrinsics, global intrinsics, extrinsics):
   flange poses that keep the stage's boards in view, unreachable ones skipped with a reason;
3. the arm visits them and the cameras capture (the leaves: non-blocking), giving
   :class:`CalibrationView` records: the REPORTED flange pose and each camera's board observation;
4. :func:`solve_intrinsics` per camera, then :func:`solve_extrinsics` (``G2P`` by AX = ZB, ``F2P``
   by hand-eye AX = XB on the reported poses).

Nothing here moves an arm or captures a frame, so every step is a pure function of its inputs.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from skills import geometry
from skills.vision.calibration.board import BoardDetection, DotBoard, board_named, solve_board_pose
from skills.vision.calibration.handeye import HandEyeResult, calibrate_hand_eye, check_rotation_spread
from skills.vision.calibration.intrinsics import IntrinsicsResult, calibrate_intrinsics
from skills.vision.calibration.poses import BoardView, plan_calibration_poses
from skills.vision.calibration.robot_world import RobotWorldResult, calibrate_G2P
from skills.vision.camera import CameraModel

CAMERAS = ("local", "global")
_LENS_KEYS = ("focal_length_mm", "focus_distance_mm", "origin_mm", "rotvec_deg", "f_number", "pixel_pitch_mm", "image_size_px")


@dataclass(frozen=True)
class NominalRig:
    """The rig as drawn: nominal lenses (no distortion, centred principal point) and mounting.

    Attributes:
        cameras: ``'local'`` and ``'global'`` camera models from their lenses.
        C2F: camera frame to flange frame (4, 4) per camera, from the mounting drawing.
    """

    cameras: Mapping[str, CameraModel] = field(repr=False)
    C2F: Mapping[str, np.ndarray] = field(repr=False)

    def F2C(self, camera: str) -> np.ndarray:
        return geometry.invert(self.C2F[camera])


def nominal_rig(spec: Mapping[str, Any]) -> NominalRig:
    """A :class:`NominalRig` from ``{local: LENS, global: LENS}``.

    Each LENS is ``{focal_length_mm, focus_distance_mm, origin_mm: [x, y, z], rotvec_deg: [rx, ry, rz]
    (default 0), f_number (default 4), pixel_pitch_mm (default 0.00345), image_size_px (default
    [2448, 2048])}``: the lens, the sensor, the camera's origin in the flange frame and its turn from
    the flange axes.

    Raises:
        ValueError: naming the camera and key, what was expected and what was found.
    """
    if not isinstance(spec, Mapping) or sorted(spec) != sorted(CAMERAS):
        found = sorted(spec) if isinstance(spec, Mapping) else type(spec).__name__
        msg = f"nominal rig: expected a mapping with keys {', '.join(CAMERAS)}, found {found}"
        raise ValueError(msg)
    cameras, C2F = {}, {}
    for name in CAMERAS:
        lens = spec[name]
        if not isinstance(lens, Mapping):
            msg = f"nominal rig {name}: expected a mapping of {', '.join(_LENS_KEYS)}, found {lens!r}"
            raise ValueError(msg)
        unknown = sorted(set(lens) - set(_LENS_KEYS))
        if unknown:
            msg = f"nominal rig {name}: unknown keys {unknown}; expected some of {', '.join(_LENS_KEYS)}"
            raise ValueError(msg)
        values = {}
        for key, default, shape in (("focal_length_mm", None, ()), ("focus_distance_mm", None, ()), ("origin_mm", None, (3,)),
                                    ("rotvec_deg", (0.0, 0.0, 0.0), (3,)), ("f_number", 4.0, ()),
                                    ("pixel_pitch_mm", 0.00345, ()), ("image_size_px", (2448, 2048), (2,))):
            value = lens.get(key, default)
            if value is None:
                msg = f"nominal rig {name}: missing key {key!r}"
                raise ValueError(msg)
            values[key] = _numbers(value, shape, f"nominal rig {name}.{key}", positive=key not in ("origin_mm", "rotvec_deg"))
        width, height = (int(v) for v in values["image_size_px"])
        cameras[name] = CameraModel.from_lens(name, float(values["focal_length_mm"]), float(values["focus_distance_mm"]),
                                              width, height, float(values["pixel_pitch_mm"]), float(values["f_number"]))
        C2F[name] = geometry.from_rotvec(np.radians(values["rotvec_deg"]), values["origin_mm"])
    return NominalRig(cameras, C2F)


# No lens, sensor or mounting number of a rig is this large (mm, deg, px).
_LARGEST = 1e5


def _numbers(value: Any, shape: tuple[int, ...], what: str, positive: bool) -> np.ndarray:
    try:
        array = np.asarray(value, dtype=np.float64) if not isinstance(value, (str, bool)) else None
    except (TypeError, ValueError, OverflowError):
        array = None
    if array is None or array.shape != shape or not np.all(np.isfinite(array)) or (positive and not np.all(array > 0)) \
            or np.any(np.abs(array) > _LARGEST):
        expected = ("a number" if shape == () else f"{shape[0]} numbers") + (" > 0" if positive else "") + f" within {_LARGEST:g}"
        msg = f"{what}: expected {expected}, found {str(value)[:80]}"
        raise ValueError(msg)
    return array


@dataclass(frozen=True)
class PlacedBoard:
    """A fixed board and its rough pose in the base (from the nominal rig), for planning only."""

    camera: str
    board: DotBoard
    board2B: np.ndarray = field(repr=False)


@dataclass(frozen=True)
class CalibrationSetup:
    """What planning knows: the nominal rig and each camera's board with its rough placement."""

    rig: NominalRig
    boards: Mapping[str, PlacedBoard]


def locate_board(rig: NominalRig, camera: str, board: DotBoard | str, F2B: np.ndarray, points_px: np.ndarray) -> PlacedBoard:
    """The board's rough ``board2B`` from one view: PnP with the nominal lens, then the nominal mounting.

    Nominal intrinsics (lens tolerance ~0.5 %, no distortion) and mounting (~0.5 mm, ~0.3 deg) leave
    it some millimetres off at the global board's 1.5 m: ample for planning with margins.
    """
    board = board_named(board) if isinstance(board, str) else board
    board2C = solve_board_pose(rig.cameras[camera], board, points_px)
    return PlacedBoard(camera, board, geometry.check_transform(F2B, "F2B") @ rig.C2F[camera] @ board2C)


@dataclass(frozen=True)
class Stage:
    """A calibration stage: whose board the poses look at, which cameras capture, how views spread.

    Attributes:
        pivot_mm: distance from the camera of the point tilts turn about (None: the board centre).
        max_aim_deg: how far the line of sight turns off the board centre.
    """

    purpose: str
    planning_camera: str
    cameras: tuple[str, ...]
    pivot_mm: float | None
    max_aim_deg: float


# Intrinsics sweep each board across its image (tilts about a point between camera and board);
# the global board covers a small part of its view, so it is aimed far off to visit the corners
# (measured in bench/calibration.py: aims up to 12 deg cover 40 % of the image cells and leave G2P
# 0.25 mm off; 25-30 deg cover 65-75 % and leave 0.01-0.06 mm). Extrinsics keep both boards in view.
STAGES: dict[str, Stage] = {
    "local_intrinsics": Stage("local_intrinsics", "local", ("local",), 150.0, 12.0),
    "global_intrinsics": Stage("global_intrinsics", "global", ("global",), 300.0, 30.0),
    "extrinsics": Stage("extrinsics", "local", ("local", "global"), None, 6.0),
}


# The boards' poses from the nominal rig are ~1 cm off (nominal focal length ~1.5 % off, principal
# point ~40 px): planned with the plates' true size, the local plate hides a column of the global
# board in about one extrinsic view in four.
OCCLUSION_MARGIN_MM = 20.0


@dataclass(frozen=True)
class ViewPlan:
    """The flange poses of one stage, the cameras that capture at each and the boards they look for."""

    purpose: str
    cameras: tuple[str, ...]
    boards: tuple[DotBoard, ...]
    poses: tuple[np.ndarray, ...] = field(repr=False)
    skipped: tuple[str, ...] = ()


def plan_views(
    setup: CalibrationSetup, purpose: str, n: int, *, rng: np.random.Generator,
    reach_check: Callable[[np.ndarray], Any] | None = None,
    max_tilt_deg: float = 25.0, max_roll_deg: float = 30.0, max_aim_deg: float | None = None, margin_px: float = 100.0,
    occlusion_margin_mm: float = OCCLUSION_MARGIN_MM,
) -> ViewPlan:
    """Plan ``n`` poses for a stage (see :data:`STAGES`); skipped candidates come back with reasons.

    ``max_aim_deg`` None takes the stage's own; the others go to
    :func:`~skills.vision.calibration.poses.plan_calibration_poses`.
    """
    if purpose not in STAGES:
        msg = f"calibration stage: expected one of {', '.join(STAGES)}, found {purpose!r}"
        raise ValueError(msg)
    stage = STAGES[purpose]
    missing = [c for c in stage.cameras if c not in setup.boards]
    if missing:
        msg = f"calibration stage {purpose}: no board located for the {', '.join(missing)} camera"
        raise ValueError(msg)
    rig, main = setup.rig, setup.boards[stage.planning_camera]
    plates = [(placed.board, placed.board2B) for placed in setup.boards.values()]
    others = [
        BoardView(setup.boards[c].board, setup.boards[c].board2B, rig.cameras[c], rig.F2C(c))
        for c in stage.cameras if c != stage.planning_camera
    ]
    plan = plan_calibration_poses(
        main.board2B, rig.cameras[stage.planning_camera], rig.F2C(stage.planning_camera), n=n, rng=rng,
        reach_check=reach_check, board=main.board, max_tilt_rad=np.radians(max_tilt_deg), max_roll_rad=np.radians(max_roll_deg),
        max_aim_rad=np.radians(stage.max_aim_deg if max_aim_deg is None else max_aim_deg), also_visible=others,
        margin_px=margin_px, pivot_mm=stage.pivot_mm, occluders=plates, occlusion_margin_mm=occlusion_margin_mm,
    )
    return ViewPlan(
        purpose, stage.cameras, tuple(setup.boards[c].board for c in stage.cameras),
        tuple(p.F2B for p in plan.poses), tuple(s.reason for s in plan.skipped),
    )


def check_plan_spread(plan: ViewPlan) -> None:
    """Refuse, before anything moves, an extrinsics plan whose rotations do not span two axes.

    Raises:
        DegeneratePoseSet: with the dominant axis (see :func:`~skills.vision.calibration.handeye.check_rotation_spread`).
    """
    if plan.purpose == "extrinsics":
        check_rotation_spread(list(plan.poses), f"calibration plan {plan.purpose}", "the first flange frame")


@dataclass(frozen=True)
class CalibrationView:
    """One visited pose: the flange pose the arm REPORTED and what each camera found there.

    ``observations`` maps a camera name to an object with ``points_px`` (N, 2) and ``blur_px``
    (e.g. :class:`skills.vision.service.BoardObservation`).
    """

    index: int
    F2B: np.ndarray = field(repr=False)
    observations: Mapping[str, Any] = field(repr=False)


def _detection(observation: Any) -> BoardDetection:
    return BoardDetection(observation.points_px, getattr(observation, "reason", ""), float(getattr(observation, "blur_px", np.nan)))


def solve_intrinsics(setup: CalibrationSetup, camera: str, views: Sequence[CalibrationView]) -> IntrinsicsResult:
    """Intrinsics of ``camera`` from its board in ``views`` (views without it are left out)."""
    board = setup.boards[camera].board
    model = setup.rig.cameras[camera]
    detections = [_detection(v.observations[camera]) for v in views if camera in v.observations]
    return calibrate_intrinsics(board, detections, (model.width, model.height))


def calibrated_camera(setup: CalibrationSetup, camera: str, intrinsics: IntrinsicsResult) -> CameraModel:
    """The calibrated model of ``camera`` (lens facts kept from the nominal one)."""
    return intrinsics.camera_model(camera, setup.rig.cameras[camera])


def solve_extrinsics(
    setup: CalibrationSetup, views: Sequence[CalibrationView], local: IntrinsicsResult, global_: IntrinsicsResult,
    G2P_method: str = "LI", F2P_method: str = "TSAI",
) -> tuple[RobotWorldResult, HandEyeResult]:
    """``G2P`` (AX = ZB, from both boards) and ``F2P`` (hand-eye, on the reported poses), both refined.

    Raises:
        DegeneratePoseSet: when the views' rotations do not span two axes.
        ValueError: when a view lacks one of the two cameras.
    """
    lacking = [v.index for v in views if not all(c in v.observations for c in CAMERAS)]
    if lacking:
        msg = f"calibration extrinsics: expected both cameras in every view, views {lacking} lack one"
        raise ValueError(msg)
    local_camera = calibrated_camera(setup, "local", local)
    global_camera = calibrated_camera(setup, "global", global_)
    local_points = [np.asarray(v.observations["local"].points_px, float) for v in views]
    global_points = [np.asarray(v.observations["global"].points_px, float) for v in views]
    local_board, global_board = setup.boards["local"].board, setup.boards["global"].board
    g2p = calibrate_G2P(local_board, local_points, local_camera, global_board, global_points, global_camera, G2P_method)
    # The detector's noise per axis: the intrinsics RMS is over 2-D residuals.
    f2p = calibrate_hand_eye(local_board, local_points, local_camera, [v.F2B for v in views], F2P_method,
                             pixel_sigma_px=local.rms_px / np.sqrt(2.0))
    return g2p, f2p
