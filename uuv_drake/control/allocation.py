"""Thrust allocation for the six-thruster layout (pure functions + a small allocator object).

The allocation matrix ``B`` (6, n) maps thrusts T [N] to the wrench they put on
the vehicle, Drake ``SpatialForce`` order ``[mx, my, mz, fx, fy, fz]`` about the
centre of buoyancy, in V::

    w = B T,   column i = [p_VTi x d_i ; d_i]

with p_VTi the thruster's position and d_i its unit thrust direction (+x of
frame ``thruster_i``). The layout (k, l, h and the height of the two rear
vertical thrusters) is a scenario field, :class:`ThrusterGeometryConfig`; the
matrix built from it must equal the one from the SDF frames
(:func:`check_allocation_matrix`), so a model and a scenario cannot silently
disagree.

Unsaturated case: ``T = B⁺ w`` (for the default layout B is square and
invertible, so ``B⁺ = B⁻¹`` and the wrench is reproduced exactly). When that
violates a thrust limit, :class:`ThrustAllocator` solves the box-constrained
least-squares problem

    min_T ‖W (B T − w)‖² + ε ‖T‖²   s.t.  T_min ≤ T ≤ T_max

with Drake's ``MathematicalProgram`` (Clarabel), so the wrench error is
minimised over all thrusters together rather than clipped thruster by thruster.
The program is built once; each solve only updates the linear cost term.
"""

# ruff: noqa: RUF009 (param() and section() of uuv_drake.schema return dataclasses.field();
# pyproject's flake8-bugbear.extend-immutable-calls should name them, then this goes)


import dataclasses

import numpy as np
from pydrake.solvers import ClarabelSolver, MathematicalProgram

from uuv_drake.errors import ScenarioError, SimulationError
from uuv_drake.schema import param

WRENCH_SIZE = 6
"""Length of a wrench in Drake SpatialForce order [m; f]."""

__all__ = [
    "AllocationConfig",
    "ThrustAllocator",
    "ThrusterGeometryConfig",
    "allocation_matrix_from_geometry",
    "allocation_matrix_from_plant",
    "check_allocation_matrix",
    "clip_allocation",
    "thrust_limits_N",
    "thruster_layout",
]


@dataclasses.dataclass
class ThrusterGeometryConfig:
    """Six-thruster layout, positions in V about the CB [m] (docs/conventions.md).

    T1 (−k, +l, 0) +x, T2 (−k, −l, 0) +x   surge + yaw
    T3 (0, 0, −h) +y                       sway (+ roll through h)
    T4 (+k, 0, 0) +z                       heave + pitch
    T5 (−k, +l, z56) +z, T6 (−k, −l, z56) +z   heave + pitch + roll
    """

    k_m: float = param(0.8, "m", gt=0)
    """Longitudinal offset of the surge and vertical thrusters from the CB [m]."""
    l_m: float = param(0.35, "m", gt=0)
    """Lateral offset of the surge and rear vertical thrusters [m]."""
    h_m: float = param(0.2, "m")
    """Depth of the sway thruster below the CB [m]."""
    rear_vertical_z_m: float = param(0.15, "m")
    """Height of T5, T6 above the CB [m] (does not enter B: their thrust is along z)."""
    tolerance_m: float = param(1e-6, "m", gt=0)
    """Largest allowed difference between B from these fields and B from the SDF frames."""


@dataclasses.dataclass
class AllocationConfig:
    """Parameters of the saturation-aware allocation."""

    regularisation: float = param(1e-9, "", ge=0)
    """ε of the QP, relative to the largest eigenvalue of BᵀWᵀWB (only picks among
    equal-error solutions when the active set drops rank)."""
    wrench_error_weights: list[float] = param([1.0, 1.0, 1.0, 1.0, 1.0, 1.0],
                                              "1/(N·m) ×3, 1/N ×3", length=6, gt=0)
    """Diagonal of W, Drake order [mx my mz fx fy fz] [1/(N m), 1/N up to a common scale]."""


def thruster_layout(geometry: ThrusterGeometryConfig) -> tuple[np.ndarray, np.ndarray]:
    """Positions p_VTi (6, 3) [m] and unit directions d_i (6, 3) of T1..T6 in V."""
    k, l, h, z56 = geometry.k_m, geometry.l_m, geometry.h_m, geometry.rear_vertical_z_m
    positions = np.array(
        [[-k, l, 0.0], [-k, -l, 0.0], [0.0, 0.0, -h], [k, 0.0, 0.0], [-k, l, z56], [-k, -l, z56]]
    )
    x, y, z = np.eye(3)
    directions = np.array([x, x, y, z, z, z])
    return positions, directions


