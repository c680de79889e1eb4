"""Target pose from its ordered dot centres: SQPnP, then weighted Levenberg-Marquardt, with covariance.

A circle's image is an ellipse whose centre is not the image of the circle's centre: for a 5 mm dot at
0.3 m tilted by 40 deg the two differ by ~0.05 px, which is more than the centre noise. When the dot
diameter is given, the refinement matches the measured ellipse centres to the predicted ellipse centres
of the dots (the pole of the line at infinity w.r.t. the projected circle's conic), so the pose is free
of this perspective bias.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import cv2
import numpy as np
from numpy.typing import ArrayLike

from skills import geometry
from skills.vision.camera import CameraModel
from skills.vision.decode import Detection, detect_targets
from skills.vision.images import check_image_for_camera

_MAX_ITERATIONS = 12
_STEP_TOLERANCE = 1e-10
_BIAS_ROUNDS = 2
# Points (or dots) whose second spread is below this share of the first (or of 1 px / 1 mm) lie on one
# line, as far as double precision can tell: no pose follows from them (SQPnP asserts, the SVD fails).
_DEGENERATE_SPREAD = 1e-9
# Two-fold ambiguity of a small flat target (IPPE's two solutions): the worse one is ruled out when
# its chi-square exceeds the better one's by this much (or by this factor without centre sigmas)...
AMBIGUITY_CHI2_MARGIN = 25.0
AMBIGUITY_RMS_RATIO = 2.0
# ...or, failing that, by the expected orientation when one solution is within the prior's tolerance and
# the other at least this much farther from it...
PRIOR_MARGIN_RAD = math.radians(5.0)
# ...and the pixels do not contradict it: a prior that picks the solution fitting worse by this chi-square
# (3 sigma of a one-parameter difference: P(chi2_1 > 9) = 0.27 %, or this RMS ratio without centre sigmas)
# is wrong, or the target not where it was expected: refused, never a wrong pose.
PRIOR_CONTRADICTION_CHI2 = 9.0
PRIOR_CONTRADICTION_RMS_RATIO = 1.5
# A point whose residual exceeds this many of its sigmas is left out (down to MIN_POINTS points).
OUTLIER_SIGMAS = 6.0
MIN_POINTS = 6
# A measurement whose rotation is this uncertain (one sigma, largest axis) is refused: a small flat target
# far away or seen frontally has a poorly determined tilt, and its error would reach a degree (the
# reported sigma is conservative, about twice the scatter measured on rendered frames).
MAX_ROTATION_SIGMA_DEG = 0.5


@dataclass(frozen=True)
class PoseEstimate:
    """Pose of a target in the camera.

    Attributes:
        M2C: (4, 4) target-to-camera transform (mm).
        reprojection_rms_px: RMS over the points of the image residual length.
        covariance: (6, 6) covariance of (rotation vector in rad, translation in mm); from the given
            centre sigmas when there are any, otherwise scaled by the residual (10 degrees of freedom
            for 8 points, so only a rough figure).
        n_points: number of points used.
        used: (N,) which of the given points were used (outliers left out).
        ambiguity: how IPPE's second solution was ruled out: "none" (one solution, or both the same
            within their uncertainty), "reprojection" (it fits clearly worse), "prior" (it is far from
            the expected orientation), "unresolved" (the pose is not to be trusted).
        alternative_rms_px: reprojection RMS of the other solution (NaN when there is none).
        alternative_M2C: (4, 4) the other solution (None when there is none).
    """

    M2C: np.ndarray = field(repr=False)
    reprojection_rms_px: float
    covariance: np.ndarray = field(repr=False)
    n_points: int
    used: np.ndarray | None = field(default=None, repr=False)
    ambiguity: str = "none"
    alternative_rms_px: float = float("nan")
    alternative_M2C: np.ndarray | None = field(default=None, repr=False)

    @property
    def resolved(self) -> bool:
        """False when the two-fold ambiguity could be settled neither by the pixels nor by the prior."""
        return self.ambiguity != "unresolved"

    @property
    def translation_sigma_mm(self) -> np.ndarray:
        """(3,) standard deviations of the translation."""
        return np.sqrt(np.clip(np.diag(self.covariance)[3:], 0.0, None))

    @property
    def rotation_sigma_rad(self) -> np.ndarray:
        """(3,) standard deviations of the rotation-vector components."""
        return np.sqrt(np.clip(np.diag(self.covariance)[:3], 0.0, None))


def estimate_pose(
    points_px: ArrayLike,
    dots_mm: ArrayLike,
    camera: CameraModel,
    sigmas_px: ArrayLike | None = None,
    *,
    dot_diameter_mm: float | None = None,
    R_prior: ArrayLike | None = None,
    prior_tolerance_rad: float = math.radians(20.0),
    reject_outliers: bool = True,
    normal_prior: ArrayLike | None = None,
) -> PoseEstimate:
    """Solve the target pose from image points and the dots' measured 3D coordinates.

    Every start (SQPnP, IPPE's two solutions) is refined; the best fit is kept and the second distinct
    one, if any, must be ruled out by the pixels or by the expected orientation (see ``ambiguity``).
    Points whose residual is far beyond their sigma are left out, down to MIN_POINTS.

    Args:
        points_px: (N, 2) measured (distorted) dot centres, N >= 4, in the order of ``dots_mm``.
        dots_mm: (N, 3) dot centres in the target frame (the measured Q_j of the task table).
        camera: intrinsics and distortion.
        sigmas_px: (N,) centre uncertainties used as weights; None, or any non-finite value, means
            equal weights.
        dot_diameter_mm: when given, correct the perspective bias of ellipse centres (module docstring).
        R_prior: (3, 3) or (4, 4) the expected orientation of the target in the camera (from the arm
            pose and the task table), used only to choose between the two solutions of a flat target.
        prior_tolerance_rad: how far from ``R_prior`` (or ``normal_prior``) a solution may be and still be
            chosen by it.
        reject_outliers: False uses every point given (a pose that must rest on exactly these dots).
        normal_prior: (3,) the expected direction of the target's normal (its +z axis) in the camera,
            when only that is known (a drawing gives a surface's normal, not the target's spin); used
            like ``R_prior``, on the angle between each solution's normal and it. Ignored with ``R_prior``.

    Raises:
        ValueError: on mismatched or non-finite shapes, fewer than 4 points, points or dots that coincide
            or lie on one line, non-positive sigmas, or points no solver finds a pose for.
    """
    points, obj, sigmas = _check_inputs(points_px, dots_mm, sigmas_px)
    if dot_diameter_mm is not None and not dot_diameter_mm > 0:
        msg = f"estimate_pose: expected a positive dot diameter in mm, got {dot_diameter_mm}"
        raise ValueError(msg)
    if R_prior is not None:
        R_prior = geometry.check_transform(R_prior, "estimate_pose R_prior")[:3, :3] if np.shape(R_prior) == (4, 4) else np.asarray(R_prior, float)
    prior = None if R_prior is None and normal_prior is None else _Prior(R_prior, normal_prior)
    weights = np.ones(len(points)) if sigmas is None else 1.0 / sigmas
    used = np.ones(len(points), dtype=bool)
    while True:
        solutions = _solutions(points[used], obj[used], weights[used], camera, dot_diameter_mm)
        best = solutions[0]
        normalised = np.linalg.norm(best[2], axis=1) * weights[used]
        limit = OUTLIER_SIGMAS if sigmas is not None else OUTLIER_SIGMAS * max(float(np.median(normalised)), 1e-9)
        if not reject_outliers or np.count_nonzero(used) <= MIN_POINTS or float(np.max(normalised)) <= limit:
            break
        used[np.flatnonzero(used)[int(np.argmax(normalised))]] = False
    params, cost, errors, jacobian = best
    rms = float(math.sqrt(np.mean(np.sum(errors**2, axis=1))))
    covariance = _covariance(jacobian, errors, weights[used], sigmas is not None)
    ambiguity, alternative_rms, alternative = "none", float("nan"), None
    if len(solutions) > 1:
        other = solutions[1]
        alternative_rms = float(math.sqrt(np.mean(np.sum(other[2] ** 2, axis=1))))
        alternative = other[0]
        ambiguity = _settle(params, cost, other[0], other[1], covariance, sigmas is not None, prior, prior_tolerance_rad)
        if ambiguity == "prior-other":  # the prior prefers the one that fits a little worse
            alternative = params
            params, cost, errors, jacobian = other
            rms, alternative_rms = alternative_rms, rms
            covariance = _covariance(jacobian, errors, weights[used], sigmas is not None)
            ambiguity = "prior"
    return PoseEstimate(params_to_M2C(params), rms, covariance, int(np.count_nonzero(used)), used, ambiguity, alternative_rms,
                        None if alternative is None else params_to_M2C(alternative))


def _solutions(points, obj, weights, camera, dot_diameter_mm):
    """Refined distinct pose solutions, best first: (params, weighted cost, errors (N, 2), jacobian).

    Starts: SQPnP and IPPE's two solutions of the flat target (z forced to 0; the refinement uses the
    measured 3D dots). Starts that refine to the same pose are merged.
    """
    K, dist = camera.K, camera.dist
    starts = []
    ok, rvec, tvec = cv2.solvePnP(obj, points, K, dist, flags=cv2.SOLVEPNP_SQPNP)
    if ok:
        starts.append(np.concatenate([rvec.ravel(), tvec.ravel()]))
    flat = obj.copy()
    flat[:, 2] = 0.0
    try:
        count, rvecs, tvecs, _ = cv2.solvePnPGeneric(flat, points, K, dist, flags=cv2.SOLVEPNP_IPPE)
    except cv2.error:
        count = 0
    for k in range(count):
        starts.append(np.concatenate([np.asarray(rvecs[k]).ravel(), np.asarray(tvecs[k]).ravel()]))
    if not starts:
        msg = "estimate_pose: neither SQPnP nor IPPE found a pose for these points"
        raise ValueError(msg)
    refined = []
    for start in starts:
        params = _refine(start, obj, points, weights, K, dist)
        observed = points
        if dot_diameter_mm is not None:
            for _ in range(_BIAS_ROUNDS):
                # The bias changes slowly with the pose, so it is held fixed within each refinement.
                observed = points - ellipse_centre_bias(params_to_M2C(params), obj, dot_diameter_mm / 2.0, camera)
                params = _refine(params, obj, observed, weights, K, dist)
        predicted, jacobian = _project(params, obj, K, dist)
        errors = predicted.reshape(-1, 2) - observed
        if params_to_M2C(params)[2, 3] <= 0:
            continue  # behind the camera
        cost = float(np.sum((errors * weights[:, None]) ** 2))
        if any(_rotation_between(params, other[0]) < math.radians(0.01) and abs(params[5] - other[0][5]) < 1e-3 * abs(params[5]) for other in refined):
            continue
        refined.append((params, cost, errors, jacobian))
    if not refined:
        msg = "estimate_pose: no pose in front of the camera fits these points"
        raise ValueError(msg)
    refined.sort(key=lambda r: r[1])
    return refined[:2]


def _rotation_between(params_a, params_b) -> float:
    Ra, _ = cv2.Rodrigues(np.asarray(params_a[:3], float))
    Rb, _ = cv2.Rodrigues(np.asarray(params_b[:3], float))
    return geometry.rotation_angle(geometry.make_transform(Ra.T @ Rb, (0.0, 0.0, 0.0)))


@dataclass(frozen=True)
class _Prior:
    """An expected orientation: a whole rotation, or only the target's normal (its +z axis)."""

    R: np.ndarray | None
    normal: ArrayLike | None

    def angle_to(self, params) -> float:
        """How far the solution ``params`` is from the expected orientation (rad)."""
        R, _ = cv2.Rodrigues(np.asarray(params[:3], float))
        if self.R is not None:
            return geometry.rotation_angle(geometry.make_transform(self.R.T @ R, (0.0, 0.0, 0.0)))
        normal = np.asarray(self.normal, float)
        return float(np.arccos(np.clip(R[:, 2] @ normal / np.linalg.norm(normal), -1.0, 1.0)))


