"""Target pose from its ordered dot centres: SQPnP, then weighted Levenberg-Marquardt, with covariance.

A circle's image is an ellipse whose centre is not the image of the circle's centre: for a 5 mm dot at
0.3 m tilted by 40 deg the two differ by ~0.05 px, which is more than the centre noise. When the dot
diameter is given, the refinement matches the measured ellipse centres to the predicted ellipse centres
of the dots (the pole of the line at infinity w.r.t. the projected circle's conic), so the pose is free
of this perspective bias.
"""

from __future__ import annotations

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
    """

    M2C: np.ndarray = field(repr=False)
    reprojection_rms_px: float
    covariance: np.ndarray = field(repr=False)
    n_points: int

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
) -> PoseEstimate:
    """Solve the target pose from image points and the dots' measured 3D coordinates.

    Args:
        points_px: (N, 2) measured (distorted) dot centres, N >= 4, in the order of ``dots_mm``.
        dots_mm: (N, 3) dot centres in the target frame (the measured Q_j of the task table).
        camera: intrinsics and distortion.
        sigmas_px: (N,) centre uncertainties used as weights; None, or any non-finite value, means
            equal weights.
        dot_diameter_mm: when given, correct the perspective bias of ellipse centres (module docstring).

    Raises:
        ValueError: on mismatched or non-finite shapes, fewer than 4 points, or non-positive sigmas.
    """
    points, obj, sigmas = _check_inputs(points_px, dots_mm, sigmas_px)
    if dot_diameter_mm is not None and not dot_diameter_mm > 0:
        msg = f"estimate_pose: expected a positive dot diameter in mm, got {dot_diameter_mm}"
        raise ValueError(msg)
    K, dist = camera.K, camera.dist
    ok, rvec, tvec = cv2.solvePnP(obj, points, K, dist, flags=cv2.SOLVEPNP_SQPNP)
    if not ok:
        msg = "estimate_pose: SQPnP found no pose for these points"
        raise ValueError(msg)
    params = np.concatenate([rvec.ravel(), tvec.ravel()])
    weights = np.ones(len(points)) if sigmas is None else 1.0 / sigmas
    observed = points
    params = _refine(params, obj, observed, weights, K, dist)
    if dot_diameter_mm is not None:
        for _ in range(_BIAS_ROUNDS):
            # The bias changes slowly with the pose, so it is held fixed within each refinement.
            observed = points - ellipse_centre_bias(params_to_M2C(params), obj, dot_diameter_mm / 2.0, camera)
            params = _refine(params, obj, observed, weights, K, dist)
    predicted, jacobian = _project(params, obj, K, dist)
    errors = predicted.reshape(-1, 2) - observed
    rms = float(math.sqrt(np.mean(np.sum(errors**2, axis=1))))
    covariance = _covariance(jacobian, errors, weights, sigmas is not None)
    return PoseEstimate(params_to_M2C(params), rms, covariance, len(points))


def locate_target(
    image: np.ndarray,
    camera: CameraModel,
    code: str,
    dots_mm: ArrayLike,
    *,
    dot_diameter_mm: float | None = 5.0,
    **detector_options,
) -> tuple[Detection, PoseEstimate] | None:
    """Find the target with ``code`` in a frame and estimate its pose in the camera.

    Returns:
        (detection, pose), or None when the code is not seen exactly once.

    Raises:
        ValueError: on a bad image (see ``images.check_image``) or one whose size differs from the camera's.
    """
    check_image_for_camera(image, camera)
    matches = [d for d in detect_targets(image, **detector_options) if d.code == code]
    if len(matches) != 1:
        return None
    detection = matches[0]
    pose = estimate_pose(detection.points_px, dots_mm, camera, detection.sigmas_px, dot_diameter_mm=dot_diameter_mm)
    return detection, pose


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