def allocation_matrix_from_layout(positions: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """B (6, n) with column i = [p_i × d_i ; d_i] (Drake SpatialForce order, about the origin)."""
    positions = np.asarray(positions, dtype=float).reshape(-1, 3)
    directions = np.asarray(directions, dtype=float).reshape(-1, 3)
    return np.vstack([np.cross(positions, directions).T, directions.T])


def allocation_matrix_from_geometry(geometry: ThrusterGeometryConfig) -> np.ndarray:
    """B (6, 6) of the scenario's layout fields."""
    return allocation_matrix_from_layout(*thruster_layout(geometry))


def check_allocation_matrix(
    B_frames: np.ndarray, geometry: ThrusterGeometryConfig, source: str = "models/uuv.sdf"
) -> None:
    """Raise ScenarioError if B from the SDF frames and B from ``geometry`` differ.

    The message names both matrices' columns for the first thruster that differs.
    """
    B_geometry = allocation_matrix_from_geometry(geometry)
    B_frames = np.asarray(B_frames, dtype=float)
    if B_frames.shape != B_geometry.shape:
        raise ScenarioError(
            f"thruster layout: {source} gives B of shape {B_frames.shape}, the scenario's "
            f"stabiliser.geometry (k, l, h) gives {B_geometry.shape}"
        )
    difference = np.abs(B_frames - B_geometry).max(axis=0)
    bad = np.flatnonzero(difference > geometry.tolerance_m)
    if bad.size:
        i = int(bad[0])
        raise ScenarioError(
            f"thruster layout mismatch for thruster_{i + 1}: {source} frames give wrench column "
            f"{np.round(B_frames[:, i], 4).tolist()}, stabiliser.geometry (k={geometry.k_m}, "
            f"l={geometry.l_m}, h={geometry.h_m}) gives {np.round(B_geometry[:, i], 4).tolist()}; "
            "make the scenario's stabiliser.geometry match the model"
        )


def allocation_matrix_from_plant(
    plant, model_instance, frame_names, geometry: ThrusterGeometryConfig | None = None
) -> np.ndarray:
    """B from the thruster frames of the plant, checked against ``geometry`` when given."""
    from uuv_drake.plant.thrusters import thruster_allocation_matrix

    B = np.asarray(thruster_allocation_matrix(plant, model_instance, list(frame_names)))
    if geometry is not None:
        check_allocation_matrix(B, geometry)
    return B


def clip_allocation(
    B: np.ndarray, wrench: np.ndarray, thrust_min_N: np.ndarray, thrust_max_N: np.ndarray
) -> np.ndarray:
    """Reference allocation: pseudo-inverse, then each thrust clipped to its own limits."""
    return np.clip(np.linalg.pinv(B) @ wrench, thrust_min_N, thrust_max_N)


class ThrustAllocator:
    """Wrench [m; f] about the CB in V -> thrusts T [N] within limits.

    ``thrusts(w)`` returns ``B⁺ w`` when that is within ``[thrust_min_N,
    thrust_max_N]`` (the fast path, a 6x6 product), else the solution of the
    box-constrained QP in the module docstring. ``last_saturated`` tells which
    path the last call took.
    """

    def __init__(
        self,
        B: np.ndarray,
        thrust_min_N: np.ndarray,
        thrust_max_N: np.ndarray,
        config: AllocationConfig | None = None,
    ):
        config = config or AllocationConfig()
        self.B = np.asarray(B, dtype=float)
        n = self.B.shape[1]
        self.thrust_min_N = np.broadcast_to(np.asarray(thrust_min_N, dtype=float), (n,)).copy()
        self.thrust_max_N = np.broadcast_to(np.asarray(thrust_max_N, dtype=float), (n,)).copy()
        if np.any(self.thrust_min_N > self.thrust_max_N):
            raise ScenarioError("thruster limits: a reverse limit exceeds the forward limit")
        self.B_pinv = np.linalg.pinv(self.B)
        W = np.diag(np.asarray(config.wrench_error_weights, dtype=float))
        self._WB = W @ self.B
        self._W2B_T = self._WB.T @ W  # (n, 6): gradient term Bᵀ WᵀW
        H = self._WB.T @ self._WB
        epsilon = config.regularisation * np.linalg.eigvalsh(H).max()
        self._hessian = 2.0 * (H + epsilon * np.eye(n))
        self._prog = MathematicalProgram()
        self._T = self._prog.NewContinuousVariables(n, "T")
        self._cost = self._prog.AddQuadraticCost(
            self._hessian, np.zeros(n), self._T, is_convex=True
        )
        self._prog.AddBoundingBoxConstraint(self.thrust_min_N, self.thrust_max_N, self._T)
        self._solver = ClarabelSolver()
        self.last_saturated = False

    def thrusts(self, wrench: np.ndarray) -> np.ndarray:
        """Thrusts T (n,) [N] for the wrench (6,) [N m, N], Drake order, about the CB in V.

        Raises SimulationError for a non-finite wrench, or when the QP fails (a clipped
        pseudo-inverse would hide a run that has gone wrong)."""
        T = self.B_pinv @ wrench
        if not np.all(np.isfinite(T)):
            raise SimulationError("thrust allocation: non-finite wrench demand "
                                  f"{np.array2string(np.asarray(wrench), precision=3)}")
        if np.all(T >= self.thrust_min_N) and np.all(T <= self.thrust_max_N):
            self.last_saturated = False
            return T
        self.last_saturated = True
        self._cost.evaluator().UpdateCoefficients(
            self._hessian, -2.0 * (self._W2B_T @ wrench), 0.0, is_convex=True
        )
        result = self._solver.Solve(self._prog)
        if not result.is_success():
            raise SimulationError(
                f"thrust allocation: the QP failed ({result.get_solution_result()}) for the "
                f"wrench {np.array2string(wrench, precision=3)}")
        # Interior-point solutions sit a hair inside the bounds; put them on them.
        return np.clip(result.GetSolution(self._T), self.thrust_min_N, self.thrust_max_N)

    def wrench(self, thrusts: np.ndarray) -> np.ndarray:
        """Wrench B T (6,) that the thrusts put on the vehicle."""
        return self.B @ thrusts


def thrust_limits_N(thruster_config, num_thrusters: int) -> tuple[np.ndarray, np.ndarray]:
    """(T_min, T_max) per thruster [N] from ThrusterConfig: the thrust limit or what the
    rotor-speed limit can give on the forward and the reverse curve, whichever is less."""
    n_max = thruster_config.max_rotor_speed_rps
    forward = min(thruster_config.max_thrust_N, thruster_config.k_forward_N_per_rps2 * n_max**2)
    reverse = min(thruster_config.max_thrust_N, thruster_config.k_reverse_N_per_rps2 * n_max**2)
    return np.full(num_thrusters, -reverse), np.full(num_thrusters, forward)