def _settle(params, cost, other_params, other_cost, covariance, absolute, prior, prior_tolerance_rad) -> str:
    """How the second solution is ruled out: none, reprojection, prior (or prior-other), unresolved.

    The prior settles it only when one solution is within its tolerance, the other clearly farther,
    and the pixels do not favour the other one (``PRIOR_CONTRADICTION_CHI2``): a prior near the
    wrong pose then leaves it unresolved rather than choosing that pose.
    """
    apart = _rotation_between(params, other_params)
    rotation_sigma = math.sqrt(max(float(np.max(np.linalg.eigvalsh(covariance[:3, :3]))), 0.0))
    if apart <= 3.0 * rotation_sigma:
        return "none"  # the same pose within its own uncertainty: the covariance already says how good it is
    if absolute and other_cost - cost >= AMBIGUITY_CHI2_MARGIN:
        return "reprojection"
    if not absolute and other_cost >= AMBIGUITY_RMS_RATIO**2 * max(cost, 1e-300):
        return "reprojection"
    if prior is not None:
        to_best, to_other = prior.angle_to(params), prior.angle_to(other_params)
        if to_best <= prior_tolerance_rad and to_other >= to_best + PRIOR_MARGIN_RAD:
            return "prior"
        contradicted = (other_cost - cost >= PRIOR_CONTRADICTION_CHI2 if absolute
                        else other_cost >= PRIOR_CONTRADICTION_RMS_RATIO**2 * max(cost, 1e-300))
        if to_other <= prior_tolerance_rad and to_best >= to_other + PRIOR_MARGIN_RAD and not contradicted:
            return "prior-other"
    return "unresolved"


