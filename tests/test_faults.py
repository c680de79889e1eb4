"""Fault injection: the YAML format and its errors, triggers at a tick or a node's start, the wrappers
that bend any backend's answers, and the switches of the simulated cell."""

from __future__ import annotations

import dataclasses
import math
from types import SimpleNamespace

import numpy as np
import pytest
from py_trees.common import Status

from executive.faults import (
    Fault,
    FaultPlan,
    FaultyArm,
    FaultyVision,
    SimTarget,
    arm_disconnects,
    arm_protective_stop,
    arm_robot_fault,
    arm_stops_short,
    at_tick,
    camera_hides_code,
    camera_loses_target,
    camera_second_target,
    camera_timeout,
    camera_wrong_target,
    load_faults,
    loads_faults,
    path_pattern,
    when_running,
)
from executive.trees.problems import TreeError
from executive.testing import Harness, TestClock, ToyArm, ToyVision, toy_backends, toy_registry
from skills.robot.arm import ArmFault, MotionStatus
from skills.sim.cell import CameraFaults
from skills.vision.frames import CameraFault

LOOKS = """
format: tree/1
root:
  sequence: job
  children:
    - toy_look: first
      params: {code: A}
    - toy_move: out
      params: {to_mm: [0, 0, 100], speed_mm_s: 100}
    - toy_look: second
      params: {code: A}
"""


def translation(z: float) -> np.ndarray:
    pose = np.eye(4)
    pose[2, 3] = z
    return pose


def harness(plan: FaultPlan, text: str = LOOKS) -> Harness:
    return Harness.from_tree(text, registry=toy_registry(), backends=toy_backends(), tick_period_s=0.125, faults=plan)


class TestYaml:
    def test_a_faults_file(self, tmp_path):
        """Every kind of fault and trigger reads from YAML into the same Faults the Python API builds."""
        path = tmp_path / "faults.yaml"
        path.write_text("""
format: faults/1
faults:
  - when: {running: "*/station[020812]/*/fine_servo"}
    local_camera: {lose_target: 3}
  - when: {running: "*/coarse", occurrence: 2}
    global_camera: {timeout: 2}
  - when: {tick: 40}
    global_camera: {wrong_target: 1}
  - global_camera: second_target
  - global_camera: {hide_code: "031012"}
  - arm: {stop_short: 0.4}
  - when: {tick: 9}
    arm: protective_stop
  - arm: disconnect
""")
        plan = load_faults(path)
        assert plan.source == path
        assert plan.faults == [
            camera_loses_target("local", 3, when_running("*/station[020812]/*/fine_servo")),
            camera_timeout("global", 2, when_running("*/coarse", 2)),
            camera_wrong_target("global", 1, at_tick(40)),
            camera_second_target("global"),
            camera_hides_code("global", "031012"),
            arm_stops_short(0.4),
            arm_protective_stop(at_tick(9)),
            arm_disconnects(),
        ]
        assert plan.describe()[0] == ("local camera loses the target for 3 frames when */station[020812]/*/fine_servo "
                                      "becomes RUNNING")

    def test_every_problem_with_its_line(self):
        """Unknown effects, bad triggers and values are all reported, each at file:line:column."""
        text = """format: faults/1
faults:
  - local_camera: {lose_targt: 3}
  - when: {tick: 0}
    arm: disconnect
  - when: {tick: 3, running: job}
    arm: protective_stop
  - arm: {stop_short: 1.5}
  - camera: local
"""
        with pytest.raises(TreeError) as caught:
            loads_faults(text, "f.yaml")
        problems = [str(p) for p in caught.value.problems]
        assert problems == [
            "f.yaml:3:19: unknown local_camera fault: expected one of lose_target, timeout, wrong_target, "
            "second_target, hide_code, found 'lose_targt' (did you mean 'lose_target'?)",
            "f.yaml:4:18: bad tick: expected an integer in [1, 1000000000], found 0 (integer)",
            "f.yaml:6:11: bad 'when': expected exactly one of tick: N or running: PATH-GLOB, found running, tick",
            "f.yaml:8:10: bad stop_short: expected a fraction of the path in [0, 1), found 1.5 (number)",
            "f.yaml:9:5: bad fault: expected exactly one of global_camera, local_camera, arm, found none",
            "f.yaml:9:13: unknown key in a fault: expected when, global_camera, local_camera, arm, found 'camera' "
            "(did you mean 'local_camera'?)",
        ]

    def test_every_kind_of_bad_trigger_and_value(self):
        """Each rule of the triggers and values, with its message, at the line and column of the value."""
        text = """format: faults/1
faults:
  - when: 5
    arm: disconnect
  - when: {tick: 3, occurence: 2}
    arm: disconnect
  - when: {tick: 2, occurrence: 2}
    arm: stall
  - when: {running: ""}
    arm: stall
  - when: {running: "*/coarse", occurrence: 0}
    arm: stall
  - when: {}
    arm: stall
  - 7
  - {arm: disconnect, local_camera: timeout}
  - arm: [stall, disconnect]
  - arm: {protective_stop: 2}
  - arm: {stop_short: true}
  - global_camera: {hide_code: ""}
  - local_camera: {timeout: 0}
  - local_camera: {lose_target: 2.5}
  - arm: explode
doc: the same file, with a doc
extra: 1
"""
        with pytest.raises(TreeError) as caught:
            loads_faults(text, "f.yaml")
        assert [str(p) for p in caught.value.problems] == [
            "f.yaml:3:11: bad 'when': expected {tick: N} or {running: PATH-GLOB}, found 5 (integer)",
            "f.yaml:5:32: unknown key in 'when': expected tick, running or occurrence, found 'occurence' (did you mean 'occurrence'?)",
            "f.yaml:7:33: occurrence goes with running: expected running: PATH-GLOB, found tick",
            "f.yaml:9:21: bad running: expected a node path or glob, found '' (string)",
            "f.yaml:11:45: bad occurrence: expected an integer in [1, 1000000000], found 0 (integer)",
            "f.yaml:13:11: bad 'when': expected exactly one of tick: N or running: PATH-GLOB, found neither",
            "f.yaml:15:5: bad fault: expected a mapping with when and one of global_camera, local_camera, arm, found 7 (integer)",
            "f.yaml:16:5: bad fault: expected exactly one of global_camera, local_camera, arm, found local_camera, arm",
            "f.yaml:17:10: bad arm fault: expected one of stop_short, protective_stop, disconnect, emergency_stop, drop_stream, "
            "stall, controller_restart, found ['stall', 'disconnect'] (list)",
            "f.yaml:18:10: protective_stop takes no value: expected arm: protective_stop, found 2 (integer)",
            "f.yaml:19:10: bad stop_short: expected a fraction of the path in [0, 1), found True (boolean)",
            "f.yaml:20:20: bad hide_code: expected a target code such as \"031012\" (quoted), found '' (string)",
            "f.yaml:21:19: bad timeout: expected a number of frames in [1, 1000000000], found 0 (integer)",
            "f.yaml:22:19: bad lose_target: expected a number of frames in [1, 1000000000], found 2.5 (number)",
            "f.yaml:23:10: unknown arm fault: expected one of stop_short, protective_stop, disconnect, emergency_stop, drop_stream, "
            "stall, controller_restart, found 'explode'",
            "f.yaml:25:8: unknown key in a faults file: expected format, doc, faults, found 'extra'",
        ]

    def test_a_file_that_is_not_a_faults_file(self):
        """Another format is refused with what was expected."""
        with pytest.raises(TreeError, match="unknown faults format: expected format: faults/1"):
            loads_faults("format: tree/1\nfaults: []\n", "x.yaml")

    def test_bad_python_faults(self):
        """The Python constructors check their arguments."""
        with pytest.raises(ValueError, match="expected camera 'global' or 'local'"):
            camera_timeout("side")
        for tick in (0, 2.5, True):
            with pytest.raises(ValueError, match="expected a tick number >= 1"):
                at_tick(tick)
        with pytest.raises(ValueError, match="unknown fault 'explode'"):
            Fault("explode")


