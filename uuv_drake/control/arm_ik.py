"""Pure functions of the arm controller: the IK step's pieces and the vehicle-pose filter.

The differential IK of :class:`uuv_drake.control.arm_controller.ArmController`
(and of the rehearsal, ``planning/rehearsal.py``) is a damped least-squares
solve (:func:`damped_least_squares_with_limits`) with a damping that grows near a
singularity (:func:`adaptive_damping`) and the tool's roll weighted down
(:func:`weight_tool_roll`); the orientation error is the log map
(:func:`rotation_error`). The double correction reads the navigation's vehicle
pose through two cascaded first-order stages (:func:`filter_vehicle_pose`).
Each is tested on its own with known answers (tests/test_arm_controller.py).
"""

import dataclasses

import numpy as np
from scipy.linalg.lapack import dposv

from uuv_drake.geometry import so3_exp, so3_log

__all__ = [
    "IK_SETTINGS",
    "IkSettings",
    "POSE_FILTER_SIZE",
    "adaptive_damping",
    "damped_least_squares_with_limits",
    "filter_vehicle_pose",
    "filtered_vehicle_pose",
    "pose_filter_memory",
    "rotation_error",
    "weight_tool_roll",
]

_STAGES = 2
_STAGE_SIZE = 12
_P, _R = slice(0, 3), slice(3, 12)
POSE_FILTER_SIZE = _STAGES * _STAGE_SIZE
"""The pose filter's memory: per stage [p_WV (3), R_WV row-major (9)], first stage first."""


@dataclasses.dataclass(frozen=True)
class IkSettings:
    """The differential IK's numerical constants (the arm controller's and the
    rehearsal's; not a scenario's: an experiment does not change them)."""

    damping: float = 1e-3
    """Damping λ₀ of the damped least squares, in the Jacobian's units (m, rad)."""
    singular_value_threshold: float = 0.08
    """Below this smallest singular value of the tool Jacobian the damping grows [-]:
    where the hanging Puma's forearm sweeps through the tool axis (q5 = 0, σ_min ≈ 0.01
    against ≈ 0.2 elsewhere) a fixed small λ whips the wrist round and loses the
    contact."""
    max_damping: float = 0.05
    """Damping added at σ_min = 0: λ² = λ₀² + (1 − (σ_min/threshold)²) λ_max² below the
    threshold [-]. The tool axis then lags by a fraction of a degree in the one
    direction the wrist cannot turn instantaneously, instead of the wrist whipping."""
    joint_limit_margin_rad: float = 0.02
    """Commanded joint positions stay this far inside the model's joint limits [rad]."""
    max_locking_passes: int = 6
    """How many times the IK may lock joints at a position limit and re-solve."""


IK_SETTINGS = IkSettings()
"""The defaults, which the diagram uses."""


def rotation_error(R_target: np.ndarray, R_current: np.ndarray) -> np.ndarray:
    """Rotation vector θ·u of R_target R_currentᵀ (the rotation still to go), (3,) [rad].

    Both matrices are expressed in the same frame; so is the result. Exact for
    angles below π (the log map, :func:`uuv_drake.geometry.so3_log`).
    """
    return so3_log(R_target @ R_current.T)


