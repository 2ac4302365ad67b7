"""ForcePid against a spring contact F = k_env max(0, k - gap), with a lagging estimate."""

from __future__ import annotations

import time

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem

from uuv_drake.control.force_pid import (
    ForcePid,
    FORCE_PID_SETTINGS,
    ForcePidConfig,
    ForcePidSettings,
    ForcePidState,
    force_pid_initial_state,
    force_pid_step,
    friction_cone_measure,
)

H = 1e-3
"""The force PID's default step [s]."""

K_ENV_N_per_m = 2.0e4
GAP_m = 0.004
ESTIMATE_LAG_s = 0.02  # the torque observer's 1/K_O
# A plain PI, slow against this spring and lag: the adopted defaults are tuned for the
# arm, whose servo compliance in series with the contact this bare spring lacks.
PLAIN_PI = {"kp_m_per_N": 2e-5, "ki_m_per_Ns": 4e-4, "kd_m_s_per_N": 0.0,
            "double_integral_corner_rad_per_s": 0.0}


def _run_pure(config, setpoints, duration_s):
    """Closed loop with the pure step; setpoints: list of (t_start, F*)."""
    h = H
    x = force_pid_initial_state()
    estimate, log = 0.0, []
    a = 1.0 - np.exp(-h / ESTIMATE_LAG_s)
    for k in range(round(duration_s / h)):
        t = k * h
        setpoint = [f for t0, f in setpoints if t >= t0 - 1e-12][-1]
        x = force_pid_step(x, setpoint, estimate, config)
        s = ForcePidState(x)
        force = K_ENV_N_per_m * max(0.0, s.k - GAP_m)
        estimate += a * (force - estimate)
        log.append((t + h, setpoint, force, s.k, s.reached))
    return np.array(log)


def test_converges_without_overshoot_and_reached_after_hold():
    config = ForcePidConfig(**PLAIN_PI)
    log = _run_pure(config, [(0.0, 60.0), (4.0, 90.0)], 8.0)
    t, setpoint, force, _k, reached = log.T
    first = t <= 4.0
    # No overshoot above 10 % (in fact none at all with these gains), both segments.
    assert force[first].max() < 1.10 * 60.0
    assert force[~first].max() < 1.10 * 90.0
    # Converges: final errors well under 1 %.
    assert force[t <= 4.0][-1] == pytest.approx(60.0, rel=0.01)
    assert force[-1] == pytest.approx(90.0, rel=0.01)
    # force_reached rises reached_hold_s after the force (as the loop sees it, within a
    # step of its lagged estimate, so use the band on the true force +- lag) enters the band.
    in_band = np.abs(force - setpoint) < config.reached_band_fraction * setpoint
    t_band = t[first][np.argmax(in_band[first])]
    t_reached = t[first][np.argmax(reached[first] > 0.5)]
    assert t_reached - t_band == pytest.approx(config.reached_hold_s, abs=3 * ESTIMATE_LAG_s)
    assert reached[first][-1] == 1.0
    # A new setpoint re-qualifies: reached drops at 4 s and comes back later.
    after = t > 4.0 + H
    assert reached[after][0] == 0.0
    assert reached[-1] == 1.0


def test_reached_hold_time_exact_in_steps_and_latched():
    config = ForcePidConfig()
    x = force_pid_initial_state()
    n_hold = round(config.reached_hold_s / H)
    for i in range(n_hold - 1):
        x = force_pid_step(x, 60.0, 59.0, config)  # 1.7 % error: in band
        assert ForcePidState(x).reached == 0.0, i
    x = force_pid_step(x, 60.0, 59.0, config)
    assert ForcePidState(x).reached == 1.0
    x = force_pid_step(x, 60.0, 40.0, config)  # transient dip: stays latched
    assert ForcePidState(x).reached == 1.0
    x = force_pid_step(x, 90.0, 59.0, config)  # new segment
    assert ForcePidState(x).reached == 0.0


