"""Hydrodynamic forces on the vehicle and on every arm link (Fossen 6-DOF + Morison).

Every body with hydrodynamic parameters (the vehicle hull, the arm links, the
tool) gets, about its centre of buoyancy C, in its own body axes and in
Fossen's order ν = [u, v, w, p, q, r], τ = [X, Y, Z, K, M, N]:

    τ_hydro = −M_A ν̇_r − C_A(ν_r) ν_r − (D_l + D_q |ν_r|) ν_r + buoyancy,

with ν_r = ν − ν_c the velocity relative to the water (current ν_c = [Rᵀ v_c, 0]),
M_A the 6×6 added mass (any symmetric positive semidefinite matrix, anisotropic
and coupled allowed), C_A(ν) the added-mass Coriolis matrix of Fossen (2011,
eq. 6.43), C_A(ν)ν = [ω×p₁; v×p₁ + ω×p₂] with [p₁; p₂] = M_A ν, diagonal linear
and quadratic damping, and buoyancy ρ∇g upward at C. Weight at r_g is Drake's
own gravity on the rigid body, so the restoring term g(η) of Fossen is exact.

Vehicle parameters come from ``HydrodynamicsConfig`` (the defaults describe a
300 kg, 2.0 × 1.0 × 0.8 m work-class vehicle). Arm links and tool get defaults
derived from their collision geometry (``body_hydro_parameters_from_geometry``):
volume by Drake's ``CalcVolume``, C at the volume-weighted centroid, added mass
of the ellipsoid with the same principal second moments (Lamb's ideal-flow
coefficients, scaled to the shape's volume: ρV for a slender cylinder in cross
flow, ρV/2 for a sphere, ≈ 0 along a slender axis), Morison quadratic drag
½ρC_dA with A the projected area of each primitive, and a strip-theory
rotational drag. Per-body overrides in ``BodyHydroConfig``. With
``vehicle_volume_m3`` null (or ≤ 0) the vehicle volume is auto-trimmed so the
whole system (vehicle + every hydro body) has buoyancy (1 + net_buoyancy_fraction)
times its weight.

Added mass: the fold-in design
------------------------------
Drake's SpatialInertia cannot hold an anisotropic M_A, and feeding −M_A·a_prev
(last step's acceleration) as a force is what makes UUV Simulator and Gazebo
blow up (UUV Simulator #96, #181, #411; gz-sim #1923): the fixed-point
iteration M_RB a_k = τ − M_A a_{k−1} has ratio −M_RB⁻¹M_A, whose eigenvalues
are negative and exceed 1 in magnitude as soon as M_A > M_RB on an axis, so the
acceleration alternates in sign and grows.

Here (``add_hydrodynamics``, before Finalize) every body with added mass gets a
welded body ``<body>_added_mass`` at C carrying a fold-in spatial inertia
M_fold = [m_f·1, 0; 0, I_f] (Fossen order) with M_fold − M_A ⪰ 0:
m_f = λ_max(A₁₁) + ‖A₁₂‖₂, I_f = A₂₂ + ‖A₁₂‖₂·1, plus c·1 with
c = max(0, λ₃ − λ₁ − λ₂) so that I_f satisfies the triangle inequality (a
physically valid inertia). Only the residual R = M_A − M_fold ⪯ 0 is applied as
a lagged force −R·a_prev, a_prev = (ν_n − ν_{n−1})/h from velocities in this
system's discrete state. The plant then solves, at each step,

    (M_RB + M_fold) a_n = τ − R a_{n−1},

so the lag error e_n = a_n − a* obeys e_n = G e_{n−1} with the convergence ratio

    G = (M_RB + M_fold)⁻¹ (M_fold − M_A)

(generalised-coordinate form: M_RB and M_fold become Σ JᵀMJ). G is similar to
the symmetric Q^{−1/2}(M_fold − M_A)Q^{−1/2}, Q = M_RB + M_fold, so its
eigenvalues are real and ≥ 0, and they are < 1 because Q − (M_fold − M_A) =
M_RB + M_A ≻ 0. The error therefore decays monotonically (no sign alternation,
no blow-up) for ANY size of M_A. For a diagonal axis i the ratio is
ρ_i = (m_f − M_A,ii)/(m + m_f): the first-step acceleration under a step force is
(1 − ρ_i) of the exact one and the error shrinks by ρ_i per step (surge of the
default vehicle: ρ = 0.48, error < 1 % after 7 ms). Where it is exact: in steady
or slowly varying acceleration (error ∝ ρ/(1−ρ)·h·ȧ). Where it is approximate:
the first few steps after an acceleration jump (contact impact, thrust step),
where the response lags geometrically; along axes where M_A equals M_fold (the
largest translational added mass) there is no lag at all.

The plain lag has one more, subtler, error: −R a_{n−1} = −R a_n + R h ȧ + O(h²),
and since R ⪯ 0 the term R h ȧ is an anti-damping (for an oscillation at ω it is
|R| h ω² ν): energy creeps up (≈ 0.04 %/s in the 60 s free-rotation test with
M_A up to 2 M_RB). So the default (``added_mass_extrapolation`` β = 1) applies
−R(a₁ + β(a₁ − a₂)), a linear extrapolation of the last two steps, which makes
the error O(h²). The lag error then obeys e_n = G((1+β)e_{n−1} − βe_{n−2}); per
eigenvalue g ∈ [0, 1) of G the characteristic z² − (1+β)g z + βg has both roots
inside the unit circle for every β ∈ [0, 1] (at z = 1 it is 1 − g > 0, the root
product is βg < 1), so stability for any M_A is kept; the transient is no longer
monotone (|z| = √(βg) when the roots are complex, ≈ 0.7 for the default surge)
but still decays geometrically. β = 0 restores the strictly monotone scheme.

Drake applies gravity to the fold-in body; it is cancelled exactly by an upward
force m_f g at C. Drake's Newton–Euler on the fold-in body (a mass at C) adds
M_fold ν̇ + C_fold(ν)ν with C_fold(ν)ν = [m_f ω×v; ω×I_f ω] (absolute velocity
ν); the applied force carries +C_fold(ν)ν − C_A(ν_r)ν_r so that the net is
Fossen's C_A with the relative velocity. For a constant current, ν̇_r = ν̇ +
[ω×v_c^B; 0] (the kinematic part is applied exactly, without lag); the
Gauss–Markov part of the current is treated as quasi-steady (its
Froude–Krylov/acceleration force is neglected).

Implementation: every term above is linear or bilinear in the body-frame velocities,
so the force law is a constant tensor per body applied to a feature vector
(``_force_law_weights``, see "The force law" below): one step is a dozen numpy calls
for all bodies together, in one cache entry shared by the outputs and the state update.
``HydrodynamicForces`` is a diagram of that Python system and a C++ ``Propeller`` that
turns the body-frame wrenches into the plant's applied spatial forces.
"""

