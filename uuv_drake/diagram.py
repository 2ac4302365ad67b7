"""``make_diagram(scenario)``: the one builder of the whole system diagram.

Each stage is added by one block below (``# Add the X.``); which stages are in
the loop is the scenario's ``stages`` list. Every subsystem is named; the
loggers are named ``log_<signal>`` so that ``run.py`` and notebooks can find
them with ``diagram.GetSubsystemByName``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pydrake.geometry import Meshcat, MeshcatVisualizer, MeshcatVisualizerParams, Role
from pydrake.multibody.plant import ExternallyAppliedSpatialForceMultiplexer
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from uuv_drake.plant.scene import ARM_JOINTS, Scene, add_scene

KNOWN_STAGES = ("stabiliser", "camera", "identifier", "trajectory", "arm_control",
                "disturbance")


def make_diagram(
    scenario, meshcat: Meshcat | None = None, mesh_dir: Path | None = None
) -> Diagram:
    """Build the diagram of ``scenario``; with ``meshcat`` it also draws to it."""
    from uuv_drake.errors import ScenarioError
    from uuv_drake.plant.hydrodynamics import HydrodynamicForces
    from uuv_drake.plant.thrusters import Thrusters, thruster_allocation_matrix

    unknown = [s for s in scenario.stages if s not in KNOWN_STAGES]
    if unknown:
        raise ScenarioError(
            f"unknown stage '{unknown[0]}' in stages; known: {', '.join(KNOWN_STAGES)}"
        )
    builder = DiagramBuilder()

    # Add the scene: vehicle, arm, tool, objects, seabed.
    scene = add_scene(builder, scenario, mesh_dir)
    plant = scene.plant
    time_step = plant.time_step()

    # Add the hydrodynamic forces on the vehicle and the arm links.
    hydro = builder.AddSystem(
        HydrodynamicForces(plant, scene.hydro_model, scenario.current, seed=scenario.seed)
    )
    hydro.set_name("hydrodynamics")
    _connect_plant_kinematics(builder, plant, hydro)

    # Add the thrusters.
    thruster_frames = scenario.thrusters.frame_names
    thrusters = builder.AddSystem(Thrusters(plant, scenario.thrusters))
    thrusters.set_name("thrusters")
    _connect_plant_kinematics(builder, plant, thrusters)
    applied_forces = [hydro.GetOutputPort("spatial_forces"),
                      thrusters.GetOutputPort("spatial_forces")]

    # Add the known disturbance at the arm mount (hover_disturbed).
    disturbance = None
    if "disturbance" in scenario.stages:
        from uuv_drake.plant.disturbance import ArmMountDisturbance

        disturbance = builder.AddSystem(
            ArmMountDisturbance(plant, scene.vehicle, scenario.disturbance))
        disturbance.set_name("disturbance")
        _connect_plant_kinematics(builder, plant, disturbance)
        applied_forces.append(disturbance.GetOutputPort("spatial_forces"))
        log = LogVectorOutput(disturbance.GetOutputPort("wrench_on_vehicle_C"), builder,
                              scenario.output.log_period_s)
        log.set_name("log_disturbance_wrench_C")

    force_mux = builder.AddSystem(ExternallyAppliedSpatialForceMultiplexer(len(applied_forces)))
    force_mux.set_name("applied_force_mux")
    for i, port in enumerate(applied_forces):
        builder.Connect(port, force_mux.get_input_port(i))
    builder.Connect(force_mux.get_output_port(), plant.get_applied_spatial_force_input_port())

    # Add the vehicle's navigation and stabiliser, or a constant trim.
    navigation = stabiliser = None
    if "stabiliser" in scenario.stages:
        navigation, stabiliser = _add_stabiliser(builder, scene, scenario, hydro, thrusters)
        if disturbance is not None and scenario.stabiliser.feedforward:
            builder.Connect(disturbance.GetOutputPort("wrench_on_vehicle_C"),
                            stabiliser.GetInputPort("wrench_arm_on_vehicle_C"))
    else:
        from uuv_drake.plant.thrusters import rotor_speed_for_thrust

        B = thruster_allocation_matrix(plant, scene.vehicle, thruster_frames)
        trim_wrench = -restoring_wrench_V(scene, hydro)
        thrust = np.linalg.pinv(B) @ trim_wrench
        trim = builder.AddSystem(
            ConstantVectorSource(rotor_speed_for_thrust(thrust, scenario.thrusters))
        )
        trim.set_name("thrust_trim")
        builder.Connect(trim.get_output_port(), thrusters.GetInputPort("rotor_speed_commands"))

    # Add the arm's drive: hold still with the plant's joint PD (no arm controller yet).
    if "arm_control" not in scenario.stages:
        q_hold = np.asarray(scenario.arm.initial_q_rad, dtype=float)
        hold = builder.AddSystem(ConstantVectorSource(np.concatenate([q_hold, np.zeros(6)])))
        hold.set_name("arm_hold")
        builder.Connect(hold.get_output_port(), plant.get_desired_state_input_port(scene.arm))
        zero = builder.AddSystem(ConstantVectorSource(np.zeros(len(ARM_JOINTS))))
        zero.set_name("arm_feedforward_zero")
        builder.Connect(zero.get_output_port(), plant.get_actuation_input_port(scene.arm))

    # Add the loggers.
    log_period = scenario.output.log_period_s
    log = LogVectorOutput(plant.get_state_output_port(), builder, log_period)
    log.set_name("log_plant_state")
    log = LogVectorOutput(thrusters.GetOutputPort("thrust_N"), builder, log_period)
    log.set_name("log_thrust_N")
    log = LogVectorOutput(hydro.GetOutputPort("current_velocity_W"), builder, log_period)
    log.set_name("log_current_W")

    # Add the visualiser.
    if meshcat is not None:
        params = MeshcatVisualizerParams(role=Role.kIllustration,
                                         publish_period=scenario.output.publish_period_s)
        visualizer = MeshcatVisualizer.AddToBuilder(builder, scene.scene_graph, meshcat, params)
        visualizer.set_name("meshcat_visualizer")

    diagram = builder.Build()
    diagram.set_name(f"uuv_drake_{scenario.name}")
    diagram.scene = scene  # handles for run.py / notebooks (plant, instances, mesh dir)
    return diagram


def effective_vehicle_inertia_V(scene: Scene) -> np.ndarray:
    """Per-DOF inertia of the vehicle + arm + tool about the CB in V, added mass included:
    [Ixx Iyy Izz [kg m²], mx my mz [kg]] (Drake order), at the default configuration."""
    plant = scene.plant
    context = plant.CreateDefaultContext()
    bodies = []
    for instance in (scene.vehicle, scene.arm, scene.tool):
        if instance is not None:
            bodies += list(plant.GetBodyIndices(instance))
    M = plant.CalcSpatialInertia(context, scene.hull.body_frame(), bodies).CopyToFullMatrix6()
    diagonal = np.diag(M).copy()  # includes the fold-in added-mass bodies
    vehicle = scene.hydro_model.bodies[0]
    residual_fossen = np.diag(vehicle.added_mass) - np.concatenate(
        [np.full(3, vehicle.fold_mass_kg), np.diag(vehicle.fold_inertia_kgm2)])
    diagonal += np.concatenate([residual_fossen[3:], residual_fossen[:3]])
    return diagonal


def _add_stabiliser(builder: DiagramBuilder, scene: Scene, scenario, hydro, thrusters):
    """Navigation (delayed, noisy pose) + VehicleStabiliser (pose PID, feed-forward,
    saturation-aware allocation) driving the thrusters."""
    from uuv_drake.control.allocation import (
        ThrustAllocator,
        allocation_matrix_from_plant,
        thrust_limits_N,
    )
    from uuv_drake.control.navigation import Navigation
    from uuv_drake.control.stabiliser import VehicleStabiliser
    from uuv_drake.plant.thrusters import rotor_speed_for_thrust

    plant = scene.plant
    config = scenario.stabiliser
    navigation = builder.AddSystem(Navigation(plant, scene.hull, scenario.vehicle.X_WV_station(),
                                              scenario.navigation, seed=scenario.seed))
    navigation.set_name("navigation")
    _connect_plant_kinematics(builder, plant, navigation)
    frames = scenario.thrusters.frame_names
    B = allocation_matrix_from_plant(plant, scene.vehicle, frames, config.geometry)
    allocator = ThrustAllocator(B, *thrust_limits_N(scenario.thrusters, len(frames)),
                                config.allocation)
    stabiliser = builder.AddSystem(VehicleStabiliser(
        config, allocator, effective_vehicle_inertia_V(scene),
        trim_wrench_V=-restoring_wrench_V(scene, hydro),
        rotor_speed_for_thrust=lambda T: rotor_speed_for_thrust(T, scenario.thrusters)))
    stabiliser.set_name("stabiliser")
    builder.Connect(navigation.GetOutputPort("pose_error_V"),
                    stabiliser.GetInputPort("pose_error_V"))
    builder.Connect(navigation.GetOutputPort("V_V_measured"),
                    stabiliser.GetInputPort("V_V_measured"))
    builder.Connect(stabiliser.GetOutputPort("thrust_commands"),
                    thrusters.GetInputPort("rotor_speed_commands"))
    log = LogVectorOutput(stabiliser.GetOutputPort("wrench_command_V"), builder,
                          scenario.output.log_period_s)
    log.set_name("log_wrench_command_V")
    return navigation, stabiliser


def _connect_plant_kinematics(builder: DiagramBuilder, plant, system) -> None:
    """Connect whichever of the plant's kinematic outputs ``system`` declares as inputs."""
    for name in ("body_poses", "body_spatial_velocities", "body_spatial_accelerations"):
        if system.HasInputPort(name):
            builder.Connect(plant.GetOutputPort(name), system.GetInputPort(name))
    if system.HasInputPort("plant_state"):
        builder.Connect(plant.get_state_output_port(), system.GetInputPort("plant_state"))


