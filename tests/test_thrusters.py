"""Tests of plant/thrusters.py: thrust curve, rotor dynamics, allocation, wrenches."""

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
from pydrake.multibody.tree import FixedOffsetFrame, SpatialInertia
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from uuv_drake.plant.thrusters import (
    ThrusterConfig,
    Thrusters,
    rotor_speed_for_thrust,
    thrust_from_rotor_speed,
    thruster_allocation_matrix,
)

H = 1e-3
# (position in hull V, thrust direction): surge, surge, sway, three verticals.
LAYOUT = [((-0.8, 0.35, 0.0), (1, 0, 0)), ((-0.8, -0.35, 0.0), (1, 0, 0)),
          ((0.0, 0.0, -0.2), (0, 1, 0)), ((0.8, 0.0, 0.0), (0, 0, 1)),
          ((-0.8, 0.35, 0.15), (0, 0, 1)), ((-0.8, -0.35, 0.15), (0, 0, 1))]


def _rotation_x_to(d):
    """A rotation whose +x axis is d."""
    d = np.asarray(d, float)
    helper = np.array([0, 0, 1.0]) if abs(d[2]) < 0.9 else np.array([1.0, 0, 0])
    y = np.cross(helper, d)
    y /= np.linalg.norm(y)
    return RotationMatrix(np.column_stack([d, y, np.cross(d, y)]))


def _make(config=None):
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(MultibodyPlantConfig(time_step=H), builder)
    uuv = plant.AddModelInstance("uuv")
    hull = plant.AddRigidBody("hull", uuv, SpatialInertia.SolidBoxWithMass(300, 2, 1, 0.8))
    for i, (p, d) in enumerate(LAYOUT):
        plant.AddFrame(FixedOffsetFrame(f"thruster_{i + 1}", hull.body_frame(),
                                        RigidTransform(_rotation_x_to(d), p)))
    plant.mutable_gravity_field().set_gravity_vector([0, 0, 0])
    plant.Finalize()
    thrusters = builder.AddSystem(Thrusters(plant, hull, config or ThrusterConfig()))
    builder.Connect(plant.get_body_poses_output_port(), thrusters.GetInputPort("body_poses"))
    builder.Connect(thrusters.GetOutputPort("spatial_forces"),
                    plant.get_applied_spatial_force_input_port())
    builder.ExportInput(thrusters.GetInputPort("rotor_speed_commands"), "commands")
    diagram = builder.Build()
    simulator = Simulator(diagram)
    return plant, hull, thrusters, diagram, simulator


def test_thrust_curve_forward_reverse_dead_band_and_saturation():
    c = ThrusterConfig()
    assert thrust_from_rotor_speed(20.0, c) == pytest.approx(c.k_forward_N_per_rps2 * 400)
    assert thrust_from_rotor_speed(-20.0, c) == pytest.approx(-c.k_reverse_N_per_rps2 * 400)
    assert thrust_from_rotor_speed(0.5 * c.dead_band_rps, c) == 0.0
    assert thrust_from_rotor_speed(-c.dead_band_rps, c) == 0.0
    assert thrust_from_rotor_speed(30.0, c) == pytest.approx(150.0)
    assert thrust_from_rotor_speed(-30.0, c) == pytest.approx(-110.0)
    assert thrust_from_rotor_speed(100.0, c) == pytest.approx(c.max_thrust_N)
    thrust = np.linspace(-110, 150, 53)
    thrust = thrust[np.abs(thrust) > 0.2]  # above the dead-band thrust
    np.testing.assert_allclose(thrust_from_rotor_speed(rotor_speed_for_thrust(thrust, c), c),
                               thrust, rtol=1e-12)
    assert rotor_speed_for_thrust(1000.0, c) == pytest.approx(30.0)
    assert rotor_speed_for_thrust(-1000.0, c) == pytest.approx(-30.0)


