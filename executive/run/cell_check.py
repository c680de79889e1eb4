"""``run-tree --check-cell TASK.yaml``: is the cell ready for a first job? A checklist; nothing moves.

It reads the robot's state (:meth:`~skills.robot.ur_rtde_arm.URRTDEArm.cell_status`: no motion
command, no program uploaded, the control interface never connected), captures a few frames from each
camera and measures them (:mod:`skills.vision.image_quality`), and loads the task's files. One line per
check, ``PASS``, ``FAIL`` or ``NOTE`` (information, never a failure); a last line with the counts and
what to do. Exit code 0 when nothing failed, 2 when anything did. A robot or camera that cannot be
reached is a failed line, and the check goes on with the rest.

The rules, each line's threshold (the constants below, or a task parameter):

robot
    reachable (a UR controller answers on RTDE 30004 and sends data); controller version (a note
    below PolyScope 5.10 / 3.15: no inverse kinematics for ur-rtde, the job checks reach on the arm
    model); robot mode RUNNING (powered, brakes released); power on; safety mode NORMAL (or REDUCED);
    remote control on (dashboard ``is in remote control``; a note where the controller has no such
    mode); the loaded program (a note); the speed slider within the task's ``speed_slider_min`` ..
    ``speed_slider_max`` (default 10 % .. 100 %: below 10 % every move takes ten times as long and the
    job's motion timeouts stretch with it); the payload the controller uses within
    :data:`PAYLOAD_TOLERANCE_KG` and :data:`PAYLOAD_COG_TOLERANCE_MM` of the task's ``payload_kg`` and
    ``payload_cog_mm`` (a failure: one of them is wrong, and the controller uses its own whenever the
    job's program is not running, e.g. in freedrive); the active TCP against the flange the job uses
    (a note when it differs: the job sets the flange as TCP when it connects).
camera (each of global, local)
    opens within :data:`OPEN_TIMEOUT_S`; delivers :data:`CAPTURES` frames, each within
    :data:`CAPTURE_TIMEOUT_S` or the camera's own ``timeout_s`` and a second (a recorded session: as many
    as it holds, up to that); frame size as the
    calibration file says; at least :data:`MIN_FRAME_RATE_HZ` frames/s or the camera's own
    ``min_frame_rate_hz`` (a note on a simulated camera:
    the time is the renderer's); at most :data:`MAX_CLIPPED_HIGH` of the pixels at the top of the range
    and :data:`MAX_CLIPPED_LOW` at 0; focus: the strongest edges' blur at most :data:`MAX_EDGE_BLUR_PX`
    (above it a note: the camera may look at nothing at its focus distance, as the local camera does
    away from a target); what is in view (a coded target or a calibration board; a note when none,
    a failure for a calibration job, which starts where each camera sees its board).
files
    the task and its trees load; the calibration file loads (a note when the task has none: a
    calibration job writes it); the task table loads, has targets, their image points lie inside the
    calibrated image of the camera they were taught with, and on a simulated cell each code is in the
    scene.
"""

from __future__ import annotations

import sys
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, TextIO

import numpy as np
import structlog

from executive.run.exit_codes import EXIT_BAD_INPUT, EXIT_OK
from executive.run.preflight import check_scene
from executive.trees.prepare import get_task_hooks, prepare
from executive.trees.problems import TreeError, plural
from executive.trees.task import Task, robot_address_problem
from skills.clock import Clock, WallClock
from skills.robot.arm import ArmFault, ArmStatus
from skills.robot.ur_rtde_arm import URRTDEArm, controller_has_inverse_kinematics, parse_polyscope_version
from skills.sim.cell import build_sim_cell
from skills.vision.calibration.board import board_named
from skills.vision import camera_config
from skills.vision.camera_backends import camera_from_config
from skills.vision.image_quality import ImageQuality, image_quality, in_view, time_per_frame_s
from skills.yamlsource import SourceError

log = structlog.get_logger("executive.run.cell_check")

PASS, FAIL, NOTE = "PASS", "FAIL", "NOTE"
CAMERAS = ("global", "local")
ITEM_WIDTH = len("global camera")