# ruff: noqa: RUF009 (param() and section() of uuv_drake.schema return dataclasses.field();
# pyproject's flake8-bugbear.extend-immutable-calls should name them, then this goes)


import dataclasses
import math
import typing

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import (
    Box,
    Capsule,
    Cylinder,
    Ellipsoid,
    SceneGraph,
    Sphere,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import MultibodyPlant, Propeller, PropellerInfo
from pydrake.multibody.tree import (
    BodyIndex,
    CalcSpatialInertia,
    MultibodyForces,
    RotationalInertia,
    SpatialInertia,
)
from pydrake.systems.framework import (
    BasicVector,
    Diagram,
    DiagramBuilder,
    LeafSystem,
    ValueProducer,
)

from uuv_drake.errors import ScenarioError
from uuv_drake.schema import param, section


@dataclasses.dataclass
class CurrentConfig:
    """Water current: a constant plus a first-order Gauss–Markov process per world axis."""

    velocity_W_mps: list[float] = param([0.0, 0.0, 0.0], "m/s", length=3, warn_above=3.0)
    """Mean current velocity in world W [m/s]."""
    gauss_markov_std_mps: list[float] = param([0.0, 0.0, 0.0], "m/s", length=3, ge=0,
                                              warn_above=1.0)
    """Stationary standard deviation of the Gauss–Markov part per world axis [m/s]."""
    gauss_markov_time_constant_s: float = param(30.0, "s", gt=0)
    """Correlation time of the Gauss–Markov part [s]."""


@dataclasses.dataclass
class BodyHydroConfig:
    """Per-body override of the hydrodynamic parameters of an arm link, tool or other body.

    Empty lists and volume ≤ 0 keep the value derived from the collision geometry.
    """

    body_name: str = param("")
    model_name: str = param("")
    """Model instance of the body; empty: the body name must be unique in the plant."""
    volume_m3: float = param(0.0, "m³")
    """Displaced volume [m³]; ≤ 0: from the collision geometry."""
    center_of_buoyancy_B_m: list[float] = param([], "m", length=(0, 3))
    """Centre of buoyancy C in the body frame B [m]."""
    added_mass_diagonal: list[float] = param([], "kg ×3, kg·m² ×3", length=(0, 6), ge=0)
    """Diagonal of M_A about C in B axes, Fossen order [kg, kg, kg, kg·m², kg·m², kg·m²]."""
    linear_damping_diagonal: list[float] = param([], "N·s/m ×3, N·m·s/rad ×3", length=(0, 6),
                                                 ge=0)
    """Diagonal of D_l [N·s/m ×3, N·m·s/rad ×3]."""
    quadratic_damping_diagonal: list[float] = param([], "N·s²/m² ×3, N·m·s²/rad² ×3",
                                                    length=(0, 6), ge=0)
    """Diagonal of D_q [N·s²/m² ×3, N·m·s²/rad² ×3]."""


@dataclasses.dataclass
class HydrodynamicsConfig:
    """Hydrodynamic parameters of the vehicle (Fossen) and of the arm links (Morison)."""

    water_density_kgpm3: float = param(1025.0, "kg/m³", gt=0, warn_below=500.0,
                                       warn_above=2000.0)
    vehicle_model_name: str = param("uuv")
    vehicle_body_name: str = param("hull")
    vehicle_volume_m3: typing.Optional[float] = param(None, "m³")  # noqa: UP045 (yaml_load_typed needs it)
    """Displaced volume of the vehicle [m³]; null or ≤ 0: auto-trim (see net_buoyancy_fraction)."""
    net_buoyancy_fraction: float = param(0.002, "", gt=-1, warn_above=0.5)
    """Auto-trim: total buoyancy = (1 + this) × total weight of all hydro bodies [-]."""
    vehicle_center_of_buoyancy_V_m: list[float] = param([0.0, 0.0, 0.0], "m", length=3)
    """Centre of buoyancy in the hull frame V [m] (the hull origin is the CB by convention)."""
    vehicle_added_mass_diagonal: list[float] = param([90.0, 300.0, 450.0, 30.0, 120.0, 100.0],
                                                     "kg ×3, kg·m² ×3", length=6, ge=0)
    """−[X_u̇, Y_v̇, Z_ẇ, K_ṗ, M_q̇, N_ṙ] about the CB [kg ×3, kg·m² ×3]."""
    vehicle_added_mass_matrix: list[float] = param([], "kg, kg·m, kg·m²", length=(0, 36))
    """Optional full symmetric 6×6 M_A, row-major, Fossen order; replaces the diagonal."""
    vehicle_linear_damping_diagonal: list[float] = param(
        [60.0, 120.0, 150.0, 30.0, 60.0, 50.0], "N·s/m ×3, N·m·s/rad ×3", length=6, ge=0)
    """D_l diagonal [N·s/m ×3, N·m·s/rad ×3]."""
    vehicle_quadratic_damping_diagonal: list[float] = param(
        [370.0, 820.0, 1130.0, 120.0, 400.0, 400.0], "N·s²/m² ×3, N·m·s²/rad² ×3", length=6,
        ge=0)
    """D_q diagonal (½ρC_dA: C_d ≈ 0.9–1.1 on 0.8, 1.6, 2.0 m²) [N·s²/m² ×3, N·m·s²/rad² ×3]."""
    link_model_names: list[str] = param(["puma560", "tool"], min_length=0)
    """Every body of these model instances (if present) gets geometry-derived parameters."""
    link_added_mass_coefficient: float = param(1.0, "", ge=0)
    """Multiplier on the ideal-flow (Lamb ellipsoid) added mass of the links [-]."""
    link_drag_coefficient: float = param(1.0, "", ge=0)
    """Morison drag coefficient C_d on the projected areas of the links [-]."""
    bodies: list[BodyHydroConfig] = section(list, min_length=0)
    """Per-body overrides (and extra bodies outside link_model_names)."""
    added_mass_extrapolation: float = param(1.0, "", ge=0, le=1)
    """β ∈ [0, 1] of the residual added-mass acceleration estimate a₁ + β(a₁ − a₂)
    (a₁, a₂ the last two steps' accelerations). 0: plain lag, monotone convergence
    but an O(h) anti-damping; 1: linear extrapolation, O(h²) [-]."""


@dataclasses.dataclass
class HydroBodyParameters:
    """Resolved hydrodynamic parameters of one body (numpy, SI, Fossen order about C)."""

    body_name: str
    model_name: str
    volume_m3: float
    p_BC_m: np.ndarray
    added_mass: np.ndarray
    linear_damping: np.ndarray
    quadratic_damping: np.ndarray
    fold_mass_kg: float = 0.0
    fold_inertia_kgm2: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((3, 3)))


