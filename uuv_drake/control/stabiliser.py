"""Vehicle stabiliser: 6-DOF station keeping on delayed navigation + arm-reaction feedforward.

Per DOF i of the vehicle frame V (Drake order: roll, pitch, yaw, x, y, z), on the
navigation's pose error e = [θ; p] and velocity ν = [ω; v] (both in V):

    w_i = −(kp_i e_i + ki_i ∫e_i dt + kd_i ν_i) + w_trim,i − [feedforward] w_arm,i

The derivative acts on the measured velocity, not on the differentiated error
(no derivative kick, no extra filter). ``w_trim`` cancels the known net
weight/buoyancy wrench of vehicle + arm at the station attitude; ``w_arm`` is
the wrench the arm exerts on the vehicle about the CB in V (stage 3 of the
paper's position–force method, compensated open-loop through the thrusters).
The wrench goes through :class:`~uuv_drake.control.allocation.ThrustAllocator`
(saturation-aware) and the inverse thrust curve to rotor-speed commands.

Rotor-lag compensation of the feed-forward: the rotors follow their commands
through a first-order lag τ (``plant/thrusters.py``), so a feed-forward that
only follows w_arm arrives τ late and the vehicle feels the difference while
w_arm changes (a 90 N push ramped in 0.5 s leaves ≈ 25 N uncancelled at the
steepest point). With ``feedforward_rotor_lead`` (τ_lead = the rotor time constant
the diagram passes, ``thrusters.time_constant_s``) the rotor command
gets the lead that inverts that lag for the feed-forward part only,

    n_cmd = n(T_k) + (τ_lead / T_s) · (n(T_k) − n(T_k − ΔT_ff)),

n(·) the inverse thrust curve, T_k the allocated thrusts, ΔT_ff the change of
the thrusts due to w_arm's change over the last control period (same feedback):
n_cmd = n + τ ṅ_ff, the exact inverse of a first-order lag of the rotor speed.
The feedback part gets no lead (it would amplify the navigation noise and the
10 Hz steps of the navigation into the rotors).

Gains come from a per-DOF natural frequency ωn and damping ratio ζ on the
effective inertia J (rigid body + added mass, a constructor argument):
kp = J ωn², kd = 2 ζ J ωn, ki = kp ωn · integral_ratio. The defaults
(ωn = 0.8 rad/s, ζ = 1, integral_ratio = 0.15) keep ≥ 45° phase margin with
the 100 ms, 10 Hz navigation (an effective lag of ≈ 150 ms) and the thruster
lag; ``uuv-drake analyze hover`` reports the margins (real vehicle + arm:
56.5–58.8° phase, 11.9–12.6 dB gain margin, crossovers 1.6–2.6 rad/s; ωn = 2
leaves ≈ 20°, ωn = 4 is unstable).

Disturbance observer (``disturbance_observer_bandwidth_radps`` > 0). What the model behind
the command gets wrong — each thruster's gain (a 5 % error turns a 90 N reaction
into several newtons of cross-coupled wrench), the current's drag, the error of the
fed-forward arm wrench — is a wrench d on the hull. The integral removes it only at
its zero (0.12 rad/s: seconds), and while the tool presses along a turning path it
never catches up. The observer estimates d from the hull's momentum, the generalised
momentum observer of the joints applied to the hull, per DOF in V:

    r = K (M ν − z),    z⁺ = z + T_s (τ_thrust + w_arm − w_trim + r),

M the believed effective inertia, ν the navigation filter's velocity (gyro rate, INS
velocity: no delay), τ_thrust the believed thrust wrench (believed gains × thrust
curve of the measured rotor speeds when ``rotor_speed`` is connected, else the
command through the believed rotor lag), w_arm the fed-forward arm wrench. Then
r → d through a first-order lag 1/K, and the command subtracts r. The integral is
left with what r does not see (the navigation's bias, nothing in a steady state).
Coriolis and damping at hover speeds are left out of the model: r carries them.

Why not Drake's ``PidController``: it is a continuous-time system (its integral
is continuous state), so it would add continuous state to an otherwise
discrete diagram (the integrator then steps the whole simulation, and
``Linearize`` refuses mixed continuous/discrete systems), and it has no hook
for anti-windup. This LeafSystem is the same PID arithmetic, discrete at
``update_rate_hz``, with anti-windup: the integral of a DOF is clamped to
``integral_limit`` (in wrench units) and frozen while the allocation saturates.
"""