class TestTriggers:
    def test_a_fault_at_a_node_start_is_seen_by_its_first_capture(self):
        """Losing the target when `second` starts makes that very look fail; `first` saw it."""
        h = harness(FaultPlan([camera_loses_target("local", 1, when_running("job/second"))]))
        assert h.run() == Status.FAILURE
        assert (h.status("job/first"), h.status("job/second")) == (Status.SUCCESS, Status.FAILURE)
        assert h.node("job/second").feedback_message == "A not found"
        assert [(tick, f.effect) for tick, f in h.faults.fired] == [(9, "lose_target")]

    def test_a_fault_at_a_tick(self):
        """A camera timeout before tick 1 makes the first capture raise; the look reports it."""
        h = harness(FaultPlan([camera_timeout("local", 1, at_tick(1))]))
        assert h.tick() == Status.FAILURE
        assert "no frame within the timeout (injected)" in h.node("job/first").feedback_message
        assert h.calls("vision.locate")[0]["e"]["type"] == "skills.vision.frames:CameraFault"

    def test_the_nth_start(self):
        """occurrence=3 fires at the third start among the nodes the glob matches (first, out, second)."""
        h = harness(FaultPlan([camera_loses_target("local", 1, when_running("job/*", occurrence=3))]))
        h.run()
        assert (h.status("job/first"), h.status("job/second")) == (Status.SUCCESS, Status.FAILURE)

    def test_a_pattern_that_matches_no_node(self):
        """A trigger on a node that is not in the tree is refused with the closest path."""
        with pytest.raises(ValueError, match=r"no node path matches 'job/secnd'; did you mean 'job/second'\?"):
            harness(FaultPlan([camera_timeout("local", 1, when_running("job/secnd"))]))

    def test_brackets_in_paths_are_literal(self):
        """Only * is special in a node glob: station[020812] matches itself."""
        pattern = path_pattern("*/station[020812]/*/fine_servo")
        assert pattern.fullmatch("job/station[020812]/a/b/fine_servo")
        assert not pattern.fullmatch("job/station0/a/fine_servo")

    def test_fired_faults_are_noted_in_the_journal(self):
        """The tick where a fault fired carries a note saying which."""
        h = harness(FaultPlan([camera_timeout("local", 1, at_tick(1))]))
        h.tick()
        assert h.recording.writer.records[1]["tick"] == 1
        assert h.recording.writer.records[1]["notes"] == ["fault: local camera gives no frame (timeout) for 1 "
                                                          "capture at tick 1"]


