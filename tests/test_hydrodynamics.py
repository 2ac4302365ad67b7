"""Tests of the plant's hydrodynamics (plant/hydro_*.py, plant/hydrodynamics.py) on small
self-built plants (no model files needed)."""

import math

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.common.yaml import yaml_load_typed
from pydrake.geometry import Cylinder
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.math import SpatialForce, SpatialVelocity
from pydrake.multibody.plant import (
    AddMultibodyPlant,
    CoulombFriction,
    ExternallyAppliedSpatialForce,
    ExternallyAppliedSpatialForceMultiplexer,
    MultibodyPlantConfig,
)
from pydrake.multibody.tree import (
    FixedOffsetFrame,
    MultibodyForces,
    RevoluteJoint,
    RotationalInertia,
    SpatialInertia,
)
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from scipy.integrate import solve_ivp
from scipy.spatial.transform import Rotation

from uuv_drake.plant.hydro_bodies import add_hydrodynamics, fold_in_inertia
from uuv_drake.plant.hydro_coefficients import ellipsoid_added_mass
from uuv_drake.plant.hydro_config import CurrentConfig, HydrodynamicsConfig
from uuv_drake.plant.hydrodynamics import HydrodynamicForces, generalized_hydro_forces

H = 1e-3
RHO = 1025.0
G = 9.81
MASS = 300.0
R_G = np.array([0.0, 0.0, -0.05])
DIMS = (2.0, 1.0, 0.8)
I_CG = np.diag([MASS * (DIMS[1] ** 2 + DIMS[2] ** 2) / 12,
                MASS * (DIMS[0] ** 2 + DIMS[2] ** 2) / 12,
                MASS * (DIMS[0] ** 2 + DIMS[1] ** 2) / 12])
M_A_DIAG = np.array([90.0, 300.0, 450.0, 30.0, 120.0, 100.0])


class _BodyWrench(LeafSystem):
    """Constant wrench τ (Fossen order, body axes) on `hull` at its origin."""

    def __init__(self, plant, body, tau_B):
        super().__init__()
        self._index = int(body.index())
        self._tau = np.asarray(tau_B, dtype=float)
        self._poses = self.DeclareAbstractInputPort(
            "body_poses", plant.get_body_poses_output_port().Allocate())
        self._force = ExternallyAppliedSpatialForce()
        self._force.body_index = body.index()
        self._force.p_BoBq_B = np.zeros(3)
        self.DeclareAbstractOutputPort(
            "spatial_forces", lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            self._calc)

    def _calc(self, context, output):
        R = self._poses.Eval(context)[self._index].rotation().matrix()
        self._force.F_Bq_W = SpatialForce(R @ self._tau[3:], R @ self._tau[:3])
        output.set_value([self._force])


