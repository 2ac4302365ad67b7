"""The scene: MultibodyPlant + SceneGraph holding vehicle, arm, tool, objects, seabed.

``add_scene(builder, scenario, arm_drives=...)`` parses the models, hangs the PUMA arm
under the vehicle at ``arm_mount``, welds the tool on the flange, adds the *real*
objects (with their dents and fouling) and the seabed, lets the hydrodynamics module
add its added-mass bodies, gives the arm's actuators the drives' reflected rotor
inertia (or, with no drives, the joint PD that holds the arm still), and finalises
the plant.
"""

# ruff: noqa: RUF009 (param() and section() of uuv_drake.schema return dataclasses.field();
# pyproject's flake8-bugbear.extend-immutable-calls should name them, then this goes)



import dataclasses
import tempfile
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.plant import (
    AddMultibodyPlant,
    MultibodyPlant,
    MultibodyPlantConfig,
)
from pydrake.multibody.tree import ModelInstanceIndex, PdControllerGains
from pydrake.systems.framework import DiagramBuilder

from uuv_drake.plant.arm_model import add_arm, make_parser, resolve_tool_model, tool_tip_radius_m
from uuv_drake.plant.drives import ARM_JOINT_NAMES, JointDrivesConfig, configure_joint_actuators
from uuv_drake.plant.hydro_bodies import add_hydrodynamics
from uuv_drake.plant.hydro_config import HydrodynamicModel
from uuv_drake.plant.objects import ObjectConfig, add_object, add_seabed
from uuv_drake.resources import MODELS_DIR
from uuv_drake.schema import param, section, spec

ARM_JOINTS = ARM_JOINT_NAMES
"""The arm's joints in the order of every 6-vector of this package."""

MULTIBODY_PLANT_FIELDS = {
    # The hydrodynamics and the thrusters are discrete systems on the plant's step.
    "time_step": spec("s", gt=0, warn_above=0.01),
    "use_sampled_output_ports": spec(),
    "penetration_allowance": spec("m", gt=0),
    "stiction_tolerance": spec("m/s", gt=0),
    "contact_model": spec(choices=("point", "hydroelastic", "hydroelastic_with_fallback")),
    "discrete_contact_approximation": spec(choices=("", "tamsi", "sap", "similar", "lagged")),
    "sap_near_rigid_threshold": spec("", ge=0),
    "contact_surface_representation": spec(choices=("triangle", "polygon")),
    "adjacent_bodies_collision_filters": spec(),
}
"""Declarations of Drake's MultibodyPlantConfig fields (``plant.multibody``)."""

__all__ = [
    "ARM_JOINTS",
    "MODELS_DIR",
    "ArmConfig",
    "ObjectConfig",
    "PlantConfig",
    "Scene",
    "VehicleConfig",
    "add_scene",
    "make_parser",
    "resolve_tool_model",
]


@dataclasses.dataclass
class PlantConfig:
    """The multibody plant and the water it lives in."""

    multibody: MultibodyPlantConfig = section(
        lambda: MultibodyPlantConfig(time_step=1e-3, discrete_contact_approximation="lagged"),
        fields=MULTIBODY_PLANT_FIELDS,
    )
    gravity_mps2: float = param(9.81, "m/s²", ge=0, warn_above=20.0)
    seabed_z_W_m: float = param(-1.75, "m")
    """Height of the seabed's top face in W [m]; the vehicle's CB starts at z = 0."""
    seabed: bool = param(True)


