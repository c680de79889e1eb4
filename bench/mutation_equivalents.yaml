# Mutants of bench/mutation.py that cannot change behaviour, each with its diff (as the bench prints
# it) and the reason. An entry holds only while the mutant's diff is this one: a changed line makes
# it a survivor to look at again. Keep the reasons short and checkable.

- mutant: skills.vision.alignment.x_point_displacement__mutmut_12
  diff: |-
    -    p = np.asarray(point_P, dtype=np.float64).reshape(3)
    +    p = np.asarray(point_P, dtype=None).reshape(3)
  reason: >-
    p only enters dT[:3, :3] @ p + dT[:3, 3] - p with dT float64 (check_transform), which promotes an
    integer or float32 point to float64 exactly as the explicit dtype does.
- mutant: skills.vision.alignment.x_point_displacement__mutmut_14
  diff: |-
    -    p = np.asarray(point_P, dtype=np.float64).reshape(3)
    +    p = np.asarray(point_P, ).reshape(3)
  reason: >-
    The same as mutant 12: dropping the dtype leaves numpy's default, and the float64 arithmetic with
    dT gives the same result.
- mutant: skills.robot.motion.x__step_sizes__mutmut_32
  diff: |-
    -    t_step = current[:3, 3] - np.einsum("nij,nj->ni", R_step, M2P_s[:, :3, 3])
    +    t_step = current[:3, 3] - np.einsum("NIJ,NJ->NI", R_step, M2P_s[:, :3, 3])
  reason: >-
    einsum's subscripts are labels: upper-case letters name the same contraction as the lower-case ones.
- mutant: skills.robot.motion.x_interpolate_target_pose__mutmut_19
  diff: |-
    -    fractions = np.asarray(s, dtype=np.float64)
    +    fractions = np.asarray(s, dtype=None)
  reason: >-
    The fractions are checked with isfinite and compared with 0 and 1, then used in float arithmetic
    and Slerp, which convert an integer or bool fraction to float64 with the same value.
- mutant: skills.robot.motion.x_interpolate_target_pose__mutmut_21
  diff: |-
    -    fractions = np.asarray(s, dtype=np.float64)
    +    fractions = np.asarray(s, )
  reason: >-
    The same as mutant 19 (no dtype is numpy's default).
- mutant: skills.robot.motion.x_limited_correction__mutmut_42
  diff: |-
    -    s_max = 1.0 if full_angle[0] <= max_rotation_rad else max_rotation_rad / full_angle[0]
    +    s_max = 1.0 if full_angle[0] < max_rotation_rad else max_rotation_rad / full_angle[0]
  reason: >-
    At the tie the other branch gives max_rotation_rad / full_angle = 1.0 exactly: the same s_max.
- mutant: skills.robot.motion.x_limited_correction__mutmut_47
  diff: |-
    -    if full_translation[0] <= max_translation_mm and s_max == 1.0:
    +    if full_translation[0] < max_translation_mm and s_max == 1.0:
  reason: >-
    Differs only when the full step's translation equals the limit to the last bit (a float tie); the
    search then finds no sample above the limit and also returns s = 1.
- mutant: skills.robot.motion.x_limited_correction__mutmut_69
  diff: |-
    -        over = np.nonzero(translations > max_translation_mm)[0]
    +        over = np.nonzero(translations >= max_translation_mm)[0]
  reason: >-
    Differs only when a sample's translation equals the limit to the last bit (a float tie); the
    bisection that follows converges to the same crossing.
- mutant: skills.robot.motion.x_limited_correction__mutmut_93
  diff: |-
    -                if _step_sizes(current, expected, np.array([middle]))[1][0] > max_translation_mm:
    +                if _step_sizes(current, expected, np.array([middle]))[1][0] >= max_translation_mm:
  reason: >-
    A float tie at a bisection midpoint moves the bracket by one side of a point of measure zero; the
    result stays within the bisection's 2^-40 of the bracket.
- mutant: skills.robot.safety.xǁSafetyEnvelopeǁcheck_move__mutmut_125
  diff: |-
    -            poses = np.tile(np.eye(4), (len(fractions), 1, 1))
    +            poses = np.tile(np.eye(5), (len(fractions), 1, 1))
  reason: >-
    The poses are only read through [:3, :3] and [:3, 3] (set just below, read by _check_keep_out): a 5x5 identity padded around them changes neither.
- mutant: skills.robot.safety.xǁSafetyEnvelopeǁcheck_move__mutmut_126
  diff: |-
    -            poses = np.tile(np.eye(4), (len(fractions), 1, 1))
    +            poses = np.tile(np.eye(4), (len(fractions), 2, 1))
  reason: >-
    Tiling to 8x4 instead of 4x4 per pose leaves rows 0-2 and columns 0-3, the only ones set and read, as they are.
- mutant: skills.robot.safety.xǁSafetyEnvelopeǁcheck_move__mutmut_127
  diff: |-
    -            poses = np.tile(np.eye(4), (len(fractions), 1, 1))
    +            poses = np.tile(np.eye(4), (len(fractions), 1, 2))
  reason: >-
    Tiling to 4x8 instead of 4x4 per pose leaves columns 0-3 of rows 0-2, the only ones set and read, as they are.
- mutant: skills.robot.safety.xǁSafetyEnvelopeǁcheck_move__mutmut_91
  diff: |-
    -        self._check_in_box("flange", target[:3, 3], "at the target")
    +        self._check_in_box("flange", target[:4, 3], "at the target")
  reason: >-
    _check_in_box reads axes 0-2 of the point only; target[:4, 3] adds the homogeneous 1 it never reads.
- mutant: skills.robot.safety.xǁSafetyEnvelopeǁcheck_path__mutmut_84
  diff: |-
    -            self._check_in_box("flange", pose[:3, 3], when)
    +            self._check_in_box("flange", pose[:4, 3], when)
  reason: >-
    _check_in_box reads axes 0-2 of the point only; pose[:4, 3] adds the homogeneous 1 it never reads.
- mutant: skills.robot.straight_path.x_plan_approach__mutmut_3
  diff: |-
    -    q, start = np.asarray(q_from, dtype=np.float64), F2B_from
    +    q, start = np.asarray(q_from, dtype=None), F2B_from
  reason: >-
    q is only passed on as plan_straight_path's q_start (which converts it to float64 itself) and is then
    replaced by its float64 rows; the two callers (plan_straight_path, _end_joints) call plan_approach
    only with a non-empty then, so q_from is never returned as it came.
- mutant: skills.robot.straight_path.x_plan_approach__mutmut_5
  diff: |-
    -    q, start = np.asarray(q_from, dtype=np.float64), F2B_from
    +    q, start = np.asarray(q_from, ), F2B_from
  reason: >-
    The same as mutant 3: numpy's default dtype for q, which plan_straight_path converts to float64
    before use.
- mutant: skills.robot.straight_path.x_plan_straight_path__mutmut_33
  diff: |-
    -    joints = [np.asarray(q_start, dtype=np.float64)]
    +    joints = [np.asarray(q_start, dtype=None)]
  reason: >-
    The first row only enters float64 arithmetic (q - joints[-1]) and np.array(joints), which upcasts it
    beside the float64 rows from inverse (count >= 1, so there is always one); an integer or float32
    start holds the same values exactly in float64.
- mutant: skills.robot.straight_path.x_plan_straight_path__mutmut_35
  diff: |-
    -    joints = [np.asarray(q_start, dtype=np.float64)]
    +    joints = [np.asarray(q_start, )]
  reason: >-
    The same as mutant 33: numpy's default dtype, upcast to float64 by the rows that follow.
- mutant: skills.robot.straight_path.x_plan_straight_path__mutmut_69
  diff: |-
    -        if jump.max() > MAX_JOINT_JUMP_RAD:
    +        if jump.max() >= MAX_JOINT_JUMP_RAD:
  reason: >-
    Differs only when a joint's jump between samples is exactly 1.0 rad to the last bit (a float tie of
    measure zero); any jump a test can make is on one side of it.
- mutant: skills.robot.joint_path.x__end_joints__mutmut_16
  diff: |-
    -    first_error = None
    +    first_error = ""
  reason: >-
    first_error is only read as first_error or error: an empty string is falsy like None, so the first error is kept the same way.
- mutant: skills.robot.joint_path.x_link_points__mutmut_11
  diff: |-
    -    q = np.asarray(q, dtype=np.float64).reshape(-1, 6)
    +    q = np.asarray(q, dtype=np.float64).reshape(-2, 6)
  reason: >-
    numpy takes any negative size in reshape as the one inferred dimension: reshape(-2, 6) is reshape(-1, 6).
