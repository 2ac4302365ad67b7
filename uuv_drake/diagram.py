"""``make_diagram(scenario)``: the one builder of the whole system diagram.

Each stage is added by one block below (``# Add the X.``); which stages are in the
loop is the scenario's ``stages`` list. The result is a :class:`UuvDiagram`: a Drake
``Diagram`` that carries typed handles to its parts (``diagram.scene``: the plant and
its model instances; ``diagram.systems``: one handle per stage, None where a stage is
left out, and the ``log_<signal>`` loggers by signal name). Every subsystem is named
too, for Graphviz and for notebooks.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
from pydrake.geometry import Meshcat, MeshcatVisualizer, MeshcatVisualizerParams, Role
from pydrake.multibody.plant import ExternallyAppliedSpatialForceMultiplexer
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput, VectorLogSink

from uuv_drake.control.controller_model import Belief
from uuv_drake.plant.scene import ARM_JOINTS, Scene, add_scene
from uuv_drake.plant.statics import (
    effective_vehicle_inertia_V,
    make_net_weight_gravity,
    restoring_wrench_V,
)
from uuv_drake.scenarios import KNOWN_STAGES


@dataclasses.dataclass
class Systems:
    """Typed handles to the diagram's systems; None where the scenario leaves a stage out."""

    hydrodynamics: Diagram
    thrusters: LeafSystem
    disturbance: LeafSystem | None = None
    navigation: LeafSystem | None = None
    navigation_filter: LeafSystem | None = None
    stabiliser: LeafSystem | None = None
    camera: object | None = None
    identifier: LeafSystem | None = None
    path_planner: LeafSystem | None = None
    trajectory: LeafSystem | None = None
    joint_drives: LeafSystem | None = None
    torque_observer: LeafSystem | None = None
    force_estimator: LeafSystem | None = None
    force_pid: LeafSystem | None = None
    arm_controller: LeafSystem | None = None
    tool_contact_truth: LeafSystem | None = None
    arm_base_wrench_truth: LeafSystem | None = None
    safety_monitor: LeafSystem | None = None
    logs: dict[str, VectorLogSink] = dataclasses.field(default_factory=dict)
    """The ``log_<signal>`` loggers by signal name."""


@dataclasses.dataclass
class VehicleControl:
    """What :func:`add_vehicle_control` added, and the source of the arm's vehicle pose."""

    navigation: LeafSystem
    navigation_filter: LeafSystem | None
    stabiliser: LeafSystem
    pose_for_arm: LeafSystem
    """The system whose p_WV_measured / R_WV_measured the arm controller reads."""
    station_move: LeafSystem
    """The stabiliser's pose error from the moving station (its ``station_offset_W``)."""


@dataclasses.dataclass
class ArmControl:
    """What :func:`add_arm_control` added."""

    path_planner: LeafSystem
    trajectory: LeafSystem
    joint_drives: LeafSystem
    torque_observer: LeafSystem
    force_estimator: LeafSystem
    force_pid: LeafSystem
    arm_controller: LeafSystem
    tool_contact_truth: LeafSystem
    arm_base_wrench_truth: LeafSystem


class UuvDiagram(Diagram):
    """The whole system of one scenario: a Drake Diagram with typed handles to its parts.

    Attributes:
      scene: the plant, scene graph, model instances and object configs (plant/scene.py).
      systems: :class:`Systems`, one handle per stage.
    """

    def __init__(self, builder: DiagramBuilder, name: str, scene: Scene, systems: Systems):
        Diagram.__init__(self)
        builder.BuildInto(self)
        self.set_name(name)
        self.scene = scene
        self.systems = systems


