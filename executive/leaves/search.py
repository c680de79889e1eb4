"""``search_start_poses``: sweep the global camera from the start pose and record, for every task code,
the arm pose from which it was seen best (the start pose T_s of the paper's first stage)."""

from __future__ import annotations

import numpy as np
from py_trees.common import Status

from executive.leaves.common import ACC, SETTLE, SPEED, TRANSIT, MotionLeaf, log, moved_ok
from executive.trees.registry import Param, Write, register
from skills import geometry
from skills.robot.views import grid_views, pan_tilt_views
from skills.vision.frames import CameraFault


@register("search_start_poses")
class SearchStartPoses(MotionLeaf):
    """Find a start pose for every task code with the global camera, in as few views as it can."""

    PARAMS = (
        Param("strategy", str, "pan", "", "pan: turn the camera about its centre, ring by ring (ours); "
              "grid: translate on the paper's fixed grid", choices=("pan", "grid")),
        Param("overlap", float, 0.15, "", "pan: fraction of the field of view neighbouring views share", minimum=0.0, maximum=0.9),
        Param("max_pan_deg", float, 100.0, "deg", "pan: how far to turn left and right", minimum=0.0, maximum=180.0),
        Param("max_tilt_deg", float, 60.0, "deg", "pan: how far to turn up and down", minimum=0.0, maximum=90.0),
        Param("grid_step_mm", float, 500.0, "mm", "grid: step between views (paper: 0.5 m)", minimum=1.0, maximum=5000.0),
        Param("grid_columns", int, 3, "", "grid: views across", minimum=1, maximum=100),
        Param("grid_rows", int, 3, "", "grid: views down", minimum=1, maximum=100),
        Param("stop_when_all_found", bool, True, "", "stop as soon as every task code has been seen"),
        SPEED, ACC, SETTLE, TRANSIT,
    )
    PORTS = (
        Write("start_poses", "start_poses", "code -> flange pose F2B (4x4) from which the global camera saw it"),
        Write("start_trails", "start_trails", "code -> the views passed through from the search's start to its start pose"),
        Write("search", "search", "summary: strategy, views used, views planned, codes seen"),
    )
    BACKENDS = ("arm", "clock", "safety", "vision", "calibration", "task_table")

    def initialise(self) -> None:
        arm, calibration = self.backend("arm"), self.backend("calibration")
        G2F = geometry.invert(calibration.F2P.matrix) @ calibration.G2P.matrix
        start = arm.F2B()
        if self.params["strategy"] == "pan":
            camera = calibration.cameras["global"].camera_model()
            self._views = pan_tilt_views(start, G2F, camera, self.params["overlap"],
                                         np.radians(self.params["max_pan_deg"]), np.radians(self.params["max_tilt_deg"]))
        else:
            self._views = grid_views(start, G2F, self.params["grid_step_mm"], self.params["grid_columns"], self.params["grid_rows"])
        self._wanted = set(self.backend("task_table").codes)
        self._index = 0
        self._used = 0
        self._best: dict[str, tuple[float, np.ndarray, list]] = {}
        self._trail: list[np.ndarray] = []  # reported poses of the views visited so far, in order
        self._seen: list[str] = []
        self._state = "capture"  # the first view is where the arm already is
        self.start_settle()

    def update(self) -> Status:
        if self._state == "returning":
            result = self.poll_move()
            if result is None:
                return Status.RUNNING
            if not moved_ok(result):
                return self.fail(f"return to the search's start view ended {result.status.value}: {result.message}")
            return self._status
        if self._state == "moving":
            result = self.poll_move()
            if result is None:
                return Status.RUNNING
            if not moved_ok(result):
                log.warning("search_view_skipped", path=self.path, view=self._index, reason=result.message or result.status.value)
                return self._next_view()
            self._state = "capture"
            self.start_settle()
        if self._state == "capture":
            if not self.settled():
                return Status.RUNNING
            return self._capture()
        return Status.RUNNING

    def _capture(self) -> Status:
        try:
            observation = self.backend("vision").survey("global")
        except CameraFault as error:
            log.warning("search_capture_failed", path=self.path, view=self._index, reason=str(error))
            return self._next_view()
        self._used += 1
        pose = self.backend("arm").F2B()
        width, height = observation.image_size
        for code, centre in zip(observation.codes, observation.centres_px):
            if code not in self._seen:
                self._seen.append(code)
            # The best start pose sees the target nearest the image centre (least distortion, most margin).
            off_centre = float(np.hypot(centre[0] - width / 2.0, centre[1] - height / 2.0))
            if code in self._wanted and (code not in self._best or off_centre < self._best[code][0]):
                self._best[code] = (off_centre, pose, list(self._trail))
        self._trail.append(pose)
        log.info("search_view", path=self.path, view=self._index, of=len(self._views), codes=list(observation.codes))
        if self.params["stop_when_all_found"] and self._wanted <= set(self._best):
            return self._finish()
        return self._next_view()

    def _next_view(self) -> Status:
        while True:
            self._index += 1
            if self._index >= len(self._views):
                return self._finish()
            reason = self.start_move(self._views[self._index], segmented=True, joint=self.params["transit"] == "joint")
            if reason is None:
                self._state = "moving"
                return Status.RUNNING
            if reason.startswith("arm:") and "unreachable" not in reason:
                return self.fail(reason)
            log.info("search_view_skipped", path=self.path, view=self._index, reason=reason)

    def _finish(self) -> Status:
        start_poses = {code: self._best[code][1] for code in sorted(self._best)}
        missing = sorted(self._wanted - set(start_poses))
        self.write("start_poses", start_poses)
        self.write("start_trails", {code: self._best[code][2] for code in sorted(self._best)})
        self.write("search", {
            "strategy": self.params["strategy"],
            "poses": self._used,
            "views_planned": len(self._views),
            "codes_seen": list(self._seen),
            "missing": missing,
        })
        log.info("search_done", path=self.path, poses=self._used, found=sorted(start_poses), missing=missing)
        if not start_poses:
            return self.fail(f"the global camera saw none of the task codes {sorted(self._wanted)} in {self._used} views")
        self._status = Status.SUCCESS
        if self._index == 0:
            return self._status
        # End where the search began: every start pose is then one view away, never a far turn.
        reason = self.start_route(self._views[0], self._trail[:-1])
        if reason is not None:
            return self.fail(f"return to the search's start view: {reason}")
        self._state = "returning"
        return Status.RUNNING

