"""Thrusters: first-order rotor dynamics, quadratic thrust curve, wrenches on the hull.

Thrust of one thruster from its rotor speed n [rev/s]:

    T = k_f n|n|  (n > 0),   T = k_r n|n|  (n < 0),   T = 0 for |n| ≤ dead band,

clipped to ±max_thrust_N; the rotor speed follows its command through a first-order
lag with time constant τ (exact discretisation at the plant step h:
n_{k+1} = e^{−h/τ} n_k + (1 − e^{−h/τ}) n_cmd, command clipped to ±max_rotor_speed).
Thruster i pushes the hull along the +x axis d_i of frame ``thruster_i`` at its
origin p_i; the allocation matrix column is [p_i × d_i; d_i] in Drake SpatialForce
order, about the hull origin (the centre of buoyancy), in hull axes V.

``Thrusters`` is a small diagram of Drake's C++ systems (no Python runs per step);
``thrust_from_rotor_speed`` is the same curve in numpy, for tests and allocation.
"""

# ruff: noqa: RUF009 (param() and section() of uuv_drake.schema return dataclasses.field();
# pyproject's flake8-bugbear.extend-immutable-calls should name them, then this goes)

import dataclasses

import numpy as np
from pydrake import symbolic
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import MultibodyPlant, Propeller, PropellerInfo
from pydrake.multibody.tree import ModelInstanceIndex
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import LinearSystem, Saturation, SymbolicVectorSystem

from uuv_drake.errors import ScenarioError
from uuv_drake.schema import param


@dataclasses.dataclass
class ThrusterConfig:
    """Thruster model: rotor time constant, thrust curve, dead band and limits."""

    frame_names: list[str] = param([f"thruster_{i}" for i in range(1, 7)], length=6)
    """Thruster frames on the hull (+x = direction of positive thrust on the vehicle); the
    stabiliser's allocation is for six."""
    time_constant_s: float = param(0.1, "s", gt=0)
    """First-order rotor-speed time constant [s]."""
    k_forward_N_per_rps2: float = param(150.0 / 30.0**2, "N/(rev/s)²", gt=0)
    """Forward thrust coefficient, T = k n² for n > 0 [N/(rev/s)²]."""
    k_reverse_N_per_rps2: float = param(110.0 / 30.0**2, "N/(rev/s)²", gt=0)
    """Reverse thrust coefficient, T = −k n² for n < 0 [N/(rev/s)²]."""
    dead_band_rps: float = param(1.0, "rev/s", ge=0)
    """|n| at or below this gives no thrust [rev/s] (below ``max_rotor_speed_rps``)."""
    max_rotor_speed_rps: float = param(30.0, "rev/s", gt=0)
    """Rotor speed limit (commands are clipped to ±this) [rev/s]."""
    max_thrust_N: float = param(150.0, "N", gt=0, warn_above=5000.0)
    """Thrust magnitude limit [N]."""
    failed_thruster: str = param("")
    """A thruster (one of ``frame_names``) whose motor stops at ``failure_time_s``: its
    rotor spins down with the rotor lag and gives no thrust from then on ("": none)."""
    failure_time_s: float = param(0.0, "s", ge=0)
    """When ``failed_thruster`` fails [s]."""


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


def thrust_curve_expressions(rotor_speed: np.ndarray, config: ThrusterConfig) -> list:
    """``thrust_from_rotor_speed`` as symbolic expressions of the rotor speeds (for C++)."""
    limit = config.max_thrust_N
    thrust = []
    for n in rotor_speed:
        k = symbolic.if_then_else(n >= 0.0, config.k_forward_N_per_rps2,
                                  config.k_reverse_N_per_rps2)
        magnitude = symbolic.abs(n)
        outside = symbolic.if_then_else(magnitude > config.dead_band_rps,
                                        k * n * magnitude, 0.0)
        thrust.append(symbolic.min(symbolic.max(outside, -limit), limit))
    return thrust


def _X_BP(X_BT: RigidTransform) -> RigidTransform:
    """Propeller frame P at thruster frame T with z_P = x_T (Propeller pushes along +z)."""
    R_TP = RotationMatrix(np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]))
    return RigidTransform(X_BT.rotation() @ R_TP, X_BT.translation())


