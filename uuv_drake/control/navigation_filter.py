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

The filter updates once per navigation sample, ``update_offset_s`` after the
navigation's own update (so it reads the new sample); its outputs are functions
of time between updates (the dead reckoning), with the navigation's port names,
so either can feed the arm controller and the stabiliser.
"""


import dataclasses

import numpy as np
import scipy.linalg
from pydrake.systems.framework import BasicVector, LeafSystem

from uuv_drake.control.navigation import NavigationConfig, delay_samples, pose_error
from uuv_drake.geometry import so3_exp, so3_log

__all__ = ["NavigationFilter", "NavigationFilterConfig", "steady_state_gain"]

# State layout: p_WV (3), v_W (3), R_WV row-major (9), ω_W (3), t_s (1).
_P, _VEL, _R, _W, _T = slice(0, 3), slice(3, 6), slice(6, 15), slice(15, 18), 18
STATE_SIZE = 19


@dataclasses.dataclass
class NavigationFilterConfig:
    """Delay-compensating Kalman filter on the navigation samples (off by default)."""

    enabled: bool = False
    feed_arm_controller: bool = True
    """The arm controller's double correction uses the filtered pose."""
    feed_stabiliser: bool = False
    """The stabiliser's pose error and velocity come from the filter too."""
    acceleration_noise_mps2: float = 0.01
    """The process model: σ of the vehicle's linear acceleration per axis, averaged over
    a navigation period (white) [m/s²]. Larger: the estimate follows the measurements
    more closely (less lag, more noise)."""
    angular_acceleration_noise_radps2: float = 0.05
    """σ of the vehicle's angular acceleration per axis, likewise [rad/s²]."""
    filter_attitude: bool = True
    """False: only the position and linear velocity are filtered; the attitude and the
    angular velocity pass through as the navigation gives them."""
    predict_through_delay: bool = True
    """Dead-reckon the estimate from the sample's time to the present; false: output
    the filtered estimate at the sample's time (noise reduction only)."""
    update_offset_s: float = 1e-3
    """The filter's update runs this long after each navigation update [s]."""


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
        self._sample_age_s = delay_samples(navigation) * self._period_s + config.update_offset_s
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
            period_sec=self._period_s, offset_sec=config.update_offset_s, update=self._update)

        ticket = {self.discrete_state_ticket(self._state), self.time_ticket()}
        if not config.filter_attitude:  # the attitude comes straight from the inputs
            ticket.add(self.all_input_ports_ticket())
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
        dt = context.get_time() - x[_T] if self._config.predict_through_delay else 0.0
        p = x[_P] + dt * x[_VEL]
        if not self._config.filter_attitude:
            _, R_m, w_m, _ = self._measurement(context)
            return p, R_m, w_m, x[_VEL]
        return p, so3_exp(dt * x[_W]) @ x[_R].reshape(3, 3), x[_W], x[_VEL]

    def _calc_V_V(self, context, output):
        _, R, w_W, v_W = self._now(context)
        output.SetFromVector(np.concatenate([R.T @ w_W, R.T @ v_W]))

    def _calc_pose_error(self, context, output):
        p, R, _, _ = self._now(context)
        output.SetFromVector(pose_error(p, R, self._X_WS))
