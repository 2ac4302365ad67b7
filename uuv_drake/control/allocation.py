"""Thrust allocation for the six-thruster layout (pure functions + a small allocator object).

The allocation matrix ``B`` (6, n) maps thrusts T [N] to the wrench they put on
the vehicle, Drake ``SpatialForce`` order ``[mx, my, mz, fx, fy, fz]`` about the
centre of buoyancy, in V::

    w = B T,   column i = [p_VTi x d_i ; d_i]

with p_VTi the thruster's position and d_i its unit thrust direction (+x of
frame ``thruster_i``), both read from the vehicle model's thruster frames
(``models/uuv.sdf``; :func:`allocation_matrix_from_plant` on the scene's plant,
:func:`vehicle_allocation_matrix` on the model file alone). The layout must control
all six DOF (:func:`check_controls_all_dof`).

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
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.solvers import ClarabelSolver, MathematicalProgram

from uuv_drake.errors import ScenarioError, SimulationError
from uuv_drake.plant.arm_model import make_parser
from uuv_drake.plant.thrusters import ThrusterConfig, thruster_allocation_matrix
from uuv_drake.resources import MODELS_DIR
from uuv_drake.schema import param

WRENCH_SIZE = 6
"""Length of a wrench in Drake SpatialForce order [m; f]."""

__all__ = [
    "AllocationConfig",
    "ThrustAllocator",
    "allocation_matrix_from_plant",
    "check_controls_all_dof",
    "clip_allocation",
    "thrust_limits_N",
    "vehicle_allocation_matrix",
]


REGULARISATION = 1e-9
"""ε of the allocation QP, relative to the largest eigenvalue of BᵀWᵀWB (only picks among
equal-error solutions when the active set drops rank)."""


@dataclasses.dataclass
class AllocationConfig:
    """Parameters of the saturation-aware allocation."""

    wrench_error_weights: list[float] = param([1.0, 1.0, 1.0, 1.0, 1.0, 1.0],
                                              "1/(N·m) ×3, 1/N ×3", length=6, gt=0)
    """Diagonal of W, Drake order [mx my mz fx fy fz] [1/(N m), 1/N up to a common scale]."""


def check_controls_all_dof(B: np.ndarray, source: str = "models/uuv.sdf") -> None:
    """Raise ScenarioError unless B (6, n) has rank 6: the thrusters control all six DOF.

    The message names a wrench direction (Drake order) that no thrusts produce.
    """
    B = np.asarray(B, dtype=float)
    if B.ndim != 2 or B.shape[0] != WRENCH_SIZE:
        raise ScenarioError(f"thruster layout: {source} gives an allocation matrix of shape "
                            f"{B.shape}; expected ({WRENCH_SIZE}, number of thrusters)")
    U, singular, _ = np.linalg.svd(B)
    tolerance = max(B.shape) * np.finfo(float).eps * max(singular.max(initial=0.0), 1.0)
    rank = int(np.count_nonzero(singular > tolerance))
    if rank < WRENCH_SIZE:
        missing = U[:, rank] * np.sign(U[np.argmax(np.abs(U[:, rank])), rank])
        missing = (np.round(missing, 3) + 0.0).tolist()  # + 0.0: no -0.0
        raise ScenarioError(
            f"thruster layout: the thruster frames of {source} give an allocation matrix of "
            f"rank {rank}: no thrusts produce the wrench direction {missing} "
            "([mx, my, mz, fx, fy, fz]); the thrusters must control all six DOF")


def allocation_matrix_from_plant(plant, model_instance, frame_names: Sequence[str],
                                 source: str = "models/uuv.sdf") -> np.ndarray:
    """B (6, n) from the thruster frames of the plant, checked to control all six DOF."""
    B = np.asarray(thruster_allocation_matrix(plant, model_instance, list(frame_names)))
    check_controls_all_dof(B, source)
    return B


def vehicle_allocation_matrix(frame_names: Sequence[str] | None = None,
                              model_file: Path = MODELS_DIR / "uuv.sdf") -> np.ndarray:
    """B (6, n) of the vehicle model's thruster frames alone (no scene), checked.

    ``frame_names`` default: ``ThrusterConfig().frame_names``.
    """
    plant = MultibodyPlant(0.0)
    (vehicle,) = make_parser(plant).AddModels(str(model_file))
    names = ThrusterConfig().frame_names if frame_names is None else frame_names
    return allocation_matrix_from_plant(plant, vehicle, names, source=Path(model_file).name)


def clip_allocation(
    B: np.ndarray, wrench: np.ndarray, thrust_min_N: np.ndarray, thrust_max_N: np.ndarray
) -> np.ndarray:
    """Reference allocation: pseudo-inverse, then each thrust clipped to its own limits."""
    return np.clip(np.linalg.pinv(B) @ wrench, thrust_min_N, thrust_max_N)


class ThrustAllocator:
    """Wrench [m; f] about the CB in V -> thrusts T [N] within limits.

    ``thrusts(w)`` returns ``B⁺ w`` when that is within ``[thrust_min_N,
    thrust_max_N]`` (the fast path, a 6x6 product), else the solution of the
    box-constrained QP in the module docstring. ``allocate(w)`` also says which path
    it took (the allocator holds no state: the same wrench, the same answer).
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
        epsilon = REGULARISATION * np.linalg.eigvalsh(H).max()
        self._hessian = 2.0 * (H + epsilon * np.eye(n))
        self._prog = MathematicalProgram()
        self._T = self._prog.NewContinuousVariables(n, "T")
        self._cost = self._prog.AddQuadraticCost(
            self._hessian, np.zeros(n), self._T, is_convex=True
        )
        self._prog.AddBoundingBoxConstraint(self.thrust_min_N, self.thrust_max_N, self._T)
        self._solver = ClarabelSolver()

    def thrusts(self, wrench: np.ndarray) -> np.ndarray:
        """Thrusts T (n,) [N] for the wrench (6,) [N m, N], Drake order, about the CB in V
        (see :meth:`allocate`)."""
        return self.allocate(wrench)[0]

    def allocate(self, wrench: np.ndarray) -> tuple[np.ndarray, bool]:
        """(thrusts T (n,) [N], saturated: whether a limit held them, the QP's path) for
        the wrench (6,) [N m, N], Drake order, about the CB in V.

        Raises SimulationError for a non-finite wrench, or when the QP fails (a clipped
        pseudo-inverse would hide a run that has gone wrong)."""
        T = self.B_pinv @ wrench
        if not np.all(np.isfinite(T)):
            raise SimulationError("thrust allocation: non-finite wrench demand "
                                  f"{np.array2string(np.asarray(wrench), precision=3)}")
        if np.all(T >= self.thrust_min_N) and np.all(T <= self.thrust_max_N):
            return T, False
        self._cost.evaluator().UpdateCoefficients(
            self._hessian, -2.0 * (self._W2B_T @ wrench), 0.0, is_convex=True
        )
        result = self._solver.Solve(self._prog)
        if not result.is_success():
            raise SimulationError(
                f"thrust allocation: the QP failed ({result.get_solution_result()}) for the "
                f"wrench {np.array2string(wrench, precision=3)}")
        # Interior-point solutions sit a hair inside the bounds; put them on them.
        return np.clip(result.GetSolution(self._T), self.thrust_min_N, self.thrust_max_N), True

    def wrench(self, thrusts: np.ndarray) -> np.ndarray:
        """Wrench B T (6,) that the thrusts put on the vehicle."""
        return self.B @ thrusts

    def without(self, failed: np.ndarray, config: AllocationConfig | None = None
                ) -> "ThrustAllocator":
        """The allocator for the thrusters left when those flagged in ``failed`` (n,) give
        nothing (their limits zero: the QP spreads the wrench over the others)."""
        failed = np.asarray(failed, dtype=bool)
        return ThrustAllocator(self.B, np.where(failed, 0.0, self.thrust_min_N),
                               np.where(failed, 0.0, self.thrust_max_N), config)


def thrust_limits_N(thruster_config, num_thrusters: int) -> tuple[np.ndarray, np.ndarray]:
    """(T_min, T_max) per thruster [N] from ThrusterConfig: the thrust limit or what the
    rotor-speed limit can give on the forward and the reverse curve, whichever is less."""
    n_max = thruster_config.max_rotor_speed_rps
    forward = min(thruster_config.max_thrust_N, thruster_config.k_forward_N_per_rps2 * n_max**2)
    reverse = min(thruster_config.max_thrust_N, thruster_config.k_reverse_N_per_rps2 * n_max**2)
    return np.full(num_thrusters, -reverse), np.full(num_thrusters, forward)