def test_direction_rate_limit_and_antiwindup():
    config = ForcePidConfig(ki_m_per_Ns=1.0, kp_m_per_N=0.0)  # huge gain: always rate-limited
    x = force_pid_initial_state()
    for _ in range(100):
        x = force_pid_step(x, 60.0, 0.0, config)  # too light -> k toward the surface
    s = ForcePidState(x)
    assert s.k == pytest.approx(100 * config.k_rate_limit_mps * H, rel=1e-9)
    assert s.integral == pytest.approx(s.k, rel=1e-9)  # clamped: no windup beyond k
    for _ in range(20000):
        x = force_pid_step(x, 60.0, 0.0, config)
    assert ForcePidState(x).k == pytest.approx(config.k_max_m)
    assert ForcePidState(x).integral <= config.k_max_m + 1e-12
    # Too hard: k leaves the limit at once (no wound-up integrator to unwind).
    x = force_pid_step(x, 60.0, 120.0, config)
    assert ForcePidState(x).k < config.k_max_m
    # Idle setpoint: k returns to zero at the rate limit.
    x = force_pid_step(x, 0.0, 0.0, config)
    assert ForcePidState(x).k == pytest.approx(
        config.k_max_m - 2 * config.k_rate_limit_mps * H, rel=1e-9)



def test_idle_negative_k_is_held_then_returned_slowly():
    """After a release k < 0 (backed off); it must not jump back toward the surface."""
    config = ForcePidConfig()
    h = H
    x = force_pid_initial_state()
    for _ in range(2000):  # too hard: k goes negative
        x = force_pid_step(x, 10.0, 40.0, config)
    k0 = ForcePidState(x).k
    assert k0 < -1e-3
    steps_hold = round(FORCE_PID_SETTINGS.idle_hold_s / h)
    for _ in range(steps_hold - 2):
        x = force_pid_step(x, 0.0, 0.0, config)
    assert ForcePidState(x).k == pytest.approx(k0)  # held
    for _ in range(1002):
        x = force_pid_step(x, 0.0, 0.0, config)
    # then returned at the slow idle rate (1 s after the hold ended).
    assert ForcePidState(x).k == pytest.approx(k0 + FORCE_PID_SETTINGS.idle_return_rate_mps * 1.0, abs=2 * h * FORCE_PID_SETTINGS.idle_return_rate_mps)
    for _ in range(int(-k0 / FORCE_PID_SETTINGS.idle_return_rate_mps / h) + 10):
        x = force_pid_step(x, 0.0, 0.0, config)
    assert ForcePidState(x).k == 0.0

class _SpringContact(LeafSystem):
    """F_W = k_env max(0, k - gap) a: the object's reaction projected on the approach."""

    def __init__(self, approach_W):
        super().__init__()
        self._a = np.asarray(approach_W)
        self._k = self.DeclareVectorInputPort("k", 1)
        self.DeclareVectorOutputPort("F_W", 3, self._calc)

    def _calc(self, context, output: BasicVector):
        k = self._k.Eval(context)[0]
        output.SetFromVector(K_ENV_N_per_m * max(0.0, k - GAP_m) * self._a)


