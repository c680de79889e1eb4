"""Reprojection-error refinement (bundle adjustment) for intrinsics, AX = ZB and AX = XB.

The model predicts where a *detector* finds each dot: the centre of the imaged ellipse, not the
projection of the dot's centre. The two differ by up to ~0.4 px for the rig's boards at 25 deg tilt,
which is more than the precision the calibration is after, so the ellipse centre is computed exactly
from the circle's dual conic (``c* = p p^T - r^2 (h1 h1^T + h2 h2^T)``, centre = pole of the line at
infinity) in undistorted normalised coordinates and then distorted; the distortion is nearly affine
over one dot, so the remaining error is second order.

Each rigid transform is a 6-vector ``(w, dt)`` relative to a reference ``T0``: ``R = exp(w) R0``,
``t = t0 + dt``, so ``w`` is a small rotation in the destination frame and the covariance of
``(w, dt)`` is the uncertainty of the transform in the destination frame (rad, mm).

Tabb & Ahmad Yousef (2017) call this kind of cost "rp1" (reprojection, intrinsics fixed).
Uncertainties come from the Jacobian at the solution (:func:`solve`) and leave out the intrinsics'
own errors: in the simulated benchmark G2P's true error is a few times its one-sigma.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from skills import geometry
from skills.vision.calibration.board import DotBoard
from skills.vision.camera import CameraModel

STEP = 1e-6  # central-difference step for rotations (rad) and translations (mm)


def ellipse_centres(board2C: ArrayLike, points_mm: ArrayLike, radii_mm: ArrayLike | None) -> np.ndarray:
    """Centres of the imaged dots in undistorted normalised coordinates.

    Args:
        board2C: (4, 4) or (V, 4, 4) board-to-camera transforms.
        points_mm: (N, 3) dot centres in the board frame (dots lie parallel to the board plane).
        radii_mm: (N,) dot radii, or None for the projection of the centres.

    Returns:
        (N, 2) or (V, N, 2).
    """
    T = np.asarray(board2C, dtype=np.float64)
    single = T.ndim == 2
    T = T.reshape(-1, 4, 4)
    points = np.asarray(points_mm, dtype=np.float64).reshape(-1, 3)
    p = np.einsum("vij,nj->vni", T[:, :3, :3], points) + T[:, None, :3, 3]
    if radii_mm is None:
        out = p[..., :2] / p[..., 2:3]
    else:
        r2 = np.asarray(radii_mm, dtype=np.float64).reshape(1, -1, 1) ** 2
        h1 = T[:, None, :3, 0]
        h2 = T[:, None, :3, 1]
        numerator = p[..., :2] * p[..., 2:3] - r2 * (h1[..., :2] * h1[..., 2:3] + h2[..., :2] * h2[..., 2:3])
        denominator = p[..., 2:3] ** 2 - r2 * (h1[..., 2:3] ** 2 + h2[..., 2:3] ** 2)
        out = numerator / denominator
    return out[0] if single else out


def project_dots(camera: CameraModel, board2C: ArrayLike, board: DotBoard, exact_centres: bool = True) -> np.ndarray:
    """Pixels (N, 2) (or (V, N, 2)) where a detector finds the board's dots."""
    radii = board.radii_mm() if exact_centres else None
    xy = ellipse_centres(board2C, board.points_mm(), radii)
    return camera.normalised_to_pixels(xy.reshape(-1, 2)).reshape(xy.shape)


def compose(delta: ArrayLike, T0: np.ndarray) -> np.ndarray:
    """``T0`` moved by a 6-vector ``(w, dt)``: R = exp(w) R0, t = t0 + dt."""
    delta = np.asarray(delta, dtype=np.float64)
    out = np.eye(4)
    out[:3, :3] = Rotation.from_rotvec(delta[:3]).as_matrix() @ T0[:3, :3]
    out[:3, 3] = T0[:3, 3] + delta[3:]
    return out