@dataclasses.dataclass
class HydrodynamicModel:
    """What ``add_hydrodynamics`` resolved: the density and one entry per hydro body."""

    water_density_kgpm3: float
    bodies: list[HydroBodyParameters]
    """The vehicle first, then the links in plant order."""
    added_mass_extrapolation: float = 1.0
    """β of the acceleration estimate a_prev + β(a_prev − a_prev2) (see HydrodynamicsConfig)."""


# ----------------------------------------------------------------------------------------
# Geometry-derived parameters.


def _lamb_coefficients(semi_axes: np.ndarray) -> np.ndarray:
    """Lamb's α₀, β₀, γ₀ of an ellipsoid with the given semi-axes (they sum to 2)."""
    from scipy.integrate import quad

    a2 = np.asarray(semi_axes, dtype=float) ** 2
    abc = math.sqrt(a2.prod())

    def integrand(lam: float, i: int) -> float:
        return abc / ((a2[i] + lam) * math.sqrt(np.prod(a2 + lam)))

    return np.array([quad(integrand, 0.0, np.inf, args=(i,))[0] for i in range(3)])


def ellipsoid_added_mass(semi_axes: typing.Sequence[float], water_density_kgpm3: float):
    """Ideal-flow added mass of an ellipsoid along and about its axes (Lamb 1932, §373).

    Returns (translational (3,) [kg], rotational (3,) [kg·m²]).
    """
    s = np.asarray(semi_axes, dtype=float)
    alpha = _lamb_coefficients(s)
    volume = 4.0 / 3.0 * math.pi * s.prod()
    m = water_density_kgpm3 * volume
    translational = alpha / (2.0 - alpha) * m
    rotational = np.zeros(3)
    for i in range(3):
        j, k = (i + 1) % 3, (i + 2) % 3
        bj, bk = s[j] ** 2, s[k] ** 2
        if abs(bj - bk) <= 1e-12 * max(bj, bk):
            continue  # axisymmetric about i: rotating it moves no fluid
        aj, ak = alpha[j], alpha[k]
        rotational[i] = (
            0.2 * m * (bj - bk) ** 2 * (ak - aj) / (2.0 * (bj - bk) + (bj + bk) * (aj - ak))
        )
    return translational, rotational


def _shape_hydro(shape, water_density_kgpm3: float, added_mass_coefficient: float,
                 drag_coefficient: float):
    """(volume, p_SC (3,), M_A (6,6) about C in S axes, D_q (6,)) of one collision shape."""
    rho = water_density_kgpm3
    M_S = CalcSpatialInertia(shape, 1.0)
    volume = M_S.get_mass()
    p_SC = np.array(M_S.get_com())
    unit_I = M_S.Shift(p_SC).CalcRotationalInertia().CopyToFullMatrix3() / volume
    moments, R_SP = np.linalg.eigh(unit_I)
    # Ellipsoid with the same principal second moments: I_xx/V = (b² + c²)/5, ...
    a2 = 2.5 * (moments.sum() - 2.0 * moments)
    semi = np.sqrt(np.maximum(a2, 1e-12 * max(a2.max(), 1e-12)))
    trans, rot = ellipsoid_added_mass(semi, rho)
    scale = volume / (4.0 / 3.0 * math.pi * semi.prod())
    M_P = np.diag(np.concatenate([trans, rot]) * scale * added_mass_coefficient)
    R6 = np.kron(np.eye(2), R_SP)
    M_A = R6 @ M_P @ R6.T

    # Projected areas A_i normal to S axes and extents L_i; symmetric axes carry no
    # rotational drag.
    if isinstance(shape, Box):
        L = np.array([shape.width(), shape.depth(), shape.height()])
        area = np.array([L[1] * L[2], L[0] * L[2], L[0] * L[1]])
        symmetric = np.zeros(3, bool)
    elif isinstance(shape, Cylinder):
        r, h = shape.radius(), shape.length()
        L = np.array([2 * r, 2 * r, h])
        area = np.array([2 * r * h, 2 * r * h, math.pi * r * r])
        symmetric = np.array([False, False, True])
    elif isinstance(shape, Capsule):
        r, h = shape.radius(), shape.length()
        L = np.array([2 * r, 2 * r, h + 2 * r])
        side = 2 * r * h + math.pi * r * r
        area = np.array([side, side, math.pi * r * r])
        symmetric = np.array([False, False, True])
    elif isinstance(shape, Sphere):
        r = shape.radius()
        L = np.full(3, 2 * r)
        area = np.full(3, math.pi * r * r)
        symmetric = np.ones(3, bool)
    elif isinstance(shape, Ellipsoid):
        s = np.array([shape.a(), shape.b(), shape.c()])
        L = 2 * s
        area = math.pi * np.array([s[1] * s[2], s[0] * s[2], s[0] * s[1]])
        symmetric = np.zeros(3, bool)
    else:
        # Mesh/convex: the equivalent ellipsoid, scaled to the shape's volume.
        s = semi * scale ** (1.0 / 3.0)
        L = 2 * (R_SP @ s)
        L = np.abs(L)
        area = math.pi * np.array([s[1] * s[2], s[0] * s[2], s[0] * s[1]])
        area = np.abs(R_SP) @ area
        symmetric = np.zeros(3, bool)
    half_rho_cd = 0.5 * rho * drag_coefficient
    d_trans = half_rho_cd * area
    # Strip theory: a strip of length L_j, width L_i, turning about i at ω sweeps
    # dF = ½ρC_d L_i (ωx)² dx → M = ρC_d L_i L_j⁴/64 per strip direction.
    d_rot = np.zeros(3)
    for i in range(3):
        if symmetric[i]:
            continue
        j, k = (i + 1) % 3, (i + 2) % 3
        d_rot[i] = rho * drag_coefficient * L[i] * (L[j] ** 4 + L[k] ** 4) / 64.0
    return volume, p_SC, M_A, np.concatenate([d_trans, d_rot])