class Thrusters(Diagram):
    """Rotor dynamics and thrust curve of the hull's thrusters, as applied spatial forces.

    All in Drake's C++ systems (no Python per step): a ``Saturation`` on the commands,
    the rotor lag as a discrete ``LinearSystem`` (x⁺ = e^{−h/τ}x + (1 − e^{−h/τ})u at
    period h), the thrust curve as a stateless ``SymbolicVectorSystem``
    (``thrust_curve_expressions``) and a ``Propeller`` per thruster (thrust ratio 1,
    moment ratio 0) pushing along +x of its frame.

    The rotor state steps in a discrete update, which Drake computes after the plant's
    unrestricted step: the plant still sees the pre-step rotor speeds, and a command
    that comes from a state output (stabiliser, constant trim) is read before it is
    updated, as in an unrestricted update; only a command with direct feedthrough from
    the plant's state would be read one step later.

    ``vehicle`` is the hull body that carries the frames ``config.frame_names`` (or its
    model instance).

    Input ports:
      rotor_speed_commands (n,)  commanded rotor speeds [rev/s]
      body_poses                 plant's body_poses output (for the hull orientation)
    Output ports:
      spatial_forces             list of n ExternallyAppliedSpatialForce on the hull, at
                                 each thruster frame origin (plant applied_spatial_force)
      thrust_N (n,)              thrust of each thruster along its +x [N]
      rotor_speed (n,)           rotor speeds [rev/s]
    """

    def __init__(self, plant: MultibodyPlant, vehicle, config: ThrusterConfig | None = None,
                 time_step: float | None = None):
        super().__init__()
        config = config or ThrusterConfig()
        self._config = config
        h = float(time_step if time_step is not None else plant.time_step())
        if h <= 0.0:
            raise ScenarioError("Thrusters needs a discrete plant (time_step > 0)")
        if config.time_constant_s <= 0.0:
            raise ScenarioError("thrusters.time_constant_s must be > 0")
        body, frames = _thruster_frames(plant, vehicle, config.frame_names)
        n = len(frames)
        a = float(np.exp(-h / config.time_constant_s))
        identity = np.eye(n)
        builder = DiagramBuilder()
        limit = np.full(n, config.max_rotor_speed_rps)
        command_limit = builder.AddNamedSystem("command_limit", Saturation(-limit, limit))
        rotor = builder.AddNamedSystem("rotor", LinearSystem(
            A=a * identity, B=(1.0 - a) * identity, C=identity, D=np.zeros((n, n)),
            time_period=h))
        speed = symbolic.MakeVectorVariable(n, "n")
        curve = builder.AddNamedSystem("thrust_curve", SymbolicVectorSystem(
            input=speed, output=thrust_curve_expressions(speed, config)))
        propellers = builder.AddNamedSystem("propellers", Propeller([
            PropellerInfo(body.index(), _X_BP(frame.GetFixedPoseInBodyFrame()),
                          thrust_ratio=1.0, moment_ratio=0.0)
            for frame in frames]))
        command = command_limit.get_output_port()
        if config.failed_thruster:
            # The failed motor gets no drive from failure_time_s on (C++, no Python).
            index = list(config.frame_names).index(config.failed_thruster)
            t = symbolic.Variable("t")
            commands = symbolic.MakeVectorVariable(n, "u")
            gated = [commands[i] * symbolic.if_then_else(t >= config.failure_time_s, 0.0, 1.0)
                     if i == index else commands[i] + 0.0 for i in range(n)]
            failure = builder.AddNamedSystem("failure", SymbolicVectorSystem(
                time=t, input=commands, output=gated))
            builder.Connect(command, failure.get_input_port())
            command = failure.get_output_port()
        builder.Connect(command, rotor.get_input_port())
        builder.Connect(rotor.get_output_port(), curve.get_input_port())
        builder.Connect(curve.get_output_port(), propellers.get_command_input_port())
        builder.ExportInput(command_limit.get_input_port(), "rotor_speed_commands")
        builder.ExportInput(propellers.get_body_poses_input_port(), "body_poses")
        builder.ExportOutput(propellers.get_spatial_forces_output_port(), "spatial_forces")
        builder.ExportOutput(curve.get_output_port(), "thrust_N")
        builder.ExportOutput(rotor.get_output_port(), "rotor_speed")
        builder.BuildInto(self)
