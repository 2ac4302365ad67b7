"""A path's own station (``paths[i].station_offset_W_m``): the phases move the vehicle's
set point across the transit before the path, the stabiliser's pose error follows it,
the metrics measure the vehicle from it."""

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw

from uuv_drake.control.navigation import StationMove, pose_error
from uuv_drake.metrics import station_positions_W
from uuv_drake.planning.paths import SmoothPath, make_model_path, transfer_path
from uuv_drake.planning.phases import Phase, TrajectoryConfig, plan_phases
from uuv_drake.planning.trajectory import ToolTrajectorySource
from uuv_drake.scenarios import load_scenario

OFFSET = np.array([0.0, 0.0, -0.2])
SCENARIO = load_scenario("barrel_cleaning", [f"paths.1.station_offset_W_m={OFFSET.tolist()}"])
BARREL = SCENARIO.objects[0]
X_WO = RigidTransform(RollPitchYaw(BARREL.rpy_W_rad), BARREL.position_W_m)


def test_pose_error_from_the_moved_station():
    X_WS = RigidTransform(RollPitchYaw(0.0, 0.0, 0.7), [1.0, 2.0, -3.0])
    p_WV = np.array([1.1, 1.9, -3.25])
    R_WV = RollPitchYaw(0.02, -0.03, 0.75).ToRotationMatrix().matrix()
    d = np.array([0.05, -0.02, -0.2])
    system = StationMove(X_WS)
    context = system.CreateDefaultContext()
    system.GetInputPort("pose_error_V").FixValue(context, pose_error(p_WV, R_WV, X_WS))
    # Unconnected offset and rate: both pass through.
    V = np.array([0.01, -0.02, 0.03, 0.1, 0.2, -0.05])
    system.GetInputPort("V_V_measured").FixValue(context, V)
    np.testing.assert_allclose(system.GetOutputPort("pose_error_V").Eval(context),
                               pose_error(p_WV, R_WV, X_WS), atol=1e-15)
    np.testing.assert_array_equal(system.GetOutputPort("V_V_measured").Eval(context), V)
    system.GetInputPort("station_offset_W").FixValue(context, d)
    moved = RigidTransform(X_WS.rotation(), X_WS.translation() + d)
    np.testing.assert_allclose(system.GetOutputPort("pose_error_V").Eval(context),
                               pose_error(p_WV, R_WV, moved), atol=1e-12)
    # The velocity relative to the moving set point, in V.
    d_dot = np.array([0.0, 0.01, -0.02])
    system.GetInputPort("station_velocity_W").FixValue(context, d_dot)
    expected = V.copy()
    expected[3:] -= R_WV.T @ d_dot
    np.testing.assert_allclose(system.GetOutputPort("V_V_measured").Eval(context), expected,
                               atol=1e-12)


def _paths() -> list[SmoothPath]:
    config = TrajectoryConfig()
    return [SmoothPath(transfer_path(make_model_path(c), X_WO), c, config.speed_mps,
                       config.start_stop_ramp_s) for c in SCENARIO.paths]


def test_the_vehicle_moves_to_the_paths_station_across_the_transit_before_it():
    paths = _paths()
    np.testing.assert_array_equal(paths[1].station_offset_W_m, OFFSET)
    config = SCENARIO.trajectory
    X_WG_initial = RigidTransform([0.7, 0.3, -0.8])
    plan = plan_phases(paths, config, X_WG_initial)
    source = ToolTrajectorySource(paths, config, X_WG_initial)
    moves = [k for k, seg in enumerate(plan)
             if not np.array_equal(*seg.station_offsets_W_m)]
    assert len(moves) == 1
    k = moves[0]
    move = plan[k]
    assert move.phase == Phase.TRANSIT and move.path_index == 1
    # It lasts at least as long as the station speed allows.
    assert move.duration_s >= np.linalg.norm(OFFSET) / config.station_speed_mps
    start = source.evaluate(k, 0.0, paths, plan).station_offset_W
    middle = source.evaluate(k, 0.5 * move.duration_s, paths, plan).station_offset_W
    end = source.evaluate(k, move.duration_s, paths, plan).station_offset_W
    np.testing.assert_allclose(start, 0.0, atol=1e-12)
    np.testing.assert_allclose(middle, 0.5 * OFFSET, atol=1e-3)
    np.testing.assert_allclose(end, OFFSET, atol=1e-12)
    # Its rate is the derivative of the offset.
    dt = 1e-4
    rate = source.evaluate(k, 0.5 * move.duration_s, paths, plan).station_velocity_W
    ahead = source.evaluate(k, 0.5 * move.duration_s + dt, paths, plan).station_offset_W
    np.testing.assert_allclose(rate, (ahead - middle) / dt, atol=1e-5)
    # Every phase of the second path, pressing included, holds the moved station; the
    # first path's the station itself.
    for i, seg in enumerate(plan):
        offset = source.evaluate(i, 0.5 * min(seg.duration_s, 10.0), paths, plan).station_offset_W
        if i > k:
            np.testing.assert_allclose(offset, OFFSET, atol=1e-12)
        elif i < k:
            np.testing.assert_allclose(offset, 0.0, atol=1e-12)


def test_a_first_path_with_its_own_station_needs_a_transit():
    paths = _paths()[::-1]
    with pytest.raises(Exception, match="station_offset_W_m needs a transit"):
        plan_phases(paths, SCENARIO.trajectory, None)


def test_metrics_measure_the_vehicle_from_the_moved_station():
    t = np.linspace(0.0, 10.0, 11)
    offset = np.zeros((3, 11))
    offset[2, 5:] = -0.2
    stations = station_positions_W(SCENARIO, {"station_offset_W": (t, offset)}, t)
    p_WS = SCENARIO.vehicle.X_WV_station().translation()
    np.testing.assert_allclose(stations[:5], np.tile(p_WS, (5, 1)))
    np.testing.assert_allclose(stations[5:], np.tile(p_WS + [0, 0, -0.2], (6, 1)))
    np.testing.assert_allclose(station_positions_W(SCENARIO, {}, t), np.tile(p_WS, (11, 1)))
