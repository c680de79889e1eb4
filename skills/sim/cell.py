"""The simulated cell: the arm, the two-camera rig and the world, on one simulated clock.

A scene with ``calibration_boards`` also shows the two fixed calibration boards (each plate hiding
what lies behind it), for calibrating the rig as a tree.

Cameras render real pixels from the TRUE pose of the arm (the controller only knows its nominal
model), so every error of an uncalibrated arm reaches the vision as it would on a real cell.
Ground truth (`true_pin_error`) is for evaluation and reports only; nothing in the control path
reads it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from skills import geometry
from skills.clock import SimClock
from skills.robot.sim_arm import SimArm
from skills.robot.ur_kinematics import DHParameters, inverse
from skills.sim.boards import CalibrationScene
from skills.sim.render import Disc, RenderSettings, render, target_discs
from skills.sim.rig import Rig, default_rig
from skills.sim.scene import load_scene
from skills.sim.world import PinError, World, pin_error
from skills.vision.frames import CameraFault, Frame

# A usual UR working configuration (shoulder left, elbow up, wrist down), to pick IK branches.
ELBOW_UP_SEED = np.radians([0.0, -100.0, 100.0, -90.0, -90.0, 0.0])


@dataclass
class CameraFaults:
    """Faults a test can switch on for one camera (see `SimCamera`)."""

    lose_target_frames: int = 0          # next N frames without the station targets (occluded/lost)
    timeout_frames: int = 0              # next N captures raise CameraFault (no frame)
    extra_target_frames: int = 0         # next N frames show a second, wrong target near the first
    hidden_codes: set[str] = field(default_factory=set)   # codes never rendered (a station that cannot be found)


class SimCamera:
    """A camera backend that renders the cell from the arm's true pose."""

    def __init__(self, name: str, cell: "SimCell") -> None:
        self.name = name
        self._cell = cell
        self.faults = CameraFaults()
        self.frames_captured = 0

    @property
    def model(self):
        return self._cell.rig.global_camera if self.name == "global" else self._cell.rig.local_camera

    def C2F(self) -> np.ndarray:
        rig = self._cell.rig
        return rig.G2F if self.name == "global" else rig.P2F

    def capture(self) -> Frame:
        faults = self.faults
        if faults.timeout_frames > 0:
            faults.timeout_frames -= 1
            msg = f"{self.name} camera: no frame within the timeout"
            raise CameraFault(msg)
        discs = self._cell.discs(exclude_codes=faults.hidden_codes, without_stations=faults.lose_target_frames > 0)
        if faults.lose_target_frames > 0:
            faults.lose_target_frames -= 1
        if faults.extra_target_frames > 0:
            faults.extra_target_frames -= 1
            discs = discs + self._cell.wrong_target_discs()
        C2B = self._cell.pose_source.true_F2B() @ self.C2F()
        if self._cell.calibration_scene is not None and self._cell.held_code is None:
            discs = discs + self._cell.calibration_scene.discs_seen_from(C2B)
        W2C = geometry.invert(C2B)
        image = render(self.model, W2C, discs, self._cell.frame_rng(), self._cell.settings[self.name], panels=self._cell.panels())
        self.frames_captured += 1
        return Frame(image, self.name, self._cell.clock.now(), Frame.digest_of(image))


