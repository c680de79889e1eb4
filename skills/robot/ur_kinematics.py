"""UR10 (CB3) kinematics from its public standard-DH parameters: forward, analytic and numeric inverse.

Frames follow the standard Denavit-Hartenberg convention ``A_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``
with ``theta_i = q_i + theta_offset_i``; the product of the six gives the flange in the base, ``F2B``
(4x4, mm). The analytic inverse needs the UR structure (three parallel middle axes, zero ``a1, a4, a5,
a6, d2, d3``, the nominal twists); any other parameter set (a perturbed "true" arm) is solved by
refining the analytic solution of its UR-structured part with ``scipy.optimize.least_squares``.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import ArrayLike
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from skills.geometry import check_transform, invert
from skills.robot.arm import UnreachablePose

#: The joints an arm starts near (elbow up, wrist down): the branch a scene's start pose is solved on.
ELBOW_UP_SEED = np.radians([0.0, -100.0, 100.0, -90.0, -90.0, 0.0])
#: Nominal UR10 CB3 parameters (mm, rad), from Universal Robots' published DH table.
UR10_A_MM = (0.0, -612.0, -572.3, 0.0, 0.0, 0.0)
UR10_D_MM = (127.3, 0.0, 0.0, 163.941, 115.7, 92.2)
UR10_ALPHA_RAD = (math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0)

#: Default joint limits (rad), shape (6, 2): the UR's +/-2 pi on every joint.
DEFAULT_JOINT_LIMITS = np.tile([-2.0 * math.pi, 2.0 * math.pi], (6, 1))

#: How close a pose must be matched for an inverse solution to count (mm, rad).
POSITION_TOLERANCE_MM = 1e-6
ROTATION_TOLERANCE_RAD = 1e-9
#: Weight that puts rotation residuals (rad) on the scale of positions (mm) in the numeric inverse.
_ROTATION_WEIGHT_MM = 1000.0


def _six(values: ArrayLike, name: str) -> np.ndarray:
    array = np.asarray(values, dtype=np.float64).reshape(-1)
    if array.shape != (6,) or not np.all(np.isfinite(array)):
        msg = f"DHParameters.{name}: expected 6 finite numbers, got {np.asarray(values).tolist()}"
        raise ValueError(msg)
    return array


@dataclass(frozen=True, eq=False)
class DHParameters:
    """Standard DH parameters of a 6-joint arm (mm, rad); arrays of shape (6,).

    Attributes:
        a: link lengths along x_i (mm).
        d: link offsets along z_{i-1} (mm).
        alpha: link twists about x_i (rad).
        theta_offset: joint zero offsets added to the joint angles (rad).
    """

    a: np.ndarray = field(default_factory=lambda: np.array(UR10_A_MM))
    d: np.ndarray = field(default_factory=lambda: np.array(UR10_D_MM))
    alpha: np.ndarray = field(default_factory=lambda: np.array(UR10_ALPHA_RAD))
    theta_offset: np.ndarray = field(default_factory=lambda: np.zeros(6))

    def __post_init__(self) -> None:
        for name in ("a", "d", "alpha", "theta_offset"):
            object.__setattr__(self, name, _six(getattr(self, name), name))

    @classmethod
    def ur10(cls) -> DHParameters:
        """The nominal UR10 (CB3) parameters."""
        return cls()

    def perturbed(
        self,
        rng: np.random.Generator,
        rms_error_mm: float | None = 1.5,
        length_sigma_mm: float = 0.3,
        angle_sigma_rad: float = 0.3e-3,
    ) -> DHParameters:
        """A seeded "true" arm: every a, d, alpha and theta_offset drawn around this one.

        Errors are drawn with the given standard deviations; then, unless ``rms_error_mm`` is None,
        scaled together so that the flange position this arm gives differs from this model's by
        ``rms_error_mm`` RMS over a fixed sample of the workspace (see :func:`model_error_mm`). With
        the default 1.5 mm the difference is about 1-2 mm over the workspace for any seed, like an
        uncalibrated UR10.

        Args:
            rng: the seeded generator to draw from.
            rms_error_mm: RMS flange-position difference to scale to, or None to keep the raw draw.
            length_sigma_mm: standard deviation of the a and d errors (sets the mix with angles).
            angle_sigma_rad: standard deviation of the alpha and joint-offset errors.
        """
        deltas = (
            rng.normal(0.0, length_sigma_mm, 6),
            rng.normal(0.0, length_sigma_mm, 6),
            rng.normal(0.0, angle_sigma_rad, 6),
            rng.normal(0.0, angle_sigma_rad, 6),
        )

        def scaled(factor: float) -> DHParameters:
            return DHParameters(
                a=self.a + factor * deltas[0],
                d=self.d + factor * deltas[1],
                alpha=self.alpha + factor * deltas[2],
                theta_offset=self.theta_offset + factor * deltas[3],
            )

        factor = 1.0
        if rms_error_mm is not None:
            if not rms_error_mm > 0:
                msg = f"perturbed: expected a positive rms_error_mm, got {rms_error_mm}"
                raise ValueError(msg)
            # The error is nearly linear in the perturbation: two rescales reach the target closely.
            for _ in range(2):
                rms = float(np.sqrt(np.mean(model_error_mm(self, scaled(factor)) ** 2)))
                factor *= rms_error_mm / rms
        return scaled(factor)

    def has_ur_structure(self) -> bool:
        """True when the analytic UR inverse applies exactly (offsets and twists as on a UR)."""
        return bool(
            np.all(self.a[[0, 3, 4, 5]] == 0.0)
            and np.all(self.d[[1, 2]] == 0.0)
            and np.all(self.alpha == np.array(UR10_ALPHA_RAD))
        )

    def ur_structured(self) -> DHParameters:
        """The nearest parameter set with UR structure (used to seed the numeric inverse)."""
        a = self.a.copy()
        a[[0, 3, 4, 5]] = 0.0
        d = self.d.copy()
        d[[1, 2]] = 0.0
        return replace(self, a=a, d=d, alpha=np.array(UR10_ALPHA_RAD))


def forward(dh: DHParameters, q: ArrayLike) -> np.ndarray:
    """Flange-in-base transform(s) ``F2B`` for joint angles ``q``.

    Args:
        dh: the arm's parameters.
        q: joint angles (rad), shape (6,) or (N, 6).

    Returns:
        ``F2B`` in mm, shape (4, 4) or (N, 4, 4).
    """
    joints = np.asarray(q, dtype=np.float64)
    single = joints.ndim == 1
    joints = joints.reshape(-1, 6)
    theta = joints + dh.theta_offset
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = np.cos(dh.alpha), np.sin(dh.alpha)
    # One standard-DH link matrix per joint and sample, shape (N, 6, 4, 4).
    links = np.zeros((joints.shape[0], 6, 4, 4))
    links[..., 0, 0] = ct
    links[..., 0, 1] = -st * ca
    links[..., 0, 2] = st * sa
    links[..., 0, 3] = dh.a * ct
    links[..., 1, 0] = st
    links[..., 1, 1] = ct * ca
    links[..., 1, 2] = -ct * sa
    links[..., 1, 3] = dh.a * st
    links[..., 2, 1] = sa
    links[..., 2, 2] = ca
    links[..., 2, 3] = dh.d
    links[..., 3, 3] = 1.0
    out = links[:, 0]
    for i in range(1, 6):
        out = out @ links[:, i]
    return out[0] if single else out


def workspace_sample(count: int = 500, seed: int = 0) -> np.ndarray:
    """Joint configurations spread over the workspace above the mounting plane, shape (count, 6).

    Joint 2 (shoulder) in [-pi, 0] keeps the upper arm above the base; the others span [-pi, pi].
    """
    rng = np.random.default_rng(seed)
    q = rng.uniform(-math.pi, math.pi, (count, 6))
    q[:, 1] = rng.uniform(-math.pi, 0.0, count)
    return q


def model_error_mm(dh_a: DHParameters, dh_b: DHParameters, q: ArrayLike | None = None) -> np.ndarray:
    """Flange-position difference (mm) between two parameter sets at the same joints.

    Args:
        q: joints (N, 6); default :func:`workspace_sample`.

    Returns:
        Distances, shape (N,).
    """
    joints = workspace_sample() if q is None else np.asarray(q, dtype=np.float64).reshape(-1, 6)
    return np.linalg.norm(forward(dh_a, joints)[:, :3, 3] - forward(dh_b, joints)[:, :3, 3], axis=1)


def _link(dh: DHParameters, i: int, q_i: float) -> np.ndarray:
    theta = q_i + dh.theta_offset[i]
    ct, st = math.cos(theta), math.sin(theta)
    ca, sa = math.cos(dh.alpha[i]), math.sin(dh.alpha[i])
    return np.array(
        [
            [ct, -st * ca, st * sa, dh.a[i] * ct],
            [st, ct * ca, -ct * sa, dh.a[i] * st],
            [0.0, sa, ca, dh.d[i]],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


@dataclass(frozen=True)
class BranchFailure:
    """Why one branch of the analytic inverse gave no solution (for error messages)."""

    reach_excess_mm: float | None = None  # > 0: the wrist is that far beyond the elbow's reach
    reason: str = ""


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def analytic_solutions(dh: DHParameters, F2B: ArrayLike) -> tuple[list[np.ndarray], list[BranchFailure]]:
    """All analytic inverse solutions (up to 8, angles in (-pi, pi]) of a UR-structured arm.

    Solutions are checked against the forward kinematics; failed branches are returned with reasons.

    Returns:
        (solutions, each of shape (6,); the failures of the branches that gave none).
    """
    T = np.asarray(F2B, dtype=np.float64)
    d4, d6 = dh.d[3], dh.d[5]
    a2, a3 = dh.a[1], dh.a[2]
    offset = dh.theta_offset
    p06 = T[:3, 3]
    z6 = T[:3, 2]
    p05 = p06 - d6 * z6
    radius = math.hypot(p05[0], p05[1])
    failures: list[BranchFailure] = []
    if radius < abs(d4):
        failures.append(BranchFailure(reason=f"wrist centre {radius:.1f} mm from the base axis, inside the shoulder offset {abs(d4):.1f} mm"))
        return [], failures
    phi = math.atan2(p05[1], p05[0])
    shoulder = math.asin(d4 / radius)
    solutions: list[np.ndarray] = []
    for theta1 in (phi + shoulder, phi + math.pi - shoulder):
        s1, c1 = math.sin(theta1), math.cos(theta1)
        # The tool position along joint 2's axis fixes the wrist's middle joint.
        cos5 = (p06[0] * s1 - p06[1] * c1 - d4) / d6
        if abs(cos5) > 1.0 + 1e-12:
            failures.append(BranchFailure(reason=f"tool axis cannot be reached by the wrist (cos q5 = {cos5:.3f})"))
            continue
        cos5 = max(-1.0, min(1.0, cos5))
        # Joint 2's axis expressed in the flange frame gives the last joint.
        axis2_in_flange = T[:3, :3].T @ np.array([s1, -c1, 0.0])
        for theta5 in (math.acos(cos5), -math.acos(cos5)):
            s5 = math.sin(theta5)
            if abs(s5) < 1e-10:
                theta6 = 0.0  # wrist singularity: joints 4 and 6 align, any split works
            else:
                theta6 = math.atan2(-axis2_in_flange[1] / s5, axis2_in_flange[0] / s5)
            q1, q5, q6 = theta1 - offset[0], theta5 - offset[4], theta6 - offset[5]
            T14 = invert(_link(dh, 0, q1)) @ T @ invert(_link(dh, 5, q6)) @ invert(_link(dh, 4, q5))
            px, py = T14[0, 3], T14[1, 3]
            planar = math.hypot(px, py)
            cos3 = (px * px + py * py - a2 * a2 - a3 * a3) / (2.0 * a2 * a3)
            if abs(cos3) > 1.0 + 1e-12:
                excess = planar - (abs(a2) + abs(a3)) if planar > abs(a2) + abs(a3) else abs(abs(a2) - abs(a3)) - planar
                failures.append(BranchFailure(reach_excess_mm=excess, reason=f"out of reach by {excess:.1f} mm"))
                continue
            cos3 = max(-1.0, min(1.0, cos3))
            theta234 = math.atan2(T14[1, 0], T14[0, 0])
            for theta3 in (math.acos(cos3), -math.acos(cos3)):
                theta2 = math.atan2(py, px) - math.atan2(a3 * math.sin(theta3), a2 + a3 * math.cos(theta3))
                theta4 = theta234 - theta2 - theta3
                q = (q1, theta2 - offset[1], theta3 - offset[2], theta4 - offset[3], q5, q6)
                solutions.append(np.array([_wrap(v) for v in q]))
    # One batched forward pass checks every candidate (and guards the derivation's sign choices).
    if solutions:
        poses = forward(dh, np.array(solutions))
        position_ok = np.max(np.abs(poses[:, :3, 3] - T[:3, 3]), axis=1) <= POSITION_TOLERANCE_MM
        rotation_ok = np.max(np.abs(poses[:, :3, :3] - T[:3, :3]), axis=(1, 2)) <= ROTATION_TOLERANCE_RAD
        verified = [q for q, ok in zip(solutions, position_ok & rotation_ok) if ok]
    else:
        verified = []
    if solutions and not verified:
        failures.append(BranchFailure(reason="analytic solutions did not reproduce the pose"))
    return verified, failures


def _pose_error(A: np.ndarray, B: np.ndarray) -> tuple[float, float]:
    """(translation mm, rotation rad) between two poses."""
    translation = float(np.linalg.norm(A[:3, 3] - B[:3, 3]))
    rotation = float(np.linalg.norm(Rotation.from_matrix(A[:3, :3].T @ B[:3, :3]).as_rotvec()))
    return translation, rotation


def check_joint_limits(joint_limits: ArrayLike) -> np.ndarray:
    """Return joint limits as a (6, 2) array of (lower, upper) rad after checking them."""
    limits = np.asarray(joint_limits, dtype=np.float64)
    if limits.shape != (6, 2) or not np.all(np.isfinite(limits)) or np.any(limits[:, 0] >= limits[:, 1]):
        msg = f"joint_limits: expected shape (6, 2) of finite (lower < upper) rad, got {np.asarray(joint_limits).tolist()}"
        raise ValueError(msg)
    return limits


_TURNS = 2.0 * math.pi * np.arange(-2, 3)


def _nearest_in_limits(q: np.ndarray, q_near: np.ndarray, limits: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Shift each joint by multiples of 2 pi to be nearest ``q_near`` inside the limits.

    Args:
        q: solutions, shape (N, 6).

    Returns:
        (shifted joints (N, 6); whether each solution fits (N,); first joint that fits nowhere, or -1 (N,)).
    """
    base = q + 2.0 * math.pi * np.round((q_near - q) / (2.0 * math.pi))
    candidates = base[..., None] + _TURNS  # (N, 6, 5)
    inside = (candidates >= limits[:, :1] - 1e-12) & (candidates <= limits[:, 1:] + 1e-12)
    fits = inside.any(axis=2)
    distance = np.where(inside, np.abs(candidates - q_near[:, None]), np.inf)
    shifted = np.take_along_axis(candidates, np.argmin(distance, axis=2)[..., None], axis=2)[..., 0]
    ok = fits.all(axis=1)
    bad_joint = np.where(ok, -1, np.argmin(fits, axis=1))
    return shifted, ok, bad_joint


