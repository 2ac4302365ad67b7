"""The plant side of the linearised hover loop, and the minimal closed loop for tests.

:func:`build_scene_plant_side` is the real scene (vehicle + PUMA arm + tool from
``add_scene``, the hydrodynamics of every hydro body, the arm held by the plant's joint
PD), as ``uuv-drake analyze`` linearises it; :func:`build_minimal_plant_side` a single
rigid body standing in for the vehicle (fast unit tests of the controller arithmetic),
and :func:`build_minimal_hover_loop` that body closed by Navigation and the stabiliser.
Each gives a ``PlantSide``: a system with a vector thrust-wrench input on the hull.
"""

import dataclasses

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import (
    AddMultibodyPlant,
    ExternallyAppliedSpatialForce,
    MultibodyPlantConfig,
)
from pydrake.multibody.tree import RotationalInertia, SpatialInertia
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from uuv_drake.control.allocation import WRENCH_SIZE, ThrustAllocator, vehicle_allocation_matrix
from uuv_drake.control.navigation import Navigation, NavigationConfig
from uuv_drake.control.stabiliser import StabiliserConfig, VehicleStabiliser

__all__ = [
    "MinimalVehicleConfig",
    "PlantSide",
    "WrenchOnBody",
    "add_still_water_and_hull_wrench",
    "build_minimal_hover_loop",
    "build_minimal_plant_side",
    "build_scene_plant_side",
]


@dataclasses.dataclass
class MinimalVehicleConfig:
    """A single rigid body standing in for the vehicle (tests; analysis before the scene).

    Defaults: the 300 kg, 2.0 × 1.0 × 0.8 m hull as a uniform box, neutrally buoyant
    with CG at CB, added mass folded into the body (isotropic translational part:
    the mean of surge/sway/heave), linear damping only.
    """

    mass_kg: float = 300.0
    inertia_kgm2: list[float] = dataclasses.field(default_factory=lambda: [41.0, 116.0, 125.0])
    """Principal rigid-body inertia about the CB [kg m²]."""
    added_mass_kg: float = 200.0
    """Isotropic translational added mass [kg]."""
    added_inertia_kgm2: list[float] = dataclasses.field(default_factory=lambda: [15.0, 60.0, 60.0])
    """Rotational added mass [kg m²]."""
    linear_damping: list[float] = dataclasses.field(
        default_factory=lambda: [20.0, 40.0, 40.0, 30.0, 60.0, 60.0]
    )
    """Linear damping, Drake order [N m s/rad ×3, N s/m ×3]."""
    time_step_s: float = 1e-3

    def inertia_V(self) -> np.ndarray:
        """Effective inertia per DOF, Drake order [kg m² ×3, kg ×3]."""
        return np.concatenate([np.asarray(self.inertia_kgm2) + self.added_inertia_kgm2,
                               np.full(3, self.mass_kg + self.added_mass_kg)])


class WrenchOnBody(LeafSystem):
    """A 6-vector wrench in V (about the body origin) minus linear damping, on one body.

    Input ports:
      wrench_V (6,)           [m [N m]; f [N]] about the body origin, in the body frame V
      body_poses              plant's body_poses
      body_spatial_velocities plant's body_spatial_velocities
    Output ports:
      spatial_forces          list[ExternallyAppliedSpatialForce] for the plant
    """

    def __init__(self, plant, body, linear_damping_V: np.ndarray | None = None):
        super().__init__()
        self._index = body.index()
        self._damping = (np.zeros(WRENCH_SIZE) if linear_damping_V is None
                         else np.asarray(linear_damping_V, dtype=float))
        self._wrench = self.DeclareVectorInputPort("wrench_V", WRENCH_SIZE)
        self._poses = self.DeclareAbstractInputPort(
            "body_poses", plant.get_body_poses_output_port().Allocate())
        self._velocities = self.DeclareAbstractInputPort(
            "body_spatial_velocities", plant.get_body_spatial_velocities_output_port().Allocate())
        self.DeclareAbstractOutputPort(
            "spatial_forces", lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            self._calc)

    def _calc(self, context, output):
        R_WV = self._poses.Eval(context)[self._index].rotation().matrix()
        V_WV = self._velocities.Eval(context)[self._index]
        nu_V = np.concatenate([R_WV.T @ V_WV.rotational(), R_WV.T @ V_WV.translational()])
        w = self._wrench.Eval(context) - self._damping * nu_V
        force = ExternallyAppliedSpatialForce()
        force.body_index = self._index
        force.p_BoBq_B = np.zeros(3)
        force.F_Bq_W = SpatialForce(R_WV @ w[:3], R_WV @ w[3:])
        output.set_value([force])


