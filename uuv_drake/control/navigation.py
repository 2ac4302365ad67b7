"""Navigation: the vehicle's pose and velocity as the vehicle itself would know them.

Vision-based displacement arrives late (the paper stresses it), so the true
pose of the hull is sampled at ``update_rate_hz``, corrupted with seeded
Gaussian noise, and released ``delay_s`` later. The delay is held as a ring
buffer of samples in discrete state, so it is rounded to a whole number of
update periods, ``N = round(delay_s · update_rate_hz)``; right after an update
at t_k the outputs show the sample taken at t_k − N/update_rate_hz, and between
updates they hold it (zero-order hold: the mean age of what the stabiliser sees
is N·T + T/2).

The noise of the sample at t_k comes from ``np.random.default_rng([seed, k])``:
a pure function of the seed and the sample index, so a rerun of the same
scenario sees the same noise whatever the Simulator or Context.
"""


import dataclasses

import numpy as np
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import BasicVector, LeafSystem

from uuv_drake.schema import param

SAMPLE_SIZE = 18
"""One navigation sample: p_WV (3), R_WV row-major (9), V_WV in V [ω; v] (6)."""
_P, _R, _V = slice(0, 3), slice(3, 12), slice(12, 18)
# A sample's noise: position (3), attitude as a rotation vector in V (3), velocity in V
# [ω; v] (6), the order of the σ in Navigation._sigma.
_NOISE_P, _NOISE_THETA, _NOISE_V = slice(0, 3), slice(3, 6), slice(6, 12)

__all__ = ["Navigation", "NavigationConfig", "StationMove", "delay_samples", "pose_error"]


@dataclasses.dataclass
class NavigationConfig:
    """Delay, rate and noise of the vehicle's own pose and velocity estimate."""

    delay_s: float = param(0.1, "s", ge=0, warn_above=2.0)
    """Age of a navigation sample when it is released [s] (rounded to update periods)."""
    update_rate_hz: float = param(10.0, "Hz", gt=0, warn_above=1000.0)
    """Rate at which new navigation samples arrive [Hz]."""
    position_noise_m: float = param(0.002, "m", ge=0, warn_above=0.5)
    """σ of the position noise, per axis [m]."""
    attitude_noise_rad: float = param(0.0017, "rad", ge=0, warn_above=0.2)
    """σ of the attitude noise, per axis of a small rotation in V [rad] (≈ 0.1°)."""
    linear_velocity_noise_mps: float = param(0.003, "m/s", ge=0, warn_above=0.5)
    """σ of the linear-velocity noise, per axis in V [m/s] (DVL class)."""
    angular_velocity_noise_radps: float = param(0.002, "rad/s", ge=0, warn_above=0.5)
    """σ of the angular-velocity noise, per axis in V [rad/s] (gyro class)."""


def delay_samples(config: NavigationConfig) -> int:
    """The delay as a whole number of update periods, round(delay_s · update_rate_hz)."""
    return round(config.delay_s * config.update_rate_hz)


def pose_error(p_WV: np.ndarray, R_WV: np.ndarray, X_WS: RigidTransform) -> np.ndarray:
    """Pose of V relative to the station S as a 6-vector, Drake order [θ; p] in V.

    θ is the rotation vector of R_SV (the same in S and in V), p = R_WVᵀ (p_WV − p_WS):
    how far the vehicle has gone from the station, in its own axes.
    """
    R_SV = X_WS.rotation().matrix().T @ R_WV
    angle_axis = AngleAxis(R_SV)
    theta = angle_axis.angle() * angle_axis.axis()
    p_V = R_WV.T @ (p_WV - X_WS.translation())
    return np.concatenate([theta, p_V])


