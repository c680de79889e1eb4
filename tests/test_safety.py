"""Safety envelope: each limit refuses a move with its name, its value and the value found."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from skills import yamlsource
from skills.geometry import from_rotvec
from skills.robot.safety import EnvelopeViolation, KeepOutBox, SafetyEnvelope

YAML = """\
safety:
  workspace_mm: {min: [-1200, -1200, 0], max: [1200, 1200, 1500]}
  max_step_mm: 300
  max_step_deg: 30
  max_speed_mm_s: 250.0
  max_acc_mm_s2: 1200
  tool_point_mm: [0, 0, 150]
"""


@pytest.fixture
def envelope() -> SafetyEnvelope:
    return SafetyEnvelope.from_mapping(yamlsource.loads(YAML, "cell.yaml")["safety"])


START = from_rotvec((math.pi, 0.0, 0.0), (-600.0, 200.0, 700.0))  # tool pointing down


class TestStepShare:
    def test_larger_of_translation_and_rotation(self, envelope):
        """150 mm and 21 deg against 300 mm and 30 deg: the rotation's share, 0.7, whatever the start."""
        move = from_rotvec((0.0, 0.0, math.radians(21)), (90.0, 0.0, 120.0))
        assert envelope.step_share(START, START @ move) == pytest.approx(0.7)
        assert envelope.step_share(np.eye(4), move) == pytest.approx(0.7)

    def test_share_above_one_is_what_check_move_refuses(self, envelope):
        """The share crosses 1 where check_move starts refusing, on translation and on rotation."""
        for move in (from_rotvec((0, 0, 0), (0.0, 0.0, 301.0)), from_rotvec((0.0, math.radians(30.5), 0.0), (0, 0, 0))):
            assert envelope.step_share(START, START @ move) > 1.0
            with pytest.raises(EnvelopeViolation, match="step"):
                envelope.check_move(START, START @ move, 100.0, 500.0)
        inside = from_rotvec((0.0, math.radians(29.5), 0.0), (0.0, 0.0, 299.0))
        assert envelope.step_share(START, START @ inside) < 1.0
        envelope.check_move(START, START @ inside, 100.0, 500.0)


class TestCheckMove:
    def test_ordinary_move_passes(self, envelope):
        """A 100 mm, 10 deg move at moderate speed passes silently."""
        target = START @ from_rotvec((0.0, math.radians(10), 0.0), (50.0, 50.0, 70.0))
        envelope.check_move(START, target, 100.0, 500.0)

    def test_speed_limit(self, envelope):
        """400 mm/s is refused against max_speed_mm_s 250."""
        with pytest.raises(EnvelopeViolation, match=r"speed 400\.000 mm/s exceeds max_speed_mm_s 250\.000 mm/s"):
            envelope.check_move(START, START, 400.0, 500.0)

    def test_acceleration_limit(self, envelope):
        """5000 mm/s^2 is refused against max_acc_mm_s2 1200."""
        with pytest.raises(EnvelopeViolation, match=r"acceleration 5000\.000 mm/s\^2 exceeds max_acc_mm_s2 1200\.000"):
            envelope.check_move(START, START, 100.0, 5000.0)

    def test_zero_speed_is_refused(self, envelope):
        """A zero speed is not a move."""
        with pytest.raises(EnvelopeViolation, match="expected a positive finite speed, got 0.0"):
            envelope.check_move(START, START, 0.0, 500.0)

    def test_step_translation_limit(self, envelope):
        """A 400 mm step is refused against max_step_mm 300."""
        target = START.copy()
        target[0, 3] += 400.0
        with pytest.raises(EnvelopeViolation, match=r"step translation 400\.000 mm exceeds max_step_mm 300\.000 mm"):
            envelope.check_move(START, target, 100.0, 500.0)

    def test_step_rotation_limit(self, envelope):
        """A 45 deg turn is refused against max_step_deg 30."""
        target = START @ from_rotvec((0.0, 0.0, math.radians(45)), (0.0, 0.0, 0.0))
        with pytest.raises(EnvelopeViolation, match=r"step rotation 45\.000 deg exceeds max_step_deg 30\.000 deg"):
            envelope.check_move(START, target, 100.0, 500.0)

    def test_flange_leaves_box(self, envelope):
        """A flange target above z max is refused with the axis, value and limit."""
        near_top = from_rotvec((math.pi, 0.0, 0.0), (-600.0, 200.0, 1400.0))
        target = near_top.copy()
        target[2, 3] = 1550.0
        with pytest.raises(EnvelopeViolation, match=r"flange z = 1550\.0 mm at the target is above the workspace maximum 1500\.0 mm"):
            envelope.check_move(near_top, target, 100.0, 500.0)

    def test_tool_point_leaves_box(self, envelope):
        """The tool point 150 mm below a flange at z = 100 mm is refused though the flange stays inside."""
        low = from_rotvec((math.pi, 0.0, 0.0), (-600.0, 200.0, 200.0))
        target = low.copy()
        target[2, 3] = 100.0
        with pytest.raises(EnvelopeViolation, match=r"tool point z = -\d+\.\d mm at \d+% of the move is below the workspace minimum 0\.0 mm"):
            envelope.check_move(low, target, 100.0, 500.0)

    def test_without_tool_point_only_flange_counts(self):
        """Without a tool point the same low move passes."""
        plain = SafetyEnvelope(np.array([-1200.0, -1200, 0]), np.array([1200.0, 1200, 1500]), 300.0, math.radians(30), 250.0, 1200.0)
        low = from_rotvec((math.pi, 0.0, 0.0), (-600.0, 200.0, 200.0))
        target = low.copy()
        target[2, 3] = 100.0
        plain.check_move(low, target, 100.0, 500.0)


