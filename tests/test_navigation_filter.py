"""Navigation filter: delay-compensated, noise-averaged pose of the vehicle now."""

import numpy as np
import pytest
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import DiscreteDerivative, MatrixGain, Sine

from uuv_drake.analysis.plant_side import MinimalVehicleConfig, build_minimal_plant_side
from uuv_drake.control.navigation import Navigation, NavigationConfig
from uuv_drake.control.navigation_filter import (
    InertialNavigationFilter,
    NavigationFilter,
    NavigationFilterConfig,
    attitude_gain,
    steady_state_gain,
)
from uuv_drake.geometry import so3_exp, so3_log

PLANT_STEP_S = MinimalVehicleConfig().time_step_s
NOISE_FREE = {"position_noise_m": 0.0, "attitude_noise_rad": 0.0,
              "linear_velocity_noise_mps": 0.0, "angular_velocity_noise_radps": 0.0}


def _vehicle_with_filter(navigation: NavigationConfig, config: NavigationFilterConfig,
                         V0=None, wrench_amplitude=None, frequency_hz=0.7):
    """The minimal (undamped) vehicle, its Navigation and a NavigationFilter on it (an
    InertialNavigationFilter when ``config.imu``, its acceleration the backward
    difference of the plant's velocities, as the plant's own port gives it); the hull
    starts at V0 ([ω; v]) and is pushed by a sinusoidal wrench (6,) if given."""
    side = build_minimal_plant_side(MinimalVehicleConfig(linear_damping=[0.0] * 6))
    builder = DiagramBuilder()
    plant_side = builder.AddSystem(side.system)
    nav = builder.AddSystem(Navigation(side.plant, side.body, RigidTransform(), navigation,
                                       seed=3))
    builder.Connect(plant_side.GetOutputPort("body_poses"), nav.GetInputPort("body_poses"))
    builder.Connect(plant_side.GetOutputPort("body_spatial_velocities"),
                    nav.GetInputPort("body_spatial_velocities"))
    if config.imu:
        nav_filter = builder.AddSystem(InertialNavigationFilter(RigidTransform(), navigation,
                                                                config, seed=5))
        state = plant_side.GetOutputPort("plant_state")
        builder.Connect(state, nav_filter.GetInputPort("vehicle_state"))
        velocities = builder.AddSystem(MatrixGain(np.eye(state.size())[-6:]))
        derivative = builder.AddSystem(DiscreteDerivative(6, PLANT_STEP_S,
                                                          suppress_initial_transient=False))
        builder.Connect(state, velocities.get_input_port())
        builder.Connect(velocities.get_output_port(), derivative.get_input_port())
        builder.Connect(derivative.get_output_port(), nav_filter.GetInputPort(
            "vehicle_acceleration"))
    else:
        nav_filter = builder.AddSystem(NavigationFilter(RigidTransform(), navigation, config))
    for name in ("p_WV_measured", "R_WV_measured", "V_V_measured"):
        builder.Connect(nav.GetOutputPort(name), nav_filter.GetInputPort(name))
    amplitude = np.zeros(6) if wrench_amplitude is None else np.asarray(wrench_amplitude)
    sine = builder.AddSystem(Sine(amplitude, np.full(6, 2 * np.pi * frequency_hz),
                                  np.zeros(6)))
    builder.Connect(sine.get_output_port(0), plant_side.GetInputPort("wrench_V"))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    if V0 is not None:
        side.plant.SetVelocities(side.plant.GetMyMutableContextFromRoot(context),
                                 np.asarray(V0, dtype=float))
    return diagram, context, side, nav, nav_filter


