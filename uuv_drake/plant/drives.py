"""Joint drives of the arm: motor + gearbox, friction, torque limit.

Each Puma joint is a DC motor behind a gearbox of ratio N. Three things of the
drive enter the simulation:

* the rotor's inertia, reflected through the gearbox as N² I_rotor on the
  joint. It is Drake's reflected inertia on the ``JointActuator``
  (:func:`configure_joint_actuators`, called before ``Finalize``), so it sits
  in the plant's mass matrix and the plant's actuation input is the torque at
  the output shaft *before* the rotor is accelerated;
* the torque limit (peak motor torque x N), a saturation of the command: the joints'
  effort limits in ``models/puma560.sdf`` (:func:`arm_torque_limits_Nm`);
* friction in motor and gearbox, viscous plus Coulomb, referred to the output
  shaft: tau_f = b v + tau_c tanh(v / v_s). The Coulomb term is smoothed
  with the velocity scale v_s; in a discrete plant of step h it is explicit
  (evaluated at the step's start), stable while h tau_c / (v_s (N² I_rotor + M_ii)) < 2,
  which the defaults meet by an order of magnitude.

What the drive knows is the commanded torque; what it does not know is the
load (link dynamics, water, contact). The load torque on the output shaft,
M_dz in the seed, is what a one-axis shaft torque sensor would read:

    M_dz = u - N² I_rotor v̇            (u = joint_actuation)

i.e. the torque the shaft passes on to the link after the rotor has taken its
share. ``shaft_torque`` gives it (from the plant's arm accelerations) for the
sensor variant of :mod:`uuv_drake.control.torque_observer`. The friction law is
:func:`drive_friction_torque`, the one function the drives, the torque observer's drive
model and the arm controller's friction compensation call.

Defaults: Corke & Armstrong-Helouvry's Puma 560 (gear ratios, rotor inertias
200e-6 / 33e-6 kg m², motor viscous B and Coulomb Tc referred to the output
shaft by N² and N; the torque limits are the arm model's).
"""

# ruff: noqa: RUF009 (param() and section() of uuv_drake.schema return dataclasses.field();
# pyproject's flake8-bugbear.extend-immutable-calls should name them, then this goes)


import dataclasses
import functools

import numpy as np
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JointActuator, JointActuatorIndex, ModelInstanceIndex
from pydrake import symbolic
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import MatrixGain, Multiplexer, SymbolicVectorSystem

from uuv_drake.resources import MODELS_DIR, PACKAGE_XML
from uuv_drake.schema import param

ARM_JOINT_NAMES = tuple(f"puma_joint_{i}" for i in range(1, 7))
"""The arm's joints in the order of every 6-vector of this package."""


@dataclasses.dataclass
class JointDrivesConfig:
    """Motor + gearbox parameters of each arm joint (order puma_joint_1 ... 6)."""

    gear_ratio: list[float] = param([62.61, 107.82, 53.71, 76.04, 71.92, 76.69], "", length=6,
                                    gt=0)
    """Gearbox ratio N (motor turns per joint turn) [-]."""
    rotor_inertia_kgm2: list[float] = param([200e-6, 200e-6, 200e-6, 33e-6, 33e-6, 33e-6],
                                            "kg·m²", length=6, ge=0)
    """Motor rotor (+ first gear stage) inertia on the motor side [kg m²]; reflected N² I."""
    viscous_friction_Nms: list[float] = param([5.80, 9.50, 3.98, 0.412, 0.427, 0.216],
                                              "N·m·s/rad", length=6, ge=0)
    """Viscous friction referred to the output shaft, b [N m s/rad]."""
    coulomb_friction_Nm: list[float] = param([24.7, 13.6, 7.09, 0.852, 0.666, 0.304], "N·m",
                                             length=6, ge=0)
    """Coulomb friction referred to the output shaft, tau_c [N m]."""
    coulomb_velocity_scale_radps: float = param(0.05, "rad/s", gt=0)
    """Velocity scale v_s of the tanh-smoothed Coulomb friction [rad/s]."""

    def reflected_inertia_kgm2(self) -> np.ndarray:
        """N² I_rotor per joint [kg m²]."""
        return np.square(self.gear_ratio) * np.asarray(self.rotor_inertia_kgm2)


def drive_friction_torque(
    v: np.ndarray, viscous_Nms: np.ndarray, coulomb_Nm: np.ndarray, velocity_scale_radps: float
) -> np.ndarray:
    """The drives' friction law, referred to the output shaft [N m]: every system calls it.

    tau_f = b v + tau_c tanh(v / v_s), opposing the joint velocity v [rad/s] (positive for
    positive v); b ``viscous_Nms`` [N m s/rad], tau_c ``coulomb_Nm`` [N m] (per joint, or
    the arm controller's adapted estimates), v_s ``velocity_scale_radps`` [rad/s].
    """
    return viscous_Nms * v + coulomb_Nm * np.tanh(v / velocity_scale_radps)


def drive_output_torque(
    motor_torque_command: np.ndarray, v: np.ndarray, config: JointDrivesConfig,
    clip=np.clip,
) -> np.ndarray:
    """Torque the drive applies to the joint: clip(command, +-limit) - friction(v) [N m].

    ``limit`` is :func:`arm_torque_limits_Nm`. ``clip(x, lower, upper)``: numpy's, or
    :func:`_symbolic_clip` where the arguments are symbolic (``JointDrives``).
    """
    limit = arm_torque_limits_Nm()
    friction = drive_friction_torque(
        v, np.asarray(config.viscous_friction_Nms, dtype=float),
        np.asarray(config.coulomb_friction_Nm, dtype=float),
        config.coulomb_velocity_scale_radps,
    )
    return clip(motor_torque_command, -limit, limit) - friction


