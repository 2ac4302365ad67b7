"""JointDrives: torque limit, viscous + Coulomb friction, reflected inertia, shaft torque.

The friction law (``drive_friction_torque``) is the one the drives, the torque observer's
drive model and the arm controller's compensation call: tested here on known numbers and
against each of those systems."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant

from uuv_drake.plant.drives import (
    JointDrives,
    JointDrivesConfig,
    arm_torque_limits_Nm,
    configure_joint_actuators,
    drive_friction_torque,
    drive_output_torque,
)

MODELS_DIR = Path(__file__).resolve().parent.parent / "models"


def _eval(system, command, v, vdot=None):
    context = system.CreateDefaultContext()
    system.GetInputPort("motor_torque_command").FixValue(context, command)
    system.GetInputPort("arm_state").FixValue(context, np.concatenate([np.zeros(6), v]))
    system.GetInputPort("arm_acceleration").FixValue(
        context, np.zeros(6) if vdot is None else vdot)
    return (
        system.GetOutputPort("joint_actuation").Eval(context),
        system.GetOutputPort("shaft_torque").Eval(context),
    )


def test_saturation_clips_command_to_torque_limit():
    config = JointDrivesConfig()
    drives = JointDrives(config)
    command = np.array([150.0, -300.0, 50.0, -30.0, 10.0, 40.0])
    u, _ = _eval(drives, command, np.zeros(6))
    np.testing.assert_allclose(u, [97.6, -186.4, 50.0, -24.2, 10.0, 21.3], atol=1e-12)


def test_friction_viscous_plus_coulomb_numbers():
    config = JointDrivesConfig()
    drives = JointDrives(config)
    # Far above the Coulomb velocity scale: tanh = 1 to 1e-8, friction = b v + tau_c.
    v = np.full(6, 1.0)
    u, _ = _eval(drives, np.zeros(6), v)
    expected = -(np.array(config.viscous_friction_Nms) + np.array(config.coulomb_friction_Nm))
    np.testing.assert_allclose(u, expected, rtol=1e-6)
    assert u[0] == pytest.approx(-(5.80 + 24.7), rel=1e-6)
    # At v = v_s the Coulomb part is tanh(1) = 0.7616 of its full value; odd in v.
    vs = config.coulomb_velocity_scale_radps
    f = drive_friction_torque(np.array([vs, -vs, 0, 0, 0, 0]), np.array(config.viscous_friction_Nms),
                              np.array(config.coulomb_friction_Nm), vs)
    assert f[0] == pytest.approx(5.80 * vs + 24.7 * np.tanh(1.0), rel=1e-12)
    assert f[1] == pytest.approx(-(9.50 * vs + 13.6 * np.tanh(1.0)), rel=1e-12)
    assert f[2] == 0.0


def test_saturation_before_friction():
    config = JointDrivesConfig()
    v = np.array([0.2, 0, 0, 0, 0, 0])
    u = drive_output_torque(np.array([500.0, 0, 0, 0, 0, 0]), v, config)
    assert u[0] == pytest.approx(97.6 - 5.80 * 0.2 - 24.7 * np.tanh(0.2 / 0.05), rel=1e-12)


def test_shaft_torque_subtracts_reflected_rotor_inertia():
    config = JointDrivesConfig()
    drives = JointDrives(config)
    vdot = np.array([1.0, -2.0, 0.5, 3.0, 0.0, -1.0])
    u, shaft = _eval(drives, np.full(6, 5.0), np.zeros(6), vdot)
    reflected = np.square(config.gear_ratio) * np.array(config.rotor_inertia_kgm2)
    assert reflected[0] == pytest.approx(62.61**2 * 200e-6)  # 0.784 kg m^2
    np.testing.assert_allclose(shaft, u - reflected * vdot, rtol=1e-12)
    # Unconnected acceleration: shaft torque = actuation.
    u2, shaft2 = _eval(drives, np.full(6, 5.0), np.zeros(6))
    np.testing.assert_allclose(shaft2, u2)


def test_configure_joint_actuators_sets_reflected_inertia_in_mass_matrix():
    def mass_diagonal(config):
        plant = MultibodyPlant(0.0)
        parser = Parser(plant)
        parser.package_map().AddPackageXml(str(MODELS_DIR / "package.xml"))
        (arm,) = parser.AddModels(str(MODELS_DIR / "puma560.sdf"))
        plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("puma_base"))
        if config is not None:
            configure_joint_actuators(plant, arm, config)
        plant.Finalize()
        return np.diag(plant.CalcMassMatrix(plant.CreateDefaultContext()))

    config = JointDrivesConfig()
    difference = mass_diagonal(config) - mass_diagonal(None)
    np.testing.assert_allclose(difference, config.reflected_inertia_kgm2(), rtol=1e-9)


def test_friction_law_known_values():
    b, fc, vs = np.array([2.0]), np.array([3.0]), 0.05
    assert drive_friction_torque(np.array([1.0]), b, fc, vs)[0] == pytest.approx(
        2.0 + 3.0 * np.tanh(20.0))
    assert drive_friction_torque(np.array([0.0]), b, fc, vs)[0] == 0.0
    assert drive_friction_torque(np.array([-vs]), b, fc, vs)[0] == pytest.approx(
        -2.0 * vs - 3.0 * np.tanh(1.0))


def test_the_systems_apply_the_friction_law():
    """JointDrives and the torque observer's drive model give exactly clip(command) −
    drive_friction_torque(v); the arm controller compensates with the same function."""
    from pydrake.systems.analysis import Simulator

    from uuv_drake.control import arm_controller
    from uuv_drake.control.torque_observer import TorqueObserver, TorqueObserverConfig

    config = JointDrivesConfig()
    rng = np.random.default_rng(7)
    command = rng.uniform(-150.0, 150.0, 6)
    v = rng.uniform(-0.1, 0.1, 6)
    limit = arm_torque_limits_Nm()
    expected = np.clip(command, -limit, limit) - drive_friction_torque(
        v, np.array(config.viscous_friction_Nms), np.array(config.coulomb_friction_Nm),
        config.coulomb_velocity_scale_radps)
    u, _ = _eval(JointDrives(config), command, v)
    np.testing.assert_array_equal(u, expected)
    np.testing.assert_array_equal(drive_output_torque(command, v, config), expected)

    # The observer starts at its drive model's torque, M̂_dz = u(0) (initialize_to_command).
    observer = TorqueObserver(TorqueObserverConfig(), config)
    simulator = Simulator(observer)
    context = simulator.get_mutable_context()
    observer.GetInputPort("motor_torque_command").FixValue(context, command)
    observer.GetInputPort("arm_state").FixValue(context, np.concatenate([np.zeros(6), v]))
    simulator.Initialize()
    np.testing.assert_array_equal(observer.GetOutputPort("tau_load_observed").Eval(context),
                                  expected)

    assert arm_controller.drive_friction_torque is drive_friction_torque