@dataclasses.dataclass
class PlantSide:
    """A plant-side system with a vector thrust-wrench input, ready to linearise."""

    system: object
    """Diagram (or plant) whose only discrete update is the plant step."""
    wrench_port: object
    """Its vector input port: thrust wrench about the CB in V, Drake order."""
    plant: object
    body: object
    """The hull body."""
    X_WS: RigidTransform
    trim_wrench_V: np.ndarray
    """Wrench input that holds the equilibrium."""
    inertia_V: np.ndarray
    """Effective inertia per DOF (rigid + added) [kg m², kg]."""
    description: str
    hydro: object = None
    """The HydrodynamicForces system inside ``system`` (it steps in an unrestricted
    update, which ``EvalUniquePeriodicDiscreteUpdate`` does not run); None if absent."""
    hydro_shadow: object = None
    """A second, free-standing HydrodynamicForces of the same plant and model, stepped
    by its own Simulator to compute the hydro state update from the pre-step state."""


def build_minimal_plant_side(
    vehicle: MinimalVehicleConfig | None = None, X_WS: RigidTransform | None = None
) -> PlantSide:
    """Minimal vehicle-only plant side (no gravity: neutral, CG at CB)."""
    vehicle = vehicle or MinimalVehicleConfig()
    builder = DiagramBuilder()
    plant, _ = _add_minimal_vehicle(builder, vehicle)
    X_WS = X_WS or RigidTransform()
    body = plant.GetBodyByName("hull")
    adapter = builder.AddSystem(WrenchOnBody(plant, body, vehicle.linear_damping))
    adapter.set_name("wrench_on_hull")
    builder.Connect(plant.get_body_poses_output_port(), adapter.GetInputPort("body_poses"))
    builder.Connect(plant.get_body_spatial_velocities_output_port(),
                    adapter.GetInputPort("body_spatial_velocities"))
    builder.Connect(adapter.get_output_port(), plant.get_applied_spatial_force_input_port())
    builder.ExportInput(adapter.GetInputPort("wrench_V"), "wrench_V")
    builder.ExportOutput(plant.get_state_output_port(), "plant_state")
    builder.ExportOutput(plant.get_body_poses_output_port(), "body_poses")
    builder.ExportOutput(plant.get_body_spatial_velocities_output_port(),
                         "body_spatial_velocities")
    diagram = builder.Build()
    plant.SetDefaultFloatingBaseBodyPose(body, X_WS)
    return PlantSide(diagram, diagram.GetInputPort("wrench_V"), plant, body, X_WS,
                     np.zeros(WRENCH_SIZE), vehicle.inertia_V(),
                     "minimal rigid vehicle (MinimalVehicleConfig)")


def _add_minimal_vehicle(builder: DiagramBuilder, vehicle: MinimalVehicleConfig):
    plant, scene_graph = AddMultibodyPlant(
        MultibodyPlantConfig(time_step=vehicle.time_step_s, use_sampled_output_ports=False), builder)
    plant.set_name("plant")
    plant.mutable_gravity_field().set_gravity_vector(np.zeros(3))
    inertia = np.asarray(vehicle.inertia_kgm2) + vehicle.added_inertia_kgm2
    plant.AddRigidBody("hull", SpatialInertia.MakeFromCentralInertia(
        vehicle.mass_kg + vehicle.added_mass_kg, np.zeros(3), RotationalInertia(*inertia)))
    plant.Finalize()
    return plant, scene_graph