class TestAlongTheMove:
    """What a move crosses between its start and its end counts, not only where it ends."""

    def test_keep_out_box_crossed_only_mid_move(self):
        """A fixture between start and end refuses the move; both end points are outside it."""
        box = KeepOutBox("fixture", np.array([-520.0, 150.0, 650.0]), np.array([-480.0, 250.0, 750.0]))
        envelope = SafetyEnvelope(np.array([-1200.0, -1200, 0]), np.array([1200.0, 1200, 1500]), 300.0, math.radians(30),
                                  250.0, 1200.0, keep_out=(box,))
        target = START.copy()
        target[0, 3] += 200.0  # -600 -> -400 mm through the box at -500
        assert not box.contains(START[:3, 3]) and not box.contains(target[:3, 3])
        with pytest.raises(EnvelopeViolation, match=r"flange \(-\d+\.\d, 200\.0, 700\.0\) mm at (\d+)% of the move is inside "
                                                    r"keep-out box 'fixture'") as refused:
            envelope.check_move(START, target, 100.0, 500.0)
        fraction = int(re.search(r"at (\d+)% of the move", str(refused.value)).group(1))
        assert 0 < fraction < 100
        # The same move beside the box passes.
        beside = START.copy()
        beside[1, 3] += 100.0
        beside_target = target.copy()
        beside_target[1, 3] += 100.0
        envelope.check_move(beside, beside_target, 100.0, 500.0)

    def test_tool_point_crosses_keep_out_box_mid_move(self):
        """The tool point 150 mm below the flange passes through a fixture the flange flies over."""
        box = KeepOutBox("clamp", np.array([-520.0, 150.0, 500.0]), np.array([-480.0, 250.0, 600.0]))
        envelope = SafetyEnvelope(np.array([-1200.0, -1200, 0]), np.array([1200.0, 1200, 1500]), 300.0, math.radians(30),
                                  250.0, 1200.0, tool_point_mm=np.array([0.0, 0.0, 150.0]), keep_out=(box,))
        target = START.copy()
        target[0, 3] += 200.0
        with pytest.raises(EnvelopeViolation, match=r"tool point \(-\d+\.\d, 200\.0, 550\.0\) mm at (\d+)% of the move is inside "
                                                    r"keep-out box 'clamp'"):
            envelope.check_move(START, target, 100.0, 500.0)

    def test_tool_point_leaves_the_box_only_mid_turn(self, envelope):
        """Turning 28 deg about the flange's x axis, the 150 mm tool point swings lowest half-way: at
        both ends it is above the floor (z = 1.5 mm), at the middle below it (z = -3 mm)."""
        flange_z = 147.0
        start = from_rotvec((math.pi, 0.0, 0.0), (-600.0, 200.0, flange_z)) @ from_rotvec((math.radians(-14), 0.0, 0.0), (0, 0, 0))
        target = from_rotvec((math.pi, 0.0, 0.0), (-600.0, 200.0, flange_z)) @ from_rotvec((math.radians(14), 0.0, 0.0), (0, 0, 0))
        for pose in (start, target):
            assert (pose[:3, :3] @ envelope.tool_point_mm + pose[:3, 3])[2] > 0.0
        # The first of the 8 samples below the floor: at 1/8 of the turn (-10.5 deg) the tip is at z = -0.5 mm.
        with pytest.raises(EnvelopeViolation, match=r"tool point z = -0\.5 mm at 12% of the move is below the workspace minimum"):
            envelope.check_move(start, target, 100.0, 500.0)

    def test_joint_path_refused_on_a_sample_inside_a_keep_out_box(self):
        """A joint path whose middle sample is inside a box is refused; the path around it passes."""
        box = KeepOutBox("fixture", np.array([-520.0, 150.0, 650.0]), np.array([-480.0, 250.0, 750.0]))
        envelope = SafetyEnvelope(np.array([-1200.0, -1200, 0]), np.array([1200.0, 1200, 1500]), 300.0, math.radians(30),
                                  250.0, 1200.0, keep_out=(box,))
        path = np.stack([START.copy() for _ in range(5)])
        path[:, 0, 3] += np.linspace(0.0, 200.0, 5)  # the third sample at x = -500
        with pytest.raises(EnvelopeViolation, match=r"at 50% of the joint move is inside keep-out box 'fixture'"):
            envelope.check_path(path, 100.0, 500.0)
        path[:, 1, 3] += 100.0
        envelope.check_path(path, 100.0, 500.0)

    def test_joint_path_refused_on_a_sample_outside_the_workspace(self, envelope):
        """A joint path that dips below the floor between two good end poses is refused there."""
        path = np.stack([from_rotvec((math.pi, 0.0, 0.0), (-600.0, 200.0, z)) for z in (400.0, 140.0, 400.0)])
        with pytest.raises(EnvelopeViolation, match=r"tool point z = -10\.0 mm at 50% of the joint move is below the workspace minimum"):
            envelope.check_path(path, 100.0, 500.0)