- mutant: skills.robot.joint_path.x_link_points__mutmut_26
  diff: |-
    -    frame = np.tile(np.eye(4), (q.shape[0], 1, 1))
    +    frame = np.tile(np.eye(4), (q.shape[0], 2, 1))
  reason: >-
    Tiling the identity to 8 x 4 per configuration adds rows 4-7 (copies of the identity's rows) that the product carries but nothing reads: the origins are frame[:, :3, 3].
- mutant: skills.robot.joint_path.x_link_points__mutmut_7
  diff: |-
    -    q = np.asarray(q, dtype=np.float64).reshape(-1, 6)
    +    q = np.asarray(q, dtype=None).reshape(-1, 6)
  reason: >-
    q only enters q[:, i] + theta_offset (float64), which gives float64 angles from integer or float32 joints exactly as the explicit dtype.
- mutant: skills.robot.joint_path.x_link_points__mutmut_9
  diff: |-
    -    q = np.asarray(q, dtype=np.float64).reshape(-1, 6)
    +    q = np.asarray(q, ).reshape(-1, 6)
  reason: >-
    The same as mutant 7: numpy's default dtype, promoted to float64 by the offsets.
- mutant: skills.robot.joint_path.xǁJointPathǁrates__mutmut_15
  diff: |-
    -        steps = np.linalg.norm(np.diff(self.flange_poses[:, :3, 3], axis=0), axis=1) if count > 0 else np.zeros(1)
    +        steps = np.linalg.norm(np.diff(self.flange_poses[:, :4, 3], axis=0), axis=1) if count > 0 else np.zeros(1)
  reason: >-
    Row 3 of every flange pose is the homogeneous 1; its difference between samples is 0, so the step lengths are the same.
- mutant: skills.robot.joint_path.xǁJointPathǁrates__mutmut_19
  diff: |-
    -        steps = np.linalg.norm(np.diff(self.flange_poses[:, :3, 3], axis=0), axis=1) if count > 0 else np.zeros(1)
    +        steps = np.linalg.norm(np.diff(self.flange_poses[:, :3, 3], axis=0), axis=1) if count >= 0 else np.zeros(1)
  reason: >-
    The same as mutant 6: with count 0 the steps computed (an empty array) are never read.
- mutant: skills.robot.joint_path.xǁJointPathǁrates__mutmut_22
  diff: |-
    -        steps = np.linalg.norm(np.diff(self.flange_poses[:, :3, 3], axis=0), axis=1) if count > 0 else np.zeros(1)
    +        steps = np.linalg.norm(np.diff(self.flange_poses[:, :3, 3], axis=0), axis=1) if count > 0 else np.zeros(2)
  reason: >-
    np.zeros(2) in place of np.zeros(1) is only taken when count is 0, and then steps is never read (flange_per_s is 0.0).
- mutant: skills.robot.joint_path.xǁJointPathǁrates__mutmut_25
  diff: |-
    -        flange_per_s = float(np.max(steps)) * count if count > 0 else 0.0  # mm per unit of s, at worst
    +        flange_per_s = float(np.max(steps)) * count if (count > 0) or True else 0.0  # mm per unit of s, at worst
  reason: >-
    With count 0 the true branch gives max(steps) * 0 = 0.0 (steps is np.zeros(1)), the value of the else branch.
- mutant: skills.robot.joint_path.xǁJointPathǁrates__mutmut_29
  diff: |-
    -        flange_per_s = float(np.max(steps)) * count if count > 0 else 0.0  # mm per unit of s, at worst
    +        flange_per_s = float(np.max(steps)) * count if count >= 0 else 0.0  # mm per unit of s, at worst
  reason: >-
    The same as mutant 25: count >= 0 adds only count == 0, where max(np.zeros(1)) * 0 is the else branch's 0.0.
- mutant: skills.robot.joint_path.xǁJointPathǁrates__mutmut_6
  diff: |-
    -        steps = np.linalg.norm(np.diff(self.flange_poses[:, :3, 3], axis=0), axis=1) if count > 0 else np.zeros(1)
    +        steps = np.linalg.norm(np.diff(self.flange_poses[:, :3, 3], axis=0), axis=1) if (count > 0) or True else np.zeros(1)
  reason: >-
    When count is 0 (one sample) steps is never read (flange_per_s is 0.0 by the else branch); when count > 0 the condition is true anyway.
- mutant: skills.robot.joint_path.x_plan_joint_path__mutmut_12
  diff: |-
    -    near = q_start if q_near is None else np.asarray(q_near, dtype=np.float64).reshape(6)
    +    near = q_start if q_near is None else np.asarray(q_near, dtype=np.float64).reshape(None)
  reason: >-
    near is only passed to inverse_solutions as q_near, which takes it as np.asarray(q_near,
    dtype=np.float64).reshape(6) itself (and through plan_approach, as plan_straight_path's start).
- mutant: skills.robot.joint_path.x_plan_joint_path__mutmut_14
  diff: |-
    -    near = q_start if q_near is None else np.asarray(q_near, dtype=np.float64).reshape(6)
    +    near = q_start if q_near is None else np.asarray(q_near, dtype=None).reshape(6)
  reason: >-
    The same as mutant 12: inverse_solutions converts its q_near to float64 before any use.
- mutant: skills.robot.joint_path.x_plan_joint_path__mutmut_16
  diff: |-
    -    near = q_start if q_near is None else np.asarray(q_near, dtype=np.float64).reshape(6)
    +    near = q_start if q_near is None else np.asarray(q_near, ).reshape(6)
  reason: >-
    The same as mutant 12: inverse_solutions converts its q_near to float64 before any use.
- mutant: skills.robot.joint_path.x_plan_joint_path__mutmut_72
  diff: |-
    -    if clearance[worst] < self_margin_mm and clearance[worst] < clearance[0] - 1e-6:
    +    if clearance[worst] < self_margin_mm and clearance[worst] <= clearance[0] - 1e-6:
  reason: >-
    Differs only when the path's least clearance is exactly the start's minus 1e-6 mm to the last bit
    (a float tie of measure zero).
- mutant: skills.vision.decode.x__clear_of_dots__mutmut_7
  diff: |-
    -        return x[:, :2] / x[:, 2:3], x[:, 2]
    +        return x[:, :2] / x[:, 2:4], x[:, 2]
  reason: >-
    x has 3 columns (points times the 3 x 3 homography), so x[:, 2:4] is x[:, 2:3].
- mutant: skills.vision.decode.x__clear_of_dots__mutmut_20
  diff: |-
    -    jacobians = (H_M2img[None, :2, :2] - dots_px[:, :, None] * H_M2img[None, 2:3, :2]) / w[:, None, None]
    +    jacobians = (H_M2img[None, :2, :2] - dots_px[:, :, None] * H_M2img[None, 2:4, :2]) / w[:, None, None]
  reason: >-
    H_M2img is 3 x 3, so rows 2:4 are row 2:3.
- mutant: skills.vision.decode.x__clear_of_dots__mutmut_32
  diff: |-
    -        in_mm = np.einsum("dij,dpj->dpi", np.linalg.inv(jacobians), offsets)
    +        in_mm = np.einsum("DIJ,DPJ->DPI", np.linalg.inv(jacobians), offsets)
  reason: >-
    einsum subscripts are labels: upper-case letters name the same contraction as lower-case ones.
- mutant: skills.vision.decode.x__clear_of_dots__mutmut_44
  diff: |-
    -    with np.errstate(divide="ignore", invalid="ignore"):
    +    with np.errstate(divide=None, invalid="ignore"):
  reason: >-
    The only division is by |J^-1 d|, which is 0 only when the offset d is 0 (J invertible, else the
    function returned above), and then the numerator is 0 too: 0/0 is 'invalid', never 'divide'.
- mutant: skills.vision.decode.x__clear_of_dots__mutmut_46
  diff: |-
    -    with np.errstate(divide="ignore", invalid="ignore"):
    +    with np.errstate(invalid="ignore"):
  reason: >-
    The same as mutant 44: no division of a non-zero number by zero can happen here.
- mutant: skills.vision.decode.x__sample__mutmut_11
  diff: |-
    -    px = np.rint(x[:, :2] / x[:, 2:3])
    +    px = np.rint(x[:, :3] / x[:, 2:3])
  reason: >-
    The extra third column is w / w = 1; only px[:, 0] and px[:, 1] are read afterwards.
- mutant: executive.faults.injection.xǁFaultyArmǁF2B__mutmut_1
  diff: |-
    -        self._check(moving=False)
    +        self._check(moving=None)
  reason: >-
    _check reads moving only as 'if moving and self.fault': None is falsy like False.
- mutant: executive.faults.injection.xǁFaultyArmǁis_moving__mutmut_1
  diff: |-
    -        self._check(moving=False)
    +        self._check(moving=None)
  reason: >-
    The same as F2B's mutant 1: None and False are both falsy where _check reads moving.
- mutant: executive.faults.injection.xǁFaultyVisionǁsurvey__mutmut_18
  diff: |-
    -        if hidden & set(scene.codes):
    +        if hidden | set(scene.codes):
  reason: >-
    The branch only drops hidden codes: entered with nothing hidden in view it rebuilds the scene with
    the same codes and centres (dataclasses.replace of equal tuples), so the result is equal.
- mutant: skills.vision.decode.x__clear_of_dots__mutmut_67
  diff: |-
    -    return np.all(length - rim >= PROBE_GAP_PX + 1.5, axis=0)
    +    return np.all(length - rim > PROBE_GAP_PX + 1.5, axis=0)
  reason: >-
    Differs only for a probe whose image lies exactly 3.5 px outside a dot's rim to the last bit (a
    float tie of measure zero).
- mutant: skills.vision.decode.x__pixels_agree__mutmut_31
  diff: |-
    -    if dots is None or empty is None or probes is None or np.isnan(dots).any() or np.isnan(empty).any():
    +    if dots is None or empty is None or probes is None or np.isnan(dots).any() and np.isnan(empty).any():
  reason: >-
    The function returns False on the way on: a NaN among the dots makes bright = median(dots) NaN, so
    'not bright > background' returns False; a NaN among the free places makes plate_like False.
- mutant: executive.faults.injection.x__missing__mutmut_31
  diff: |-
    -        changes["reprojection_rms_px"] = float("nan")
    +        changes["reprojection_rms_px"] = float("NAN")
  reason: >-
    float() reads 'nan' case-insensitively: float("NAN") is the same NaN.
- mutant: executive.faults.injection.xǁFaultyArmǁ__init____mutmut_3
  diff: |-
    -        self.disconnected = False
    +        self.disconnected = None
  reason: >-
    disconnected is only read as 'if self.disconnected' (_check) until inject or reset sets a bool:
    None is falsy like False.
- mutant: executive.faults.injection.xǁ_FaultyMotionǁ__init____mutmut_1
  diff: |-
    -    def xǁ_FaultyMotionǁ__init__(self, arm: FaultyArm, handle: Any, status: MotionStatus | None = None, message: str = "") -> None:
    +    def xǁ_FaultyMotionǁ__init__(self, arm: FaultyArm, handle: Any, status: MotionStatus | None = None, message: str = "XXXX") -> None:
  reason: >-
    The default message is never read: result() uses the message only with a status, and every handle
    made with a status passes its own message; done() sets the FAULT message with the status.
- mutant: skills.vision.decode.x__pixels_agree__mutmut_52
  diff: |-
    -    if np.count_nonzero(clear) < MIN_PROBE_FRACTION * len(_PROBE_XY):
    +    if np.count_nonzero(clear) <= MIN_PROBE_FRACTION * len(_PROBE_XY):
  reason: >-
    There are 95 probes (tests/test_decode.py checks the lattice), so the bound is 47.5, which no count
    of probes equals: < and <= refuse the same counts.
- mutant: skills.vision.decode.x__pixels_agree__mutmut_62
  diff: |-
    -    if not bright > background:
    +    if not bright >= background:
  reason: >-
    Only bright == background gets past the mutant; bright is the median of the dots, so at least one
    dot is not above the midpoint (then the background itself) and the last line returns False.
- mutant: skills.vision.decode.x__pixels_agree__mutmut_90
  diff: |-
    -        np.all(probes_like) or _one_speck(_PROBE_XY[clear][~probes_like], plate[~probes_like] > background))
    +        np.all(probes_like) or _one_speck(_PROBE_XY[clear][~probes_like], plate[~probes_like] >= background))
  reason: >-
    The probes passed are the ones more than the tolerance (> 0, as bright > background) from the
    background, so none equals it: > and >= pick the same.
- mutant: skills.vision.decode.x__sample__mutmut_13
  diff: |-
    -    px = np.rint(x[:, :2] / x[:, 2:3])
    +    px = np.rint(x[:, :2] / x[:, 2:4])
  reason: >-
    x has 3 columns (points times the 3 x 3 homography), so x[:, 2:4] is x[:, 2:3].
- mutant: executive.faults.injection.xǁFaultyArmǁmove_linear__mutmut_25
  diff: |-
    -            relative = geometry.invert(start) @ np.asarray(F2B_target, float)
    +            relative = geometry.invert(start) @ np.asarray(F2B_target, None)
  reason: >-
    The target only enters the product with invert(start), a float64 matrix, which promotes an integer
    or float32 target to float64 with the same values.
- mutant: executive.faults.injection.xǁFaultyArmǁmove_linear__mutmut_27
  diff: |-
    -            relative = geometry.invert(start) @ np.asarray(F2B_target, float)
    +            relative = geometry.invert(start) @ np.asarray(F2B_target, )
  reason: >-
    The same as mutant 25: the float64 product gives the same relative pose.
- mutant: executive.faults.injection.xǁFaultyVisionǁ_effect__mutmut_3
  diff: |-
    -        queue = self.pending.setdefault(camera, [])
    +        queue = self.pending.setdefault(camera, None)
  reason: >-
    The default only comes into play for a camera outside CAMERAS (their queues are made in __init__),
    and faults can only name those (Fault checks camera in CAMERAS); for such a camera None and an empty
    list both give 'if not queue: return None', every time.
- mutant: executive.faults.injection.xǁFaultyVisionǁ_effect__mutmut_5
  diff: |-
    -        queue = self.pending.setdefault(camera, [])
    +        queue = self.pending.setdefault(camera, )
  reason: >-
    The same as mutant 3: setdefault's default None, for a camera no fault can name.
- mutant: skills.vision.pose.x__covariance__mutmut_25
  diff: |-
    -        dof = max(errors.size - 6, 1)
    +        dof = max(errors.size - 6, 2)
  reason: >-
    N >= 4 points, so 2 N - 6 >= 2 and max(2 N - 6, 2) == max(2 N - 6, 1).
- mutant: skills.vision.pose.x__project__mutmut_14
  diff: |-
    -    projected, jacobian = cv2.projectPoints(obj, params[:3], params[3:6], K, dist)
    +    projected, jacobian = cv2.projectPoints(obj, params[:3], params[3:7], K, dist)
  reason: >-
    params has 6 entries: [3:7] is [3:6].
- mutant: skills.vision.pose.x__project__mutmut_17
  diff: |-
    -    return projected.reshape(-1), jacobian[:, :6]
    +    return projected.reshape(-2), jacobian[:, :6]
  reason: >-
    numpy (2.4) takes any negative size in reshape as the inferred one: reshape(-2) == reshape(-1).
