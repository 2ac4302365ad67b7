"""Resolve every hydro body's parameters and add the welded added-mass bodies (plant surgery).

``add_hydrodynamics`` (before ``Finalize``) resolves the vehicle's parameters from
``HydrodynamicsConfig``, the arm links' and the tool's from their collision geometry
(:mod:`uuv_drake.plant.hydro_coefficients`) with the per-body overrides, auto-trims the
vehicle volume when ``vehicle_volume_m3`` is null (or ≤ 0) so that the whole system
(vehicle + every hydro body) has buoyancy (1 + net_buoyancy_fraction) times its weight,
and welds to every body with added mass a body ``<body>_added_mass`` at C carrying the
fold-in spatial inertia M_fold = [m_f·1, 0; 0, I_f] (Fossen order) with M_fold − M_A ⪰ 0:
m_f = λ_max(A₁₁) + ‖A₁₂‖₂, I_f = A₂₂ + ‖A₁₂‖₂·1, plus c·1 with c = max(0, λ₃ − λ₁ − λ₂)
so that I_f satisfies the triangle inequality (a physically valid inertia). Why, and how
the residual M_A − M_fold is applied: :mod:`uuv_drake.plant.hydrodynamics`.
"""

import numpy as np
from pydrake.geometry import SceneGraph
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import BodyIndex, RotationalInertia, SpatialInertia

from uuv_drake.errors import ScenarioError
from uuv_drake.plant.hydro_coefficients import body_hydro_parameters_from_geometry
from uuv_drake.plant.hydro_config import (
    BodyHydroConfig,
    HydroBodyParameters,
    HydrodynamicModel,
    HydrodynamicsConfig,
    config_vector,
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
        params.p_BC_m = config_vector(override.center_of_buoyancy_B_m, 3, "center_of_buoyancy_B_m")
    if override.added_mass_diagonal:
        params.added_mass = np.diag(config_vector(override.added_mass_diagonal, 6,
                                                  "added_mass_diagonal"))
    if override.linear_damping_diagonal:
        params.linear_damping = config_vector(override.linear_damping_diagonal, 6,
                                              "linear_damping_diagonal")
    if override.quadratic_damping_diagonal:
        params.quadratic_damping = config_vector(override.quadratic_damping_diagonal, 6,
                                                 "quadratic_damping_diagonal")


def add_hydrodynamics(
    plant: MultibodyPlant, scene_graph: SceneGraph, hull, config: HydrodynamicsConfig,
    added_mass_extrapolation: float = 1.0,
) -> HydrodynamicModel:
    """Resolve all hydro parameters and add the welded added-mass bodies (before Finalize).

    ``added_mass_extrapolation``: β ∈ [0, 1] of the residual added-mass acceleration
    estimate a₁ + β(a₁ − a₂) (a₁, a₂ the last two steps' accelerations). 0: plain lag,
    monotone convergence but an O(h) anti-damping; 1 (the default): linear
    extrapolation, O(h²) [-].

    ``hull`` is the vehicle's body (it gets the vehicle's Fossen parameters). Call after
    every model is parsed and before ``plant.Finalize()``; pass the result to
    ``HydrodynamicForces``. Raises ScenarioError for unknown names or a vehicle that
    cannot be trimmed (links alone more buoyant than the target).
    """
    if plant.is_finalized():
        raise ScenarioError("add_hydrodynamics must be called before plant.Finalize()")
    rho = config.water_density_kgpm3
    vehicle_instance = hull.model_instance()
    if config.vehicle_added_mass_matrix:
        M_A = config_vector(config.vehicle_added_mass_matrix, 36, "vehicle_added_mass_matrix")
        M_A = M_A.reshape(6, 6)
        if not np.allclose(M_A, M_A.T, atol=1e-9 * max(1.0, np.abs(M_A).max())):
            raise ScenarioError("hydrodynamics: vehicle_added_mass_matrix must be symmetric")
    else:
        M_A = np.diag(config_vector(config.vehicle_added_mass_diagonal, 6,
                                    "vehicle_added_mass_diagonal"))
    if np.linalg.eigvalsh(M_A).min() < -1e-9 * max(1.0, np.abs(M_A).max()):
        raise ScenarioError("hydrodynamics: the vehicle added mass must be positive semidefinite")
    vehicle = HydroBodyParameters(
        body_name=hull.name(),
        model_name=plant.GetModelInstanceName(vehicle_instance),
        volume_m3=float(config.vehicle_volume_m3 or 0.0),
        p_BC_m=config_vector(config.vehicle_center_of_buoyancy_V_m, 3,
                             "vehicle_center_of_buoyancy_V_m"),
        added_mass=M_A,
        linear_damping=config_vector(config.vehicle_linear_damping_diagonal, 6,
                                     "vehicle_linear_damping_diagonal"),
        quadratic_damping=config_vector(config.vehicle_quadratic_damping_diagonal, 6,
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
    if not 0.0 <= added_mass_extrapolation <= 1.0:
        raise ValueError("added_mass_extrapolation must lie in [0, 1]")
    return HydrodynamicModel(water_density_kgpm3=rho, bodies=bodies,
                             added_mass_extrapolation=float(added_mass_extrapolation))