@dataclasses.dataclass
class VehicleConfig:
    """Where the vehicle starts and where it is asked to hold station."""

    initial_position_W_m: list[float] = param([0.0, 0.0, 0.0], "m", length=3)
    initial_rpy_W_rad: list[float] = param([0.0, 0.0, 0.0], "rad", length=3)
    initial_velocity_V: list[float] = param([0.0] * 6, "rad/s ×3, m/s ×3", length=6,
                                            warn_above=5.0)
    """Initial spatial velocity in V, Drake order [ω; v] [rad/s, m/s]."""
    station_position_W_m: list[float] = param([], "m", length=(0, 3))
    """Station-keeping set point; empty = the initial position."""
    station_rpy_W_rad: list[float] = param([], "rad", length=(0, 3))
    """Station-keeping set attitude; empty = the initial attitude."""

    def X_WV_initial(self) -> RigidTransform:
        return RigidTransform(RollPitchYaw(self.initial_rpy_W_rad), self.initial_position_W_m)

    def X_WV_station(self) -> RigidTransform:
        p = self.station_position_W_m or self.initial_position_W_m
        rpy = self.station_rpy_W_rad or self.initial_rpy_W_rad
        return RigidTransform(RollPitchYaw(rpy), p)


ARM_HOLD_KP_Nm_per_rad = (2000.0, 4000.0, 1500.0, 200.0, 200.0, 100.0)
ARM_HOLD_KD_Nms_per_rad = (200.0, 400.0, 150.0, 10.0, 10.0, 5.0)
"""Gains of the plant's built-in joint PD that holds the arm still when no arm
controller runs (hover, identification) [N·m/rad, N·m·s/rad]."""


@dataclasses.dataclass
class ArmConfig:
    """The PUMA arm's start and, when no arm controller runs, how it is held."""

    initial_q_rad: list[float] = param([0.0, 0.0, 0.0, 0.0, 0.0, 0.0], "rad", length=6)
    """Initial joint angles (within the arm model's joint limits: checked by
    :func:`uuv_drake.preflight.preflight`)."""
    tool: bool = param(True)
    tool_model: str = param("tool.sdf")
    """The tool welded on the flange: a file in ``models/`` or a path to an SDF whose
    model has a body ``tool_body`` (welded at the flange frame) and a frame ``tool_tip``
    (G, +z the approach direction). ``tool.sdf`` is straight (G on joint 6's axis);
    ``tool_cranked.sdf`` is bent by 0.4 rad, which keeps the wrist off q5 = 0 where
    the tool and the forearm would otherwise line up (see that file)."""

    def tool_model_path(self) -> Path:
        """The tool model's file; ScenarioError if there is none."""
        return resolve_tool_model(self.tool_model)

    def tool_tip_radius_m(self) -> float:
        """The tool's tip-sphere radius, from its model [m]."""
        return tool_tip_radius_m(self.tool_model)


@dataclasses.dataclass
class Scene:
    """Handles to what ``add_scene`` built."""

    plant: MultibodyPlant
    scene_graph: object
    vehicle: ModelInstanceIndex
    arm: ModelInstanceIndex
    tool: ModelInstanceIndex | None
    objects: dict[str, ModelInstanceIndex]
    object_configs: dict[str, ObjectConfig]
    mesh_dir: Path
    hydro_model: HydrodynamicModel
    """The resolved hydrodynamic parameters (vehicle first, then the links)."""

    @property
    def hull(self):
        return self.plant.GetBodyByName("hull", self.vehicle)