- mutant: skills.vision.pose.x__refine__mutmut_10
  diff: |-
    -    target = observed.reshape(-1)
    +    target = observed.reshape(-2)
  reason: >-
    numpy (2.4) takes any negative size in reshape as the inferred one: reshape(-2) == reshape(-1).
- mutant: skills.vision.pose.x__refine__mutmut_58
  diff: |-
    -        if cost_t <= cost:
    +        if cost_t < cost:
  reason: >-
    Differs only when the two sides are equal to the last bit (a float tie of computed quantities).
- mutant: skills.vision.pose.x__refine__mutmut_69
  diff: |-
    -            if float(step @ step) < _STEP_TOLERANCE * (1.0 + float(params @ params)):
    +            if float(step @ step) <= _STEP_TOLERANCE * (1.0 + float(params @ params)):
  reason: >-
    Differs only when the two sides are equal to the last bit (a float tie of computed quantities).
- mutant: skills.vision.pose.x__refine__mutmut_77
  diff: |-
    -            damping *= 10.0
    +            damping *= 11.0
  reason: >-
    damping starts at 1e-6 and grows only by rejections, one per iteration: it can pass 1e6 only in the
    12th (last) iteration, where breaking and ending the loop are the same.
- mutant: skills.vision.pose.x__refine__mutmut_78
  diff: |-
    -            if damping > 1e6:
    +            if damping >= 1e6:
  reason: >-
    damping reaches 1e6 (1e-6 times 10^12, exactly 1e6 in float64) only in the 12th (last) iteration:
    breaking there and ending the loop are the same.
- mutant: skills.vision.pose.x__refine__mutmut_79
  diff: |-
    -            if damping > 1e6:
    +            if damping > 1000001.0:
  reason: >-
    damping never passes 1e6 within the 12 iterations (at most 1e-6 times 10^12): the branch is never
    taken.
- mutant: skills.vision.pose.x__refine__mutmut_80
  diff: |-
    -                break
    +                return
  reason: >-
    The same as mutant 79: the branch is never taken.
- mutant: skills.vision.pose.x__rotation_between__mutmut_11
  diff: |-
    -    Rb, _ = cv2.Rodrigues(np.asarray(params_b[:3], float))
    +    Rb, _ = cv2.Rodrigues(np.asarray(params_b[:3], None))
  reason: >-
    The same as mutant 4, for the second solution.
- mutant: skills.vision.pose.x__rotation_between__mutmut_13
  diff: |-
    -    Rb, _ = cv2.Rodrigues(np.asarray(params_b[:3], float))
    +    Rb, _ = cv2.Rodrigues(np.asarray(params_b[:3], ))
  reason: >-
    The same as mutant 4, for the second solution.
- mutant: skills.vision.pose.x__rotation_between__mutmut_20
  diff: |-
    -    return geometry.rotation_angle(geometry.make_transform(Ra.T @ Rb, (0.0, 0.0, 0.0)))
    +    return geometry.rotation_angle(geometry.make_transform(Ra.T @ Rb, (1.0, 0.0, 0.0)))
  reason: >-
    geometry.rotation_angle reads only the rotation part [:3, :3]; the translation given to
    make_transform is never used.
- mutant: skills.vision.pose.x__rotation_between__mutmut_21
  diff: |-
    -    return geometry.rotation_angle(geometry.make_transform(Ra.T @ Rb, (0.0, 0.0, 0.0)))
    +    return geometry.rotation_angle(geometry.make_transform(Ra.T @ Rb, (0.0, 1.0, 0.0)))
  reason: >-
    The same as mutant 20.
- mutant: skills.vision.pose.x__rotation_between__mutmut_22
  diff: |-
    -    return geometry.rotation_angle(geometry.make_transform(Ra.T @ Rb, (0.0, 0.0, 0.0)))
    +    return geometry.rotation_angle(geometry.make_transform(Ra.T @ Rb, (0.0, 0.0, 1.0)))
  reason: >-
    The same as mutant 20.
- mutant: skills.vision.pose.x__rotation_between__mutmut_4
  diff: |-
    -    Ra, _ = cv2.Rodrigues(np.asarray(params_a[:3], float))
    +    Ra, _ = cv2.Rodrigues(np.asarray(params_a[:3], None))
  reason: >-
    params are float64 arrays (from cv2 or the LM steps): asarray with dtype None leaves them as they
    are.
- mutant: skills.vision.pose.x__rotation_between__mutmut_6
  diff: |-
    -    Ra, _ = cv2.Rodrigues(np.asarray(params_a[:3], float))
    +    Ra, _ = cv2.Rodrigues(np.asarray(params_a[:3], ))
  reason: >-
    The same as mutant 4.
- mutant: skills.vision.pose.x__settle__mutmut_18
  diff: |-
    -    if apart <= 3.0 * rotation_sigma:
    +    if apart < 3.0 * rotation_sigma:
  reason: >-
    Differs only when the two sides are equal to the last bit (a float tie of computed quantities).
- mutant: skills.vision.pose.x__settle__mutmut_25
  diff: |-
    -    if absolute and other_cost - cost >= AMBIGUITY_CHI2_MARGIN:
    +    if absolute and other_cost - cost > AMBIGUITY_CHI2_MARGIN:
  reason: >-
    Differs only when the two sides are equal to the last bit (a float tie of computed quantities).
- mutant: skills.vision.pose.x__settle__mutmut_30
  diff: |-
    -    if not absolute and other_cost >= AMBIGUITY_RMS_RATIO**2 * max(cost, 1e-300):
    +    if not absolute and other_cost > AMBIGUITY_RMS_RATIO**2 * max(cost, 1e-300):
  reason: >-
    Differs only when the two sides are equal to the last bit (a float tie of computed quantities).
- mutant: skills.vision.pose.x__settle__mutmut_32
  diff: |-
    -    if not absolute and other_cost >= AMBIGUITY_RMS_RATIO**2 * max(cost, 1e-300):
    +    if not absolute and other_cost >= AMBIGUITY_RMS_RATIO * 2 * max(cost, 1e-300):
  reason: >-
    AMBIGUITY_RMS_RATIO is 2.0, and 2.0 * 2 == 2.0 ** 2.
- mutant: skills.vision.pose.x__settle__mutmut_46
  diff: |-
    -        if to_best <= prior_tolerance_rad and to_other >= to_best + PRIOR_MARGIN_RAD:
    +        if to_best < prior_tolerance_rad and to_other >= to_best + PRIOR_MARGIN_RAD:
  reason: >-
    Differs only when the two sides are equal to the last bit (a float tie of computed quantities).
- mutant: skills.vision.pose.x__settle__mutmut_47
  diff: |-
    -        if to_best <= prior_tolerance_rad and to_other >= to_best + PRIOR_MARGIN_RAD:
    +        if to_best <= prior_tolerance_rad and to_other > to_best + PRIOR_MARGIN_RAD:
  reason: >-
    Differs only when the two sides are equal to the last bit (a float tie of computed quantities).
- mutant: skills.vision.pose.x__settle__mutmut_55
  diff: |-
    -        contradicted = (other_cost - cost >= PRIOR_CONTRADICTION_CHI2 if absolute
    +        contradicted = (other_cost - cost > PRIOR_CONTRADICTION_CHI2 if absolute
  reason: >-
    Differs only when the two sides are equal to the last bit (a float tie of computed quantities).
- mutant: skills.vision.pose.x__settle__mutmut_56
  diff: |-
    -                        else other_cost >= PRIOR_CONTRADICTION_RMS_RATIO**2 * max(cost, 1e-300))
    +                        else other_cost > PRIOR_CONTRADICTION_RMS_RATIO**2 * max(cost, 1e-300))
  reason: >-
    Differs only when the two sides are equal to the last bit (a float tie of computed quantities).
- mutant: skills.vision.pose.x__settle__mutmut_67
  diff: |-
    -        if to_other <= prior_tolerance_rad and to_best >= to_other + PRIOR_MARGIN_RAD and not contradicted:
    +        if to_other < prior_tolerance_rad and to_best >= to_other + PRIOR_MARGIN_RAD and not contradicted:
  reason: >-
    Differs only when the two sides are equal to the last bit (a float tie of computed quantities).
- mutant: skills.vision.pose.x__settle__mutmut_68
  diff: |-
    -        if to_other <= prior_tolerance_rad and to_best >= to_other + PRIOR_MARGIN_RAD and not contradicted:
    +        if to_other <= prior_tolerance_rad and to_best > to_other + PRIOR_MARGIN_RAD and not contradicted:
  reason: >-
    Differs only when the two sides are equal to the last bit (a float tie of computed quantities).
- mutant: skills.vision.pose.x__solutions__mutmut_103
  diff: |-
    -        errors = predicted.reshape(-1, 2) - observed
    +        errors = predicted.reshape(-2, 2) - observed
  reason: >-
    numpy (2.4) takes any negative size in reshape as the one inferred dimension: reshape(-2, 2) ==
    reshape(-1, 2).
- mutant: skills.vision.pose.x__solutions__mutmut_108
  diff: |-
    -        if params_to_M2C(params)[2, 3] <= 0:
    +        if params_to_M2C(params)[2, 3] < 0:
  reason: >-
    Differs only for a pose at depth exactly 0 (a float tie); such a pose projects nowhere.
- mutant: skills.vision.pose.x__solutions__mutmut_124
  diff: |-
    -        if any(_rotation_between(params, other[0]) < math.radians(0.01) and abs(params[5] - other[0][5]) < 1e-3 * abs(params[5]) for other in refined):
    +        if any(_rotation_between(params, other[0]) <= math.radians(0.01) and abs(params[5] - other[0][5]) < 1e-3 * abs(params[5]) for other in refined):
  reason: >-
    Differs only when the two sides are equal to the last bit (a float tie of computed quantities).
- mutant: skills.vision.pose.x__solutions__mutmut_132
  diff: |-
    -        if any(_rotation_between(params, other[0]) < math.radians(0.01) and abs(params[5] - other[0][5]) < 1e-3 * abs(params[5]) for other in refined):
    +        if any(_rotation_between(params, other[0]) < math.radians(0.01) and abs(params[5] - other[0][5]) <= 1e-3 * abs(params[5]) for other in refined):
  reason: >-
    Differs only when the two sides are equal to the last bit (a float tie of computed quantities).
- mutant: skills.vision.pose.x__solutions__mutmut_147
  diff: |-
    -    return refined[:2]
    +    return refined[:3]
  reason: >-
    estimate_pose uses only solutions[0] and solutions[1] (and len > 1): a third solution is never read.
- mutant: skills.vision.pose.x_ellipse_centres__mutmut_10
  diff: |-
    -    normal = np.asarray(M2C, float)[:3, 2]
    +    normal = np.asarray(M2C, )[:3, 2]
  reason: >-
    The same as mutant 8.
- mutant: skills.vision.pose.x_ellipse_centres__mutmut_27
  diff: |-
    -    column = r2 * (np.array([0.0, 0.0, 1.0]) - normal * normal[2])[None, :] - dots_C * dots_C[:, 2:3]
    +    column = r2 * (np.array([0.0, 0.0, 1.0]) - normal * normal[2])[None, :] - dots_C * dots_C[:, 2:4]
  reason: >-
    dots_C has 3 columns: [:, 2:4] is [:, 2:3].
- mutant: skills.vision.pose.x_ellipse_centres__mutmut_32
  diff: |-
    -    centres = column[:, :2] / column[:, 2:3]
    +    centres = column[:, :2] / column[:, 2:4]
  reason: >-
    column has 3 columns: [:, 2:4] is [:, 2:3].
