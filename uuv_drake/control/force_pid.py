"""PID force loop: the extra tool displacement k along the approach direction a_j.

The paper's stage three: the difference F*_imp - F_imp between the set and the
estimated force of the tool on the object, taken along the approach direction
a_j (the direction the tool presses into the surface), drives a PID whose
output is the extra displacement k of the tool along a_j, toward the surface
when pushing too lightly (k grows), away when too hard. The arm controller
adds k a_j to the tool's path point.

Details a real loop needs:

* derivative on the measurement (no kick at setpoint steps), first-order filtered;
* anti-windup by clamping: whenever k is held at its range limit or at the
  rate limit and the error would push it further, the integrator stops and
  tracks the limited output (so it never holds more than k itself);
* a rate limit on k (the arm is asked for no faster correction than this);
* a second integrator (``double_integral_corner_rad_per_s``): where the real
  surface leaves the planned one at a steady rate (the tool climbing onto a fouling
  patch), a PI lags it by rate / ki; the type-2 loop does not;
* below ``min_active_setpoint_N`` (approach, retract) the loop is idle: the
  integrator resets and k returns to zero. A positive k (the target beyond the
  planned surface) goes back at once at the rate limit: that is away from the
  surface. A negative k (left by the release, which backs the tool off until the
  force is gone) is held for ``ForcePidSettings.idle_hold_s`` and then returned at
  ``idle_return_rate_mps``, slower than the retract moves away: returning it at
  once would throw the tool back into the surface it has just left;
* the force measured (``friction_cone``): the paper's F_imp along a_j
  (``friction_cone: false``), or, while the tool slides, the normal reaction from the
  friction cone, |F| / sqrt(1 + μ̂²), which the friction does not leak into where the
  real surface turns away from the planned a_j (:func:`friction_cone_measure`); with
  ``sliding_speed_mps`` the path's speed (input ``path_speed_mps``) keeps a tool that
  has been seen sliding on the cone while the path moves;
* ``force_reached`` is 1 once |error| < ``reached_band_fraction`` x setpoint has
  held for ``reached_hold_s``, and stays latched until the setpoint changes
  (a new segment: 60 -> 90 N re-qualifies) or the loop goes idle. Latching keeps
  a transient dip during motion from stopping the trajectory that waits on it.

The step is the pure function :func:`force_pid_step` on a (8,) state vector
(:data:`ForcePidState` names its elements); :class:`ForcePid` is the 1 kHz
discrete LeafSystem around it, with the friction cone's memory named by
:data:`ForceMeasureState`.
"""


import dataclasses

import numpy as np
from pydrake.common.containers import namedview
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem

from uuv_drake.schema import param


@dataclasses.dataclass
class ForcePidConfig:
    """Gains and limits of the force loop (force error [N] -> displacement k [m])."""

    kp_m_per_N: float = param(1e-5, "m/N", ge=0)
    """Proportional gain [m/N]; small, so that little of the estimate's noise reaches k."""
    ki_m_per_Ns: float = param(4e-3, "m/(N·s)", ge=0)
    """Integral gain [m/(N s)]; with an environment of stiffness k_env the loop's time
    constant is about 1 / (k_env ki), and it tracks a ramp of the surface with an error
    of about (rate / ki) N. Higher, the loop limit-cycles against the estimate's lag."""
    kd_m_s_per_N: float = param(1e-7, "m·s/N", ge=0)
    """Derivative gain, on the measured force [m s/N]: damps the tool-on-surface contact
    mode (22-26 Hz) that a stronger integral would excite."""
    double_integral_corner_rad_per_s: float = param(3.5, "rad/s", ge=0)
    """A second integrator, on the integral part of k, with this corner ω₂ (k gains
    ki ω₂ ∬e: a type-2 loop, which follows a ramp of the surface with no steady error,
    where the PI lags it by (rate / ki) N) [rad/s]; 0: PID only. Keep ω₂ well under
    the loop's crossover (its phase cost there is atan(ω₂ / ω_c))."""
    derivative_filter_s: float = param(0.01, "s", ge=0)
    """Time constant of the first-order filter on the force's derivative [s]."""
    k_min_m: float = param(-0.05, "m", le=0)
    """Lower limit of k (away from the surface) [m]."""
    k_max_m: float = param(0.05, "m", ge=0)
    """Upper limit of k (into the surface) [m]."""
    k_rate_limit_mps: float = param(0.05, "m/s", gt=0)
    """Largest |dk/dt| [m/s]."""
    min_active_setpoint_N: float = param(1.0, "N", ge=0)
    """Setpoints below this mean 'no contact wanted': the loop idles [N]."""
    reached_band_fraction: float = param(0.05, "", gt=0)
    """force_reached band: |error| < this x setpoint [-]."""
    reached_hold_s: float = param(0.5, "s", ge=0)
    """force_reached needs the error in band this long [s]."""
    friction_cone: bool = param(True)
    """Measure the normal force from the contact force's magnitude while the tool slides:
    N = |F| / sqrt(1 + μ̂²) (Coulomb: the friction μN is orthogonal to N, whatever the
    real normal's direction), instead of the force along a_j. Along a_j, where the real
    surface turns away from the planned a_j by θ (a fouling edge, a dent), the friction
    leaks in as ±μN sin θ. Sliding is told from the force itself (the tangential/along-a
    ratio near μ̂): pressing still, static friction is below μN and the force along a_j
    is measured (see :func:`friction_cone_measure`)."""
    friction_coefficient_prior: float = param(0.3, "", ge=0)
    """μ̂ at the start: the tool-on-object friction coefficient expected [-]. μ̂ is kept
    from one contact to the next (the same tool on the same object). The trajectory's
    expected contact force (the stabiliser's feed-forward) uses it too."""
    sliding_speed_mps: float = param(0.01, "m/s", ge=0)
    """With the friction cone: while the path runs at least this fast (the
    ``path_speed_mps`` input) and the force has shown the tool sliding once since it
    got that fast, the tool is taken as sliding (weight 1) whatever the force's ratio
    says [m/s]; 0: from the ratio alone. Where the real surface turns away from a_j by
    θ, the ratio is (μ ∓ tan θ)/(1 ± μ tan θ) on one side of the turn (at 9° below the
    band): from the ratio alone the measure would fall back to the force along a_j on a
    sliding tool."""