def locate_target(
    image: np.ndarray,
    camera: CameraModel,
    code: str,
    dots_mm: ArrayLike,
    *,
    dot_diameter_mm: float | None = 5.0,
    R_prior: ArrayLike | None = None,
    **detector_options,
) -> tuple[Detection, PoseEstimate] | None:
    """Find the target with ``code`` in a frame and estimate its pose in the camera.

    Returns:
        (detection, pose), or None when the code is not seen exactly once or its pose is refused
        (see :func:`measure_detection`).

    Raises:
        ValueError: on a bad image (see ``images.check_image``) or one whose size differs from the camera's.
    """
    check_image_for_camera(image, camera)
    matches = [d for d in detect_targets(image, **detector_options) if d.code == code]
    if len(matches) != 1:
        return None
    pose, _ = measure_detection(matches[0], dots_mm, camera, dot_diameter_mm=dot_diameter_mm, R_prior=R_prior)
    return None if pose is None else (matches[0], pose)


def measure_detection(
    detection: Detection,
    dots_mm: ArrayLike,
    camera: CameraModel,
    *,
    dot_diameter_mm: float | None = 5.0,
    R_prior: ArrayLike | None = None,
    max_rotation_sigma_deg: float = MAX_ROTATION_SIGMA_DEG,
    keep_unresolved: bool = False,
    normal_prior: ArrayLike | None = None,
    prior_tolerance_rad: float = math.radians(20.0),
) -> tuple[PoseEstimate | None, str]:
    """The pose of a decoded target from its clean dots only, or None and the reason it is refused.

    Dots the detector flagged (partly hidden, merged: ``Dot.clean`` False) are left out; fewer than
    MIN_POINTS clean dots, a two-fold ambiguity that cannot be settled, or a rotation one-sigma above
    ``max_rotation_sigma_deg`` refuse the target rather than measure it badly. ``pose.used`` is over all 8 dots (flagged ones False).
    ``normal_prior`` (the target's expected normal in the camera, e.g. from a drawing) settles the
    ambiguity like ``R_prior`` (see :func:`estimate_pose`), within ``prior_tolerance_rad``.
    With ``keep_unresolved`` an unsettled ambiguity returns the pose (``ambiguity`` "unresolved", both
    solutions in ``M2C`` and ``alternative_M2C``) with the reason, for a caller that settles it otherwise
    (a second view from a known arm motion, ``skills.vision.two_views``).
    """
    clean = np.array([d.clean for d in detection.dots], dtype=bool) if detection.dots else np.ones(len(detection.points_px), bool)
    if np.count_nonzero(clean) < MIN_POINTS:
        return None, f"{np.count_nonzero(clean)} clean dots of {len(clean)} (at least {MIN_POINTS} needed)"
    obj = np.asarray(dots_mm, dtype=np.float64)
    sigmas = detection.sigmas_px[clean] if detection.sigmas_px is not None else None
    pose = estimate_pose(detection.points_px[clean], obj[clean], camera, sigmas, dot_diameter_mm=dot_diameter_mm, R_prior=R_prior,
                         normal_prior=normal_prior, prior_tolerance_rad=prior_tolerance_rad)
    used = np.zeros(len(clean), dtype=bool)
    used[np.flatnonzero(clean)[pose.used]] = True
    pose = dataclasses.replace(pose, used=used)
    if not pose.resolved:
        reason = (f"two poses fit (reprojection {pose.reprojection_rms_px:.3f} and {pose.alternative_rms_px:.3f} px) "
                  "and the expected orientation does not tell them apart")
        return (pose if keep_unresolved else None), reason
    rotation_sigma = math.degrees(float(np.max(pose.rotation_sigma_rad)))
    if not rotation_sigma <= max_rotation_sigma_deg:
        return None, f"rotation too uncertain: one sigma {rotation_sigma:.2f} deg (at most {max_rotation_sigma_deg})"
    return pose, ""