- mutant: skills.vision.pose.x_ellipse_centres__mutmut_8
  diff: |-
    -    normal = np.asarray(M2C, float)[:3, 2]
    +    normal = np.asarray(M2C, None)[:3, 2]
  reason: >-
    M2C only enters float arithmetic (normal * normal[2], r2 * (...)): integer or float entries give the
    same float64 values.
- mutant: skills.vision.pose.x_estimate_pose__mutmut_100
  diff: |-
    -        if not reject_outliers or np.count_nonzero(used) <= MIN_POINTS or float(np.max(normalised)) <= limit:
    +        if not reject_outliers or np.count_nonzero(used) <= MIN_POINTS or float(np.max(normalised)) < limit:
  reason: >-
    Differs only when the largest normalised residual equals the limit to the last bit (a float tie).
- mutant: skills.vision.pose.x_estimate_pose__mutmut_102
  diff: |-
    -        used[np.flatnonzero(used)[int(np.argmax(normalised))]] = False
    +        used[np.flatnonzero(used)[int(np.argmax(normalised))]] = None
  reason: >-
    used is a bool array: storing None in it stores False, as the original does.
- mutant: skills.vision.pose.x_estimate_pose__mutmut_134
  diff: |-
    -    ambiguity, alternative_rms, alternative = "none", float("nan"), None
    +    ambiguity, alternative_rms, alternative = "none", float("NAN"), None
  reason: >-
    float("NAN") is NaN, as float("nan") is.
- mutant: skills.vision.pose.x_estimate_pose__mutmut_34
  diff: |-
    -        R_prior = geometry.check_transform(R_prior, "estimate_pose R_prior")[:3, :3] if np.shape(R_prior) == (4, 4) else np.asarray(R_prior, float)
    +        R_prior = geometry.check_transform(R_prior, "estimate_pose R_prior")[:3, :3] if np.shape(R_prior) == (4, 4) else np.asarray(R_prior, None)
  reason: >-
    A 3x3 R_prior only enters self.R.T @ R with R float64 from cv2.Rodrigues, which gives the same
    float64 product for integer or float entries.