def test_system_in_a_diagram_and_per_step_cost():
    from pydrake.systems.primitives import ConstantVectorSource

    approach = np.array([0.0, -0.6, 0.8])
    builder = DiagramBuilder()
    pid = builder.AddSystem(ForcePid(ForcePidConfig()))
    contact = builder.AddSystem(_SpringContact(approach))
    setpoint = builder.AddSystem(ConstantVectorSource([60.0]))
    a = builder.AddSystem(ConstantVectorSource(approach))
    builder.Connect(setpoint.get_output_port(), pid.GetInputPort("force_setpoint_N"))
    builder.Connect(a.get_output_port(), pid.GetInputPort("approach_W"))
    builder.Connect(pid.GetOutputPort("k_displacement_m"), contact.get_input_port())
    builder.Connect(contact.get_output_port(), pid.GetInputPort("F_W_estimated"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(0.1)
    start = time.perf_counter()
    simulator.AdvanceTo(3.1)
    per_step_us = (time.perf_counter() - start) / 3000 * 1e6
    print(f"ForcePid: {per_step_us:.0f} us/step (diagram with a spring, simulator)")
    context = pid.GetMyContextFromRoot(simulator.get_context())
    k = pid.GetOutputPort("k_displacement_m").Eval(context)[0]
    assert K_ENV_N_per_m * (k - GAP_m) == pytest.approx(60.0, rel=0.01)
    assert pid.GetOutputPort("force_reached").Eval(context)[0] == 1.0


def _sliding_contact(theta_rad, N=90.0, mu=0.3):
    """Force of a sliding tool on an object whose into-surface normal is a = z turned by
    θ about y, the tool moving along the turned −x: N n + μN t on the object (the
    friction drags the object along the tool's motion... here t, the turned +x)."""
    n = np.array([np.sin(theta_rad), 0.0, np.cos(theta_rad)])
    t = np.array([np.cos(theta_rad), 0.0, -np.sin(theta_rad)])
    return N * n + mu * N * t


@pytest.mark.parametrize("theta_deg", [-3.0, 0.0, 3.0, 6.0])
def test_friction_cone_measure_is_the_normal_force_on_a_tilted_surface(theta_deg):
    a = np.array([0.0, 0.0, 1.0])
    F = _sliding_contact(np.radians(theta_deg))
    measured, ratio, w = friction_cone_measure(F, a, 0.3, 0.3, 0.5)
    assert w == 1.0
    assert measured == pytest.approx(90.0, rel=1e-12)
    along_a = float(F @ a)
    if theta_deg != 0.0:  # along a the friction leaks in by 90 (cos θ − 1 ∓ 0.3 sin θ)
        assert abs(along_a - 90.0) > 1.0
    assert ratio == pytest.approx(np.hypot(F[0], F[1]) / along_a)


def test_friction_cone_measure_falls_back_to_the_axis_while_sticking_or_pulling():
    a = np.array([0.0, 0.0, 1.0])
    sticking = np.array([5.0, 0.0, 60.0])  # static friction well inside the cone
    assert friction_cone_measure(sticking, a, 0.3, 0.6, 0.85)[0] == 60.0
    pulled = np.array([5.0, 0.0, -3.0])
    assert friction_cone_measure(pulled, a, 0.3, 0.6, 0.85)[0] == -3.0
    # Halfway through the band: halfway between F·a and the cone's N.
    r = 0.3 * 0.725
    F = np.array([r * 60.0, 0.0, 60.0])
    cone = np.linalg.norm(F) / np.sqrt(1.09)
    assert friction_cone_measure(F, a, 0.3, 0.6, 0.85)[0] == pytest.approx(0.5 * (60 + cone))


def test_friction_coefficient_adapts_while_sliding_and_the_loop_regulates_the_cone():
    """Sliding with μ 0.25 over a surface tilted ±4° by turns (up and down an edge): μ̂
    goes from the 0.3 prior to μ (the tilt's first-order share of the ratio averages
    out), and the measured force to N on both slopes."""
    contacts = [_sliding_contact(np.radians(theta), N=60.0, mu=0.25) for theta in (4.0, -4.0)]
    pid = ForcePid(ForcePidConfig(), ForcePidSettings(
        friction_adaptation_time_s=0.5, sliding_ratio_low=0.3, sliding_ratio_high=0.5))
    context = pid.CreateDefaultContext()
    pid.GetInputPort("force_setpoint_N").FixValue(context, [60.0])
    pid.GetInputPort("approach_W").FixValue(context, [0.0, 0.0, 1.0])
    simulator = Simulator(pid, context)
    assert pid.GetOutputPort("friction_coefficient").Eval(context)[0] == 0.3
    for turn in range(40):  # 0.1 s each
        pid.GetInputPort("F_W_estimated").FixValue(context, contacts[turn % 2])
        simulator.AdvanceTo(0.1 * (turn + 1))
        if turn >= 30:
            measured = pid.GetOutputPort("force_measured_N").Eval(context)[0]
            assert measured == pytest.approx(60.0, rel=0.005)
            assert abs(float(contacts[turn % 2][2]) - 60.0) > 0.8  # along a: 60.90 or 58.83 N
    # Within the ripple the 0.1 s turns leave on it (the ratios are 0.325 and 0.176).
    assert pid.GetOutputPort("friction_coefficient").Eval(context)[0] == pytest.approx(
        0.25, abs=0.01)
    # Off, the same contact is measured along a.
    plain = ForcePid(ForcePidConfig(friction_cone=False))
    plain_context = plain.CreateDefaultContext()
    for name, value in (("force_setpoint_N", [60.0]), ("approach_W", [0.0, 0.0, 1.0]),
                        ("F_W_estimated", contacts[0])):
        plain.GetInputPort(name).FixValue(plain_context, value)
    Simulator(plain, plain_context).AdvanceTo(0.01)
    assert plain.GetOutputPort("force_measured_N").Eval(plain_context)[0] == pytest.approx(
        contacts[0][2])
    assert plain.GetOutputPort("friction_coefficient").Eval(plain_context)[0] == 0.3


def test_a_moving_tool_stays_sliding_where_the_tilt_hides_its_friction():
    """At −9° the friction and the tilt cancel in the ratio (0.135 against the band's
    0.18 ... 0.255): from the force alone the measure falls back to the force along a,
    3.5 % high; with the path moving and the tool seen sliding once, it stays N."""
    a = np.array([0.0, 0.0, 1.0])
    hidden = _sliding_contact(np.radians(-9.0))
    assert friction_cone_measure(hidden, a, 0.3, 0.6, 0.85)[2] == 0.0
    assert friction_cone_measure(hidden, a, 0.3, 0.6, 0.85, sliding=True)[0] == pytest.approx(
        90.0, rel=1e-12)

    still_mu = ForcePidSettings(friction_adaptation_time_s=0.0)

    def measured_after(config, speed_mps, contacts):
        pid = ForcePid(config, still_mu)
        context = pid.CreateDefaultContext()
        pid.GetInputPort("force_setpoint_N").FixValue(context, [90.0])
        pid.GetInputPort("approach_W").FixValue(context, a)
        pid.GetInputPort("path_speed_mps").FixValue(context, [speed_mps])
        simulator = Simulator(pid, context)
        for k, F in enumerate(contacts):
            pid.GetInputPort("F_W_estimated").FixValue(context, F)
            simulator.AdvanceTo(0.01 * (k + 1))
        return pid.GetOutputPort("force_measured_N").Eval(context)[0]

    config = ForcePidConfig(sliding_speed_mps=0.01)
    flat_then_hidden = [_sliding_contact(0.0), hidden]
    assert measured_after(config, 0.02, flat_then_hidden) == pytest.approx(90.0, rel=1e-9)
    # Not moving (or too slowly), or never seen sliding: the ratio decides.
    along_a = float(hidden @ a)
    assert measured_after(config, 0.005, flat_then_hidden) == pytest.approx(along_a)
    assert measured_after(config, 0.02, [hidden, hidden]) == pytest.approx(along_a)
    # Off: the ratio decides while moving too.
    off = ForcePidConfig(sliding_speed_mps=0.0)
    assert measured_after(off, 0.02, flat_then_hidden) == pytest.approx(along_a)


def test_double_integrator_follows_a_surface_ramp_the_pi_lags():
    """The surface recedes at 2 mm/s (a slope under the moving tool): the PI settles to
    error rate / ki; with the second integrator the error dies out."""
    rate = 0.002

    def final_error(corner):
        config = ForcePidConfig(kp_m_per_N=1e-5, ki_m_per_Ns=4e-3,
                                double_integral_corner_rad_per_s=corner)
        h = H
        x = force_pid_initial_state()
        estimate = 0.0
        a = 1.0 - np.exp(-h / ESTIMATE_LAG_s)
        for step in range(round(8.0 / h)):
            x = force_pid_step(x, 60.0, estimate, config)
            gap = GAP_m + rate * max(0.0, step * h - 2.0)
            force = K_ENV_N_per_m * max(0.0, ForcePidState(x).k - gap)
            estimate += a * (force - estimate)
        return 60.0 - force

    pi_error = final_error(0.0)
    assert pi_error == pytest.approx(rate / 4e-3, rel=0.05)  # 0.5 N: rate / ki
    assert abs(final_error(2.0)) < 0.02 * pi_error