def describe_pose(F2B: np.ndarray) -> str:
    """A short human-readable pose: translation (mm) and rotation vector (deg)."""
    rotvec = np.degrees(Rotation.from_matrix(F2B[:3, :3]).as_rotvec())
    t = F2B[:3, 3]
    return f"t = ({t[0]:.1f}, {t[1]:.1f}, {t[2]:.1f}) mm, rotvec = ({rotvec[0]:.2f}, {rotvec[1]:.2f}, {rotvec[2]:.2f}) deg"


def inverse(
    dh: DHParameters,
    F2B: ArrayLike,
    q_near: ArrayLike,
    joint_limits: ArrayLike = DEFAULT_JOINT_LIMITS,
    name: str = "F2B",
) -> np.ndarray:
    """Joint angles reaching ``F2B``, the solution within limits closest to ``q_near``.

    Analytic for a UR-structured ``dh``; otherwise the analytic solution of ``dh.ur_structured()``
    refined numerically on ``dh`` itself.

    Args:
        dh: the arm's parameters.
        F2B: the flange pose in the base (4x4, mm).
        q_near: joints (rad, shape (6,)) the solution should be closest to, e.g. the current ones.
        joint_limits: (6, 2) lower and upper limits (rad).
        name: what to call the pose in error messages.

    Returns:
        Joint angles (rad), shape (6,).

    Raises:
        UnreachablePose: out of reach (by how many mm), a joint outside its limits, or no solution.
    """
    return next(inverse_solutions(dh, F2B, q_near, joint_limits, name))


