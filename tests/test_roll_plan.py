"""The tool roll planned along the transverse arc (uuv_drake.planning.roll_plan) and its
use by the phases, the trajectory and the arm controller."""

import dataclasses
import tempfile
from pathlib import Path

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.framework import DiagramBuilder

from uuv_drake.planning.paths import SmoothPath, make_model_path, transfer_path
from uuv_drake.planning.phases import Phase, TrajectoryConfig, plan_phases
from uuv_drake.planning.reachability import arm_at_station
from uuv_drake.planning.rehearsal import TransitPlanner
from uuv_drake.planning.roll_plan import Q5, RollPlanner, RollProfile
from uuv_drake.planning.trajectory import ToolTrajectorySource
from uuv_drake.plant.arm_model import make_arm_model
from uuv_drake.plant.scene import add_scene
from uuv_drake.scenarios import load_scenario

SCENARIO = load_scenario("barrel_cleaning")
X_WV = SCENARIO.vehicle.X_WV_station()
BARREL = SCENARIO.objects[0]
X_WO = RigidTransform(RollPitchYaw(BARREL.rpy_W_rad), BARREL.position_W_m)
STOW = np.array(SCENARIO.arm.initial_q_rad)
WIDE_ARC_RAD = 2.4
"""±69° over the top: no constant roll tracks it from the station (the rehearsal's)."""
NARROW_ARC_RAD = 1.6
"""±46° over the top: a constant roll does."""


def _paths(span_rad: float) -> list[SmoothPath]:
    config = TrajectoryConfig()
    # Both from the station itself (the scenario's arc may ask for its own).
    configs = [SCENARIO.paths[0], dataclasses.replace(
        SCENARIO.paths[1], arc_span_rad=span_rad, station_offset_W_m=[0.0, 0.0, 0.0])]
    return [SmoothPath(transfer_path(make_model_path(c), X_WO), c, config.speed_mps,
                       config.start_stop_ramp_s) for c in configs]


@pytest.fixture(scope="module")
def roll_planner():
    with tempfile.TemporaryDirectory() as mesh_dir:
        scene = add_scene(DiagramBuilder(), SCENARIO, mesh_dir=Path(mesh_dir))
        arm, X_WV_station, X_VB = arm_at_station(scene.plant, scene.vehicle,
                                                 SCENARIO.arm.tool_model_path(), X_WV)
    return RollPlanner(arm, X_WV_station, X_VB), arm, X_VB


@pytest.fixture(scope="module")
def arm_model():
    return make_arm_model(tool_model=SCENARIO.arm.tool_model_path())


def _offset() -> float:
    return SCENARIO.arm.tool_tip_radius_m() + TrajectoryConfig().contact_clearance_m


def test_profile_interpolates_and_differentiates():
    s = np.linspace(0.0, 1.0, 11)
    profile = RollProfile(s, 0.5 + 2.0 * s, np.zeros((11, 6)))
    assert profile(0.25) == pytest.approx(1.0)
    assert profile.rate(0.6) == pytest.approx(2.0)
    assert profile(-1.0) == pytest.approx(0.5)  # clamped to the path
    assert profile(2.0) == pytest.approx(2.5)


def test_planned_roll_keeps_the_wrist_on_one_branch_and_reaches_every_pose(roll_planner):
    planner, arm, X_VB = roll_planner
    path = _paths(WIDE_ARC_RAD)[1]
    offset = _offset()
    profile = planner.plan(path, offset)
    assert profile is not None
    q5 = profile.q_rad[:, Q5]
    assert np.all(np.abs(q5) >= 0.4 - 1e-6) and len(set(np.sign(q5))) == 1
    assert np.all(profile.q_rad >= arm.q_lower + 0.03 - 1e-6)
    assert np.all(profile.q_rad <= arm.q_upper - 0.03 + 1e-6)
    # The pose commanded with the planned roll is the one the planned joints reach.
    X_WB = X_WV @ X_VB
    for s, q in zip(profile.s_m[::5], profile.q_rad[::5], strict=True):
        X = path.pose(s)
        a = X.rotation().matrix()[:, 2]
        R = X.rotation().matrix() @ RollPitchYaw(0.0, 0.0, profile(s)).ToRotationMatrix().matrix()
        X_WG = X_WB @ arm.fk(q)
        assert np.linalg.norm(X_WG.translation() - (X.translation() - offset * a)) < 2e-3
        angle = np.arccos(np.clip((np.trace(R.T @ X_WG.rotation().matrix()) - 1) / 2, -1, 1))
        assert angle < np.radians(1.5)
    # The arm's whole joint path is smooth: no wrist flip, and no joint 6 a turn away,
    # between the 2 cm samples.
    assert np.max(np.abs(np.diff(profile.q_rad, axis=0))) <= 1.0