def test_allocation_matrix_of_six_thruster_layout_has_rank_6():
    plant, hull, *_ = _make()
    B = thruster_allocation_matrix(plant, hull, [f"thruster_{i}" for i in range(1, 7)])
    assert B.shape == (6, 6)
    assert np.linalg.matrix_rank(B) == 6
    # Thruster 1 at (−0.8, 0.35, 0) along +x: moment p × d = (0, 0, −0.35).
    np.testing.assert_allclose(B[:, 0], [0, 0, -0.35, 1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(
        thruster_allocation_matrix(plant, plant.GetModelInstanceByName("uuv"),
                                   [f"thruster_{i}" for i in range(1, 7)]), B)


def test_rotor_step_response_time_constant_and_wrench_on_hull():
    config = ThrusterConfig(time_constant_s=0.1)
    plant, hull, thrusters, diagram, simulator = _make(config)
    context = simulator.get_mutable_context()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    plant.SetFreeBodyPose(plant_context, hull, RigidTransform(RollPitchYaw(0, 0, 0.3), [0, 0, 0]))
    command = np.array([20.0, -20.0, 0.5, 30.0, 0.0, 0.0])
    diagram.GetInputPort("commands").FixValue(context, command)
    thrusters_context = thrusters.GetMyContextFromRoot(context)
    speeds = []
    for k in range(400):
        simulator.AdvanceTo(k * H)
        speeds.append(thrusters.GetOutputPort("rotor_speed").Eval(thrusters_context).copy())
    speeds = np.array(speeds)
    # 63.2 % of the command at t = τ (sample 100), within one step.
    first = int(np.argmax(speeds[:, 0] >= 0.632 * 20.0))
    assert abs(first - 100) <= 1
    thrust = thrusters.GetOutputPort("thrust_N").Eval(thrusters_context)
    np.testing.assert_allclose(speeds[-1], command * (1 - np.exp(-0.399 / 0.1)), rtol=1e-3)
    expected = thrust_from_rotor_speed(speeds[-1], config)
    np.testing.assert_allclose(thrust, expected)
    assert thrust[2] == 0.0  # dead band
    # Wrench: the forces, at the thruster origins, sum to R_WV B T.
    forces = thrusters.GetOutputPort("spatial_forces").Eval(thrusters_context)
    B = thruster_allocation_matrix(plant, hull, config.frame_names)
    X_WV = plant.EvalBodyPoseInWorld(plant_context, hull)
    total = np.zeros(6)
    for F in forces:
        p_W = X_WV.rotation().matrix() @ F.p_BoBq_B
        f = F.F_Bq_W.translational()
        total += np.concatenate([F.F_Bq_W.rotational() + np.cross(p_W, f), f])
    wrench_V = B @ thrust
    expected_W = np.concatenate([X_WV.rotation().matrix() @ wrench_V[:3],
                                 X_WV.rotation().matrix() @ wrench_V[3:]])
    np.testing.assert_allclose(total, expected_W, atol=1e-9)


def test_thrust_curve_system_equals_numpy_curve():
    # The C++ thrust curve (symbolic) against thrust_from_rotor_speed, across the dead
    # band, both directions and the saturation; six speeds at a time (one per thruster).
    config = ThrusterConfig(max_thrust_N=120.0)
    _, _, thrusters, _, simulator = _make(config)
    context = thrusters.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    dead = config.dead_band_rps
    speeds = np.concatenate([np.linspace(-40.0, 40.0, 168), [-dead, dead, 0.0],
                             np.nextafter(dead, 2.0) * np.array([1.0, -1.0, 1.0])])
    for chunk in speeds.reshape(-1, 6):
        context.SetDiscreteState(chunk)
        np.testing.assert_array_equal(thrusters.GetOutputPort("rotor_speed").Eval(context), chunk)
        np.testing.assert_allclose(thrusters.GetOutputPort("thrust_N").Eval(context),
                                   thrust_from_rotor_speed(chunk, config), rtol=1e-15, atol=0)


def test_a_failed_thruster_spins_down_and_gives_no_thrust_the_others_unchanged():
    config = ThrusterConfig(time_constant_s=0.1, failed_thruster="thruster_2",
                            failure_time_s=0.2)
    _, _, thrusters, diagram, simulator = _make(config)
    _, _, healthy, healthy_diagram, healthy_simulator = _make(ThrusterConfig(time_constant_s=0.1))
    command = np.full(6, 20.0)
    results = []
    for d, sim, system in ((diagram, simulator, thrusters),
                           (healthy_diagram, healthy_simulator, healthy)):
        context = sim.get_mutable_context()
        d.GetInputPort("commands").FixValue(context, command)
        sim.AdvanceTo(0.2 - H)
        before = system.GetOutputPort("thrust_N").Eval(system.GetMyContextFromRoot(context))
        sim.AdvanceTo(1.0)
        sub = system.GetMyContextFromRoot(context)
        results.append((before.copy(), system.GetOutputPort("thrust_N").Eval(sub).copy(),
                        system.GetOutputPort("rotor_speed").Eval(sub).copy()))
    (failed_before, failed_after, failed_speed), (healthy_before, healthy_after, _) = results
    np.testing.assert_allclose(failed_before, healthy_before)  # nothing before the failure
    assert failed_after[1] == 0.0 and abs(failed_speed[1]) < 20.0 * np.exp(-7.0)
    np.testing.assert_allclose(np.delete(failed_after, 1), np.delete(healthy_after, 1))
    assert healthy_after[1] > 0.0