def damped_least_squares_with_limits(
    J: np.ndarray,
    V: np.ndarray,
    damping: float,
    v_lower: np.ndarray,
    v_upper: np.ndarray,
    speed_limit: np.ndarray,
    max_locking_passes: int,
) -> np.ndarray:
    """Joint velocities v with J v ≈ V, damped least squares, within the given bounds.

    Args:
      J: (6, n) task Jacobian.
      V: (6,) desired task velocity.
      damping: λ of v = Jᵀ (J Jᵀ + λ² I)⁻¹ V.
      v_lower, v_upper: (n,) bounds from the joint position limits (the speed
        that reaches a limit in one step); a joint whose solution leaves them is
        locked at the bound and the others are re-solved for the remaining
        task velocity (up to ``max_locking_passes`` times).
      speed_limit: (n,) |v| limits; the whole vector is scaled down uniformly
        if one is exceeded, so the tool keeps its direction of motion.
    """
    damping_sq = damping * damping
    lower = np.maximum(v_lower, -speed_limit)
    upper = np.minimum(v_upper, speed_limit)

    def solve(J_free: np.ndarray, rhs: np.ndarray) -> np.ndarray:
        A = J_free @ J_free.T
        A.flat[:: A.shape[0] + 1] += damping_sq
        # J Jᵀ + λ² I is symmetric positive definite: Cholesky (LAPACK posv).
        _, x, info = dposv(A, rhs)
        if info != 0:
            x = np.linalg.lstsq(A, rhs, rcond=None)[0]
        return J_free.T @ x

    v = solve(J, V)
    below, above = v < v_lower, v > v_upper
    if below.any() or above.any():
        # Lock the joints that would cross a position limit at it; re-solve the rest.
        free = np.ones(J.shape[1], dtype=bool)
        v_locked = np.zeros(J.shape[1])
        for _ in range(max_locking_passes):
            v_locked = np.where(below, v_lower, np.where(above, v_upper, v_locked))
            free &= ~(below | above)
            v = solve(J * free, V - J @ v_locked) + v_locked
            below, above = free & (v < v_lower), free & (v > v_upper)
            if not (below.any() or above.any()):
                break
    ratio = np.max(np.abs(v) / speed_limit)
    if ratio > 1.0:
        v = v / ratio
    return np.minimum(np.maximum(v, lower), upper)


def adaptive_damping(J: np.ndarray, damping: float, threshold: float, maximum: float) -> float:
    """Damping λ for J: ``damping``, raised near a singularity (σ_min < threshold) as
    λ² = damping² + (1 − (σ_min/threshold)²) maximum²."""
    if maximum <= 0.0 or threshold <= 0.0:
        return damping
    sigma_min = float(np.linalg.svd(J, compute_uv=False)[-1])
    if sigma_min >= threshold:
        return damping
    return float(np.sqrt(damping**2 + (1.0 - (sigma_min / threshold) ** 2) * maximum**2))


def weight_tool_roll(J: np.ndarray, V: np.ndarray, a: np.ndarray, weight: float
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Scale the rotation about the tool axis a in the IK's rows by ``weight``.

    J (6, n) and V (6,) are in [ω; v] order in one frame with a; returns new arrays.
    A sphere-tipped tool does not care about its roll about its own axis: weighting
    that task row down frees a DOF near the wrist singularity (a hanging Puma
    pressing straight down sits next to q5 = 0)."""
    J = J.copy()
    V = V.copy()
    J[:3] -= (1.0 - weight) * np.outer(a, a @ J[:3])
    V[:3] -= (1.0 - weight) * a * (a @ V[:3])
    return J, V


def pose_filter_memory(p_WV: np.ndarray, R_WV: np.ndarray) -> np.ndarray:
    """The filter's memory (``POSE_FILTER_SIZE``,) with every stage at rest at (p_WV, R_WV)."""
    return np.tile(np.concatenate([np.asarray(p_WV, dtype=float).reshape(3),
                                   np.asarray(R_WV, dtype=float).reshape(9)]), _STAGES)


def filtered_vehicle_pose(memory: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(p_WV (3,), R_WV (3, 3)) of the filter's last stage."""
    last = memory[_STAGE_SIZE * (_STAGES - 1):]
    return last[_P], last[_R].reshape(3, 3)


def filter_vehicle_pose(memory: np.ndarray, p_WV: np.ndarray, R_WV: np.ndarray,
                        alpha: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One step of two cascaded first-order stages on a pose, each moving a fraction
    ``alpha`` of the way from its state toward its input (the rotation along the
    geodesic, in W). Returns (p_WV, R_WV) of the last stage and the new memory."""
    p_in, R_in = p_WV, R_WV
    out = np.empty(POSE_FILTER_SIZE)
    for stage in range(_STAGES):
        old = memory[_STAGE_SIZE * stage:_STAGE_SIZE * (stage + 1)]
        p_f, R_f = old[_P], old[_R].reshape(3, 3)
        p = p_f + alpha * (p_in - p_f)
        R = so3_exp(alpha * rotation_error(R_in, R_f)) @ R_f
        new = out[_STAGE_SIZE * stage:_STAGE_SIZE * (stage + 1)]
        new[_P] = p
        new[_R] = R.reshape(9)
        p_in, R_in = p, R
    return p_in, R_in, out