def _skew(r: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])


def body_hydro_parameters_from_geometry(
    plant: MultibodyPlant,
    scene_graph: SceneGraph,
    body,
    water_density_kgpm3: float,
    added_mass_coefficient: float = 1.0,
    drag_coefficient: float = 1.0,
) -> HydroBodyParameters:
    """Buoyancy, added mass and drag of a body from its collision geometry.

    Volume: Σ CalcVolume; C: volume-weighted centroid; M_A: Σ of each shape's
    equivalent-ellipsoid added mass shifted to C; D_q: ½ρC_dA per axis from the
    projected areas (rotated into B with |R_BS|), strip-theory rotational drag.
    Returns zeros for a body without collision geometry.
    """
    inspector = scene_graph.model_inspector()
    shapes = []
    for geometry_id in plant.GetCollisionGeometriesForBody(body):
        X_BS = inspector.GetPoseInFrame(geometry_id)
        shapes.append(
            (X_BS, _shape_hydro(inspector.GetShape(geometry_id), water_density_kgpm3,
                                added_mass_coefficient, drag_coefficient))
        )
    total_volume = sum(s[1][0] for s in shapes)
    p_BC = np.zeros(3)
    if total_volume > 0.0:
        p_BC = sum(s[1][0] * (s[0].rotation().matrix() @ s[1][1] + s[0].translation())
                   for s in shapes) / total_volume
    M_A = np.zeros((6, 6))
    D_q = np.zeros(6)
    for X_BS, (_, p_SC, M_S, d_S) in shapes:
        R_BS = X_BS.rotation().matrix()
        R6 = np.kron(np.eye(2), R_BS)
        r = R_BS @ p_SC + X_BS.translation() - p_BC  # from C to the shape's centroid
        H = np.eye(6)
        H[:3, 3:] = -_skew(r)  # v_shape = v_C + ω × r
        M_A += H.T @ (R6 @ M_S @ R6.T) @ H
        absR = np.abs(R_BS)
        D_q += np.concatenate([absR @ d_S[:3], absR @ d_S[3:]])
    M_A = 0.5 * (M_A + M_A.T)
    return HydroBodyParameters(
        body_name=body.name(),
        model_name=plant.GetModelInstanceName(body.model_instance()),
        volume_m3=float(total_volume),
        p_BC_m=p_BC,
        added_mass=M_A,
        linear_damping=np.zeros(6),
        quadratic_damping=D_q,
    )


def fold_in_inertia(added_mass: np.ndarray) -> tuple[float, np.ndarray]:
    """(m_f, I_f) with diag(m_f·1, I_f) − M_A ⪰ 0 and I_f a physically valid inertia."""
    M_A = 0.5 * (np.asarray(added_mass) + np.asarray(added_mass).T)
    coupling = np.linalg.norm(M_A[:3, 3:], 2)
    m_f = float(np.linalg.eigvalsh(M_A[:3, :3]).max() + coupling)
    I_f = M_A[3:, 3:] + coupling * np.eye(3)
    lam = np.sort(np.linalg.eigvalsh(I_f))
    I_f = I_f + max(0.0, lam[2] - lam[0] - lam[1]) * np.eye(3)
    # A hair of slack so Drake's validity checks never see rounding at equality.
    tol = 1e-9 * max(m_f, 1.0)
    return m_f * (1.0 + 1e-12), I_f + tol * np.eye(3)


def _apply_override(params: HydroBodyParameters, override: BodyHydroConfig) -> None:
    if override.volume_m3 > 0.0:
        params.volume_m3 = float(override.volume_m3)
    if override.center_of_buoyancy_B_m:
        params.p_BC_m = _vector(override.center_of_buoyancy_B_m, 3, "center_of_buoyancy_B_m")
    if override.added_mass_diagonal:
        params.added_mass = np.diag(_vector(override.added_mass_diagonal, 6,
                                            "added_mass_diagonal"))
    if override.linear_damping_diagonal:
        params.linear_damping = _vector(override.linear_damping_diagonal, 6,
                                        "linear_damping_diagonal")
    if override.quadratic_damping_diagonal:
        params.quadratic_damping = _vector(override.quadratic_damping_diagonal, 6,
                                           "quadratic_damping_diagonal")