#: The speed slider's default floor and ceiling (task parameters speed_slider_min, speed_slider_max).
SPEED_SLIDER_MIN = 0.1
SPEED_SLIDER_MAX = 1.0
#: How far the controller's payload may be from the task's (our choice: about the size of a cable
#: and a screw set; a UR controller's own payload estimation is no finer than this).
PAYLOAD_TOLERANCE_KG = 0.1
PAYLOAD_COG_TOLERANCE_MM = 10.0
#: How far the controller's TCP may be from the flange to count as the flange.
TCP_TOLERANCE_MM = 0.5
TCP_TOLERANCE_DEG = 0.1
#: Frames captured back to back from each camera, and how long each may take.
CAPTURES = 3
CAPTURE_TIMEOUT_S = 2.0
#: A simulated camera's capture is a render (about 0.3 s, several on a loaded machine): not a latency.
SIMULATED_CAPTURE_TIMEOUT_S = 60.0
#: How long opening a camera may take (a GenICam producer enumerates devices, a stream connects).
OPEN_TIMEOUT_S = 10.0
#: The slowest camera that passes unless its entry sets ``min_frame_rate_hz``: the fine servo captures after every move.
MIN_FRAME_RATE_HZ = camera_config.DEFAULT_MIN_FRAME_RATE_HZ
#: The largest share of pixels at the top of the range: saturated dots lose their edge profile; a
#: share this large is glare or overexposure (a frame's dots cover about 0.2 %).
MAX_CLIPPED_HIGH = 0.01
#: The largest share at 0: more than half the frame black is a lens cap, the light off or an
#: exposure far too short.
MAX_CLIPPED_LOW = 0.5
#: The sharpest edges' blur (Gaussian sigma, px) that passes: the simulated global camera reads 0.5 px
#: at 1.5 m, the local camera (focused at 0.3 m) 2.2 px there.
MAX_EDGE_BLUR_PX = 3.0


@dataclass(frozen=True)
class CheckLine:
    """One line of the checklist."""

    status: str
    item: str
    text: str

    def render(self) -> str:
        return f"{self.status}  {self.item:<{ITEM_WIDTH}}  {self.text}"


class Checklist:
    """The lines so far; each is printed as it comes (a check waits on hardware) and logged."""

    def __init__(self, out: TextIO) -> None:
        self.out = out
        self.lines: list[CheckLine] = []

    def add(self, status: str, item: str, text: str, **fields: Any) -> None:
        line = CheckLine(status, item, text)
        self.lines.append(line)
        print(line.render(), file=self.out, flush=True)
        log.info("cell_check", status=status, item=item, text=text, **fields)

    def count(self, status: str) -> int:
        return sum(line.status == status for line in self.lines)


def check_cell(task: Task, robot: str | None = None, seed: int | None = None, out: TextIO | None = None,
               clock: Clock | None = None) -> int:
    """Check the task's cell (see the module docstring); returns the exit code (0 or 2).

    Args:
        task: the loaded task (with any ``--set`` overrides applied).
        robot: ``ur://HOST`` (``--robot``): the robot to check instead of the task's cell's arm.
        seed: the simulated cell's seed (default the task's).
        out: where the checklist goes (default stdout).
        clock: times the captures (default the wall clock).
    """
    out = out or sys.stdout
    clock = clock or WallClock()
    robot = robot or task.cell.robot
    simulated = task.cell.kind == "sim"
    print(f"cell check: {task.name} ({task.path}): {_describe_cell(task, robot)}", file=out, flush=True)
    checklist = Checklist(out)
    files: list[tuple[str, str, str]] = []
    calibration, _ = _load_files(task, files)
    cell = None
    if simulated:
        cell, problem = _sim_cell(task, seed)
        if problem:
            files.append((FAIL, "files", problem))
    if robot is not None:
        _check_robot(checklist, robot, task)
    elif cell is not None:
        checklist.add(PASS, "robot", "reachable: the simulated cell's arm (no controller)")
        _judge_robot(checklist, cell.arm.cell_status(), task)
    else:
        checklist.add(FAIL, "robot", "no arm to check: the simulated cell did not build (see files)")
    for name in CAMERAS:
        if simulated and cell is None:
            checklist.add(FAIL, f"{name} camera", "not checked: the simulated cell did not build (see files)")
            continue
        _check_camera(checklist, name, task, cell, calibration, clock, remote_arm=robot is not None)
    for status, item, text in files:
        checklist.add(status, item, text)
    passed, failed, notes = checklist.count(PASS), checklist.count(FAIL), checklist.count(NOTE)
    counts = f"{passed} passed, {failed} failed, {notes} note{'s' if notes != 1 else ''}"
    if failed:
        print(f"cell check: {counts}: fix what the FAIL lines say, then run run-tree --check-cell {task.path} again", file=out)
        return EXIT_BAD_INPUT
    ready = "the simulated cell is ready" if simulated and robot is None else "the cell is ready"
    print(f"cell check: {counts}: {ready} (run run-tree {task.path})", file=out)
    return EXIT_OK


