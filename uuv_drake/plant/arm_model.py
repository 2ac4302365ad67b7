"""The arm and its tool: the one assembly of ``models/puma560.sdf`` and a tool SDF.

:func:`add_arm` parses the PUMA 560, welds its base ``puma_base`` to a given
frame and the tool's ``tool_body`` to the flange ``puma_flange``. Every plant
that holds the arm gets it from there: the scene's (``plant/scene.py``, the arm
hanging under the vehicle at ``arm_mount``), the controllers' private plant
(:func:`make_arm_model`, world = the vehicle frame V) and the reachability
check's (``planning/reachability.py``, world = the arm base).
"""

import dataclasses
import functools
from pathlib import Path
from xml.etree import ElementTree

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Frame, JacobianWrtVariable, ModelInstanceIndex
from pydrake.systems.framework import Context

from uuv_drake.errors import ScenarioError
from uuv_drake.plant.drives import ARM_JOINT_NAMES
from uuv_drake.resources import MODELS_DIR, PACKAGE_XML

__all__ = [
    "ARM_MODEL_NAME",
    "TOOL_FRAME",
    "TOOL_MODEL_NAME",
    "ArmInstances",
    "ArmModel",
    "add_arm",
    "make_arm_model",
    "make_parser",
    "resolve_tool_model",
    "tool_contact_point_G",
    "tool_tip_radius_m",
]

ARM_MODEL_NAME = "puma560"
"""The arm's model instance (the model name in ``models/puma560.sdf``)."""
TOOL_MODEL_NAME = "tool"
"""The tool's model instance (the model name of every ``models/tool*.sdf``)."""
TOOL_FRAME = "tool_tip"
"""The tool frame G of the tool model (centre of the tip sphere, +z the approach direction)."""


def make_parser(plant: MultibodyPlant) -> Parser:
    """A Parser that resolves ``package://uuv_drake/...``."""
    parser = Parser(plant)
    parser.package_map().AddPackageXml(str(PACKAGE_XML))
    return parser


def resolve_tool_model(name: str | Path) -> Path:
    """A tool model's SDF: ``name`` in ``models/``, else ``name`` as a path.

    Raises:
      ScenarioError: no such file.
    """
    for path in (MODELS_DIR / str(name), Path(name)):
        if path.is_file():
            return path
    known = ", ".join(sorted(p.name for p in MODELS_DIR.glob("tool*.sdf")))
    raise ScenarioError(f"arm.tool_model: '{name}' is neither a file in models/ ({known}) "
                        "nor an existing path")


@functools.lru_cache(maxsize=None)
def _tip_radius(path: str) -> float:
    spheres = []
    for collision in ElementTree.parse(path).getroot().iter("collision"):
        radius = collision.find("geometry/sphere/radius")
        if radius is not None:
            spheres.append(float(radius.text))
    if len(spheres) != 1:
        raise ScenarioError(f"arm.tool_model: {path} must have exactly one collision sphere "
                            f"(the tip), not {len(spheres)}")
    return spheres[0]


def tool_tip_radius_m(tool_model: str | Path = "tool.sdf") -> float:
    """Radius of the tool's tip sphere [m]: its one collision sphere in the tool's SDF
    (:func:`resolve_tool_model`), centred on the frame ``tool_tip`` (G)."""
    return _tip_radius(str(resolve_tool_model(tool_model).resolve()))


def tool_contact_point_G(tool_model: str | Path = "tool.sdf") -> np.ndarray:
    """Point P where a tool held normal to a surface touches it, in G [m]: the tip
    sphere's surface on its axis, (0, 0, r)."""
    return np.array([0.0, 0.0, tool_tip_radius_m(tool_model)])


@dataclasses.dataclass
class ArmInstances:
    """What :func:`add_arm` added."""

    arm: ModelInstanceIndex
    tool: ModelInstanceIndex | None
    """None without a tool model."""