class Navigation(LeafSystem):
    """Delayed, noisy, sampled pose and velocity of the vehicle relative to the station.

    Constructor:
      plant: the MultibodyPlant (only to look up the body index).
      vehicle_body: the hull body (a Body of ``plant``).
      X_WS: station-keeping pose S in W.
      config: NavigationConfig.
      seed: seeds the noise (the scenario's seed).

    Input ports:
      body_poses               abstract list[RigidTransform], the plant's ``body_poses``
      body_spatial_velocities  abstract list[SpatialVelocity], the plant's
                               ``body_spatial_velocities`` (in W)
    Output ports:
      X_SV_measured (abstract RigidTransform)  pose of V in the station frame S
      pose_error_V (6,)    [θ (rotation vector of R_SV) [rad]; p_SV in V [m]]
      V_V_measured (6,)    spatial velocity of V in W, expressed in V, [ω [rad/s]; v [m/s]]
      p_WV_measured (3,)   position of V in W [m]
      R_WV_measured (9,)   R_WV, row-major
    """

    def __init__(self, plant, vehicle_body, X_WS: RigidTransform, config: NavigationConfig,
                 seed: int = 0):
        super().__init__()
        self._body_index = int(vehicle_body.index())
        self._X_WS = X_WS
        self._X_SW = X_WS.inverse()
        self._config = config
        self._seed = int(seed)
        self._period_s = 1.0 / config.update_rate_hz
        self._num_samples = delay_samples(config) + 1
        self._sigma = np.concatenate([
            np.full(3, config.position_noise_m),
            np.full(3, config.attitude_noise_rad),
            np.full(3, config.angular_velocity_noise_radps),
            np.full(3, config.linear_velocity_noise_mps),
        ])

        self._body_poses = self.DeclareAbstractInputPort(
            "body_poses", AbstractValue.Make([RigidTransform()]))
        self._body_velocities = self.DeclareAbstractInputPort(
            "body_spatial_velocities", plant.get_body_spatial_velocities_output_port().Allocate())

        initial = np.tile(self._sample_of(X_WS.translation(), X_WS.rotation().matrix(),
                                          np.zeros(6)), self._num_samples)
        self._buffer = self.DeclareDiscreteState(initial)
        self.DeclareInitializationDiscreteUpdateEvent(self._fill)
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=self._period_s, offset_sec=0.0, update=self._update)

        self.DeclareAbstractOutputPort(
            "X_SV_measured", lambda: AbstractValue.Make(RigidTransform()), self._calc_X_SV,
            prerequisites_of_calc={self.discrete_state_ticket(self._buffer)})
        self.DeclareVectorOutputPort(
            "pose_error_V", 6, self._calc_pose_error,
            prerequisites_of_calc={self.discrete_state_ticket(self._buffer)})
        self.DeclareVectorOutputPort(
            "V_V_measured", 6, lambda c, o: o.SetFromVector(self._oldest(c)[_V]),
            prerequisites_of_calc={self.discrete_state_ticket(self._buffer)})
        self.DeclareVectorOutputPort(
            "p_WV_measured", 3, lambda c, o: o.SetFromVector(self._oldest(c)[_P]),
            prerequisites_of_calc={self.discrete_state_ticket(self._buffer)})
        self.DeclareVectorOutputPort(
            "R_WV_measured", 9, lambda c, o: o.SetFromVector(self._oldest(c)[_R]),
            prerequisites_of_calc={self.discrete_state_ticket(self._buffer)})

    @staticmethod
    def _sample_of(p_WV, R_WV, V_V) -> np.ndarray:
        return np.concatenate([p_WV, np.asarray(R_WV).reshape(9), V_V])

    def _measure(self, context) -> np.ndarray:
        """A noisy sample of the true state now."""
        X_WV = self._body_poses.Eval(context)[self._body_index]
        V_WV = self._body_velocities.Eval(context)[self._body_index]
        R_WV = X_WV.rotation().matrix()
        V_V = np.concatenate([R_WV.T @ V_WV.rotational(), R_WV.T @ V_WV.translational()])
        step = round(context.get_time() / self._period_s)
        noise = np.random.default_rng([self._seed, step]).standard_normal(12) * self._sigma
        p_noisy = X_WV.translation() + noise[_NOISE_P]
        theta = noise[_NOISE_THETA]
        angle = np.linalg.norm(theta)
        R_noise = (RotationMatrix(AngleAxis(angle, theta / angle)).matrix() if angle > 0
                   else np.eye(3))
        return self._sample_of(p_noisy, R_WV @ R_noise, V_V + noise[_NOISE_V])

    def _fill(self, context, discrete_state):
        discrete_state.get_mutable_vector(self._buffer).SetFromVector(
            np.tile(self._measure(context), self._num_samples))

    def _update(self, context, discrete_state):
        buffer = context.get_discrete_state(self._buffer).value()
        new = np.empty_like(buffer)
        new[:-SAMPLE_SIZE] = buffer[SAMPLE_SIZE:]
        new[-SAMPLE_SIZE:] = self._measure(context)
        discrete_state.get_mutable_vector(self._buffer).SetFromVector(new)

    def _oldest(self, context) -> np.ndarray:
        return context.get_discrete_state(self._buffer).value()[:SAMPLE_SIZE]

    def _calc_X_SV(self, context, output):
        sample = self._oldest(context)
        X_WV = RigidTransform(RotationMatrix(_orthonormal(sample[_R].reshape(3, 3))),
                              sample[_P])
        output.set_value(self._X_SW @ X_WV)

    def _calc_pose_error(self, context, output: BasicVector):
        sample = self._oldest(context)
        output.SetFromVector(pose_error(sample[_P], sample[_R].reshape(3, 3), self._X_WS))


