"""Stabiliser: returns to the set pose; feedforward cancels the arm wrench."""

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.analysis import Simulator

from uuv_drake.analysis.linearize import build_minimal_hover_loop
from uuv_drake.control.allocation import ThrustAllocator, allocation_matrix_from_geometry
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


def test_returns_to_the_set_pose_after_an_offset():
    config = StabiliserConfig()
    diagram, side, _, _ = build_minimal_hover_loop(QUIET, config, THRUST_LIMIT_N)
    context = diagram.CreateDefaultContext()
    diagram.GetInputPort("wrench_arm_on_vehicle_C").FixValue(context, np.zeros(6))
    plant_context = side.plant.GetMyMutableContextFromRoot(context)
    side.plant.SetFreeBodyPose(plant_context, side.body, RigidTransform(
        RollPitchYaw(0.0, 0.0, OFFSET_RAD), [OFFSET_M, 0.0, 0.0]))
    simulator = Simulator(diagram, context)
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
    B = allocation_matrix_from_geometry(StabiliserConfig().geometry)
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