def make_diagram(
    scenario, meshcat: Meshcat | None = None, mesh_dir: Path | None = None
) -> UuvDiagram:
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
    scene = add_scene(builder, scenario, mesh_dir, arm_drives=(
        scenario.drives if "arm_control" in scenario.stages else None))
    plant = scene.plant

    # Add the hydrodynamic forces on the vehicle and the arm links.
    hydro = builder.AddSystem(
        HydrodynamicForces(plant, scene.hydro_model, scenario.current, seed=scenario.seed)
    )
    hydro.set_name("hydrodynamics")
    _connect_plant_kinematics(builder, plant, hydro)

    # Add the thrusters.
    thruster_frames = scenario.thrusters.frame_names
    thrusters = builder.AddSystem(Thrusters(plant, scene.hull, scenario.thrusters))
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

    systems = Systems(hydrodynamics=hydro, thrusters=thrusters, disturbance=disturbance)
    belief = Belief.of(scene, scenario)

    # Add the vehicle's navigation and stabiliser, or a constant trim.
    vehicle_control = None
    if "stabiliser" in scenario.stages:
        vehicle_control = add_vehicle_control(builder, scene, scenario, belief, thrusters)
        systems.navigation = vehicle_control.navigation
        systems.navigation_filter = vehicle_control.navigation_filter
        systems.stabiliser = stabiliser = vehicle_control.stabiliser
        if disturbance is not None and scenario.stabiliser.feedforward:
            builder.Connect(disturbance.GetOutputPort("wrench_on_vehicle_C"),
                            stabiliser.GetInputPort("wrench_arm_on_vehicle_C"))
    else:
        from uuv_drake.plant.thrusters import rotor_speed_for_thrust

        B = thruster_allocation_matrix(plant, scene.vehicle, thruster_frames)
        trim_wrench = -restoring_wrench_V(scene, belief.hydro, scenario.vehicle.X_WV_station(),
                                          context=belief.plant_context())
        thrust = np.linalg.pinv(B) @ trim_wrench
        trim = builder.AddSystem(ConstantVectorSource(
            rotor_speed_for_thrust(thrust / belief.thruster_gains, scenario.thrusters)))
        trim.set_name("thrust_trim")
        builder.Connect(trim.get_output_port(), thrusters.GetInputPort("rotor_speed_commands"))

    # Add perception, path planning and the arm's position-force control.
    perception = {}
    if "camera" in scenario.stages or "identifier" in scenario.stages:
        from uuv_drake.perception.stages import add_identification_stages

        perception = add_identification_stages(builder, scene, scenario)
        systems.camera = perception.get("camera")
        systems.identifier = perception.get("identifier")
    if "arm_control" in scenario.stages:
        arm_control = add_arm_control(builder, scene, scenario, belief, vehicle_control,
                                      perception)
        for field in dataclasses.fields(arm_control):
            setattr(systems, field.name, getattr(arm_control, field.name))
        systems.safety_monitor = add_safety_monitor(builder, scenario, systems)
    else:
        # The arm is held still by the plant's joint PD.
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

    systems.logs = {system.get_name()[len("log_"):]: system for system in builder.GetSystems()
                    if system.get_name().startswith("log_")}
    diagram = UuvDiagram(builder, f"uuv_drake_{scenario.name}", scene, systems)
    diagram.controller_model = belief.model
    return diagram


