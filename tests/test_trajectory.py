"""ToolTrajectorySource (phases, hold until force_reached, velocity) and reachability."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from uuv_drake.errors import UnreachablePathError
from uuv_drake.plant.arm_model import tool_tip_radius_m
from uuv_drake.planning.paths import PathConfig, SmoothPath, make_model_path, transfer_path
from uuv_drake.planning.phases import Phase, TrajectoryConfig, plan_phases
from uuv_drake.planning.trajectory import ToolTrajectorySource

MODELS = Path(__file__).resolve().parents[1] / "models"
X_WO = RigidTransform(RollPitchYaw(0.0, 0.0, 0.3), [0.8, 0.1, -1.1])
CONFIG = TrajectoryConfig(start_stop_ramp_s=1.0, press_ramp_s=0.5, end_dwell_s=0.2,
                          release_ramp_s=0.3, approach_standoff_m=0.01, retract_distance_m=0.01,
                          move_ramp_s=0.2)


def short_paths() -> list[SmoothPath]:
    line = PathConfig(name="longitudinal", line_length_m=0.06, force_ramp_s=0.5)
    arc = PathConfig(name="transverse", kind="barrel_transverse", segment_forces_N=[60.0, 90.0],
                     arc_span_rad=0.2, force_ramp_s=0.5)
    return [
        SmoothPath(transfer_path(make_model_path(c), X_WO), c, CONFIG.speed_mps,
                   CONFIG.start_stop_ramp_s)
        for c in (line, arc)
    ]


@pytest.fixture(scope="module")
def source():
    return ToolTrajectorySource(short_paths(), CONFIG)


def outputs(system, context) -> dict[str, np.ndarray]:
    names = ["p_WG_desired", "R_WG_desired", "V_WG_desired", "F_setpoint_W", "force_setpoint_N",
             "path_s_m", "phase", "path_index"]
    out = {n: system.GetOutputPort(n).Eval(context).copy() for n in names}
    out["X_WG_desired"] = system.GetOutputPort("X_WG_desired").Eval(context)
    return out


def press_start_s(system) -> float:
    t = 0.0
    for seg in system.plan:
        if seg.phase == Phase.PRESS:
            return t
        t += seg.duration_s
    raise AssertionError("no PRESS phase")


def test_force_not_reached_holds_the_first_point_for_any_t(source):
    paths = source._paths
    contact = paths[0].pose(0.0)
    a0 = contact.rotation().matrix()[:, 2]
    # G is held the tip radius plus the contact clearance off the surface (guarded move).
    p_contact = contact.translation() - (tool_tip_radius_m() + CONFIG.contact_clearance_m) * a0
    simulator = Simulator(source)
    context = simulator.get_mutable_context()
    source.GetInputPort("force_reached").FixValue(context, [0.0])
    # Approach: starts at the standoff along −a.
    np.testing.assert_allclose(outputs(source, context)["p_WG_desired"],
                               p_contact - CONFIG.approach_standoff_m * a0, atol=1e-9)
    t_press = press_start_s(source)
    for t in (t_press + 0.1, t_press + CONFIG.press_ramp_s + 0.1, 5.0, 12.0):
        simulator.AdvanceTo(t)
        out = outputs(source, context)
        assert out["phase"][0] == Phase.PRESS
        np.testing.assert_allclose(out["p_WG_desired"], p_contact, atol=1e-9)
        np.testing.assert_allclose(out["V_WG_desired"], 0.0, atol=1e-12)
        assert out["path_s_m"][0] == 0.0
    assert out["force_setpoint_N"][0] == pytest.approx(60.0)
    np.testing.assert_allclose(out["F_setpoint_W"], 60.0 * a0, atol=1e-9)
    # Outputs are functions of the state, not of t: direct evaluation at other times agrees.
    held = context.get_discrete_state_vector().CopyToVector()
    for t in (0.0, 100.0, 1e4):
        probe = source.CreateDefaultContext()
        probe.SetTime(t)
        probe.SetDiscreteState(held)
        source.GetInputPort("force_reached").FixValue(probe, [0.0])
        np.testing.assert_allclose(outputs(source, probe)["p_WG_desired"], p_contact, atol=1e-9)
    R = out["X_WG_desired"].rotation().matrix()
    np.testing.assert_allclose(out["R_WG_desired"], R.flatten(), atol=1e-12)
    np.testing.assert_allclose(R[:, 2], a0, atol=1e-9)  # z_G = a, into the surface

    # Force reached: the tool runs the path, at the set speed, and goes on to the next path.
    source.GetInputPort("force_reached").FixValue(context, [1.0])
    t0 = context.get_time()
    simulator.AdvanceTo(t0 + 0.01)
    assert outputs(source, context)["phase"][0] == Phase.RUN
    ramp = CONFIG.start_stop_ramp_s
    simulator.AdvanceTo(t0 + ramp + 0.2)
    before = outputs(source, context)
    simulator.AdvanceTo(t0 + ramp + 0.5)
    after = outputs(source, context)
    assert after["phase"][0] == Phase.RUN
    v = (after["p_WG_desired"] - before["p_WG_desired"]) / 0.3
    np.testing.assert_allclose(np.linalg.norm(v), CONFIG.speed_mps, rtol=0.01)
    np.testing.assert_allclose(after["V_WG_desired"][3:], v, atol=2e-4)
    assert after["path_s_m"][0] > before["path_s_m"][0] > 0
    simulator.AdvanceTo(source.nominal_duration_s() + 20.0)
    final = outputs(source, context)
    assert final["phase"][0] == Phase.DONE and final["path_index"][0] == 1
    assert final["force_setpoint_N"][0] == 0.0


def test_phase_sequence_and_force_ramps(source):
    plan = source.plan
    kinds = [seg.phase for seg in plan]
    first = [Phase.APPROACH, Phase.PRESS, Phase.RUN, Phase.DWELL, Phase.RELEASE, Phase.RETRACT]
    assert kinds[:6] == first
    assert kinds[6:9] == [Phase.TRANSIT] * 3  # up, across, down to the next standoff
    assert kinds[9:15] == first and kinds[-1] == Phase.DONE
    # PRESS ramps 0 → 60 N; RELEASE ramps the last setpoint → 0 N; RUN follows F(s).
    k_press = kinds.index(Phase.PRESS)
    assert source.evaluate(k_press, 0.0).force_N == pytest.approx(0.0)
    assert source.evaluate(k_press, CONFIG.press_ramp_s).force_N == pytest.approx(60.0)
    k_run = kinds.index(Phase.RUN)
    path = plan[k_run].path
    t_mid = path.duration_s / 2
    assert source.evaluate(k_run, t_mid).force_N == pytest.approx(90.0)
    k_release = kinds.index(Phase.RELEASE)
    assert source.evaluate(k_release, CONFIG.release_ramp_s).force_N == pytest.approx(0.0)
    # Moves are continuous: each phase starts where the previous one ended.
    for k in range(len(plan) - 1):
        prev, nxt = plan[k], plan[k + 1]
        end = source.evaluate(k, prev.duration_s).X_WG
        np.testing.assert_allclose(end.translation(), nxt.X_start.translation(), atol=1e-6)
    # Transits stay above the object: never lower than the lower of their two ends.
    for k, seg in enumerate(plan):
        if seg.phase == Phase.TRANSIT:
            z = [source.evaluate(k, t).X_WG.translation()[2]
                 for t in np.linspace(0, seg.duration_s, 20)]
            lowest_end = min(seg.X_start.translation()[2], seg.X_end.translation()[2])
            assert min(z) >= lowest_end - 1e-9


def test_angular_velocity_matches_orientation_change(source):
    k_run = [seg.phase for seg in source.plan].index(Phase.RUN, 4)  # the arc: it turns
    seg = source.plan[k_run]
    t, dt = seg.duration_s / 2, 1e-3
    R0 = source.evaluate(k_run, t).X_WG.rotation()
    R1 = source.evaluate(k_run, t + dt).X_WG.rotation()
    aa = (R1 @ R0.inverse()).ToAngleAxis()
    omega_fd = aa.axis() * aa.angle() / dt
    omega = source.evaluate(k_run, t + dt / 2).V_WG[:3]
    assert np.linalg.norm(omega) > 0.05
    np.testing.assert_allclose(omega, omega_fd, atol=2e-3)


def test_outputs_do_not_feed_through_from_force_reached(source):
    assert not source.HasAnyDirectFeedthrough()


# --- reachability ------------------------------------------------------------------------

needs_models = pytest.mark.skipif(
    not (MODELS / "puma560.sdf").is_file(), reason="models/puma560.sdf not present yet"
)


@needs_models
def test_reachable_path_solves_and_unreachable_point_raises():
    from uuv_drake.planning.reachability import (
        ArmIkModel,
        ReachabilityConfig,
        check_reachable,
        path_tool_poses,
    )

    arm = ArmIkModel.from_models()
    # A pose the arm surely reaches: its own FK; then a small line through it.
    q_home = np.array([0.0, 0.8, -2.2, 0.0, -0.6, 0.0])
    X_BG_home = arm.fk(q_home)
    X_WV = RigidTransform(RollPitchYaw(0.0, 0.0, 0.2), [0.3, -0.2, 0.0])
    X_VB = RigidTransform(RollPitchYaw(np.pi, 0.0, 0.0), [0.1, 0.0, -0.5])  # base hangs, z down
    X_WG = X_WV @ X_VB @ X_BG_home
    # Step toward the base (the home pose is near the edge of the workspace already).
    inward = (X_WV @ X_VB).translation() - X_WG.translation()
    inward /= np.linalg.norm(inward)
    poses = [RigidTransform(X_WG.rotation(), X_WG.translation() + 0.01 * k * inward)
             for k in range(8)]
    q = check_reachable(arm, X_WV, X_VB, poses, config=ReachabilityConfig(), q_start=q_home)
    assert q.shape == (8, 6)
    for q_k, X in zip(q, poses, strict=True):
        reached = X_WV @ X_VB @ arm.fk(q_k)
        assert np.linalg.norm(reached.translation() - X.translation()) < 1e-3
    assert np.all(q >= arm.q_lower) and np.all(q <= arm.q_upper)

    far = [*poses[:3], RigidTransform(X_WG.rotation(), X_WG.translation() - 3.0 * inward)]
    with pytest.raises(UnreachablePathError, match=r"point 3 \(s = 0\.030 m\).*misses it by") as e:
        check_reachable(arm, X_WV, X_VB, far, s_m=[0.0, 0.01, 0.02, 0.03], q_start=q_home)
    reach = 0.4318 + 0.4318 + 0.15005 + 0.2  # upper arm + forearm + shoulder offset + tool
    assert e.value.index == 3 and e.value.distance_m > 3.0 - reach - 0.2

    # A SmoothPath's sampled poses go straight in.
    s, path_poses = path_tool_poses(short_paths()[0], 0.02, tip_radius_m=0.025)
    assert len(path_poses) == len(s) >= 3


def test_reachability_leaves_the_tool_roll_free_by_default():
    from pydrake.math import RotationMatrix

    from uuv_drake.planning.reachability import (
        ArmIkModel,
        ReachabilityConfig,
        check_reachable,
        pose_error,
    )
    from uuv_drake.plant.scene import resolve_tool_model

    X = RigidTransform(RollPitchYaw(0.3, -0.2, 0.1), [0.4, 0.1, -0.2])
    rolled = X @ RigidTransform(RotationMatrix.MakeZRotation(1.0))
    assert pose_error(rolled, X)[1] == pytest.approx(1.0)
    assert pose_error(rolled, X, roll_free=True) == pytest.approx((0.0, 0.0), abs=1e-7)

    # A cranked tool: the same tip position and axis at another roll is another wrist
    # configuration; the check finds one and reaches position and axis.
    arm = ArmIkModel.from_models(tool_sdf=resolve_tool_model("tool_cranked.sdf"))
    q_home = np.array([0.0, 0.8, -2.2, 0.0, -0.6, 0.0])
    X_BG = arm.fk(q_home) @ RigidTransform(RotationMatrix.MakeZRotation(np.pi))
    config = ReachabilityConfig()
    assert config.tool_roll_free
    (q,) = check_reachable(arm, RigidTransform(), RigidTransform(), [X_BG], config=config,
                           q_start=q_home)
    e_p, e_axis = pose_error(arm.fk(q), X_BG, roll_free=True)
    assert e_p <= config.position_tolerance_m and e_axis <= config.orientation_tolerance_rad


def test_friction_feedforward_adds_the_sliding_friction_along_the_motion():
    """friction_coefficient μ: while the path runs, F_expected_W is F* along a
    plus μ F* along the motion (across a); at rest, or with μ = 0, it is F* a.
    F_setpoint_W (the arm's) stays F* a."""
    mu = 0.3
    plain = ToolTrajectorySource(short_paths(), CONFIG, friction_coefficient=0.0)
    with_friction = ToolTrajectorySource(short_paths(), CONFIG, friction_coefficient=mu)
    k = next(i for i, seg in enumerate(with_friction.plan) if seg.phase == Phase.RUN)
    cruising = CONFIG.start_stop_ramp_s + 0.5  # past the speed-up: ṡ = speed_mps
    sample = with_friction.evaluate(k, cruising)
    a, F = sample.a_W, sample.F_W
    assert sample.s_dot_mps == pytest.approx(CONFIG.speed_mps)
    assert float(F @ a) == pytest.approx(sample.force_N, rel=1e-12)
    across = F - float(F @ a) * a
    weight = np.tanh(CONFIG.speed_mps / 0.002)  # ToolTrajectorySource's friction_fade_speed_mps
    assert np.linalg.norm(across) == pytest.approx(mu * weight * sample.force_N, rel=1e-12)
    v = sample.V_WG[3:] - float(sample.V_WG[3:] @ a) * a  # the tool's motion across a
    assert float(across @ v) / (np.linalg.norm(across) * np.linalg.norm(v)) > 0.999
    # At the path's first instant (ṡ = 0) and without the option: the set force along a.
    start = with_friction.evaluate(k, 0.0)
    assert start.s_dot_mps == 0.0 and start.F_W is None
    assert plain.evaluate(k, cruising).F_W is None
    context = with_friction.CreateDefaultContext()
    context.SetDiscreteState([float(k), cruising, 0.0, 0.0])
    with_friction.GetInputPort("force_reached").FixValue(context, [1.0])
    np.testing.assert_allclose(with_friction.GetOutputPort("F_expected_W").Eval(context), F,
                               atol=1e-12)
    np.testing.assert_allclose(with_friction.GetOutputPort("F_setpoint_W").Eval(context),
                               sample.force_N * a, atol=1e-12)


class _HeldPaths:
    """A list of paths in abstract state, shared (not copied) when Drake copies the state."""

    def __init__(self, paths):
        self.paths = paths

    def __deepcopy__(self, memo):
        return self


class _PathSource(LeafSystem):
    """Outputs the path objects held in its abstract state, as PathPlanner does."""

    def __init__(self):
        super().__init__()
        self.index = self.DeclareAbstractState(AbstractValue.Make(_HeldPaths([])))
        self.DeclareAbstractOutputPort(
            "planned_paths", lambda: AbstractValue.Make([]),
            lambda context, output: output.set_value(
                context.get_abstract_state(self.index).get_value().paths),
            prerequisites_of_calc={self.abstract_state_ticket(self.index)})


def test_run_time_plan_is_made_once_per_set_of_paths_and_follows_new_ones(monkeypatch):
    """paths=None: the plan is a cache entry of planned_paths, made once for the path
    objects that arrive, however often their port is marked changed, and made anew when
    other paths arrive (never a stale plan of earlier ones)."""
    from uuv_drake.planning import trajectory

    made = []
    monkeypatch.setattr(trajectory, "plan_phases",
                        lambda paths, *args, **kw: made.append(paths) or plan_phases(paths, *args, **kw))
    builder = DiagramBuilder()
    held = builder.AddSystem(_PathSource())
    source = builder.AddSystem(ToolTrajectorySource(
        None, CONFIG, X_WG_initial=RigidTransform([0.5, 0.0, -0.6])))
    builder.Connect(held.GetOutputPort("planned_paths"), source.GetInputPort("planned_paths"))
    diagram = builder.Build()
    root = diagram.CreateDefaultContext()
    context = source.GetMyContextFromRoot(root)
    source.GetInputPort("force_reached").FixValue(context, [0.0])
    held_context = held.GetMyMutableContextFromRoot(root)

    def hold(paths):
        held_context.get_mutable_abstract_state(held.index).set_value(_HeldPaths(paths))

    assert source.plan_in(context) == [] and not made
    assert source.GetOutputPort("phase").Eval(context)[0] == Phase.WAIT
    both = short_paths()
    hold(both)
    plan = source.plan_in(context)
    assert sum(seg.phase == Phase.RUN for seg in plan) == 2 and len(made) == 1
    hold(both)  # the same path objects again (the planner's every update): no new plan
    assert all(a is b for a, b in zip(source.plan_in(context), plan)) and len(made) == 1
    hold(both[:1])
    assert sum(seg.phase == Phase.RUN for seg in source.plan_in(context)) == 1
    assert len(made) == 2


def test_abort_backs_the_tool_off_along_the_normal_from_where_it_was_and_holds():
    """The safety monitor's abort mid-path: from that pose the tool goes back along −a by
    retract_distance_m with no force, and then holds there (DONE) for good."""
    system = ToolTrajectorySource(short_paths(), CONFIG)
    context = system.CreateDefaultContext()
    system.GetInputPort("force_reached").FixValue(context, [1.0])
    abort = system.GetInputPort("abort").FixValue(context, [0.0])
    simulator = Simulator(system, context)
    t_run = press_start_s(system) + CONFIG.press_ramp_s + 0.6
    simulator.AdvanceTo(t_run)
    at_abort = outputs(system, context)
    assert at_abort["phase"][0] == Phase.RUN and at_abort["force_setpoint_N"][0] > 0
    abort.GetMutableData().set_value([1.0])
    simulator.AdvanceTo(t_run + 0.01)
    abort.GetMutableData().set_value([0.0])  # latched in the trajectory: one pulse is enough
    start = outputs(system, context)
    assert start["phase"][0] == Phase.RETRACT and start["force_setpoint_N"][0] == 0.0
    simulator.AdvanceTo(t_run + system.abort_retract_duration_s() + 0.1)
    end = outputs(system, context)
    a = at_abort["R_WG_desired"].reshape(3, 3)[:, 2]
    np.testing.assert_allclose(end["p_WG_desired"],
                               at_abort["p_WG_desired"] - CONFIG.retract_distance_m * a,
                               atol=2e-4)  # the pose moved one update before the abort
    assert end["phase"][0] == Phase.DONE
    np.testing.assert_allclose(end["V_WG_desired"], 0.0)
    simulator.AdvanceTo(t_run + system.abort_retract_duration_s() + 2.0)
    np.testing.assert_allclose(outputs(system, context)["p_WG_desired"], end["p_WG_desired"])