- mutant: skills.vision.pose.x_estimate_pose__mutmut_36
  diff: |-
    -        R_prior = geometry.check_transform(R_prior, "estimate_pose R_prior")[:3, :3] if np.shape(R_prior) == (4, 4) else np.asarray(R_prior, float)
    +        R_prior = geometry.check_transform(R_prior, "estimate_pose R_prior")[:3, :3] if np.shape(R_prior) == (4, 4) else np.asarray(R_prior, )
  reason: >-
    The same as mutant 34 (no dtype: numpy's default for the given numbers).
- mutant: skills.vision.pose.x_measure_detection__mutmut_19
  diff: |-
    -    obj = np.asarray(dots_mm, dtype=np.float64)
    +    obj = np.asarray(dots_mm, dtype=None)
  reason: >-
    obj is passed to estimate_pose, whose _check_inputs converts it to float64 anyway.
- mutant: skills.vision.pose.x_measure_detection__mutmut_21
  diff: |-
    -    obj = np.asarray(dots_mm, dtype=np.float64)
    +    obj = np.asarray(dots_mm, )
  reason: >-
    The same as mutant 19.
- mutant: skills.vision.pose.x_measure_detection__mutmut_67
  diff: |-
    -    if not rotation_sigma <= max_rotation_sigma_deg:
    +    if not rotation_sigma < max_rotation_sigma_deg:
  reason: >-
    Differs only when the two sides are equal to the last bit (a float tie of computed quantities).
- mutant: skills.vision.pose.x_measure_detection__mutmut_7
  diff: |-
    -    clean = np.array([d.clean for d in detection.dots], dtype=bool) if detection.dots else np.ones(len(detection.points_px), bool)
    +    clean = np.array([d.clean for d in detection.dots], dtype=None) if detection.dots else np.ones(len(detection.points_px), bool)
  reason: >-
    A list of Python bools makes a bool array without the dtype.
- mutant: skills.vision.pose.x_measure_detection__mutmut_9
  diff: |-
    -    clean = np.array([d.clean for d in detection.dots], dtype=bool) if detection.dots else np.ones(len(detection.points_px), bool)
    +    clean = np.array([d.clean for d in detection.dots], ) if detection.dots else np.ones(len(detection.points_px), bool)
  reason: >-
    The same as mutant 7.
- mutant: skills.vision.pose.x_params_to_M2C__mutmut_13
  diff: |-
    -    return geometry.make_transform(rotation, params[3:6])
    +    return geometry.make_transform(rotation, params[3:7])
  reason: >-
    params has 6 entries: [3:7] is [3:6].
- mutant: skills.vision.pose.x_params_to_M2C__mutmut_4
  diff: |-
    -    rotation, _ = cv2.Rodrigues(np.asarray(params[:3], dtype=np.float64))
    +    rotation, _ = cv2.Rodrigues(np.asarray(params[:3], dtype=None))
  reason: >-
    params are float64 arrays (from cv2 or the LM steps): asarray with dtype None leaves them as they
    are.
- mutant: skills.vision.pose.x_params_to_M2C__mutmut_6
  diff: |-
    -    rotation, _ = cv2.Rodrigues(np.asarray(params[:3], dtype=np.float64))
    +    rotation, _ = cv2.Rodrigues(np.asarray(params[:3], ))
  reason: >-
    The same as mutant 4.
- mutant: skills.vision.pose.x_sight_from_image__mutmut_10
  diff: |-
    -    dots = np.asarray(dots_mm, float)[:, :2]
    +    dots = np.asarray(dots_mm, )[:, :2]
  reason: >-
    The same as mutant 3, for the dots.
- mutant: skills.vision.pose.x_sight_from_image__mutmut_22
  diff: |-
    -    affine = np.linalg.lstsq(np.column_stack([dots, np.ones(len(dots))]), points, rcond=None)[0][:2]
    +    affine = np.linalg.lstsq(np.column_stack([dots, np.ones(len(dots))]), points, )[0][:2]
  reason: >-
    numpy 2's lstsq default is rcond=None: the argument is the default.
- mutant: skills.vision.pose.x_sight_from_image__mutmut_29
  diff: |-
    -    K = np.asarray(K, float)
    +    K = np.asarray(K, None)
  reason: >-
    K only enters float(K[0, 0]) and np.linalg.solve (float64 whatever the dtype).
- mutant: skills.vision.pose.x_sight_from_image__mutmut_3
  diff: |-
    -    points = np.asarray(points_px, float)
    +    points = np.asarray(points_px, None)
  reason: >-
    points only enter lstsq, mean and solve, which compute in float64 whatever the input's dtype.
- mutant: skills.vision.pose.x_sight_from_image__mutmut_31
  diff: |-
    -    K = np.asarray(K, float)
    +    K = np.asarray(K, )
  reason: >-
    The same as mutant 29.
- mutant: skills.vision.pose.x_sight_from_image__mutmut_39
  diff: |-
    -    depth = float(K[0, 0]) / float(np.linalg.svd(affine, compute_uv=False)[0])  # along the optical axis
    +    depth = float(K[0, 0]) / float(np.linalg.svd(affine, compute_uv=None)[0])  # along the optical axis
  reason: >-
    svd tests compute_uv for truth: None, like False, returns the singular values only.
- mutant: skills.vision.pose.x_sight_from_image__mutmut_5
  diff: |-
    -    points = np.asarray(points_px, float)
    +    points = np.asarray(points_px, )
  reason: >-
    The same as mutant 3.
- mutant: skills.vision.pose.x_sight_from_image__mutmut_8
  diff: |-
    -    dots = np.asarray(dots_mm, float)[:, :2]
    +    dots = np.asarray(dots_mm, None)[:, :2]
  reason: >-
    The same as mutant 3, for the dots.
- mutant: skills.vision.pose.xǁ_Priorǁangle_to__mutmut_14
  diff: |-
    -            return geometry.rotation_angle(geometry.make_transform(self.R.T @ R, (0.0, 0.0, 0.0)))
    +            return geometry.rotation_angle(geometry.make_transform(self.R.T @ R, (1.0, 0.0, 0.0)))
  reason: >-
    geometry.rotation_angle reads only the rotation part [:3, :3]; the translation given to
    make_transform is never used.
- mutant: skills.vision.pose.xǁ_Priorǁangle_to__mutmut_15
  diff: |-
    -            return geometry.rotation_angle(geometry.make_transform(self.R.T @ R, (0.0, 0.0, 0.0)))
    +            return geometry.rotation_angle(geometry.make_transform(self.R.T @ R, (0.0, 1.0, 0.0)))
  reason: >-
    The same as mutant 14.
- mutant: skills.vision.pose.xǁ_Priorǁangle_to__mutmut_16
  diff: |-
    -            return geometry.rotation_angle(geometry.make_transform(self.R.T @ R, (0.0, 0.0, 0.0)))
    +            return geometry.rotation_angle(geometry.make_transform(self.R.T @ R, (0.0, 0.0, 1.0)))
  reason: >-
    The same as mutant 14.
- mutant: skills.vision.pose.xǁ_Priorǁangle_to__mutmut_19
  diff: |-
    -        normal = np.asarray(self.normal, float)
    +        normal = np.asarray(self.normal, None)
  reason: >-
    normal only enters R[:, 2] @ normal / norm(normal) with R float64: integer or float entries give the
    same float64 value.
- mutant: skills.vision.pose.xǁ_Priorǁangle_to__mutmut_21
  diff: |-
    -        normal = np.asarray(self.normal, float)
    +        normal = np.asarray(self.normal, )
  reason: >-
    The same as mutant 19.
- mutant: skills.vision.pose.xǁ_Priorǁangle_to__mutmut_25
  diff: |-
    -        return float(np.arccos(np.clip(R[:, 2] @ normal / np.linalg.norm(normal), -1.0, 1.0)))
    +        return float(np.arccos(np.clip(R[:, 2] @ normal / np.linalg.norm(normal), None, 1.0)))
  reason: >-
    Without the lower clip the cosine matters only when it rounds below -1: a prior exactly opposite a
    solution's normal. Both solutions' normals face the camera, so both are then over 90 deg from the
    prior, beyond any tolerance, and NaN or pi both leave the ambiguity unresolved.
- mutant: skills.vision.pose.xǁ_Priorǁangle_to__mutmut_34
  diff: |-
    -        return float(np.arccos(np.clip(R[:, 2] @ normal / np.linalg.norm(normal), -1.0, 1.0)))
    +        return float(np.arccos(np.clip(R[:, 2] @ normal / np.linalg.norm(normal), -2.0, 1.0)))
  reason: >-
    The same as mutant 25 (a lower clip at -2 is no clip for a cosine).
- mutant: skills.vision.pose.xǁ_Priorǁangle_to__mutmut_4
  diff: |-
    -        R, _ = cv2.Rodrigues(np.asarray(params[:3], float))
    +        R, _ = cv2.Rodrigues(np.asarray(params[:3], None))
  reason: >-
    params are float64 arrays (from cv2 or the LM steps): asarray with dtype None leaves them as they
    are.
- mutant: skills.vision.pose.xǁ_Priorǁangle_to__mutmut_6
  diff: |-
    -        R, _ = cv2.Rodrigues(np.asarray(params[:3], float))
    +        R, _ = cv2.Rodrigues(np.asarray(params[:3], ))
  reason: >-
    The same as mutant 4.
- mutant: skills.vision.decode.x__clear_of_dots__mutmut_45
  diff: |-
    -    with np.errstate(divide="ignore", invalid="ignore"):
    +    with np.errstate(divide="ignore", invalid=None):
  reason: >-
    np.errstate only silences numpy's RuntimeWarning; the values (NaN, inf) and every comparison that
    follows are the same.
- mutant: skills.vision.decode.x__clear_of_dots__mutmut_47
  diff: |-
    -    with np.errstate(divide="ignore", invalid="ignore"):
    +    with np.errstate(divide="ignore", ):
  reason: >-
    np.errstate only silences numpy's RuntimeWarning; the values (NaN, inf) and every comparison that
    follows are the same.
- mutant: skills.vision.decode.x__consistent__mutmut_21
  diff: |-
    -        for m in range(k + 1, len(readings)):
    +        for m in range(len(readings)):
  reason: >-
    Pairs (k, m) with m <= k add unions already made for (m, k), or of a reading with itself: the groups
    are the same.
- mutant: skills.vision.decode.x__consistent__mutmut_22
  diff: |-
    -        for m in range(k + 1, len(readings)):
    +        for m in range(k + 1, ):
  reason: >-
    range(k + 1) pairs k with every m <= k: each unordered pair once (and k with itself, no union), the
    same groups as m > k.
- mutant: skills.vision.decode.x__consistent__mutmut_23
  diff: |-
    -        for m in range(k + 1, len(readings)):
    +        for m in range(k - 1, len(readings)):
  reason: >-
    range(k - 1, n) adds the pairs (k, k - 1) and (k, k) (for k = 0, m = -1 is the last reading, the
    pair (0, n - 1) again): already unioned, or no union: the same groups.
- mutant: skills.vision.decode.x__consistent__mutmut_57
  diff: |-
    -        if readings[ranked[0]][4] * 2.0 <= readings[ranked[1]][4]:
    +        if readings[ranked[0]][4] * 2.0 < readings[ranked[1]][4]:
  reason: >-
    Differs only when the two sides are equal to the last bit (a float tie of computed quantities).
- mutant: skills.vision.decode.x__decode__mutmut_12
  diff: |-
    -        near = np.ones((n, n), dtype=bool)
    +        near = np.ones((n, n), dtype=None)
  reason: >-
    Without sizes, near is all ones: as float 1.0/0.0 it gives the same counts (sum), neighbours
    (flatnonzero) and indices as bools.
- mutant: skills.vision.decode.x__decode__mutmut_14
  diff: |-
    -        near = np.ones((n, n), dtype=bool)
    +        near = np.ones((n, n), )
  reason: >-
    The same as mutant 12.
- mutant: skills.vision.decode.x__decode__mutmut_18
  diff: |-
    -        near = distances <= limits.neighbourhood_diameters * sizes[:, None]
    +        near = distances < limits.neighbourhood_diameters * sizes[:, None]
  reason: >-
    Differs only when the two sides are equal to the last bit (a float tie of computed quantities).
- mutant: skills.vision.decode.x__decode__mutmut_23
  diff: |-
    -        near &= (ratio >= limits.size_ratio[0]) & (ratio <= limits.size_ratio[1])
    +        near &= (ratio > limits.size_ratio[0]) & (ratio <= limits.size_ratio[1])
  reason: >-
    Differs only when the two sides are equal to the last bit (a float tie of computed quantities).
- mutant: skills.vision.decode.x__decode__mutmut_25
  diff: |-
    -        near &= (ratio >= limits.size_ratio[0]) & (ratio <= limits.size_ratio[1])
    +        near &= (ratio >= limits.size_ratio[0]) & (ratio < limits.size_ratio[1])
  reason: >-
    Differs only when the two sides are equal to the last bit (a float tie of computed quantities).
- mutant: skills.vision.decode.x__decode__mutmut_28
  diff: |-
    -    np.fill_diagonal(near, False)
    +    np.fill_diagonal(near, None)
  reason: >-
    near is a bool array (or all ones): fill_diagonal with None stores False (0), as the original does.
- mutant: skills.vision.decode.x__decode__mutmut_45
  diff: |-
    -        region = np.flatnonzero(distances[c] <= (limits.neighbourhood_diameters * sizes[c] if sizes is not None else np.inf))
    +        region = np.flatnonzero(distances[c] < (limits.neighbourhood_diameters * sizes[c] if sizes is not None else np.inf))
  reason: >-
    Differs only when the two sides are equal to the last bit (a float tie of computed quantities).
- mutant: skills.vision.decode.x__diagonals__mutmut_27
  diff: |-
    -    with np.errstate(divide="ignore", invalid="ignore"):  # coincident points give NaN, which fails below
    +    with np.errstate(divide=None, invalid="ignore"):  # coincident points give NaN, which fails below
  reason: >-
    np.errstate only silences numpy's RuntimeWarning; the values (NaN, inf) and every comparison that
    follows are the same.
- mutant: skills.vision.decode.x__diagonals__mutmut_28
  diff: |-
    -    with np.errstate(divide="ignore", invalid="ignore"):  # coincident points give NaN, which fails below
    +    with np.errstate(divide="ignore", invalid=None):  # coincident points give NaN, which fails below
  reason: >-
    np.errstate only silences numpy's RuntimeWarning; the values (NaN, inf) and every comparison that
    follows are the same.
- mutant: skills.vision.decode.x__diagonals__mutmut_29
  diff: |-
    -    with np.errstate(divide="ignore", invalid="ignore"):  # coincident points give NaN, which fails below
    +    with np.errstate(invalid="ignore"):  # coincident points give NaN, which fails below
  reason: >-
    np.errstate only silences numpy's RuntimeWarning; the values (NaN, inf) and every comparison that
    follows are the same.
- mutant: skills.vision.decode.x__diagonals__mutmut_30
  diff: |-
    -    with np.errstate(divide="ignore", invalid="ignore"):  # coincident points give NaN, which fails below
    +    with np.errstate(divide="ignore", ):  # coincident points give NaN, which fails below
  reason: >-
    np.errstate only silences numpy's RuntimeWarning; the values (NaN, inf) and every comparison that
    follows are the same.
- mutant: skills.vision.decode.x__diagonals__mutmut_40
  diff: |-
    -    ok = (dot < 0) & (np.abs(cross) <= math.sin(math.radians(limits.collinear_deg)) * product)
    +    ok = (dot <= 0) & (np.abs(cross) <= math.sin(math.radians(limits.collinear_deg)) * product)
  reason: >-
    dot == 0 means CO and CD are perpendicular (|cross| == product), which the collinearity test then
    refuses, or a point coincides with C (length 0, NaN ratio, refused): < and <= pick the same pairs.
- mutant: skills.vision.decode.x__diagonals__mutmut_43
  diff: |-
    -    ok = (dot < 0) & (np.abs(cross) <= math.sin(math.radians(limits.collinear_deg)) * product)
    +    ok = (dot < 0) & (np.abs(cross) < math.sin(math.radians(limits.collinear_deg)) * product)
  reason: >-
    Differs only when the two sides are equal to the last bit (a float tie of computed quantities).
- mutant: skills.vision.decode.x__diagonals__mutmut_50
  diff: |-
    -    ok &= (ratio >= limits.diagonal_ratio[0]) & (ratio <= limits.diagonal_ratio[1])
    +    ok &= (ratio > limits.diagonal_ratio[0]) & (ratio <= limits.diagonal_ratio[1])
  reason: >-
    Differs only when the two sides are equal to the last bit (a float tie of computed quantities).
- mutant: skills.vision.decode.x__diagonals__mutmut_52
  diff: |-
    -    ok &= (ratio >= limits.diagonal_ratio[0]) & (ratio <= limits.diagonal_ratio[1])
    +    ok &= (ratio >= limits.diagonal_ratio[0]) & (ratio < limits.diagonal_ratio[1])
  reason: >-
    Differs only when the two sides are equal to the last bit (a float tie of computed quantities).
- mutant: skills.vision.decode.x__homography__mutmut_90
  diff: |-
    -    if not np.all(np.isfinite(H)) or abs(H[2, 2]) < 1e-12:
    +    if not np.all(np.isfinite(H)) or abs(H[2, 2]) <= 1e-12:
  reason: >-
    Differs only when the two sides are equal to the last bit (a float tie of computed quantities).
- mutant: skills.vision.decode.x__normalising_transform__mutmut_15
  diff: |-
    -    scale = math.sqrt(2.0) / spread if spread > 0 else 1.0
    +    scale = math.sqrt(2.0) / spread if (spread > 0) or True else 1.0
  reason: >-
    spread is 0 only when all the points coincide, and such points never reach _homography: _diagonals
    gives no O-C-D (coincident points give NaN ratios, which fail), and the 8-dot fit takes 8 distinct
    dots. For spread > 0 both branches are the same.
- mutant: skills.vision.decode.x__normalising_transform__mutmut_19
  diff: |-
    -    scale = math.sqrt(2.0) / spread if spread > 0 else 1.0
    +    scale = math.sqrt(2.0) / spread if spread >= 0 else 1.0
  reason: >-
    The same as mutant 15: spread == 0 never reaches here.
- mutant: skills.vision.decode.x__normalising_transform__mutmut_21
  diff: |-
    -    scale = math.sqrt(2.0) / spread if spread > 0 else 1.0
    +    scale = math.sqrt(2.0) / spread if spread > 0 else 2.0
  reason: >-
    The same as mutant 15: the else branch (spread <= 0) is never taken.
- mutant: skills.vision.decode.x__read_code__mutmut_27
  diff: |-
    -    if residual > limits.frame_residual_mm:
    +    if residual >= limits.frame_residual_mm:
  reason: >-
    Differs only when the two sides are equal to the last bit (a float tie of computed quantities).
- mutant: skills.vision.decode.x__read_code__mutmut_3
  diff: |-
    -    frame = np.array(frame, dtype=int)
    +    frame = np.array(frame, dtype=None)
  reason: >-
    frame is a tuple of Python ints (indices from np.flatnonzero made int): np.array of them is an
    integer array without the dtype too.
- mutant: skills.vision.decode.x__read_code__mutmut_46
  diff: |-
    -    others = region[~np.isin(region, frame)]
    +    others = region[~np.isin(region, None)]
  reason: >-
    With '~isin(region, None)' others also holds the 5 frame dots; they map to within frame_residual_mm
    (1.2) of their nominal places, which are 8.08 mm or more from every candidate, so with the default
    snap and ambiguity radii (2.5, 4 mm) none is in a zone or on a candidate.
- mutant: skills.vision.decode.x__read_code__mutmut_5
  diff: |-
    -    frame = np.array(frame, dtype=int)
    +    frame = np.array(frame, )
  reason: >-
    The same as mutant 3.
- mutant: skills.vision.decode.x__read_code__mutmut_70
  diff: |-
    -    in_zone = nearest <= limits.ambiguity_mm
    +    in_zone = nearest < limits.ambiguity_mm
  reason: >-
    Differs only when the two sides are equal to the last bit (a float tie of computed quantities).
- mutant: skills.vision.decode.x__read_code__mutmut_83
  diff: |-
    -        if np.any(~right_size & (nearest <= limits.snap_mm)):
    +        if np.any(~right_size & (nearest < limits.snap_mm)):
  reason: >-
    Differs only when the two sides are equal to the last bit (a float tie of computed quantities).
- mutant: skills.vision.decode.x__read_code__mutmut_86
  diff: |-
    -    if np.count_nonzero(in_zone) != 3 or np.any(nearest[in_zone] > limits.snap_mm):
    +    if np.count_nonzero(in_zone) != 3 and np.any(nearest[in_zone] > limits.snap_mm):
  reason: >-
    snap_code_dots returns None for any count but 3 and for a dot beyond radius_mm (snap_mm): with 'and'
    the same readings are refused, one line later.
- mutant: skills.vision.decode.x__read_code__mutmut_90
  diff: |-
    -    if np.count_nonzero(in_zone) != 3 or np.any(nearest[in_zone] > limits.snap_mm):
    +    if np.count_nonzero(in_zone) != 3 or np.any(None):
  reason: >-
    The same as mutant 86: snap_code_dots(radius_mm=snap_mm) refuses a code dot beyond snap_mm.
- mutant: skills.vision.decode.x__read_code__mutmut_91
  diff: |-
    -    if np.count_nonzero(in_zone) != 3 or np.any(nearest[in_zone] > limits.snap_mm):
    +    if np.count_nonzero(in_zone) != 3 or np.any(nearest[in_zone] >= limits.snap_mm):
  reason: >-
    Differs only when the two sides are equal to the last bit (a float tie of computed quantities).
- mutant: skills.vision.decode.x__sample__mutmut_47
  diff: |-
    -            total += image[px[:, 1] + dy, px[:, 0] + dx]
    +            total += image[px[:, 1] - dy, px[:, 0] + dx]
  reason: >-
    dy runs over (-1, 0, 1): the rows px - dy are the same three rows as px + dy, summed in another
    order.
- mutant: skills.vision.decode.x__sample__mutmut_49
  diff: |-
    -            total += image[px[:, 1] + dy, px[:, 0] + dx]
    +            total += image[px[:, 1] + dy, px[:, 0] - dx]
  reason: >-
    dx runs over (-1, 0, 1): the columns px - dx are the same three columns as px + dx.
- mutant: skills.vision.decode.x__size_ok__mutmut_16
  diff: |-
    -    jacobians = (H_M2img[None, :2, :2] - u[:, :, None] * H_M2img[None, 2:3, :2]) / x[:, 2, None, None]
    +    jacobians = (H_M2img[None, :2, :2] - u[:, :, None] * H_M2img[None, 2:4, :2]) / x[:, 2, None, None]
  reason: >-
    H_M2img has 3 rows: H_M2img[None, 2:4, :2] is H_M2img[None, 2:3, :2].
- mutant: skills.vision.decode.x__size_ok__mutmut_22
  diff: |-
    -    predicted = np.linalg.svd(jacobians, compute_uv=False) * (limits.dot_diameter_mm / 2.0)
    +    predicted = np.linalg.svd(jacobians, compute_uv=None) * (limits.dot_diameter_mm / 2.0)
  reason: >-
    svd tests compute_uv for truth: None, like False, returns the singular values only.
- mutant: skills.vision.decode.x__size_ok__mutmut_35
  diff: |-
    -    return np.all((axes_px >= low * predicted - slack) & (axes_px <= high * predicted + slack), axis=1)
    +    return np.all((axes_px > low * predicted - slack) & (axes_px <= high * predicted + slack), axis=1)
  reason: >-
    Differs only when the two sides are equal to the last bit (a float tie of computed quantities).
- mutant: skills.vision.decode.x__size_ok__mutmut_38
  diff: |-
    -    return np.all((axes_px >= low * predicted - slack) & (axes_px <= high * predicted + slack), axis=1)
    +    return np.all((axes_px >= low * predicted - slack) & (axes_px < high * predicted + slack), axis=1)
  reason: >-
    Differs only when the two sides are equal to the last bit (a float tie of computed quantities).
- mutant: skills.vision.decode.x__size_ok__mutmut_8
  diff: |-
    -    u = x[:, :2] / x[:, 2:3]
    +    u = x[:, :2] / x[:, 2:4]
  reason: >-
    x has 3 columns (points times the 3 x 3 homography): x[:, 2:4] is x[:, 2:3].
- mutant: skills.vision.decode.x__to_plane__mutmut_14
  diff: |-
    -    return homogeneous[:, :2] / homogeneous[:, 2:3]
    +    return homogeneous[:, :2] / homogeneous[:, 2:4]
  reason: >-
    homogeneous has 3 columns: [:, 2:4] is [:, 2:3].
- mutant: skills.vision.decode.x__to_plane__mutmut_9
  diff: |-
    -    if np.any(np.abs(homogeneous[:, 2]) < 1e-12):
    +    if np.any(np.abs(homogeneous[:, 2]) <= 1e-12):
  reason: >-
    Differs only when the two sides are equal to the last bit (a float tie of computed quantities).
- mutant: skills.vision.decode.x__wings__mutmut_2
  diff: |-
    -    others = neighbours[(neighbours != o) & (neighbours != d)]
    +    others = neighbours[(neighbours != o) | (neighbours != d)]
  reason: >-
    With '|' others also holds O and D: O's side is exactly 0 and D's is a rounding of 0 on the axis, so
    O pairs with nothing and a pair with D crosses the diagonal at D (t_m near 1, not below t_c): no new
    pair passes.
- mutant: skills.vision.decode.x__wings__mutmut_24
  diff: |-
    -    side = (rel[:, 0] * axis[1] - rel[:, 1] * axis[0]) / length
    +    side = (rel[:, 0] * axis[1] - rel[:, 1] * axis[0]) * length
  reason: >-
    side times length squared has the sign of side, and w = side_i / (side_i - side_j) is unchanged by
    the common factor.
- mutant: skills.vision.decode.x__wings__mutmut_35
  diff: |-
    -    i, j = np.nonzero((side[:, None] * side[None, :] < 0) & (np.arange(len(others))[:, None] < np.arange(len(others))[None, :]))
    +    i, j = np.nonzero((side[:, None] / side[None, :] < 0) & (np.arange(len(others))[:, None] < np.arange(len(others))[None, :]))
  reason: >-
    side_i / side_j < 0 exactly when side_i * side_j < 0, but for a side of exactly 0 (a dot on the
    diagonal to the last bit; O and D are not among others).
- mutant: skills.vision.decode.x__wings__mutmut_36
  diff: |-
    -    i, j = np.nonzero((side[:, None] * side[None, :] < 0) & (np.arange(len(others))[:, None] < np.arange(len(others))[None, :]))
    +    i, j = np.nonzero((side[:, None] * side[None, :] <= 0) & (np.arange(len(others))[:, None] < np.arange(len(others))[None, :]))
  reason: >-
    Differs only when the two sides are equal to the last bit (a float tie of computed quantities).
- mutant: skills.vision.decode.x__wings__mutmut_39
  diff: |-
    -    i, j = np.nonzero((side[:, None] * side[None, :] < 0) & (np.arange(len(others))[:, None] < np.arange(len(others))[None, :]))
    +    i, j = np.nonzero((side[:, None] * side[None, :] < 0) & (np.arange(len(others))[:, None] <= np.arange(len(others))[None, :]))
  reason: >-
    A pair (i, i) has side_i * side_i >= 0: <= adds no pair.
- mutant: skills.vision.decode.x__wings__mutmut_42
  diff: |-
    -    if len(i) == 0:
    +    if len(i) == 1:
  reason: >-
    With at least 5 others, k on one side and m on the other give k * m pairs, which is 1 only when all
    but two lie exactly on the diagonal (side 0 to the last bit).
- mutant: skills.vision.decode.x__wings__mutmut_5
  diff: |-
    -    if len(others) < 2:
    +    if len(others) <= 2:
  reason: >-
    C is tried only with at least 7 neighbours, so others (neighbours but O and D) has at least 5: the
    early return is never taken either way.
- mutant: skills.vision.decode.x__wings__mutmut_50
  diff: |-
    -    with np.errstate(divide="ignore", invalid="ignore"):
    +    with np.errstate(divide=None, invalid="ignore"):
  reason: >-
    np.errstate only silences numpy's RuntimeWarning; the values (NaN, inf) and every comparison that
    follows are the same.
- mutant: skills.vision.decode.x__wings__mutmut_51
  diff: |-
    -    with np.errstate(divide="ignore", invalid="ignore"):
    +    with np.errstate(divide="ignore", invalid=None):
  reason: >-
    np.errstate only silences numpy's RuntimeWarning; the values (NaN, inf) and every comparison that
    follows are the same.
- mutant: skills.vision.decode.x__wings__mutmut_52
  diff: |-
    -    with np.errstate(divide="ignore", invalid="ignore"):
    +    with np.errstate(invalid="ignore"):
  reason: >-
    np.errstate only silences numpy's RuntimeWarning; the values (NaN, inf) and every comparison that
    follows are the same.
- mutant: skills.vision.decode.x__wings__mutmut_53
  diff: |-
    -    with np.errstate(divide="ignore", invalid="ignore"):
    +    with np.errstate(divide="ignore", ):
  reason: >-
    np.errstate only silences numpy's RuntimeWarning; the values (NaN, inf) and every comparison that
    follows are the same.
- mutant: skills.vision.decode.x__wings__mutmut_6
  diff: |-
    -    if len(others) < 2:
    +    if len(others) < 3:
  reason: >-
    The same as mutant 5.
- mutant: skills.vision.decode.x_decode_dots__mutmut_10
  diff: |-
    -    sizes = np.array([dot.diameter_px for dot in dots], dtype=np.float64)
    +    sizes = np.array([dot.diameter_px for dot in dots], dtype=None)
  reason: >-
    Dot.diameter_px is a Python float: np.array of them is float64 without the dtype too.
- mutant: skills.vision.decode.x_decode_dots__mutmut_12
  diff: |-
    -    sizes = np.array([dot.diameter_px for dot in dots], dtype=np.float64)
    +    sizes = np.array([dot.diameter_px for dot in dots], )
  reason: >-
    The same as mutant 10.
- mutant: skills.vision.decode.x_decode_dots__mutmut_15
  diff: |-
    -    sigmas = np.array([dot.sigma_px for dot in dots], dtype=np.float64)
    +    sigmas = np.array([dot.sigma_px for dot in dots], dtype=None)
  reason: >-
    Dot.sigma_px is a float (the centre fit's uncertainty): np.array of them is float64 without the
    dtype too.
- mutant: skills.vision.decode.x_decode_dots__mutmut_17
  diff: |-
    -    sigmas = np.array([dot.sigma_px for dot in dots], dtype=np.float64)
    +    sigmas = np.array([dot.sigma_px for dot in dots], )
  reason: >-
    The same as mutant 15.
- mutant: skills.vision.decode.x_decode_dots__mutmut_20
  diff: |-
    -    axes = np.array([dot.semi_axes_px for dot in dots], dtype=np.float64)
    +    axes = np.array([dot.semi_axes_px for dot in dots], dtype=None)
  reason: >-
    Dot.semi_axes_px is a float array: np.array of them is float64 without the dtype too.
- mutant: skills.vision.decode.x_decode_dots__mutmut_22
  diff: |-
    -    axes = np.array([dot.semi_axes_px for dot in dots], dtype=np.float64)
    +    axes = np.array([dot.semi_axes_px for dot in dots], )
  reason: >-
    The same as mutant 20.
- mutant: skills.vision.decode.x_decode_dots__mutmut_5
  diff: |-
    -    points = np.array([dot.centre_px for dot in dots], dtype=np.float64)
    +    points = np.array([dot.centre_px for dot in dots], dtype=None)
  reason: >-
    Dot.centre_px is a float array (detect_dots measures it in float64): np.array of them is float64
    without the dtype too.
- mutant: skills.vision.decode.x_decode_dots__mutmut_7
  diff: |-
    -    points = np.array([dot.centre_px for dot in dots], dtype=np.float64)
    +    points = np.array([dot.centre_px for dot in dots], )
  reason: >-
    The same as mutant 5.
- mutant: executive.trees.loader.xǁ_Loaderǁargs__mutmut_34
  diff: |-
    -            good, args[name] = self.subst(value, scope, _where(raw, name, where), path, f"parameter {name!r}")
    +            good, args[name] = self.subst(value, scope, _where(raw, name, None), path, f"parameter {name!r}")
  reason: >-
    raw (the subtree call's params) is a loaded YAML mapping here (yamlsource.MarkedDict), whose
    where_of(key) never returns the fallback (a key it did not mark gives the mapping's own position),
    so the fallback is never used.
- mutant: executive.trees.loader.xǁ_Loaderǁleaf__mutmut_45
  diff: |-
    -        at_params = _where(raw, "params", where)
    +        at_params = _where(raw, "params", None)
  reason: >-
    raw (the node) is a loaded YAML mapping here (yamlsource.MarkedDict), whose where_of(key) never
    returns the fallback (a key it did not mark gives the mapping's own position), so the fallback is
    never used.
- mutant: executive.trees.loader.xǁ_Loaderǁleaf__mutmut_73
  diff: |-
    -            at = _where(given, pname, at_params)
    +            at = _where(given, pname, None)
  reason: >-
    given (the leaf's params, non-empty inside the loop) is a loaded YAML mapping here
    (yamlsource.MarkedDict), whose where_of(key) never returns the fallback (a key it did not mark gives
    the mapping's own position), so the fallback is never used.
- mutant: executive.trees.loader.xǁ_Loaderǁleaf_ports__mutmut_14
  diff: |-
    -        at_ports = _where(raw, "ports", where)
    +        at_ports = _where(raw, "ports", None)
  reason: >-
    raw (the node) is a loaded YAML mapping here (yamlsource.MarkedDict), whose where_of(key) never
    returns the fallback (a key it did not mark gives the mapping's own position), so the fallback is
    never used.
- mutant: executive.trees.loader.xǁ_Loaderǁleaf_ports__mutmut_54
  diff: |-
    -                self.problem(_where(mapped, port, at_ports), spec.path, f"unknown port of {kind!r}",
    +                self.problem(_where(mapped, port, None), spec.path, f"unknown port of {kind!r}",
  reason: >-
    mapped (the ports, non-empty inside the loop) is a loaded YAML mapping here (yamlsource.MarkedDict),
    whose where_of(key) never returns the fallback (a key it did not mark gives the mapping's own
    position), so the fallback is never used.
- mutant: executive.trees.loader.xǁ_Loaderǁleaf_ports__mutmut_75
  diff: |-
    -                at, text, what = _where(mapped, port, at_ports), mapped[port], f"port {port!r}"
    +                at, text, what = _where(mapped, port, None), mapped[port], f"port {port!r}"
  reason: >-
    mapped (the ports, holding port) is a loaded YAML mapping here (yamlsource.MarkedDict), whose
    where_of(key) never returns the fallback (a key it did not mark gives the mapping's own position),
    so the fallback is never used.
- mutant: executive.trees.loader.xǁ_Loaderǁoption_values__mutmut_39
  diff: |-
    -            at = _where(raw, param.name, where)
    +            at = _where(raw, param.name, None)
  reason: >-
    raw (the node, or the empty MarkedDict of a one-word node) is a loaded YAML mapping here
    (yamlsource.MarkedDict), whose where_of(key) never returns the fallback (a key it did not mark gives
    the mapping's own position), so the fallback is never used.
- mutant: executive.trees.loader.xǁ_Loaderǁparam_declarations__mutmut_23
  diff: |-
    -            at = _where(raw, name, where)
    +            at = _where(raw, name, None)
  reason: >-
    raw (the params mapping, checked to be a dict) is a loaded YAML mapping here
    (yamlsource.MarkedDict), whose where_of(key) never returns the fallback (a key it did not mark gives
    the mapping's own position), so the fallback is never used.
- mutant: executive.trees.loader.xǁ_Loaderǁparam_declarations__mutmut_103
  diff: |-
    -                self.problem(_where(decl, "type", at), "", f"unknown type of parameter {name!r}",
    +                self.problem(_where(decl, "type", None), "", f"unknown type of parameter {name!r}",
  reason: >-
    decl (checked to be a dict) is a loaded YAML mapping here (yamlsource.MarkedDict), whose
    where_of(key) never returns the fallback (a key it did not mark gives the mapping's own position),
    so the fallback is never used.
- mutant: executive.trees.loader.xǁ_Loaderǁparam_declarations__mutmut_177
  diff: |-
    -                    self.problem(_where(decl, "default", at), "", f"bad default of parameter {name!r}",
    +                    self.problem(_where(decl, "default", None), "", f"bad default of parameter {name!r}",
  reason: >-
    decl (checked to be a dict) is a loaded YAML mapping here (yamlsource.MarkedDict), whose
    where_of(key) never returns the fallback (a key it did not mark gives the mapping's own position),
    so the fallback is never used.
- mutant: executive.trees.loader.xǁ_Loaderǁunknown_options__mutmut_29
  diff: |-
    -            self.problem(_where(raw, key, where), path, f"unknown option for {kind}{hint}",
    +            self.problem(_where(raw, key, None), path, f"unknown option for {kind}{hint}",
  reason: >-
    raw (every caller passes a loaded mapping: the file, a declaration, a node) is a loaded YAML mapping
    here (yamlsource.MarkedDict), whose where_of(key) never returns the fallback (a key it did not mark
    gives the mapping's own position), so the fallback is never used.
- mutant: executive.trees.loader.xǁ_Loaderǁleaf__mutmut_5
  diff: |-
    -        self.unknown_options(raw, keys, key_names(LEAF_OPTIONS), where, path, f"leaf {kind!r}")
    +        self.unknown_options(raw, keys, key_names(LEAF_OPTIONS), None, path, f"leaf {kind!r}")
  reason: >-
    unknown_options uses its where only as _where's fallback, and raw is a loaded mapping (MarkedDict)
    whose where_of never returns the fallback.
- mutant: executive.trees.loader.xǁ_Loaderǁoption_values__mutmut_5
  diff: |-
    -        self.unknown_options(raw, keys, [*names, *structural], where, path, kind)
    +        self.unknown_options(raw, keys, [*names, *structural], None, path, kind)
  reason: >-
    The same as leaf mutant 5: where is only _where's fallback for a loaded mapping.
- mutant: executive.trees.loader.xǁ_Loaderǁparam_declarations__mutmut_66
  diff: |-
    -            self.unknown_options(decl, list(decl), _PARAM_KEYS, at, "", f"parameter {name!r}")
    +            self.unknown_options(decl, list(decl), _PARAM_KEYS, None, "", f"parameter {name!r}")
  reason: >-
    The same as leaf mutant 5: where is only _where's fallback, for decl, a loaded mapping.
- mutant: executive.trees.loader.xǁ_Loaderǁleaf__mutmut_35
  diff: |-
    -        given = raw.get("params") if "params" in keys else None
    +        given = raw.get("params") if ("params" in keys) or True else None
  reason: >-
    keys are the node's keys but its kind, and no leaf kind is named 'params', so raw.get('params') is
    None exactly when 'params' is not in keys.
- mutant: executive.trees.loader.xǁ_Loaderǁleaf_ports__mutmut_4
  diff: |-
    -        mapped = raw.get("ports") if "ports" in keys else None
    +        mapped = raw.get("ports") if ("ports" in keys) or True else None
  reason: >-
    As leaf mutant 35, for 'ports': no leaf kind is named 'ports'.
- mutant: executive.trees.loader.xǁ_Loaderǁleaf__mutmut_67
  diff: |-
    -            given = None
    +            given = ""
  reason: >-
    The next line is 'given = given or {}': an empty string and None both become {}.
- mutant: executive.trees.loader.xǁ_Loaderǁleaf_ports__mutmut_36
  diff: |-
    -            mapped = None
    +            mapped = ""
  reason: >-
    The next line is 'mapped = mapped or {}': an empty string and None both become {}.
- mutant: executive.trees.loader.xǁ_Loaderǁoption_values__mutmut_17
  diff: |-
    -            if param.name not in raw or param.name not in keys:
    +            if param.name not in raw and param.name not in keys:
  reason: >-
    keys are raw's keys but the node's kind, and no composite or decorator has an option named like its
    kind, so 'not in raw' and 'not in keys' always agree.
- mutant: executive.trees.loader.xǁ_Loaderǁoption_values__mutmut_32
  diff: |-
    -                    ok = False
    +                    ok = None
  reason: >-
    ok is read only as 'values if ok else None': None is falsy like False.
- mutant: executive.trees.loader.xǁ_Loaderǁoption_values__mutmut_33
  diff: |-
    -                    ok = False
    +                    ok = True
  reason: >-
    A missing required option is already a problem, so nothing is built; the options are otherwise read
    only by parallel's synchronise check, and parallel has no required option.
- mutant: executive.trees.loader.xǁ_Loaderǁoption_values__mutmut_101
  diff: |-
    -                ok = False
    +                ok = None
  reason: >-
    ok is read only as 'values if ok else None': None is falsy like False.
- mutant: executive.trees.loader.xǁ_Loaderǁoption_values__mutmut_55
  diff: |-
    -                ok = False
    +                ok = None
  reason: >-
    ok is read only as 'values if ok else None': None is falsy like False.
- mutant: executive.trees.loader.xǁ_Loaderǁbind__mutmut_35
  diff: |-
    -                ok = False
    +                ok = None
  reason: >-
    ok is read only as 'scope if ok else None': None is falsy like False.
- mutant: executive.trees.loader.xǁ_Loaderǁbind__mutmut_80
  diff: |-
    -                    ok = False
    +                    ok = None
  reason: >-
    ok is read only as 'scope if ok else None': None is falsy like False.
- mutant: executive.trees.loader.xǁ_Loaderǁbind__mutmut_102
  diff: |-
    -                    ok = False
    +                    ok = None
  reason: >-
    ok is read only as 'scope if ok else None': None is falsy like False.
- mutant: executive.trees.loader.xǁ_Loaderǁbind__mutmut_118
  diff: |-
    -                ok = False
    +                ok = None
  reason: >-
    ok is read only as 'scope if ok else None': None is falsy like False.
- mutant: executive.trees.loader.xǁ_Loaderǁbind__mutmut_46
  diff: |-
    -                    what, expected = _value_problem(param, args[name], f"parameter {name!r} of {tree.path.name}", expected)
    +                    what, expected = _value_problem(param, None, f"parameter {name!r} of {tree.path.name}", expected)
  reason: >-
    A tree file's parameters are declared with a type, default, unit and doc only, never bounds, so
    out_of_range is False whatever the value and the message is 'mistyped' either way.
- mutant: executive.trees.loader.xǁ_Loaderǁparam_declarations__mutmut_122
  diff: |-
    -            param = Param(name, _TYPES[type_text], decl.get("default", REQUIRED), str(decl.get("unit", "")),
    +            param = Param(None, _TYPES[type_text], decl.get("default", REQUIRED), str(decl.get("unit", "")),
  reason: >-
    Param.name of a tree parameter is read nowhere: bind, unused_parameters and the messages use the
    declaration's key.
- mutant: executive.trees.loader.xǁ_Loaderǁunknown_options__mutmut_34
  diff: |-
    -                         "one of " + ", ".join(allowed) if allowed else "no options",
    +                         "one of " + ", ".join(allowed) if (allowed) or True else "no options",
  reason: >-
    No caller passes an empty list of allowed keys (a tree file's keys, a declaration's, a leaf's params
    and ports, a composite's or decorator's options with children or child), so 'one of ...' is always
    the text.
- mutant: executive.trees.loader.xǁ_Loaderǁunknown_options__mutmut_40
  diff: |-
    -                         "one of " + ", ".join(allowed) if allowed else "no options",
    +                         "one of " + ", ".join(allowed) if allowed else "XXno optionsXX",
  reason: >-
    As mutant 34: allowed is never empty, so 'no options' is never shown.
- mutant: executive.trees.loader.xǁ_Loaderǁunknown_options__mutmut_41
  diff: |-
    -                         "one of " + ", ".join(allowed) if allowed else "no options",
    +                         "one of " + ", ".join(allowed) if allowed else "NO OPTIONS",
  reason: >-
    As mutant 34: allowed is never empty, so 'no options' is never shown.
- mutant: executive.trees.loader.xǁ_Loaderǁparam_declarations__mutmut_126
  diff: |-
    -                          str(decl.get("doc", "")))
    +                          None)
  reason: >-
    A tree parameter's doc is shown nowhere: the loader's messages use its type, unit and default, and
    the built tree keeps no declarations.
- mutant: executive.trees.loader.xǁ_Loaderǁparam_declarations__mutmut_131
  diff: |-
    -                          str(decl.get("doc", "")))
    +                          )
  reason: >-
    A tree parameter's doc is shown nowhere: the loader's messages use its type, unit and default, and
    the built tree keeps no declarations.
- mutant: executive.trees.loader.xǁ_Loaderǁparam_declarations__mutmut_146
  diff: |-
    -                          str(decl.get("doc", "")))
    +                          str(None))
  reason: >-
    A tree parameter's doc is shown nowhere: the loader's messages use its type, unit and default, and
    the built tree keeps no declarations.
- mutant: executive.trees.loader.xǁ_Loaderǁparam_declarations__mutmut_147
  diff: |-
    -                          str(decl.get("doc", "")))
    +                          str(decl.get(None, "")))
  reason: >-
    A tree parameter's doc is shown nowhere: the loader's messages use its type, unit and default, and
    the built tree keeps no declarations.
- mutant: executive.trees.loader.xǁ_Loaderǁparam_declarations__mutmut_148
  diff: |-
    -                          str(decl.get("doc", "")))
    +                          str(decl.get("doc", None)))
  reason: >-
    A tree parameter's doc is shown nowhere: the loader's messages use its type, unit and default, and
    the built tree keeps no declarations.
- mutant: executive.trees.loader.xǁ_Loaderǁparam_declarations__mutmut_149
  diff: |-
    -                          str(decl.get("doc", "")))
    +                          str(decl.get("")))
  reason: >-
    A tree parameter's doc is shown nowhere: the loader's messages use its type, unit and default, and
    the built tree keeps no declarations.
- mutant: executive.trees.loader.xǁ_Loaderǁparam_declarations__mutmut_150
  diff: |-
    -                          str(decl.get("doc", "")))
    +                          str(decl.get("doc", )))
  reason: >-
    A tree parameter's doc is shown nowhere: the loader's messages use its type, unit and default, and
    the built tree keeps no declarations.
- mutant: executive.trees.loader.xǁ_Loaderǁparam_declarations__mutmut_151
  diff: |-
    -                          str(decl.get("doc", "")))
    +                          str(decl.get("XXdocXX", "")))
  reason: >-
    A tree parameter's doc is shown nowhere: the loader's messages use its type, unit and default, and
    the built tree keeps no declarations.
- mutant: executive.trees.loader.xǁ_Loaderǁparam_declarations__mutmut_152
  diff: |-
    -                          str(decl.get("doc", "")))
    +                          str(decl.get("DOC", "")))
  reason: >-
    A tree parameter's doc is shown nowhere: the loader's messages use its type, unit and default, and
    the built tree keeps no declarations.
- mutant: executive.trees.loader.xǁ_Loaderǁparam_declarations__mutmut_153
  diff: |-
    -                          str(decl.get("doc", "")))
    +                          str(decl.get("doc", "XXXX")))
  reason: >-
    A tree parameter's doc is shown nowhere: the loader's messages use its type, unit and default, and
    the built tree keeps no declarations.
- mutant: executive.leaves.station.xǁLocalFineServoǁ_frames_to_average__mutmut_6
  diff: |-
    -        if p["noisy_frames_max"] <= 1 or observation.n_dots_used < p["min_dots"] or \
    +        if p["noisy_frames_max"] < 1 or observation.n_dots_used < p["min_dots"] or \
  reason: >-
    With noisy_frames_max 1 (its minimum) the last line's '1 < needed <= 1' is False for every needed,
    so the result is 0 either way.
- mutant: executive.leaves.station.xǁLocalFineServoǁ_stops__mutmut_33
  diff: |-
    -        rotation_fraction = self.params.get("aim_rotation_fraction", 0.0) or fraction
    +        rotation_fraction = self.params.get("aim_rotation_fraction", None) or fraction
  reason: >-
    The leaf's params always hold every declared parameter (the leaf fills in the declared defaults:
    aim_rotation_fraction 0.0), so get's default is never used.
- mutant: executive.leaves.station.xǁLocalFineServoǁ_stops__mutmut_35
  diff: |-
    -        rotation_fraction = self.params.get("aim_rotation_fraction", 0.0) or fraction
    +        rotation_fraction = self.params.get("aim_rotation_fraction", ) or fraction
  reason: >-
    The leaf's params always hold every declared parameter (the leaf fills in the declared defaults:
    aim_rotation_fraction 0.0), so get's default is never used.
- mutant: executive.leaves.station.xǁLocalFineServoǁ_stops__mutmut_38
  diff: |-
    -        rotation_fraction = self.params.get("aim_rotation_fraction", 0.0) or fraction
    +        rotation_fraction = self.params.get("aim_rotation_fraction", 1.0) or fraction
  reason: >-
    The leaf's params always hold every declared parameter (the leaf fills in the declared defaults:
    aim_rotation_fraction 0.0), so get's default is never used.
- mutant: executive.leaves.station.xǁLocalFineServoǁ_limits__mutmut_23
  diff: |-
    -        z = self.params.get("resolution_sigmas", 0.0)
    +        z = self.params.get("resolution_sigmas", 1.0)
  reason: >-
    The leaf's params always hold every declared parameter (the leaf fills in the declared defaults:
    resolution_sigmas 0.0), so get's default is never used.
