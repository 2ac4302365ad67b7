"""Rotational symmetry of an object: its group, the symmetry-aware rotation error, and
the well-spread start rotations of the multi-start registration (pruned by symmetry).

A barrel is unchanged by any turn about its axis and by an end-for-end flip; a starfish
by turns of 2π/5. Registration and its scoring must not tell such poses apart.
"""

import dataclasses
import functools

import numpy as np

from uuv_drake.perception.clouds import axis_angle_matrix, quaternions_to_matrices, unit

__all__ = [
    "BARREL_SYMMETRY",
    "NO_SYMMETRY",
    "STARFISH_SYMMETRY",
    "Symmetry",
    "rotation_error_deg",
    "start_rotations",
]

_GOLDEN_SUPER_FIBONACCI_PSI = 1.533751168755204288118041  # Alexa (2022), root of ψ⁴ = ψ + 4
_SQRT2 = np.sqrt(2.0)


@dataclasses.dataclass(frozen=True)
class Symmetry:
    """Rotational symmetry of an object, in its model frame.

    continuous_axis: the object is unchanged by any rotation about this axis (barrel: x).
    n_fold, n_fold_axis: unchanged by rotations of 2π/n about n_fold_axis (starfish: 5, z).
    flip_axis: additionally unchanged by a 180° rotation about this axis (barrel: z).
    """

    continuous_axis: tuple[float, float, float] | None = None
    n_fold: int = 1
    n_fold_axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    flip_axis: tuple[float, float, float] | None = None

    def discrete_elements(self) -> np.ndarray:
        """The finite part of the symmetry group as (G, 3, 3) rotation matrices."""
        axis = unit(np.asarray(self.n_fold_axis, dtype=float))
        elems = [axis_angle_matrix(axis, 2.0 * np.pi * k / self.n_fold) for k in range(self.n_fold)]
        if self.flip_axis is not None:
            F = axis_angle_matrix(unit(np.asarray(self.flip_axis, dtype=float)), np.pi)
            elems += [E @ F for E in elems]
        return np.array(elems)


NO_SYMMETRY = Symmetry()
BARREL_SYMMETRY = Symmetry(continuous_axis=(1.0, 0.0, 0.0), flip_axis=(0.0, 0.0, 1.0))
STARFISH_SYMMETRY = Symmetry(n_fold=5, n_fold_axis=(0.0, 0.0, 1.0))



def rotation_error_deg(
    R_est: np.ndarray, R_true: np.ndarray, symmetry: Symmetry | None = None
) -> float | np.ndarray:
    """Smallest rotation angle [deg] between R_est and any symmetric equivalent of R_true.

    With a continuous axis a the rotation about a is free, and the distance from R_est to the
    coset {R_true g Rot(a, θ)} is the angle between R_est a and R_true g a.  R_est may be a
    stack (N, 3, 3); the result then has shape (N,).
    """
    symmetry = symmetry or NO_SYMMETRY
    R_est = np.asarray(R_est, dtype=float)
    stacked = R_est.ndim == 3
    R_est = R_est.reshape(-1, 3, 3)
    best = np.full(len(R_est), np.inf)
    for g in symmetry.discrete_elements():
        R_g = np.asarray(R_true) @ g
        if symmetry.continuous_axis is not None:
            a = unit(np.asarray(symmetry.continuous_axis, dtype=float))
            cos = np.clip((R_est @ a) @ (R_g @ a), -1.0, 1.0)
        else:
            trace = np.einsum("nij,ij->n", R_est, R_g)
            cos = np.clip((trace - 1.0) / 2.0, -1.0, 1.0)
        best = np.minimum(best, np.degrees(np.arccos(cos)))
    return best if stacked else float(best[0])


def start_rotations(
    n_candidates: int, min_spacing_deg: float, symmetry: Symmetry | None = None
) -> np.ndarray:
    """``_start_rotations`` (below), computed once per arguments."""
    return _start_rotations(int(n_candidates), float(min_spacing_deg), symmetry).copy()


@functools.lru_cache(maxsize=16)
def _start_rotations(
    n_candidates: int, min_spacing_deg: float, symmetry: Symmetry | None = None
) -> np.ndarray:
    """A fixed, well-spread set of rotations (N, 3, 3), pruned so no two are symmetric twins.

    Candidates are the super-Fibonacci spiral on the unit quaternions (Alexa, CVPR 2022), a
    deterministic near-uniform covering of SO(3); greedily a candidate is kept when it is at
    least ``min_spacing_deg`` (modulo ``symmetry``) from every one kept before.
    """
    s = np.arange(n_candidates) + 0.5
    r = np.sqrt(s / n_candidates)
    R_ = np.sqrt(1.0 - s / n_candidates)
    alpha = 2.0 * np.pi * s / _SQRT2
    beta = 2.0 * np.pi * s / _GOLDEN_SUPER_FIBONACCI_PSI
    q = np.stack([r * np.sin(alpha), r * np.cos(alpha), R_ * np.sin(beta), R_ * np.cos(beta)], 1)
    candidates = np.concatenate([np.eye(3)[None], quaternions_to_matrices(q)])
    kept: list[np.ndarray] = []
    for R in candidates:
        if not kept or np.all(rotation_error_deg(np.array(kept), R, symmetry) >= min_spacing_deg):
            kept.append(R)
    return np.array(kept)