def add_vehicle_control(builder: DiagramBuilder, scene: Scene, scenario, belief: Belief,
                        thrusters) -> VehicleControl:
    """Navigation (delayed, noisy pose), optionally its NavigationFilter, and the
    VehicleStabiliser (pose PID, feed-forward, saturation-aware allocation) driving the
    thrusters; its inertia, trim and thrust curve are what ``belief`` holds."""
    from uuv_drake.control.allocation import (
        ThrustAllocator,
        allocation_matrix_from_plant,
        thrust_limits_N,
    )
    from uuv_drake.control.navigation import Navigation, StationMove
    from uuv_drake.control.stabiliser import VehicleStabiliser
    from uuv_drake.plant.thrusters import rotor_speed_for_thrust, thrust_from_rotor_speed

    plant = scene.plant
    config = scenario.stabiliser
    navigation = builder.AddSystem(Navigation(plant, scene.hull, scenario.vehicle.X_WV_station(),
                                              scenario.navigation, seed=scenario.seed))
    navigation.set_name("navigation")
    _connect_plant_kinematics(builder, plant, navigation)
    # The vehicle's own estimate of its pose now (optional): a delay-compensating Kalman
    # filter on the navigation samples, for the stabiliser and/or the arm's correction.
    filter_config = scenario.navigation_filter
    navigation_for = {"stabiliser": navigation, "arm_controller": navigation}
    nav_filter = None
    if filter_config.enabled:
        from uuv_drake.control.navigation_filter import InertialNavigationFilter, NavigationFilter

        if filter_config.imu:
            vehicle_state = plant.get_state_output_port(scene.vehicle)
            nav_filter = builder.AddSystem(InertialNavigationFilter(
                scenario.vehicle.X_WV_station(), scenario.navigation, filter_config,
                seed=scenario.seed, vehicle_state_size=vehicle_state.size()))
            builder.Connect(vehicle_state, nav_filter.GetInputPort("vehicle_state"))
            builder.Connect(plant.get_generalized_acceleration_output_port(scene.vehicle),
                            nav_filter.GetInputPort("vehicle_acceleration"))
        else:
            nav_filter = builder.AddSystem(NavigationFilter(
                scenario.vehicle.X_WV_station(), scenario.navigation, filter_config))
        nav_filter.set_name("navigation_filter")
        for name in ("p_WV_measured", "R_WV_measured", "V_V_measured"):
            builder.Connect(navigation.GetOutputPort(name), nav_filter.GetInputPort(name))
        if filter_config.feed_stabiliser:
            navigation_for["stabiliser"] = nav_filter
    frames = scenario.thrusters.frame_names
    B = allocation_matrix_from_plant(plant, scene.vehicle, frames)
    allocator = ThrustAllocator(B, *thrust_limits_N(scenario.thrusters, len(frames)),
                                config.allocation)
    # With the arm controlled and its wrench fed forward, that wrench carries the arm's
    # weight and buoyancy; the trim then covers the hull alone.
    arm_fed_forward = "arm_control" in scenario.stages and config.feedforward
    gains = belief.thruster_gains
    stabiliser = builder.AddSystem(VehicleStabiliser(
        config, allocator,
        effective_vehicle_inertia_V(scene, belief.plant_context(), belief.hydro.model),
        trim_wrench_V=-restoring_wrench_V(scene, belief.hydro, scenario.vehicle.X_WV_station(),
                                          with_arm=not arm_fed_forward,
                                          context=belief.plant_context()),
        rotor_speed_for_thrust=lambda T: rotor_speed_for_thrust(T / gains, scenario.thrusters),
        rotor_time_constant_s=scenario.thrusters.time_constant_s,
        thrust_for_rotor_speed=lambda n: gains * thrust_from_rotor_speed(n, scenario.thrusters)))
    stabiliser.set_name("stabiliser")
    station_move = builder.AddNamedSystem("station_move",
                                          StationMove(scenario.vehicle.X_WV_station()))
    builder.Connect(navigation_for["stabiliser"].GetOutputPort("pose_error_V"),
                    station_move.GetInputPort("pose_error_V"))
    builder.Connect(station_move.GetOutputPort("pose_error_V"),
                    stabiliser.GetInputPort("pose_error_V"))
    builder.Connect(navigation_for["stabiliser"].GetOutputPort("V_V_measured"),
                    station_move.GetInputPort("V_V_measured"))
    builder.Connect(station_move.GetOutputPort("V_V_measured"),
                    stabiliser.GetInputPort("V_V_measured"))
    builder.Connect(stabiliser.GetOutputPort("thrust_commands"),
                    thrusters.GetInputPort("rotor_speed_commands"))
    # The rotors' measured speeds (the drives report them) for its disturbance observer.
    builder.Connect(thrusters.GetOutputPort("rotor_speed"), stabiliser.GetInputPort("rotor_speed"))
    log = LogVectorOutput(stabiliser.GetOutputPort("wrench_command_V"), builder,
                          scenario.output.log_period_s)
    log.set_name("log_wrench_command_V")
    return VehicleControl(navigation=navigation, navigation_filter=nav_filter,
                          stabiliser=stabiliser, pose_for_arm=navigation_for["arm_controller"],
                          station_move=station_move)


_STAGE_OFFSET_s = 1e-4
"""One control cycle's stages run in order, as on the vehicle's computer: the torque
observer at the cycle's start, the force estimator this long after it, the force PID
after the estimator, the arm controller after the PID (each reads what the stage before
computed in the same cycle), all before the plant's next step."""


