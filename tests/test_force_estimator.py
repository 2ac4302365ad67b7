"""ForceEstimator: tool force from shaft load torques, underwater, arm and vehicle moving.

Ground truth is independent of the estimator's recursive Newton-Euler: the
plant's forward dynamics (articulated-body) with the contact force applied as an
ExternallyAppliedSpatialForce and the hydrodynamic forces (buoyancy, drag,
added mass of plant/hydrodynamics.py; their acceleration dependence solved by
fixed-point iteration) gives v̇; the true shaft torque is u - N²I v̇; the plant's
reaction-force output gives the arm's wrench on the vehicle at the weld.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
from pydrake.geometry import CollisionFilterDeclaration
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, ExternallyAppliedSpatialForce
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from uuv_drake.control.force_estimator import (
    ForceEstimator,
    ForceEstimatorConfig,
    damped_pseudo_inverse_solve,
    link_hydrodynamics_from,
)
from uuv_drake.control.puma_force import (
    paper_tool_force_first_four_joints,
    puma_first_four_torque_map,
)
from uuv_drake.plant.arm_model import tool_contact_point_G
from uuv_drake.plant.drives import (
    ARM_JOINT_NAMES,
    JointDrivesConfig,
    arm_torque_limits_Nm,
    configure_joint_actuators,
)
from uuv_drake.plant.hydro_bodies import add_hydrodynamics
from uuv_drake.plant.hydro_config import CurrentConfig, HydrodynamicsConfig
from uuv_drake.plant.hydrodynamics import HydrodynamicForces
from uuv_drake.plant.puma import PUMA560_QLIM_rad

MODELS_DIR = Path(__file__).resolve().parent.parent / "models"
P_6G_m = np.array([0.0, 0.0, 0.175])  # tool_tip in the flange frame (models/tool.sdf)
TOOL_NAMES = ["tool.sdf", "tool_cranked.sdf"]
N_CASES = 20


def _underwater_rig(tool_name: str = "tool.sdf"):
    """uuv (floating) + Puma under arm_mount + tool, hydrodynamics on everything, no contact."""
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    parser = Parser(plant)
    parser.package_map().AddPackageXml(str(MODELS_DIR / "package.xml"))
    (vehicle,) = parser.AddModels(str(MODELS_DIR / "uuv.sdf"))
    (arm,) = parser.AddModels(str(MODELS_DIR / "puma560.sdf"))
    (tool,) = parser.AddModels(str(MODELS_DIR / tool_name))
    weld = plant.WeldFrames(
        plant.GetFrameByName("arm_mount", vehicle), plant.GetFrameByName("puma_base", arm)
    )
    plant.WeldFrames(plant.GetFrameByName("puma_flange", arm), plant.GetFrameByName("tool_body"))
    drives = JointDrivesConfig()
    configure_joint_actuators(plant, arm, drives)
    model = add_hydrodynamics(plant, scene_graph, plant.GetBodyByName("hull", vehicle),
                              HydrodynamicsConfig())
    plant.Finalize()
    everything = (plant.CollectRegisteredGeometries(
        [plant.get_body(b) for i in (vehicle, arm, tool) for b in plant.GetBodyIndices(i)]))
    scene_graph.collision_filter_manager().Apply(
        CollisionFilterDeclaration().ExcludeWithin(everything))
    hydro = HydrodynamicForces(plant, model, CurrentConfig(velocity_W_mps=[0.1, 0.05, 0.0]),
                               time_step=1e-3)
    diagram = builder.Build()
    return diagram, plant, vehicle, arm, tool, weld, hydro, drives


def _forward(plant, context, arm, tool, hydro, u, F_e_W, p_tool_P):
    """v̇ of the plant for actuation u, contact force F_e_W on the tool at P, hydro forces."""
    plant.get_actuation_input_port(arm).FixValue(context, u)
    contact = ExternallyAppliedSpatialForce()
    contact.body_index = plant.GetBodyByName("tool_body", tool).index()
    contact.p_BoBq_B = p_tool_P
    contact.F_Bq_W = SpatialForce(np.zeros(3), F_e_W)
    bodies = [plant.GetBodyByName(p.body_name, plant.GetModelInstanceByName(p.model_name))
              for p in hydro.model.bodies]
    vdot = np.zeros(plant.num_velocities())
    for _ in range(200):
        F = hydro.CalcHydroWrenches(context, vdot)
        forces = [contact]
        for body, params, F_b in zip(bodies, hydro.model.bodies, F):
            f = ExternallyAppliedSpatialForce()
            f.body_index = body.index()
            f.p_BoBq_B = params.p_BC_m
            f.F_Bq_W = SpatialForce(F_b)
            forces.append(f)
        plant.get_applied_spatial_force_input_port().FixValue(context, forces)
        vdot_new = plant.EvalTimeDerivatives(context).get_generalized_velocity().CopyToVector()
        if np.max(np.abs(vdot_new - vdot)) < 1e-11:
            return vdot_new
        vdot = vdot_new
    raise AssertionError("added-mass fixed point did not converge")


@pytest.mark.parametrize("tool_name", TOOL_NAMES)
def test_recovers_tool_force_underwater_20_random_configurations(tool_name):
    diagram, plant, vehicle, arm, tool, weld, hydro, drives = _underwater_rig(tool_name)
    root = diagram.CreateDefaultContext()
    context = plant.GetMyMutableContextFromRoot(root)
    config = ForceEstimatorConfig()
    p_GP = tool_contact_point_G(tool_name)
    estimator = ForceEstimator(
        plant, config, link_hydrodynamics_from(hydro, plant, ["puma560", "tool"]),
        p_GP_contact_m=p_GP)
    hull = plant.GetBodyByName("hull", vehicle)
    arm_v = [plant.GetJointByName(n, arm).velocity_start() for n in ARM_JOINT_NAMES]
    reflected = drives.reflected_inertia_kgm2()
    # The tool point P in the flange frame 6 (= tool_body): G's pose there, then p_GP.
    X_6G = plant.GetFrameByName("tool_tip").GetFixedPoseInBodyFrame()
    R_6G = X_6G.rotation().matrix()
    p_tool_P = X_6G.translation() + R_6G @ p_GP
    X_V0 = plant.GetFrameByName("arm_mount", vehicle).GetFixedPoseInBodyFrame()
    rng = np.random.default_rng(20240601)
    worst_force, worst_wrench, worst_paper = 0.0, 0.0, 0.0
    for _ in range(N_CASES):
        lo, hi = PUMA560_QLIM_rad[:, 0], PUMA560_QLIM_rad[:, 1]
        q = lo + (hi - lo) * (0.15 + 0.7 * rng.random(6))
        q[4] = np.sign(rng.standard_normal()) * rng.uniform(0.3, 1.5)  # off the wrist singularity
        plant.SetFreeBodyPose(context, hull, RigidTransform(
            RollPitchYaw(rng.uniform(-0.1, 0.1, 3)), rng.uniform(-1, 1, 3)))
        plant.SetPositions(context, arm, q)
        v = np.zeros(plant.num_velocities())
        v[:6] = np.concatenate([rng.uniform(-0.05, 0.05, 3), rng.uniform(-0.1, 0.1, 3)])
        v[arm_v] = rng.uniform(-0.5, 0.5, 6)
        plant.SetVelocities(context, v)
        u = rng.uniform(-0.5, 0.5, 6) * arm_torque_limits_Nm()
        F_imp_W = rng.standard_normal(3)
        F_imp_W *= rng.uniform(20.0, 120.0) / np.linalg.norm(F_imp_W)
        vdot = _forward(plant, context, arm, tool, hydro, u, -F_imp_W, p_tool_P)

        shaft = u - reflected * vdot[arm_v]
        F_G, F_W, wrench_C, M_ez, *_ = estimator.estimate(
            plant.GetPositionsAndVelocities(context), shaft, vdot[arm_v], vdot[:6])
        assert np.linalg.norm(F_W - F_imp_W) < 0.02 * np.linalg.norm(F_imp_W)
        R_WG = plant.GetFrameByName("tool_tip").CalcPoseInWorld(context).rotation()
        np.testing.assert_allclose(F_G, R_WG.inverse() @ F_imp_W,
                                   atol=0.02 * np.linalg.norm(F_imp_W))
        worst_force = max(worst_force, np.linalg.norm(F_W - F_imp_W) / np.linalg.norm(F_imp_W))

        # The paper's closed form (joints 1-4) agrees with the pseudo-inverse over all six.
        F_paper_G = paper_tool_force_first_four_joints(q, M_ez, p_tool_P, R_6G)
        if np.linalg.cond(puma_first_four_torque_map(q, p_tool_P, R_6G)) < 50.0:
            assert np.linalg.norm(F_paper_G - F_G) < 0.02 * np.linalg.norm(F_G)
            worst_paper = max(worst_paper, np.linalg.norm(F_paper_G - F_G) / np.linalg.norm(F_G))

        # Arm on vehicle = minus the weld's reaction on the arm, carried to the CB, in V.
        reaction = plant.get_reaction_forces_output_port().Eval(context)[int(weld.index())]
        m_0, f_0 = -reaction.rotational(), -reaction.translational()
        R_V0 = X_V0.rotation().matrix()
        f_V = R_V0 @ f_0
        m_V = R_V0 @ m_0 + np.cross(X_V0.translation(), f_V)
        truth = np.concatenate([m_V, f_V])
        err = np.abs(wrench_C - truth)
        assert np.max(err[3:]) < 0.01 * np.linalg.norm(f_V) + 1e-6
        assert np.max(err[:3]) < 0.01 * np.linalg.norm(m_V) + 1e-6
        worst_wrench = max(worst_wrench, np.max(err[3:]) / np.linalg.norm(f_V))
    print(f"worst force error {100 * worst_force:.3g} %, paper-form {100 * worst_paper:.3g} %, "
          f"vehicle wrench {100 * worst_wrench:.3g} %")


def test_system_ports_and_per_step_cost():
    _diagram, plant, _vehicle, arm, _tool, _weld, hydro, _drives = _underwater_rig()
    estimator = ForceEstimator(
        plant, ForceEstimatorConfig(), link_hydrodynamics_from(hydro, plant, ["puma560", "tool"])
    )
    plant_context = plant.CreateDefaultContext()
    q = np.array([0.2, -0.6, 0.5, 0.4, 0.9, 0.1])
    plant.SetPositions(plant_context, arm, q)
    context = estimator.CreateDefaultContext()
    estimator.GetInputPort("state").FixValue(
        context, plant.GetPositionsAndVelocities(plant_context))
    estimator.GetInputPort("tau_load_observed").FixValue(context, np.zeros(6))
    simulator = Simulator(estimator, context)
    simulator.AdvanceTo(0.01)
    n = 200
    start = time.perf_counter()
    simulator.AdvanceTo(0.01 + n * 1e-3)
    per_step_us = (time.perf_counter() - start) / n * 1e6
    print(f"ForceEstimator: {per_step_us:.0f} us/step (simulator, update event + dispatch)")
    # Zero load torque on a still arm: M_ez = -M_wz, a finite force; ports have sizes.
    assert estimator.GetOutputPort("F_G_estimated").Eval(context).shape == (3,)
    assert estimator.GetOutputPort("wrench_arm_on_vehicle_C").Eval(context).shape == (6,)
    assert np.all(np.isfinite(estimator.GetOutputPort("F_W_estimated").Eval(context)))


def test_damped_pseudo_inverse_exact_when_well_conditioned_and_bounded_when_singular():
    A = np.array([[1.0, 0.0], [0.0, 0.5], [0.0, 0.0]])
    x = damped_pseudo_inverse_solve(A, np.array([2.0, 1.0, 0.0]), 0.05, 0.02)
    np.testing.assert_allclose(x, [2.0, 2.0], rtol=1e-12)
    singular = np.array([[1.0, 0.0], [0.0, 0.0], [0.0, 0.0]])
    x = damped_pseudo_inverse_solve(singular, np.array([1.0, 0.0, 0.0]), 0.05, 0.02)
    assert x[0] == pytest.approx(1.0 / (1.0 + 0.02**2), rel=1e-12)
    assert x[1] == 0.0


def test_paper_closed_form_known_force():
    """Joint torques of a known force, computed by hand from the DH frames, give it back."""
    q = np.array([0.4, -0.3, 0.8, 0.5, 0.7, -0.2])
    F_G = np.array([12.0, -7.0, 55.0])
    B = puma_first_four_torque_map(q, P_6G_m)
    F_back = paper_tool_force_first_four_joints(q, B @ F_G, P_6G_m)
    np.testing.assert_allclose(F_back, F_G, rtol=1e-9)
    # q = 0, force along world z (= frame-0 z) at the tool: joint 1's axis is z, so
    # no torque on it; joint 2 carries the lever a2 (+ a3) in the horizontal plane.
    B0 = puma_first_four_torque_map(np.zeros(6), P_6G_m)
    from uuv_drake.plant.puma import puma_fk

    R_0G = puma_fk(np.zeros(6))[:3, :3]
    tau = B0 @ (R_0G.T @ np.array([0.0, 0.0, 10.0]))
    assert tau[0] == pytest.approx(0.0, abs=1e-12)
    assert abs(tau[1]) == pytest.approx(10.0 * (0.4318 + 0.0203), rel=1e-9)


def test_predicted_contact_wrench_is_the_lagged_setpoint_pushed_back_at_the_tool():
    """wrench_contact_predicted_C: the setpoint through setpoint_lag_s, applied as −F at
    the contact point P, taken about the vehicle's C in V (computed here by hand)."""
    _diagram, plant, vehicle, arm, tool, _weld, hydro, _drives = _underwater_rig()
    config = ForceEstimatorConfig(setpoint_lag_s=0.05)
    estimator = ForceEstimator(plant, config,
                               link_hydrodynamics_from(hydro, plant, ["puma560", "tool"]))
    plant_context = plant.CreateDefaultContext()
    q = np.array([0.2, -0.6, 0.5, 0.4, 0.9, 0.1])
    plant.SetPositions(plant_context, arm, q)
    X_WV = RigidTransform(RollPitchYaw(0.05, -0.03, 0.4), [0.3, -0.2, 0.1])
    plant.SetFreeBodyPose(plant_context, plant.GetBodyByName("hull", vehicle), X_WV)
    context = estimator.CreateDefaultContext()
    estimator.GetInputPort("state").FixValue(
        context, plant.GetPositionsAndVelocities(plant_context))
    estimator.GetInputPort("tau_load_observed").FixValue(context, np.zeros(6))
    F_W = np.array([10.0, -20.0, -60.0])
    estimator.GetInputPort("F_setpoint_W").FixValue(context, F_W)
    simulator = Simulator(estimator, context)
    t = 0.05
    simulator.AdvanceTo(t)
    steps = round(t / 1e-3)  # updates at 0, 1, …, 49 ms (50 ms is the next step)
    fraction = 1.0 - np.exp(-1e-3 / config.setpoint_lag_s)
    F_pred = F_W * (1.0 - (1.0 - fraction) ** steps)
    # By hand: −F_pred at P, about C (= V's origin), in V.
    G = plant.GetFrameByName("tool_tip", tool)
    p_WP = plant.CalcPointsPositions(plant_context, G, tool_contact_point_G(),
                                     plant.world_frame()).ravel()
    R_VW = X_WV.rotation().inverse()
    f_V = R_VW @ -F_pred
    m_V = np.cross(R_VW @ (p_WP - X_WV.translation()), f_V)
    predicted = estimator.GetOutputPort("wrench_contact_predicted_C").Eval(context)
    np.testing.assert_allclose(predicted, np.concatenate([m_V, f_V]), atol=1e-9)
    # Unconnected setpoint: zero.
    bare = estimator.CreateDefaultContext()
    estimator.GetInputPort("state").FixValue(bare, plant.GetPositionsAndVelocities(plant_context))
    estimator.GetInputPort("tau_load_observed").FixValue(bare, np.zeros(6))
    Simulator(estimator, bare).AdvanceTo(0.01)
    assert not estimator.GetOutputPort("wrench_contact_predicted_C").Eval(bare).any()