def _vector(values, size: int, name: str) -> np.ndarray:
    v = np.asarray(values, dtype=float)
    if v.shape != (size,):
        raise ScenarioError(f"hydrodynamics: {name} needs {size} numbers, got {len(values)}")
    return v


def add_hydrodynamics(
    plant: MultibodyPlant, scene_graph: SceneGraph, config: HydrodynamicsConfig
) -> HydrodynamicModel:
    """Resolve all hydro parameters and add the welded added-mass bodies (before Finalize).

    Call after every model is parsed and before ``plant.Finalize()``; pass the result
    to ``HydrodynamicForces``. Raises ScenarioError for unknown names or a vehicle
    that cannot be trimmed (links alone more buoyant than the target).
    """
    if plant.is_finalized():
        raise ScenarioError("add_hydrodynamics must be called before plant.Finalize()")
    rho = config.water_density_kgpm3
    if not plant.HasModelInstanceNamed(config.vehicle_model_name):
        raise ScenarioError(f"hydrodynamics: no model '{config.vehicle_model_name}' in the plant")
    vehicle_instance = plant.GetModelInstanceByName(config.vehicle_model_name)
    if not plant.HasBodyNamed(config.vehicle_body_name, vehicle_instance):
        raise ScenarioError(
            f"hydrodynamics: no body '{config.vehicle_body_name}' in '{config.vehicle_model_name}'"
        )
    hull = plant.GetBodyByName(config.vehicle_body_name, vehicle_instance)
    if config.vehicle_added_mass_matrix:
        M_A = _vector(config.vehicle_added_mass_matrix, 36, "vehicle_added_mass_matrix")
        M_A = M_A.reshape(6, 6)
        if not np.allclose(M_A, M_A.T, atol=1e-9 * max(1.0, np.abs(M_A).max())):
            raise ScenarioError("hydrodynamics: vehicle_added_mass_matrix must be symmetric")
    else:
        M_A = np.diag(_vector(config.vehicle_added_mass_diagonal, 6,
                              "vehicle_added_mass_diagonal"))
    if np.linalg.eigvalsh(M_A).min() < -1e-9 * max(1.0, np.abs(M_A).max()):
        raise ScenarioError("hydrodynamics: the vehicle added mass must be positive semidefinite")
    vehicle = HydroBodyParameters(
        body_name=hull.name(),
        model_name=config.vehicle_model_name,
        volume_m3=float(config.vehicle_volume_m3 or 0.0),
        p_BC_m=_vector(config.vehicle_center_of_buoyancy_V_m, 3,
                       "vehicle_center_of_buoyancy_V_m"),
        added_mass=M_A,
        linear_damping=_vector(config.vehicle_linear_damping_diagonal, 6,
                               "vehicle_linear_damping_diagonal"),
        quadratic_damping=_vector(config.vehicle_quadratic_damping_diagonal, 6,
                                  "vehicle_quadratic_damping_diagonal"),
    )

    overrides = {}
    for override in config.bodies:
        if override.model_name:
            if not plant.HasModelInstanceNamed(override.model_name):
                raise ScenarioError(f"hydrodynamics.bodies: no model '{override.model_name}'")
            instance = plant.GetModelInstanceByName(override.model_name)
            if not plant.HasBodyNamed(override.body_name, instance):
                raise ScenarioError(f"hydrodynamics.bodies: no body '{override.body_name}' "
                                    f"in '{override.model_name}'")
            body = plant.GetBodyByName(override.body_name, instance)
        else:
            if not plant.HasBodyNamed(override.body_name):
                raise ScenarioError(f"hydrodynamics.bodies: no body '{override.body_name}'")
            body = plant.GetBodyByName(override.body_name)
        overrides[int(body.index())] = override

    link_bodies = []
    trim_instances = {vehicle_instance}
    for name in config.link_model_names:
        if plant.HasModelInstanceNamed(name):
            instance = plant.GetModelInstanceByName(name)
            trim_instances.add(instance)
            link_bodies += [plant.get_body(i) for i in plant.GetBodyIndices(instance)]
    listed = {int(b.index()) for b in link_bodies} | {int(hull.index())}
    link_bodies += [plant.get_body(BodyIndex(i)) for i in overrides if i not in listed]

    bodies = [vehicle]
    body_list = [hull]
    for body in link_bodies:
        params = body_hydro_parameters_from_geometry(
            plant, scene_graph, body, rho, config.link_added_mass_coefficient,
            config.link_drag_coefficient)
        if int(body.index()) in overrides:
            _apply_override(params, overrides[int(body.index())])
            trim_instances.add(body.model_instance())
        if (params.volume_m3 > 0.0 or np.any(params.added_mass)
                or np.any(params.linear_damping) or np.any(params.quadratic_damping)):
            bodies.append(params)
            body_list.append(body)

    if vehicle.volume_m3 <= 0.0:
        total_mass = sum(plant.get_body(i).default_mass()
                         for instance in trim_instances for i in plant.GetBodyIndices(instance))
        link_volume = sum(p.volume_m3 for p in bodies[1:])
        vehicle.volume_m3 = (1.0 + config.net_buoyancy_fraction) * total_mass / rho - link_volume
        if vehicle.volume_m3 <= 0.0:
            raise ScenarioError(
                "hydrodynamics: cannot auto-trim the vehicle: the links alone displace more "
                "water than the target buoyancy; set vehicle_volume_m3 or lower net buoyancy")

    for params, body in zip(bodies, body_list):
        params.added_mass = 0.5 * (params.added_mass + params.added_mass.T)
        if np.abs(params.added_mass).max() <= 0.0:
            continue
        m_f, I_f = fold_in_inertia(params.added_mass)
        params.fold_mass_kg, params.fold_inertia_kgm2 = m_f, I_f
        I = RotationalInertia(I_f[0, 0], I_f[1, 1], I_f[2, 2], I_f[0, 1], I_f[0, 2], I_f[1, 2])
        fold_body = plant.AddRigidBody(
            f"{body.name()}_added_mass", body.model_instance(),
            SpatialInertia.MakeFromCentralInertia(m_f, np.zeros(3), I))
        plant.WeldFrames(body.body_frame(), fold_body.body_frame(),
                         RigidTransform(params.p_BC_m))
    if not 0.0 <= config.added_mass_extrapolation <= 1.0:
        raise ScenarioError("hydrodynamics.added_mass_extrapolation must lie in [0, 1]")
    return HydrodynamicModel(water_density_kgpm3=rho, bodies=bodies,
                             added_mass_extrapolation=float(config.added_mass_extrapolation))