def inverse_solutions(
    dh: DHParameters,
    F2B: ArrayLike,
    q_near: ArrayLike,
    joint_limits: ArrayLike = DEFAULT_JOINT_LIMITS,
    name: str = "F2B",
) -> Iterator[np.ndarray]:
    """Every configuration (shoulder, elbow, wrist branch) reaching ``F2B`` within the limits, nearest
    ``q_near`` first, each shifted by whole turns to be nearest it (see :func:`inverse`).

    Raises:
        UnreachablePose: before yielding anything, when no configuration reaches the pose.
    """
    T = check_transform(F2B, name)
    seed = np.asarray(q_near, dtype=np.float64).reshape(6)
    limits = check_joint_limits(joint_limits)
    structured = dh if dh.has_ur_structure() else dh.ur_structured()
    solutions, failures = analytic_solutions(structured, T)
    if not solutions:
        raise UnreachablePose(_unreachable_message(name, T, failures, []))
    shifted, ok, bad_joint = _nearest_in_limits(np.array(solutions), seed, limits)
    if not ok.any():
        raise UnreachablePose(_unreachable_message(name, T, failures, [int(k) for k in bad_joint], limits))
    fitted = shifted[ok]
    fitted = fitted[np.argsort(np.sum((fitted - seed) ** 2, axis=1), kind="stable")]
    if structured is dh:
        yield from (q.copy() for q in fitted)
        return
    found = False
    for q in fitted:
        refined = _refine(dh, T, q)
        if refined is not None:
            refined_shifted, refined_ok, _ = _nearest_in_limits(refined[None, :], seed, limits)
            if refined_ok[0]:
                found = True
                yield refined_shifted[0]
    if not found:
        raise UnreachablePose(f"{name} unreachable: {describe_pose(T)}: no solution (numeric refinement did not converge)")