def add_arm_control(builder: DiagramBuilder, scene: Scene, scenario, belief: Belief,
                    vehicle_control: VehicleControl | None, perception: dict) -> ArmControl:
    """The paper's position-force control: path → force PID → double correction + IK +
    servo → drives → plant; torque observer → underwater inverse dynamics → force estimate
    and the arm's wrench on the vehicle (fed forward to the stabiliser); the ground truth
    the metrics are taken against. The observer, the estimator and the controller are
    built from ``belief``'s parameters."""
    from uuv_drake.control.arm_controller import ArmController
    from uuv_drake.control.force_estimator import ForceEstimator, link_hydrodynamics_from
    from uuv_drake.control.force_pid import ForcePid
    from uuv_drake.control.free_water_learning import FreeWaterLearning
    from uuv_drake.control.torque_observer import TorqueObserver
    from uuv_drake.errors import ScenarioError
    from uuv_drake.planning.phases import Phase
    from uuv_drake.planning.planner import PathPlanner
    from uuv_drake.planning.trajectory import ToolTrajectorySource
    from uuv_drake.plant.arm_model import make_arm_model, tool_contact_point_G
    from uuv_drake.plant.contact_truth import ArmBaseWrenchTruth, ToolContactTruth
    from uuv_drake.plant.drives import JointDrives

    if vehicle_control is None:
        raise ScenarioError("stage 'arm_control' needs the 'stabiliser' stage (navigation)")
    navigation = vehicle_control.pose_for_arm
    stabiliser = vehicle_control.stabiliser
    if "identifier" not in perception:
        raise ScenarioError("stage 'arm_control' needs the 'camera' and 'identifier' stages")
    plant = scene.plant
    log_period = scenario.output.log_period_s

    # The tool's start pose (held while the object is identified and the paths planned).
    context = plant.CreateDefaultContext()
    tool_frame = plant.GetFrameByName("tool_tip", scene.tool)
    X_WG_initial = plant.CalcRelativeTransform(context, plant.world_frame(), tool_frame)

    from uuv_drake.perception.identifier import SYMMETRY_OF_KIND

    target = scene.object_configs[scenario.identification.object_name]
    from uuv_drake.planning.reachability import reachability_check

    planner = builder.AddSystem(PathPlanner(
        scenario.paths, scenario.trajectory, period_s=scenario.trajectory.update_period_s * 10,
        reachability=(reachability_check(*_at_station(scene, scenario),
                                         scenario.arm.tool_tip_radius_m())
                      if scenario.planner.check_reachability else None),
        symmetry=SYMMETRY_OF_KIND.get(target.kind), config=scenario.planner,
        tip_radius_m=scenario.arm.tool_tip_radius_m()))
    planner.set_name("path_planner")
    identifier = perception["identifier"]
    for name in ("X_WO_identified", "accepted", "scanned_surface_W"):
        builder.Connect(identifier.GetOutputPort(name), planner.GetInputPort(name))
    if "X_WC" in perception:
        builder.Connect(perception["X_WC"], planner.GetInputPort("X_WC"))
    arm_model = make_arm_model(tool_model=scenario.arm.tool_model_path())
    from uuv_drake.planning.rehearsal import TransitPlanner
    from uuv_drake.planning.roll_plan import RollPlanner

    transit = TransitPlanner(arm_model, scenario.vehicle.X_WV_station(), scenario.arm_controller)
    q_initial = plant.GetPositions(context, scene.arm)
    trajectory = builder.AddSystem(ToolTrajectorySource(
        None, scenario.trajectory, X_WG_initial, transit_planner=transit, q_initial=q_initial,
        tip_radius_m=scenario.arm.tool_tip_radius_m(),
        friction_coefficient=scenario.force_pid.friction_coefficient_prior,
        roll_planner=RollPlanner(*_at_station(scene, scenario))))
    trajectory.set_name("trajectory")
    builder.Connect(planner.GetOutputPort("planned_paths"), trajectory.GetInputPort("planned_paths"))

    drives = builder.AddSystem(JointDrives(scenario.drives))
    drives.set_name("joint_drives")
    believed_drives = belief.model.drives(scenario.drives)
    observer = builder.AddSystem(TorqueObserver(scenario.observer, believed_drives,
                                                  seed=scenario.seed))
    observer.set_name("torque_observer")
    # The model torques get the observer's own lag (none for a shaft sensor).
    p_GP = tool_contact_point_G(scenario.arm.tool_model)
    cycle_s = scenario.arm_controller.period_s
    estimator = builder.AddSystem(ForceEstimator(
        plant, scenario.force_estimator,
        link_hydrodynamics_from(belief.hydro, plant, scenario.hydrodynamics.link_model_names),
        model_filter_bandwidth_radps=observer.lag_bandwidth_radps, p_GP_contact_m=p_GP,
        period_s=cycle_s, offset_s=_STAGE_OFFSET_s,
        set_parameters=lambda context: belief.model.set_believed_inertias(plant, context),
        learning=FreeWaterLearning(
            believed_drives.coulomb_friction_Nm, believed_drives.viscous_friction_Nms,
            believed_drives.coulomb_velocity_scale_radps,
            scenario.force_estimator.model_uncertainty_fraction,
            scenario.force_estimator.residual_noise_fraction),
        free_phases=(int(Phase.WAIT), int(Phase.TRANSIT), int(Phase.APPROACH))))
    estimator.set_name("force_estimator")
    force_pid = builder.AddSystem(ForcePid(scenario.force_pid, period_s=cycle_s,
                                           offset_s=2 * _STAGE_OFFSET_s))
    force_pid.set_name("force_pid")
    controller = builder.AddSystem(ArmController(
        scenario.arm_controller, scenario.vehicle.X_WV_station(),
        viscous_friction_Nms_per_rad=np.asarray(believed_drives.viscous_friction_Nms),
        coulomb_friction_Nm=np.asarray(believed_drives.coulomb_friction_Nm),
        reflected_inertia_kgm2=believed_drives.reflected_inertia_kgm2(),
        coulomb_velocity_scale_radps=believed_drives.coulomb_velocity_scale_radps,
        generalized_gravity=make_net_weight_gravity(
            arm_model, belief.hydro.model, plant.gravity_field().gravity_vector(),
            set_parameters=belief.model.set_believed_inertias),
        arm_model=arm_model,
        p_GP_contact_m=p_GP, offset_s=3 * _STAGE_OFFSET_s))
    controller.set_name("arm_controller")

    arm_state = plant.get_state_output_port(scene.arm)
    # Path → controller.
    builder.Connect(trajectory.GetOutputPort("X_WG_desired"), controller.GetInputPort("X_WG_desired"))
    builder.Connect(trajectory.GetOutputPort("V_WG_desired"), controller.GetInputPort("V_WG_desired"))
    builder.Connect(navigation.GetOutputPort("p_WV_measured"), controller.GetInputPort("p_WV_measured"))
    builder.Connect(navigation.GetOutputPort("R_WV_measured"), controller.GetInputPort("R_WV_measured"))
    if scenario.navigation_filter.enabled and scenario.navigation_filter.feed_arm_controller_axial:
        # The correction along the tool axis from the filter; across it from `navigation`.
        nav_filter = vehicle_control.navigation_filter
        for name in ("p_WV", "R_WV"):
            builder.Connect(nav_filter.GetOutputPort(f"{name}_measured"),
                            controller.GetInputPort(f"{name}_axial"))
    builder.Connect(arm_state, controller.GetInputPort("arm_state"))
    builder.Connect(trajectory.GetOutputPort("F_setpoint_W"), controller.GetInputPort("F_setpoint_W"))
    builder.Connect(trajectory.GetOutputPort("joint_move"), controller.GetInputPort("joint_move"))
    builder.Connect(trajectory.GetOutputPort("tool_roll_weight"),
                    controller.GetInputPort("tool_roll_weight"))
    for name in ("station_offset_W", "station_velocity_W"):
        builder.Connect(trajectory.GetOutputPort(name),
                        vehicle_control.station_move.GetInputPort(name))
    # Controller → drives → plant.
    builder.Connect(controller.GetOutputPort("motor_torque_command"),
                    drives.GetInputPort("motor_torque_command"))
    builder.Connect(arm_state, drives.GetInputPort("arm_state"))
    builder.Connect(plant.get_generalized_acceleration_output_port(scene.arm),
                    drives.GetInputPort("arm_acceleration"))
    builder.Connect(drives.GetOutputPort("joint_actuation"), plant.get_actuation_input_port(scene.arm))
    # Torque observer → force estimator.
    if scenario.observer.kind == "sensor":
        builder.Connect(drives.GetOutputPort("shaft_torque"), observer.GetInputPort("shaft_torque"))
    else:
        builder.Connect(controller.GetOutputPort("motor_torque_command"),
                        observer.GetInputPort("motor_torque_command"))
        builder.Connect(arm_state, observer.GetInputPort("arm_state"))
    builder.Connect(observer.GetOutputPort("tau_load_observed"),
                    estimator.GetInputPort("tau_load_observed"))
    builder.Connect(plant.get_state_output_port(), estimator.GetInputPort("state"))
    builder.Connect(controller.GetOutputPort("vdot_commanded"), estimator.GetInputPort("vdot_commanded"))
    # What differentiating the joint encoders gives (the discrete plant's last step).
    builder.Connect(plant.get_generalized_acceleration_output_port(scene.arm),
                    estimator.GetInputPort("vdot_measured"))
    source = scenario.force_estimator.vehicle_acceleration_source
    if source == "plant":
        builder.Connect(plant.get_generalized_acceleration_output_port(scene.vehicle),
                        estimator.GetInputPort("vehicle_acceleration"))
    elif source == "imu":
        if not (vehicle_control.navigation_filter is not None
                and scenario.navigation_filter.imu):
            raise ScenarioError("force_estimator.vehicle_acceleration_source 'imu' needs "
                                "navigation_filter.enabled and navigation_filter.imu")
        builder.Connect(vehicle_control.navigation_filter.GetOutputPort(
            "imu_acceleration_W"), estimator.GetInputPort("vehicle_acceleration"))
    # Force estimate → force PID → controller; force reached → path.
    builder.Connect(trajectory.GetOutputPort("phase"), estimator.GetInputPort("phase"))
    builder.Connect(trajectory.GetOutputPort("force_setpoint_N"), force_pid.GetInputPort("force_setpoint_N"))
    builder.Connect(trajectory.GetOutputPort("approach_W"), force_pid.GetInputPort("approach_W"))
    builder.Connect(trajectory.GetOutputPort("path_speed_mps"),
                    force_pid.GetInputPort("path_speed_mps"))
    builder.Connect(estimator.GetOutputPort("F_W_estimated"), force_pid.GetInputPort("F_W_estimated"))
    builder.Connect(force_pid.GetOutputPort("k_displacement_m"), controller.GetInputPort("k_displacement_m"))
    builder.Connect(force_pid.GetOutputPort("force_reached"), trajectory.GetInputPort("force_reached"))
    # Stage 3: the arm's wrench on the vehicle, fed forward to the thrusters.
    if scenario.stabiliser.feedforward:
        wrench = estimator.GetOutputPort("wrench_arm_on_vehicle_C")
        tau_f = scenario.stabiliser.feedforward_filter_s
        predicted = None
        if scenario.stabiliser.feedforward_from_setpoint:
            builder.Connect(trajectory.GetOutputPort("F_expected_W"),
                            estimator.GetInputPort("F_setpoint_W"))
            predicted = estimator.GetOutputPort("wrench_contact_predicted_C")
        if tau_f > 0:
            from uuv_drake.control.stabiliser import add_discrete_low_pass

            wrench = add_discrete_low_pass(builder, wrench, tau_f,
                                            scenario.stabiliser.update_rate_hz,
                                            "feedforward_filter", fast_port=predicted)
        builder.Connect(wrench, stabiliser.GetInputPort("wrench_arm_on_vehicle_C"))

    # Ground truth and logs.
    truth = builder.AddSystem(ToolContactTruth(plant, scene.tool))
    truth.set_name("tool_contact_truth")
    builder.Connect(plant.get_contact_results_output_port(), truth.GetInputPort("contact_results"))
    base_truth = builder.AddSystem(ArmBaseWrenchTruth(plant, scene.vehicle, scene.arm))
    base_truth.set_name("arm_base_wrench_truth")
    builder.Connect(plant.get_reaction_forces_output_port(),
                    base_truth.GetInputPort("reaction_forces"))
    for name, port in [
        ("tool_contact_W", truth.GetOutputPort("tool_contact_W")),
        ("F_W_estimated", estimator.GetOutputPort("F_W_estimated")),
        ("force_setpoint_N", trajectory.GetOutputPort("force_setpoint_N")),
        ("p_WG_desired", trajectory.GetOutputPort("p_WG_desired")),
        ("R_WG_desired", trajectory.GetOutputPort("R_WG_desired")),
        ("phase", trajectory.GetOutputPort("phase")),
        ("station_offset_W", trajectory.GetOutputPort("station_offset_W")),
        ("path_index", trajectory.GetOutputPort("path_index")),
        ("path_s_m", trajectory.GetOutputPort("path_s_m")),
        ("k_displacement_m", force_pid.GetOutputPort("k_displacement_m")),
        ("force_reached", force_pid.GetOutputPort("force_reached")),
        ("force_measured_N", force_pid.GetOutputPort("force_measured_N")),
        ("friction_coefficient", force_pid.GetOutputPort("friction_coefficient")),
        ("wrench_arm_on_vehicle_C", estimator.GetOutputPort("wrench_arm_on_vehicle_C")),
        ("wrench_arm_on_vehicle_true_C", base_truth.GetOutputPort("wrench_arm_on_vehicle_C")),
        ("tau_load_observed", observer.GetOutputPort("tau_load_observed")),
        ("vdot_commanded", controller.GetOutputPort("vdot_commanded")),
        ("q_desired", controller.GetOutputPort("q_desired")),
        ("motor_torque_command", controller.GetOutputPort("motor_torque_command")),
    ]:
        LogVectorOutput(port, builder, log_period).set_name(f"log_{name}")
    return ArmControl(path_planner=planner, trajectory=trajectory, joint_drives=drives,
                      torque_observer=observer, force_estimator=estimator, force_pid=force_pid,
                      arm_controller=controller, tool_contact_truth=truth,
                      arm_base_wrench_truth=base_truth)


