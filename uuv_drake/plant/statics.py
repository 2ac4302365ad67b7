"""Static properties of the vehicle + arm that controllers are built from: the vehicle's
effective inertia per DOF, the restoring (weight + buoyancy) wrench, and the arm's net
weight on its joints under water.
"""

from __future__ import annotations

import numpy as np

from uuv_drake.plant.scene import Scene


def effective_vehicle_inertia_V(scene: Scene, context=None, hydro_model=None) -> np.ndarray:
    """Per-DOF inertia of the vehicle + arm + tool about the CB in V, added mass included:
    [Ixx Iyy Izz [kg m²], mx my mz [kg]] (Drake order), at the default configuration.
    ``context``: a plant context whose inertial parameters to use (default: the plant's);
    ``hydro_model``: the added mass to use (default: the scene's)."""
    plant = scene.plant
    context = plant.CreateDefaultContext() if context is None else context
    bodies = []
    for instance in (scene.vehicle, scene.arm, scene.tool):
        if instance is not None:
            bodies += list(plant.GetBodyIndices(instance))
    M = plant.CalcSpatialInertia(context, scene.hull.body_frame(), bodies).CopyToFullMatrix6()
    diagonal = np.diag(M).copy()  # includes the fold-in added-mass bodies
    vehicle = (scene.hydro_model if hydro_model is None else hydro_model).bodies[0]
    residual_fossen = np.diag(vehicle.added_mass) - np.concatenate(
        [np.full(3, vehicle.fold_mass_kg), np.diag(vehicle.fold_inertia_kgm2)])
    diagonal += np.concatenate([residual_fossen[3:], residual_fossen[:3]])
    return diagonal


def restoring_wrench_V(scene: Scene, hydro, X_WV=None, with_arm: bool = True,
                       context=None, current_velocity_W=None) -> np.ndarray:
    """Net weight + buoyancy wrench on the whole vehicle + arm (Drake order [m; f], about
    the CB, in V) with the vehicle at ``X_WV`` (default: its station pose), the arm at
    its initial configuration, at rest in still water. ``with_arm=False``: the hull's
    own share only (when the arm's wrench is fed forward separately, it carries the
    arm's weight and buoyancy).

    Gravity acts on every body of the vehicle, arm and tool (the fold-in added-mass bodies
    included); the hydrodynamics module supplies buoyancy and cancels the fold-in weight.
    ``hydro``: anything with the force law's ``CalcHydroWrenches`` and ``model`` (the
    scene's, or a controller's believed one); ``context``: a plant context whose inertial
    parameters to use (default: the plant's; it is changed). ``current_velocity_W``: the
    water's velocity [m/s] (default still water): its drag on the bodies at rest is added.
    """
    plant = scene.plant
    context = plant.CreateDefaultContext() if context is None else context
    if X_WV is not None:
        plant.SetFreeBodyPose(context, scene.hull, X_WV)
    plant.SetVelocities(context, np.zeros(plant.num_velocities()))
    X_WV = plant.EvalBodyPoseInWorld(context, scene.hull)
    p_WV, R_VW = X_WV.translation(), X_WV.rotation().inverse().matrix()
    moment_W, force_W = np.zeros(3), np.zeros(3)
    g_W = plant.gravity_field().gravity_vector()
    instances = {scene.vehicle}
    if with_arm:
        instances |= {scene.arm} | ({scene.tool} if scene.tool is not None else set())
    for instance in instances:
        for index in plant.GetBodyIndices(instance):
            body = plant.get_body(index)
            p_WBcm = (plant.EvalBodyPoseInWorld(context, body)
                      @ body.CalcCenterOfMassInBodyFrame(context))
            f = body.get_mass(context) * g_W
            force_W += f
            moment_W += np.cross(p_WBcm - p_WV, f)
    current = np.zeros(3) if current_velocity_W is None else np.asarray(current_velocity_W)
    wrenches = hydro.CalcHydroWrenches(context, np.zeros(plant.num_velocities()),
                                       current_velocity_W=current)
    for params, F in zip(hydro.model.bodies, wrenches):
        body = plant.GetBodyByName(params.body_name)
        if body.model_instance() not in instances:
            continue
        p_WC = plant.EvalBodyPoseInWorld(context, body) @ params.p_BC_m
        force_W += F[3:]
        moment_W += F[:3] + np.cross(p_WC - p_WV, F[3:])
    return np.concatenate([R_VW @ moment_W, R_VW @ force_W])


def make_net_weight_gravity(arm_model, hydro_model, gravity_W: np.ndarray,
                            set_parameters=None):
    """τ_g(q, R_WV): weight minus buoyancy of the arm + tool on the joints (Drake's sign),
    from the hydrodynamics module's volumes and centres of buoyancy, for the arm
    controller's feed-forward. The net mass of each link (m − ρV) sits at its net centre
    (m·r_g − ρV·r_b)/(m − ρV), set as parameters of a private context.
    ``set_parameters(plant, context)``: writes the inertial parameters to start from
    (a controller's believed ones) into that context first."""
    from pydrake.multibody.tree import JacobianWrtVariable

    plant = arm_model.plant
    context = plant.CreateDefaultContext()
    if set_parameters is not None:
        set_parameters(plant, context)
    rho = hydro_model.water_density_kgpm3
    for params in hydro_model.bodies[1:]:
        if not plant.HasBodyNamed(params.body_name):
            continue
        body = plant.GetBodyByName(params.body_name)
        m, b = body.get_mass(context), rho * params.volume_m3
        if m - b <= 1e-6:
            continue  # a neutrally or positively buoyant link: left at its weight
        com = body.CalcCenterOfMassInBodyFrame(context)
        body.SetMass(context, m - b)
        body.SetCenterOfMassInBodyFrame(context, (m * com - b * params.p_BC_m) / (m - b))
    net_mass = plant.CalcTotalMass(context, arm_model.model_instances)
    world = plant.world_frame()
    g_W = np.asarray(gravity_W, dtype=float)

    def generalized_gravity(q: np.ndarray, R_WV: np.ndarray) -> np.ndarray:
        plant.SetPositions(context, q)
        J_cm = plant.CalcJacobianCenterOfMassTranslationalVelocity(
            context, arm_model.model_instances, JacobianWrtVariable.kV, world, world)
        return net_mass * (J_cm.T @ (np.asarray(R_WV).reshape(3, 3).T @ g_W))

    return generalized_gravity