def _orthonormal(R: np.ndarray) -> np.ndarray:
    """Nearest rotation matrix (guards the 9 stored numbers against round-off)."""
    U, _, Vt = np.linalg.svd(R)
    return U @ Vt


class StationMove(LeafSystem):
    """The pose error from a station that moves: S' = S translated by d (W), same attitude.

    Between the navigation and the stabiliser: a path may ask the vehicle to hover
    elsewhere (``paths[i].station_offset_W_m``), and the trajectory plays the move as
    ``station_offset_W`` d(t) with its rate ḋ. With θ the rotation vector of R_SV and
    p = R_WVᵀ (p_WV − p_WS), the error from S' is [θ; p − R_WVᵀ d], R_WV = R_WS exp(θ);
    the velocity is given relative to the moving set point, [ω; v − R_WVᵀ ḋ], so the
    stabiliser's damping does not brake the move (and its disturbance observer, reading
    the relative momentum, feeds the move's acceleration forward).

    Input ports:
      pose_error_V (6,)         [θ; p] from the station S (``Navigation``'s, or a filter's)
      V_V_measured (6,)         [ω; v] of V in V [rad/s, m/s]
      station_offset_W (3,)     optional: d [m] (unconnected: 0, the outputs are the inputs)
      station_velocity_W (3,)   optional: ḋ [m/s] (unconnected: 0)
    Output ports:
      pose_error_V (6,)         [θ; p − R_WVᵀ d] from S'
      V_V_measured (6,)         [ω; v − R_WVᵀ ḋ]
    """

    def __init__(self, X_WS: RigidTransform):
        super().__init__()
        self._R_WS = X_WS.rotation().matrix().copy()
        self._error = self.DeclareVectorInputPort("pose_error_V", 6)
        self._velocity = self.DeclareVectorInputPort("V_V_measured", 6)
        self._offset = self.DeclareVectorInputPort("station_offset_W", 3)
        self._rate = self.DeclareVectorInputPort("station_velocity_W", 3)
        self.DeclareVectorOutputPort("pose_error_V", 6, self._calc_error)
        self.DeclareVectorOutputPort("V_V_measured", 6, self._calc_velocity)

    def _R_VW(self, theta: np.ndarray) -> np.ndarray:
        angle = float(np.linalg.norm(theta))
        R_SV = (RotationMatrix(AngleAxis(angle, theta / angle)).matrix() if angle > 1e-12
                else np.eye(3))
        return (self._R_WS @ R_SV).T

    def _calc_error(self, context, output: BasicVector) -> None:
        error = self._error.Eval(context)
        if not self._offset.HasValue(context):
            output.SetFromVector(error)
            return
        d = self._offset.Eval(context)
        output.SetFromVector(np.concatenate([error[:3],
                                             error[3:] - self._R_VW(error[:3]) @ d]))

    def _calc_velocity(self, context, output: BasicVector) -> None:
        V = self._velocity.Eval(context)
        if not self._rate.HasValue(context):
            output.SetFromVector(V)
            return
        d_dot = self._rate.Eval(context)
        R_VW = self._R_VW(self._error.Eval(context)[:3])
        output.SetFromVector(np.concatenate([V[:3], V[3:] - R_VW @ d_dot]))
