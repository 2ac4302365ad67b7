"""The hydrodynamic force law of every hydro body, as constant per-body tensors.

Every term of Fossen's τ = −M_A ν̇_r − C_A(ν_r)ν_r − (D_l + D_q|ν_r|)ν_r + buoyancy (see
:mod:`uuv_drake.plant.hydrodynamics`) is linear or bilinear in the body-frame
velocities, so the law is a constant tensor per body (``force_law_weights``) applied to
a feature vector (``ForceLawWorkspace``): one evaluation is a dozen numpy calls for all
bodies together. Pure numerics: the LeafSystem that steps it is
:class:`uuv_drake.plant.hydrodynamics.HydrodynamicWrenches`; ``wrenches_for_plant_state``
evaluates the same law on any plant context with the true accelerations (for
estimators and the trim).

The fold-in form (``fold_in=True``) is what goes next to the welded ``<body>_added_mass``
bodies (:mod:`uuv_drake.plant.hydro_bodies`): Drake's Newton–Euler on a fold-in body (a
mass at C) adds M_fold ν̇ + C_fold(ν)ν with C_fold(ν)ν = [m_f ω×v; ω×I_f ω] (absolute
velocity ν), so the law carries +C_fold(ν)ν − C_A(ν_r)ν_r, the residual −(M_A − M_fold)ν̇
and +m_f g at C against the fold-in body's weight. For a constant current, ν̇_r = ν̇ +
[ω×v_c^B; 0] (the kinematic part is applied exactly, without lag); the Gauss–Markov part
of the current is treated as quasi-steady.
"""

import numpy as np
from pydrake.multibody.plant import MultibodyPlant

from uuv_drake.plant.hydro_config import HydrodynamicModel


def skew(r: np.ndarray) -> np.ndarray:
    """The cross-product matrix [r]× (3, 3): [r]× a = r × a."""
    return np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])


# The force law, as constant per-body tensors (vectorised over bodies).
#
# In body axes every term of τ is linear or bilinear in s = [ω_B, v_Bo_B, v_c_B] (the
# body's angular velocity, the velocity of its origin and the current, all in B), plus
# the lag or true ν̇, the gravity direction g_B and the elementwise |ν_r|∘ν_r. One
# feature vector per body holds, in this order,
#
#   s ⊗ s (81) | s, g_B (12) | h = [ν_{n−1}, ν_{n−2}] (12, from the state)
#   | ν, ν_{n−1}, ν_r, d₁ = ν − ν_{n−1}, d₂ = ν_{n−1} − ν_{n−2} (30, = K [s, g_B, h])
#   | |ν_r|∘ν_r (6),
#
# and τ = Wᵀ f with W (141 × 6 per body) built once from the parameters
# (``force_law_weights``; the estimator puts ν̇ in d₁). A step is then a handful of
# numpy calls on (n, ·) stacks whatever the number of bodies, and [ν, ν_{n−1}] is
# already the next history for the state update.

_OUTER = slice(0, 81)
_S = slice(81, 90)
_S_G = slice(81, 93)
_LINEAR_IN = slice(81, 105)  # s, g_B, h
_HISTORY = slice(93, 105)
_LINEAR_OUT = slice(105, 135)  # ν, ν_{n−1}, ν_r, d₁, d₂
_NEXT_HISTORY = slice(105, 117)
_NU = slice(105, 111)
_NU_R = slice(117, 123)
_D1 = slice(123, 129)
_D2 = slice(129, 135)
_QUADRATIC_DAMPING = slice(135, 141)
_NUM_FEATURES = 141
_SPATIAL_FORCE_ORDER = [3, 4, 5, 0, 1, 2]  # Fossen [f; m] -> Drake [m; f]


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of (n, 3) arrays (cheaper than np.cross for small n)."""
    return a[:, _I1] * b[:, _I2] - a[:, _I2] * b[:, _I1]


_I1 = np.array([1, 2, 0])
_I2 = np.array([2, 0, 1])


class BodyStack:
    """Per-body constants of a HydrodynamicModel, stacked for the vectorised force law."""

    def __init__(self, plant: MultibodyPlant, model: HydrodynamicModel):
        rho = model.water_density_kgpm3
        self.g_W = np.asarray(plant.gravity_field().gravity_vector(), dtype=float)
        self.body_indices = [
            plant.GetBodyByName(p.body_name, plant.GetModelInstanceByName(p.model_name)).index()
            for p in model.bodies
        ]
        self.n = len(model.bodies)
        self.p_BC = np.array([p.p_BC_m for p in model.bodies], dtype=float).reshape(-1, 3)
        self.M_A = np.array([p.added_mass for p in model.bodies], dtype=float)
        M_fold = np.zeros_like(self.M_A)
        for i, p in enumerate(model.bodies):
            M_fold[i, :3, :3] = p.fold_mass_kg * np.eye(3)
            M_fold[i, 3:, 3:] = p.fold_inertia_kgm2
        self.M_fold = M_fold
        self.M_residual = self.M_A - M_fold
        self.m_fold = np.array([p.fold_mass_kg for p in model.bodies])
        self.I_fold = np.array([p.fold_inertia_kgm2 for p in model.bodies]).reshape(-1, 3, 3)
        self.D_l = np.array([p.linear_damping for p in model.bodies], dtype=float)
        self.D_q = np.array([p.quadratic_damping for p in model.bodies], dtype=float)
        self.buoyancy_mass = rho * np.array([p.volume_m3 for p in model.bodies])
        # [ν, ν_{n−1}, ν_r, d₁, d₂] = K [s, g_B, h].
        self.K = np.zeros((self.n, 30, 24))
        eye = np.eye(6)
        for i in range(self.n):
            L_nu, L_r = _velocity_maps(self.p_BC[i])
            K = np.zeros((30, 24))  # column form, rows: outputs
            K[0:6, :9] = L_nu
            K[6:12, 12:18] = eye
            K[12:18, :9] = L_r
            K[18:24, :9], K[18:24, 12:18] = L_nu, -eye
            K[24:30, 12:18], K[24:30, 18:24] = eye, -eye
            self.K[i] = K


def _velocity_maps(p_BC: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(6, 9) maps from s = [ω_B, v_Bo_B, v_c_B] to ν at C and to ν_r."""
    eye, zero = np.eye(3), np.zeros((3, 3))
    top = np.hstack([-skew(p_BC), eye, zero])  # v_C = v_Bo + ω × r
    bottom = np.hstack([eye, zero, zero])
    L_nu = np.vstack([top, bottom])
    L_r = L_nu.copy()
    L_r[:3, 6:] = -eye
    return L_nu, L_r