class TestFromMapping:
    def test_units_are_converted(self, envelope):
        """Degrees in the file become radians; the tool point is kept."""
        assert envelope.max_step_rad == pytest.approx(math.radians(30))
        np.testing.assert_array_equal(envelope.tool_point_mm, (0.0, 0.0, 150.0))
        np.testing.assert_array_equal(envelope.workspace_max_mm, (1200.0, 1200.0, 1500.0))

    def test_missing_key_names_it_and_where(self):
        """Without max_speed_mm_s the error names the key and the file position."""
        text = YAML.replace("  max_speed_mm_s: 250.0\n", "")
        with pytest.raises(yamlsource.SourceError, match=r"cell\.yaml:2:3: safety: missing key 'max_speed_mm_s'"):
            SafetyEnvelope.from_mapping(yamlsource.loads(text, "cell.yaml")["safety"])

    def test_mistyped_value_names_it_and_where(self):
        """A string step limit is refused at its line and column."""
        text = YAML.replace("max_step_mm: 300", "max_step_mm: fast")
        with pytest.raises(yamlsource.SourceError, match=r"cell\.yaml:3:16: safety: key 'max_step_mm': expected a number, found string 'fast'"):
            SafetyEnvelope.from_mapping(yamlsource.loads(text, "cell.yaml")["safety"])

    def test_short_corner_is_refused(self):
        """A two-number workspace corner is refused."""
        text = YAML.replace("min: [-1200, -1200, 0]", "min: [-1200, 0]")
        with pytest.raises(ValueError, match=r"safety\.workspace_mm: key 'min': expected a list of 3 numbers"):
            SafetyEnvelope.from_mapping(yamlsource.loads(text, "cell.yaml")["safety"])

    def test_unknown_key_suggests_the_right_one(self):
        """A typo is not ignored: the closest known key is suggested."""
        text = YAML.replace("max_acc_mm_s2", "max_accel_mm_s2")
        with pytest.raises(ValueError, match=r"unknown key 'max_accel_mm_s2' \(did you mean 'max_acc_mm_s2'\?\)"):
            SafetyEnvelope.from_mapping(yamlsource.loads(text, "cell.yaml")["safety"])

    def test_inverted_box_is_refused(self):
        """min above max on z is refused, naming the axis."""
        text = YAML.replace("max: [1200, 1200, 1500]", "max: [1200, 1200, -10]")
        with pytest.raises(ValueError, match=r"expected min < max on every axis, found z: min 0\.0 >= max -10\.0"):
            SafetyEnvelope.from_mapping(yamlsource.loads(text, "cell.yaml")["safety"])

    def test_non_positive_limit_is_refused(self):
        """A zero acceleration limit is refused."""
        text = YAML.replace("max_acc_mm_s2: 1200", "max_acc_mm_s2: 0")
        with pytest.raises(ValueError, match=r"key 'max_acc_mm_s2': expected a positive number, found 0"):
            SafetyEnvelope.from_mapping(yamlsource.loads(text, "cell.yaml")["safety"])

    def test_plain_dict_works(self):
        """A plain dict (not loaded from YAML) builds the same envelope."""
        plain = {"workspace_mm": {"min": [0, 0, 0], "max": [1, 1, 1]}, "max_step_mm": 1, "max_step_deg": 1, "max_speed_mm_s": 1, "max_acc_mm_s2": 1}
        assert SafetyEnvelope.from_mapping(plain).tool_point_mm is None


