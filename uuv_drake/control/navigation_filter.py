"""Navigation filter: the vehicle's pose now, from the delayed, noisy navigation samples.

The navigation (``control/navigation.py``) releases, every T = 1/update_rate_hz,
a sample of pose and velocity taken N·T earlier (the vision delay), each with
independent noise. Used raw, the double correction and the stabiliser see the
hull where it was 0.1–0.2 s ago, plus the noise; the arm controller's two
smoothing stages on top of that add their own lag (at 1 Hz the correction lags
≈ 120°, so above ≈ 0.4 Hz it adds about as much tool motion as it removes).

This filter is what the vehicle's computer would run instead: per axis of W, a
steady-state Kalman filter on [position, velocity] (and on [attitude angle,
angular velocity], as a multiplicative error on R_WV) with a white-acceleration
process model, fusing *both* the measured pose and the measured velocity of each
sample, and then dead-reckoning the estimate through the delay to the present:

    predict   x⁻ = F x̂,  F = [[1, T], [0, 1]]
    correct   x̂ = x⁻ + K (z − x⁻),  z = [pose, velocity] of the sample
    output    p(t) = p̂ + v̂ (t − t_s),  R(t) = exp([ω̂ (t − t_s)]×) R̂

with t_s the time the latest sample was taken and K the steady-state gain of
the discrete Riccati equation for the configured process and measurement noise
(:func:`steady_state_gain`). A noise-free constant-velocity motion is then
reproduced exactly, delay and all; the noise is averaged with the velocities
carrying the estimate between samples, so it costs no lag.

The filter updates once per navigation sample, ``UPDATE_OFFSET_s`` (1 ms) after the
navigation's own update (so it reads the new sample); its outputs are functions
of time between updates (the dead reckoning), with the navigation's port names,
so either can feed the arm controller and the stabiliser.
"""


import dataclasses
import functools

import numpy as np
import scipy.linalg
from pydrake.systems.framework import BasicVector, LeafSystem

from uuv_drake.control.navigation import NavigationConfig, delay_samples, pose_error
from uuv_drake.geometry import so3_exp, so3_log
from uuv_drake.schema import param

__all__ = ["InertialNavigationFilter", "NavigationFilter", "NavigationFilterConfig",
           "attitude_gain", "steady_state_gain"]

# State layout: p_WV (3), v_W (3), R_WV row-major (9), ω_W (3), t_s (1).
_P, _VEL, _R, _W, _T = slice(0, 3), slice(3, 6), slice(6, 15), slice(15, 18), 18
STATE_SIZE = 19


UPDATE_OFFSET_s = 1e-3
"""The filter's correction runs this long after each navigation update [s] (one IMU
period: the navigation's sample is in by then)."""


@dataclasses.dataclass
class NavigationFilterConfig:
    """The vehicle's own pose estimate (off by default): by default an INS on the hull's
    IMU feeding the stabiliser and the double correction along the tool axis."""

    enabled: bool = param(False)
    feed_arm_controller_axial: bool = param(True)
    """The double correction along the tool axis only uses the filtered pose (the arm
    controller's ``p_WV_axial`` / ``R_WV_axial``); across it, the raw navigation's.
    Along a, where the contact is stiff (~75 N/mm), the
    filter's timeliness is what the force needs; across it the tool is held by static
    friction while the force builds, and the inertial filter's slow (seconds) error
    of a few tenths of a mm loads it sideways until it slips, where the raw samples'
    fast noise averages out (docs/tuning.md, ``navigation_filter``)."""
    feed_stabiliser: bool = param(True)
    """The stabiliser's pose error and velocity come from the filter too."""
    acceleration_noise_mps2: float = param(0.01, "m/s²", gt=0)
    """The process model: σ of the vehicle's linear acceleration per axis, averaged over
    a navigation period (white) [m/s²]. Larger: the estimate follows the measurements
    more closely (less lag, more noise)."""
    angular_acceleration_noise_radps2: float = param(0.05, "rad/s²", gt=0)
    """σ of the vehicle's angular acceleration per axis, likewise [rad/s²]."""
    imu: bool = param(True)
    """Inertial aiding (:class:`InertialNavigationFilter`): an IMU on the hull (gyro and
    accelerometer, resolved in W) carries the estimate between the samples and through
    the delay, in place of the constant-velocity model; the acceleration and rate noise
    settings above are then unused."""
    imu_period_s: float = param(1e-3, "s", gt=0)
    """IMU sample period [s] (a multiple of the navigation period divides by it)."""
    gyro_noise_radps: float = param(2e-3, "rad/s", ge=0)
    """σ of the gyro's white noise per sample, per axis [rad/s] (a MEMS gyro of
    0.005 °/s/√Hz sampled at 1 kHz)."""
    accelerometer_noise_mps2: float = param(0.02, "m/s²", ge=0)
    """σ of the accelerometer's white noise per sample, per axis [m/s²] (100 µg/√Hz at
    1 kHz). Biases are not modelled (an INS estimates them over minutes)."""