def _describe_cell(task: Task, robot: str | None) -> str:
    if task.cell.kind == "robot":
        return f"robot cell, arm at {robot}"
    scene = task.cell.scene.name if task.cell.scene is not None else "no scene"
    what = f"simulated cell (scene {scene}, seed {task.cell.seed or 0})"
    return what + (f", arm at {robot}, simulated cameras" if robot is not None else "")


# --- robot ---------------------------------------------------------------------------------------
def _check_robot(checklist: Checklist, robot: str, task: Task) -> None:
    problem = robot_address_problem(robot)
    if problem:
        checklist.add(FAIL, "robot", f"reachable: bad robot address {robot!r}: expected {problem}")
        return
    try:
        arm = URRTDEArm.from_uri(robot, connect=False)
        status = arm.cell_status()
    except (ArmFault, ValueError, OSError) as error:
        checklist.add(FAIL, "robot", f"reachable: no: {error}", robot=robot)
        checklist.add(NOTE, "robot", "the other robot checks need the controller: not checked")
        return
    checklist.add(PASS, "robot", f"reachable: UR controller at {status.address}", robot=robot)
    _judge_robot(checklist, status, task)


def _judge_robot(checklist: Checklist, status: ArmStatus, task: Task) -> None:
    """The robot's lines from its status and what the task expects of it."""
    add = checklist.add
    notes = list(status.notes)

    def note_for(prefix: str) -> str:
        for note in notes:
            if note.startswith(prefix):
                notes.remove(note)
                return note.split(": ", 1)[1]
        return "not reported"

    named = ", ".join(v for v in (status.robot_model, f"serial {status.serial_number}" if status.serial_number else None) if v)
    if status.backend == "simulated":
        add(PASS, "robot", f"controller version: {status.controller_version} (simulated)")
    else:
        version = parse_polyscope_version(status.controller_version) or (0, 0)
        text = f"controller version: PolyScope {status.controller_version}" + (f" ({named})" if named else "")
        if controller_has_inverse_kinematics(version):
            add(PASS, "robot", text, version=status.controller_version)
        else:
            add(NOTE, "robot", text + ": no inverse kinematics for ur-rtde before 5.10 (3.15 on CB3); the job checks "
                                      "reach with the arm model", version=status.controller_version)
    if status.robot_mode == "RUNNING":
        add(PASS, "robot", "robot mode: RUNNING (brakes released)")
    else:
        add(FAIL, "robot", f"robot mode: {status.robot_mode}, expected RUNNING: power the arm on and release the brakes "
                           "(pendant or dashboard)", robot_mode=status.robot_mode)
    if status.powered:
        add(PASS, "robot", "power: on")
    else:
        add(FAIL, "robot", "power: off, expected on: power the arm on (pendant or dashboard)")
    if status.safety_mode in ("NORMAL", "REDUCED"):
        reduced = " (the reduced safety limits apply)" if status.safety_mode == "REDUCED" else ""
        add(PASS, "robot", f"safety mode: {status.safety_mode}{reduced}")
    else:
        add(FAIL, "robot", f"safety mode: {status.safety_mode}, expected NORMAL: inspect the cause, then clear it on the "
                           "pendant", safety_mode=status.safety_mode)
    if status.remote_control is True:
        add(PASS, "robot", "remote control: on")
    elif status.remote_control is False:
        add(FAIL, "robot", "remote control: off (local control), expected on: switch the pendant to remote control "
                           "(in local control the job's program cannot start)")
    elif status.backend == "simulated":
        add(NOTE, "robot", "remote control: not applicable (simulated arm)")
    else:
        add(NOTE, "robot", f"remote control: {note_for('remote control')}")
    program = status.loaded_program or "none loaded"
    running = " (the job stops it and runs its own)" if status.runtime_state == "PLAYING" and status.backend != "simulated" else ""
    add(NOTE, "robot", f"program: {status.runtime_state or 'unknown'}, {program}{running}")
    _judge_speed_slider(checklist, status, task)
    _judge_payload(checklist, status, task, note_for)
    _judge_tcp(checklist, status, note_for)
    for note in notes:
        if status.backend != "simulated":
            add(NOTE, "robot", note)