@dataclasses.dataclass(frozen=True)
class ForcePidSettings:
    """The force loop's idle behaviour and the friction cone's adaptation: constants of
    the method, not of an experiment (a scenario does not set them)."""

    idle_hold_s: float = 1.0
    """When the loop goes idle, a negative k (toward −a, off the surface) is held this
    long before it returns to zero [s]."""
    idle_return_rate_mps: float = 0.002
    """Rate at which a negative k returns to zero once idle (toward the surface) [m/s];
    below the trajectory's retract speed."""
    friction_adaptation_time_s: float = 3.0
    """Time constant of μ̂'s adaptation toward the measured tangential/along-a ratio while
    sliding (scaled by the sliding weight) in firm contact (the force along a_j at least
    half the setpoint) [s]; 0: μ̂ stays at the prior."""
    sliding_ratio_low: float = 0.6
    sliding_ratio_high: float = 0.85
    """The friction-cone measure's weight w ramps from 0 to 1 as the tangential/along-a
    ratio goes from low·μ̂ to high·μ̂ [-]; μ̂ adapts at the rate w."""


FORCE_PID_SETTINGS = ForcePidSettings()
"""The defaults, which the diagram uses."""


def friction_cone_measure(
    F_W: np.ndarray, a_W: np.ndarray, mu_hat: float, ratio_low: float, ratio_high: float,
    sliding: bool = False,
) -> tuple[float, float, float]:
    """(measured normal force [N], tangential/along-a ratio [-], sliding weight w [-]) of
    the force F_W of the tool on the object, a_W the unit approach direction.

    F_a = F·a; ratio r = |F − F_a a| / F_a. Sliding (r near μ̂), the friction is μN and
    orthogonal to the normal reaction N, so |F| = N sqrt(1 + μ²) whatever the real
    normal's direction: the measure is w |F| / sqrt(1 + μ̂²) + (1 − w) F_a with
    w = clip((r/μ̂ − low) / (high − low), 0, 1). Sticking (r below low·μ̂), or not
    pressing (F_a ≤ 0), it is F_a. ``sliding``: the tool is known to slide; w = 1.
    """
    along_a = float(F_W @ a_W)
    if along_a <= 0.0 or mu_hat <= 0.0:
        return along_a, 0.0, 0.0
    tangential = F_W - along_a * a_W
    ratio = float(np.sqrt(tangential @ tangential)) / along_a
    w = 1.0 if sliding else min(max((ratio / mu_hat - ratio_low) / (ratio_high - ratio_low),
                                    0.0), 1.0)
    if w == 0.0:
        return along_a, ratio, 0.0
    cone = float(np.sqrt(F_W @ F_W)) / np.sqrt(1.0 + mu_hat * mu_hat)
    return w * cone + (1.0 - w) * along_a, ratio, w


