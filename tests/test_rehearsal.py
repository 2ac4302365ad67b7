"""Joint-space transits chosen by rehearsal (uuv_drake.planning.rehearsal)."""

import dataclasses

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw

from uuv_drake.control.arm_controller import ArmControllerConfig
from uuv_drake.planning.paths import SmoothPath, make_model_path, transfer_path
from uuv_drake.planning.phases import Phase, TrajectoryConfig, plan_phases
from uuv_drake.planning.rehearsal import TransitPlanner, wrist_flipped
from uuv_drake.plant.arm_model import make_arm_model
from uuv_drake.scenarios import load_scenario

SCENARIO = load_scenario("barrel_cleaning")
X_WV = SCENARIO.vehicle.X_WV_station()
BARREL = SCENARIO.objects[0]
X_WO = RigidTransform(RollPitchYaw(BARREL.rpy_W_rad), BARREL.position_W_m)
STOW = np.array(SCENARIO.arm.initial_q_rad)


@pytest.fixture(scope="module")
def model():
    return make_arm_model(tool_model=SCENARIO.arm.tool_model_path())


@pytest.fixture(scope="module")
def planner(model):
    return TransitPlanner(model, X_WV, ArmControllerConfig(), roll_samples=6)


def _paths() -> list[SmoothPath]:
    """The scenario's two paths, the arc ±46° from the station itself: what one constant
    roll per path tracks (a wider arc gets a planned roll, tests/test_roll_plan.py)."""
    config = TrajectoryConfig()
    configs = [SCENARIO.paths[0], dataclasses.replace(
        SCENARIO.paths[1], arc_span_rad=1.6, station_offset_W_m=[0.0, 0.0, 0.0])]
    return [SmoothPath(transfer_path(make_model_path(c), X_WO), c, config.speed_mps,
                       config.start_stop_ramp_s) for c in configs]


def _tool_pose_V(model, q) -> RigidTransform:
    context = model.plant.CreateDefaultContext()
    model.plant.SetPositions(context, q)
    return model.tool_frame.CalcPoseInWorld(context)


def test_wrist_flip_keeps_the_flange_pose(model):
    q = np.array([0.3, -0.5, 0.4, -0.6, 0.7, 0.2])
    flipped = wrist_flipped(q, model.q_lower, model.q_upper)
    assert flipped is not None
    assert not np.allclose(flipped, q)
    X, X_flipped = _tool_pose_V(model, q), _tool_pose_V(model, flipped)
    np.testing.assert_allclose(X_flipped.GetAsMatrix4(), X.GetAsMatrix4(), atol=1e-12)
    # q4 = 0 has no flip inside the Puma's q4 range [-1.92, 2.97].
    assert wrist_flipped(np.zeros(6), model.q_lower, model.q_upper) is None


def test_ik_reaches_a_pose_within_the_limits(planner, model):
    q_goal = np.array([0.2, -0.6, 0.2, 0.3, 0.6, 1.0])
    X = _tool_pose_V(model, q_goal)
    q, ok = planner.solve_ik(X, STOW)
    assert ok
    X_q = _tool_pose_V(model, q)
    assert np.linalg.norm(X_q.translation() - X.translation()) < 1e-4
    assert np.all(q >= planner.q_lower - 1e-12) and np.all(q <= planner.q_upper + 1e-12)


def test_plan_moves_across_in_joint_space_to_a_configuration_at_the_waypoint(planner, model):
    paths = _paths()
    X_WG_initial = X_WV @ _tool_pose_V(model, STOW)
    plan = plan_phases(paths, TrajectoryConfig(), X_WG_initial, planner, STOW)
    joint_moves = [seg for seg in plan if seg.q_end is not None]
    assert len(joint_moves) == len(paths)  # one move across per path
    for seg in joint_moves:
        assert seg.phase == Phase.TRANSIT
        # The configuration is the pose the Cartesian plan goes through there
        # (the end of the move across, with the path's roll) at the station.
        X_VG = _tool_pose_V(model, seg.q_end)
        run = next(s for s in plan if s.phase == Phase.RUN and s.path_index == seg.path_index)
        X_W_expected = X_WV @ X_VG
        assert np.linalg.norm(X_W_expected.translation() - seg.X_end.translation()) < 2e-4
        a_expected = run.X_start.rotation().matrix()[:, 2]
        assert np.degrees(np.arccos(np.clip(
            X_W_expected.rotation().matrix()[:, 2] @ a_expected, -1, 1))) < 0.2
    # The longitudinal path, rehearsed from its chosen start, is tracked within 1 mm.
    first = joint_moves[0]
    run = next(s for s in plan if s.phase == Phase.RUN and s.path_index == 0)
    poses = [X_WV.inverse() @ run.X_start]
    result = planner.rehearse(first.q_end, poses)
    assert result.max_position_error_m < 1e-3


class _RecordingPlanner(TransitPlanner):
    """A TransitPlanner that keeps what each choice found."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.chosen = []

    def choose(self, q_previous, poses_for_roll, X_WV=None):
        result = super().choose(q_previous, poses_for_roll, X_WV)
        self.chosen.append(result)
        return result


def _rehearsed_margins(tool_model: str) -> list:
    model = make_arm_model(tool_model=tool_model)
    planner = _RecordingPlanner(model, X_WV, SCENARIO.arm_controller)
    X_WG_initial = X_WV @ _tool_pose_V(model, STOW)
    plan_phases(_paths(), SCENARIO.trajectory, X_WG_initial, planner, STOW)
    return planner.chosen


def test_cranked_tool_keeps_the_wrist_off_its_singularity_on_the_barrel_top():
    # Straight tool: its axis is joint 6's, perpendicular to the barrel's top, and the
    # hanging forearm lines up with it somewhere along the longitudinal path (q5 = 0).
    straight = _rehearsed_margins("tool.sdf")
    assert straight[0].margin < 0.05
    # Cranked by 0.4 rad (the scenario's tool): the chosen roll keeps |sin q5| and the
    # wrist's distance to its limits above 0.3 all along the longitudinal path, and the
    # transverse arc is tracked with the wrist moving smoothly (no joint turns more
    # than 0.2 rad between 5 mm samples), though it passes near q5 = 0.
    assert SCENARIO.arm.tool_model == "tool_cranked.sdf"
    longitudinal, transverse = _rehearsed_margins(SCENARIO.arm.tool_model)
    assert longitudinal.tracked and longitudinal.margin > 0.3
    assert longitudinal.max_joint_step_rad < 0.2
    assert transverse.tracked and transverse.max_joint_step_rad < 0.2


def test_rehearsal_converges_each_sample_and_reports_the_largest_joint_step(planner, model):
    # Poses 5 mm apart along a line the arm reaches: every sample is met to 10 µm.
    q0 = np.array([0.2, -0.6, 0.2, 0.3, 0.6, 1.0])
    X0 = _tool_pose_V(model, q0)
    poses = [RigidTransform(X0.rotation(), X0.translation() + [0.005 * k, 0.0, 0.0])
             for k in range(10)]
    result = planner.rehearse(q0, poses)
    assert result.tracked and result.max_position_error_m < 1e-5
    X_end = _tool_pose_V(model, result.q_end)
    assert np.linalg.norm(X_end.translation() - poses[-1].translation()) < 1e-5
    assert 0.0 < result.max_joint_step_rad < 0.1