def _bilinear_cross(P: np.ndarray, A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """(9, 9, 6) Q with Σ_jk Q_jk s_j s_k = P ((A s) × (B s)); A, B (3, 9), P (6, 3)."""
    crosses = np.cross(A.T[:, None, :], B.T[None, :, :])  # (9, 9, 3)
    return crosses @ P.T


def force_law_weights(S: BodyStack, fold_in: bool, lag_d1: float, lag_d2: float,
                       body_slice: slice = slice(None)) -> np.ndarray:
    """(n, 111, 6) W of the force law τ = Wᵀ f, output in SpatialForce order [m_B; f_B].

    The acceleration term is −M (lag_d1 d₁ + lag_d2 d₂). fold_in=True: what goes next to
    the welded added-mass bodies, −(M_A − M_fold)ν̇ − M_A[ω×v_c; 0] − C_A(ν_r)ν_r +
    C_fold(ν)ν − Dν_r + (ρ∇ + m_f)(−g_B); fold_in=False: the physical −M_A ν̇_r −
    C_A(ν_r)ν_r − Dν_r + ρ∇(−g_B).
    """
    eye, zero = np.eye(3), np.zeros((3, 3))
    omega = np.hstack([eye, zero, zero])
    current = np.hstack([zero, zero, eye])
    force = np.vstack([eye, zero])  # places a 3-vector in the force rows of τ
    moment = np.vstack([zero, eye])
    indices = range(S.n)[body_slice]
    W = np.zeros((len(indices), _NUM_FEATURES, 6))
    for out, i in enumerate(indices):
        L_nu, L_r = _velocity_maps(S.p_BC[i])
        M_A = S.M_A[i]
        p = M_A @ L_r  # p = M_A ν_r
        Q = _bilinear_cross(-force, omega, p[:3])             # −ω × p₁
        Q += _bilinear_cross(-moment, L_r[:3], p[:3])         # −v_r × p₁
        Q += _bilinear_cross(-moment, omega, p[3:])           # −ω × p₂
        Q += _bilinear_cross(-M_A[:, :3], omega, current)     # −M_A[ω × v_c; 0]
        if fold_in:
            Q += _bilinear_cross(S.m_fold[i] * force, omega, L_nu[:3])   # m_f ω × v
            Q += _bilinear_cross(moment, omega, S.I_fold[i] @ omega)     # ω × I_f ω
        M = S.M_residual[i] if fold_in else M_A
        lifted_mass = S.buoyancy_mass[i] + (S.m_fold[i] if fold_in else 0.0)
        Wi = np.zeros((_NUM_FEATURES, 6))
        Wi[_OUTER] = Q.reshape(81, 6)
        Wi[_S] = (-S.D_l[i][:, None] * L_r).T
        Wi[_S.stop:_S_G.stop] = (-lifted_mass * force).T  # buoyancy (+ fold cancel)
        Wi[_D1] = -lag_d1 * M.T
        Wi[_D2] = -lag_d2 * M.T
        Wi[_QUADRATIC_DAMPING] = np.diag(-S.D_q[i])
        W[out] = Wi[:, _SPATIAL_FORCE_ORDER]
    return W


def transposed(W: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(W.transpose(0, 2, 1))


class ForceLawWorkspace:
    """Buffers of one evaluation of the force law (the value of a cache entry).

    ``X`` holds world-frame row vectors [ω_W, v_W, v_c_W, g_W] per body; ``X @ R_WB``
    gives them in body axes, written straight into the feature vector ``f`` (layout
    above); ``tau`` (n, 1, 6) is the result, [m_B; f_B] per body.
    """

    def __init__(self, n: int, g_W: np.ndarray):
        self.n = n
        self.g_W = g_W
        self.X = np.zeros((n, 4, 3))
        self.X[:, 3] = g_W
        self.f = np.zeros((n, _NUM_FEATURES))
        self.tau = np.zeros((n, 1, 6))
        self.weights_row = 0
        self._views()

    def _views(self):
        f, n = self.f, self.n
        self.body_rows = f[:, _S_G].reshape(n, 4, 3)
        s = f[:, _S]
        self.s_col, self.s_row = s[:, :, None], s[:, None, :]
        self.outer = f[:, _OUTER].reshape(n, 9, 9)
        # Column vectors: a stack of (rows × 141) @ (141 × 1) products is numpy's
        # fastest batched form here (contiguous matrix rows).
        self.linear_in = f[:, _LINEAR_IN, None]
        self.linear_out = f[:, _LINEAR_OUT, None]
        self.history = f[:, _HISTORY]
        self.next_history = f[:, _NEXT_HISTORY]
        self.nu, self.nu_r = f[:, _NU], f[:, _NU_R]
        self.d1 = f[:, _D1]
        self.quadratic = f[:, _QUADRATIC_DAMPING]
        self.f_col = f[:, :, None]
        self.tau_col = self.tau.reshape(n, 6, 1)
        self.tau_flat = self.tau.reshape(6 * n)

    def __deepcopy__(self, memo):
        # Context clones deep-copy cache values; the views must point at the copy.
        other = ForceLawWorkspace(self.n, self.g_W)
        for name in ("X", "f", "tau"):
            getattr(other, name)[...] = getattr(self, name)
        other.weights_row = self.weights_row
        return other

    def body_kinematics(self, S: BodyStack, R_WB: np.ndarray) -> None:
        """All features but h (the caller's, set before) from X and R_WB."""
        np.matmul(self.X, R_WB, out=self.body_rows)
        np.multiply(self.s_col, self.s_row, out=self.outer)
        np.matmul(S.K, self.linear_in, out=self.linear_out)
        np.abs(self.nu_r, out=self.quadratic)
        np.multiply(self.quadratic, self.nu_r, out=self.quadratic)

    def body_wrenches(self, weights_T: np.ndarray) -> None:
        """τ (n, 1, 6) [m_B; f_B] about each C in body axes; weights_T (n, 6, 141) = Wᵀ."""
        np.matmul(weights_T, self.f_col, out=self.tau_col)

    def world_wrenches(self, R_WB: np.ndarray) -> np.ndarray:
        """(n, 6) [m_W; f_W] of τ (a new array)."""
        return (self.tau.reshape(self.n, 2, 3) @ R_WB.transpose(0, 2, 1)).reshape(self.n, 6)



def load_kinematics(work: ForceLawWorkspace, body_indices: list[int], poses, velocities,
                    current_W: np.ndarray) -> np.ndarray:
    """Fill work.X from the plant's body lists; returns R_WB (n, 3, 3) of the hydro bodies."""
    idx = body_indices
    R_WB = np.array([poses[i].GetAsMatrix34() for i in idx])[:, :, :3]
    work.X[:, :2] = np.array([velocities[i].get_coeffs() for i in idx]).reshape(
        work.n, 2, 3)
    work.X[:, 2] = current_W
    return R_WB


def wrenches_for_plant_state(S: BodyStack, work: ForceLawWorkspace, weights_T: np.ndarray,
                             plant: MultibodyPlant, plant_context, v_dot: np.ndarray,
                             current_W: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """((n, 6) wrenches [m_W; f_W] about each C, R_WB (n, 3, 3)) for a plant state and v̇.

    The force law with the true body accelerations (from v̇) in place of the lagged
    a_prev; ``weights_T`` are ``transposed(force_law_weights(S, fold_in, 1.0, 0.0))``.
    ``work`` is scratch (overwritten).
    """
    indices = [int(i) for i in S.body_indices]
    R_WB = load_kinematics(
        work, indices, plant.get_body_poses_output_port().Eval(plant_context),
        plant.get_body_spatial_velocities_output_port().Eval(plant_context), current_W)
    work.body_kinematics(S, R_WB)
    # Fossen ν̇ = [a_C_B − ω_B × v_C_B, α_B] = [a_B + α_B × r − ω_B × v_B, α_B] at C
    # (the ω × (ω × r) of a_C and of ω × v_C cancel), from Drake's A_WB at Bo.
    A_all = plant.CalcSpatialAccelerationsFromVdot(plant_context, np.asarray(v_dot))
    A_B = np.array([A_all[i].get_coeffs() for i in indices]).reshape(work.n, 2, 3)
    A_B = A_B @ R_WB  # rows [α_B, a_B]
    rows = work.body_rows
    work.d1[:, :3] = A_B[:, 1] + _cross(A_B[:, 0], S.p_BC) - _cross(rows[:, 0], rows[:, 1])
    work.d1[:, 3:] = A_B[:, 0]
    work.body_wrenches(weights_T)
    return work.world_wrenches(R_WB), R_WB