def sight_from_image(points_px: ArrayLike, dots_mm: ArrayLike, K: ArrayLike) -> np.ndarray | None:
    """(3,) where a decoded target is in the camera, from its image alone (no pose): the ray through the
    mean of its dots, as long as its depth, which comes from the affine map of the dots (mm, in the
    target's plane) onto their images (px), whose larger singular value is focal length / depth
    whatever the tilt (to within the lens's distortion). None when the dots do not match."""
    points = np.asarray(points_px, float)
    dots = np.asarray(dots_mm, float)[:, :2]
    if points.shape != (len(dots), 2) or len(dots) < 3:
        return None
    affine = np.linalg.lstsq(np.column_stack([dots, np.ones(len(dots))]), points, rcond=None)[0][:2]
    K = np.asarray(K, float)
    depth = float(K[0, 0]) / float(np.linalg.svd(affine, compute_uv=False)[0])  # along the optical axis
    ray = np.linalg.solve(K, np.array([*np.mean(points, axis=0), 1.0]))          # z = 1
    return ray * depth


def ellipse_centres(M2C: np.ndarray, dots_mm: ArrayLike, radius_mm: float, camera: CameraModel) -> np.ndarray:
    """Predicted image ellipse centres (N, 2) px of circular dots lying parallel to the target plane.

    In normalised coordinates the dual conic of a circle (centre X, unit normal n, radius r, camera
    frame) is C* = r^2 (I - n n^T) - X X^T; the ellipse centre is (C*_13, C*_23) / C*_33.
    Distortion is applied to that centre (its effect on the offset is second order).
    """
    dots_C = geometry.transform_points(M2C, dots_mm)
    normal = np.asarray(M2C, float)[:3, 2]
    r2 = radius_mm * radius_mm
    column = r2 * (np.array([0.0, 0.0, 1.0]) - normal * normal[2])[None, :] - dots_C * dots_C[:, 2:3]
    centres = column[:, :2] / column[:, 2:3]
    return camera.normalised_to_pixels(centres)