# ruff: noqa: RUF009 (param() and section() of uuv_drake.schema return dataclasses.field();
# pyproject's flake8-bugbear.extend-immutable-calls should name them, then this goes)


import dataclasses
from collections.abc import Callable

import numpy as np
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from uuv_drake.control.allocation import WRENCH_SIZE, AllocationConfig, ThrustAllocator
from uuv_drake.schema import param, section

__all__ = ["StabiliserConfig", "VehicleStabiliser", "add_discrete_low_pass", "pid_gains"]


@dataclasses.dataclass
class StabiliserConfig:
    """Station-keeping controller, thrust allocation and feedforward."""

    update_rate_hz: float = param(100.0, "Hz", gt=0, warn_above=10000.0)
    """Rate of the control update [Hz]."""
    natural_frequency_radps: list[float] = param([0.8, 0.8, 0.8, 0.8, 0.8, 0.8], "rad/s",
                                                 length=6, gt=0)
    """Closed-loop natural frequency per DOF, Drake order [roll pitch yaw x y z] [rad/s]."""
    damping_ratio: list[float] = param([1.0, 1.0, 1.0, 1.0, 1.0, 1.0], "", length=6, ge=0)
    """Closed-loop damping ratio per DOF (of the PD part)."""
    integral_ratio: float = param(0.15, "", ge=0)
    """ki = kp · ωn · integral_ratio (integral zero at integral_ratio · ωn)."""
    integral_limit: list[float] = param([60.0, 60.0, 60.0, 150.0, 150.0, 150.0],
                                        "N·m ×3, N ×3", length=6, ge=0)
    """Anti-windup: |ki ∫e| per DOF at most this [N m ×3, N ×3]."""
    feedforward: bool = param(True)
    """Cancel the input ``wrench_arm_on_vehicle_C`` open-loop."""
    feedforward_filter_s: float = param(0.01, "s", ge=0)
    """Time constant of a first-order low-pass on the feed-forward wrench before it is
    used [s] (0 = none). An *estimated* arm wrench (from joint torques, at 1 kHz) is
    noisy; the thrusters can only follow its slow part anyway."""
    feedforward_from_setpoint: bool = param(True)
    """The feed-forward's fast part from the contact wrench predicted from the force
    setpoint (the force estimator's ``wrench_contact_predicted_C``), its slow part from
    the estimate: y = w_pred + LPF(w_est − w_pred), LPF of ``feedforward_filter_s`` (at 0,
    the limit, y = w_est). The estimate's low-pass then costs no lag in the force ramps."""
    feedforward_rotor_lead: bool = param(True)
    """Lead on the feed-forward's rotor commands that cancels the rotors' lag (the
    thrusters' ``time_constant_s``, which the diagram passes; see the module docstring)."""
    disturbance_observer_bandwidth_radps: list[float] = param(
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.0], "rad/s", length=6, ge=0)
    """Per DOF, Drake order: bandwidth of the hull's disturbance observer [rad/s] (0 = off;
    module docstring, "Disturbance observer"). It estimates the wrench on the hull that
    the stabiliser's own model does not explain (its thruster gains, the current's drag,
    the error of the arm's fed-forward wrench) from the hull's momentum, and cancels it."""
    allocation: AllocationConfig = section(AllocationConfig)


