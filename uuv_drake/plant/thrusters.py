"""Thrusters: first-order rotor dynamics, quadratic thrust curve, wrenches on the hull.

Thrust of one thruster from its rotor speed n [rev/s]:

    T = k_f n|n|  (n > 0),   T = k_r n|n|  (n < 0),   T = 0 for |n| ≤ dead band,

clipped to ±max_thrust_N; the rotor speed follows its command through a first-order
lag with time constant τ (exact discretisation at the plant step h:
n_{k+1} = e^{−h/τ} n_k + (1 − e^{−h/τ}) n_cmd, command clipped to ±max_rotor_speed).
Thruster i pushes the hull along the +x axis d_i of frame ``thruster_i`` at its
origin p_i; the allocation matrix column is [p_i × d_i; d_i] in Drake SpatialForce
order, about the hull origin (the centre of buoyancy), in hull axes V.
"""

import dataclasses

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce, MultibodyPlant
from pydrake.multibody.tree import ModelInstanceIndex
from pydrake.systems.framework import BasicVector, LeafSystem

from uuv_drake.errors import ScenarioError


@dataclasses.dataclass
class ThrusterConfig:
    """Thruster model: rotor time constant, thrust curve, dead band and limits."""

    enabled: bool = True
    model_name: str = "uuv"
    """Model instance that holds the thruster frames."""
    frame_names: list[str] = dataclasses.field(
        default_factory=lambda: [f"thruster_{i}" for i in range(1, 7)]
    )
    """Thruster frames (+x = direction of positive thrust on the vehicle)."""
    time_constant_s: float = 0.1
    """First-order rotor-speed time constant [s]."""
    k_forward_N_per_rps2: float = 150.0 / 30.0**2
    """Forward thrust coefficient, T = k n² for n > 0 [N/(rev/s)²]."""
    k_reverse_N_per_rps2: float = 110.0 / 30.0**2
    """Reverse thrust coefficient, T = −k n² for n < 0 [N/(rev/s)²]."""
    dead_band_rps: float = 1.0
    """|n| at or below this gives no thrust [rev/s]."""
    max_rotor_speed_rps: float = 30.0
    """Rotor speed limit (commands are clipped to ±this) [rev/s]."""
    max_thrust_N: float = 150.0
    """Thrust magnitude limit [N]."""


def thrust_from_rotor_speed(n, config: ThrusterConfig) -> np.ndarray:
    """Thrust [N] for rotor speeds n [rev/s] (array or scalar): k n|n|, dead band, clip."""
    n = np.asarray(n, dtype=float)
    k = np.where(n >= 0.0, config.k_forward_N_per_rps2, config.k_reverse_N_per_rps2)
    thrust = np.where(np.abs(n) > config.dead_band_rps, k * n * np.abs(n), 0.0)
    return np.clip(thrust, -config.max_thrust_N, config.max_thrust_N)


def rotor_speed_for_thrust(thrust, config: ThrusterConfig) -> np.ndarray:
    """Rotor speed [rev/s] that gives the thrust T [N]; the inverse of the thrust curve.

    Thrusts beyond what the rotor limit or max_thrust_N allows are clipped; a thrust
    below the dead-band thrust (k·n_db²) is unreachable and gives 0.
    """
    thrust = np.asarray(thrust, dtype=float)
    k = np.where(thrust >= 0.0, config.k_forward_N_per_rps2, config.k_reverse_N_per_rps2)
    n = np.sign(thrust) * np.sqrt(np.abs(thrust) / k)
    n = np.where(np.abs(n) > config.dead_band_rps, n, 0.0)
    n_limit = np.minimum(config.max_rotor_speed_rps, np.sqrt(config.max_thrust_N / k))
    return np.clip(n, -n_limit, n_limit)


def _thruster_frames(plant: MultibodyPlant, body_or_model_instance, frame_names):
    if isinstance(body_or_model_instance, ModelInstanceIndex):
        instance = body_or_model_instance
        body = None
    else:
        body = body_or_model_instance
        instance = body.model_instance()
    frames = []
    for name in frame_names:
        if not plant.HasFrameNamed(name, instance):
            raise ScenarioError(f"thrusters: no frame '{name}' in model "
                                f"'{plant.GetModelInstanceName(instance)}'")
        frames.append(plant.GetFrameByName(name, instance))
    if body is None:
        body = frames[0].body()
    for frame in frames:
        if frame.body().index() != body.index():
            raise ScenarioError(f"thrusters: frame '{frame.name()}' is not on body "
                                f"'{body.name()}'")
    return body, frames