def _symbolic_clip(x, lower, upper) -> np.ndarray:
    return np.array([symbolic.min(symbolic.max(x_i, lo), hi)
                     for x_i, lo, hi in zip(x, lower, upper, strict=True)])


@functools.cache
def arm_torque_limits_Nm() -> np.ndarray:
    """Peak output-shaft torque of each arm joint [N m]: the effort limits of the arm's
    actuators in ``models/puma560.sdf`` (read-only array, order ``ARM_JOINT_NAMES``)."""
    plant = MultibodyPlant(0.0)
    parser = Parser(plant)
    parser.package_map().AddPackageXml(str(PACKAGE_XML))
    (arm,) = parser.AddModels(str(MODELS_DIR / "puma560.sdf"))
    limits = np.array([actuator.effort_limit() for actuator in arm_actuators(plant, arm)])
    limits.flags.writeable = False
    return limits


def arm_actuators(
    plant: MultibodyPlant, model_instance: ModelInstanceIndex
) -> list[JointActuator]:
    """The arm's actuators in the order of ``ARM_JOINT_NAMES``.

    Raises ValueError if the model's actuators are not exactly those joints in
    that order (the plant's per-instance actuation port would then disagree with
    the 6-vectors of this package).
    """
    # (GetJointActuatorIndices is empty before Finalize; scan them all.)
    actuators = [
        plant.get_joint_actuator(JointActuatorIndex(i))
        for i in range(plant.num_actuators())
        if plant.get_joint_actuator(JointActuatorIndex(i)).model_instance() == model_instance
    ]
    names = tuple(a.joint().name() for a in actuators)
    if names != ARM_JOINT_NAMES:
        raise ValueError(
            f"arm actuators are {names}; expected {ARM_JOINT_NAMES} in that order "
            "(declare one actuator per joint in models/puma560.sdf)"
        )
    return actuators


def configure_joint_actuators(
    plant: MultibodyPlant, arm: ModelInstanceIndex, config: JointDrivesConfig
) -> None:
    """Set gear ratio and rotor inertia (Drake's reflected inertia) on the arm's actuators.

    Call before ``plant.Finalize()``; the plant then carries N² I_rotor on each
    joint's diagonal of the mass matrix.
    """
    for actuator, ratio, inertia in zip(
        arm_actuators(plant, arm), config.gear_ratio, config.rotor_inertia_kgm2, strict=True
    ):
        actuator.set_default_gear_ratio(ratio)
        actuator.set_default_rotor_inertia(inertia)


class JointDrives(Diagram):
    """Motor + gearbox of the six arm joints: torque limit and friction (stateless).

    Drake's C++ systems, no Python per step: a ``SymbolicVectorSystem`` of
    :func:`drive_output_torque` (clip(command) − the one friction law), evaluated on
    symbolic variables, and a ``MatrixGain`` for the shaft torque.

    Input ports:
      motor_torque_command (6,)  commanded torque at the output shaft [N m]
      arm_state (12,)            arm [q; v] (plant.get_state_output_port(arm)) [rad, rad/s]
      arm_acceleration (6,)      arm v̇ (plant.get_generalized_acceleration_output_port(arm))
                                 [rad/s²]; only ``shaft_torque`` reads it
    Output ports:
      joint_actuation (6,)  torque into the plant's arm actuation input,
                            clip(command) - friction(v) [N m]
      shaft_torque (6,)     load torque on the output shaft, joint_actuation - N² I_rotor v̇
                            (what a one-axis shaft torque sensor reads) [N m]
    """

    def __init__(self, config: JointDrivesConfig):
        super().__init__()
        self._config = config
        n = len(ARM_JOINT_NAMES)
        command = symbolic.MakeVectorVariable(n, "u")
        q = symbolic.MakeVectorVariable(n, "q")
        v = symbolic.MakeVectorVariable(n, "v")
        with np.errstate(invalid="ignore"):  # numpy's float checks on symbolic objects
            actuation = drive_output_torque(command, v, config, clip=_symbolic_clip)
        builder = DiagramBuilder()
        inputs = builder.AddNamedSystem("inputs", Multiplexer([n, 2 * n]))
        law = builder.AddNamedSystem("drive_law", SymbolicVectorSystem(
            input=np.concatenate([command, q, v]), output=actuation))
        shaft_inputs = builder.AddNamedSystem("shaft_inputs", Multiplexer([n, n]))
        shaft = builder.AddNamedSystem("shaft", MatrixGain(
            np.hstack([np.eye(n), -np.diag(config.reflected_inertia_kgm2())])))
        builder.Connect(inputs.get_output_port(), law.get_input_port())
        builder.Connect(law.get_output_port(), shaft_inputs.get_input_port(0))
        builder.Connect(shaft_inputs.get_output_port(), shaft.get_input_port())
        builder.ExportInput(inputs.get_input_port(0), "motor_torque_command")
        builder.ExportInput(inputs.get_input_port(1), "arm_state")
        builder.ExportInput(shaft_inputs.get_input_port(1), "arm_acceleration")
        builder.ExportOutput(law.get_output_port(), "joint_actuation")
        builder.ExportOutput(shaft.get_output_port(), "shaft_torque")
        builder.BuildInto(self)
