"""Stabiliser: returns to the set pose; feedforward cancels the arm wrench."""

import dataclasses

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from uuv_drake.analysis.plant_side import build_minimal_hover_loop
from uuv_drake.control.allocation import ThrustAllocator, vehicle_allocation_matrix
from uuv_drake.control.navigation import NavigationConfig
from uuv_drake.control.stabiliser import StabiliserConfig, VehicleStabiliser, pid_gains

THRUST_LIMIT_N = 300.0
OFFSET_M = 0.3
OFFSET_RAD = np.radians(5.0)
MAX_OVERSHOOT = 0.25
QUIET = NavigationConfig(position_noise_m=0.0, attitude_noise_rad=0.0,
                         linear_velocity_noise_mps=0.0, angular_velocity_noise_radps=0.0)


def _pose_error(diagram, context, side):
    plant_context = side.plant.GetMyContextFromRoot(context)
    X = side.plant.EvalBodyPoseInWorld(plant_context, side.body)
    return X.translation(), RollPitchYaw(X.rotation()).vector()


def _offset_hover(config: StabiliserConfig, navigation: NavigationConfig):
    """The minimal hover loop started OFFSET_M / OFFSET_RAD off its station."""
    diagram, side, _, _ = build_minimal_hover_loop(navigation, config, THRUST_LIMIT_N)
    context = diagram.CreateDefaultContext()
    diagram.GetInputPort("wrench_arm_on_vehicle_C").FixValue(context, np.zeros(6))
    plant_context = side.plant.GetMyMutableContextFromRoot(context)
    side.plant.SetFreeBodyPose(plant_context, side.body, RigidTransform(
        RollPitchYaw(0.0, 0.0, OFFSET_RAD), [OFFSET_M, 0.0, 0.0]))
    return diagram, side, context, Simulator(diagram, context)


def test_returns_to_the_set_pose_after_an_offset():
    diagram, side, context, simulator = _offset_hover(StabiliserConfig(), QUIET)
    x_history, yaw_history = [], []
    for t in np.arange(0.5, 40.01, 0.5):
        simulator.AdvanceTo(t)
        p, rpy = _pose_error(diagram, context, side)
        x_history.append(p[0])
        yaw_history.append(rpy[2])
    p, rpy = _pose_error(diagram, context, side)
    assert abs(p[0]) < 0.01 * OFFSET_M and abs(rpy[2]) < 0.01 * OFFSET_RAD
    assert np.all(np.abs(p[1:]) < 1e-3) and np.all(np.abs(rpy[:2]) < 1e-3)
    # ζ = 1 on the PD part: the overshoot comes from the integral zero (0.15 ωn) and the
    # ≈ 150 ms effective delay; with the 53–64° phase margins of the linearised loop a
    # second-order equivalent predicts ≈ 15–25 %.
    assert -min(x_history) < MAX_OVERSHOOT * OFFSET_M
    assert -min(yaw_history) < MAX_OVERSHOOT * OFFSET_RAD


@pytest.mark.parametrize("feedforward", [True, False])
def test_feedforward_cancels_the_arm_wrench(feedforward):
    config = StabiliserConfig(feedforward=feedforward)
    diagram, side, _, _ = build_minimal_hover_loop(QUIET, config, THRUST_LIMIT_N)
    context = diagram.CreateDefaultContext()
    arm_wrench = np.array([5.0, -30.0, 4.0, 60.0, -10.0, 20.0])
    diagram.GetInputPort("wrench_arm_on_vehicle_C").FixValue(context, arm_wrench)
    simulator = Simulator(diagram, context)
    simulator.AdvanceTo(1.0 if feedforward else 40.0)
    wrench = diagram.GetOutputPort("wrench_command_V").Eval(context)
    np.testing.assert_allclose(wrench, -arm_wrench, rtol=0.01, atol=0.01 * np.abs(arm_wrench).max())
    p, _ = _pose_error(diagram, context, side)
    if feedforward:
        # Only the first control period (before the first update) goes uncompensated.
        assert np.linalg.norm(p) < 1e-3


