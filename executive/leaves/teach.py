"""Teaching the task table (paper Table 1) as a tree: ``teach_target`` per target, then
``write_task_table``. The target is held pre-aligned on the tool by a fixture backend (in simulation
the cell places it in the true aligned relation to the pin); the local camera measures it."""

from __future__ import annotations

from datetime import datetime, timezone
from pathlib import Path

from py_trees.common import Status

from executive.leaves.common import log
from executive.trees.registry import Leaf, Param, Read, Write, register
from skills.vision.frames import CameraFault
from skills.vision.task_table import TaskTable, save_task_table
from skills.vision.teaching import entry_from_observations


@register("teach_target")
class TeachTarget(Leaf):
    """Capture the held target with the local camera over several frames; store its task entry."""

    PARAMS = (
        Param("code", str, description="the target's code"),
        Param("frames", int, 5, "", "frames averaged (pixel noise shrinks with their square root)", minimum=1, maximum=1000),
        Param("settle_s", float, 0.2, "s", "wait after the target is mounted", minimum=0.0, maximum=60.0),
    )
    PORTS = (Write("taught", "taught", "code -> task entry, for write_task_table"),)
    BACKENDS = ("vision", "fixture", "clock")

    def initialise(self) -> None:
        self.backend("fixture").hold(self.params["code"])
        self._ready_at = self.backend("clock").now() + self.params["settle_s"]
        self._observations = []

    def update(self) -> Status:
        if self.backend("clock").now() < self._ready_at - 1e-9:
            return Status.RUNNING
        code, fixture = self.params["code"], self.backend("fixture")
        dots = fixture.measured_dots(code)
        try:
            self._observations.append(self.backend("vision").locate("local", code, dots, fixture.dot_diameter_mm(code)))
        except CameraFault as error:
            self.feedback_message = f"local camera: {error}"
            return Status.FAILURE
        if len(self._observations) < self.params["frames"]:
            return Status.RUNNING
        try:
            entry = entry_from_observations(code, dots, self._observations, fixture.dot_diameter_mm(code))
        except ValueError as error:
            self.feedback_message = str(error)
            log.warning("teach_failed", path=self.path, reason=str(error))
            return Status.FAILURE
        taught = dict(self.read("taught", {}))
        taught[code] = entry
        self.write("taught", taught)
        seen = sum(o.found for o in self._observations)
        log.info("taught", path=self.path, code=code, frames=seen, t_mm=[round(float(v), 3) for v in entry.M2P_expected[:3, 3]])
        return Status.SUCCESS

    def terminate(self, new_status: Status) -> None:
        self.backend("fixture").release() if self.backends else None


@register("write_task_table")
class WriteTaskTable(Leaf):
    """Write every taught entry, in teaching order, to the task-table file."""

    PARAMS = (Param("output", str, description="the task-table file, relative to the task file", output=True),)
    PORTS = (Read("taught", "taught", "code -> task entry"),)
    BACKENDS = ("task",)

    def update(self) -> Status:
        taught = self.read("taught")
        task = self.backend("task")
        path = (Path(task.path).parent / self.params["output"]).resolve()
        seed = self.backends.get("seed")
        table = TaskTable(tuple(taught.values()), "local", datetime.now(timezone.utc).date().isoformat(), seed,
                          f"taught by run-tree {Path(task.path).name}")
        save_task_table(path, table)
        log.info("task_table_written", path=self.path, file=str(path), targets=list(taught))
        self.feedback_message = f"wrote {path}"
        return Status.SUCCESS