def plain_envelope(**overrides) -> SafetyEnvelope:
    values = {"workspace_min_mm": np.array([-1200.0, -1200, 0]), "workspace_max_mm": np.array([1200.0, 1200, 1500]),
              "max_step_mm": 300.0, "max_step_rad": math.radians(30), "max_speed_mm_s": 250.0, "max_acc_mm_s2": 1200.0}
    return SafetyEnvelope(**{**values, **overrides})


class TestConstruction:
    """A SafetyEnvelope built in code refuses bad limits with the field's name and the value."""

    @pytest.mark.parametrize("name", ["max_step_mm", "max_step_rad", "max_speed_mm_s", "max_acc_mm_s2"])
    @pytest.mark.parametrize("value", [0.0, -1.0, float("inf"), float("nan"), True, "10"])
    def test_each_limit_must_be_positive_and_finite(self, name, value):
        with pytest.raises(ValueError, match=rf"^SafetyEnvelope: expected a positive finite {name}, got {re.escape(repr(value))}$"):
            plain_envelope(**{name: value})

    def test_limits_become_floats(self):
        envelope = plain_envelope(max_step_mm=300, max_speed_mm_s=250)
        assert type(envelope.max_step_mm) is float and type(envelope.max_speed_mm_s) is float

    def test_workspace_corners(self):
        with pytest.raises(ValueError, match=r"^SafetyEnvelope: expected workspace_min_mm < workspace_max_mm on every axis, "
                                             r"got min \[0\.0, 0\.0, 0\.0\] and max \[1\.0, 0\.0, 1\.0\]$"):
            plain_envelope(workspace_min_mm=np.zeros(3), workspace_max_mm=np.array([1.0, 0.0, 1.0]))
        with pytest.raises(ValueError, match=r"^SafetyEnvelope: expected workspace_max_mm as 3 finite numbers \(mm\), got \[1\.0, 2\.0\]$"):
            plain_envelope(workspace_max_mm=np.array([1.0, 2.0]))
        with pytest.raises(ValueError, match=r"^SafetyEnvelope: expected workspace_min_mm as 3 finite numbers"):
            plain_envelope(workspace_min_mm=np.array([0.0, float("nan"), 0.0]))
        with pytest.raises(ValueError, match=r"^SafetyEnvelope: expected tool_point_mm as 3 finite numbers \(mm\), got \[0, 0\]$"):
            plain_envelope(tool_point_mm=[0, 0])
        assert plain_envelope(tool_point_mm=[0, 0, 150]).tool_point_mm.dtype == np.float64