def _errors(diagram, context, side, nav, nav_filter, times):
    """Position [m] and attitude [rad] errors against the truth now, of the raw
    navigation and of the filter, at each of ``times``."""
    simulator = Simulator(diagram, context)
    plant_context = side.plant.GetMyContextFromRoot(context)
    out = {"raw": ([], []), "filter": ([], [])}
    for t in times:
        simulator.AdvanceTo(t)
        X_WV = side.plant.EvalBodyPoseInWorld(plant_context, side.body)
        for key, system in (("raw", nav), ("filter", nav_filter)):
            sys_context = system.GetMyContextFromRoot(context)
            p = system.GetOutputPort("p_WV_measured").Eval(sys_context)
            R = system.GetOutputPort("R_WV_measured").Eval(sys_context).reshape(3, 3)
            out[key][0].append(p - X_WV.translation())
            out[key][1].append(so3_log(R @ X_WV.rotation().matrix().T))
    return {k: (np.array(v[0]), np.array(v[1])) for k, v in out.items()}


def test_so3_exp_and_log_invert_each_other():
    rng = np.random.default_rng(0)
    for _ in range(20):
        axis = rng.normal(size=3)
        w = axis / np.linalg.norm(axis) * rng.uniform(1e-6, 3.0)
        R = so3_exp(w)
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
        np.testing.assert_allclose(so3_log(R), w, atol=1e-9)


def test_steady_state_gain_is_the_riccati_fixed_point():
    T, sx, sv, sa = 0.1, 5e-4, 3e-3, 0.05
    K = steady_state_gain(T, sx, sv, sa)
    # Iterate the filter's covariance recursion from far away; it must land on K.
    F = np.array([[1.0, T], [0.0, 1.0]])
    Q = sa**2 * T * np.array([[T**3 / 3, T**2 / 2], [T**2 / 2, T]])
    R = np.diag([sx**2, sv**2])
    P = np.eye(2)
    for _ in range(2000):
        gain = P @ np.linalg.inv(P + R)
        P = F @ ((np.eye(2) - gain) @ P) @ F.T + Q
    np.testing.assert_allclose(K, P @ np.linalg.inv(P + R), rtol=1e-6)
    # Trusting a measurement more moves the gain toward it.
    assert steady_state_gain(T, sx / 10, sv, sa)[0, 0] > K[0, 0]
    assert steady_state_gain(T, sx, sv, 10 * sa)[0, 0] > K[0, 0]


@pytest.mark.parametrize("speed, turn", [(0.5, 0.0), (0.0, 0.02)])
def test_noise_free_constant_motion_is_reproduced_now_delay_and_all(speed, turn):
    navigation = NavigationConfig(**NOISE_FREE)
    parts = _vehicle_with_filter(navigation, NavigationFilterConfig(enabled=True, imu=False),
                                 V0=[0.0, 0.0, turn, speed, 0.0, 0.0])
    errors = _errors(*parts, np.arange(0.5, 2.0, 0.0137))
    raw_p, raw_theta = errors["raw"]
    filter_p, filter_theta = errors["filter"]
    # The raw navigation is a delay (plus its hold) behind ...
    assert np.abs(raw_p[:, 0]).min() >= 0.9 * speed * navigation.delay_s
    assert np.abs(raw_theta[:, 2]).min() >= 0.9 * turn * navigation.delay_s
    # ... the filter is at the truth now, to within the plant step at which the
    # navigation samples it.
    assert np.abs(filter_p).max() < speed * PLANT_STEP_S + 1e-9
    assert np.abs(filter_theta).max() < turn * PLANT_STEP_S + 1e-9


@pytest.mark.parametrize("frequency_hz", [0.3, 1.0])
def test_noisy_swaying_vehicle_is_tracked_better_than_by_the_raw_samples(frequency_hz):
    navigation = NavigationConfig(position_noise_m=5e-4, attitude_noise_rad=5e-4,
                                  linear_velocity_noise_mps=3e-3,
                                  angular_velocity_noise_radps=2e-3)
    # A sway of a few mm and a few tenths of a degree (the hull under the arm's push).
    parts = _vehicle_with_filter(navigation, NavigationFilterConfig(enabled=True, imu=False),
                                 wrench_amplitude=[20.0, 20.0, 10.0, 100.0, 100.0, 100.0],
                                 frequency_hz=frequency_hz)
    errors = _errors(*parts, np.arange(1.0, 12.0, 0.01))
    for i in range(2):  # position, attitude
        raw = np.sqrt(np.mean(np.sum(errors["raw"][i] ** 2, axis=1)))
        filtered = np.sqrt(np.mean(np.sum(errors["filter"][i] ** 2, axis=1)))
        assert filtered < 0.7 * raw, (i, filtered, raw)


