"""Linearised hover loop: stable with margins at default gains, unstable when overdriven.

On the real scene (vehicle + PUMA arm + tool + hydrodynamics, what ``uuv-drake analyze
hover`` reports) and on the minimal stand-in vehicle (controller arithmetic alone).
"""

import dataclasses

import numpy as np
import pytest
from pydrake.math import RigidTransform
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
from pydrake.multibody.tree import RotationalInertia, SpatialInertia
from pydrake.systems.framework import DiagramBuilder

from uuv_drake.analysis.linearize import DOF_NAMES, format_report, linearize_hover, linearize_loop
from uuv_drake.analysis.plant_side import (
    PlantSide,
    build_minimal_plant_side,
    build_scene_plant_side,
)
from uuv_drake.control.navigation import NavigationConfig
from uuv_drake.control.stabiliser import StabiliserConfig
from uuv_drake.scenarios import load_scenario

ACTUATOR_TIME_CONSTANT_S = 0.1
REQUIRED_PHASE_MARGIN_DEG = 45.0
REQUIRED_GAIN_MARGIN_DB = 6.0
DESTABILISING_NATURAL_FREQUENCY_RADPS = 4.0


@pytest.fixture(scope="module")
def hover():
    scenario = load_scenario("hover")
    return scenario, build_scene_plant_side(scenario)


def test_real_scene_default_gains_are_stable_with_45_degrees_phase_margin(hover):
    scenario, side = hover
    report = linearize_hover(scenario, side)
    assert "real scene" in report.plant_description
    assert report.stable, format_report(report)
    assert np.all(report.continuous_eigenvalues().real < 0)
    assert np.all(report.phase_margin_deg >= REQUIRED_PHASE_MARGIN_DEG), format_report(report)
    assert np.all(report.gain_margin_dB > REQUIRED_GAIN_MARGIN_DB), format_report(report)
    # Every DOF's loop crosses over (none is trivially "infinite margin").
    assert np.all(np.isfinite(report.crossover_radps)), format_report(report)
    assert all(name in format_report(report) for name in DOF_NAMES)


def test_real_scene_destabilising_gain_gives_an_unstable_eigenvalue(hover):
    scenario, side = hover
    fast = dataclasses.replace(scenario, stabiliser=dataclasses.replace(
        scenario.stabiliser,
        natural_frequency_radps=[DESTABILISING_NATURAL_FREQUENCY_RADPS] * 6))
    report = linearize_hover(fast, side)
    assert not report.stable
    assert np.any(report.continuous_eigenvalues().real > 0)
    assert np.any(report.phase_margin_deg < 0)


def test_real_scene_plant_side_holds_its_equilibrium(hover):
    """The trim wrench keeps the vehicle + arm at the station: the state barely moves."""
    from pydrake.systems.analysis import Simulator

    _, side = hover
    context = side.system.CreateDefaultContext()
    side.wrench_port.FixValue(context, side.trim_wrench_V)
    Simulator(side.system, context).AdvanceTo(1.0)
    plant_context = side.plant.GetMyContextFromRoot(context)
    X_WV = side.plant.EvalBodyPoseInWorld(plant_context, side.body)
    assert np.linalg.norm(X_WV.translation() - side.X_WS.translation()) < 1e-3


def test_stand_in_default_gains_are_stable_with_45_degrees_phase_margin():
    report = linearize_loop(build_minimal_plant_side(), NavigationConfig(), StabiliserConfig(),
                            ACTUATOR_TIME_CONSTANT_S)
    assert report.stable
    assert np.all(report.continuous_eigenvalues().real < 0)
    assert np.all(report.phase_margin_deg >= REQUIRED_PHASE_MARGIN_DEG), format_report(report)
    assert np.all(report.gain_margin_dB > REQUIRED_GAIN_MARGIN_DB)
    assert "phase margin" in format_report(report)


def test_stand_in_destabilising_gain_gives_an_unstable_eigenvalue():
    fast = dataclasses.replace(StabiliserConfig(),
                               natural_frequency_radps=[DESTABILISING_NATURAL_FREQUENCY_RADPS] * 6)
    report = linearize_loop(build_minimal_plant_side(), NavigationConfig(), fast,
                            ACTUATOR_TIME_CONSTANT_S)
    assert not report.stable
    assert np.any(report.continuous_eigenvalues().real > 0)


def test_finite_differences_match_drake_linearize_on_a_bare_plant():
    """The fallback route agrees with Drake's Linearize where both apply."""
    from uuv_drake.analysis.linear_parts import discrete_jacobians, linearize_plant_side

    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(
        MultibodyPlantConfig(time_step=1e-3, use_sampled_output_ports=False), builder)
    plant.mutable_gravity_field().set_gravity_vector(np.zeros(3))
    body = plant.AddRigidBody("hull", SpatialInertia.MakeFromCentralInertia(
        500.0, np.zeros(3), RotationalInertia(50.0, 150.0, 180.0)))
    plant.Finalize()
    side = PlantSide(plant, plant.get_applied_generalized_force_input_port(), plant, body,
                     RigidTransform(), np.zeros(6), np.ones(6), "bare plant")
    A, B, _, _, method = linearize_plant_side(side)
    assert method == "drake Linearize"
    context = plant.CreateDefaultContext()
    plant.get_applied_generalized_force_input_port().FixValue(context, np.zeros(6))
    A_fd, (B_fd,) = discrete_jacobians(plant, context,
                                        [plant.get_applied_generalized_force_input_port()])
    kept = [i for i in range(13) if i != body.floating_positions_start()]
    np.testing.assert_allclose(A_fd[np.ix_(kept, kept)], A, atol=1e-6)
    np.testing.assert_allclose(B_fd[kept], B, atol=1e-8)


def test_the_ins_feeding_the_stabiliser_is_its_measurement_without_the_delay():
    """barrel_cleaning's stabiliser reads the INS (navigation_filter): the hover loop's
    measurement is then the true pose at the IMU's rate; hover's is the raw navigation."""
    from uuv_drake.analysis.linearize import stabiliser_measurement

    barrel = load_scenario("barrel_cleaning")
    measured = stabiliser_measurement(barrel)
    assert measured.delay_s == 0.0
    assert measured.update_rate_hz == pytest.approx(1.0 / barrel.navigation_filter.imu_period_s)
    hover = load_scenario("hover")
    assert stabiliser_measurement(hover) == hover.navigation
    raw = dataclasses.replace(barrel, navigation_filter=dataclasses.replace(
        barrel.navigation_filter, feed_stabiliser=False))
    assert stabiliser_measurement(raw) == barrel.navigation


def test_a_gain_the_delayed_navigation_cannot_hold_is_stable_on_the_ins():
    fast = dataclasses.replace(StabiliserConfig(),
                               natural_frequency_radps=[DESTABILISING_NATURAL_FREQUENCY_RADPS] * 6)
    ins = NavigationConfig(delay_s=0.0, update_rate_hz=1000.0)
    report = linearize_loop(build_minimal_plant_side(), ins, fast, ACTUATOR_TIME_CONSTANT_S)
    assert report.stable, format_report(report)
    assert report.delay_samples == 0
    assert np.all(report.phase_margin_deg > 0.0), format_report(report)