class TestLimitsAtTheirValue:
    """A move exactly at a limit passes; a hair beyond is refused with the limit's name."""

    def test_speed_acceleration_and_step_at_the_limit(self):
        envelope = plain_envelope()
        target = START.copy()
        target[0, 3] += 300.0
        envelope.check_move(START, target, 250.0, 1200.0)
        with pytest.raises(EnvelopeViolation, match=r"^safety envelope: speed 250\.001 mm/s exceeds max_speed_mm_s 250\.000 mm/s$"):
            envelope.check_move(START, target, 250.001, 1200.0)
        with pytest.raises(EnvelopeViolation, match=r"^safety envelope: acceleration 1200\.010 mm/s\^2 exceeds max_acc_mm_s2"):
            envelope.check_move(START, target, 250.0, 1200.01)

    @pytest.mark.parametrize(("what", "speed", "acc"), [("speed", -1.0, 100.0), ("speed", float("nan"), 100.0),
                                                         ("acceleration", 100.0, 0.0), ("acceleration", 100.0, float("inf"))])
    def test_speed_and_acceleration_must_be_positive_and_finite(self, what, speed, acc):
        for check in (lambda e: e.check_move(START, START, speed, acc), lambda e: e.check_path(START[None], speed, acc)):
            with pytest.raises(EnvelopeViolation, match=rf"^safety envelope: expected a positive finite {what}, got "):
                check(plain_envelope())

    def test_joint_path_speed_and_acceleration_limits(self):
        with pytest.raises(EnvelopeViolation, match=r"speed 300\.000 mm/s exceeds max_speed_mm_s 250\.000"):
            plain_envelope().check_path(np.stack([START, START]), 300.0, 100.0)
        with pytest.raises(EnvelopeViolation, match=r"acceleration 2000\.000 mm/s\^2 exceeds max_acc_mm_s2 1200\.000"):
            plain_envelope().check_path(np.stack([START, START]), 100.0, 2000.0)

    @pytest.mark.parametrize(("axis", "name"), [(0, "x"), (1, "y"), (2, "z")])
    def test_each_workspace_face(self, axis, name):
        """Below the minimum and above the maximum of each axis, named with the value and the limit."""
        envelope = plain_envelope()
        low, high = envelope.workspace_min_mm[axis], envelope.workspace_max_mm[axis]
        for value, side, limit in ((low - 5.0, "below the workspace minimum", low), (high + 5.0, "above the workspace maximum", high)):
            target = START.copy()
            target[axis, 3] = value
            start = target.copy()
            start[axis, 3] = value + (50.0 if value < low else -50.0)
            with pytest.raises(EnvelopeViolation, match=rf"^safety envelope: flange {name} = {value:.1f} mm at the target is {side} {limit:.1f} mm$"):
                envelope.check_move(start, target, 100.0, 500.0)
            with pytest.raises(EnvelopeViolation, match=rf"^safety envelope: flange {name} = {value:.1f} mm at 100% of the joint move is {side}"):
                envelope.check_path(np.stack([start, target]), 100.0, 500.0)
        # On the face itself is inside.
        target = START.copy()
        target[axis, 3] = high
        start = target.copy()
        start[axis, 3] = high - 50.0
        envelope.check_move(start, target, 100.0, 500.0)

    def test_a_single_pose_path_is_checked_at_its_end(self):
        """A one-sample joint path: that pose counts as the end (100 %)."""
        outside = START.copy()
        outside[2, 3] = -10.0
        with pytest.raises(EnvelopeViolation, match=r"at 100% of the joint move is below the workspace minimum"):
            plain_envelope().check_path(outside, 100.0, 500.0)


class TestKeepOutBoxes:
    def test_the_faces_are_outside(self):
        """A point on a box's face is outside it (touching is allowed); just inside is inside."""
        box = KeepOutBox("b", np.array([0.0, 0.0, 0.0]), np.array([10.0, 10.0, 10.0]))
        assert box.contains(np.array([5.0, 5.0, 5.0]))
        for axis in range(3):
            for face in (0.0, 10.0):
                point = np.full(3, 5.0)
                point[axis] = face
                assert not box.contains(point)
                point[axis] = face + (1e-6 if face == 0.0 else -1e-6)
                assert box.contains(point)

    def test_the_message_names_the_box_and_where(self):
        box = KeepOutBox("clamp", np.array([-520.0, 150.0, 650.0]), np.array([-480.0, 250.0, 750.0]))
        envelope = plain_envelope(keep_out=(box,))
        path = np.stack([START.copy() for _ in range(3)])
        path[:, 0, 3] += (0.0, 100.0, 200.0)
        with pytest.raises(EnvelopeViolation, match=r"^safety envelope: flange \(-500\.0, 200\.0, 700\.0\) mm at 50% of the joint move "
                                                    r"is inside keep-out box 'clamp' \(\[-520\.0, 150\.0, 650\.0\] to \[-480\.0, 250\.0, 750\.0\] mm\)$"):
            envelope.check_path(path, 100.0, 500.0)

    def test_every_box_counts(self):
        """The second of two boxes refuses the move the first lets through."""
        first = KeepOutBox("first", np.array([0.0, 0.0, 0.0]), np.array([10.0, 10.0, 10.0]))
        second = KeepOutBox("second", np.array([-520.0, 150.0, 650.0]), np.array([-480.0, 250.0, 750.0]))
        target = START.copy()
        target[0, 3] += 200.0
        with pytest.raises(EnvelopeViolation, match="keep-out box 'second'"):
            plain_envelope(keep_out=(first, second)).check_move(START, target, 100.0, 500.0)

    def test_from_a_task_file(self):
        """Boxes from YAML: names kept, a missing name numbered, bad entries refused with the entry's index."""
        from skills.robot.safety import keep_out_boxes

        boxes = keep_out_boxes([{"name": "fixture", "min": [0, 0, 0], "max": [1, 1, 1]}, {"min": [0, 0, 0], "max": [2, 2, 2]}])
        assert [b.name for b in boxes] == ["fixture", "keep_out_1"]
        np.testing.assert_array_equal(boxes[1].max_mm, (2.0, 2.0, 2.0))
        with pytest.raises(ValueError, match=r"safety\.keep_out_mm: expected a list of \{name, min, max\}, found \{'min': 1\}"):
            keep_out_boxes({"min": 1})
        with pytest.raises(ValueError, match=r"safety\.keep_out_mm\[1\]: expected a mapping \{name, min, max\}, found 3"):
            keep_out_boxes([{"min": [0, 0, 0], "max": [1, 1, 1]}, 3])
        with pytest.raises(ValueError, match=r"cell\.keep_out_mm\[0\]: expected min < max on every axis, found y: min 1\.0 >= max 1\.0"):
            keep_out_boxes([{"min": [0, 1, 0], "max": [1, 1, 1]}], "cell.keep_out_mm")
        with pytest.raises(ValueError, match=r"unknown key"):
            keep_out_boxes([{"min": [0, 0, 0], "max": [1, 1, 1], "colour": "red"}])