ForcePidState = namedview(
    "ForcePidState",
    ["k", "integral", "force_previous", "derivative", "time_in_band", "reached", "setpoint",
     "integral2"],
)
"""Names of the (8,) state vector of :func:`force_pid_step`: k [m], integral part of k
[m], last force [N], filtered dF/dt [N/s], time in band [s], reached latch (0/1),
setpoint of the current segment [N], double-integral part of k [m]."""


ForceMeasureState = namedview("ForceMeasureState", ["force", "mu_hat", "sliding"])
"""Names of the (3,) memory of :class:`ForcePid`'s force measure: the measured force
[N], μ̂ [-], the sliding latch (0/1)."""


def force_pid_initial_state() -> np.ndarray:
    """The idle state: k = 0, nothing integrated, not reached."""
    return np.zeros(len(ForcePidState.get_fields()))


def force_pid_step(
    x: np.ndarray, setpoint_N: float, force_N: float, config: ForcePidConfig,
    settings: ForcePidSettings = FORCE_PID_SETTINGS,
    period_s: float = 1e-3,
) -> np.ndarray:
    """One step of ``period_s``: state x -> next state (see :data:`ForcePidState`).

    Args:
      x: (8,) current state.
      setpoint_N: F*_imp along a_j [N] (>= 0: pressing).
      force_N: estimated F_imp along a_j [N] (force of the tool on the object).
      config: gains and limits.
      settings: the idle behaviour.
      period_s: the step [s] (in the diagram: the control cycle, ``arm_controller.period_s``).
    """
    # Plain floats: namedview access costs more than the arithmetic here.
    h = period_s
    (k_previous, integral, force_previous, derivative, time_in_band, reached, setpoint,
     integral2) = (float(value) for value in x)
    max_step = config.k_rate_limit_mps * h
    if setpoint_N < config.min_active_setpoint_N:
        # Idle: time_in_band counts the time since the loop went idle.
        idle_s = time_in_band + h if setpoint < config.min_active_setpoint_N else h
        if k_previous >= 0.0:  # back off the surface at once
            k = k_previous - min(k_previous, max_step)
        elif idle_s >= settings.idle_hold_s:  # toward the surface: late and slowly
            k = k_previous + min(-k_previous, settings.idle_return_rate_mps * h)
        else:
            k = k_previous
        return np.array([k, k, force_N, 0.0, idle_s, 0.0, setpoint_N, 0.0])
    if setpoint_N != setpoint:
        time_in_band, reached, setpoint = 0.0, 0.0, setpoint_N

    error = setpoint_N - force_N
    # Filtered derivative of the measured force (no derivative kick on setpoint steps).
    a = h / (config.derivative_filter_s + h)
    derivative += a * ((force_N - force_previous) / h - derivative)

    integral_new = integral + config.ki_m_per_Ns * error * h
    integral2_new = integral2 + config.double_integral_corner_rad_per_s * integral * h
    proportional_derivative = config.kp_m_per_N * error - config.kd_m_s_per_N * derivative
    k_wanted = proportional_derivative + integral_new + integral2_new
    k = min(max(k_wanted, k_previous - max_step), k_previous + max_step)
    k = min(max(k, config.k_min_m), config.k_max_m)
    # Clamping anti-windup: while a limit holds k back in the direction the error
    # pushes, the integrators stop and the first tracks the limited output instead.
    if k != k_wanted and (k_wanted - k) * error > 0.0:
        integral2_new = integral2
        integral_new = k - proportional_derivative - integral2_new

    if abs(error) < config.reached_band_fraction * setpoint_N:
        time_in_band += h
    else:
        time_in_band = 0.0
    if time_in_band >= config.reached_hold_s - 0.5 * h:
        reached = 1.0
    return np.array(
        [k, integral_new, force_N, derivative, time_in_band, reached, setpoint, integral2_new]
    )