def compose_many(deltas: np.ndarray, T0s: np.ndarray) -> np.ndarray:
    """(V, 4, 4) transforms from (V, 6) deltas on (V, 4, 4) references."""
    deltas = np.asarray(deltas, dtype=np.float64).reshape(-1, 6)
    out = np.tile(np.eye(4), (len(deltas), 1, 1))
    out[:, :3, :3] = Rotation.from_rotvec(deltas[:, :3]).as_matrix() @ T0s[:, :3, :3]
    out[:, :3, 3] = T0s[:, :3, 3] + deltas[:, 3:]
    return out


@dataclass(frozen=True)
class TransformStd:
    """One-sigma uncertainty of a transform: small rotation (rad) and translation (mm) per axis."""

    rotation_rad: np.ndarray = field(repr=False)
    translation_mm: np.ndarray = field(repr=False)
    covariance: np.ndarray | None = field(default=None, repr=False)

    @classmethod
    def from_covariance(cls, covariance: np.ndarray) -> "TransformStd":
        covariance = np.asarray(covariance, dtype=np.float64).reshape(6, 6)
        sigma = np.sqrt(np.clip(np.diag(covariance), 0.0, None))
        return cls(sigma[:3], sigma[3:], covariance)

    @property
    def rotation_deg(self) -> float:
        """Total one-sigma rotation (deg), the root sum of squares of the three axes."""
        return float(np.degrees(np.linalg.norm(self.rotation_rad)))

    @property
    def translation_total_mm(self) -> float:
        return float(np.linalg.norm(self.translation_mm))


@dataclass(frozen=True)
class Solution:
    """What a least-squares refinement returns: parameters, residuals, covariance."""

    x: np.ndarray = field(repr=False)
    residuals: np.ndarray = field(repr=False)
    covariance: np.ndarray = field(repr=False)
    rms: float
    iterations: int
    message: str


def solve(
    residual: Callable[[np.ndarray], np.ndarray],
    x0: np.ndarray,
    shared: int,
    per_view: int,
    rows_per_view: Sequence[np.ndarray],
    steps: np.ndarray | None = None,
    max_iterations: int = 100,
) -> Solution:
    """Minimise ``|residual(x)|^2`` with a grouped central-difference Jacobian.

    Parameters ``x[:shared]`` touch every residual; then one block of ``per_view`` parameters per
    view that touches only that view's rows (``rows_per_view[v]``), so one evaluation perturbs the
    same component of every view at once (6 + shared groups instead of 6 V + shared columns).
    Levenberg-Marquardt (MINPACK) does the rest. The covariance is ``s^2 (J^T J)^-1`` with the
    a-posteriori variance factor ``s^2``; everything not among the parameters (intrinsics in the
    extrinsic refinements, the board geometry) counts as exact, so it is a lower bound.
    """
    x0 = np.asarray(x0, dtype=np.float64)
    n_views = len(rows_per_view)
    steps = np.full(x0.size, STEP) if steps is None else np.asarray(steps, dtype=np.float64)
    size = residual(x0).size
    view_of_row = np.full(size, -1)
    for v, rows in enumerate(rows_per_view):
        view_of_row[rows] = v
    own = np.flatnonzero(view_of_row >= 0)

    def jacobian(x: np.ndarray) -> np.ndarray:
        J = np.zeros((size, x.size))
        for j in range(shared):
            dx = np.zeros_like(x)
            dx[j] = steps[j]
            J[:, j] = (residual(x + dx) - residual(x - dx)) / (2.0 * steps[j])
        for k in range(per_view):
            columns = shared + np.arange(n_views) * per_view + k
            dx = np.zeros_like(x)
            dx[columns] = steps[columns]
            difference = (residual(x + dx) - residual(x - dx)) / (2.0 * steps[columns[0]])
            J[own, columns[view_of_row[own]]] = difference[own]
        return J

    result = least_squares(
        residual, x0, jac=jacobian, method="lm", x_scale="jac",
        ftol=1e-15, xtol=1e-15, gtol=1e-15, max_nfev=max_iterations,
    )
    J = result.jac
    dof = max(result.fun.size - x0.size, 1)
    variance = float(result.fun @ result.fun) / dof
    covariance = variance * np.linalg.pinv(J.T @ J)
    rms = float(np.sqrt(np.mean(result.fun**2))) if result.fun.size else 0.0
    return Solution(result.x, result.fun, covariance, rms, int(result.nfev), str(result.message))


