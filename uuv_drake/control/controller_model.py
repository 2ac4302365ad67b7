"""What the controllers believe: the plant's parameters with relative errors.

No real vehicle knows its own masses, buoyancy, added mass, drag, joint friction or
thruster gains exactly. The controllers (the force estimator's underwater inverse
dynamics, the torque observer's drive model, the arm controller's gravity, buoyancy
and friction compensation, the stabiliser's inertia and trim, the conversion of thrust
commands to rotor speeds) are built from a :class:`ControllerModel`: the scenario's
true parameters times (1 + e), each e drawn per run from the scenario's seed. The plant
never sees these values.

``ControllerModelConfig`` gives, per kind of parameter, the largest relative error
``f``: with ``draw: uniform`` every element (each link's mass, each joint's Coulomb
friction, each thruster's gain, ...) gets its own e ~ U(-f, f) from its own random
stream (seed, kind), so that changing one kind's f leaves the others' draws alone;
``draw: plus`` / ``minus`` sets every e to +f / -f (a worst case of one sign). ``scale``
multiplies every f (a campaign's x0 / x1 / x2). The current is unknown to the
controllers (they assume still water) unless ``current_known``.
"""

import copy
import dataclasses

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import BodyIndex, SpatialInertia, UnitInertia
from pydrake.systems.framework import Context

from uuv_drake.plant.drives import ARM_JOINT_NAMES, JointDrivesConfig
from uuv_drake.plant.hydro_config import HydrodynamicModel
from uuv_drake.schema import param

ADDED_MASS_SUFFIX = "_added_mass"
"""Name suffix of the welded fold-in added-mass bodies (hydrodynamics, not the links)."""


@dataclasses.dataclass
class ControllerModelConfig:
    """Relative errors of the parameters the controllers believe (each the largest |e|)."""

    draw: str = param("uniform", choices=("uniform", "plus", "minus"))
    """'uniform': each element's e ~ U(-f, f), drawn from the scenario's seed; 'plus' /
    'minus': every e = +f / -f."""
    scale: float = param(1.0, "", ge=0, warn_above=5.0)
    """Multiplies every fraction below (0: the controllers know the plant exactly)."""
    link_mass: float = param(0.0, "", ge=0, lt=1)
    """Mass of each arm link and of the tool (its rotational inertia scales with it)."""
    link_center_of_mass: float = param(0.0, "", ge=0, lt=1)
    """Each link's centre of mass, as a scaling of its position in the link frame."""
    buoyancy_volume: float = param(0.0, "", ge=0, lt=1)
    """Displaced volume of each hydro body (the vehicle's and every link's)."""
    added_mass: float = param(0.0, "", ge=0, lt=1)
    """Added-mass matrix of each hydro body."""
    linear_drag: float = param(0.0, "", ge=0, lt=1)
    """Linear damping of each hydro body."""
    quadratic_drag: float = param(0.0, "", ge=0, lt=1)
    """Quadratic damping of each hydro body."""
    joint_viscous_friction: float = param(0.0, "", ge=0, lt=1)
    """Each drive's viscous friction b."""
    joint_coulomb_friction: float = param(0.0, "", ge=0, lt=1)
    """Each drive's Coulomb friction tau_c."""
    rotor_inertia: float = param(0.0, "", ge=0, lt=1)
    """Each drive's rotor inertia (its reflected inertia N² I_rotor)."""
    vehicle_mass: float = param(0.0, "", ge=0, lt=1)
    """The hull's mass (its rotational inertia is ``vehicle_inertia``'s)."""
    vehicle_inertia: float = param(0.0, "", ge=0, lt=1)
    """The hull's rotational inertia."""
    thruster_gain: float = param(0.0, "", ge=0, lt=1)
    """Each thruster's thrust coefficient (thrust per rotor speed squared)."""
    current_known: bool = param(False)
    """The controllers know the mean current (a current sensor); otherwise still water."""