class TestFaultyVision:
    @pytest.fixture
    def vision(self):
        clock = TestClock()
        arm = ToyArm(clock)
        return FaultyVision(ToyVision(arm, {"A": translation(500.0), "B": translation(800.0)}, clock=clock))

    def test_effects_last_their_frames(self, vision):
        """Each effect bends as many captures as it has frames, then the camera is itself again."""
        vision.pending["local"] += [["lose_target", 2], ["timeout", 1], ["wrong_target", 1], ["second_target", 1]]
        assert [vision.locate("local", "A").found for _ in range(2)] == [False, False]
        with pytest.raises(CameraFault, match="injected"):
            vision.locate("local", "A")
        wrong = vision.locate("local", "A")
        assert not wrong.found and wrong.others == ("B", "040911")
        second = vision.locate("local", "A")
        assert not second.found and second.others == ("B", "A")
        assert vision.locate("local", "A").found
        assert vision.locate("global", "A").found

    def test_a_lost_target_has_no_pose_nor_points(self, vision):
        """What a lost target carries: no pose, points, uncertainties or centre; NaN residual; no candidates."""
        vision.pending["local"].append(["lose_target", 1])
        lost = vision.locate("local", "A")
        assert not lost.found
        for name in ("M2C", "points_px", "translation_sigma_mm", "rotation_sigma_rad", "centre_px"):
            if hasattr(lost, name):
                assert getattr(lost, name) is None, name
        assert sum(hasattr(lost, name) for name in ("M2C", "points_px", "translation_sigma_mm", "rotation_sigma_rad")) == 4
        assert np.isnan(lost.reprojection_rms_px) and tuple(getattr(lost, "candidates", ())) == ()

    def test_survey_and_hidden_codes(self, vision):
        """A hidden code is never surveyed or located; a wrong target replaces what was in view."""
        vision.hidden["global"].add("B")
        assert vision.survey("global").codes == ("A",)
        assert not vision.locate("global", "B").found
        vision.pending["global"].append(["wrong_target", 1])
        assert vision.survey("global").codes == ("040911",)
        vision.pending["global"].append(["lose_target", 1])
        assert vision.survey("global").codes == ()


class TestFaultyArm:
    @pytest.fixture
    def arm(self):
        clock = TestClock()
        return clock, FaultyArm(ToyArm(clock))

    def test_stop_short(self, arm):
        """The next move ends STOPPED_SHORT part of the way; the one after is whole again."""
        clock, faulty = arm
        faulty.inject(arm_stops_short(0.25))
        handle = faulty.move_linear(translation(100.0), 100.0, 500.0)
        clock.advance(2.0)
        result = handle.result() if handle.done() else None
        assert result.status == MotionStatus.STOPPED_SHORT and "25%" in result.message
        assert result.F2B_reported[2, 3] == pytest.approx(25.0)
        again = faulty.move_linear(translation(0.0), 100.0, 500.0)
        clock.advance(2.0)
        assert again.done() and again.result().status == MotionStatus.REACHED

    def test_protective_stop_and_disconnect(self, arm):
        """A protective stop ends the move with FAULT and refuses moves; a disconnection refuses everything."""
        clock, faulty = arm
        handle = faulty.move_linear(translation(100.0), 100.0, 500.0)
        clock.advance(0.5)
        faulty.inject(arm_protective_stop())
        assert handle.done() and handle.result().status == MotionStatus.FAULT
        with pytest.raises(ArmFault, match="no motion until reset"):
            faulty.move_linear(translation(0.0), 100.0, 500.0)
        faulty.F2B()  # still readable
        faulty.inject(arm_disconnects())
        with pytest.raises(ArmFault, match="connection to the controller lost"):
            faulty.F2B()
        faulty.reset()
        assert faulty.F2B()[2, 3] == pytest.approx(50.0)

    @pytest.mark.parametrize(("kind", "refuses_reads", "message"), [
        ("emergency_stop", False, "emergency stop"), ("stall", False, "did not finish in time"),
        ("drop_stream", True, "RTDE stream dropped"), ("controller_restart", True, "controller restarted")])
    def test_other_robot_faults(self, arm, kind, refuses_reads, message):
        """E-stop and a stalled move refuse motion; a dropped stream and a controller restart refuse every call."""
        clock, faulty = arm
        handle = faulty.move_linear(translation(100.0), 100.0, 500.0)
        clock.advance(0.5)
        faulty.inject(arm_robot_fault(kind))
        assert handle.done() and handle.result().status == MotionStatus.FAULT
        assert message in handle.result().message
        with pytest.raises(ArmFault, match=message):
            faulty.move_linear(translation(0.0), 100.0, 500.0)
        if refuses_reads:
            with pytest.raises(ArmFault, match=message):
                faulty.F2B()
        else:
            faulty.F2B()
        faulty.reset()
        faulty.move_linear(translation(0.0), 100.0, 500.0)

    def test_robot_faults_from_yaml(self):
        """Each robot fault kind is a faults/1 arm effect without a value."""
        plan = loads_faults("format: faults/1\nfaults:\n" + "".join(
            f"  - {{when: {{tick: 5}}, arm: {kind}}}\n" for kind in ("emergency_stop", "drop_stream", "stall", "controller_restart")))
        assert [f.effect for f in plan.faults] == ["emergency_stop", "drop_stream", "stall", "controller_restart"]
        assert "emergency stop is pressed at tick 5" in plan.describe()[0]
        with pytest.raises(ValueError, match=r"^arm_robot_fault: expected one of protective_stop, emergency_stop, stall, "
                                             r"disconnect, drop_stream, controller_restart, found 'meltdown'$"):
            arm_robot_fault("meltdown")


class _JointToyArm(ToyArm):
    """ToyArm with joint moves (made as its straight line), noting the approach each call was given."""

    def __init__(self, clock):
        super().__init__(clock)
        self.approaches = []

    def plan_joint_move(self, F2B_target, then=()):
        self.approaches.append(("plan", len(then)))
        return np.stack([self.F2B(), np.asarray(F2B_target, float)])

    def move_joint(self, F2B_target, speed_mm_s, acc_mm_s2, then=()):
        self.approaches.append(("move", len(then)))
        self.rates = (speed_mm_s, acc_mm_s2)
        return self.move_linear(F2B_target, speed_mm_s, acc_mm_s2)


