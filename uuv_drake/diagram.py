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
    builder.set_name(f"uuv_drake_{scenario.name}")

    # Add the scene: vehicle, arm, tool, objects, seabed.
    scene = add_scene(builder, scenario, mesh_dir)
    plant = scene.plant
    time_step = plant.time_step()

    # Add the hydrodynamic forces on the vehicle and the arm links.
    hydro = builder.AddSystem(
        HydrodynamicForces(plant, scenario.hydrodynamics, scenario.current, scene.hydro_bodies,
                           seed=scenario.seed)
    )
    hydro.set_name("hydrodynamics")
    _connect_plant_kinematics(builder, plant, hydro)

    # Add the thrusters.
    thruster_frames = [f"thruster_{i}" for i in range(1, 7)]
    thrusters = builder.AddSystem(Thrusters(plant, scenario.thrusters, thruster_frames,
                                            scene.vehicle))
    thrusters.set_name("thrusters")
    force_mux = builder.AddSystem(ExternallyAppliedSpatialForceMultiplexer(2))
    force_mux.set_name("applied_force_mux")
    builder.Connect(hydro.GetOutputPort("spatial_forces"), force_mux.get_input_port(0))
    builder.Connect(thrusters.GetOutputPort("spatial_forces"), force_mux.get_input_port(1))
    builder.Connect(force_mux.get_output_port(), plant.get_applied_spatial_force_input_port())

    # Add the vehicle's thrust command: the stabiliser, or a constant trim.
    if "stabiliser" in scenario.stages:
        raise ScenarioError("stage 'stabiliser' is not built yet (issue: vehicle stabiliser)")
    else:
        from uuv_drake.plant.thrusters import rotor_speed_for_thrust

        B = thruster_allocation_matrix(plant, scene.vehicle, thruster_frames)
        trim_wrench = _trim_wrench_V(scene, scenario)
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


def _connect_plant_kinematics(builder: DiagramBuilder, plant, system) -> None:
    """Connect whichever of the plant's kinematic outputs ``system`` declares as inputs."""
    for name in ("body_poses", "body_spatial_velocities", "body_spatial_accelerations"):
        if system.HasInputPort(name):
            builder.Connect(plant.GetOutputPort(name), system.GetInputPort(name))
    if system.HasInputPort("plant_state"):
        builder.Connect(plant.get_state_output_port(), system.GetInputPort("plant_state"))


def _trim_wrench_V(scene: Scene, scenario) -> np.ndarray:
    """Constant thrust wrench (Drake order, about the CB, in V) that cancels the net
    weight/buoyancy wrench of the whole vehicle + arm at its initial pose."""
    from uuv_drake.plant.hydrodynamics import net_restoring_wrench_V

    return -net_restoring_wrench_V(scene.plant, scenario.hydrodynamics, scene.hydro_bodies,
                                   scenario)