def _judge_speed_slider(checklist: Checklist, status: ArmStatus, task: Task) -> None:
    low = float(task.parameters.get("speed_slider_min", SPEED_SLIDER_MIN))
    high = float(task.parameters.get("speed_slider_max", SPEED_SLIDER_MAX))
    value = status.speed_slider
    bounds = f"{low:.0%} to {high:.0%}"
    if value is None:
        checklist.add(NOTE, "robot", "speed slider: not reported")
    elif value < low - 1e-9:
        checklist.add(FAIL, "robot", f"speed slider: {value:.0%}, below the task's minimum {low:.0%}: every move takes "
                                     f"{1 / max(value, 1e-3):.0f} x as long; raise it on the pendant (or set speed_slider_min)",
                      speed_slider=value)
    elif value > high + 1e-9:
        checklist.add(FAIL, "robot", f"speed slider: {value:.0%}, above the task's maximum {high:.0%}: lower it on the "
                                     "pendant (or set speed_slider_max)", speed_slider=value)
    else:
        checklist.add(PASS, "robot", f"speed slider: {value:.0%} (task: {bounds})", speed_slider=value)


def _vector(values: Any) -> str:
    return "(" + ", ".join(f"{float(v):.0f}" if abs(float(v) - round(float(v))) < 0.05 else f"{float(v):.1f}" for v in values) + ")"


def _judge_payload(checklist: Checklist, status: ArmStatus, task: Task, note_for: Callable[[str], str]) -> None:
    mass = float(task.parameters.get("payload_kg", 0.0))
    cog = np.asarray(task.parameters.get("payload_cog_mm", (0.0, 0.0, 0.0)), dtype=np.float64)
    expected = f"{mass:.2f} kg at {_vector(cog)} mm"
    if status.backend == "simulated":
        checklist.add(NOTE, "robot", f"payload: the simulated arm has no payload setting (the task sets {expected})")
        return
    if status.payload_kg is None or status.payload_cog_mm is None:
        checklist.add(NOTE, "robot", f"payload: {note_for('payload')} (the task sets {expected})")
        return
    found = f"{status.payload_kg:.2f} kg at {_vector(status.payload_cog_mm)} mm"
    off_mass = abs(status.payload_kg - mass)
    off_cog = float(np.linalg.norm(np.asarray(status.payload_cog_mm) - cog))
    if off_mass <= PAYLOAD_TOLERANCE_KG and off_cog <= PAYLOAD_COG_TOLERANCE_MM:
        checklist.add(PASS, "robot", f"payload: {found}, as the task sets (payload_kg, payload_cog_mm)")
    else:
        checklist.add(FAIL, "robot", f"payload: the controller has {found}, the task {expected} (within {PAYLOAD_TOLERANCE_KG} kg, "
                                     f"{PAYLOAD_COG_TOLERANCE_MM:.0f} mm): one is wrong; correct the installation's payload or "
                                     "the task's payload_kg / payload_cog_mm", payload_kg=status.payload_kg)


def _judge_tcp(checklist: Checklist, status: ArmStatus, note_for: Callable[[str], str]) -> None:
    if status.backend == "simulated":
        checklist.add(PASS, "robot", "TCP: the flange (the simulated arm has no TCP setting), as the job uses")
        return
    if status.tcp_offset_mm is None or status.tcp_rotation_deg is None:
        checklist.add(NOTE, "robot", f"TCP: {note_for('tcp_offset')} (the job uses the flange)")
        return
    offset = float(np.linalg.norm(status.tcp_offset_mm))
    turn = float(np.linalg.norm(status.tcp_rotation_deg))
    if offset <= TCP_TOLERANCE_MM and turn <= TCP_TOLERANCE_DEG:
        checklist.add(PASS, "robot", "TCP: the flange, as the job uses")
    else:
        checklist.add(NOTE, "robot", f"TCP: the controller's is {_vector(status.tcp_offset_mm)} mm, {_vector(status.tcp_rotation_deg)} deg "
                                     "from the flange; the job sets the flange when it connects (jogging in the tool frame "
                                     "uses the controller's)")