def add_arm(plant: MultibodyPlant, parser: Parser, parent_frame: Frame,
            X_PB: RigidTransform | None = None, tool_model: Path | None = None) -> ArmInstances:
    """Add the PUMA 560 with ``puma_base`` (B) welded to ``parent_frame`` (P) at X_PB
    (default identity) and, with ``tool_model`` (an SDF path, see
    :func:`resolve_tool_model`), the tool's ``tool_body`` welded to ``puma_flange``.
    The plant is not finalised."""
    (arm,) = parser.AddModels(str(MODELS_DIR / "puma560.sdf"))
    plant.WeldFrames(parent_frame, plant.GetFrameByName("puma_base", arm),
                     X_PB if X_PB is not None else RigidTransform())
    tool = None
    if tool_model is not None:
        (tool,) = parser.AddModels(str(tool_model))
        plant.WeldFrames(plant.GetFrameByName("puma_flange", arm),
                         plant.GetFrameByName("tool_body", tool))
    return ArmInstances(arm, tool)


@dataclasses.dataclass
class ArmModel:
    """A private, arm-only MultibodyPlant whose world frame is the vehicle frame V.

    Gravity is off in this plant: the weight enters the controller through
    :meth:`gravity_generalized_forces`, with the direction of gravity in V
    taken from the measured vehicle attitude.
    """

    plant: MultibodyPlant
    tool_frame: Frame
    """Frame G (``tool::tool_tip``) of the private plant (``puma_flange`` without a tool)."""
    q_lower: np.ndarray
    q_upper: np.ndarray
    v_limit: np.ndarray
    effort_limit: np.ndarray
    moving_mass_kg: float
    """Mass of the arm's and tool's bodies (the fixed base included: its Jacobian is 0)."""
    model_instances: list

    def gravity_generalized_forces(self, context: Context, g_V: np.ndarray) -> np.ndarray:
        """Generalised forces that gravity g_V (expressed in V) exerts on the joints [N·m].

        Drake's sign (as ``CalcGravityGeneralizedForces``): a drive needs −τ_g to
        hold still. Uses τ_g = m J_Vcmᵀ g_V (one centre-of-mass Jacobian call).
        """
        world = self.plant.world_frame()
        J_cm = self.plant.CalcJacobianCenterOfMassTranslationalVelocity(
            context, self.model_instances, JacobianWrtVariable.kV, world, world
        )
        return self.moving_mass_kg * (J_cm.T @ g_V)


def make_arm_model(tool: bool = True, tool_model: str | Path = "tool.sdf") -> ArmModel:
    """The controllers' private plant: the arm (+ tool) of :func:`add_arm` with its base
    at X_V,arm_mount in a world that is the vehicle frame V.

    tool_model: the tool's SDF, a file in ``models/`` or a path (``ArmConfig.tool_model``)."""
    mount_plant = MultibodyPlant(0.0)
    (vehicle,) = make_parser(mount_plant).AddModels(str(MODELS_DIR / "uuv.sdf"))
    mount_plant.Finalize()
    X_V_mount = mount_plant.GetFrameByName("arm_mount", vehicle).GetFixedPoseInBodyFrame()

    plant = MultibodyPlant(0.0)
    added = add_arm(plant, make_parser(plant), plant.world_frame(), X_V_mount,
                    resolve_tool_model(tool_model) if tool else None)
    instances = [added.arm]
    if added.tool is not None:
        tool_frame = plant.GetFrameByName(TOOL_FRAME, added.tool)
        instances.append(added.tool)
    else:
        tool_frame = plant.GetFrameByName("puma_flange", added.arm)
    plant.mutable_gravity_field().set_gravity_vector(np.zeros(3))
    plant.Finalize()
    for i, name in enumerate(ARM_JOINT_NAMES):
        joint = plant.GetJointByName(name, added.arm)
        if joint.position_start() != i or joint.velocity_start() != i:
            raise RuntimeError(f"{name} is not at index {i} of the private arm plant")
    effort = np.zeros(len(ARM_JOINT_NAMES))
    for index in plant.GetJointActuatorIndices(added.arm):
        actuator = plant.get_joint_actuator(index)
        effort[actuator.joint().velocity_start()] = actuator.effort_limit()
    context = plant.CreateDefaultContext()
    return ArmModel(
        plant=plant,
        tool_frame=tool_frame,
        q_lower=plant.GetPositionLowerLimits(),
        q_upper=plant.GetPositionUpperLimits(),
        v_limit=plant.GetVelocityUpperLimits(),
        effort_limit=effort,
        moving_mass_kg=plant.CalcTotalMass(context, instances),
        model_instances=instances,
    )