class ForcePid(LeafSystem):
    """PID on the contact-force error along a_j; outputs the extra tool displacement k.

    Input ports:
      force_setpoint_N (1,)  F*_imp, set force of the tool on the object along a_j [N]
      F_W_estimated (3,)     estimated force of the tool on the object, world W [N]
      approach_W (3,)        unit approach direction a_j (into the surface), world W [-]
      path_speed_mps (1,)    speed of the path's point (``sliding_speed_mps``; optional:
                             unconnected reads 0, the tool taken as not moving) [m/s]
    Output ports:
      k_displacement_m (1,)  extra tool displacement along a_j (+: toward the surface) [m]
      force_reached (1,)     1 once |error| < band x setpoint for the hold time, latched
                             per setpoint (segment); 0 otherwise [-]
      force_measured_N (1,)  the force the loop regulates: F·a_j, or the friction-cone
                             measure (``friction_cone``) [N]
      friction_coefficient (1,) μ̂ (the prior unless ``friction_cone`` adapts it) [-]
    """

    def __init__(self, config: ForcePidConfig, settings: ForcePidSettings = FORCE_PID_SETTINGS,
                 period_s: float = 1e-3, offset_s: float = 0.0):
        super().__init__()
        self._period_s = period_s
        self._config = config
        self._settings = settings
        self._setpoint = self.DeclareVectorInputPort(name="force_setpoint_N", size=1)
        self._F_W = self.DeclareVectorInputPort(name="F_W_estimated", size=3)
        self._approach = self.DeclareVectorInputPort(name="approach_W", size=3)
        self._speed = self.DeclareVectorInputPort(name="path_speed_mps", size=1)
        self._state = self.DeclareDiscreteState(force_pid_initial_state())
        measure = ForceMeasureState(np.zeros(len(ForceMeasureState.get_fields())))
        measure.mu_hat = config.friction_coefficient_prior
        self._measure = self.DeclareDiscreteState(measure[:])
        tau = settings.friction_adaptation_time_s
        self._mu_alpha = 0.0 if tau <= 0 else 1.0 - np.exp(-period_s / tau)
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=period_s, offset_sec=offset_s, update=self._update
        )
        self._k_index = ForcePidState.get_fields().index("k")
        self._reached_index = ForcePidState.get_fields().index("reached")
        self.DeclareVectorOutputPort(
            name="k_displacement_m",
            size=1,
            calc=self._calc_k,
            prerequisites_of_calc={self.xd_ticket()},
        )
        self.DeclareVectorOutputPort(
            name="force_reached",
            size=1,
            calc=self._calc_reached,
            prerequisites_of_calc={self.xd_ticket()},
        )
        for name, field in (("force_measured_N", "force"), ("friction_coefficient", "mu_hat")):
            index = ForceMeasureState.get_fields().index(field)
            self.DeclareVectorOutputPort(
                name=name, size=1,
                calc=lambda context, output, index=index: output.SetAtIndex(
                    0, context.get_discrete_state(self._measure).GetAtIndex(index)),
                prerequisites_of_calc={self.xd_ticket()})

    def _update(self, context: Context, state: DiscreteValues) -> None:
        config, settings = self._config, self._settings
        a = self._approach.Eval(context)
        a = a / max(float(np.sqrt(a @ a)), 1e-12)
        F_W = self._F_W.Eval(context)
        setpoint = float(self._setpoint.Eval(context)[0])
        memory = ForceMeasureState(context.get_discrete_state(self._measure).get_value())
        mu_hat, latch = float(memory.mu_hat), float(memory.sliding)
        speed = float(self._speed.Eval(context)[0]) if self._speed.HasValue(context) else 0.0
        if config.friction_cone:
            moving = config.sliding_speed_mps > 0.0 and speed >= config.sliding_speed_mps
            force, ratio, w = friction_cone_measure(
                F_W, a, mu_hat, settings.sliding_ratio_low, settings.sliding_ratio_high,
                sliding=moving and latch > 0.5)
            # The latch: set once the ratio shows sliding while moving, cleared on stopping.
            latch = 1.0 if moving and (latch > 0.5 or w >= 1.0) else 0.0
            # Only in firm contact (at the first touch the ratio of two small, noisy
            # forces is anything), and as fast as the contact is sliding (w): a stick at
            # a path's start would pull μ̂ toward its low ratio.
            if setpoint >= config.min_active_setpoint_N and float(F_W @ a) >= 0.5 * setpoint:
                mu_hat += self._mu_alpha * w * (ratio - mu_hat)
        else:
            force = float(F_W @ a)
        state.set_value(self._measure, [force, mu_hat, latch])  # ForceMeasureState
        x = context.get_discrete_state(self._state).get_value()
        state.set_value(self._state, force_pid_step(x, setpoint, force, config, settings,
                                                   self._period_s))

    def _calc_k(self, context: Context, output: BasicVector) -> None:
        x = context.get_discrete_state(self._state).get_value()
        output.SetAtIndex(0, x[self._k_index])

    def _calc_reached(self, context: Context, output: BasicVector) -> None:
        x = context.get_discrete_state(self._state).get_value()
        output.SetAtIndex(0, x[self._reached_index])