def restoring_wrench_V(scene: Scene, hydro, plant_context=None) -> np.ndarray:
    """Net weight + buoyancy wrench on the whole vehicle + arm (Drake order [m; f], about
    the CB, in V) at the plant's default (or the given) configuration, zero velocity.

    Gravity acts on every body of the vehicle, arm and tool (the fold-in added-mass bodies
    included); the hydrodynamics system supplies buoyancy and cancels the fold-in weight.
    """
    from pydrake.common.value import AbstractValue

    plant = scene.plant
    if plant_context is None:
        plant_context = plant.CreateDefaultContext()
    else:
        plant_context = plant_context.Clone()
    plant.SetVelocities(plant_context, np.zeros(plant.num_velocities()))
    hydro_context = hydro.CreateDefaultContext()
    hydro.GetInputPort("body_poses").FixValue(
        hydro_context, AbstractValue.Make(plant.get_body_poses_output_port().Eval(plant_context)))
    hydro.GetInputPort("body_spatial_velocities").FixValue(
        hydro_context, AbstractValue.Make(
            plant.get_body_spatial_velocities_output_port().Eval(plant_context)))
    X_WV = plant.EvalBodyPoseInWorld(plant_context, scene.hull)
    p_WV, R_VW = X_WV.translation(), X_WV.rotation().inverse().matrix()
    moment_W, force_W = np.zeros(3), np.zeros(3)
    g_W = plant.gravity_field().gravity_vector()
    instances = {scene.vehicle, scene.arm} | ({scene.tool} if scene.tool is not None else set())
    for instance in instances:
        for index in plant.GetBodyIndices(instance):
            body = plant.get_body(index)
            X_WB = plant.EvalBodyPoseInWorld(plant_context, body)
            p_WBcm = X_WB @ body.default_com()
            f = body.default_mass() * g_W
            force_W += f
            moment_W += np.cross(p_WBcm - p_WV, f)
    for F in hydro.GetOutputPort("spatial_forces").Eval(hydro_context):
        body = plant.get_body(F.body_index)
        p_WQ = plant.EvalBodyPoseInWorld(plant_context, body) @ F.p_BoBq_B
        force_W += F.F_Bq_W.translational()
        moment_W += F.F_Bq_W.rotational() + np.cross(p_WQ - p_WV, F.F_Bq_W.translational())
    return np.concatenate([R_VW @ moment_W, R_VW @ force_W])