def _refine(dh: DHParameters, T: np.ndarray, q0: np.ndarray) -> np.ndarray | None:
    """Least-squares joints for ``T`` on ``dh`` from ``q0``, or None if the pose is not matched."""
    R_target_inv = T[:3, :3].T

    def residual(q: np.ndarray) -> np.ndarray:
        pose = forward(dh, q)
        rot = Rotation.from_matrix(R_target_inv @ pose[:3, :3]).as_rotvec()
        return np.concatenate([pose[:3, 3] - T[:3, 3], _ROTATION_WEIGHT_MM * rot])

    fit = least_squares(residual, q0, method="lm", xtol=1e-14, ftol=1e-14, gtol=1e-14)
    translation, rotation = _pose_error(forward(dh, fit.x), T)
    if translation > 1e-4 or rotation > 1e-7:
        return None
    return fit.x


def _unreachable_message(
    name: str,
    T: np.ndarray,
    failures: list[BranchFailure],
    outside: list[int],
    limits: np.ndarray | None = None,
) -> str:
    where = f"{name} unreachable: {describe_pose(T)}"
    if outside and limits is not None:
        k = min(outside)
        return f"{where}: joint {k + 1} outside limits [{limits[k, 0]:.3f}, {limits[k, 1]:.3f}] rad on every solution"
    reach = [f.reach_excess_mm for f in failures if f.reach_excess_mm is not None]
    if reach:
        return f"{where}: out of reach by {min(reach):.1f} mm"
    reasons = "; ".join(dict.fromkeys(f.reason for f in failures)) or "no analytic solution"
    return f"{where}: no solution ({reasons})"