def test_closed_form_smallest_eigenvalue_matches_numpy_near_singular_and_diagonal():
    from uuv_drake.control.force_estimator import _smallest_eigenvalue_3x3

    rng = np.random.default_rng(11)
    for i in range(2000):
        A = rng.normal(size=(6, 3)) * rng.choice([1e-3, 1e-1, 1.0, 10.0])
        if i % 4 == 0:  # a nearly dependent column: J_P's rank loss at a singularity
            A[:, 2] = 0.5 * A[:, 0] + 1e-7 * A[:, 1]
        S = A.T @ A
        assert _smallest_eigenvalue_3x3(S) == pytest.approx(
            np.linalg.eigvalsh(S)[0], abs=1e-13 * np.linalg.norm(S))
    for S in (np.diag([3.0, 1.0, 2.0]), np.eye(3), np.zeros((3, 3))):
        assert _smallest_eigenvalue_3x3(S) == np.linalg.eigvalsh(S)[0]


def test_free_water_learning_tares_a_model_error_before_the_press():
    """A constant error in the load torques (the controller's model wrong by delta): while
    the phase input is a free-water phase the estimate learns it; once the phase changes
    (the press) the learned error is subtracted and the estimate of a free tool is ~zero;
    with no free-water phase it stays in the estimate."""
    from uuv_drake.control.free_water_learning import FreeWaterLearning
    from uuv_drake.plant.drives import JointDrivesConfig

    _diagram, plant, _vehicle, arm, _tool, _weld, hydro, _drives = _underwater_rig()
    link_hydro = link_hydrodynamics_from(hydro, plant, ["puma560", "tool"])
    plant_context = plant.CreateDefaultContext()
    plant.SetPositions(plant_context, arm, np.array([0.2, -0.6, 0.5, 0.4, 0.9, 0.1]))
    state = plant.GetPositionsAndVelocities(plant_context)
    delta = np.array([1.5, -2.0, 0.8, 0.1, -0.05, 0.02])
    drives = JointDrivesConfig()
    results = {}
    for free_phases in ((1,), ()):
        learning = FreeWaterLearning(drives.coulomb_friction_Nm, drives.viscous_friction_Nms,
                                     drives.coulomb_velocity_scale_radps, 0.2, 0.1)
        estimator = ForceEstimator(plant, ForceEstimatorConfig(), link_hydro,
                                   learning=learning, free_phases=free_phases)
        free_load = -estimator.estimate(state, np.zeros(6), np.zeros(6)).M_ez
        context = estimator.CreateDefaultContext()
        estimator.GetInputPort("state").FixValue(context, state)
        estimator.GetInputPort("tau_load_observed").FixValue(context, free_load + delta)
        estimator.GetInputPort("phase").FixValue(context, [1.0])
        simulator = Simulator(estimator, context)
        simulator.AdvanceTo(0.5)
        first = estimator.GetOutputPort("F_W_estimated").Eval(context).copy()
        simulator.AdvanceTo(1.0)
        estimator.GetInputPort("phase").FixValue(context, [2.0])
        simulator.AdvanceTo(1.1)
        results[free_phases] = first, estimator.GetOutputPort("F_W_estimated").Eval(context)
    _, after = results[(1,)]
    untouched_first, untouched_after = results[()]
    np.testing.assert_allclose(untouched_after, untouched_first, rtol=1e-9)
    assert np.linalg.norm(untouched_after) > 1.0  # the error, not learned
    assert np.linalg.norm(after) < 0.01 * np.linalg.norm(untouched_after)