def thruster_allocation_matrix(plant: MultibodyPlant, body_or_model_instance,
                               frame_names: list[str]) -> np.ndarray:
    """(6, n) map from thrusts [N] to the wrench about the body origin in body axes.

    Columns [p_i × d_i; d_i] (SpatialForce order), p_i the origin of frame i and d_i its
    +x axis, both in the body frame. Works before or after Finalize. With a model
    instance, the body is the one the frames are attached to.
    """
    _, frames = _thruster_frames(plant, body_or_model_instance, frame_names)
    B = np.zeros((6, len(frames)))
    for i, frame in enumerate(frames):
        X_BT = frame.GetFixedPoseInBodyFrame()
        d = X_BT.rotation().matrix()[:, 0]
        p = X_BT.translation()
        B[:3, i] = np.cross(p, d)
        B[3:, i] = d
    return B


class Thrusters(LeafSystem):
    """Rotor dynamics and thrust curve of the hull's thrusters, as applied spatial forces.

    Input ports:
      rotor_speed_commands (n,)  commanded rotor speeds [rev/s]
      body_poses                 plant's body_poses output (for the hull orientation)
    Output ports:
      spatial_forces             list of n ExternallyAppliedSpatialForce on the hull, at
                                 each thruster frame origin (plant applied_spatial_force)
      thrust_N (n,)              thrust of each thruster along its +x [N]
      rotor_speed (n,)           rotor speeds [rev/s]
    """

    def __init__(self, plant: MultibodyPlant, config: ThrusterConfig | None = None,
                 time_step: float | None = None):
        super().__init__()
        config = config or ThrusterConfig()
        self._config = config
        h = float(time_step if time_step is not None else plant.time_step())
        if h <= 0.0:
            raise ScenarioError("Thrusters needs a discrete plant (time_step > 0)")
        if config.time_constant_s <= 0.0:
            raise ScenarioError("thrusters.time_constant_s must be > 0")
        instance = plant.GetModelInstanceByName(config.model_name)
        body, frames = _thruster_frames(plant, instance, config.frame_names)
        self._body_index = int(body.index())
        n = len(frames)
        self._n = n
        X = [f.GetFixedPoseInBodyFrame() for f in frames]
        self._d_B = np.array([x.rotation().matrix()[:, 0] for x in X])  # (n, 3)
        self._a = float(np.exp(-h / config.time_constant_s))
        self._state = self.DeclareDiscreteState(n)
        self.DeclarePeriodicUnrestrictedUpdateEvent(period_sec=h, offset_sec=0.0,
                                                update=self._update)
        self._commands = self.DeclareVectorInputPort("rotor_speed_commands", n)
        self._poses = self.DeclareAbstractInputPort(
            "body_poses", plant.get_body_poses_output_port().Allocate())
        self._forces = []
        for x in X:
            F = ExternallyAppliedSpatialForce()
            F.body_index = body.index()
            F.p_BoBq_B = x.translation()
            self._forces.append(F)
        self._zero_moment = np.zeros(3)
        self.DeclareAbstractOutputPort(
            "spatial_forces", lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            self._calc_spatial_forces,
            prerequisites_of_calc={self.xd_ticket(), self._poses.ticket()})
        self.DeclareVectorOutputPort("thrust_N", BasicVector(n), self._calc_thrust,
                                     prerequisites_of_calc={self.xd_ticket()})
        self.DeclareVectorOutputPort("rotor_speed", BasicVector(n), self._calc_rotor_speed,
                                     prerequisites_of_calc={self.xd_ticket()})

    def _update(self, context, state):
        # An unrestricted update: a discrete plant with sampled output ports steps in
        # an unrestricted update too, and only updates of the same kind see the same
        # pre-step state (a discrete update would run after the plant had stepped).
        limit = self._config.max_rotor_speed_rps
        command = np.clip(self._commands.Eval(context), -limit, limit)
        speed = context.get_discrete_state_vector().get_value()
        state.get_mutable_discrete_state().set_value(
            self._a * speed + (1.0 - self._a) * command)

    def _calc_thrust(self, context, output):
        output.SetFromVector(thrust_from_rotor_speed(
            context.get_discrete_state_vector().get_value(), self._config))

    def _calc_rotor_speed(self, context, output):
        output.SetFromVector(context.get_discrete_state_vector().get_value())

    def _calc_spatial_forces(self, context, output):
        thrust = thrust_from_rotor_speed(context.get_discrete_state_vector().get_value(),
                                         self._config)
        R_WB = self._poses.Eval(context)[self._body_index].rotation().matrix()
        f_W = (self._d_B * thrust[:, None]) @ R_WB.T
        for force, f in zip(self._forces, f_W):
            force.F_Bq_W = SpatialForce(self._zero_moment, f)
        output.set_value(self._forces)