def add_still_water_and_hull_wrench(builder: DiagramBuilder, scene, seed: int):
    """HydrodynamicForces of ``scene`` in still water and a WrenchOnBody on its hull, both
    reading the plant's kinematics; returns (hydro, adapter)."""
    from uuv_drake.plant.hydro_config import CurrentConfig
    from uuv_drake.plant.hydrodynamics import HydrodynamicForces

    plant = scene.plant
    hydro = builder.AddSystem(HydrodynamicForces(plant, scene.hydro_model, CurrentConfig(),
                                                 seed=seed))
    hydro.set_name("hydrodynamics")
    adapter = builder.AddSystem(WrenchOnBody(plant, scene.hull))
    adapter.set_name("wrench_on_hull")
    for system in (hydro, adapter):
        builder.Connect(plant.get_body_poses_output_port(), system.GetInputPort("body_poses"))
        builder.Connect(plant.get_body_spatial_velocities_output_port(),
                        system.GetInputPort("body_spatial_velocities"))
    return hydro, adapter


def build_scene_plant_side(scenario) -> PlantSide:
    """The real plant side of ``scenario``: vehicle + arm (+ tool) from ``add_scene``, the
    hydrodynamics of every hydro body, the arm held by the plant's joint PD at its
    initial configuration, and a vector wrench input on the hull about the CB in V.

    Linearised in still water (current zero) about the station pose, at rest. The
    objects are left out (nothing touches them while hovering) and the plant does not
    sample its output ports, so a perturbed state is seen at once by the systems that
    read the plant's kinematics (the step itself is the same as with sampling).
    """
    import copy

    from pydrake.multibody.plant import ExternallyAppliedSpatialForceMultiplexer
    from pydrake.systems.primitives import ConstantVectorSource

    from uuv_drake.plant.hydro_config import CurrentConfig
    from uuv_drake.plant.hydrodynamics import HydrodynamicForces
    from uuv_drake.plant.scene import ARM_JOINTS, add_scene
    from uuv_drake.plant.statics import effective_vehicle_inertia_V, restoring_wrench_V

    multibody = copy.deepcopy(scenario.plant.multibody)
    multibody.use_sampled_output_ports = False
    still = dataclasses.replace(
        scenario, stages=[], objects=[], current=CurrentConfig(),
        plant=dataclasses.replace(scenario.plant, multibody=multibody))
    builder = DiagramBuilder()
    scene = add_scene(builder, still)
    plant = scene.plant
    hydro, adapter = add_still_water_and_hull_wrench(builder, scene, scenario.seed)
    mux = builder.AddSystem(ExternallyAppliedSpatialForceMultiplexer(2))
    mux.set_name("applied_force_mux")
    builder.Connect(hydro.GetOutputPort("spatial_forces"), mux.get_input_port(0))
    builder.Connect(adapter.get_output_port(), mux.get_input_port(1))
    builder.Connect(mux.get_output_port(), plant.get_applied_spatial_force_input_port())
    q_hold = np.asarray(scenario.arm.initial_q_rad, dtype=float)
    hold = builder.AddSystem(ConstantVectorSource(np.concatenate([q_hold, np.zeros(q_hold.size)])))
    hold.set_name("arm_hold")
    builder.Connect(hold.get_output_port(), plant.get_desired_state_input_port(scene.arm))
    zero = builder.AddSystem(ConstantVectorSource(np.zeros(len(ARM_JOINTS))))
    zero.set_name("arm_feedforward_zero")
    builder.Connect(zero.get_output_port(), plant.get_actuation_input_port(scene.arm))
    builder.ExportInput(adapter.GetInputPort("wrench_V"), "wrench_V")
    diagram = builder.Build()
    X_WS = scenario.vehicle.X_WV_station()
    plant.SetDefaultFloatingBaseBodyPose(scene.hull, X_WS)
    shadow = HydrodynamicForces(plant, scene.hydro_model, CurrentConfig(), seed=scenario.seed)
    return PlantSide(
        diagram, diagram.GetInputPort("wrench_V"), plant, scene.hull, X_WS,
        -restoring_wrench_V(scene, hydro, X_WS), effective_vehicle_inertia_V(scene),
        f"real scene (vehicle + PUMA arm{' + tool' if scene.tool is not None else ''}, "
        f"{len(scene.hydro_model.bodies)} hydro bodies, arm held by joint PD)",
        hydro=hydro, hydro_shadow=shadow)