def test_pose_error_and_velocity_outputs_agree_with_the_pose():
    navigation = NavigationConfig(**NOISE_FREE)
    diagram, context, side, _, nav_filter = _vehicle_with_filter(
        navigation, NavigationFilterConfig(enabled=True, imu=False), V0=[0.0, 0.0, 0.0, 0.1, 0.2, -0.1])
    Simulator(diagram, context).AdvanceTo(1.234)
    c = nav_filter.GetMyContextFromRoot(context)
    p = nav_filter.GetOutputPort("p_WV_measured").Eval(c)
    R = nav_filter.GetOutputPort("R_WV_measured").Eval(c).reshape(3, 3)
    error = nav_filter.GetOutputPort("pose_error_V").Eval(c)
    np.testing.assert_allclose(error[3:], R.T @ p, atol=1e-12)
    np.testing.assert_allclose(so3_exp(error[:3]), R, atol=1e-12)
    V_true = side.plant.GetVelocities(side.plant.GetMyContextFromRoot(context))
    X_WV = side.plant.EvalBodyPoseInWorld(side.plant.GetMyContextFromRoot(context), side.body)
    R_true = X_WV.rotation().matrix()
    V_V = nav_filter.GetOutputPort("V_V_measured").Eval(c)
    # Undamped, unforced: the hull keeps its velocity.
    np.testing.assert_allclose(np.concatenate([R @ V_V[:3], R @ V_V[3:]]), V_true, atol=1e-9)
    np.testing.assert_allclose(R, R_true, atol=1e-12)


def _hover(overrides, duration_s=40.0):
    """The hover scenario for ``duration_s``: (diagram, vehicle |Δp| [m], angle [rad])
    after its own transient (the integrators taking up the current)."""
    from uuv_drake.diagram import make_diagram
    from uuv_drake.metrics import collect_logs, vehicle_deviation
    from uuv_drake.scenarios import load_scenario

    scenario = load_scenario("hover", ["output.recording=false", *overrides])
    diagram = make_diagram(scenario)
    simulator = Simulator(diagram)
    simulator.AdvanceTo(duration_s)
    logs = collect_logs(diagram, simulator.get_context())
    t, dp, dtheta = vehicle_deviation(diagram, scenario, logs)
    steady = t > scenario.output.transient_s
    return diagram, dp[steady], dtheta[steady]


def test_filter_feeding_the_stabiliser_is_wired_and_holds_station():
    diagram, dp, dtheta = _hover(["navigation_filter.enabled=true",
                                  "navigation_filter.feed_stabiliser=true"])
    sources = {(s_in.get_name(), s_in.get_input_port(i).get_name()): s_out.get_name()
               for (s_in, i), (s_out, _) in diagram.connection_map().items()}
    # Through the station move (the paths' stations; a pass-through in hover).
    assert sources[("stabiliser", "pose_error_V")] == "station_move"
    assert sources[("stabiliser", "V_V_measured")] == "station_move"
    assert sources[("station_move", "pose_error_V")] == "navigation_filter"
    assert sources[("station_move", "V_V_measured")] == "navigation_filter"
    assert sources[("navigation_filter", "p_WV_measured")] == "navigation"
    # The hover scenario's own target (10 mm, 0.5 deg) in its 0.2 m/s current.
    assert dp.max() < 0.010
    assert np.degrees(dtheta.max()) < 0.5


def test_attitude_gain_is_the_riccati_fixed_point():
    T, sigma, gyro, h = 0.1, 5e-4, 2e-3, 1e-3
    k = attitude_gain(T, sigma, gyro, h)
    P, Q, R = 1.0, gyro**2 * h * T, sigma**2
    for _ in range(5000):
        P = P * R / (P + R) + Q
    assert k == pytest.approx(P / (P + R), rel=1e-6)
    assert attitude_gain(T, sigma, 10 * gyro, h) > k  # a worse gyro trusts the fixes more