def test_gains_from_natural_frequency_and_damping():
    config = StabiliserConfig(natural_frequency_radps=[1.0] * 6, damping_ratio=[0.5] * 6,
                              integral_ratio=0.2)
    inertia = np.array([10.0, 20.0, 30.0, 100.0, 200.0, 300.0])
    kp, ki, kd = pid_gains(config, inertia)
    np.testing.assert_allclose(kp, inertia)
    np.testing.assert_allclose(kd, inertia)
    np.testing.assert_allclose(ki, 0.2 * inertia)


def test_anti_windup_freezes_the_integral_when_saturated():
    B = vehicle_allocation_matrix()
    allocator = ThrustAllocator(B, -10.0, 10.0)
    ctrl = VehicleStabiliser(StabiliserConfig(), allocator, np.full(6, 100.0))
    context = ctrl.CreateDefaultContext()
    ctrl.GetInputPort("pose_error_V").FixValue(context, np.array([0, 0, 0, 5.0, 0, 0]))
    ctrl.GetInputPort("V_V_measured").FixValue(context, np.zeros(6))
    ctrl.GetInputPort("wrench_arm_on_vehicle_C").FixValue(context, np.zeros(6))
    update = ctrl.EvalUniquePeriodicDiscreteUpdate(context)
    np.testing.assert_array_equal(update.get_vector(0).CopyToVector(), np.zeros(6))
    thrust = update.get_vector(2).CopyToVector()
    assert np.all(np.abs(thrust) <= 10.0)


# ----------------------------------------------------------------------------------------
# On the real diagram (make_diagram: vehicle + arm + hydrodynamics + thrusters).

REAL_PUSH = """
duration_s: 6.0
stages: [stabiliser, disturbance]
navigation: {position_noise_m: 0.0, attitude_noise_rad: 0.0, linear_velocity_noise_mps: 0.0,
             angular_velocity_noise_radps: 0.0}
stabiliser: {feedforward: %s}
disturbance: {frame_name: arm_mount, force_V_N: [30.0, -20.0, 90.0], start_s: 1.0,
              duration_s: 100.0, ramp_s: 0.5}
output: {recording: false, plots: false, diagram_svg: false}
"""
PUSH_START_S = 1.0
STEADY_FROM_S = 5.5
FEEDFORWARD_TOLERANCE = 0.01
REQUIRED_RATIO = 5.0


def _run_real_push(feedforward: bool):
    """Simulate the push on the real diagram; the rotors start at the stabiliser's first
    command, so the run starts in equilibrium (no spin-up transient before the push)."""
    from pydrake.systems.analysis import Simulator

    from uuv_drake.diagram import make_diagram
    from uuv_drake.metrics import collect_logs, vehicle_deviation
    from uuv_drake.plant.thrusters import thruster_allocation_matrix
    from uuv_drake.scenarios import scenario_from_yaml

    scenario = scenario_from_yaml(REAL_PUSH % str(feedforward).lower())
    diagram = make_diagram(scenario)
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    stabiliser = diagram.GetSubsystemByName("stabiliser")
    rotor = diagram.GetSubsystemByName("thrusters").GetSubsystemByName("rotor")
    rotor.GetMyMutableContextFromRoot(context).SetDiscreteState(
        stabiliser.GetOutputPort("thrust_commands").Eval(stabiliser.GetMyContextFromRoot(context)))
    simulator.AdvanceTo(scenario.duration_s)
    logs = collect_logs(diagram, simulator.get_context())
    t, thrust = logs["thrust_N"]
    B = thruster_allocation_matrix(diagram.scene.plant, diagram.scene.vehicle,
                                   scenario.thrusters.frame_names)
    thrust_wrench = B @ thrust
    _, arm_wrench = logs["disturbance_wrench_C"]
    _, dp, dtheta = vehicle_deviation(diagram, scenario, logs)
    return t, thrust_wrench, arm_wrench, dp, dtheta