KINDS = ("link_mass", "link_center_of_mass", "buoyancy_volume", "added_mass", "linear_drag",
         "quadratic_drag", "joint_viscous_friction", "joint_coulomb_friction", "rotor_inertia",
         "vehicle_mass", "vehicle_inertia", "thruster_gain")
"""Every kind of believed parameter, in the order their random streams are numbered."""


@dataclasses.dataclass(frozen=True)
class ControllerModel:
    """The drawn relative errors: ``errors[kind][element] = e`` (believed = true (1 + e))."""

    config: ControllerModelConfig
    errors: dict[str, dict[str, float]]
    current_W_mps: np.ndarray
    """The current the controllers assume (the mean current, or zero) [m/s]."""

    @classmethod
    def draw(cls, config: ControllerModelConfig, seed: int, elements: dict[str, list[str]],
             mean_current_W_mps) -> "ControllerModel":
        """Draw every kind's errors for its ``elements`` (names; kinds left out get none)."""
        errors = {}
        for number, kind in enumerate(KINDS):
            names = elements.get(kind, [])
            f = config.scale * getattr(config, kind)
            if config.draw == "uniform":
                e = np.random.default_rng([seed, 7919, number]).uniform(-f, f, len(names))
            else:
                e = np.full(len(names), f if config.draw == "plus" else -f)
            errors[kind] = {name: float(value) for name, value in zip(names, e, strict=True)}
        current = (np.asarray(mean_current_W_mps, dtype=float) if config.current_known
                   else np.zeros(3))
        return cls(config, errors, current)

    @classmethod
    def for_scene(cls, config: ControllerModelConfig, seed: int, scene, joint_names,
                  thruster_names, mean_current_W_mps) -> "ControllerModel":
        """Draw for a built scene: its arm and tool links, hydro bodies, joints, thrusters."""
        plant = scene.plant
        links = []
        for instance in (scene.arm, scene.tool):
            if instance is None:
                continue
            links += [plant.get_body(i).name() for i in plant.GetBodyIndices(instance)
                      if not plant.get_body(i).name().endswith(ADDED_MASS_SUFFIX)]
        hydro_bodies = [p.body_name for p in scene.hydro_model.bodies]
        hull = [scene.hull.name()]
        elements = {
            "link_mass": links, "link_center_of_mass": links,
            "buoyancy_volume": hydro_bodies, "added_mass": hydro_bodies,
            "linear_drag": hydro_bodies, "quadratic_drag": hydro_bodies,
            "joint_viscous_friction": list(joint_names),
            "joint_coulomb_friction": list(joint_names), "rotor_inertia": list(joint_names),
            "vehicle_mass": hull, "vehicle_inertia": hull,
            "thruster_gain": list(thruster_names),
        }
        return cls.draw(config, seed, elements, mean_current_W_mps)

    def factor(self, kind: str, name: str) -> float:
        """1 + e of one element (1 where it has none)."""
        return 1.0 + self.errors.get(kind, {}).get(name, 0.0)

    def factors(self, kind: str, names) -> np.ndarray:
        return np.array([self.factor(kind, name) for name in names])

    # -- what each controller is built from ----------------------------------------------

    def set_believed_inertias(self, plant: MultibodyPlant, context: Context) -> None:
        """Write the believed masses, centres of mass and inertias into ``context``'s
        parameters, for every body of ``plant`` named in the errors (any plant: the
        scene's or the arm controller's own)."""
        for index in range(plant.num_bodies()):
            body = plant.get_body(BodyIndex(index))
            name = body.name()
            if name in self.errors["vehicle_mass"] or name in self.errors["vehicle_inertia"]:
                M = body.CalcSpatialInertiaInBodyFrame(context)
                f_m = self.factor("vehicle_mass", name)
                G = M.get_unit_inertia().CopyToFullMatrix3() * (
                    self.factor("vehicle_inertia", name) / f_m)
                unit = UnitInertia(G[0, 0], G[1, 1], G[2, 2], G[0, 1], G[0, 2], G[1, 2])
                body.SetSpatialInertiaInBodyFrame(context, SpatialInertia(
                    M.get_mass() * f_m, M.get_com(), unit))
            elif name in self.errors["link_mass"]:
                M = body.CalcSpatialInertiaInBodyFrame(context)
                com = M.get_com() * self.factor("link_center_of_mass", name)
                # The rotational inertia about the centre of mass scales with the mass.
                central = M.Shift(M.get_com())
                believed = SpatialInertia.MakeFromCentralInertia(
                    M.get_mass() * self.factor("link_mass", name), com,
                    central.CalcRotationalInertia() * self.factor("link_mass", name))
                body.SetSpatialInertiaInBodyFrame(context, believed)

    def believed_context(self, plant: MultibodyPlant) -> Context:
        """A default context of ``plant`` with the believed inertial parameters."""
        context = plant.CreateDefaultContext()
        self.set_believed_inertias(plant, context)
        return context

    def hydro_model(self, model: HydrodynamicModel) -> HydrodynamicModel:
        """The believed hydrodynamic model: volumes, added mass and drag scaled. The
        fold-in masses stay the plant's (the welded bodies are the plant's; the force
        law's residual M_A - M_fold carries the believed added mass)."""
        believed = copy.deepcopy(model)
        for params in believed.bodies:
            name = params.body_name
            params.volume_m3 *= self.factor("buoyancy_volume", name)
            params.added_mass = params.added_mass * self.factor("added_mass", name)
            params.linear_damping = params.linear_damping * self.factor("linear_drag", name)
            params.quadratic_damping = (params.quadratic_damping
                                        * self.factor("quadratic_drag", name))
        return believed

    def drives(self, drives: JointDrivesConfig) -> JointDrivesConfig:
        """The believed drive parameters (friction and rotor inertia scaled)."""
        names = ARM_JOINT_NAMES
        return dataclasses.replace(
            drives,
            viscous_friction_Nms=list(np.asarray(drives.viscous_friction_Nms)
                                      * self.factors("joint_viscous_friction", names)),
            coulomb_friction_Nm=list(np.asarray(drives.coulomb_friction_Nm)
                                     * self.factors("joint_coulomb_friction", names)),
            rotor_inertia_kgm2=list(np.asarray(drives.rotor_inertia_kgm2)
                                    * self.factors("rotor_inertia", names)))

    def thruster_gains(self, names) -> np.ndarray:
        """Believed / true thrust coefficient of each thruster, in ``names``' order."""
        return self.factors("thruster_gain", names)

    def to_metrics(self) -> dict:
        """For metrics.json: the configuration and every drawn error."""
        return {"draw": self.config.draw, "scale": self.config.scale,
                "current_known": self.config.current_known,
                "current_assumed_W_mps": [float(c) for c in self.current_W_mps],
                "errors": {kind: dict(values) for kind, values in self.errors.items()
                           if values}}