class TestFaultyArmBlendedPath:
    """FaultyArm.move_path: the wrapped arm's blended path, with the faults acting on it as on any move."""

    @pytest.fixture
    def arm(self):
        from skills.clock import SimClock
        from skills.robot.ursim.arms import ur10_sim_arm

        clock = SimClock()
        return clock, FaultyArm(ur10_sim_arm(clock, seed=3))

    @staticmethod
    def corner(faulty) -> list:
        """80 mm along the flange's x, then 80 mm along its y."""
        start, first, second = faulty.F2B(), np.eye(4), np.eye(4)
        first[0, 3] = second[0, 3] = second[1, 3] = 80.0
        return [start @ first, start @ second]

    @staticmethod
    def finish(clock, handle, limit_s: float = 20.0):
        while not handle.done() and limit_s > 0:
            clock.advance(0.02)
            limit_s -= 0.02
        return handle.result()

    def test_the_path_is_the_wrapped_arms_to_its_last_pose(self, arm):
        clock, faulty = arm
        poses = self.corner(faulty)
        result = self.finish(clock, faulty.move_path(poses, 100.0, 500.0, 20.0))
        assert result.status == MotionStatus.REACHED
        np.testing.assert_allclose(faulty.F2B()[:3, 3], poses[-1][:3, 3], atol=0.5)

    def test_a_pending_stop_short_refuses_the_path_and_moves_nothing(self, arm):
        """The caller then moves segment by segment, and the stop-short acts on the first segment."""
        from skills.robot.arm import UnreachablePose

        clock, faulty = arm
        before = faulty.F2B()
        faulty.inject(arm_stops_short(0.25))
        with pytest.raises(UnreachablePose, match=r"^FaultyArm: blended path not available \(a stop-short fault is pending, "
                                                  r"or the arm has none\)$"):
            faulty.move_path(self.corner(faulty), 100.0, 500.0, 20.0)
        clock.advance(1.0)
        np.testing.assert_allclose(faulty.F2B(), before, atol=1e-6)
        result = self.finish(clock, faulty.move_linear(self.corner(faulty)[0], 100.0, 500.0))
        assert result.status == MotionStatus.STOPPED_SHORT

    def test_an_arm_without_paths_refuses_them(self):
        from skills.robot.arm import UnreachablePose

        faulty = FaultyArm(ToyArm(TestClock()))
        with pytest.raises(UnreachablePose, match="blended path not available"):
            faulty.move_path([translation(10.0), translation(20.0)], 100.0, 500.0, 5.0)

    def test_a_protective_stop_ends_the_path_and_refuses_the_next(self, arm):
        clock, faulty = arm
        handle = faulty.move_path(self.corner(faulty), 100.0, 500.0, 20.0)
        clock.advance(0.4)
        faulty.inject(arm_protective_stop())
        assert handle.done() and handle.result().status == MotionStatus.FAULT
        with pytest.raises(ArmFault, match=r"no motion until reset\(\)$"):
            faulty.move_path(self.corner(faulty), 100.0, 500.0, 20.0)
        faulty.reset()
        clock.advance(1.0)  # the wrapped arm's own stop
        assert self.finish(clock, faulty.move_path(self.corner(faulty), 100.0, 500.0, 20.0)).status == MotionStatus.REACHED