class TestMoveArguments:
    @pytest.mark.parametrize(("index", "name"), [(0, "F2B_current"), (1, "F2B_target")])
    def test_a_bad_transform_is_named(self, index, name):
        poses = [START, START]
        poses[index] = np.ones((3, 4))
        with pytest.raises(ValueError, match=rf"^{name}: expected a homogeneous transformation matrix"):
            plain_envelope().check_move(*poses, 100.0, 500.0)

    def test_a_box_just_past_the_start_is_seen(self):
        """A fixture 5 to 15 mm along a 200 mm move: the first sample along the way (12.5 mm) is in it."""
        box = KeepOutBox("lip", np.array([-595.0, 150.0, 650.0]), np.array([-585.0, 250.0, 750.0]))
        target = START.copy()
        target[0, 3] += 200.0
        with pytest.raises(EnvelopeViolation, match=r"at 6% of the move is inside keep-out box 'lip'"):
            plain_envelope(keep_out=(box,)).check_move(START, target, 100.0, 500.0)


class TestFromATaskFile:
    """The safety block of a task file: keep-out boxes read, every refusal with the file's line and column."""

    TEXT = YAML + "  keep_out_mm:\n    - {name: fixture, min: [-520, 150, 650], max: [-480, 250, 750]}\n    - {min: [0, 0, 0], max: [1, 1, 1]}\n"

    def test_keep_out_boxes_are_read(self):
        envelope = SafetyEnvelope.from_mapping(yamlsource.loads(self.TEXT, "cell.yaml")["safety"])
        assert [box.name for box in envelope.keep_out] == ["fixture", "keep_out_1"]
        np.testing.assert_array_equal(envelope.keep_out[0].min_mm, (-520.0, 150.0, 650.0))
        assert isinstance(envelope.keep_out, tuple)
        np.testing.assert_array_equal(envelope.workspace_min_mm, (-1200.0, -1200.0, 0.0))
        np.testing.assert_array_equal(envelope.workspace_max_mm, (1200.0, 1200.0, 1500.0))

    @pytest.mark.parametrize(("old", "new", "pattern"), [
        ("max: [-480, 250, 750]", "max: [-530, 250, 750]",
         r"cell\.yaml:9:\d+: .*safety\.keep_out_mm\[0\]: expected min < max on every axis, found x: min -520\.0 >= max -530\.0"),
        ("- {min: [0, 0, 0], max: [1, 1, 1]}", "- 7",
         r"cell\.yaml:\d+:\d+: .*safety\.keep_out_mm\[1\]: expected a mapping \{name, min, max\}, found 7"),
        ("- {min: [0, 0, 0], max: [1, 1, 1]}", "- {min: [0, 0, 0], max: [1, 1, 1], size: 3}",
         r"safety\.keep_out_mm\[1\]: unknown key"),
        ("max: [-480, 250, 750]", "max: [-480, 250]", r"safety\.keep_out_mm\[0\]"),
        ("max_speed_mm_s: 250.0", "max_speed_mm_s: -5", r"cell\.yaml:5:\d+: .*safety: key 'max_speed_mm_s': expected a positive number, found -5"),
        ("workspace_mm: {min: [-1200, -1200, 0], max: [1200, 1200, 1500]}",
         "workspace_mm: {min: [-1200, -1200, 0], max: [1200, 1200, 1500], size: 1}", r"safety\.workspace_mm: unknown key"),
        ("workspace_mm: {min: [-1200, -1200, 0], max: [1200, 1200, 1500]}",
         "workspace_mm: {min: [-1200, -1200, 0], max: [1200, 1200]}", r"safety\.workspace_mm"),
        ("tool_point_mm: [0, 0, 150]", "tool_point_mm: [0, 150]", r"safety.*tool_point_mm"),
        ("  max_step_mm: 300\n", "  max_step_mm: 300\n  colour: red\n", r"safety: unknown key"),
    ])
    def test_each_refusal_says_where(self, old, new, pattern):
        assert old in self.TEXT
        with pytest.raises(yamlsource.SourceError, match=pattern):
            SafetyEnvelope.from_mapping(yamlsource.loads(self.TEXT.replace(old, new), "cell.yaml")["safety"])

    def test_a_missing_workspace_names_the_block(self):
        with pytest.raises(yamlsource.SourceError, match=r"safety\b.*workspace_mm"):
            SafetyEnvelope.from_mapping(yamlsource.loads(YAML.replace("  workspace_mm: {min: [-1200, -1200, 0], max: [1200, 1200, 1500]}\n", ""),
                                                         "cell.yaml")["safety"])


