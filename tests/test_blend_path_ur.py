"""ur-rtde's moveL(path) through the real ur-rtde client against the controller simulator, on the session's loopback 130 (tests/addresses.py):
the client stops the control script, uploads it again with the path's movel lines in exec_move_path,
and sends the path command; the simulator parses those lines, runs the blended path on the simulated
arm, and takes the next command as before."""

from __future__ import annotations

import functools
import time

import numpy as np
import pytest

from skills.robot.arm import MotionStatus
from skills.robot.ur_rtde_arm import URRTDEArm, transform_to_tcp_pose
from skills.robot.ursim.arms import ur10_sim_arm
from skills.robot.ursim.control_script import parse_move_path
from skills.robot.ursim.process import SimulatorProcess
from skills.robot.ursim.testing import BUSY_MACHINE_COMMAND_TIMEOUT_S, hang_guard, run_bounded

from addresses import loopback

HOST = loopback(130)
SPEED, ACC = 200.0, 1000.0


def shifted(pose: np.ndarray, *offset: float) -> np.ndarray:
    out = pose.copy()
    out[:3, 3] += offset
    return out


def finish(handle, timeout_s: float = 20.0):
    deadline = time.monotonic() + timeout_s
    while not handle.done():
        if time.monotonic() > deadline:
            pytest.fail("the move did not finish")
        time.sleep(0.005)
    return handle.result()


class TestParse:
    def test_the_injected_lines_are_read_as_uploaded(self):
        """The lines as ur-rtde 1.6.5's Path::toScriptCode writes them (6 significant digits)."""
        text = ("def rtde_control():\n    def exec_move_path():\n        textmsg(\"exec_move_path\")\n"
                "        # inject move path\n\tsignal_async_progress(0)\n"
                "\tmovel(p[-0.440073,-0.164014,0.614144,2.22065,2.22064,-1.28327e-16],a=1.2,v=0.25,r=0.02)\n"
                "\tsignal_async_progress(1)\n\tmovel(p[-0.440073,-0.114014,0.614144,2.22065,2.22064,0],a=1.2,v=0.25,r=0)\n"
                "    end\n    def other():\n        movel(p[0,0,0,0,0,0],a=1,v=1,r=0)\n    end\nend\n")
        entries, unsupported = parse_move_path(text)
        assert [e.blend for e in entries] == [0.02, 0.0]
        assert entries[0].pose == pytest.approx([-0.440073, -0.164014, 0.614144, 2.22065, 2.22064, -1.28327e-16])
        assert (entries[1].acc, entries[1].speed) == (1.2, 0.25)
        assert unsupported == []

    def test_a_joint_path_is_reported_not_run(self):
        entries, unsupported = parse_move_path("    def exec_move_path():\n\tmovej([0,1,2,3,4,5],a=1,v=1,r=0)\n    end\n")
        assert entries == [] and unsupported == ["movej([0,1,2,3,4,5],a=1,v=1,r=0)"]


@pytest.fixture(scope="module")
def sim():
    pytest.importorskip("rtde_control")
    with SimulatorProcess(HOST, functools.partial(ur10_sim_arm, seed=7), speedup=4.0) as process:
        yield process


@pytest.fixture(scope="module")
def arm(sim):
    backend = run_bounded(lambda: URRTDEArm(HOST, command_timeout_s=BUSY_MACHINE_COMMAND_TIMEOUT_S), 15.0, "URRTDEArm()")
    yield backend
    run_bounded(backend.close, 10.0, "close()")


@pytest.fixture(autouse=True)
def _hang_guard():
    with hang_guard(60.0):
        yield


class TestThroughTheClient:
    def test_a_blended_path_runs_and_the_next_move_follows(self, arm, sim):
        start = arm.F2B()
        poses = [shifted(start, 0.0, 120.0, 0.0), shifted(start, 120.0, 120.0, 0.0)]
        moves = sim.call("moves_started")
        handle = run_bounded(lambda: arm.move_path(poses, SPEED, ACC, 30.0), 20.0, "move_path")
        result = finish(handle)
        assert result.status is MotionStatus.REACHED
        assert np.linalg.norm(result.F2B_reported[:3, 3] - poses[-1][:3, 3]) < 0.5
        assert sim.call("moves_started") == moves + 1  # one motion for the whole path
        uploaded = sim.call("uploaded_path")
        assert [r for _, _, _, r in uploaded] == pytest.approx([0.03, 0.0])
        for (pose, acc, speed, _), target in zip(uploaded, poses):
            assert pose == pytest.approx(transform_to_tcp_pose(target), rel=1e-5, abs=1e-6)  # 6 significant digits
            assert (speed, acc) == pytest.approx((SPEED / 1000.0, ACC / 1000.0))
        # The client uploaded its control script again: plain moves go on.
        back = finish(run_bounded(lambda: arm.move_linear(start, SPEED, ACC), 10.0, "move_linear"))
        assert back.status is MotionStatus.REACHED

    def test_the_arm_cut_the_corner(self, arm, sim):
        """Where the controller's stream says the flange passed: within r of the corner, not through it."""
        start = arm.F2B()
        corner = shifted(start, 0.0, 120.0, 0.0)
        handle = run_bounded(lambda: arm.move_path([corner, shifted(start, 120.0, 120.0, 0.0)], SPEED, ACC, 30.0), 20.0,
                             "move_path")
        closest, seen = np.inf, []
        while not handle.done():
            seen.append(arm.F2B()[:3, 3])  # the controller's stream, as a leaf reads it
            closest = min(closest, float(np.linalg.norm(seen[-1] - corner[:3, 3])))
            time.sleep(0.002)
        assert finish(handle).status is MotionStatus.REACHED
        assert 3.0 < closest < 30.0
        run_bounded(lambda: finish(arm.move_linear(start, SPEED, ACC)), 20.0, "back")