class TestFaultyArmJointMoves:
    @pytest.fixture
    def arm(self):
        clock = TestClock()
        return clock, FaultyArm(_JointToyArm(clock))

    def test_joint_moves_pass_through_with_their_approach(self, arm):
        clock, faulty = arm
        poses = faulty.plan_joint_move(translation(80.0), then=[translation(90.0)])
        np.testing.assert_allclose(poses[-1], translation(80.0))
        handle = faulty.move_joint(translation(80.0), 100.0, 500.0, then=[translation(90.0)])
        clock.advance(0.2)
        assert faulty.is_moving() and not handle.done()
        clock.advance(2.0)
        assert handle.done() and not faulty.is_moving()
        result = handle.result()
        assert result.status == MotionStatus.REACHED and result.F2B_reported[2, 3] == pytest.approx(80.0)
        assert faulty.arm.approaches == [("plan", 1), ("plan", 1), ("move", 1)]
        assert faulty.arm.rates == (100.0, 500.0)

    def test_no_joint_move_while_a_stop_short_waits_or_on_an_arm_without_them(self, arm):
        """A stop-short fault acts on a straight line: joint moves are refused until a linear move takes it."""
        from skills.robot.arm import UnreachablePose

        clock, faulty = arm
        faulty.inject(arm_stops_short(0.5))
        for call in (lambda: faulty.plan_joint_move(translation(80.0)), lambda: faulty.move_joint(translation(80.0), 100.0, 500.0)):
            with pytest.raises(UnreachablePose, match=r"^FaultyArm: joint move not available \(a stop-short fault is pending"):
                call()
        handle = faulty.move_linear(translation(80.0), 100.0, 500.0)
        clock.advance(2.0)
        assert handle.result().status == MotionStatus.STOPPED_SHORT
        assert faulty.arm.approaches == []
        with pytest.raises(UnreachablePose, match="joint move not available"):
            FaultyArm(ToyArm(clock)).plan_joint_move(translation(80.0))

    def test_a_protective_stop_ends_a_joint_move_and_refuses_the_next(self, arm):
        clock, faulty = arm
        handle = faulty.move_joint(translation(100.0), 100.0, 500.0)
        clock.advance(0.5)
        faulty.inject(arm_protective_stop())
        assert handle.done() and handle.result().status == MotionStatus.FAULT
        with pytest.raises(ArmFault, match="no motion until reset"):
            faulty.move_joint(translation(0.0), 100.0, 500.0)
        with pytest.raises(ArmFault, match="no motion until reset"):
            faulty.plan_joint_move(translation(0.0))
        faulty.inject(arm_disconnects())
        with pytest.raises(ArmFault, match="call reset"):
            faulty.is_moving()

    def test_stop_short_shortens_rotation_and_translation_alike(self, arm):
        """A quarter of a move that turns 40 deg about z and goes 100 mm: 10 deg and 25 mm, at the speed and
        acceleration asked; a FAULT result reports where the arm is."""
        from scipy.spatial.transform import Rotation

        clock, faulty = arm
        asked = []
        straight = faulty.arm.move_linear
        faulty.arm.move_linear = lambda target, speed, acc, then=(): asked.append((target, speed, acc)) or straight(target, speed, acc)
        target = translation(100.0)
        target[:3, :3] = Rotation.from_euler("z", 40, degrees=True).as_matrix()
        faulty.inject(arm_stops_short(0.25))
        faulty.move_linear(target, 120.0, 480.0)
        clock.advance(5.0)
        short, speed, acc = asked[-1]
        assert (speed, acc) == (120.0, 480.0)
        assert short[2, 3] == pytest.approx(25.0)
        assert Rotation.from_matrix(short[:3, :3]).magnitude() == pytest.approx(np.radians(10.0))
        faulty.move_linear(translation(0.0), 90.0, 300.0)
        assert asked[-1][1:] == (90.0, 300.0)
        clock.advance(0.1)
        faulty.inject(arm_protective_stop())
        result = faulty._moves[-1].result()
        assert result.status == MotionStatus.FAULT
        np.testing.assert_allclose(result.F2B_reported, faulty.arm.F2B())

    def test_reads_still_answer_under_a_protective_stop(self, arm):
        """A protective stop refuses motion, not reads: is_moving and F2B answer until a disconnection."""
        clock, faulty = arm
        faulty.inject(arm_protective_stop())
        assert faulty.is_moving() is False
        np.testing.assert_allclose(faulty.F2B(), np.eye(4))

    def test_a_fault_is_latched_on_the_joint_move_it_ends(self, arm):
        """The joint move under way is marked FAULT when the fault comes, even if reset before it is polled."""
        clock, faulty = arm
        handle = faulty.move_joint(translation(100.0), 100.0, 500.0)
        clock.advance(0.3)
        faulty.inject(arm_protective_stop())
        faulty.reset()
        assert handle.done() and handle.result().status == MotionStatus.FAULT

    def test_the_wrappers_pass_other_attributes_through_and_copy(self, arm):
        """Attributes the wrappers do not define are the wrapped backend's; a wrapper being built (or
        copied) has no backend yet, and asking for it is an AttributeError, not an endless lookup."""
        import copy

        clock, faulty = arm
        assert faulty.clock is clock and faulty.moves == faulty.arm.moves
        vision = FaultyVision(ToyVision(faulty.arm, {"A": translation(500.0)}, clock=clock))
        assert vision.frames == 0 and vision.range_mm == vision.vision.range_mm
        for wrapper, name in ((faulty, "arm"), (vision, "vision")):
            with pytest.raises(AttributeError, match=f"^{name}$"):
                getattr(object.__new__(type(wrapper)), name)
            assert getattr(copy.copy(wrapper), name) is getattr(wrapper, name)


class _SceneVision:
    """A vision service whose survey sees codes A and B at fixed places in a 2448 x 2048 frame."""

    def __init__(self):
        self.calls = []

    def survey(self, camera, *args, **kwargs):
        from skills.vision.service import SceneObservation

        self.calls.append((camera, args, kwargs))
        return SceneObservation(camera, 0.0, "f1", ("A", "B"), ((100.0, 200.0), (300.0, 400.0)), (2448, 2048))


class TestFaultyVisionSurvey:
    def test_survey_effects_one_frame_each(self):
        """A timeout raises; a wrong target replaces the view with one code at the frame's centre; a
        second target adds one 40 px right of the first; a lost target leaves nothing; then the frames
        are the camera's own again."""
        vision = FaultyVision(_SceneVision())
        vision.pending["global"] += [["timeout", 1], ["wrong_target", 1], ["second_target", 1], ["lose_target", 1]]
        with pytest.raises(CameraFault, match=r"^global camera: no frame within the timeout \(injected\)$"):
            vision.survey("global")
        wrong = vision.survey("global")
        assert (wrong.codes, wrong.centres_px) == (("040911",), ((1224.0, 1024.0),))
        second = vision.survey("global")
        assert second.codes == ("A", "B", "040911")
        assert second.centres_px == ((100.0, 200.0), (300.0, 400.0), (140.0, 200.0))
        lost = vision.survey("global")
        assert (lost.codes, lost.centres_px) == ((), ())
        again = vision.survey("global")
        assert (again.codes, again.centres_px) == (("A", "B"), ((100.0, 200.0), (300.0, 400.0)))

    def test_hidden_codes_leave_the_survey_with_their_centres(self):
        vision = FaultyVision(_SceneVision())
        vision.hidden["global"].add("A")
        scene = vision.survey("global", 3, exposure_ms=2.0)
        assert (scene.codes, scene.centres_px) == (("B",), ((300.0, 400.0),))
        assert vision.vision.calls == [("global", (3,), {"exposure_ms": 2.0})]
        assert vision.survey("local").codes == ("A", "B")  # hidden for the global camera only
        assert vision.survey("side").codes == ("A", "B")  # a camera the faults know nothing of passes

    def test_a_second_target_needs_a_first(self):
        """With nothing in view, a second target adds nothing (there is no first to put it beside)."""
        import dataclasses

        class Empty(_SceneVision):
            def survey(self, camera, *args, **kwargs):
                return dataclasses.replace(super().survey(camera), codes=(), centres_px=())

        vision = FaultyVision(Empty())
        vision.pending["local"].append(["second_target", 1])
        assert vision.survey("local").codes == ()