@dataclasses.dataclass
class Belief:
    """What the controllers of one diagram are built from: the drawn errors, the believed
    force law (its model and the assumed current) and the believed thrust coefficients
    relative to the true ones, per thruster."""

    model: ControllerModel
    hydro: object
    """A ``HydrodynamicWrenches`` of the believed model (only its force law is used)."""
    thruster_gains: np.ndarray
    plant: MultibodyPlant

    @classmethod
    def of(cls, scene, scenario) -> "Belief":
        """Draw the scenario's controller model for a built scene."""
        from uuv_drake.plant.hydro_config import CurrentConfig
        from uuv_drake.plant.hydrodynamics import HydrodynamicWrenches

        frames = scenario.thrusters.frame_names
        model = ControllerModel.for_scene(
            scenario.controller_model, scenario.seed, scene, ARM_JOINT_NAMES, frames,
            scenario.current.velocity_W_mps)
        hydro = HydrodynamicWrenches(
            scene.plant, model.hydro_model(scene.hydro_model),
            CurrentConfig(velocity_W_mps=[float(c) for c in model.current_W_mps]))
        return cls(model, hydro, model.thruster_gains(frames), scene.plant)

    def plant_context(self) -> Context:
        """A fresh context of the scene's plant with the believed inertial parameters."""
        return self.model.believed_context(self.plant)