def add_safety_monitor(builder: DiagramBuilder, scenario, systems: Systems) -> LeafSystem:
    """The fail-safe (:mod:`uuv_drake.control.safety`): it watches the force estimate and
    the thrusters and aborts the trajectory to a retract."""
    from uuv_drake.control.safety import SafetyMonitor

    monitor = builder.AddSystem(SafetyMonitor(
        scenario.safety, len(scenario.thrusters.frame_names),
        period_s=scenario.arm_controller.period_s, offset_s=2 * _STAGE_OFFSET_s,
        dead_band_rps=scenario.thrusters.dead_band_rps))
    monitor.set_name("safety_monitor")
    trajectory = systems.trajectory
    builder.Connect(systems.force_estimator.GetOutputPort("F_W_estimated"),
                    monitor.GetInputPort("F_W_estimated"))
    for name in ("approach_W", "force_setpoint_N", "phase"):
        builder.Connect(trajectory.GetOutputPort(name), monitor.GetInputPort(name))
    builder.Connect(systems.stabiliser.GetOutputPort("thrust_commands"),
                    monitor.GetInputPort("rotor_speed_commands"))
    builder.Connect(systems.thrusters.GetOutputPort("rotor_speed"),
                    monitor.GetInputPort("rotor_speed"))
    builder.Connect(monitor.GetOutputPort("abort"), trajectory.GetInputPort("abort"))
    builder.Connect(monitor.GetOutputPort("thruster_failed"),
                    systems.stabiliser.GetInputPort("thruster_failed"))
    log = LogVectorOutput(monitor.GetOutputPort("events"), builder,
                          scenario.output.log_period_s)
    log.set_name("log_safety_events")
    return monitor


def _at_station(scene: Scene, scenario):
    """(the reachability IK's arm, the station X_WV, X_VB) of the scene's arm."""
    from uuv_drake.planning.reachability import arm_at_station

    return arm_at_station(scene.plant, scene.vehicle, scenario.arm.tool_model_path(),
                          scenario.vehicle.X_WV_station())


def _connect_plant_kinematics(builder: DiagramBuilder, plant, system) -> None:
    """Connect whichever of the plant's kinematic outputs ``system`` declares as inputs."""
    for name in ("body_poses", "body_spatial_velocities", "body_spatial_accelerations"):
        if system.HasInputPort(name):
            builder.Connect(plant.GetOutputPort(name), system.GetInputPort(name))
    if system.HasInputPort("plant_state"):
        builder.Connect(plant.get_state_output_port(), system.GetInputPort("plant_state"))