def build_minimal_hover_loop(
    navigation: NavigationConfig,
    stabiliser: StabiliserConfig,
    thrust_limit_N: float,
    vehicle: MinimalVehicleConfig | None = None,
    X_WS: RigidTransform | None = None,
    seed: int = 0,
):
    """Minimal closed loop: rigid vehicle + wrench adapter + Navigation + VehicleStabiliser.

    The stabiliser outputs thrusts [N] (no rotor model, so its feed-forward rotor lead
    is off); a MatrixGain B turns them into the wrench on the hull. Returns (diagram, plant_side, navigation, stabiliser); the
    diagram exports ``wrench_arm_on_vehicle_C`` (added to the hull wrench and fed to the
    stabiliser's feedforward port).
    """
    from pydrake.systems.primitives import Adder, MatrixGain

    side = build_minimal_plant_side(vehicle, X_WS)
    builder = DiagramBuilder()
    plant_side = builder.AddSystem(side.system)
    plant_side.set_name("plant_side")
    B = vehicle_allocation_matrix()
    allocator = ThrustAllocator(B, -thrust_limit_N, thrust_limit_N, stabiliser.allocation)
    nav = builder.AddSystem(Navigation(side.plant, side.body, side.X_WS, navigation, seed))
    nav.set_name("navigation")
    ctrl = builder.AddSystem(VehicleStabiliser(stabiliser, allocator, side.inertia_V))
    ctrl.set_name("stabiliser")
    thrust_to_wrench = builder.AddSystem(MatrixGain(B))
    thrust_to_wrench.set_name("thrust_to_wrench")
    adder = builder.AddSystem(Adder(2, WRENCH_SIZE))
    adder.set_name("wrench_sum")

    builder.Connect(plant_side.GetOutputPort("body_poses"), nav.GetInputPort("body_poses"))
    builder.Connect(plant_side.GetOutputPort("body_spatial_velocities"),
                    nav.GetInputPort("body_spatial_velocities"))
    builder.Connect(nav.GetOutputPort("pose_error_V"), ctrl.GetInputPort("pose_error_V"))
    builder.Connect(nav.GetOutputPort("V_V_measured"), ctrl.GetInputPort("V_V_measured"))
    builder.Connect(ctrl.GetOutputPort("thrust_commands"), thrust_to_wrench.get_input_port())
    builder.Connect(thrust_to_wrench.get_output_port(), adder.get_input_port(0))
    builder.Connect(adder.get_output_port(), plant_side.GetInputPort("wrench_V"))
    builder.ExportInput(adder.get_input_port(1), "wrench_arm_on_vehicle_C")
    builder.ConnectToSame(adder.get_input_port(1), ctrl.GetInputPort("wrench_arm_on_vehicle_C"))
    builder.ExportOutput(plant_side.GetOutputPort("plant_state"), "plant_state")
    builder.ExportOutput(ctrl.GetOutputPort("wrench_command_V"), "wrench_command_V")
    diagram = builder.Build()
    return diagram, side, nav, ctrl
