"""Hydrodynamic coefficients of a body from its collision geometry (arm links, tool).

Volume by Drake's ``CalcVolume``, C at the volume-weighted centroid, added mass of the
ellipsoid with the same principal second moments (Lamb's ideal-flow coefficients, scaled
to the shape's volume: ρV for a slender cylinder in cross flow, ρV/2 for a sphere, ≈ 0
along a slender axis), Morison quadratic drag ½ρC_dA with A the projected area of each
primitive, and a strip-theory rotational drag.
"""

import math
import typing

import numpy as np
from pydrake.geometry import (
    Box,
    Capsule,
    Cylinder,
    Ellipsoid,
    SceneGraph,
    Sphere,
)
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import CalcSpatialInertia

from uuv_drake.plant.hydro_config import HydroBodyParameters
from uuv_drake.plant.hydro_law import skew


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
        H[:3, 3:] = -skew(r)  # v_shape = v_C + ω × r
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