class SimCell:
    """Arm, rig, world and clock of a simulated cell, with camera backends that render pixels."""

    def __init__(self, world: World, rig: Rig, arm: SimArm, clock: SimClock, seed: int, settings: dict[str, RenderSettings] | None = None,
                 pose_source=None):
        self.world = world
        self.rig = rig
        self.arm = arm
        # Where the cameras render from: the arm's true pose (a SimArm), or a remote simulator's.
        self.pose_source = pose_source or arm
        self.clock = clock
        self.seed = seed
        self.settings = settings or {"global": RenderSettings(), "local": RenderSettings()}
        self._frame_count = 0
        self._station_discs = {s.code: target_discs(s.target, s.M2B) for s in world.stations}
        self._decoy_discs = [(d.target.code, target_discs(d.target, d.M2B)) for d in world.decoys]
        self._blob_discs = [Disc(b.centre_B, b.normal_B, b.radius_mm, b.radiance) for b in world.blobs]
        self.cameras = {"global": SimCamera("global", self), "local": SimCamera("local", self)}
        # Calibration boards stand where the scene says, in front of the TRUE cameras at its nominal pose.
        boards = getattr(world, "calibration_boards", None)
        self.calibration_scene: CalibrationScene | None = boards.scene(rig) if boards is not None else None

    def frame_rng(self) -> np.random.Generator:
        """A generator per frame, from the cell seed and the frame count: same seed, same frames."""
        self._frame_count += 1
        return np.random.default_rng((self.seed, self._frame_count))

    def hold_on_tool(self, code: str | None) -> None:
        """Teaching: hold a station's target pre-aligned on the tool (``None`` puts it back).

        While held, the target rides on the pin in its aligned relation (M2T = M2H) and the
        stations are out of sight, as on the bench where the task table is taught.
        """
        if code is not None:
            self.world.station(code)
        self.held_code = code

    held_code: str | None = None

    def discs(self, exclude_codes=frozenset(), without_stations: bool = False) -> list[Disc]:
        if self.held_code is not None:
            station = self.world.station(self.held_code)
            return target_discs(station.target, self.true_T2B() @ station.M2H)
        out = list(self._blob_discs)
        for code, discs in self._station_discs.items():
            if code not in exclude_codes and not without_stations:
                out += discs
        for code, discs in self._decoy_discs:
            if code not in exclude_codes:
                out += discs
        return out

    def panels(self) -> tuple:
        """The scenery (plates, surfaces, occluders) in view; none while a target is held for teaching."""
        return () if self.held_code is not None else tuple(getattr(self.world, "panels", ()))

    def wrong_target_discs(self) -> list[Disc]:
        """A second target with a code no station or decoy uses, 60 mm beside each station target (fault injection)."""
        from skills.vision.targets import CodedTarget, all_codes

        used = {t.target.code for t in self.world.placed_targets()}
        stranger = next(code for code in all_codes() if code not in used)
        out = []
        for station in self.world.stations:
            shifted = station.M2B @ geometry.from_rotvec((0, 0, 0.3), (60.0, 0.0, 0.0))
            out += target_discs(CodedTarget.nominal(stranger), shifted)
        return out

    def true_T2B(self) -> np.ndarray:
        return self.pose_source.true_F2B() @ self.rig.T2F

    def true_pin_error(self, code: str) -> PinError:
        """The true pin-to-hole error at a station now (evaluation only)."""
        return pin_error(self.true_T2B(), self.world.station(code), self.rig.pin_diameter_mm)

    def truth_M2P_expected(self, code: str) -> np.ndarray:
        """The ideal expected pose of a station's target in the local camera, pin in the hole."""
        station = self.world.station(code)
        return self.rig.F2P @ self.rig.T2F @ station.M2H


class RemoteArmTruth:
    """The cameras' view of an arm simulated elsewhere (the UR controller simulator publishes its true
    flange pose), so the simulated world renders from where that arm really is."""

    def __init__(self, arm) -> None:
        self._arm = arm

    def true_F2B(self) -> np.ndarray:
        return self._arm.simulated_true_F2B()


def build_sim_cell(scene_path: str | Path, seed: int, rig: Rig | None = None, q_start=None, arm=None, clock=None) -> SimCell:
    """A simulated cell from a scene file; the arm starts at the scene's start pose.

    ``arm`` and ``clock`` replace the simulated arm and clock: a ur-rtde backend talking to the
    controller simulator, whose published true pose the cameras render from.
    """
    world = load_scene(scene_path)
    rig = rig or default_rig()
    if arm is not None:
        return SimCell(world, rig, arm, clock, seed, pose_source=RemoteArmTruth(arm))
    rng = np.random.default_rng(seed)
    clock = SimClock()
    if q_start is None:
        q_start = inverse(DHParameters.ur10(), world.start_F2B, ELBOW_UP_SEED, name="scene start_pose")
    arm = SimArm(clock, rng, q_start)
    return SimCell(world, rig, arm, clock, seed)