def test_feedforward_cancels_the_arm_mount_wrench_on_the_real_diagram():
    t, thrust_wrench, arm_wrench, dp, dtheta = _run_real_push(feedforward=True)
    before = (t > PUSH_START_S - 0.5) & (t < PUSH_START_S)
    steady = t > STEADY_FROM_S
    change = thrust_wrench[:, steady].mean(axis=1) - thrust_wrench[:, before].mean(axis=1)
    w_arm = arm_wrench[:, -1]
    # Sign and frame: the thrusters take over exactly minus the arm's wrench about the CB.
    np.testing.assert_allclose(change, -w_arm, rtol=0.0,
                               atol=FEEDFORWARD_TOLERANCE * np.abs(w_arm).max())
    _, _, _, dp_off, dtheta_off = _run_real_push(feedforward=False)
    assert dp_off.max() > REQUIRED_RATIO * dp.max()
    assert dtheta_off.max() > REQUIRED_RATIO * dtheta.max()


def test_feedforward_lead_inverts_the_rotor_lag_for_the_feedforward_only():
    """n_cmd = n + (τ/T_s)(n − n_before) on a change of w_arm; nothing on feedback."""
    B = vehicle_allocation_matrix()
    config = StabiliserConfig(feedforward_rotor_lead=True)
    ctrl = VehicleStabiliser(config, ThrustAllocator(B, -300.0, 300.0), np.full(6, 100.0),
                             rotor_time_constant_s=0.1)
    context = ctrl.CreateDefaultContext()
    ctrl.GetInputPort("pose_error_V").FixValue(context, np.array([0, 0, 0, 0.01, 0, 0]))
    ctrl.GetInputPort("V_V_measured").FixValue(context, np.zeros(6))
    ctrl.GetInputPort("wrench_arm_on_vehicle_C").FixValue(context, np.zeros(6))
    state = ctrl.EvalUniquePeriodicDiscreteUpdate(context)
    # No change of w_arm: command = allocated thrust (no lead on the feedback).
    np.testing.assert_allclose(state.get_vector(3).CopyToVector(),
                               state.get_vector(2).CopyToVector())
    context.SetDiscreteState(state)
    w_arm = np.array([0, 0, 0, 0, 0, 50.0])
    ctrl.GetInputPort("wrench_arm_on_vehicle_C").FixValue(context, w_arm)
    before = state.get_vector(2).CopyToVector()
    state = ctrl.EvalUniquePeriodicDiscreteUpdate(context)
    thrust = state.get_vector(2).CopyToVector()
    lead = 0.1 * config.update_rate_hz
    # Same feedback (the integral moved by one period: take it out of "before").
    integral_step = np.linalg.solve(B, -ctrl.gains[1] * np.array([0, 0, 0, 0.01, 0, 0])
                                    / config.update_rate_hz)
    expected = thrust + lead * (thrust - (before + integral_step))
    np.testing.assert_allclose(state.get_vector(3).CopyToVector(), expected, atol=1e-9)
    np.testing.assert_allclose(B @ thrust - B @ (before + integral_step), -w_arm, atol=1e-9)


