"""TorqueObserver: load torque on the output shafts of the Puma in air, tool force known."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import ExternallyAppliedSpatialForce, MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import Adder, ConstantVectorSource, MatrixGain

from uuv_drake.control.torque_observer import TorqueObserver, TorqueObserverConfig
from uuv_drake.plant.drives import (
    ARM_JOINT_NAMES,
    JointDrives,
    JointDrivesConfig,
    configure_joint_actuators,
)

MODELS_DIR = Path(__file__).resolve().parent.parent / "models"
TIME_STEP_s = 1e-3
Q0 = np.array([0.3, -0.5, 0.4, 0.6, 0.8, 0.2])
F_TOOL_W = np.array([30.0, -20.0, 40.0])  # force ON the tool, at tool_tip, world [N]
P_TOOL_TIP_m = np.array([0.0, 0.0, 0.175])  # tool_tip in tool_body (models/tool.sdf)
T_STEP_s = 0.1


def _arm_in_air(drives: JointDrivesConfig):
    """Puma + tool welded to the world, gravity on, discrete at 1 kHz."""
    plant = MultibodyPlant(TIME_STEP_s)
    parser = Parser(plant)
    parser.package_map().AddPackageXml(str(MODELS_DIR / "package.xml"))
    (arm,) = parser.AddModels(str(MODELS_DIR / "puma560.sdf"))
    (tool,) = parser.AddModels(str(MODELS_DIR / "tool.sdf"))
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("puma_base", arm))
    plant.WeldFrames(plant.GetFrameByName("puma_flange", arm), plant.GetFrameByName("tool_body"))
    configure_joint_actuators(plant, arm, drives)
    plant.Finalize()
    for name, q in zip(ARM_JOINT_NAMES, Q0):
        plant.GetJointByName(name, arm).set_default_angle(q)
    return plant, arm, tool


def _gravity_and_jacobian(plant, arm, q):
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, arm, q)
    tau_g = plant.CalcGravityGeneralizedForces(context)
    J = plant.CalcJacobianTranslationalVelocity(
        context, JacobianWrtVariable.kV, plant.GetFrameByName("tool_tip"), np.zeros(3),
        plant.world_frame(), plant.world_frame(),
    )
    return tau_g, J


class _StepSources(LeafSystem):
    """Tool force and feed-forward torque that step at T_STEP_s."""

    def __init__(self, tool_body_index, u_before, u_after):
        super().__init__()
        self._u = (np.asarray(u_before), np.asarray(u_after))
        self._body = tool_body_index
        self.DeclareVectorOutputPort(
            "command", 6, lambda c, o: o.SetFromVector(self._u[c.get_time() >= T_STEP_s - 1e-9])
        )
        self.DeclareAbstractOutputPort(
            "force", lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]), self._force
        )

    def _force(self, context, output):
        f = ExternallyAppliedSpatialForce()
        f.body_index = self._body
        f.p_BoBq_B = P_TOOL_TIP_m
        on = context.get_time() >= T_STEP_s - 1e-9
        f.F_Bq_W = SpatialForce(np.zeros(3), F_TOOL_W if on else np.zeros(3))
        output.set_value([f])


def test_observer_step_response_time_constant_and_final_value():
    """Arm held exactly in balance: M_dz steps by Jᵀ F_imp with a lag of 1/K_O."""
    drives = JointDrivesConfig()
    config = TorqueObserverConfig(bandwidth_radps=50.0)
    plant, arm, _tool = _arm_in_air(drives)
    tau_g, J = _gravity_and_jacobian(plant, arm, Q0)
    JtF = J.T @ F_TOOL_W  # generalised force of the tool force on the joints
    u_before, u_after = -tau_g, -tau_g - JtF  # what holds the arm still

    builder = DiagramBuilder()
    builder.AddSystem(plant)
    sources = builder.AddSystem(
        _StepSources(plant.GetBodyByName("tool_body").index(), u_before, u_after)
    )
    drive = builder.AddSystem(JointDrives(drives))
    observer = builder.AddSystem(TorqueObserver(config, drives))
    builder.Connect(sources.GetOutputPort("command"), drive.GetInputPort("motor_torque_command"))
    builder.Connect(sources.GetOutputPort("command"),
                    observer.GetInputPort("motor_torque_command"))
    builder.Connect(sources.GetOutputPort("force"), plant.get_applied_spatial_force_input_port())
    builder.Connect(plant.get_state_output_port(arm), drive.GetInputPort("arm_state"))
    builder.Connect(plant.get_state_output_port(arm), observer.GetInputPort("arm_state"))
    builder.Connect(drive.GetOutputPort("joint_actuation"), plant.get_actuation_input_port(arm))
    diagram = builder.Build()

    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    observer_context = observer.GetMyContextFromRoot(context)
    plant_context = plant.GetMyContextFromRoot(context)
    port = observer.GetOutputPort("tau_load_observed")
    times = np.arange(0.0, T_STEP_s + 6.0 / config.bandwidth_radps, TIME_STEP_s)
    log = []
    for t in times:
        simulator.AdvanceTo(t)
        log.append(port.Eval(observer_context).copy())
    log = np.array(log)

    # The arm did not move (the test's premise).
    assert np.max(np.abs(plant.GetVelocities(plant_context, arm))) < 1e-6
    # Before the step the observer reads the static load (initialised to the command).
    np.testing.assert_allclose(log[times < T_STEP_s][-1], u_before, atol=1e-6)
    # M_ez = M_dz - M_dz(before) -> Jᵀ F_imp = -Jᵀ F_e, within 1 % of |JᵀF|.
    M_ez = log[-1] - log[times < T_STEP_s][-1]
    assert np.max(np.abs(M_ez + JtF)) < 0.01 * np.max(np.abs(JtF))
    # 63 % at 1/K_O after the step, within two steps, on every joint the force loads.
    for j in np.flatnonzero(np.abs(JtF) > 0.1 * np.max(np.abs(JtF))):
        fraction = (log[:, j] - u_before[j]) / (u_after[j] - u_before[j])
        t63 = times[np.argmax(fraction >= 1.0 - np.exp(-1.0))] - T_STEP_s
        assert t63 == pytest.approx(1.0 / config.bandwidth_radps, abs=2.5 * TIME_STEP_s)


def test_observer_converges_to_JtF_with_arm_held_by_pd_and_friction():
    """Arm on a joint PD + gravity feed-forward; the force deflects it; at rest again the
    observed load minus gravity is Jᵀ F_imp at the new pose within 1 %."""
    drives = JointDrivesConfig()
    config = TorqueObserverConfig(bandwidth_radps=50.0)
    plant, arm, _tool = _arm_in_air(drives)
    tau_g0, _ = _gravity_and_jacobian(plant, arm, Q0)

    builder = DiagramBuilder()
    builder.AddSystem(plant)
    sources = builder.AddSystem(
        _StepSources(plant.GetBodyByName("tool_body").index(), np.zeros(6), np.zeros(6))
    )
    kp = np.array([2000.0, 4000.0, 1500.0, 200.0, 200.0, 100.0])
    # A stateless PD, u = kp (q0 − q) − kd v − τ_g(q0): the diagram stays discrete
    # (JointDrives is Drake's stateless SymbolicVectorSystem, which a diagram with
    # continuous state cannot hold).
    pd = builder.AddSystem(MatrixGain(-np.hstack([np.diag(kp), np.diag(0.1 * kp)])))
    feedforward = builder.AddSystem(ConstantVectorSource(kp * Q0 - tau_g0))
    adder = builder.AddSystem(Adder(2, 6))
    drive = builder.AddSystem(JointDrives(drives))
    observer = builder.AddSystem(TorqueObserver(config, drives))
    builder.Connect(plant.get_state_output_port(arm), pd.get_input_port())
    builder.Connect(pd.get_output_port(), adder.get_input_port(0))
    builder.Connect(feedforward.get_output_port(), adder.get_input_port(1))
    builder.Connect(adder.get_output_port(), drive.GetInputPort("motor_torque_command"))
    builder.Connect(adder.get_output_port(), observer.GetInputPort("motor_torque_command"))
    builder.Connect(sources.GetOutputPort("force"), plant.get_applied_spatial_force_input_port())
    builder.Connect(plant.get_state_output_port(arm), drive.GetInputPort("arm_state"))
    builder.Connect(plant.get_state_output_port(arm), observer.GetInputPort("arm_state"))
    builder.Connect(drive.GetOutputPort("joint_actuation"), plant.get_actuation_input_port(arm))
    diagram = builder.Build()

    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    simulator.AdvanceTo(3.0)
    plant_context = plant.GetMyContextFromRoot(context)
    q_end = plant.GetPositions(plant_context, arm)
    assert np.max(np.abs(q_end - Q0)) > 1e-3  # it really was pushed
    assert np.max(np.abs(plant.GetVelocities(plant_context, arm))) < 1e-4
    tau_g, J = _gravity_and_jacobian(plant, arm, q_end)
    JtF = J.T @ F_TOOL_W
    M_dz = observer.GetOutputPort("tau_load_observed").Eval(
        observer.GetMyContextFromRoot(context)
    )
    M_ez = M_dz + tau_g  # M_wz at rest in air = -tau_g
    assert np.max(np.abs(M_ez + JtF)) < 0.01 * np.max(np.abs(JtF))


def test_sensor_variant_is_true_shaft_torque_plus_seeded_noise():
    drives = JointDrivesConfig()
    config = TorqueObserverConfig(kind="sensor")
    sensor = TorqueObserver(config, drives, seed=7)
    context = sensor.CreateDefaultContext()
    truth = np.array([10.0, -20.0, 5.0, 1.0, -1.0, 0.5])
    sensor.GetInputPort("shaft_torque").FixValue(context, truth)
    simulator = Simulator(sensor, context)
    samples = []
    for k in range(4000):
        simulator.AdvanceTo(k * config.period_s)
        samples.append(sensor.GetOutputPort("tau_load_observed").Eval(context).copy())
    samples = np.array(samples)
    std = np.array(config.sensor_noise_std_Nm)
    assert np.all(np.abs(samples.mean(axis=0) - truth) < 4 * std / np.sqrt(len(samples)))
    np.testing.assert_allclose(samples.std(axis=0), std, rtol=0.05)
    with pytest.raises(ValueError, match="observer"):
        TorqueObserver(TorqueObserverConfig(kind="kalman"), drives)


def _sensor_samples(sensor: TorqueObserver, steps: int = 5, context=None) -> np.ndarray:
    """The sensor's output at 0, 1, … ms on a zero shaft torque: its noise."""
    if context is None:
        context = sensor.CreateDefaultContext()
        sensor.GetInputPort("shaft_torque").FixValue(context, np.zeros(6))
    simulator = Simulator(sensor, context)
    samples = []
    for k in range(steps):
        simulator.AdvanceTo(k * 1e-3)
        samples.append(sensor.GetOutputPort("tau_load_observed").Eval(context).copy())
    return np.array(samples)


