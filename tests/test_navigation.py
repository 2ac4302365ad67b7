"""Navigation: the output lags the truth by the configured delay."""

import numpy as np
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from uuv_drake.analysis.plant_side import MinimalVehicleConfig, build_minimal_plant_side
from uuv_drake.control.navigation import Navigation, NavigationConfig, delay_samples

RAMP_MPS = 0.5
PLANT_STEP_S = MinimalVehicleConfig().time_step_s


def _ramp_navigation(config: NavigationConfig):
    side = build_minimal_plant_side(MinimalVehicleConfig(linear_damping=[0.0] * 6))
    builder = DiagramBuilder()
    plant_side = builder.AddSystem(side.system)
    nav = builder.AddSystem(Navigation(side.plant, side.body, RigidTransform(), config, seed=1))
    builder.Connect(plant_side.GetOutputPort("body_poses"), nav.GetInputPort("body_poses"))
    builder.Connect(plant_side.GetOutputPort("body_spatial_velocities"),
                    nav.GetInputPort("body_spatial_velocities"))
    builder.ExportInput(plant_side.GetInputPort("wrench_V"), "wrench_V")
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    diagram.GetInputPort("wrench_V").FixValue(context, np.zeros(6))
    plant_context = side.plant.GetMyMutableContextFromRoot(context)
    side.plant.SetVelocities(plant_context, np.array([0, 0, 0, RAMP_MPS, 0, 0]))
    return diagram, context, nav


def test_output_lags_a_ramp_by_the_delay():
    config = NavigationConfig(position_noise_m=0.0, attitude_noise_rad=0.0,
                              linear_velocity_noise_mps=0.0, angular_velocity_noise_radps=0.0)
    diagram, context, nav = _ramp_navigation(config)
    simulator = Simulator(diagram, context)
    nav_context = nav.GetMyContextFromRoot(context)
    period = 1.0 / config.update_rate_hz
    for k in range(5, 12):
        # Just after the update at t_k: the sample taken delay_s earlier.
        simulator.AdvanceTo(k * period + 1e-9)
        p_nav = nav.GetOutputPort("p_WV_measured").Eval(nav_context)[0]
        lag_s = context.get_time() - p_nav / RAMP_MPS
        # To within one plant step: the plant's update at t_k is simultaneous with the sample.
        np.testing.assert_allclose(lag_s, config.delay_s, atol=PLANT_STEP_S + 1e-9)
        error = nav.GetOutputPort("pose_error_V").Eval(nav_context)
        np.testing.assert_allclose(error[3], p_nav, atol=1e-12)
        np.testing.assert_allclose(nav.GetOutputPort("V_V_measured").Eval(nav_context)[3],
                                   RAMP_MPS, atol=1e-9)
    assert delay_samples(config) == 1


def test_noise_is_seeded_and_has_the_configured_size():
    config = NavigationConfig(delay_s=0.0, position_noise_m=0.01)
    samples = []
    for _ in range(2):
        diagram, context, nav = _ramp_navigation(config)
        simulator = Simulator(diagram, context)
        values = []
        for k in range(1, 200):
            simulator.AdvanceTo(k / config.update_rate_hz + 1e-9)
            p = nav.GetOutputPort("p_WV_measured").Eval(nav.GetMyContextFromRoot(context))
            values.append(p[1])  # lateral: truth is 0
        samples.append(np.array(values))
    np.testing.assert_array_equal(samples[0], samples[1])
    assert 0.7 * config.position_noise_m < samples[0].std() < 1.3 * config.position_noise_m