class TestFaultsInWords:
    @pytest.mark.parametrize(("make", "words"), [
        (lambda: camera_loses_target("local"), "local camera loses the target for 1 frame at tick 1"),
        (lambda: camera_loses_target("global", 3, at_tick(7)), "global camera loses the target for 3 frames at tick 7"),
        (lambda: camera_timeout("local"), "local camera gives no frame (timeout) for 1 capture at tick 1"),
        (lambda: camera_timeout("global", 2, when_running("*/coarse", 2)),
         "global camera gives no frame (timeout) for 2 captures when */coarse becomes RUNNING (start #2)"),
        (lambda: camera_wrong_target("global"), "global camera sees a wrong target for 1 frame at tick 1"),
        (lambda: camera_wrong_target("local", 4, at_tick(3)), "local camera sees a wrong target for 4 frames at tick 3"),
        (lambda: camera_second_target("local"), "local camera sees a second target for 1 frame at tick 1"),
        (lambda: camera_second_target("global", 2, at_tick(5)), "global camera sees a second target for 2 frames at tick 5"),
        (lambda: camera_hides_code("global", 31012, at_tick(2)), "global camera never shows target 31012 at tick 2"),
        (lambda: arm_stops_short(), "arm stops short at 50% of its next move at tick 1"),
        (lambda: arm_stops_short(0.25, at_tick(4)), "arm stops short at 25% of its next move at tick 4"),
        (lambda: arm_protective_stop(at_tick(6)), "arm raises a protective stop at tick 6"),
        (lambda: arm_disconnects(at_tick(8)), "arm drops its connection at tick 8"),
        (lambda: arm_robot_fault("emergency_stop", when_running("*/fine_servo")),
         "arm's emergency stop is pressed when */fine_servo becomes RUNNING"),
        (lambda: arm_robot_fault("drop_stream"), "arm's state stream drops at tick 1"),
        (lambda: arm_robot_fault("stall"), "arm's move stalls (does not finish in time) at tick 1"),
        (lambda: arm_robot_fault("controller_restart"), "arm's controller restarts at tick 1"),
    ])
    def test_each_fault_describes_itself(self, make, words):
        """The constructors' defaults (1 frame, half the path, the first tick) and what each says it does
        (built in the test, not at collection, so that a change to a constructor is seen)."""
        assert make().describe() == words

    def test_the_constructors_fill_the_fields(self):
        assert camera_hides_code("local", 31012).code == "31012"
        assert arm_stops_short(1 / 4).fraction == 0.25 and isinstance(arm_stops_short(0).fraction, float)
        assert camera_wrong_target("global", 3).frames == 3 and camera_wrong_target("global").frames == 1
        assert arm_disconnects(at_tick(8)).when == at_tick(8)


@dataclasses.dataclass(frozen=True)
class _Seen:
    """A TargetObservation-like answer, found, with a pose and two ambiguous candidates."""

    code: str
    found: bool = True
    M2C: object = "pose"
    points_px: object = "points"
    translation_sigma_mm: object = 0.1
    rotation_sigma_rad: object = 0.001
    centre_px: object = (1.0, 2.0)
    reprojection_rms_px: float = 0.2
    others: tuple = ("B", "C")
    candidates: tuple = ("one", "two")


class _SeeingVision:
    def __init__(self):
        self.calls = []

    def locate(self, camera, code, *args, **kwargs):
        self.calls.append((camera, code, args, kwargs))
        return _Seen(code)


class TestFaultyVisionLocate:
    def test_a_lost_target_clears_what_it_carried(self):
        vision = FaultyVision(_SeeingVision())
        vision.pending["local"].append(["lose_target", 1])
        lost = vision.locate("local", "A", "dots", exposure_ms=3.0)
        assert vision.vision.calls == [("local", "A", ("dots",), {"exposure_ms": 3.0})]
        assert not lost.found and lost.code == "A" and lost.others == ("B", "C") and lost.candidates == ()
        for name in ("M2C", "points_px", "translation_sigma_mm", "rotation_sigma_rad", "centre_px"):
            assert getattr(lost, name) is None, name
        assert math.isnan(lost.reprojection_rms_px)

    def test_a_hidden_code_is_lost_and_left_out_of_the_others(self):
        vision = FaultyVision(_SeeingVision())
        vision.hidden["global"] |= {"A", "C"}
        lost = vision.locate("global", "A")
        assert not lost.found and lost.others == ("B",)
        assert vision.locate("global", "B").found
        wrong = FaultyVision(_SeeingVision())
        wrong.pending["local"].append(["wrong_target", 1])
        assert wrong.locate("local", "A").others == ("B", "C", "040911")
        assert wrong.locate("side", "A").found  # a camera the faults know nothing of passes

    def test_an_answer_without_others_or_candidates(self):
        """_missing keeps to the fields the answer has (a backend of the user's own)."""
        @dataclasses.dataclass(frozen=True)
        class Bare:
            found: bool = True

        vision = FaultyVision(SimpleNamespace(locate=lambda camera, code: Bare()))
        vision.pending["local"].append(["lose_target", 1])
        assert vision.locate("local", "A") == Bare(found=False)