def _sensor(seed: int) -> TorqueObserver:
    return TorqueObserver(TorqueObserverConfig(kind="sensor"), JointDrivesConfig(), seed=seed)


def test_sensor_noise_follows_the_seed():
    np.testing.assert_array_equal(_sensor_samples(_sensor(3)), _sensor_samples(_sensor(3)))
    assert not np.allclose(_sensor_samples(_sensor(3)), _sensor_samples(_sensor(4)))


def test_sensor_noise_is_a_function_of_the_context_alone():
    """One system, two simulations one after the other, and a context copied mid-run:
    the same noise each time (nothing is drawn from state kept on the system)."""
    sensor = _sensor(3)
    first = _sensor_samples(sensor, 8)
    np.testing.assert_array_equal(_sensor_samples(sensor, 8), first)
    context = sensor.CreateDefaultContext()
    sensor.GetInputPort("shaft_torque").FixValue(context, np.zeros(6))
    Simulator(sensor, context).AdvanceTo(4e-3)
    copy = context.Clone()
    Simulator(sensor, copy).AdvanceTo(7e-3)
    np.testing.assert_array_equal(
        sensor.GetOutputPort("tau_load_observed").Eval(copy), first[7])
    # The noise of a sample is that of its step, whatever ran before (AdvanceTo(5 ms)
    # stops before the update at 5 ms: the output holds the 4 ms sample).
    np.testing.assert_array_equal(first[5], sensor.sensor_noise(4))


def test_diagram_passes_the_scenario_seed_to_the_torque_sensor():
    from uuv_drake.diagram import make_diagram
    from uuv_drake.scenarios import load_scenario

    scenario = load_scenario("barrel_cleaning", ["seed=5", "observer.kind=sensor"])
    sensor = make_diagram(scenario).GetSubsystemByName("torque_observer")
    np.testing.assert_array_equal(_sensor_samples(sensor), _sensor_samples(_sensor(5)))
    assert not np.allclose(_sensor_samples(sensor), _sensor_samples(_sensor(4)))


def test_lag_bandwidth_is_the_observers_gain_and_none_for_the_sensor():
    observer = TorqueObserver(TorqueObserverConfig(bandwidth_radps=45.0), JointDrivesConfig())
    assert observer.lag_bandwidth_radps == 45.0
    assert _sensor(0).lag_bandwidth_radps == 0.0