def _make(config=None, tau_B=None, gravity=True, arm=False, current=None, mass=MASS,
          extrapolation=1.0,
          inertia=I_CG, r_g=R_G):
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(
        MultibodyPlantConfig(time_step=H, discrete_contact_approximation="lagged"), builder)
    uuv = plant.AddModelInstance("uuv")
    hull = plant.AddRigidBody("hull", uuv, SpatialInertia.MakeFromCentralInertia(
        mass, r_g, RotationalInertia(*np.diag(inertia))))
    if arm:
        puma = plant.AddModelInstance("puma560")
        parent = plant.AddFrame(FixedOffsetFrame("arm_mount", hull.body_frame(),
                                                 RigidTransform([0.5, 0.0, -0.4])))
        for i in range(2):
            link = plant.AddRigidBody(f"puma_link_{i + 1}", puma,
                                      SpatialInertia.SolidCylinderWithMass(
                                          10.0, 0.06, 0.4, [0, 0, 1]).Shift([0, 0, -0.2]))
            plant.RegisterCollisionGeometry(link, RigidTransform([0, 0, 0.2]),
                                            Cylinder(0.06, 0.4), f"link{i}",
                                            CoulombFriction(0.5, 0.5))
            plant.AddJoint(RevoluteJoint(f"puma_joint_{i + 1}", parent, link.body_frame(),
                                         [0, 1, 0] if i else [1, 0, 0]))
            parent = plant.AddFrame(FixedOffsetFrame(f"tip{i}", link.body_frame(),
                                                     RigidTransform([0, 0, 0.4])))
    if not gravity:
        plant.mutable_gravity_field().set_gravity_vector([0.0, 0.0, 0.0])
    model = add_hydrodynamics(plant, scene_graph, hull, config or HydrodynamicsConfig(),
                              extrapolation)
    plant.Finalize()
    hydro = builder.AddSystem(HydrodynamicForces(plant, model, current, seed=1))
    builder.Connect(plant.get_body_poses_output_port(), hydro.get_input_port(0))
    builder.Connect(plant.get_body_spatial_velocities_output_port(), hydro.get_input_port(1))
    if tau_B is not None:
        push = builder.AddSystem(_BodyWrench(plant, hull, tau_B))
        builder.Connect(plant.get_body_poses_output_port(), push.get_input_port())
        mux = builder.AddSystem(ExternallyAppliedSpatialForceMultiplexer(2))
        builder.Connect(hydro.GetOutputPort("spatial_forces"), mux.get_input_port(0))
        builder.Connect(push.get_output_port(), mux.get_input_port(1))
        builder.Connect(mux.get_output_port(), plant.get_applied_spatial_force_input_port())
    else:
        builder.Connect(hydro.GetOutputPort("spatial_forces"),
                        plant.get_applied_spatial_force_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    return {"plant": plant, "hull": hull, "hydro": hydro, "model": model, "diagram": diagram,
                "simulator": simulator, "context": context,
                "plant_context": plant.GetMyMutableContextFromRoot(context)}


def _config(**kwargs):
    config = HydrodynamicsConfig()
    for k, v in kwargs.items():
        setattr(config, k, v)
    return config


def _neutral_volume(mass=MASS):
    return mass / RHO


def _log(sim, t_end, every=1):
    """Advance to t_end, return times, hull poses X_WB and velocities (ω_W, v_W)."""
    plant, hull, ctx = sim["plant"], sim["hull"], sim["plant_context"]
    ts, Xs, Vs = [], [], []
    t = sim["context"].get_time()
    n = round((t_end - t) / (H * every))
    for k in range(n + 1):
        if k:
            sim["simulator"].AdvanceTo(t + k * H * every)
        ts.append(sim["context"].get_time())
        Xs.append(plant.EvalBodyPoseInWorld(ctx, hull))
        Vs.append(plant.EvalBodySpatialVelocityInWorld(ctx, hull).get_coeffs())
    return np.array(ts), Xs, np.array(Vs)


# --- configuration and parameters ------------------------------------------------------


def test_config_loads_from_yaml():
    config = yaml_load_typed(schema=HydrodynamicsConfig, data="""
vehicle_volume_m3: null
vehicle_added_mass_diagonal: [1, 2, 3, 4, 5, 6]
bodies: [{body_name: puma_link_2, volume_m3: 0.01}]
""")
    assert config.vehicle_volume_m3 is None
    assert config.vehicle_added_mass_diagonal == [1, 2, 3, 4, 5, 6]
    assert config.bodies[0].volume_m3 == 0.01
    current = yaml_load_typed(schema=CurrentConfig, data="velocity_W_mps: [0.2, 0, 0]")
    assert current.velocity_W_mps == [0.2, 0.0, 0.0]


def test_fold_in_inertia_dominates_coupled_anisotropic_added_mass():
    rng = np.random.default_rng(3)
    for _ in range(20):
        A = rng.normal(size=(6, 6))
        M_A = A @ A.T * rng.uniform(1, 500)
        m_f, I_f = fold_in_inertia(M_A)
        M_fold = np.zeros((6, 6))
        M_fold[:3, :3] = m_f * np.eye(3)
        M_fold[3:, 3:] = I_f
        assert np.linalg.eigvalsh(M_fold - M_A).min() >= -1e-9 * m_f
        lam = np.sort(np.linalg.eigvalsh(I_f))
        assert lam[2] <= lam[0] + lam[1] + 1e-9


def test_ellipsoid_added_mass_known_limits():
    r = 0.3
    trans, rot = ellipsoid_added_mass([r, r, r], RHO)
    V = 4 / 3 * math.pi * r ** 3
    np.testing.assert_allclose(trans, 0.5 * RHO * V, rtol=1e-6)
    np.testing.assert_allclose(rot, 0.0, atol=1e-9)
    # Slender prolate spheroid: cross-flow → ρV, axial → 0 (aspect 50: within 1 %).
    trans, _ = ellipsoid_added_mass([0.02, 0.02, 1.0], RHO)
    V = 4 / 3 * math.pi * 0.02 ** 2
    assert trans[0] == pytest.approx(RHO * V, rel=0.01)
    assert trans[2] < 0.01 * RHO * V


def test_link_parameters_from_cylinder_geometry_and_auto_trim():
    sim = _make(arm=True, config=_config(net_buoyancy_fraction=0.002))
    plant, model = sim["plant"], sim["model"]
    names = [b.body_name for b in model.bodies]
    assert names == ["hull", "puma_link_1", "puma_link_2"]
    link = model.bodies[1]
    r, L = 0.06, 0.4
    assert link.volume_m3 == pytest.approx(math.pi * r * r * L, rel=1e-9)
    np.testing.assert_allclose(link.p_BC_m, [0, 0, 0.2], atol=1e-12)
    # Cross-flow added mass of a 3.3:1 cylinder: between 0.7 and 1.0 of ρV (strip
    # theory 1.0), axial well below; cross-flow drag ½ρ·C_d·(2rL).
    rhoV = RHO * link.volume_m3
    assert 0.7 * rhoV < link.added_mass[0, 0] <= rhoV
    assert link.added_mass[0, 0] == pytest.approx(link.added_mass[1, 1], rel=1e-9)
    assert link.added_mass[2, 2] < 0.35 * rhoV
    assert link.quadratic_damping[0] == pytest.approx(0.5 * RHO * 2 * r * L, rel=1e-9)
    assert link.quadratic_damping[2] == pytest.approx(0.5 * RHO * math.pi * r * r, rel=1e-9)
    assert plant.HasBodyNamed("puma_link_1_added_mass")
    assert plant.HasBodyNamed("hull_added_mass")
    # Auto-trim: buoyancy = 1.002 × weight of hull + links (fold-in bodies excluded).
    total_volume = sum(b.volume_m3 for b in model.bodies)
    assert RHO * total_volume == pytest.approx(1.002 * (MASS + 2 * 10.0), rel=1e-12)


# --- restoring forces ------------------------------------------------------------------


def test_roll_period_matches_metacentric_height():
    config = _config(vehicle_volume_m3=_neutral_volume(),
                     vehicle_linear_damping_diagonal=[0.0] * 6,
                     vehicle_quadratic_damping_diagonal=[0.0] * 6)
    sim = _make(config)
    sim["plant"].SetFreeBodyPose(sim["plant_context"], sim["hull"],
                                 RigidTransform(RollPitchYaw(math.radians(20), 0, 0), [0, 0, 0]))
    W, BG = MASS * G, -R_G[2]
    I_xx_CB = I_CG[0, 0] + MASS * BG ** 2
    fossen = 2 * math.pi * math.sqrt((I_xx_CB + M_A_DIAG[3]) / (W * BG))
    # Exact linear sway–roll period (the CG is below the CB: m z_g couples sway to roll).
    coupled = 2 * math.pi * math.sqrt(
        (I_xx_CB + M_A_DIAG[3] - (MASS * BG) ** 2 / (MASS + M_A_DIAG[1])) / (W * BG))
    ts, Xs, _ = _log(sim, 1.6 * fossen, every=5)
    roll = np.array([RollPitchYaw(X.rotation()).roll_angle() for X in Xs])
    crossings = [ts[i] - roll[i] * (ts[i + 1] - ts[i]) / (roll[i + 1] - roll[i])
                 for i in range(len(roll) - 1) if roll[i] > 0 >= roll[i + 1]
                 or roll[i] < 0 <= roll[i + 1]]
    period = 2 * (crossings[2] - crossings[1]) if len(crossings) > 2 else \
        2 * (crossings[1] - crossings[0])
    amplitude_factor = 1 + math.radians(20) ** 2 / 16  # finite-amplitude pendulum
    print(f"roll period {period:.3f} s; Fossen {fossen:.3f}; coupled×amp "
          f"{coupled * amplitude_factor:.3f}")
    assert period == pytest.approx(coupled * amplitude_factor, rel=0.01)
    assert period == pytest.approx(fossen, rel=0.03)
    assert abs(roll).max() == pytest.approx(math.radians(20), rel=0.01)  # no damping


def test_heave_acceleration_with_net_buoyancy():
    volume = 1.01 * _neutral_volume()
    config = _config(vehicle_volume_m3=volume, vehicle_linear_damping_diagonal=[0.0] * 6,
                     vehicle_quadratic_damping_diagonal=[0.0] * 6)
    sim = _make(config)
    ts, _, Vs = _log(sim, 0.1)
    expected = (RHO * volume - MASS) * G / (MASS + M_A_DIAG[2])
    measured = np.polyfit(ts[20:], Vs[20:, 5], 1)[0]
    print(f"heave accel {measured:.6f} vs {expected:.6f}")
    assert measured == pytest.approx(expected, rel=1e-3)


def test_surge_terminal_speed_quadratic_damping():
    D_q = 370.0
    F = 300.0
    config = _config(vehicle_volume_m3=_neutral_volume(),
                     vehicle_linear_damping_diagonal=[0.0] * 6)
    # CG at the CB: with BG = 0.05 m the Munk moment (Z_ẇ − X_u̇)u² would exceed the
    # pitch restoring W·BG at this speed and the vehicle would (physically) pitch away.
    sim = _make(config, tau_B=[F, 0, 0, 0, 0, 0], r_g=np.zeros(3))
    sim["simulator"].AdvanceTo(12.0)
    v = sim["plant"].EvalBodySpatialVelocityInWorld(sim["plant_context"], sim["hull"])
    speed = v.translational()[0]
    print(f"terminal speed {speed:.5f} vs {math.sqrt(F / D_q):.5f}")
    assert speed == pytest.approx(math.sqrt(F / D_q), rel=0.01)


# --- added mass ------------------------------------------------------------------------


@pytest.mark.parametrize("axis", range(6))
@pytest.mark.parametrize("extrapolation", [0.0, 1.0])
def test_step_response_acceleration_equals_force_over_total_mass(axis, extrapolation):
    config = _config(vehicle_volume_m3=_neutral_volume(),
                     vehicle_linear_damping_diagonal=[0.0] * 6,
                     vehicle_quadratic_damping_diagonal=[0.0] * 6)
    tau = np.zeros(6)
    tau[axis] = 100.0
    # CG at the CB so the axes decouple; zero gravity so there is no restoring moment.
    sim = _make(config, tau_B=tau, gravity=False, r_g=np.zeros(3), extrapolation=extrapolation)
    ts, _, Vs = _log(sim, 0.1)
    drake_index = [3, 4, 5, 0, 1, 2][axis]
    rigid = MASS if axis < 3 else I_CG[axis - 3, axis - 3]
    exact = tau[axis] / (rigid + M_A_DIAG[axis])
    slope = np.polyfit(ts[20:], Vs[20:, drake_index], 1)[0]
    assert slope == pytest.approx(exact, rel=0.01)
    # First step: (1 − ρ) of the exact acceleration, ρ = (m_f − M_A)/(m + m_f) ∈ [0, 1);
    # afterwards the error shrinks monotonically.
    hull_params = sim["model"].bodies[0]
    fold = hull_params.fold_mass_kg if axis < 3 else hull_params.fold_inertia_kgm2[
        axis - 3, axis - 3]
    ratio = (fold - M_A_DIAG[axis]) / (rigid + fold)
    assert 0.0 <= ratio < 1.0
    accel = np.diff(Vs[:, drake_index]) / H
    assert accel[0] / exact == pytest.approx(1 - ratio, abs=1e-3)
    errors = np.abs(accel[:15] / exact - 1)
    if extrapolation == 0.0:
        # Plain lag: error ρ^k, monotone.
        np.testing.assert_allclose(errors, ratio ** np.arange(1, 16), atol=1e-3)
        assert np.all(np.diff(errors) <= 1e-9)
    else:
        # Extrapolated: bounded by the root modulus √ρ (up to the polynomial factor).
        assert np.all(errors[10:] <= 12 * np.sqrt(ratio) ** np.arange(11, 16) + 1e-3)
    assert abs(accel[30] / exact - 1) < 0.01
    print(f"axis {axis}: slope/exact {slope / exact:.5f}, ratio {ratio:.3f}, "
          f"first {accel[0] / exact:.4f}")


def test_large_anisotropic_added_mass_conserves_energy_for_60_s():
    inertia = I_CG
    M_RB = np.concatenate([[MASS] * 3, np.diag(inertia)])
    M_A = np.array([2.0, 0.3, 1.0, 2.0, 0.5, 1.5]) * M_RB
    config = _config(vehicle_volume_m3=_neutral_volume(),
                     vehicle_added_mass_diagonal=list(M_A),
                     vehicle_linear_damping_diagonal=[0.0] * 6,
                     vehicle_quadratic_damping_diagonal=[0.0] * 6)
    sim = _make(config, gravity=False, r_g=np.zeros(3))
    plant, ctx, hull = sim["plant"], sim["plant_context"], sim["hull"]
    plant.SetFreeBodySpatialVelocity(ctx, hull,
                                     SpatialVelocity([0.2, -0.15, 0.3], [0.5, 0.2, -0.1]))
    M = np.diag(M_RB + M_A)

    def energy():
        X = plant.EvalBodyPoseInWorld(ctx, hull)
        V = plant.EvalBodySpatialVelocityInWorld(ctx, hull)
        R = X.rotation().matrix()
        nu = np.concatenate([R.T @ V.translational(), R.T @ V.rotational()])
        return 0.5 * nu @ M @ nu

    E0 = energy()
    sim["simulator"].AdvanceTo(60.0)
    E1 = energy()
    print(f"energy drift over 60 s: {(E1 - E0) / E0:.2e}")
    assert np.isfinite(E1)
    assert abs(E1 - E0) / E0 < 0.01


# --- whole vehicle against an independent integration ----------------------------------


def _fossen_rhs(M, D_l, D_q, W, B, r_g, r_b, tau):
    M_inv = np.linalg.inv(M)

    def rhs(t, x):
        _p, quat, nu = x[:3], x[3:7], x[7:]
        R = Rotation.from_quat(quat[[1, 2, 3, 0]]).as_matrix()
        v, w = nu[:3], nu[3:]
        h = M @ nu
        Cnu = np.concatenate([np.cross(w, h[:3]), np.cross(v, h[:3]) + np.cross(w, h[3:])])
        f_W = R.T @ np.array([0, 0, -W])
        f_B = R.T @ np.array([0, 0, B])
        g = np.concatenate([f_W + f_B, np.cross(r_g, f_W) + np.cross(r_b, f_B)])
        nu_dot = M_inv @ (tau + g - Cnu - (D_l + D_q * np.abs(nu)) * nu)
        qw, qx, qy, qz = quat
        Omega = 0.5 * np.array([[-qx, -qy, -qz], [qw, -qz, qy], [qz, qw, -qx], [-qy, qx, qw]])
        return np.concatenate([R @ v, Omega @ w, nu_dot])

    return rhs


def test_vehicle_motion_matches_independent_fossen_integration():
    volume = 1.003 * _neutral_volume()
    config = _config(vehicle_volume_m3=volume)
    tau = np.array([150.0, 0.0, 40.0, 0.0, 0.0, 30.0])
    sim = _make(config, tau_B=tau)
    t_end = 30.0
    ts, Xs, _ = _log(sim, t_end, every=500)
    drake_path = np.array([X.translation() for X in Xs])

    M_RB = np.zeros((6, 6))
    M_RB[:3, :3] = MASS * np.eye(3)
    S = np.array([[0, -R_G[2], R_G[1]], [R_G[2], 0, -R_G[0]], [-R_G[1], R_G[0], 0]])
    M_RB[:3, 3:] = -MASS * S
    M_RB[3:, :3] = MASS * S
    M_RB[3:, 3:] = I_CG - MASS * S @ S
    M = M_RB + np.diag(M_A_DIAG)
    rhs = _fossen_rhs(M, np.array(config.vehicle_linear_damping_diagonal),
                      np.array(config.vehicle_quadratic_damping_diagonal),
                      MASS * G, RHO * volume * G, R_G, np.zeros(3), tau)
    x0 = np.zeros(13)
    x0[3] = 1.0
    sol = solve_ivp(rhs, (0, t_end), x0, t_eval=ts, rtol=1e-9, atol=1e-10)
    ref_path = sol.y[:3].T
    path_length = np.sum(np.linalg.norm(np.diff(ref_path, axis=0), axis=1))
    error = np.linalg.norm(drake_path - ref_path, axis=1).max()
    print(f"path length {path_length:.2f} m, max deviation {error * 1000:.1f} mm "
          f"({error / path_length:.2%})")
    assert path_length > 5.0
    assert error < 0.01 * path_length


# --- current ---------------------------------------------------------------------------


def test_vehicle_drifts_to_constant_current():
    current = CurrentConfig(velocity_W_mps=[0.3, -0.1, 0.0])
    config = _config(vehicle_volume_m3=_neutral_volume(),
                     vehicle_linear_damping_diagonal=[300.0, 400.0, 500.0, 30.0, 60.0, 50.0])
    sim = _make(config, current=current)
    sim["simulator"].AdvanceTo(15.0)
    v = sim["plant"].EvalBodySpatialVelocityInWorld(sim["plant_context"], sim["hull"])
    print("drift velocity", v.translational())
    np.testing.assert_allclose(v.translational(), [0.3, -0.1, 0.0], atol=0.003)
    out = sim["hydro"].GetOutputPort("current_velocity_W").Eval(
        sim["hydro"].GetMyContextFromRoot(sim["context"]))
    np.testing.assert_allclose(out, [0.3, -0.1, 0.0])


def test_gauss_markov_current_is_seeded_and_bounded():
    current = CurrentConfig(velocity_W_mps=[0.2, 0.0, 0.0], gauss_markov_std_mps=[0.05, 0.05, 0],
                            gauss_markov_time_constant_s=0.2)
    runs = []
    for _ in range(2):
        sim = _make(_config(vehicle_volume_m3=_neutral_volume()), current=current)
        sim["simulator"].AdvanceTo(1.0)
        ctx = sim["hydro"].GetMyContextFromRoot(sim["context"])
        runs.append(sim["hydro"].GetOutputPort("current_velocity_W").Eval(ctx).copy())
    np.testing.assert_array_equal(runs[0], runs[1])
    assert runs[0][2] == 0.0
    assert abs(runs[0][0] - 0.2) < 0.25 and runs[0][0] != 0.2


# --- the pure function for estimators --------------------------------------------------


def test_generalized_hydro_forces_close_underwater_inverse_dynamics():
    config = _config(vehicle_volume_m3=1.001 * (MASS + 20) / RHO)
    sim = _make(config, arm=True, current=CurrentConfig(velocity_W_mps=[0.2, 0.1, 0.0]))
    plant, ctx = sim["plant"], sim["plant_context"]
    puma = plant.GetModelInstanceByName("puma560")
    plant.SetPositions(ctx, puma, [0.4, -0.6])
    plant.SetVelocities(ctx, puma, [0.8, -0.5])
    sim["simulator"].AdvanceTo(0.3)
    x_n = plant.GetPositionsAndVelocities(ctx).copy()
    sim["simulator"].AdvanceTo(0.3 + H)
    v_dot = (plant.GetVelocities(ctx) - x_n[plant.num_positions():]) / H
    # Drake's step was M(q_n)v̇ = τ(x_n): inverse dynamics at x_n with the hydro forces
    # of the same force law (true v̇ instead of the lag) must give ≈ zero actuation.
    plant.SetPositionsAndVelocities(ctx, x_n)
    hydro = sim["hydro"]
    tau_hydro = generalized_hydro_forces(hydro, ctx, v_dot)
    # (Drake's CalcInverseDynamics leaves gravity out: subtract τ_g explicitly.)
    tau_g = plant.CalcGravityGeneralizedForces(ctx)
    tau_id = plant.CalcInverseDynamics(ctx, v_dot, hydro.CalcHydroMultibodyForces(ctx, v_dot))
    np.testing.assert_allclose(
        tau_id, plant.CalcInverseDynamics(ctx, v_dot, MultibodyForces(plant)) - tau_hydro,
        atol=1e-9)
    tau_id -= tau_g
    arm = slice(plant.num_velocities() - 2, None)
    residual = np.abs(tau_id[arm]).max() / np.abs(tau_hydro[arm]).max()
    print("joint hydro torques", tau_hydro[arm], "ID residual", tau_id[arm])
    assert residual < 0.02


# --- the vectorised force law against a plain per-body reference ------------------------


def _reference_body_wrench(params, R, w_W, v_W, c_W, nu_dot, g_W, fold_in):
    """Straightforward transcription of the module docstring's force law for one body.

    Returns ([m_W; f_W] about C, the fold-in or physical form with buoyancy, ν at C).
    """
    r = params.p_BC_m
    w, v_Bo, c = R.T @ w_W, R.T @ v_W, R.T @ c_W
    v = v_Bo + np.cross(w, r)
    nu = np.concatenate([v, w])
    nu_r = np.concatenate([v - c, w])
    M_A = params.added_mass
    M_fold = np.zeros((6, 6))
    M_fold[:3, :3] = params.fold_mass_kg * np.eye(3)
    M_fold[3:, 3:] = params.fold_inertia_kgm2
    p = M_A @ nu_r
    C_A = np.concatenate([np.cross(w, p[:3]), np.cross(nu_r[:3], p[:3]) + np.cross(w, p[3:])])
    M = M_A - M_fold if fold_in else M_A
    damping = (params.linear_damping + params.quadratic_damping * np.abs(nu_r)) * nu_r
    tau = -M @ nu_dot - M_A[:, :3] @ np.cross(w, c) - C_A - damping
    lifted = RHO * params.volume_m3
    if fold_in:
        tau += np.concatenate([params.fold_mass_kg * np.cross(w, v),
                               np.cross(w, params.fold_inertia_kgm2 @ w)])
        lifted += params.fold_mass_kg
    return np.concatenate([R @ tau[3:], R @ tau[:3] - lifted * g_W]), nu


def _coupled_config():
    rng = np.random.default_rng(7)
    A = rng.normal(size=(6, 6))
    M_A = A @ A.T * 40.0 + np.diag(M_A_DIAG)
    return _config(vehicle_added_mass_matrix=list(M_A.ravel()),
                   vehicle_center_of_buoyancy_V_m=[0.05, -0.02, 0.1],
                   bodies=[yaml_load_typed(schema=HydrodynamicsConfig, data="""
bodies: [{body_name: puma_link_2, linear_damping_diagonal: [5, 6, 7, 0.5, 0.6, 0.7]}]
""").bodies[0]])


def _random_state(sim, rng, hydro_context, seen):
    plant, ctx, hull = sim["plant"], sim["plant_context"], sim["hull"]
    plant.SetFreeBodyPose(ctx, hull, RigidTransform(RollPitchYaw(*rng.uniform(-3, 3, 3)),
                                                    rng.normal(size=3)))
    puma = plant.GetModelInstanceByName("puma560")
    plant.SetPositions(ctx, puma, rng.uniform(-1.5, 1.5, 2))
    plant.SetVelocities(ctx, rng.normal(size=plant.num_velocities()))
    n = len(sim["model"].bodies)
    x = np.concatenate([0.5 * rng.normal(size=12 * n), rng.normal(size=3), [seen]])
    hydro_context.SetDiscreteState(x)
    return x


@pytest.mark.parametrize("seen", [0, 1, 2])
def test_vectorised_force_law_equals_reference(seen):
    sim = _make(_coupled_config(), arm=True)
    plant, ctx, hydro, model = sim["plant"], sim["plant_context"], sim["hydro"], sim["model"]
    hydro_context = hydro.GetMyMutableContextFromRoot(sim["context"])
    law_context = hydro.force_law.GetMyMutableContextFromRoot(sim["context"])
    g_W = plant.gravity_field().gravity_vector()
    beta = model.added_mass_extrapolation
    rng = np.random.default_rng(seen)
    for _ in range(5):
        x = _random_state(sim, rng, law_context, seen)
        n = len(model.bodies)
        history = x[:12 * n].reshape(n, 12)
        current = x[12 * n:12 * n + 3]
        forces = hydro.GetOutputPort("spatial_forces").Eval(hydro_context)
        vehicle = hydro.GetOutputPort("vehicle_hydro_wrench_V").Eval(hydro_context)
        nus = []
        for k, params in enumerate(model.bodies):
            body = plant.GetBodyByName(params.body_name)
            # Six forces per body, all at C: they sum to its wrench about C.
            on_body = [F for F in forces if F.body_index == body.index()]
            assert len(on_body) == 6
            for F in on_body:
                np.testing.assert_array_equal(F.p_BoBq_B, params.p_BC_m)
            total = np.sum([F.F_Bq_W.get_coeffs() for F in on_body], axis=0)
            R = plant.EvalBodyPoseInWorld(ctx, body).rotation().matrix()
            V = plant.EvalBodySpatialVelocityInWorld(ctx, body)
            _, nu = _reference_body_wrench(params, R, V.rotational(), V.translational(),
                                           current, np.zeros(6), g_W, True)
            a_prev = np.zeros(6)
            if seen >= 1:
                a_prev = (nu - history[k, :6]) / H
            if seen >= 2:
                a_prev += beta * (a_prev - (history[k, :6] - history[k, 6:]) / H)
            expected, _ = _reference_body_wrench(params, R, V.rotational(), V.translational(),
                                                 current, a_prev, g_W, True)
            scale = np.abs(expected).max()
            np.testing.assert_allclose(total, expected, rtol=0, atol=1e-12 * scale)
            if k == 0:
                physical, _ = _reference_body_wrench(params, R, V.rotational(),
                                                     V.translational(), current, a_prev, g_W,
                                                     False)
                physical_V = np.concatenate([R.T @ physical[:3], R.T @ physical[3:]])
                np.testing.assert_allclose(vehicle, physical_V, rtol=0,
                                           atol=1e-12 * np.abs(physical_V).max())
            nus.append(nu)
        # The update shifts the history to [ν_n, ν_{n−1}] per body; the count saturates.
        sim["simulator"].AdvanceTo(sim["context"].get_time() + H)
        x_next = law_context.get_discrete_state_vector().get_value()
        expected_history = np.hstack([np.array(nus), history[:, :6]])
        np.testing.assert_allclose(x_next[:12 * n].reshape(n, 12), expected_history,
                                   rtol=0, atol=1e-14)
        np.testing.assert_array_equal(x_next[12 * n:], np.concatenate([current,
                                                                       [min(seen + 1, 2)]]))


@pytest.mark.parametrize("fold_in", [True, False])
def test_estimator_wrenches_equal_reference(fold_in):
    sim = _make(_coupled_config(), arm=True)
    plant, ctx, hydro, model = sim["plant"], sim["plant_context"], sim["hydro"], sim["model"]
    law_context = hydro.force_law.GetMyMutableContextFromRoot(sim["context"])
    g_W = plant.gravity_field().gravity_vector()
    rng = np.random.default_rng(11)
    for _ in range(5):
        _random_state(sim, rng, law_context, 2)
        v_dot = rng.normal(size=plant.num_velocities())
        current = rng.normal(size=3)
        F_W = hydro.CalcHydroWrenches(ctx, v_dot, current, fold_in=fold_in)
        A_all = plant.CalcSpatialAccelerationsFromVdot(ctx, v_dot)
        for params, F in zip(model.bodies, F_W, strict=True):
            body = plant.GetBodyByName(params.body_name)
            R = plant.EvalBodyPoseInWorld(ctx, body).rotation().matrix()
            V = plant.EvalBodySpatialVelocityInWorld(ctx, body)
            A = A_all[int(body.index())]
            w_W, v_W = V.rotational(), V.translational()
            p_W = R @ params.p_BC_m
            a_C_W = (A.translational() + np.cross(A.rotational(), p_W)
                     + np.cross(w_W, np.cross(w_W, p_W)))
            w_B, v_C_B = R.T @ w_W, R.T @ (v_W + np.cross(w_W, p_W))
            nu_dot = np.concatenate([R.T @ a_C_W - np.cross(w_B, v_C_B),
                                     R.T @ A.rotational()])
            expected, _ = _reference_body_wrench(params, R, w_W, v_W, current, nu_dot, g_W,
                                                 fold_in)
            np.testing.assert_allclose(F, expected, rtol=0, atol=1e-12 * np.abs(expected).max())


def test_cloned_context_has_its_own_force_law_buffers():
    sim = _make(_coupled_config(), arm=True)
    hydro, root = sim["hydro"], sim["context"]
    law_context = hydro.force_law.GetMyMutableContextFromRoot(root)
    rng = np.random.default_rng(5)
    _random_state(sim, rng, law_context, 2)
    hydro.GetOutputPort("spatial_forces").Eval(hydro.GetMyContextFromRoot(root))
    clone = root.Clone()  # its cache (valid) holds a copy of the force-law buffers
    expected = hydro.GetOutputPort("vehicle_hydro_wrench_V").Eval(
        hydro.GetMyContextFromRoot(root.Clone())).copy()
    _random_state(sim, rng, law_context, 1)  # the original moves on and re-evaluates
    hydro.GetOutputPort("spatial_forces").Eval(hydro.GetMyContextFromRoot(root))
    np.testing.assert_array_equal(
        hydro.GetOutputPort("vehicle_hydro_wrench_V").Eval(hydro.GetMyContextFromRoot(clone)),
        expected)