# --- cameras -------------------------------------------------------------------------------------
def _bounded(function: Callable[[], Any], timeout_s: float) -> tuple[bool, Any]:
    """Run ``function`` on a daemon thread: (True, value), (False, the exception), or (False, None)
    when it outlasts ``timeout_s`` (a camera call that hangs is left behind, not waited for)."""
    outcome: dict[str, Any] = {}

    def target() -> None:
        try:
            outcome["value"] = function()
        except Exception as error:  # handed to the caller, which reports it as a failed line
            outcome["error"] = error

    thread = threading.Thread(target=target, name="cell-check camera", daemon=True)
    thread.start()
    thread.join(timeout_s)
    if thread.is_alive():
        return False, None
    if "error" in outcome:
        return False, outcome["error"]
    return True, outcome["value"]


def _source(config: Any) -> str:
    if not isinstance(config, dict):
        return repr(config)
    for key in ("device", "files"):
        if key in config:
            return f"{key} {config[key]}"
    return "genicam" if "genicam" in config else str(config)


def _open_camera(checklist: Checklist, item: str, name: str, task: Task, clock: Clock) -> tuple[Any, str] | None:
    config = (task.cell.cameras or {}).get(name)
    if config is None:
        checklist.add(FAIL, item, f"opens: not configured: add cell.cameras.{name} (files: GLOB, device: N or genicam: ...)")
        return None
    source = _source(config)
    config = dict(config) if isinstance(config, dict) else config
    ok, value = _bounded(lambda: camera_from_config(name, config, task.path.parent, clock), OPEN_TIMEOUT_S)
    if ok:
        checklist.add(PASS, item, f"opens: {source}")
        return value, source
    if value is None:
        checklist.add(FAIL, item, f"opens: not within {OPEN_TIMEOUT_S:.1f} s ({source})")
    elif isinstance(value, ImportError):
        checklist.add(FAIL, item, f"opens: {value.name or value} is missing for {source}: pip install 'station-align[genicam]'")
    else:
        checklist.add(FAIL, item, f"opens: no: {value}")
    return None


def _captures_wanted(camera: Any) -> int:
    """:data:`CAPTURES`, or fewer for a recorded session that holds fewer frames (and does not loop)."""
    paths = getattr(camera, "paths", None)
    if paths is not None and not getattr(camera, "loop", False):
        return max(1, min(CAPTURES, len(paths)))
    return CAPTURES


def _check_camera(checklist: Checklist, name: str, task: Task, cell: Any, calibration: Any, clock: Clock,
                  remote_arm: bool = False) -> None:
    item = f"{name} camera"
    simulated = cell is not None
    timeout_s = SIMULATED_CAPTURE_TIMEOUT_S if simulated else CAPTURE_TIMEOUT_S
    if simulated:
        camera, source = cell.cameras[name], "simulated"
        where = "the scene's start pose (not where the controller's arm is)" if remote_arm else "the arm's true pose"
        checklist.add(PASS, item, f"opens: simulated (renders the simulated cell from {where})")
    else:
        opened = _open_camera(checklist, item, name, task, clock)
        if opened is None:
            return
        camera, source = opened
        # A capture may take as long as the camera's own timeout_s (it then fails by itself), and a second
        # more before it counts as hung.
        own = getattr(camera, "timeout_s", None)
        timeout_s = CAPTURE_TIMEOUT_S if own is None else max(CAPTURE_TIMEOUT_S, float(own) + 1.0)
    # A simulated camera's rate is only noted; a real one's entry was checked when the camera opened.
    min_rate = MIN_FRAME_RATE_HZ if simulated else camera_config.min_frame_rate(name, task.cell.cameras[name])
    try:
        frames, ends = [], []
        wanted = _captures_wanted(camera)
        for _ in range(wanted):
            ok, value = _bounded(camera.capture, timeout_s)
            if not ok:
                got = f" after {len(frames)} of {wanted}" if frames else ""
                reason = f"no frame within {timeout_s:.1f} s" if value is None else str(value)
                checklist.add(FAIL, item, f"frames: {reason}{got} ({source})")
                return
            frames.append(value)
            ends.append(clock.now())
        checklist.add(PASS, item, f"frames: {len(frames)} of {wanted} delivered")
        image = frames[-1].image
        _judge_size(checklist, item, name, image, calibration, task)
        _judge_rate(checklist, item, time_per_frame_s(ends), len(frames), simulated, min_rate)
        quality = image_quality(image)
        _judge_exposure(checklist, item, quality)
        _judge_focus(checklist, item, quality)
        _judge_view(checklist, item, name, image, task)
    finally:
        close = getattr(camera, "close", None)
        if close is not None and not simulated:
            close()