class TestBlendedPathChecks:
    """check_blended_path's refusals, each with its exact wording: what, where on the path, the value."""

    # Two 200 mm segments with a right-angle corner, tool pointing down.
    PATH = (START @ from_rotvec((0.0, 0.0, 0.0), (200.0, 0.0, 0.0)), START @ from_rotvec((0.0, 0.0, 0.0), (200.0, 200.0, 0.0)))

    def check(self, envelope, poses=PATH, speed=100.0, acc=500.0, blend=20.0, start=START):
        envelope.check_blended_path(start, list(poses), speed, acc, blend)

    def test_an_ordinary_path_passes(self, envelope):
        self.check(envelope)

    @pytest.mark.parametrize(("speed", "acc", "message"), [
        (251.0, 500.0, r"speed 251\.000 mm/s exceeds max_speed_mm_s 250\.000 mm/s"),
        (0.0, 500.0, r"expected a positive finite speed, got 0\.0"),
        (100.0, 1201.0, r"acceleration 1201\.000 mm/s\^2 exceeds max_acc_mm_s2 1200\.000 mm/s\^2"),
        (100.0, 0.0, r"expected a positive finite acceleration, got 0\.0"),
    ])
    def test_speed_and_acceleration(self, envelope, speed, acc, message):
        with pytest.raises(EnvelopeViolation, match=rf"^safety envelope: {message}$"):
            self.check(envelope, speed=speed, acc=acc)

    def test_each_segment_is_held_to_the_step_limits_by_its_number(self, envelope):
        """A second segment of 320 mm, or one turning 31 deg, is refused as segment 2 (the first passes)."""
        long = (self.PATH[0], START @ from_rotvec((0.0, 0.0, 0.0), (200.0, 320.0, 0.0)))
        with pytest.raises(EnvelopeViolation, match=r"^safety envelope: segment 2 translation 320\.000 mm exceeds max_step_mm 300\.000 mm$"):
            self.check(envelope, long)
        turned = (self.PATH[0], START @ from_rotvec((0.0, 0.0, math.radians(31.0)), (200.0, 200.0, 0.0)))
        with pytest.raises(EnvelopeViolation, match=r"^safety envelope: segment 2 rotation 31\.000 deg exceeds max_step_deg 30\.000 deg$"):
            self.check(envelope, turned)
        three = (*self.PATH, START @ from_rotvec((0.0, 0.0, 0.0), (0.0, 200.0, 0.0)), START @ from_rotvec((0.0, 0.0, 0.0), (0.0, 520.0, 0.0)))
        with pytest.raises(EnvelopeViolation, match=r"^safety envelope: segment 4 translation 320\.000 mm exceeds max_step_mm 300\.000 mm$"):
            self.check(envelope, three)

    def test_a_bad_pose_is_named_by_its_place(self, envelope):
        bad = np.eye(4)
        bad[3, 3] = 2.0
        with pytest.raises(ValueError, match=r"^path pose 2: expected last row \(0, 0, 0, 1\)"):
            self.check(envelope, (self.PATH[0], bad))
        with pytest.raises(ValueError, match=r"^F2B_current: expected last row \(0, 0, 0, 1\)"):
            self.check(envelope, start=bad)

    def test_a_keep_out_box_says_how_far_along_the_path(self, envelope):
        """A box over the second segment's middle: refused at about 75 % of the whole path, flange first."""
        middle = (self.PATH[0][:3, 3] + self.PATH[1][:3, 3]) / 2.0
        boxed = SafetyEnvelope(envelope.workspace_min_mm, envelope.workspace_max_mm, envelope.max_step_mm, envelope.max_step_rad,
                               envelope.max_speed_mm_s, envelope.max_acc_mm_s2, envelope.tool_point_mm,
                               (KeepOutBox("clamp", middle - 5.0, middle + 5.0),))
        with pytest.raises(EnvelopeViolation) as refused:
            self.check(boxed)
        match = re.fullmatch(r"safety envelope: flange \(-400\.0, -?[\d.]+, 700\.0\) mm at (\d+)% of the blended path is inside "
                             r"keep-out box 'clamp' \(\[.*\] to \[.*\] mm\)", str(refused.value))
        assert match is not None, str(refused.value)
        assert 70 <= int(match.group(1)) <= 80