def test_plans_with_joint_6_a_turn_away_are_refused(roll_planner):
    # From 0.2 m lower over ±83° some starts of joint 6 give a plan whose joint 6 steps by
    # 309-313 deg between two samples (the same roll, a turn away): the planner takes the
    # smoothest start instead.
    _, arm, X_VB = roll_planner
    lower = RollPlanner(arm, RigidTransform(X_WV.rotation(), X_WV.translation() + [0, 0, -0.2]),
                        X_VB)
    profile = lower.plan(_paths(2.9)[1], _offset())
    assert profile is not None
    assert np.max(np.abs(np.diff(profile.q_rad, axis=0))) < np.radians(30.0)


def test_no_profile_where_the_arm_cannot_reach(roll_planner):
    _, arm, X_VB = roll_planner
    far = RollPlanner(arm, RigidTransform(X_WV.rotation(), X_WV.translation() + [0, 0, 0.5]),
                      X_VB)
    assert far.plan(_paths(WIDE_ARC_RAD)[1], _offset()) is None


def _plan(span_rad, roll_planner, arm_model):
    planner = TransitPlanner(arm_model, X_WV, SCENARIO.arm_controller)
    context = arm_model.plant.CreateDefaultContext()
    arm_model.plant.SetPositions(context, STOW)
    X_WG_initial = X_WV @ arm_model.tool_frame.CalcPoseInWorld(context)
    paths = _paths(span_rad)
    return paths, X_WG_initial, plan_phases(paths, SCENARIO.trajectory, X_WG_initial, planner,
                                            STOW, roll_planner=roll_planner[0])


def test_phases_plan_the_roll_only_where_no_constant_roll_tracks(roll_planner, arm_model):
    # A ±46° arc: a constant roll, the controller's own roll weight.
    _, _, plan = _plan(NARROW_ARC_RAD, roll_planner, arm_model)
    assert all(seg.roll_profile is None and seg.roll_weight is None for seg in plan)
    # The wide arc: a planned roll, weight 1 from the approach to the retract.
    _, _, plan = _plan(WIDE_ARC_RAD, roll_planner, arm_model)
    second = [seg for seg in plan if seg.path_index == 1 and seg.phase != Phase.TRANSIT
              and seg.phase != Phase.DONE]
    run = next(seg for seg in second if seg.phase == Phase.RUN)
    assert run.roll_profile is not None
    assert all(seg.roll_weight == 1.0 for seg in second)
    assert all(seg.roll_weight is None for seg in plan if seg.path_index == 0)
    # The transit ends where the planned branch starts (q5 on the planned sign).
    transit = [seg for seg in plan if seg.path_index == 1 and seg.q_end is not None][-1]
    assert np.sign(transit.q_end[Q5]) == np.sign(run.roll_profile.q_rad[0, Q5])


def test_trajectory_turns_the_tool_with_the_planned_roll(roll_planner, arm_model):
    paths, X_WG_initial, plan = _plan(WIDE_ARC_RAD, roll_planner, arm_model)
    source = ToolTrajectorySource(paths, SCENARIO.trajectory, X_WG_initial)
    k = next(i for i, seg in enumerate(plan) if seg.roll_profile is not None)
    profile = plan[k].roll_profile
    tau, dt = 0.5 * plan[k].duration_s, 1e-3
    a, b = source.evaluate(k, tau, paths, plan), source.evaluate(k, tau + dt, paths, plan)
    # The commanded roll about a is the profile's at s, relative to the path's frame.
    R_path = paths[1].pose(a.s_m).rotation().matrix()
    R = R_path.T @ a.X_WG.rotation().matrix()
    assert np.arctan2(R[1, 0], R[0, 0]) == pytest.approx(
        np.arctan2(np.sin(profile(a.s_m)), np.cos(profile(a.s_m))), abs=1e-9)
    assert a.roll_weight == 1.0
    # Its angular velocity includes the roll's rate (finite difference of the pose).
    dR = b.X_WG.rotation().matrix() @ a.X_WG.rotation().matrix().T
    w_fd = np.array([dR[2, 1] - dR[1, 2], dR[0, 2] - dR[2, 0], dR[1, 0] - dR[0, 1]]) / (2 * dt)
    assert np.linalg.norm(w_fd - a.V_WG[:3]) < 0.02 * np.linalg.norm(a.V_WG[:3]) + 1e-4