def _judge_size(checklist: Checklist, item: str, name: str, image: np.ndarray, calibration: Any, task: Task) -> None:
    height, width = image.shape[:2]
    size = f"{width} x {height} px"
    if calibration is None or name not in getattr(calibration, "cameras", {}):
        checklist.add(NOTE, item, f"frame size: {size} (no calibration to compare with)")
        return
    calibrated = calibration.cameras[name]
    if (width, height) == (calibrated.width, calibrated.height):
        checklist.add(PASS, item, f"frame size: {size}, as calibrated")
    else:
        checklist.add(FAIL, item, f"frame size: {size}, calibrated for {calibrated.width} x {calibrated.height} px "
                                  f"({task.calibration.name}): set the camera's resolution or recalibrate")


def _judge_rate(checklist: Checklist, item: str, per_frame_s: float | None, count: int, simulated: bool,
                min_rate_hz: float = MIN_FRAME_RATE_HZ) -> None:
    if per_frame_s is None:
        checklist.add(NOTE, item, f"frame rate: not measured ({count} frame{'s' if count != 1 else ''})")
        return
    rate = 1.0 / max(per_frame_s, 1e-6)
    text = f"{rate:.1f} frames/s ({per_frame_s * 1000:.0f} ms a frame over {count - 1} captures)"
    if simulated:
        checklist.add(NOTE, item, f"frame rate: simulated, rendering takes {per_frame_s:.2f} s a frame")
    elif rate >= min_rate_hz:
        checklist.add(PASS, item, f"frame rate: {text}", frames_per_s=rate)
    else:
        checklist.add(FAIL, item, f"frame rate: {text}, below {min_rate_hz:g} frame/s: check the exposure time, "
                                  "the trigger and the link's bandwidth", frames_per_s=rate)


def _judge_exposure(checklist: Checklist, item: str, quality: ImageQuality) -> None:
    low, high = quality.clipped_low_share, quality.clipped_high_share
    text = f"exposure: {low:.2%} of pixels at 0, {high:.2%} at {quality.full_scale}"
    if high > MAX_CLIPPED_HIGH:
        checklist.add(FAIL, item, f"{text} (at most {MAX_CLIPPED_HIGH:.0%}): overexposed or glare; shorten the exposure or "
                                  "lower the gain", clipped_high=high)
    elif low > MAX_CLIPPED_LOW:
        checklist.add(FAIL, item, f"{text} (at most {MAX_CLIPPED_LOW:.0%} at 0): underexposed, a lens cap or the light off",
                      clipped_low=low)
    else:
        checklist.add(PASS, item, text, clipped_low=low, clipped_high=high)


def _judge_focus(checklist: Checklist, item: str, quality: ImageQuality) -> None:
    blur = quality.edge_blur_px
    if blur is None:
        checklist.add(NOTE, item, "focus: no edges in view to judge it on")
    elif blur <= MAX_EDGE_BLUR_PX:
        checklist.add(PASS, item, f"focus: edge blur {blur:.1f} px (at most {MAX_EDGE_BLUR_PX:.1f} px)", edge_blur_px=blur)
    else:
        checklist.add(NOTE, item, f"focus: edge blur {blur:.1f} px (above {MAX_EDGE_BLUR_PX:.1f} px): out of focus, or nothing "
                                  "in view at its focus distance", edge_blur_px=blur)


def _judge_view(checklist: Checklist, item: str, name: str, image: np.ndarray, task: Task) -> None:
    calibrating = task.calibration is None  # a calibration job has no calibration file yet
    boards = []
    if calibrating:
        try:
            boards = [board_named(str(task.parameters.get(f"{name}_board", name)))]
        except (KeyError, ValueError) as error:
            checklist.add(FAIL, item, f"in view: no board to look for: {error}")
            return
    seen = in_view(image, boards)
    found = ([f"coded target{'s' if len(seen.codes) > 1 else ''} {', '.join(seen.codes)}"] if seen.codes else []) + \
            [f"board {board}" for board in seen.boards]
    if calibrating and not seen.boards:
        checklist.add(FAIL, item, f"in view: board {boards[0].name} not found: a calibration starts where each camera sees "
                                  "its board; move the arm (or the board)")
    elif found:
        checklist.add(PASS, item, f"in view: {'; '.join(found)}", codes=list(seen.codes))
    else:
        checklist.add(NOTE, item, "in view: no coded target or board (a job's search finds its targets)")