class TestProxyTargetAndWrap:
    def test_wrap_puts_the_fault_wrappers_round_vision_and_arm_only(self):
        plan = FaultPlan([])
        vision, arm, clock = _SeeingVision(), ToyArm(TestClock()), TestClock()
        out = plan.wrap({"vision": vision, "arm": arm, "clock": clock})
        assert isinstance(out["vision"], FaultyVision) and out["vision"].vision is vision
        assert isinstance(out["arm"], FaultyArm) and out["arm"].arm is arm
        assert out["clock"] is clock and set(out) == {"vision", "arm", "clock"}
        assert plan.wrap({"arm": None}) == {"arm": None} and plan.wrap({}) == {}

    def test_faults_go_to_the_wrappers(self):
        from executive.faults import ProxyTarget

        clock = TestClock()
        vision, arm = FaultyVision(_SeeingVision()), FaultyArm(ToyArm(clock))
        target = ProxyTarget(vision, arm)
        assert (target.vision, target.arm) == (vision, arm)
        target.apply(camera_loses_target("local", 3))
        target.apply(camera_hides_code("global", "031012"))
        target.apply(arm_stops_short(0.3))
        assert vision.pending["local"] == [["lose_target", 3]] and vision.hidden["global"] == {"031012"}
        assert arm.stop_short == pytest.approx(0.3)
        target.apply(arm_protective_stop())
        assert arm.fault == "protective stop (injected)"

    def test_a_fault_for_a_backend_not_wrapped_is_refused(self):
        from executive.faults import ProxyTarget

        with pytest.raises(ValueError, match=r"^cannot inject 'local camera loses the target for 1 frame at tick 1': "
                                             r"no vision backend was wrapped$"):
            ProxyTarget(None, FaultyArm(ToyArm(TestClock()))).apply(camera_loses_target("local"))
        with pytest.raises(ValueError, match=r"^cannot inject 'arm raises a protective stop at tick 1': no arm backend was wrapped$"):
            ProxyTarget(FaultyVision(_SeeingVision()), None).apply(arm_protective_stop())

    def test_an_unmatched_glob_is_named_where_it_was_written_or_by_the_plan_file(self):
        faults = [camera_loses_target("local", when=when_running("*/nothing")), arm_protective_stop(at_tick(3)),
                  camera_timeout("global", when=when_running("job/a"))]
        (problem,) = FaultPlan(faults).unmatched(["job/a", "job/b"])
        assert (problem.where.file, problem.where.line, problem.path) == ("<faults>", 0, "")
        assert problem.message == "fault 'local camera loses the target for 1 frame when */nothing becomes RUNNING' matches no node of the tree"
        assert problem.found == "'*/nothing'"
        (named,) = FaultPlan(faults, source="plan.yaml").unmatched(["job/a"])
        assert named.where.file == "plan.yaml"


class TestFaultRefusals:
    @pytest.mark.parametrize(("make", "message"), [
        (lambda: when_running(""), r"^when_running: expected a node path or glob, found ''$"),
        (lambda: when_running(3), r"^when_running: expected a node path or glob, found 3$"),
        (lambda: when_running("*/a", 0), r"^when_running: expected an occurrence >= 1, found 0$"),
        (lambda: when_running("*/a", 1.5), r"^when_running: expected an occurrence >= 1, found 1.5$"),
        (lambda: when_running("*/a", True), r"^when_running: expected an occurrence >= 1, found True$"),
        (lambda: Fault("timeout", camera="side"), r"^fault timeout: expected camera 'global' or 'local', found 'side'$"),
        (lambda: Fault("timeout", camera="local", frames=0), r"^fault timeout: expected a number of frames >= 1, found 0$"),
        (lambda: Fault("timeout", camera="local", frames=2.0), r"^fault timeout: expected a number of frames >= 1, found 2.0$"),
        (lambda: Fault("timeout", camera="local", frames=True), r"^fault timeout: expected a number of frames >= 1, found True$"),
        (lambda: Fault("hide_code", camera="local"), r"^fault hide_code: expected a target code such as '031012', found None$"),
        (lambda: Fault("hide_code", camera="local", code=""), r"^fault hide_code: expected a target code such as '031012', found ''$"),
        (lambda: Fault("disconnect", camera="local"), r"^fault disconnect: an arm fault takes no camera, found 'local'$"),
        (lambda: Fault("stop_short", fraction=1.0), r"^fault stop_short: expected a fraction in \[0, 1\), found 1.0$"),
        (lambda: Fault("stop_short", fraction=-0.1), r"^fault stop_short: expected a fraction in \[0, 1\), found -0.1$"),
        (lambda: Fault("explode"), r"^unknown fault 'explode': expected one of lose_target, timeout, wrong_target, second_target, "
                                   r"hide_code, stop_short, protective_stop, disconnect, emergency_stop, drop_stream, stall, "
                                   r"controller_restart$"),
    ])
    def test_a_bad_python_fault_is_refused_with_what_was_expected(self, make, message):
        with pytest.raises(ValueError, match=message):
            make()

    def test_limits_that_are_allowed(self):
        """The bounds themselves: stop short at 0 and just under 1, 1 frame, the first occurrence; another
        effect's fraction is not checked."""
        assert Fault("stop_short", fraction=0.0).fraction == 0.0 and Fault("stop_short", fraction=0.999).fraction == 0.999
        assert Fault("timeout", camera="global", frames=1).frames == 1 and when_running("*/a", 1).occurrence == 1
        assert Fault("disconnect", fraction=1.5).effect == "disconnect"
        assert Fault("hide_code", camera="local", code="031012").code == "031012"

    def test_an_unreadable_faults_file(self, tmp_path):
        path = tmp_path / "faults.yaml"
        path.write_text("format: faults/1\nfaults: [\n")
        with pytest.raises(TreeError) as caught:
            load_faults(path)
        (problem,) = caught.value.problems
        assert (problem.where.file, problem.where.line, problem.path) == (str(path), 3, "")
        assert (problem.message, problem.expected) == ("unreadable faults file", "a YAML faults file")
        assert problem.found.startswith("invalid YAML")
        path.write_text("- 1\n")
        with pytest.raises(TreeError, match=r"faults.yaml:1:1: not a faults file"):
            load_faults(path)