def _view_rows(points_per_view: Sequence[int], offset: int = 0) -> list[np.ndarray]:
    rows, start = [], offset
    for count in points_per_view:
        rows.append(np.arange(start, start + 2 * count))
        start += 2 * count
    return rows


def per_view_rms(residuals: np.ndarray, points_per_view: Sequence[int]) -> np.ndarray:
    """RMS reprojection error (px) of each view's points from a stacked residual vector."""
    out, start = [], 0
    for count in points_per_view:
        chunk = residuals[start : start + 2 * count].reshape(-1, 2)
        out.append(float(np.sqrt(np.mean(np.sum(chunk**2, axis=1)))))
        start += 2 * count
    return np.asarray(out)


@dataclass(frozen=True)
class IntrinsicsRefinement:
    """Intrinsics and board poses refined with the ellipse-centre model."""

    K: np.ndarray = field(repr=False)
    dist: np.ndarray = field(repr=False)
    board2C: np.ndarray = field(repr=False)
    rms_px: float
    per_view_rms_px: np.ndarray = field(repr=False)
    intrinsics_std: np.ndarray = field(repr=False)  # fx, fy, cx, cy, k1, k2, p1, p2, k3


def refine_intrinsics(
    board: DotBoard, image_points: Sequence[np.ndarray], image_size: tuple[int, int],
    K0: np.ndarray, dist0: np.ndarray, board2C0: Sequence[np.ndarray],
) -> IntrinsicsRefinement:
    """Refine fx, fy, cx, cy, k1, k2, p1, p2, k3 and every view's board pose (points in board order)."""
    observed = np.concatenate([np.asarray(p, dtype=np.float64).reshape(-1, 2) for p in image_points]).ravel()
    references = np.stack([np.asarray(T, dtype=np.float64) for T in board2C0])
    n_views, n_points = len(references), board.count
    width, height = image_size
    points, radii = board.points_mm(), board.radii_mm()

    def model(x: np.ndarray) -> np.ndarray:
        fx, fy, cx, cy = x[:4]
        camera = CameraModel("refine", width, height, np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1.0]]), x[4:9])
        poses = compose_many(x[9:].reshape(n_views, 6), references)
        xy = ellipse_centres(poses, points, radii).reshape(-1, 2)
        return camera.normalised_to_pixels(xy).ravel()

    K0 = np.asarray(K0, dtype=np.float64)
    x0 = np.concatenate([[K0[0, 0], K0[1, 1], K0[0, 2], K0[1, 2]], np.asarray(dist0, float).ravel()[:5], np.zeros(6 * n_views)])
    steps = np.concatenate([[1e-4, 1e-4, 1e-4, 1e-4], np.full(5, 1e-7), np.full(6 * n_views, STEP)])
    counts = [n_points] * n_views
    solution = solve(lambda x: model(x) - observed, x0, 9, 6, _view_rows(counts), steps)
    x = solution.x
    K = np.array([[x[0], 0.0, x[2]], [0.0, x[1], x[3]], [0.0, 0.0, 1.0]])
    poses = compose_many(x[9:].reshape(n_views, 6), references)
    return IntrinsicsRefinement(
        K, x[4:9].copy(), poses, solution.rms * np.sqrt(2.0), per_view_rms(solution.residuals, counts),
        np.sqrt(np.clip(np.diag(solution.covariance)[:9], 0.0, None)),
    )


@dataclass(frozen=True)
class RobotWorldRefinement:
    """AX = ZB refined by reprojection: the two-camera extrinsic and the boards' relation."""

    G2P: np.ndarray = field(repr=False)
    boardG2boardP: np.ndarray = field(repr=False)
    boardP2P: np.ndarray = field(repr=False)  # (V, 4, 4) rig pose per view
    G2P_std: TransformStd
    rms_px_local: float
    rms_px_global: float
    per_view_rms_px_local: np.ndarray = field(repr=False)
    per_view_rms_px_global: np.ndarray = field(repr=False)