class TestForceModeChecks:
    """check_force_mode and check_wrench: each limit by name, with its value and the value found."""

    @pytest.mark.parametrize(("args", "message"), [
        ((251.0, 10.0, 50.0, 5.0), r"force-mode speed 251\.000 mm/s exceeds max_speed_mm_s 250\.000 mm/s"),
        ((0.0, 10.0, 50.0, 5.0), r"expected a positive finite force-mode speed, got 0\.0"),
        ((5.0, 10.0, 101.0, 5.0), r"force limit 101\.000 N exceeds max_force_n 100\.000 N"),
        ((5.0, 10.0, 0.0, 5.0), r"expected a positive finite force limit, got 0\.0"),
        ((5.0, 10.0, 50.0, 10.5), r"torque limit 10\.500 N m exceeds max_torque_nm 10\.000 N m"),
        ((5.0, 10.0, 50.0, 0.0), r"expected a positive finite torque limit, got 0\.0"),
        ((5.0, 0.0, 50.0, 5.0), r"expected a positive finite push, got 0\.0"),
        ((5.0, 50.0, 50.0, 5.0), r"push 50\.000 N must stay below the force limit 50\.000 N"),
        ((5.0, 60.0, 50.0, 5.0), r"push 60\.000 N exceeds the force limit 50\.000 N"),
    ])
    def test_force_mode_refusals(self, envelope, args, message):
        with pytest.raises(EnvelopeViolation, match=rf"^safety envelope: {message}$"):
            envelope.check_force_mode(*args)

    def test_force_mode_within_the_limits_passes(self, envelope):
        envelope.check_force_mode(250.0, 49.9, 100.0, 10.0)

    @pytest.mark.parametrize(("wrench", "message"), [
        ([30.0, 40.0, 0.1, 0, 0, 0], r"tool force 50\.0 N exceeds the force limit 50\.0 N"),
        ([0, 0, np.nan, 0, 0, 0], r"tool force nan N exceeds the force limit 50\.0 N"),
        ([0, 0, 0, 3.0, 4.0, 0.01], r"tool torque 5\.00 N m exceeds the torque limit 5\.00 N m"),
        ([0, 0, 0, 0, 0, np.inf], r"tool torque inf N m exceeds the torque limit 5\.00 N m"),
    ])
    def test_wrench_refusals(self, wrench, message):
        with pytest.raises(EnvelopeViolation, match=rf"^safety envelope: {message}$"):
            SafetyEnvelope.check_wrench(wrench, 50.0, 5.0)

    def test_a_wrench_at_the_limits_passes(self):
        """At the limit is not above it: force and torque exactly at their limits pass."""
        SafetyEnvelope.check_wrench([30.0, 40.0, 0.0, 3.0, 4.0, 0.0], 50.0, 5.0)