def steady_state_gain(period_s: float, measurement_sigma: float, rate_sigma: float,
                      acceleration_sigma: float) -> np.ndarray:
    """Steady-state Kalman gain K (2×2) of one axis [x, ẋ] measured in both.

    Process: x_{k+1} = F x_k + w_k, F = [[1, T], [0, 1]], w_k the effect over one period
    of a continuous white acceleration whose mean over a period has σ
    ``acceleration_sigma`` (spectral density q = σ² T; Q = q [[T³/3, T²/2], [T²/2, T]]);
    measurement z = x + n, n white with σ (``measurement_sigma``, ``rate_sigma``). A
    zero σ is replaced by a tiny one (the gain then trusts that measurement fully)."""
    T = float(period_s)
    F = np.array([[1.0, T], [0.0, 1.0]])
    q = acceleration_sigma**2 * T
    Q = q * np.array([[T**3 / 3.0, T**2 / 2.0], [T**2 / 2.0, T]])
    R = np.diag(np.maximum([measurement_sigma, rate_sigma], 1e-9) ** 2)
    P = scipy.linalg.solve_discrete_are(F.T, np.eye(2), Q, R)  # prior covariance
    return P @ np.linalg.inv(P + R)


def attitude_gain(period_s: float, measurement_sigma: float, rate_sigma: float,
                  rate_period_s: float) -> float:
    """Steady-state Kalman gain of one attitude axis propagated by a gyro and measured
    every ``period_s`` with σ ``measurement_sigma`` [rad]: the gyro's white noise (σ
    ``rate_sigma`` per sample of ``rate_period_s``) makes the angle a random walk of
    variance Q = σ² h T per period; the prior variance solves P² = Q (P + R)."""
    Q = rate_sigma**2 * rate_period_s * period_s
    R = max(measurement_sigma, 1e-9) ** 2
    P = 0.5 * (Q + np.sqrt(Q * Q + 4.0 * Q * R))
    return float(P / (P + R))