def pid_gains(
    config: StabiliserConfig, inertia_V: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(kp, ki, kd), each (6,), Drake order, from the per-DOF ωn and ζ (module docstring).

    Args:
      inertia_V: effective inertia per DOF, [Ixx Iyy Izz [kg m²], mx my mz [kg]],
        rigid body plus added mass, about the CB in V.
    """
    J = np.asarray(inertia_V, dtype=float).reshape(WRENCH_SIZE)
    wn = np.asarray(config.natural_frequency_radps, dtype=float)
    zeta = np.asarray(config.damping_ratio, dtype=float)
    kp = J * wn**2
    kd = 2.0 * zeta * J * wn
    ki = kp * wn * config.integral_ratio
    return kp, ki, kd


class VehicleStabiliser(LeafSystem):
    """Discrete 6-DOF pose hold + arm-reaction feedforward + thrust allocation.

    Constructor:
      config: StabiliserConfig.
      allocator: ThrustAllocator (B, thrust limits).
      inertia_V: (6,) effective inertia per DOF (rigid + added mass) [kg m², kg].
      trim_wrench_V: (6,) constant thrust wrench that cancels the net weight/buoyancy
        wrench of vehicle + arm at the station attitude [N m, N], about the CB in V.
      rotor_speed_for_thrust: T [N] (n,) -> rotor speed [rev/s] (n,); None outputs
        the thrusts themselves (for plants without a thruster model).

    Input ports:
      pose_error_V (6,)             [θ [rad]; p [m]] of V relative to the station, in V
      V_V_measured (6,)             [ω [rad/s]; v [m/s]] of V, in V
      wrench_arm_on_vehicle_C (6,)  [m [N m]; f [N]] the arm exerts on the vehicle,
                                    about the CB in V (used only with feedforward;
                                    unconnected = zero)
    Output ports (held between updates, so the command is one period late):
      thrust_commands (n,)   rotor speeds for the Thrusters input [rev/s]
                             (thrusts [N] when rotor_speed_for_thrust is None)
      wrench_command_V (6,)  wrench asked of the thrusters [N m, N], about the CB in V
      thrust_N (n,)          allocated thrusts [N]
    """

    def __init__(
        self,
        config: StabiliserConfig,
        allocator: ThrustAllocator,
        inertia_V: np.ndarray,
        trim_wrench_V: np.ndarray | None = None,
        rotor_speed_for_thrust: Callable[[np.ndarray], np.ndarray] | None = None,
        rotor_time_constant_s: float = 0.0,
        thrust_for_rotor_speed: Callable[[np.ndarray], np.ndarray] | None = None,
    ):
        """``rotor_time_constant_s``: the rotors' lag that ``feedforward_rotor_lead``
        cancels (0: no lead) and the disturbance observer's model of the thrust without
        rotor speeds; ``thrust_for_rotor_speed``: the believed thrust [N] (n,) of rotor
        speeds [rev/s] (n,), for the observer with the ``rotor_speed`` input."""
        super().__init__()
        self._config = config
        self._lead_s = rotor_time_constant_s if config.feedforward_rotor_lead else 0.0
        self._allocator = allocator
        self._kp, self._ki, self._kd = pid_gains(config, inertia_V)
        self._integral_limit = np.asarray(config.integral_limit, dtype=float)
        self._trim = (np.zeros(WRENCH_SIZE) if trim_wrench_V is None
                      else np.asarray(trim_wrench_V, dtype=float).reshape(WRENCH_SIZE))
        self._to_rotor = rotor_speed_for_thrust or (lambda T: T)
        self._period_s = 1.0 / config.update_rate_hz

        self._pose_error = self.DeclareVectorInputPort("pose_error_V", WRENCH_SIZE)
        self._velocity = self.DeclareVectorInputPort("V_V_measured", WRENCH_SIZE)
        self._arm_wrench = self.DeclareVectorInputPort("wrench_arm_on_vehicle_C", WRENCH_SIZE)
        n = allocator.B.shape[1]
        self._failed = self.DeclareVectorInputPort("thruster_failed", n)
        self._rotor_speed = self.DeclareVectorInputPort("rotor_speed", n)
        self._thrust_for_rotor = thrust_for_rotor_speed
        self._M = np.asarray(inertia_V, dtype=float).reshape(WRENCH_SIZE)
        self._K_dob = np.asarray(config.disturbance_observer_bandwidth_radps, dtype=float)
        self._dob = bool(np.any(self._K_dob > 0.0))
        # The rotors' lag on the command, for the believed thrust without rotor speeds.
        self._lag_alpha = (1.0 - np.exp(-self._period_s / rotor_time_constant_s)
                           if rotor_time_constant_s > 0.0 else 1.0)
        self._allocators = {(False,) * n: allocator}

        self._integral = self.DeclareDiscreteState(WRENCH_SIZE)
        self._wrench = self.DeclareDiscreteState(self._trim)
        T0 = allocator.thrusts(self._trim)
        self._thrust = self.DeclareDiscreteState(T0)
        self._rotor = self.DeclareDiscreteState(np.asarray(self._to_rotor(T0), dtype=float))
        # w_arm at the last update, for the feed-forward's rotor-lag lead.
        self._arm_previous = self.DeclareDiscreteState(WRENCH_SIZE)
        # Disturbance observer: z (momentum integral), r (the estimate, held), and the
        # believed thrust wrench through the rotor lag (used without rotor speeds).
        self._dob_z = self.DeclareDiscreteState(WRENCH_SIZE)
        self._dob_r = self.DeclareDiscreteState(WRENCH_SIZE)
        self._thrust_lagged = self.DeclareDiscreteState(self._trim)
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=self._period_s, offset_sec=0.0, update=self._update)
        self.DeclareStateOutputPort("thrust_commands", self._rotor)
        self.DeclareStateOutputPort("wrench_command_V", self._wrench)
        self.DeclareStateOutputPort("thrust_N", self._thrust)
        self.DeclareStateOutputPort("disturbance_V", self._dob_r)

    @property
    def gains(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(kp, ki, kd) in use, Drake order."""
        return self._kp, self._ki, self._kd

    @property
    def period_s(self) -> float:
        return self._period_s

    @property
    def allocator(self):
        """The ThrustAllocator of the healthy thrusters."""
        return self._allocator

    def start_holding(self, context, wrench_command_V: np.ndarray,
                      arm_wrench_V: np.ndarray) -> np.ndarray:
        """Set ``context``'s state to holding station with ``wrench_command_V`` (Drake
        order, about the CB in V) asked of the thrusters, no pose error, ``arm_wrench_V``
        fed forward: the integral that makes it so (clamped to ``integral_limit``), the
        thrusts and the rotor commands. Returns the rotor commands [rev/s]."""
        ki = np.maximum(self._ki, np.finfo(float).tiny)
        feedforward = arm_wrench_V if self._config.feedforward else np.zeros(WRENCH_SIZE)
        correction = self._trim - feedforward - wrench_command_V
        # With the observer on, its estimate holds the correction in its DOFs.
        r = np.where(self._K_dob > 0.0, correction, 0.0)
        integral = (correction - r) / ki
        limit = self._integral_limit / ki
        integral = np.clip(integral, -limit, limit)
        wrench = self._trim - self._ki * integral - feedforward - r
        thrust, _ = self._allocator.allocate(wrench)
        rotor = np.asarray(self._to_rotor(thrust), dtype=float)
        state = context.get_mutable_discrete_state()
        state.get_mutable_vector(self._integral).SetFromVector(integral)
        state.get_mutable_vector(self._wrench).SetFromVector(wrench)
        state.get_mutable_vector(self._thrust).SetFromVector(thrust)
        state.get_mutable_vector(self._rotor).SetFromVector(rotor)
        state.get_mutable_vector(self._arm_previous).SetFromVector(feedforward)
        state.get_mutable_vector(self._dob_r).SetFromVector(r)
        # At rest (ν = 0) r = K (0 − z): z = −r / K.
        state.get_mutable_vector(self._dob_z).SetFromVector(
            -r / np.maximum(self._K_dob, np.finfo(float).tiny))
        state.get_mutable_vector(self._thrust_lagged).SetFromVector(wrench)
        return rotor

    def _observe_disturbance(self, context, discrete_state, nu, arm) -> np.ndarray:
        """One step of the hull's momentum observer (module docstring); returns r."""
        state = context.get_discrete_state
        lagged = state(self._thrust_lagged).value()
        if self._rotor_speed.HasValue(context) and self._thrust_for_rotor is not None:
            thrust_V = self._allocator.B @ self._thrust_for_rotor(
                self._rotor_speed.Eval(context))
        else:
            thrust_V = lagged
        discrete_state.get_mutable_vector(self._thrust_lagged).SetFromVector(
            lagged + self._lag_alpha * (state(self._wrench).value() - lagged))
        z = state(self._dob_z).value()
        r_old = state(self._dob_r).value()
        z_new = z + self._period_s * (thrust_V + arm - self._trim + r_old)
        r = self._K_dob * (self._M * nu - z_new)
        discrete_state.get_mutable_vector(self._dob_z).SetFromVector(z_new)
        discrete_state.get_mutable_vector(self._dob_r).SetFromVector(r)
        return r

    def _update(self, context, discrete_state):
        e = self._pose_error.Eval(context)
        nu = self._velocity.Eval(context)
        integral = context.get_discrete_state(self._integral).value()
        # Anti-windup (1): the integral term is clamped to integral_limit.
        integral_new = integral + self._period_s * e
        limit = self._integral_limit / np.maximum(self._ki, np.finfo(float).tiny)
        integral_new = np.clip(integral_new, -limit, limit)

        feedback = self._kp * e + self._ki * integral_new + self._kd * nu
        wrench = self._trim - feedback
        arm = np.zeros(WRENCH_SIZE)
        if self._config.feedforward and self._arm_wrench.HasValue(context):
            arm = self._arm_wrench.Eval(context)
            wrench = wrench - arm
        if self._dob:
            r = self._observe_disturbance(context, discrete_state, nu, arm)
            wrench = wrench - r
        allocator = self._allocator
        if self._failed.HasValue(context):
            failed = tuple(bool(f > 0.5) for f in self._failed.Eval(context))
            if failed not in self._allocators:
                self._allocators[failed] = allocator.without(np.array(failed),
                                                             self._config.allocation)
            allocator = self._allocators[failed]
        thrust, saturated = allocator.allocate(wrench)
        rotor = np.asarray(self._to_rotor(thrust), dtype=float)
        lead = self._lead_s
        change = arm - context.get_discrete_state(self._arm_previous).value()
        if lead > 0.0 and np.any(change != 0.0):
            before = np.asarray(self._to_rotor(allocator.thrusts(wrench + change)))
            rotor = rotor + (lead / self._period_s) * (rotor - before)
        # Anti-windup (2): no integration while the thrusters cannot deliver.
        if saturated:
            integral_new = integral

        discrete_state.get_mutable_vector(self._integral).SetFromVector(integral_new)
        discrete_state.get_mutable_vector(self._wrench).SetFromVector(wrench)
        discrete_state.get_mutable_vector(self._thrust).SetFromVector(thrust)
        discrete_state.get_mutable_vector(self._rotor).SetFromVector(rotor)
        discrete_state.get_mutable_vector(self._arm_previous).SetFromVector(arm)


def add_discrete_low_pass(builder: DiagramBuilder, port, time_constant_s: float,
                           rate_hz: float, name: str, fast_port=None):
    """A first-order low-pass (Drake C++ discrete LinearSystem) on ``port``; returns its
    output port.

    With ``fast_port`` (same size) it is a complementary filter: y = f + LPF(u − f), the
    slow part of u and the fast part of f (u = f passes with no lag at all). The
    feed-forward uses it with u the estimated arm wrench (noisy, lagged) and f the one
    predicted from the force setpoint (smooth, knows the ramps)."""
    from pydrake.systems.primitives import LinearSystem, Multiplexer

    n = port.size()
    h = 1.0 / rate_hz
    a = float(np.exp(-h / time_constant_s))
    eye, zero = np.eye(n), np.zeros((n, n))
    if fast_port is None:
        low_pass = builder.AddSystem(LinearSystem(a * eye, (1 - a) * eye, eye, zero, h))
        low_pass.set_name(name)
        builder.Connect(port, low_pass.get_input_port())
        return low_pass.get_output_port()
    mux = builder.AddSystem(Multiplexer([n, n]))
    mux.set_name(f"{name}_inputs")
    low_pass = builder.AddSystem(LinearSystem(
        a * eye, np.hstack([(1 - a) * eye, -(1 - a) * eye]), eye, np.hstack([zero, eye]), h))
    low_pass.set_name(name)
    builder.Connect(port, mux.get_input_port(0))
    builder.Connect(fast_port, mux.get_input_port(1))
    builder.Connect(mux.get_output_port(), low_pass.get_input_port())
    return low_pass.get_output_port()