def refine_robot_world(
    local_board: DotBoard, local_points: Sequence[np.ndarray], local_camera: CameraModel,
    global_board: DotBoard, global_points: Sequence[np.ndarray], global_camera: CameraModel,
    G2P0: np.ndarray, boardG2boardP0: np.ndarray, boardP2P0: Sequence[np.ndarray],
) -> RobotWorldRefinement:
    """Refine ``G2P`` from simultaneous views of two fixed boards, one per camera.

    Model per view v: local dots ``project(P, boardP2P_v)``, global dots
    ``project(G, inv(G2P) @ boardP2P_v @ boardG2boardP)``. Unknowns: G2P, boardG2boardP, and
    the V rig poses ``boardP2P_v``; residuals in pixels.
    """
    n_views = len(local_points)
    if len(global_points) != n_views or len(boardP2P0) != n_views:
        msg = f"refine_robot_world: expected as many global views and poses as local views ({n_views}), got {len(global_points)} and {len(boardP2P0)}"
        raise ValueError(msg)
    local_obs = np.stack([np.asarray(p, float).reshape(-1, 2) for p in local_points])
    global_obs = np.stack([np.asarray(p, float).reshape(-1, 2) for p in global_points])
    observed = np.concatenate([np.concatenate([l.ravel(), g.ravel()]) for l, g in zip(local_obs, global_obs)])
    G2P0 = geometry.check_transform(G2P0, "G2P initial guess")
    Z0 = geometry.check_transform(boardG2boardP0, "boardG2boardP initial guess")
    references = np.stack([np.asarray(T, dtype=np.float64) for T in boardP2P0])

    def model(x: np.ndarray) -> np.ndarray:
        G2P = compose(x[0:6], G2P0)
        Z = compose(x[6:12], Z0)
        poses = compose_many(x[12:].reshape(n_views, 6), references)
        local = project_dots(local_camera, poses, local_board)
        global_poses = geometry.invert(G2P)[None] @ poses @ Z[None]
        far = project_dots(global_camera, global_poses, global_board)
        return np.concatenate([local.reshape(n_views, -1), far.reshape(n_views, -1)], axis=1).ravel()

    counts = [local_board.count + global_board.count] * n_views
    x0 = np.zeros(12 + 6 * n_views)
    solution = solve(lambda x: model(x) - observed, x0, 12, 6, _view_rows(counts))
    x = solution.x
    residuals = solution.residuals.reshape(n_views, -1)
    local_res = residuals[:, : 2 * local_board.count]
    global_res = residuals[:, 2 * local_board.count :]
    return RobotWorldRefinement(
        G2P=compose(x[0:6], G2P0),
        boardG2boardP=compose(x[6:12], Z0),
        boardP2P=compose_many(x[12:].reshape(n_views, 6), references),
        G2P_std=TransformStd.from_covariance(solution.covariance[:6, :6]),
        rms_px_local=_rms_2d(local_res),
        rms_px_global=_rms_2d(global_res),
        per_view_rms_px_local=per_view_rms(local_res.ravel(), [local_board.count] * n_views),
        per_view_rms_px_global=per_view_rms(global_res.ravel(), [global_board.count] * n_views),
    )


@dataclass(frozen=True)
class HandEyeRefinement:
    """AX = XB refined by reprojection: the hand-eye ``F2P`` and the board's pose in the base."""

    F2P: np.ndarray = field(repr=False)
    board2B: np.ndarray = field(repr=False)
    F2P_std: TransformStd
    rms_px: float
    per_view_rms_px: np.ndarray = field(repr=False)
    F2B_corrections: np.ndarray = field(repr=False)  # (V, 6) w (rad), dt (mm) per pose, zeros without a prior