class TestFaultFileErrors:
    def test_unreadable_yaml_is_one_problem_at_its_place(self):
        with pytest.raises(TreeError) as caught:
            loads_faults("format: faults/1\nfaults: [\n", "bad.yaml")
        (problem,) = caught.value.problems
        assert (problem.path, problem.message, problem.expected) == ("", "unreadable faults", "YAML faults")
        assert (problem.where.file, problem.where.line) == ("bad.yaml", 3)
        assert problem.found.startswith("invalid YAML")
        assert str(problem).startswith("bad.yaml:3:1: unreadable faults: expected YAML faults, found invalid YAML")

    def test_the_file_name_given_or_a_placeholder(self):
        """Problems name the file given to loads_faults, or ``<faults>`` without one."""
        for args, prefix in ((("- 1\n", "mine.yaml"), "mine.yaml:1:1: "), (("- 1\n",), "<faults>:1:1: ")):
            with pytest.raises(TreeError) as caught:
                loads_faults(*args)
            assert str(caught.value.problems[0]).startswith(prefix + "not a faults file")


class TestSimulatedCell:
    def test_faults_flip_the_cells_switches(self):
        """On the simulated cell, faults set SimCamera.faults and call the SimArm's inject methods."""
        calls = []
        arm = SimpleNamespace(inject_stop_short=lambda f: calls.append(("stop_short", f)),
                              inject_protective_stop=lambda: calls.append(("protective_stop",)),
                              inject_disconnect=lambda: calls.append(("disconnect",)))
        cameras = {"global": SimpleNamespace(faults=CameraFaults()), "local": SimpleNamespace(faults=CameraFaults())}
        target = SimTarget(SimpleNamespace(arm=arm, cameras=cameras))
        for fault in (camera_loses_target("local", 3), camera_timeout("global", 2), camera_wrong_target("global", 1),
                      camera_second_target("local", 4), camera_hides_code("global", "031012"), arm_stops_short(0.3),
                      arm_protective_stop(), arm_disconnects()):
            target.apply(fault)
        assert cameras["local"].faults == CameraFaults(lose_target_frames=3, extra_target_frames=4)
        assert cameras["global"].faults == CameraFaults(lose_target_frames=1, timeout_frames=2, extra_target_frames=1,
                                                        hidden_codes={"031012"})
        assert calls == [("stop_short", 0.3), ("protective_stop",), ("disconnect",)]

    def test_camera_faults_add_up_on_the_cells_switches(self):
        """Two faults of one kind on one camera last the sum of their frames."""
        cameras = {"global": SimpleNamespace(faults=CameraFaults()), "local": SimpleNamespace(faults=CameraFaults())}
        target = SimTarget(SimpleNamespace(arm=SimpleNamespace(), cameras=cameras))
        for fault in (camera_loses_target("local", 3), camera_loses_target("local", 2), camera_timeout("local", 1),
                      camera_timeout("local", 4), camera_second_target("local", 2), camera_second_target("local", 1),
                      camera_wrong_target("global", 2), camera_wrong_target("global", 3)):
            target.apply(fault)
        assert cameras["local"].faults == CameraFaults(lose_target_frames=5, timeout_frames=5, extra_target_frames=3)
        assert cameras["global"].faults == CameraFaults(lose_target_frames=5, extra_target_frames=5)

    def test_other_robot_faults_use_the_same_switches_with_their_message(self):
        """An e-stop stops the simulated arm like a protective stop; a dropped stream disconnects it."""
        calls = []
        arm = SimpleNamespace(inject_protective_stop=lambda message: calls.append(("stop", message)),
                              inject_disconnect=lambda message: calls.append(("disconnect", message)))
        target = SimTarget(SimpleNamespace(arm=arm, cameras={}))
        target.apply(arm_robot_fault("emergency_stop"))
        target.apply(arm_robot_fault("drop_stream"))
        assert [c[0] for c in calls] == ["stop", "disconnect"]
        assert "emergency stop" in calls[0][1] and "stream dropped" in calls[1][1]

    def test_line3_with_a_protective_stop_during_the_coarse_move(self, quiet_logs):
        """A protective stop as station 020812's coarse move starts: that station fails, the arm refuses the rest."""
        plan = FaultPlan([arm_protective_stop(when_running("*/station[020812]/*/coarse"))])
        h = Harness.from_task("tasks/line3.yaml", only=["020812"], faults=plan)
        h.run(max_ticks=5000)
        result = h.blackboard("station/020812/result")
        assert not result["aligned"] and result["reason"].startswith("arm:")
        assert h.faults.fired and h.faults.fired[0][1].effect == "protective_stop"


class TestPersistentCameraFault:
    def test_a_local_camera_that_never_answers_again_ends_the_job_with_exit_3(self, tmp_path, capsys):
        """The local camera stops delivering frames for good once the fine servo starts: the servo
        retries, retreats, fails with the camera's reason, and run-tree exits 3 (a fault, not a failed
        station); the summary says which camera."""
        import json
        from pathlib import Path

        from executive.cli import main
        from executive.run.exit_codes import EXIT_FAULT

        faults = tmp_path / "faults.yaml"
        faults.write_text('format: faults/1\nfaults:\n  - when: {running: "*/station[010812]/*/fine_servo"}\n'
                          "    local_camera: {timeout: 1000000}\n", encoding="utf-8")
        summary = tmp_path / "summary.json"
        root = Path(__file__).resolve().parents[1]
        code = main([str(root / "tasks/line3.yaml"), "--only", "010812", "--faults", str(faults), "--summary-json", str(summary)])
        out = capsys.readouterr().out
        assert code == EXIT_FAULT, out[-2000:]
        station = json.loads(summary.read_text())["stations"][0]
        assert not station["aligned"]
        assert station["reason"].startswith("local camera:") and "no frame" in station["reason"]
        assert station["reason"].count("local camera") == 1  # named once, not by the leaf and the backend both
        assert "0/1 station aligned" in out