def test_complementary_feedforward_filter_passes_the_prediction_without_lag():
    """y = f + LPF(u − f): u = f (a ramp) passes with no lag; with f = 0 it is the
    plain first-order low-pass of u."""
    from pydrake.systems.primitives import ConstantVectorSource, TrajectorySource
    from pydrake.trajectories import PiecewisePolynomial

    from uuv_drake.control.stabiliser import add_discrete_low_pass

    def run(u_source, f_source, t_end):
        builder = DiagramBuilder()
        u = builder.AddSystem(u_source)
        f = builder.AddSystem(f_source)
        out = add_discrete_low_pass(builder, u.get_output_port(), 0.05, 100.0, "ff",
                                     fast_port=f.get_output_port())
        diagram = builder.Build()
        simulator = Simulator(diagram)
        simulator.AdvanceTo(t_end)
        return out.Eval(out.get_system().GetMyContextFromRoot(simulator.get_context()))

    ramp = PiecewisePolynomial.FirstOrderHold([0.0, 1.0], np.array([[0.0, 90.0], [0.0, -30.0]]))
    y = run(TrajectorySource(ramp), TrajectorySource(ramp), 0.5)
    np.testing.assert_allclose(y, [45.0, -15.0], atol=1e-9)
    # f = 0: after 0.2 s (20 samples of 10 ms) the low-pass has 1 − e^(−20·0.01/0.05).
    y = run(ConstantVectorSource([10.0, 0.0]), ConstantVectorSource([0.0, 0.0]), 0.2)
    assert y[0] == pytest.approx(10.0 * (1.0 - np.exp(-20 * 0.01 / 0.05)), rel=1e-9)


# The INS's velocity (gyro rate, IMU-propagated velocity): current, sampled at the
# stabiliser's rate. The disturbance observer is built on it (stabiliser docstring).
INS_LIKE = dataclasses.replace(QUIET, update_rate_hz=100.0, delay_s=0.0)
UNKNOWN_WRENCH = np.array([5.0, -30.0, 4.0, 60.0, -10.0, 20.0])


def _push_without_feedforward(bandwidth_radps: float):
    """An arm wrench the stabiliser does not know (no feed-forward): the peak position and
    attitude deviation over 30 s, and the observer's estimate at the end."""
    config = StabiliserConfig(feedforward=False,
                              disturbance_observer_bandwidth_radps=[bandwidth_radps] * 6)
    diagram, side, _, stabiliser = build_minimal_hover_loop(INS_LIKE, config, THRUST_LIMIT_N)
    context = diagram.CreateDefaultContext()
    diagram.GetInputPort("wrench_arm_on_vehicle_C").FixValue(context, UNKNOWN_WRENCH)
    simulator = Simulator(diagram, context)
    X_WS = side.X_WS
    peak_p = peak_rpy = 0.0
    for t in np.arange(0.1, 30.01, 0.1):
        simulator.AdvanceTo(t)
        p, rpy = _pose_error(diagram, context, side)
        peak_p = max(peak_p, np.linalg.norm(p - X_WS.translation()))
        peak_rpy = max(peak_rpy, np.abs(rpy - RollPitchYaw(X_WS.rotation()).vector()).max())
    r = stabiliser.GetOutputPort("disturbance_V").Eval(stabiliser.GetMyContextFromRoot(context))
    return peak_p, peak_rpy, r


def test_disturbance_observer_estimates_and_cancels_an_unknown_wrench():
    peak_p_off, peak_rpy_off, r_off = _push_without_feedforward(0.0)
    peak_p_on, peak_rpy_on, r_on = _push_without_feedforward(2.0)
    np.testing.assert_array_equal(r_off, np.zeros(6))
    # r converges to the wrench it does not know (the hull's momentum explains it).
    np.testing.assert_allclose(r_on, UNKNOWN_WRENCH, rtol=0.02, atol=0.02 * 60.0)
    # The integral alone removes it only at its zero (0.12 rad/s); the observer at 2 rad/s
    # leaves a fraction of the deviation.
    assert peak_p_on < 0.3 * peak_p_off
    assert peak_rpy_on < 0.3 * peak_rpy_off


def test_disturbance_observer_keeps_the_return_to_the_set_pose():
    diagram, side, context, simulator = _offset_hover(
        StabiliserConfig(disturbance_observer_bandwidth_radps=[2.0] * 6), INS_LIKE)
    simulator.AdvanceTo(40.0)
    p, rpy = _pose_error(diagram, context, side)
    assert abs(p[0]) < 0.01 * OFFSET_M and abs(rpy[2]) < 0.01 * OFFSET_RAD