# ----------------------------------------------------------------------------------------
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
# (``_force_law_weights``; the estimator puts ν̇ in d₁). A step is then a handful of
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


class _Stacked:
    """Per-body constants stacked for the vectorised force law."""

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
    top = np.hstack([-_skew(p_BC), eye, zero])  # v_C = v_Bo + ω × r
    bottom = np.hstack([eye, zero, zero])
    L_nu = np.vstack([top, bottom])
    L_r = L_nu.copy()
    L_r[:3, 6:] = -eye
    return L_nu, L_r


def _bilinear_cross(P: np.ndarray, A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """(9, 9, 6) Q with Σ_jk Q_jk s_j s_k = P ((A s) × (B s)); A, B (3, 9), P (6, 3)."""
    crosses = np.cross(A.T[:, None, :], B.T[None, :, :])  # (9, 9, 3)
    return crosses @ P.T


def _force_law_weights(S: _Stacked, fold_in: bool, lag_d1: float, lag_d2: float,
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


def _transposed(W: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(W.transpose(0, 2, 1))


class _Workspace:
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
        other = _Workspace(self.n, self.g_W)
        for name in ("X", "f", "tau"):
            getattr(other, name)[...] = getattr(self, name)
        other.weights_row = self.weights_row
        return other

    def body_kinematics(self, S: _Stacked, R_WB: np.ndarray) -> None:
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


class HydrodynamicWrenches(LeafSystem):
    """The force law of every hydro body, as body-frame wrench components.

    The Python half of ``HydrodynamicForces`` (which turns ``wrench_components`` into
    applied spatial forces with a C++ ``Propeller``). Runs at the plant's time step:
    discrete state holds each body's last two ν (for a_prev) and the Gauss–Markov
    current. One cache entry evaluates the force law once per step (``_Workspace``);
    the outputs and the state update read it.

    Input ports:
      body_poses                 plant's body_poses output (list of X_WB)
      body_spatial_velocities    plant's body_spatial_velocities output (list of V_WB)
    Output ports:
      wrench_components (6n,)    per hydro body, [m_B; f_B] about its C in its axes B
                                 (fold-in form, with buoyancy) [N·m; N]
      current_velocity_W (3,)    water current in world W [m/s]
      vehicle_hydro_wrench_V (6,) physical hydrodynamic wrench on the vehicle (added
                                 mass with the lagged ν̇, C_A, damping, buoyancy), about
                                 its CB, in V, SpatialForce order [N·m; N]
    """

    def __init__(self, plant: MultibodyPlant, model: HydrodynamicModel,
                 current: CurrentConfig | None = None, seed: int = 0,
                 time_step: float | None = None):
        super().__init__()
        self._S = _Stacked(plant, model)
        self._plant = plant
        self._model = model
        current = current or CurrentConfig()
        self._h = float(time_step if time_step is not None else plant.time_step())
        if self._h <= 0.0:
            raise ScenarioError("HydrodynamicForces needs a discrete plant (time_step > 0)")
        self._current_mean = _vector(current.velocity_W_mps, 3, "current.velocity_W_mps")
        self._current_std = _vector(current.gauss_markov_std_mps, 3,
                                    "current.gauss_markov_std_mps")
        tau_c = max(float(current.gauss_markov_time_constant_s), self._h)
        self._gm_a = math.exp(-self._h / tau_c)
        self._gm_b = self._current_std * math.sqrt(1.0 - self._gm_a ** 2)
        self._gm_active = bool(np.any(self._current_std > 0.0))
        self._seed = int(seed)
        self._noise_block = (-1, None)
        n = self._S.n
        self._n = n
        self._indices = [int(i) for i in self._S.body_indices]

        # Weights per number of steps seen (0, 1, ≥ 2): a_prev = 0, d₁/h, and
        # ((1 + β)d₁ − βd₂)/h.
        h, beta = self._h, float(model.added_mass_extrapolation)
        lags = [(0.0, 0.0), (1.0 / h, 0.0), ((1.0 + beta) / h, -beta / h)]
        self._weights_T = [_transposed(_force_law_weights(self._S, True, *lag))
                           for lag in lags]
        self._vehicle_weights = [_force_law_weights(self._S, False, *lag, slice(0, 1))[0]
                                 for lag in lags]
        self._estimator_weights_T = {
            fold_in: _transposed(_force_law_weights(self._S, fold_in, 1.0, 0.0))
            for fold_in in (False, True)}

        # State: [ν_{n−1}, ν_{n−2} (12 per body), current_W (3), steps seen (1)].
        self._i_current = 12 * n
        self._i_seen = 12 * n + 3
        x0 = np.zeros(12 * n + 4)
        x0[self._i_current:self._i_seen] = self._current_mean
        self.DeclareDiscreteState(x0)
        self.DeclarePeriodicUnrestrictedUpdateEvent(period_sec=self._h, offset_sec=0.0,
                                                    update=self._update)

        self._poses = self.DeclareAbstractInputPort(
            "body_poses", plant.get_body_poses_output_port().Allocate())
        self._velocities = self.DeclareAbstractInputPort(
            "body_spatial_velocities",
            plant.get_body_spatial_velocities_output_port().Allocate())
        g_W = self._S.g_W
        self._estimator_workspace = _Workspace(n, g_W)
        self._step = self.DeclareCacheEntry(
            description="hydro force law",
            value_producer=ValueProducer(
                allocate=lambda: AbstractValue.Make(_Workspace(n, g_W)),
                calc=self._calc_step),
            prerequisites_of_calc={self._poses.ticket(), self._velocities.ticket(),
                                   self.xd_ticket()})

        self.DeclareVectorOutputPort(
            "wrench_components", BasicVector(6 * n), self._calc_wrench_components,
            prerequisites_of_calc={self._step.ticket()})
        self.DeclareVectorOutputPort(
            "current_velocity_W", BasicVector(3), self._calc_current,
            prerequisites_of_calc={self.xd_ticket()})
        self.DeclareVectorOutputPort(
            "vehicle_hydro_wrench_V", BasicVector(6), self._calc_vehicle_wrench,
            prerequisites_of_calc={self._step.ticket()})

    # -- per-step computations -----------------------------------------------------------

    def _load_kinematics(self, work: _Workspace, poses, velocities,
                         current_W: np.ndarray) -> np.ndarray:
        """Fill work.X from the plant's body lists; returns R_WB (n, 3, 3) of the hydro bodies."""
        idx = self._indices
        R_WB = np.array([poses[i].GetAsMatrix34() for i in idx])[:, :, :3]
        work.X[:, :2] = np.array([velocities[i].get_coeffs() for i in idx]).reshape(
            self._n, 2, 3)
        work.X[:, 2] = current_W
        return R_WB

    def _calc_step(self, context, value):
        work = value.get_mutable_value()
        x = context.get_discrete_state_vector().get_value()
        R_WB = self._load_kinematics(work, self._poses.Eval(context),
                                     self._velocities.Eval(context),
                                     x[self._i_current:self._i_seen])
        work.history[...] = x[:self._i_current].reshape(self._n, 12)
        work.body_kinematics(self._S, R_WB)
        work.weights_row = int(x[self._i_seen])
        work.body_wrenches(self._weights_T[work.weights_row])

    def _calc_wrench_components(self, context, output):
        output.SetFromVector(self._step.Eval(context).tau_flat)

    def _calc_current(self, context, output):
        x = context.get_discrete_state_vector().get_value()
        output.SetFromVector(x[self._i_current:self._i_seen])

    def _calc_vehicle_wrench(self, context, output):
        work = self._step.Eval(context)
        output.SetFromVector(work.f[0] @ self._vehicle_weights[work.weights_row])

    def _noise(self, step: int) -> np.ndarray:
        # Blocks of samples keyed by (seed, block): a pure function of the step index,
        # so reruns and re-initialised contexts reproduce the same current.
        block_size = 1024
        block, offset = divmod(step, block_size)
        if self._noise_block[0] != block:
            rng = np.random.default_rng([self._seed, block])
            self._noise_block = (block, rng.standard_normal((block_size, 3)))
        return self._noise_block[1][offset]

    def _update(self, context, state):
        # An unrestricted update: a discrete plant with sampled output ports steps in
        # an unrestricted update too, and only updates of the same kind see the same
        # pre-step state (a discrete update would run after the plant had stepped).
        # [ν_n, ν_{n−1}] as the force calculation saw them (same context: a cache hit);
        # ``state`` comes in as a copy of the current state, so only changes are written.
        work = self._step.Eval(context)
        x_next = state.get_mutable_discrete_state().get_mutable_vector().get_mutable_value()
        x_next[:self._i_current].reshape(self._n, 12)[...] = work.next_history
        seen = x_next[self._i_seen]
        if seen < 2.0:
            x_next[self._i_seen] = seen + 1.0
        if self._gm_active:
            current = x_next[self._i_current:self._i_seen]
            step = round(context.get_time() / self._h)
            current[...] = (self._current_mean + self._gm_a * (current - self._current_mean)
                            + self._gm_b * self._noise(step))

    # -- for estimators (the same force law on any plant context) ---------------------

    def CalcHydroWrenches(self, plant_context, v_dot: np.ndarray,
                          current_velocity_W: np.ndarray | None = None,
                          fold_in: bool = True, return_rotations: bool = False):
        """(n_bodies, 6) wrenches [m_W; f_W] about each C for the plant state and v̇.

        Same force law as the system, with the true body accelerations (from v̇)
        in place of the lagged a_prev. fold_in=True: the forces the system applies
        next to the welded added-mass bodies (use with CalcInverseDynamics of this
        plant); fold_in=False: the full physical hydrodynamic wrench (−M_A ν̇_r, ...).
        return_rotations: also return the bodies' R_WB (n_bodies, 3, 3).
        """
        plant = self._plant
        work = self._estimator_workspace
        current = (self._current_mean if current_velocity_W is None
                   else np.asarray(current_velocity_W, dtype=float))
        R_WB = self._load_kinematics(
            work, plant.get_body_poses_output_port().Eval(plant_context),
            plant.get_body_spatial_velocities_output_port().Eval(plant_context), current)
        work.body_kinematics(self._S, R_WB)
        # Fossen ν̇ = [a_C_B − ω_B × v_C_B, α_B] = [a_B + α_B × r − ω_B × v_B, α_B] at C
        # (the ω × (ω × r) of a_C and of ω × v_C cancel), from Drake's A_WB at Bo.
        A_all = plant.CalcSpatialAccelerationsFromVdot(plant_context, np.asarray(v_dot))
        A_B = np.array([A_all[i].get_coeffs() for i in self._indices]).reshape(self._n, 2, 3)
        A_B = A_B @ R_WB  # rows [α_B, a_B]
        rows = work.body_rows
        work.d1[:, :3] = A_B[:, 1] + _cross(A_B[:, 0], self._S.p_BC) - _cross(rows[:, 0],
                                                                               rows[:, 1])
        work.d1[:, 3:] = A_B[:, 0]
        work.body_wrenches(self._estimator_weights_T[bool(fold_in)])
        if return_rotations:
            return work.world_wrenches(R_WB), R_WB
        return work.world_wrenches(R_WB)


# Propeller frame P per body axis k: z_P = e_k, (x_P, y_P) = (e_{k+1}, e_{k+2}).
_R_BP = [RotationMatrix(np.eye(3)[:, [(k + 1) % 3, (k + 2) % 3, k]]) for k in range(3)]


class HydrodynamicForces(Diagram):
    """Fossen/Morison hydrodynamics of every hydro body as applied spatial forces.

    Built from the ``HydrodynamicModel`` that ``add_hydrodynamics`` returned (which also
    added the welded ``<body>_added_mass`` bodies; see the module docstring). A diagram
    of the force law (``HydrodynamicWrenches``, Python, at the plant's time step) and a
    C++ ``Propeller`` that applies its body-frame components as six spatial forces per
    body at C (three along and three about the body axes; Propeller pushes along and
    turns about +z of a frame P, so P is a cyclic permutation of B), so no Python
    builds the force list each step.

    Input ports:
      body_poses                 plant's body_poses output (list of X_WB)
      body_spatial_velocities    plant's body_spatial_velocities output (list of V_WB)
    Output ports:
      spatial_forces             list of ExternallyAppliedSpatialForce, six per hydro
                                 body, at its centre of buoyancy (for the plant's
                                 applied_spatial_force input); they sum to the body's
                                 hydrodynamic wrench
      current_velocity_W (3,)    water current in world W [m/s]
      vehicle_hydro_wrench_V (6,) physical hydrodynamic wrench on the vehicle (added
                                 mass with the lagged ν̇, C_A, damping, buoyancy), about
                                 its CB, in V, SpatialForce order [N·m; N]
    """

    def __init__(self, plant: MultibodyPlant, model: HydrodynamicModel,
                 current: CurrentConfig | None = None, seed: int = 0,
                 time_step: float | None = None):
        super().__init__()
        builder = DiagramBuilder()
        law = builder.AddNamedSystem(
            "force_law", HydrodynamicWrenches(plant, model, current, seed, time_step))
        self._law = law
        self._plant = plant
        self._model = model
        self._S = law._S
        info = []
        for body_index, p_BC in zip(self._S.body_indices, self._S.p_BC):
            for moment_ratio, thrust_ratio in ((1.0, 0.0), (0.0, 1.0)):
                for axis in range(3):
                    info.append(PropellerInfo(body_index, RigidTransform(_R_BP[axis], p_BC),
                                              thrust_ratio=thrust_ratio,
                                              moment_ratio=moment_ratio))
        propeller = builder.AddNamedSystem("apply_wrenches", Propeller(info))
        builder.Connect(law.GetOutputPort("wrench_components"),
                        propeller.get_command_input_port())
        builder.ExportInput(law.GetInputPort("body_poses"), "body_poses")
        builder.ConnectInput("body_poses", propeller.get_body_poses_input_port())
        builder.ExportInput(law.GetInputPort("body_spatial_velocities"),
                            "body_spatial_velocities")
        builder.ExportOutput(propeller.get_spatial_forces_output_port(), "spatial_forces")
        builder.ExportOutput(law.GetOutputPort("current_velocity_W"), "current_velocity_W")
        builder.ExportOutput(law.GetOutputPort("vehicle_hydro_wrench_V"),
                             "vehicle_hydro_wrench_V")
        builder.BuildInto(self)

    @property
    def model(self) -> HydrodynamicModel:
        """The resolved parameters (vehicle first)."""
        return self._model

    @property
    def force_law(self) -> HydrodynamicWrenches:
        """The Python force-law system inside (its context holds the lag history)."""
        return self._law

    def CalcHydroWrenches(self, plant_context, v_dot: np.ndarray,
                          current_velocity_W: np.ndarray | None = None,
                          fold_in: bool = True, return_rotations: bool = False):
        """See ``HydrodynamicWrenches.CalcHydroWrenches``."""
        return self._law.CalcHydroWrenches(plant_context, v_dot, current_velocity_W, fold_in,
                                           return_rotations)

    def CalcHydroMultibodyForces(self, plant_context, v_dot: np.ndarray,
                                 current_velocity_W: np.ndarray | None = None,
                                 fold_in: bool = True) -> MultibodyForces:
        """The wrenches of ``CalcHydroWrenches`` as MultibodyForces (for CalcInverseDynamics)."""
        plant = self._plant
        forces = MultibodyForces(plant)
        F_W = self.CalcHydroWrenches(plant_context, v_dot, current_velocity_W, fold_in)
        for body_index, p_BC, F in zip(self._S.body_indices, self._S.p_BC, F_W):
            body = plant.get_body(body_index)
            p_BC_W = plant.EvalBodyPoseInWorld(plant_context, body).rotation() @ p_BC
            body.AddInForce(plant_context, p_BC_W, SpatialForce(F), plant.world_frame(), forces)
        return forces


def generalized_hydro_forces(hydro: HydrodynamicForces, plant_context, v_dot: np.ndarray,
                             current_velocity_W: np.ndarray | None = None,
                             fold_in: bool = True) -> np.ndarray:
    """Hydrodynamic generalized forces (nv,) for a plant state and acceleration v̇.

    Buoyancy + drag + added mass of every hydro body, by the same force law as
    ``HydrodynamicForces`` (true accelerations instead of the lag). With fold_in=True
    these are the applied forces that, together with the welded added-mass bodies
    already in the plant's mass matrix, make up the hydrodynamics: underwater inverse
    dynamics is ``plant.CalcInverseDynamics(ctx, v̇, hydro.CalcHydroMultibodyForces(ctx,
    v̇)) − plant.CalcGravityGeneralizedForces(ctx)`` (Drake's inverse dynamics leaves
    gravity out; the fold-in bodies' weight there is cancelled by these forces).
    """
    plant = hydro._plant
    forces = hydro.CalcHydroMultibodyForces(plant_context, v_dot, current_velocity_W, fold_in)
    return plant.CalcGeneralizedForces(plant_context, forces)