def ellipse_centre_bias(M2C: np.ndarray, dots_mm: ArrayLike, radius_mm: float, camera: CameraModel) -> np.ndarray:
    """(N, 2) offset in px of each dot's ellipse centre from the projection of its circle centre."""
    dots_C = geometry.transform_points(M2C, dots_mm)
    return ellipse_centres(M2C, dots_mm, radius_mm, camera) - camera.project(dots_C)


def params_to_M2C(params: np.ndarray) -> np.ndarray:
    """(rvec, tvec) (6,) as OpenCV uses them -> 4x4 target-to-camera transform."""
    rotation, _ = cv2.Rodrigues(np.asarray(params[:3], dtype=np.float64))
    return geometry.make_transform(rotation, params[3:6])


def _check_inputs(points_px, dots_mm, sigmas_px):
    points = np.asarray(points_px, dtype=np.float64)
    obj = np.asarray(dots_mm, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 2 or len(points) < 4:
        msg = f"estimate_pose: expected image points with shape (N, 2), N >= 4, got shape {points.shape}"
        raise ValueError(msg)
    if obj.shape != (len(points), 3):
        msg = f"estimate_pose: expected dots_mm with shape ({len(points)}, 3) to match the image points, got shape {obj.shape}"
        raise ValueError(msg)
    if not (np.all(np.isfinite(points)) and np.all(np.isfinite(obj))):
        msg = "estimate_pose: expected finite image points and dot coordinates, got NaN or infinity"
        raise ValueError(msg)
    for name, values, unit in (("image points", points, "px"), ("dots_mm", obj, "mm")):
        spread = np.linalg.svd(values - values.mean(axis=0), compute_uv=False)
        if not spread[1] > _DEGENERATE_SPREAD * max(spread[0], 1.0):
            shape = "coincide" if not spread[0] > _DEGENERATE_SPREAD else "lie on one line"
            msg = (f"estimate_pose: expected {name} not all on one line, got {len(values)} that {shape} "
                   f"(spreads {spread[0]:.3g} and {spread[1]:.3g} {unit}): no pose can be solved from them")
            raise ValueError(msg)
    sigmas = None
    if sigmas_px is not None:
        sigmas = np.asarray(sigmas_px, dtype=np.float64).ravel()
        if sigmas.shape != (len(points),):
            msg = f"estimate_pose: expected {len(points)} centre sigmas, got {sigmas.size}"
            raise ValueError(msg)
        if not np.all(np.isfinite(sigmas)):
            sigmas = None
        elif np.any(sigmas <= 0):
            msg = f"estimate_pose: expected positive centre sigmas, got {sigmas.tolist()}"
            raise ValueError(msg)
    return points, obj, sigmas


def _project(params, obj, K, dist):
    """Projected points (2N,) and their Jacobian (2N, 6) w.r.t. (rvec, tvec)."""
    projected, jacobian = cv2.projectPoints(obj, params[:3], params[3:6], K, dist)
    return projected.reshape(-1), jacobian[:, :6]


def _refine(params, obj, observed, weights, K, dist):
    """Weighted Levenberg-Marquardt on the reprojection error, from a good start."""
    w = np.repeat(weights, 2)
    target = observed.reshape(-1)
    predicted, jacobian = _project(params, obj, K, dist)
    residual = w * (predicted - target)
    cost = float(residual @ residual)
    damping = 1e-6
    for _ in range(_MAX_ITERATIONS):
        J = jacobian * w[:, None]
        normal = J.T @ J
        gradient = J.T @ residual
        step = -np.linalg.solve(normal + damping * np.diag(np.diag(normal)), gradient)
        trial = params + step
        predicted_t, jacobian_t = _project(trial, obj, K, dist)
        residual_t = w * (predicted_t - target)
        cost_t = float(residual_t @ residual_t)
        if cost_t <= cost:
            params, jacobian, residual, cost = trial, jacobian_t, residual_t, cost_t
            damping = max(damping / 10.0, 1e-12)
            if float(step @ step) < _STEP_TOLERANCE * (1.0 + float(params @ params)):
                break
        else:
            damping *= 10.0
            if damping > 1e6:
                break
    return params


def _covariance(jacobian, errors, weights, weights_are_sigmas):
    """(J^T W J)^-1 with W from the sigmas, or scaled by the residual variance when there are none."""
    w = np.repeat(weights, 2)
    J = jacobian * w[:, None]
    try:
        covariance = np.linalg.inv(J.T @ J)
    except np.linalg.LinAlgError:
        return np.full((6, 6), np.inf)
    if not weights_are_sigmas:
        dof = max(errors.size - 6, 1)
        covariance *= float(np.sum(errors**2)) / dof
    return covariance