class NavigationFilter(LeafSystem):
    """The vehicle's pose and velocity now, from the navigation's delayed samples.

    Constructor:
      X_WS: station-keeping pose S in W (for ``pose_error_V``).
      navigation: the NavigationConfig of the navigation it filters (rate, delay, noise).
      config: NavigationFilterConfig.

    Input ports (the Navigation's outputs of the same names):
      p_WV_measured (3,), R_WV_measured (9,), V_V_measured (6,)
    Output ports (as the Navigation's, now estimated for the present time):
      p_WV_measured (3,)   position of V in W [m]
      R_WV_measured (9,)   R_WV, row-major
      V_V_measured (6,)    [ω; v] of V in W, expressed in V [rad/s, m/s]
      pose_error_V (6,)    [θ of R_SV [rad]; p_SV in V [m]]
    """

    def __init__(self, X_WS, navigation: NavigationConfig, config: NavigationFilterConfig):
        super().__init__()
        self._X_WS = X_WS
        self._config = config
        self._period_s = 1.0 / navigation.update_rate_hz
        # Age of the sample the navigation shows at this filter's update.
        self._sample_age_s = delay_samples(navigation) * self._period_s + UPDATE_OFFSET_s
        self._K_linear = steady_state_gain(self._period_s, navigation.position_noise_m,
                                           navigation.linear_velocity_noise_mps,
                                           config.acceleration_noise_mps2)
        self._K_angular = steady_state_gain(self._period_s, navigation.attitude_noise_rad,
                                            navigation.angular_velocity_noise_radps,
                                            config.angular_acceleration_noise_radps2)

        self._p_in = self.DeclareVectorInputPort("p_WV_measured", 3)
        self._R_in = self.DeclareVectorInputPort("R_WV_measured", 9)
        self._V_in = self.DeclareVectorInputPort("V_V_measured", 6)

        initial = np.zeros(STATE_SIZE)
        initial[_P] = X_WS.translation()
        initial[_R] = X_WS.rotation().matrix().reshape(9)
        self._state = self.DeclareDiscreteState(BasicVector(initial))
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=self._period_s, offset_sec=UPDATE_OFFSET_s, update=self._update)

        ticket = {self.discrete_state_ticket(self._state), self.time_ticket()}
        self.DeclareVectorOutputPort("p_WV_measured", 3,
                                     lambda c, o: o.SetFromVector(self._now(c)[0]),
                                     prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort("R_WV_measured", 9,
                                     lambda c, o: o.SetFromVector(self._now(c)[1].reshape(9)),
                                     prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort("V_V_measured", 6, self._calc_V_V,
                                     prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort("pose_error_V", 6, self._calc_pose_error,
                                     prerequisites_of_calc=ticket)

    def _measurement(self, context):
        p = self._p_in.Eval(context)
        R = self._R_in.Eval(context).reshape(3, 3)
        V_V = self._V_in.Eval(context)
        return p, R, R @ V_V[:3], R @ V_V[3:]

    def _initialize(self, context, discrete_state):
        p, R, w_W, v_W = self._measurement(context)
        state = np.empty(STATE_SIZE)
        state[_P], state[_VEL], state[_R], state[_W] = p, v_W, R.reshape(9), w_W
        state[_T] = context.get_time()  # the navigation starts filled with a sample of now
        discrete_state.get_mutable_vector(self._state).SetFromVector(state)

    def _update(self, context, discrete_state):
        x = context.get_discrete_state(self._state).value()
        T = self._period_s
        p_m, R_m, w_m, v_m = self._measurement(context)
        # Predict one period.
        p, v = x[_P] + T * x[_VEL], x[_VEL]
        R, w = so3_exp(T * x[_W]) @ x[_R].reshape(3, 3), x[_W]
        # Correct with the sample (pose and velocity).
        Kl, Ka = self._K_linear, self._K_angular
        dp, dv = p_m - p, v_m - v
        dtheta, dw = so3_log(R_m @ R.T), w_m - w
        new = np.empty(STATE_SIZE)
        new[_P] = p + Kl[0, 0] * dp + Kl[0, 1] * dv
        new[_VEL] = v + Kl[1, 0] * dp + Kl[1, 1] * dv
        new[_R] = (so3_exp(Ka[0, 0] * dtheta + Ka[0, 1] * dw) @ R).reshape(9)
        new[_W] = w + Ka[1, 0] * dtheta + Ka[1, 1] * dw
        new[_T] = context.get_time() - self._sample_age_s
        discrete_state.get_mutable_vector(self._state).SetFromVector(new)

    def _now(self, context):
        """(p_WV, R_WV, ω_W, v_W) estimated at the context's time."""
        x = context.get_discrete_state(self._state).value()
        dt = context.get_time() - x[_T]
        p = x[_P] + dt * x[_VEL]
        return p, so3_exp(dt * x[_W]) @ x[_R].reshape(3, 3), x[_W], x[_VEL]

    def _calc_V_V(self, context, output):
        _, R, w_W, v_W = self._now(context)
        output.SetFromVector(np.concatenate([R.T @ w_W, R.T @ v_W]))

    def _calc_pose_error(self, context, output):
        p, R, _, _ = self._now(context)
        output.SetFromVector(pose_error(p, R, self._X_WS))


# InertialNavigationFilter state: the estimate at the latest sample's time (p, v, R, t_s),
# the present estimate (p, v, R), the latest IMU sample (ω_W, a_W), then the ring of
# IMU samples (slot = step mod ring size).
_S_P, _S_V, _S_R, _S_T = slice(0, 3), slice(3, 6), slice(6, 15), 15
_N_P, _N_V, _N_R = slice(16, 19), slice(19, 22), slice(22, 31)
_IMU = slice(31, 37)
_RING = 37


_NOISE_BLOCK = 1024


@functools.lru_cache(maxsize=2)
def _imu_noise_block(seed: int, block: int) -> np.ndarray:
    """Standard-normal noise [gyro (3), accelerometer (3)] of the IMU samples
    block·1024 … block·1024 + 1023, drawn keyed by (seed, block) (read-only; cached: one
    generator per 1024 samples)."""
    noise = np.random.default_rng([seed, 7, block]).standard_normal((_NOISE_BLOCK, 6))
    noise.flags.writeable = False
    return noise


class InertialNavigationFilter(LeafSystem):
    """The vehicle's pose now, from the navigation's delayed samples and an IMU.

    What a vehicle's INS does with its DVL / vision fixes: between and after the
    samples the estimate is carried by the IMU (strapdown, resolved in W; gyro and
    accelerometer with white noise, no bias), and each sample corrects it *at the
    time it was taken*, the correction then carried to the present through the IMU
    samples since (kept in a ring). Per axis the correction is a steady-state Kalman
    gain: [position, velocity] with the accelerometer's noise as the process
    (:func:`steady_state_gain`), the attitude with the gyro's (:func:`attitude_gain`).
    Unlike :class:`NavigationFilter`'s constant-velocity model, the prediction through
    the delay knows the hull's accelerations, so the samples can be weighted lightly
    (their noise averaged over many) without the estimate lagging.

    The IMU is modelled here: the inputs are the hull's true rate and acceleration
    (from the plant), the filter adds the sensor noise (seeded).

    Input ports:
      p_WV_measured (3,), R_WV_measured (9,), V_V_measured (6,)   the navigation's
      vehicle_state (7 + 6,)      the hull's true floating-joint state [q; ω_W; v_W] (the
                                  plant's state of the vehicle instance; velocities last)
      vehicle_acceleration (6,)   its true [α_W; a_W] (the plant's vehicle accelerations)
    Output ports (the Navigation's names, estimated for the present):
      p_WV_measured (3,), R_WV_measured (9,), V_V_measured (6,) [ω from the gyro; v],
      pose_error_V (6,)
      imu_acceleration_W (6,)     [0; a_W measured]: what the IMU tells the force
                                  estimator of the hull's acceleration (the angular
                                  acceleration is not measured: zero)
    """

    def __init__(self, X_WS, navigation: NavigationConfig, config: NavigationFilterConfig,
                 seed: int = 0, vehicle_state_size: int = 13):
        super().__init__()
        self._X_WS = X_WS
        self._config = config
        self._seed = int(seed)
        self._h = float(config.imu_period_s)
        self._T = 1.0 / navigation.update_rate_hz
        self._steps_per_sample = round(self._T / self._h)
        self._offset_steps = round(UPDATE_OFFSET_s / self._h)
        self._delay_steps = delay_samples(navigation) * self._steps_per_sample
        # The ring reaches back from the present to the previous sample's time.
        self._ring = self._delay_steps + self._steps_per_sample + self._offset_steps + 2
        self._K_linear = steady_state_gain(
            self._T, navigation.position_noise_m, navigation.linear_velocity_noise_mps,
            config.accelerometer_noise_mps2 * np.sqrt(self._h / self._T))
        self._K_attitude = attitude_gain(self._T, navigation.attitude_noise_rad,
                                         config.gyro_noise_radps, self._h)
        self._noise_sigma = np.concatenate([np.full(3, config.gyro_noise_radps),
                                            np.full(3, config.accelerometer_noise_mps2)])

        self._p_in = self.DeclareVectorInputPort("p_WV_measured", 3)
        self._R_in = self.DeclareVectorInputPort("R_WV_measured", 9)
        self._V_in = self.DeclareVectorInputPort("V_V_measured", 6)
        self._velocity_in = self.DeclareVectorInputPort("vehicle_state", vehicle_state_size)
        self._acceleration_in = self.DeclareVectorInputPort("vehicle_acceleration", 6)

        size = _RING + 6 * self._ring
        initial = np.zeros(size)
        for sl_p, sl_r in ((_S_P, _S_R), (_N_P, _N_R)):
            initial[sl_p] = X_WS.translation()
            initial[sl_r] = X_WS.rotation().matrix().reshape(9)
        self._state = self.DeclareDiscreteState(BasicVector(initial))
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        self.DeclarePeriodicDiscreteUpdateEvent(period_sec=self._h, offset_sec=0.0,
                                                update=self._update)
        ticket = {self.discrete_state_ticket(self._state)}
        self.DeclareVectorOutputPort(
            "p_WV_measured", 3, lambda c, o: o.SetFromVector(self._x(c)[_N_P]),
            prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort(
            "R_WV_measured", 9, lambda c, o: o.SetFromVector(self._x(c)[_N_R]),
            prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort("V_V_measured", 6, self._calc_V_V,
                                     prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort("pose_error_V", 6, self._calc_pose_error,
                                     prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort("imu_acceleration_W", 6, self._calc_acceleration,
                                     prerequisites_of_calc=ticket)

    def _x(self, context) -> np.ndarray:
        return context.get_discrete_state(self._state).value()

    def _noise(self, step: int) -> np.ndarray:
        """The IMU's noise on sample ``step``: a pure function of (seed, step)."""
        block, offset = divmod(step, _NOISE_BLOCK)
        return _imu_noise_block(self._seed, block)[offset] * self._noise_sigma

    def _initialize(self, context, discrete_state):
        x = np.array(self._x(context))
        p = self._p_in.Eval(context)
        R = self._R_in.Eval(context).reshape(3, 3)
        v = R @ self._V_in.Eval(context)[3:]
        for sl_p, sl_v, sl_r in ((_S_P, _S_V, _S_R), (_N_P, _N_V, _N_R)):
            x[sl_p], x[sl_v], x[sl_r] = p, v, R.reshape(9)
        x[_S_T] = context.get_time()
        x[_IMU] = 0.0
        x[_RING:] = 0.0
        discrete_state.get_mutable_vector(self._state).SetFromVector(x)

    def _propagate(self, p, v, R, samples: np.ndarray):
        """(p, v, R) carried through IMU samples (m, 6) [ω_W; a_W], oldest first."""
        m, h = len(samples), self._h
        if m == 0:
            return p, v, R
        if m == 1:  # every step: the same sums without the array bookkeeping
            a = samples[0, 3:]
            return (p + h * v + (0.5 * h * h) * a, v + h * a,
                    so3_exp(h * samples[0, :3]) @ R)
        a = samples[:, 3:]
        weights = (m - np.arange(m) - 0.5) * h * h
        p = p + m * h * v + weights @ a
        v = v + h * a.sum(axis=0)
        R = so3_exp(h * samples[:, :3].sum(axis=0)) @ R
        return p, v, R

    def _ring_samples(self, x: np.ndarray, first: int, last: int) -> np.ndarray:
        """The IMU samples of steps first..last (inclusive), oldest first (6 columns)."""
        ring = x[_RING:_RING + 6 * self._ring].reshape(self._ring, 6)
        return ring[np.arange(first, last + 1) % self._ring]

    def _update(self, context, discrete_state):
        x = np.array(self._x(context))
        h = self._h
        step = round(context.get_time() / h)
        noise = self._noise(step)
        imu = self._velocity_in.Eval(context)[-6:].copy()
        imu[:3] += noise[:3]
        imu[3:] = self._acceleration_in.Eval(context)[3:] + noise[3:]
        slot = _RING + 6 * (step % self._ring)
        x[slot:slot + 6] = imu
        x[_IMU] = imu
        # The present, one IMU sample on.
        p, v, R = self._propagate(x[_N_P], x[_N_V], x[_N_R].reshape(3, 3), imu[None, :])
        sample_step = step - self._delay_steps - self._offset_steps
        old_step = round(x[_S_T] / h)
        if step % self._steps_per_sample == self._offset_steps and sample_step >= old_step:
            # A new navigation sample, taken at sample_step: carry the sample-time
            # estimate there, correct it, and carry it to the present.
            p_s, v_s, R_s = self._propagate(
                x[_S_P], x[_S_V], x[_S_R].reshape(3, 3),
                self._ring_samples(x, old_step + 1, sample_step))
            p_m = self._p_in.Eval(context)
            R_m = self._R_in.Eval(context).reshape(3, 3)
            v_m = R_m @ self._V_in.Eval(context)[3:]
            K, k_att = self._K_linear, self._K_attitude
            dp, dv = p_m - p_s, v_m - v_s
            p_s, v_s = p_s + K[0, 0] * dp + K[0, 1] * dv, v_s + K[1, 0] * dp + K[1, 1] * dv
            R_s = so3_exp(k_att * so3_log(R_m @ R_s.T)) @ R_s
            U, _, Vt = np.linalg.svd(R_s)  # keep it a rotation
            R_s = U @ Vt
            x[_S_P], x[_S_V], x[_S_R] = p_s, v_s, R_s.reshape(9)
            x[_S_T] = sample_step * h
            p, v, R = self._propagate(p_s, v_s, R_s,
                                      self._ring_samples(x, sample_step + 1, step))
        x[_N_P], x[_N_V], x[_N_R] = p, v, R.reshape(9)
        discrete_state.get_mutable_vector(self._state).SetFromVector(x)

    def _calc_V_V(self, context, output):
        x = self._x(context)
        R = x[_N_R].reshape(3, 3)
        output.SetFromVector(np.concatenate([R.T @ x[_IMU][:3], R.T @ x[_N_V]]))

    def _calc_pose_error(self, context, output):
        x = self._x(context)
        output.SetFromVector(pose_error(x[_N_P], x[_N_R].reshape(3, 3), self._X_WS))

    def _calc_acceleration(self, context, output):
        out = np.zeros(6)
        out[3:] = self._x(context)[_IMU][3:]
        output.SetFromVector(out)