def refine_hand_eye(
    board: DotBoard, image_points: Sequence[np.ndarray], camera: CameraModel,
    F2B: Sequence[np.ndarray], F2P0: np.ndarray, board2B0: np.ndarray,
    robot_sigma: tuple[float, float] | None = None, pixel_sigma_px: float = 0.05,
) -> HandEyeRefinement:
    """Refine ``F2P`` from the arm's reported flange poses and the camera's view of a fixed board.

    Model per view v: ``project(P, F2P @ inv(F2B_v') @ board2B)``. Without ``robot_sigma`` the
    reported poses are taken as exact (``F2B_v' = F2B_v``; unknowns F2P and board2B). With
    ``robot_sigma = (rotation rad, translation mm)`` each pose gets a correction
    ``F2B_v' = compose(d_v, F2B_v)`` with a zero-mean prior of that size, and the image residuals
    are weighted by ``1 / pixel_sigma_px`` (per axis): the maximum-likelihood estimate when the arm's
    repeatability, not the camera, dominates the error.
    """
    n_views = len(image_points)
    if len(F2B) != n_views:
        msg = f"refine_hand_eye: expected one flange pose per view ({n_views}), got {len(F2B)}"
        raise ValueError(msg)
    observed = np.stack([np.asarray(p, float).reshape(-1, 2) for p in image_points]).reshape(n_views, -1)
    F2B = np.stack([geometry.check_transform(T, f"F2B[{i}]") for i, T in enumerate(F2B)])
    F2P0 = geometry.check_transform(F2P0, "F2P initial guess")
    board2B0 = geometry.check_transform(board2B0, "board2B initial guess")
    with_prior = robot_sigma is not None
    weight = 1.0 / pixel_sigma_px if with_prior else 1.0
    prior_scale = (np.repeat(1.0 / np.asarray(robot_sigma, dtype=np.float64), 3) if with_prior else np.zeros(6))

    def poses(x: np.ndarray) -> np.ndarray:
        corrections = x[12:].reshape(n_views, 6) if with_prior else np.zeros((n_views, 6))
        B2F = _invert_many(compose_many(corrections, F2B))
        return compose(x[0:6], F2P0)[None] @ B2F @ compose(x[6:12], board2B0)[None]

    def residual(x: np.ndarray) -> np.ndarray:
        image = (project_dots(camera, poses(x), board).reshape(n_views, -1) - observed) * weight
        if not with_prior:
            return image.ravel()
        prior = x[12:].reshape(n_views, 6) * prior_scale
        return np.concatenate([image, prior], axis=1).ravel()

    block = 2 * board.count + (6 if with_prior else 0)
    rows = [np.arange(v * block, (v + 1) * block) for v in range(n_views)] if with_prior else []
    x0 = np.zeros(12 + (6 * n_views if with_prior else 0))
    solution = solve(residual, x0, 12, 6 if with_prior else 0, rows)
    x = solution.x
    image_residuals = (project_dots(camera, poses(x), board).reshape(n_views, -1) - observed).ravel()
    # Scaled by the a-posteriori variance factor, so a wrong sigma does not fake confidence.
    covariance = solution.covariance[:6, :6]
    return HandEyeRefinement(
        F2P=compose(x[0:6], F2P0),
        board2B=compose(x[6:12], board2B0),
        F2P_std=TransformStd.from_covariance(covariance),
        rms_px=_rms_2d(image_residuals),
        per_view_rms_px=per_view_rms(image_residuals, [board.count] * n_views),
        F2B_corrections=x[12:].reshape(n_views, 6).copy() if with_prior else np.zeros((n_views, 6)),
    )


def _invert_many(T: np.ndarray) -> np.ndarray:
    out = np.tile(np.eye(4), (len(T), 1, 1))
    Rt = np.transpose(T[:, :3, :3], (0, 2, 1))
    out[:, :3, :3] = Rt
    out[:, :3, 3] = -np.einsum("vij,vj->vi", Rt, T[:, :3, 3])
    return out


def _rms_2d(residuals: np.ndarray) -> float:
    """RMS of the 2-D point error (px) from stacked (u, v) residuals."""
    chunk = np.asarray(residuals).reshape(-1, 2)
    return float(np.sqrt(np.mean(np.sum(chunk**2, axis=1)))) if chunk.size else 0.0