INERTIAL = NavigationFilterConfig(enabled=True, imu=True, gyro_noise_radps=0.0,
                                  accelerometer_noise_mps2=0.0)


def test_inertial_filter_follows_an_accelerating_hull_now_without_noise():
    # Swaying at 0.7 Hz: the constant-velocity filter mispredicts through the delay, the
    # IMU-carried one does not (to the plant step at which everything is sampled).
    navigation = NavigationConfig(**NOISE_FREE)
    sway = {"wrench_amplitude": [20.0, 20.0, 10.0, 100.0, 100.0, 100.0], "frequency_hz": 0.7}
    times = np.arange(1.0, 6.0, 0.0137)
    inertial = _errors(*_vehicle_with_filter(navigation, INERTIAL, **sway), times)
    constant_velocity = _errors(*_vehicle_with_filter(
        navigation, NavigationFilterConfig(enabled=True, imu=False), **sway), times)
    for i in range(2):  # position, attitude
        ins = np.abs(inertial["filter"][i]).max()
        cv = np.abs(constant_velocity["filter"][i]).max()
        raw = np.abs(inertial["raw"][i]).max()
        assert ins < 0.02 * raw, (i, ins, raw)
        assert ins < 0.1 * cv, (i, ins, cv)


@pytest.mark.parametrize("frequency_hz", [0.3, 1.0])
def test_inertial_filter_averages_the_noise_of_a_swaying_hull(frequency_hz):
    navigation = NavigationConfig(position_noise_m=5e-4, attitude_noise_rad=5e-4,
                                  linear_velocity_noise_mps=3e-3,
                                  angular_velocity_noise_radps=2e-3)
    sway = {"wrench_amplitude": [20.0, 20.0, 10.0, 100.0, 100.0, 100.0],
                "frequency_hz": frequency_hz}
    times = np.arange(1.0, 12.0, 0.01)
    inertial = _errors(*_vehicle_with_filter(
        navigation, NavigationFilterConfig(enabled=True, imu=True), **sway), times)
    constant_velocity = _errors(*_vehicle_with_filter(
        navigation, NavigationFilterConfig(enabled=True, imu=False), **sway), times)
    for i in range(2):  # position, attitude
        def rms(e):
            return np.sqrt(np.mean(np.sum(e ** 2, axis=1)))
        ins, raw = rms(inertial["filter"][i]), rms(inertial["raw"][i])
        assert ins < 0.3 * raw, (i, ins, raw)
        assert ins < 0.7 * rms(constant_velocity["filter"][i]), i


def test_inertial_filter_gives_the_imu_acceleration_to_the_estimator():
    navigation = NavigationConfig(**NOISE_FREE)
    diagram, context, _, _, nav_filter = _vehicle_with_filter(
        navigation, INERTIAL, wrench_amplitude=[0.0, 0.0, 0.0, 100.0, 0.0, 0.0],
        frequency_hz=0.5)
    Simulator(diagram, context).AdvanceTo(0.5)
    out = nav_filter.GetOutputPort("imu_acceleration_W").Eval(
        nav_filter.GetMyContextFromRoot(context))
    assert np.all(out[:3] == 0.0)  # the angular acceleration is not measured
    # The surge push's acceleration (the last plant step's), in W.
    assert out[3] > 0.1
    assert np.abs(out[4:]).max() < 1e-6 + 1e-3 * abs(out[3])


def test_imu_acceleration_for_the_estimator_needs_the_inertial_filter():
    from uuv_drake.diagram import make_diagram
    from uuv_drake.errors import ScenarioError
    from uuv_drake.scenarios import load_scenario

    # The stabiliser's disturbance observer, which needs the filter too, is refused at
    # load; off here, the estimator's own check in make_diagram is what is tested.
    scenario = load_scenario("barrel_cleaning", [
        "navigation_filter.enabled=false", "force_estimator.vehicle_acceleration_source=imu",
        "stabiliser.disturbance_observer_bandwidth_radps=[0, 0, 0, 0, 0, 0]",
        "output.recording=false"])
    with pytest.raises(ScenarioError, match="vehicle_acceleration_source"):
        make_diagram(scenario)