def add_scene(builder: DiagramBuilder, scenario, mesh_dir: Path | None = None, *,
              arm_drives: JointDrivesConfig | None = None) -> Scene:
    """Add the plant and scene graph of ``scenario`` to ``builder``; returns the finalised Scene.

    ``arm_drives``: the drive model of the arm's actuators (reflected rotor inertia in the
    mass matrix), for an arm driven through its actuation input; None: the arm is held
    still at its initial angles by the plant's joint PD (``scenario.arm.hold_*``).
    """
    plant, scene_graph = AddMultibodyPlant(scenario.plant.multibody, builder)
    plant.set_name("plant")
    scene_graph.set_name("scene_graph")
    plant.mutable_gravity_field().set_gravity_vector([0.0, 0.0, -scenario.plant.gravity_mps2])
    parser = make_parser(plant)

    # Add the vehicle, the arm hanging under it, and the tool on the flange.
    (vehicle,) = parser.AddModels(str(MODELS_DIR / "uuv.sdf"))
    added = add_arm(plant, parser, plant.GetFrameByName("arm_mount", vehicle),
                    tool_model=scenario.arm.tool_model_path() if scenario.arm.tool else None)
    arm, tool = added.arm, added.tool

    # Add the real objects (with their deviations from the models) and the seabed.
    if mesh_dir is None:
        mesh_dir = Path(tempfile.mkdtemp(prefix="uuv_drake_meshes_"))
    mesh_dir.mkdir(parents=True, exist_ok=True)
    objects, object_configs = {}, {}
    for config in scenario.objects:
        objects[config.name] = add_object(plant, config, mesh_dir)
        object_configs[config.name] = config
    if scenario.plant.seabed:
        add_seabed(plant, scenario.plant.seabed_z_W_m)

    # Add the hydrodynamic added-mass bodies (see plant/hydro_bodies.py), then finalise.
    hydro_model = add_hydrodynamics(plant, scene_graph, plant.GetBodyByName("hull", vehicle),
                                    scenario.hydrodynamics)

    if arm_drives is not None:
        configure_joint_actuators(plant, arm, arm_drives)  # reflected rotor inertia
    else:
        _hold_arm_with_joint_pd(plant, arm)
    plant.Finalize()
    _filter_hull_arm_collisions(plant, scene_graph, vehicle, arm)
    _set_default_state(plant, vehicle, arm, scenario)
    return Scene(plant, scene_graph, vehicle, arm, tool, objects, object_configs, mesh_dir,
                 hydro_model)


def _hold_arm_with_joint_pd(plant: MultibodyPlant, arm: ModelInstanceIndex):
    """Give the arm actuators the plant's built-in (implicit) PD gains for holding still."""
    for i, name in enumerate(ARM_JOINTS):
        # Drake names an SDF joint's actuator after the joint.
        actuator = plant.GetJointActuatorByName(name, arm)
        actuator.set_controller_gains(
            PdControllerGains(p=ARM_HOLD_KP_Nm_per_rad[i], d=ARM_HOLD_KD_Nms_per_rad[i])
        )


def _filter_hull_arm_collisions(plant, scene_graph, vehicle, arm) -> None:
    """The shoulder hub sits inside the hull's collision box by design: exclude hull–arm pairs."""
    from pydrake.geometry import CollisionFilterDeclaration, GeometrySet

    def geometries(instance):
        ids = []
        for b in plant.GetBodyIndices(instance):
            ids += plant.GetCollisionGeometriesForBody(plant.get_body(b))
        return GeometrySet(ids)

    scene_graph.collision_filter_manager().Apply(
        CollisionFilterDeclaration().ExcludeBetween(geometries(vehicle), geometries(arm))
    )


def _set_default_state(plant: MultibodyPlant, vehicle, arm, scenario) -> None:
    hull = plant.GetBodyByName("hull", vehicle)
    plant.SetDefaultFloatingBaseBodyPose(hull, scenario.vehicle.X_WV_initial())
    for name, q in zip(ARM_JOINTS, scenario.arm.initial_q_rad):
        plant.GetJointByName(name, arm).set_default_angle(q)


def set_initial_velocity(plant: MultibodyPlant, plant_context, scene: Scene, scenario) -> None:
    """Apply the scenario's initial vehicle velocity (given in V) to a plant context."""
    from pydrake.multibody.math import SpatialVelocity

    hull = plant.GetBodyByName("hull", scene.vehicle)
    R_WV = scenario.vehicle.X_WV_initial().rotation()
    V = np.asarray(scenario.vehicle.initial_velocity_V, dtype=float)
    plant.SetFreeBodySpatialVelocity(
        plant_context, hull, SpatialVelocity(R_WV @ V[:3], R_WV @ V[3:])
    )