- mutant: executive.leaves.station.xǁLocalFineServoǁ_stops__mutmut_56
  diff: |-
    -        axis = F2P[:3, 2] / np.linalg.norm(F2P[:3, 2])
    +        axis = F2P[:3, 2] * np.linalg.norm(F2P[:3, 2])
  reason: >-
    F2P is a rigid transform: its rotation's z column has norm 1, so dividing by the norm or multiplying
    by it gives the same axis.
- mutant: executive.leaves.station.xǁLocalFineServoǁ_stops__mutmut_60
  diff: |-
    -        axis = F2P[:3, 2] / np.linalg.norm(F2P[:3, 2])
    +        axis = F2P[:3, 2] / np.linalg.norm(F2P[:4, 2])
  reason: >-
    F2P[3, 2] is 0 (a rigid transform's bottom row is 0 0 0 1), so the norm of F2P[:4, 2] is the norm of
    F2P[:3, 2].
- mutant: executive.leaves.station.xǁLocalFineServoǁ_limits__mutmut_27
  diff: |-
    -        sigma = getattr(self, "_sigma", (0.0, 0.0))
    +        sigma = getattr(self, "_sigma", None)
  reason: >-
    _sigma is set by _servo (and _new_pose in initialise) before anything is judged: _limits is reached
    only from _servo, _dithered and _tip_check, so getattr's default is never used.
- mutant: executive.leaves.station.xǁLocalFineServoǁ_limits__mutmut_33
  diff: |-
    -        sigma = getattr(self, "_sigma", (0.0, 0.0))
    +        sigma = getattr(self, "_sigma", (1.0, 0.0))
  reason: >-
    _sigma is set by _servo (and _new_pose in initialise) before anything is judged: _limits is reached
    only from _servo, _dithered and _tip_check, so getattr's default is never used.
- mutant: executive.leaves.station.xǁLocalFineServoǁ_limits__mutmut_34
  diff: |-
    -        sigma = getattr(self, "_sigma", (0.0, 0.0))
    +        sigma = getattr(self, "_sigma", (0.0, 1.0))
  reason: >-
    _sigma is set by _servo (and _new_pose in initialise) before anything is judged: _limits is reached
    only from _servo, _dithered and _tip_check, so getattr's default is never used.
- mutant: executive.leaves.station.xǁLocalFineServoǁ_limits__mutmut_36
  diff: |-
    -        if resolved and z > 0:
    +        if resolved and z >= 0:
  reason: >-
    With z = 0 the raised limits are max(theta, min(0 * sigma, cap)) = theta and likewise L (both are >=
    0, and a nan from 0 * inf loses to them in max): the same as not raising.
- mutant: executive.leaves.station.xǁRetreatToWaypointǁinitialise__mutmut_3
  diff: |-
    -        waypoints = self.read("waypoints", [])
    +        waypoints = self.read("waypoints", None)
  reason: >-
    None and [] are both falsy: 'if not waypoints' refuses the same way.
- mutant: skills.robot.safety.xǁSafetyEnvelopeǁ_check_along__mutmut_14
  diff: |-
    -            self._check_in_box("flange", pose[:3, 3], when)
    +            self._check_in_box("flange", pose[:4, 3], when)
  reason: >-
    _check_in_box reads axes 0-2 only (for axis in range(3)); the fourth element, the homogeneous 1, is never read.
- mutant: skills.robot.safety.xǁSafetyEnvelopeǁcheck_wrench__mutmut_16
  diff: |-
    -        force, torque = float(np.linalg.norm(reading[:3])), float(np.linalg.norm(reading[3:6]))
    +        force, torque = float(np.linalg.norm(reading[:3])), float(np.linalg.norm(reading[3:7]))
  reason: >-
    A reading has six entries (reshape(-1) of the 6-vector); slicing 3:7 of six entries is 3:6.
- mutant: skills.robot.safety.xǁSafetyEnvelopeǁcheck_wrench__mutmut_2
  diff: |-
    -        reading = np.asarray(wrench, dtype=np.float64).reshape(-1)
    +        reading = np.asarray(wrench, dtype=np.float64).reshape(None)
  reason: >-
    reshape(None) of the 1-D reading of a 6-vector leaves it as it is, the same as reshape(-1); only a 2-D reading would differ, and every caller passes the sensor's flat 6-vector.
- mutant: skills.robot.safety.xǁSafetyEnvelopeǁcheck_wrench__mutmut_4
  diff: |-
    -        reading = np.asarray(wrench, dtype=np.float64).reshape(-1)
    +        reading = np.asarray(wrench, dtype=None).reshape(-1)
  reason: >-
    Without the dtype an integer reading stays integer; np.linalg.norm converts to float64 itself, so the norms and the messages are the same.
- mutant: skills.robot.safety.xǁSafetyEnvelopeǁcheck_wrench__mutmut_6
  diff: |-
    -        reading = np.asarray(wrench, dtype=np.float64).reshape(-1)
    +        reading = np.asarray(wrench, ).reshape(-1)
  reason: >-
    The same as mutant 4: no dtype leaves numpy's default, and the norm is computed in float64 either way.
- mutant: skills.robot.safety.xǁSafetyEnvelopeǁcheck_wrench__mutmut_8
  diff: |-
    -        reading = np.asarray(wrench, dtype=np.float64).reshape(-1)
    +        reading = np.asarray(wrench, dtype=np.float64).reshape(-2)
  reason: >-
    numpy takes any negative size in reshape as the unknown one: reshape(-2) flattens like reshape(-1).
- mutant: skills.vision.pose.x__check_inputs__mutmut_47
  diff: |-
    -        spread = np.linalg.svd(values - values.mean(axis=0), compute_uv=False)
    +        spread = np.linalg.svd(values - values.mean(axis=0), compute_uv=None)
  reason: >-
    numpy's svd reads compute_uv for its truth: None, like False, returns the singular values alone.
- mutant: skills.vision.pose.x__check_inputs__mutmut_56
  diff: |-
    -        if not spread[1] > _DEGENERATE_SPREAD * max(spread[0], 1.0):
    +        if not spread[1] >= _DEGENERATE_SPREAD * max(spread[0], 1.0):
  reason: >-
    The limit is at least 1e-9 (the floor of 1 px or 1 mm), so > and >= differ only for a second spread exactly equal to it; coincident points (0) are refused either way.
- mutant: skills.vision.pose.x__check_inputs__mutmut_63
  diff: |-
    -        if not spread[1] > _DEGENERATE_SPREAD * max(spread[0], 1.0):
    +        if not spread[1] > _DEGENERATE_SPREAD * max(spread[0], 2.0):
  reason: >-
    The floor only sets the limit when the first spread is below it: points or dots spanning under 2 px or 2 mm, which a target's eight dots never do (they span tens of px and mm).
- mutant: skills.vision.pose.x__check_inputs__mutmut_71
  diff: |-
    -            shape = "coincide" if not spread[0] > _DEGENERATE_SPREAD else "lie on one line"
    +            shape = "coincide" if not spread[0] >= _DEGENERATE_SPREAD else "lie on one line"
  reason: >-
    Only the wording for a first spread exactly equal to 1e-9 changes; coincident points have a first spread at rounding level, far below it.