# --- files ---------------------------------------------------------------------------------------
def _load_files(task: Task, files: list[tuple[str, str, str]]) -> tuple[Any, Any]:
    """The calibration and task table (None when absent or unreadable), with their lines."""
    hooks = get_task_hooks()
    try:
        prepared = prepare(task)
        nodes = f"{len(prepared.tree.nodes)} nodes from {len(prepared.tree.files)} tree files"
        problems = check_scene(prepared)
        files.append((PASS, "files", f"task and trees: load ({nodes})"))
    except TreeError as error:
        prepared, problems = None, []
        side = {str(path) for path in (task.calibration, task.task_table) if path is not None}
        own = [p for p in error.problems if p.where.file not in side]
        if own:
            more = f" (and {len(own) - 1} more: run-tree --check {task.path})" if len(own) > 1 else ""
            files.append((FAIL, "files", f"task and trees: {own[0]}{more}"))
        else:
            files.append((PASS, "files", "task and trees: load"))
    calibration = None
    if task.calibration is None:
        files.append((NOTE, "files", "calibration: none (a calibration job writes it)"))
    else:
        try:
            calibration = hooks.load_calibration(task.calibration)
            sizes = ", ".join(f"{n} {c.width} x {c.height} px" for n, c in calibration.cameras.items())
            files.append((PASS, "files", f"calibration: {task.calibration.name} loads ({sizes})"))
        except (TreeError, ValueError, OSError, KeyError) as error:
            files.append((FAIL, "files", f"calibration: {_first_line(error)}"))
    table = None
    if task.task_table is None:
        files.append((NOTE, "files", "task table: none (a teaching job writes it)"))
    else:
        try:
            table = hooks.load_task_table(task.task_table)
        except (TreeError, ValueError, OSError, KeyError) as error:
            files.append((FAIL, "files", f"task table: {_first_line(error)}"))
    if table is not None:
        _judge_table(files, task, table, calibration, problems)
    return calibration, table


def _judge_table(files: list[tuple[str, str, str]], task: Task, table: Any, calibration: Any, scene_problems: list) -> None:
    codes = list(table.codes)
    if not codes:
        files.append((FAIL, "files", f"task table: {task.task_table.name} holds no targets: teach them first"))
        return
    files.append((PASS, "files", f"task table: {task.task_table.name} loads: {plural(len(codes), 'target')} ({', '.join(codes)})"))
    camera = getattr(table, "camera", "local")
    if calibration is not None and camera in calibration.cameras:
        size = calibration.cameras[camera]
        outside = [e.code for e in table.entries
                   if np.any(e.image_points_px < 0) or np.any(e.image_points_px[:, 0] > size.width)
                   or np.any(e.image_points_px[:, 1] > size.height)]
        if outside:
            files.append((FAIL, "files", f"task table: image points of {', '.join(outside)} lie outside the calibrated "
                                         f"{camera} camera's {size.width} x {size.height} px: taught with another camera "
                                         "or resolution; teach again"))
        else:
            files.append((PASS, "files", f"task table: image points inside the {camera} camera's {size.width} x {size.height} px"))
    if task.cell.kind == "sim":
        if scene_problems:
            files.append((FAIL, "files", f"task table: {scene_problems[0].message}: expected {scene_problems[0].expected}"))
        else:
            files.append((PASS, "files", "task table: every code is in the simulated scene"))
    else:
        files.append((NOTE, "files", "task table: codes not checked against the cell (a robot cell has no scene; "
                                     "the cameras' lines say which codes are in view)"))


def _first_line(error: BaseException) -> str:
    if isinstance(error, TreeError) and error.problems:
        return str(error.problems[0])
    return str(error).splitlines()[0] if str(error) else type(error).__name__


def _sim_cell(task: Task, seed: int | None) -> tuple[Any, str]:
    """The simulated cell (its own arm at the scene's start pose), or why it does not build."""
    if task.cell.scene is None:
        return None, "simulated cell: no scene (cell: {kind: sim, scene: FILE})"
    try:
        return build_sim_cell(task.cell.scene, seed if seed is not None else (task.cell.seed or 0)), ""
    except (SourceError, ValueError, OSError, KeyError, ArmFault) as error:  # ArmFault: an unreachable start pose
        return None, f"simulated cell: {_first_line(error)}"
