"""ArmController: double correction, tracking, joint limits, and its pure functions."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.common.value import Value
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantValueSource, ConstantVectorSource

from uuv_drake.control.arm_controller import ArmController, ArmControllerConfig
from uuv_drake.control.arm_ik import (
    IK_SETTINGS,
    adaptive_damping,
    damped_least_squares_with_limits,
    filter_vehicle_pose,
    filtered_vehicle_pose,
    pose_filter_memory,
    rotation_error,
)
from uuv_drake.plant.arm_model import add_arm, make_arm_model, make_parser
from uuv_drake.plant.drives import JointDrives, JointDrivesConfig
from uuv_drake.resources import MODELS_DIR

# A non-singular working configuration (Corke's "nominal" qn), arm hanging under the hull.
Q_NOMINAL = np.array([0.0, np.pi / 4, -np.pi, 0.0, np.pi / 4, 0.0])
DRIFT_m = 0.05
DRIFT_rad = np.deg2rad(3.0)
TOLERANCE_m = 1e-3
DRIFT_START_s = 0.5
DRIFT_DURATION_s = 2.0
DRIFT_PD_FREQUENCY_rad_per_s = 20.0


class _LineSource(LeafSystem):
    """Tool pose moving from X_WG_start along a straight line at constant speed, then still."""

    def __init__(self, X_WG_start: RigidTransform, direction_W, speed_mps, length_m, start_s):
        super().__init__()
        self._X0 = X_WG_start
        self._u = np.asarray(direction_W, dtype=float) / np.linalg.norm(direction_W)
        self._speed, self._length, self._start = speed_mps, length_m, start_s
        self.DeclareAbstractOutputPort(
            "X_WG_desired", lambda: Value(RigidTransform()), self._calc_pose,
            prerequisites_of_calc={self.time_ticket()},
        )
        self.DeclareVectorOutputPort(
            "V_WG_desired", 6, self._calc_velocity, prerequisites_of_calc={self.time_ticket()}
        )

    def s(self, t: float) -> float:
        return float(np.clip((t - self._start) * self._speed, 0.0, self._length))

    def moving(self, t: float) -> bool:
        return 0.0 < (t - self._start) * self._speed < self._length

    def p_WG(self, t: float) -> np.ndarray:
        return self._X0.translation() + self.s(t) * self._u

    def _calc_pose(self, context, output):
        output.set_value(RigidTransform(self._X0.rotation(), self.p_WG(context.get_time())))

    def _calc_velocity(self, context, output: BasicVector):
        v = self._speed * self._u if self.moving(context.get_time()) else np.zeros(3)
        output.SetFromVector(np.concatenate([np.zeros(3), v]))


class _DriftingVehicle(LeafSystem):
    """Pushes the free hull along a smooth drift to ``_drifted_pose()`` and reports its pose.

    A PD wrench on the hull toward X_WV*(t) = s(t)-interpolated drift (cosine step
    from DRIFT_START_s over DRIFT_DURATION_s), plus the whole system's weight. The
    hull need not follow exactly: the controller is given the hull's *true* pose.
    """

    def __init__(self, plant: MultibodyPlant, vehicle):
        super().__init__()
        from pydrake.multibody.math import SpatialForce
        from pydrake.multibody.plant import ExternallyAppliedSpatialForce

        self._hull = plant.GetBodyByName("hull", vehicle)
        self._index = int(self._hull.index())
        context = plant.CreateDefaultContext()
        self._mass = plant.CalcTotalMass(context)
        self._weight = -self._mass * plant.gravity_field().gravity_vector()
        self._drift = _drifted_pose()
        axis_angle = self._drift.rotation().ToAngleAxis()
        self._axis, self._angle = axis_angle.axis(), axis_angle.angle()
        self._force = ExternallyAppliedSpatialForce()
        self._force.body_index = self._hull.index()
        self._SpatialForce = SpatialForce
        self._poses = self.DeclareAbstractInputPort("poses", Value([RigidTransform()]))
        self._velocities = self.DeclareAbstractInputPort(
            "velocities", plant.get_body_spatial_velocities_output_port().Allocate()
        )
        self.DeclareAbstractOutputPort(
            "forces", lambda: Value([ExternallyAppliedSpatialForce()]), self._calc_forces
        )
        self.DeclareVectorOutputPort("p_WV_measured", 3, self._calc_p)
        self.DeclareVectorOutputPort("R_WV_measured", 9, self._calc_R)

    def X_WV_prescribed(self, t: float) -> tuple[RigidTransform, float]:
        """Prescribed pose and ds/dt of the drift fraction s(t)."""
        from pydrake.common.eigen_geometry import AngleAxis

        tau = np.clip((t - DRIFT_START_s) / DRIFT_DURATION_s, 0.0, 1.0)
        s = 0.5 * (1.0 - np.cos(np.pi * tau))
        sdot = 0.5 * np.pi * np.sin(np.pi * tau) / DRIFT_DURATION_s if 0 < tau < 1 else 0.0
        X = RigidTransform(
            RotationMatrix(AngleAxis(s * self._angle, self._axis)),
            s * self._drift.translation(),
        )
        return X, sdot

    def _X_WV(self, context) -> RigidTransform:
        return self._poses.Eval(context)[self._index]

    def _calc_forces(self, context, output):
        X_WV = self._X_WV(context)
        V_WV = self._velocities.Eval(context)[self._index]
        X_star, sdot = self.X_WV_prescribed(context.get_time())
        omega = DRIFT_PD_FREQUENCY_rad_per_s
        kp, kd = omega**2, 2.0 * omega
        e_p = X_star.translation() - X_WV.translation()
        e_R = rotation_error(X_star.rotation().matrix(), X_WV.rotation().matrix())
        v_star = sdot * self._drift.translation()
        w_star = sdot * self._angle * self._axis
        force = self._mass * (kp * e_p + kd * (v_star - V_WV.translational())) + self._weight
        torque = self._mass * (kp * e_R + kd * (w_star - V_WV.rotational()))
        self._force.F_Bq_W = self._SpatialForce(torque, force)
        output.set_value([self._force])

    def _calc_p(self, context, output: BasicVector):
        output.SetFromVector(self._X_WV(context).translation())

    def _calc_R(self, context, output: BasicVector):
        output.SetFromVector(self._X_WV(context).rotation().matrix().reshape(9))


def _drifted_pose() -> RigidTransform:
    """Vehicle drifted 5 cm and rotated 3° (about a skew axis) from the station X_WV = I."""
    axis = np.array([1.0, -1.0, 2.0]) / np.sqrt(6.0)
    direction = np.array([1.0, 2.0, -1.0]) / np.sqrt(6.0)
    from pydrake.common.eigen_geometry import AngleAxis

    return RigidTransform(RotationMatrix(AngleAxis(DRIFT_rad, axis)), DRIFT_m * direction)


def _configure_reflected_inertia(plant: MultibodyPlant, config: JointDrivesConfig) -> None:
    """Gear ratio and rotor inertia on the arm's actuators, before Finalize.

    Same as ``drives.configure_joint_actuators``, which cannot be used before
    Finalize in drake 1.51: ``GetJointActuatorIndices(model_instance)`` is empty
    until then (the unfiltered ``GetJointActuatorIndices()`` is not).
    """
    for index in plant.GetJointActuatorIndices():
        actuator = plant.get_joint_actuator(index)
        i = int(actuator.joint().name().rsplit("_", 1)[1]) - 1
        actuator.set_default_gear_ratio(config.gear_ratio[i])
        actuator.set_default_rotor_inertia(config.rotor_inertia_kgm2[i])


def _build(
    config: ArmControllerConfig, X_WV_true: RigidTransform | None, target
):
    """Plant (vehicle, arm, tool) + drives + ArmController.

    With ``X_WV_true`` the hull is welded there and navigation reports that pose;
    with None the hull floats, pushed along a prescribed drift by
    :class:`_DriftingVehicle`, and navigation reports its true pose (no delay).
    ``target`` is either a RigidTransform (a still tool pose) or a LeafSystem with
    X_WG_desired / V_WG_desired outputs.
    """
    builder = DiagramBuilder()
    plant = builder.AddSystem(MultibodyPlant(time_step=1e-3))
    parser = make_parser(plant)
    (vehicle,) = parser.AddModels(str(MODELS_DIR / "uuv.sdf"))
    if X_WV_true is not None:
        plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("hull", vehicle), X_WV_true)
    added = add_arm(plant, parser, plant.GetFrameByName("arm_mount", vehicle),
                    tool_model=MODELS_DIR / "tool.sdf")
    arm, tool = added.arm, added.tool
    drives_config = JointDrivesConfig()
    _configure_reflected_inertia(plant, drives_config)
    plant.Finalize()

    friction = {
        "viscous_friction_Nms_per_rad": drives_config.viscous_friction_Nms,
        "coulomb_friction_Nm": drives_config.coulomb_friction_Nm,
        "reflected_inertia_kgm2": drives_config.reflected_inertia_kgm2(),
        "coulomb_velocity_scale_radps": drives_config.coulomb_velocity_scale_radps,
    }
    controller = builder.AddSystem(
        ArmController(config, X_WV_station=RigidTransform(), **friction)
    )
    drives = builder.AddSystem(JointDrives(drives_config))
    if isinstance(target, RigidTransform):
        pose = builder.AddSystem(ConstantValueSource(Value(target)))
        builder.Connect(pose.get_output_port(), controller.GetInputPort("X_WG_desired"))
        velocity = builder.AddSystem(ConstantVectorSource(np.zeros(6)))
        builder.Connect(velocity.get_output_port(), controller.GetInputPort("V_WG_desired"))
    else:
        builder.AddSystem(target)
        builder.Connect(
            target.GetOutputPort("X_WG_desired"), controller.GetInputPort("X_WG_desired")
        )
        builder.Connect(
            target.GetOutputPort("V_WG_desired"), controller.GetInputPort("V_WG_desired")
        )
    k = builder.AddSystem(ConstantVectorSource([0.0]))
    builder.Connect(k.get_output_port(), controller.GetInputPort("k_displacement_m"))
    if X_WV_true is not None:
        for name, value in [
            ("p_WV_measured", X_WV_true.translation()),
            ("R_WV_measured", X_WV_true.rotation().matrix().reshape(9)),
        ]:
            source = builder.AddSystem(ConstantVectorSource(np.asarray(value, dtype=float)))
            builder.Connect(source.get_output_port(), controller.GetInputPort(name))
    else:
        vehicle_driver = builder.AddSystem(_DriftingVehicle(plant, vehicle))
        builder.Connect(plant.get_body_poses_output_port(), vehicle_driver.GetInputPort("poses"))
        builder.Connect(
            plant.get_body_spatial_velocities_output_port(),
            vehicle_driver.GetInputPort("velocities"),
        )
        builder.Connect(
            vehicle_driver.GetOutputPort("forces"), plant.get_applied_spatial_force_input_port()
        )
        for name in ("p_WV_measured", "R_WV_measured"):
            builder.Connect(vehicle_driver.GetOutputPort(name), controller.GetInputPort(name))
    builder.Connect(plant.get_state_output_port(arm), controller.GetInputPort("arm_state"))
    builder.Connect(plant.get_state_output_port(arm), drives.GetInputPort("arm_state"))
    builder.Connect(
        controller.GetOutputPort("motor_torque_command"),
        drives.GetInputPort("motor_torque_command"),
    )
    builder.Connect(drives.GetOutputPort("joint_actuation"), plant.get_actuation_input_port(arm))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    plant.SetPositions(plant_context, arm, Q_NOMINAL)
    G = plant.GetFrameByName("tool_tip", tool)
    return diagram, context, plant, plant_context, G, controller


def _X_VG_nominal() -> RigidTransform:
    """Tool pose in V at Q_NOMINAL, from the controller's own arm model."""
    controller = ArmController(ArmControllerConfig())
    model = controller.arm_model
    context = model.plant.CreateDefaultContext()
    model.plant.SetPositions(context, Q_NOMINAL)
    return model.tool_frame.CalcPoseInWorld(context)


def _tool_error_after_drift(double_correction: bool) -> tuple[float, float]:
    """World tool position / rotation error [m, rad] after 1.5 s with a drifted vehicle."""
    X_WG_target = _X_VG_nominal()  # the still object's point, station X_WV = I
    X_WV_true = _drifted_pose()
    config = ArmControllerConfig(double_correction=double_correction)
    diagram, context, plant, plant_context, G, _ = _build(config, X_WV_true, X_WG_target)
    simulator = Simulator(diagram, context)
    simulator.AdvanceTo(1.5)
    X_WG = plant.CalcRelativeTransform(plant_context, plant.world_frame(), G)
    position_error = np.linalg.norm(X_WG.translation() - X_WG_target.translation())
    rotation = np.linalg.norm(
        rotation_error(X_WG_target.rotation().matrix(), X_WG.rotation().matrix())
    )
    return position_error, rotation


def test_double_correction_holds_the_tool_on_a_still_object():
    position_error, rotation = _tool_error_after_drift(double_correction=True)
    assert position_error < TOLERANCE_m
    assert rotation < np.deg2rad(0.05)


def test_double_correction_holds_the_tool_while_the_vehicle_drifts():
    X_WG_target = _X_VG_nominal()
    # The correction itself, with exact navigation: no smoothing filter (its lag, the
    # price of noisy 10 Hz navigation, would add drift speed × time constant).
    config = ArmControllerConfig(double_correction=True, vehicle_pose_filter_time_constant_s=0.0)
    diagram, context, plant, plant_context, G, _ = _build(config, None, X_WG_target)
    hull = plant.GetBodyByName("hull")
    simulator = Simulator(diagram, context)
    worst, t, sample = 0.0, 0.0, 0.01
    while t < DRIFT_START_s + DRIFT_DURATION_s + 0.5:
        t += sample
        simulator.AdvanceTo(t)
        p_WG = plant.CalcRelativeTransform(plant_context, plant.world_frame(), G).translation()
        worst = max(worst, float(np.linalg.norm(p_WG - X_WG_target.translation())))
    X_WV = plant.EvalBodyPoseInWorld(plant_context, hull)
    drift_m = np.linalg.norm(X_WV.translation())
    drift_rad = X_WV.rotation().ToAngleAxis().angle()
    print(f"live drift {drift_m * 1e3:.1f} mm / {np.rad2deg(drift_rad):.2f} deg: "
          f"max tool error {worst * 1e3:.3f} mm")
    assert drift_m == pytest.approx(DRIFT_m, rel=0.1)  # the vehicle did drift
    assert drift_rad == pytest.approx(DRIFT_rad, rel=0.1)
    assert worst < TOLERANCE_m


def test_without_double_correction_the_tool_follows_the_drift():
    position_error, rotation = _tool_error_after_drift(double_correction=False)
    # The tool stays fixed in V, so its world error is the drift (5 cm translation
    # plus 3° about an axis through the CB, acting on the ~1 m lever of the tool).
    X_VG = _X_VG_nominal()
    expected = np.linalg.norm((_drifted_pose() @ X_VG).translation() - X_VG.translation())
    assert position_error == pytest.approx(expected, rel=0.05)
    assert position_error > 0.9 * DRIFT_m
    assert rotation == pytest.approx(DRIFT_rad, rel=0.05)


def test_tracks_a_straight_line_within_a_millimetre_rms():
    speed, length, start = 0.02, 0.10, 0.3
    X_WG_start = _X_VG_nominal()
    line = _LineSource(X_WG_start, [1.0, 0.5, 0.3], speed, length, start)
    diagram, context, plant, plant_context, G, _ = _build(
        ArmControllerConfig(), RigidTransform(), line
    )
    simulator = Simulator(diagram, context)
    errors = []
    t, t_end, sample = 0.0, start + length / speed + 0.2, 0.01
    while t < t_end:
        t += sample
        simulator.AdvanceTo(t)
        if line.moving(t):
            p_WG = plant.CalcRelativeTransform(plant_context, plant.world_frame(), G).translation()
            errors.append(np.linalg.norm(p_WG - line.p_WG(t)))
    errors = np.asarray(errors)
    rms = float(np.sqrt(np.mean(errors**2)))
    print(f"line tracking: rms {rms * 1e3:.3f} mm, max {errors.max() * 1e3:.3f} mm")
    assert len(errors) > 0.9 * length / speed / sample
    assert rms < TOLERANCE_m


def _controller_alone(config: ArmControllerConfig, q_measured, X_WG_target, arm_model=None):
    """ArmController with every input fixed (vehicle at the station)."""
    controller = ArmController(config, arm_model=arm_model)
    context = controller.CreateDefaultContext()
    controller.GetInputPort("X_WG_desired").FixValue(context, X_WG_target)
    controller.GetInputPort("V_WG_desired").FixValue(context, np.zeros(6))
    controller.GetInputPort("k_displacement_m").FixValue(context, [0.0])
    controller.GetInputPort("p_WV_measured").FixValue(context, np.zeros(3))
    controller.GetInputPort("R_WV_measured").FixValue(context, np.eye(3).reshape(9))
    controller.GetInputPort("arm_state").FixValue(
        context, np.concatenate([q_measured, np.zeros(6)])
    )
    return controller, context


def test_ik_respects_the_joint_limits():
    config = ArmControllerConfig()
    model = ArmController(config).arm_model
    upper = model.q_upper[0] - IK_SETTINGS.joint_limit_margin_rad
    q_start = Q_NOMINAL.copy()
    q_start[0] = upper - 0.1
    # A target that needs joint 1 0.3 rad beyond its limit.
    q_target = q_start.copy()
    q_target[0] = upper + 0.3
    plant_context = model.plant.CreateDefaultContext()
    model.plant.SetPositions(plant_context, q_target)
    X_VG_target = model.tool_frame.CalcPoseInWorld(plant_context)
    controller, context = _controller_alone(config, q_start, X_VG_target)
    simulator = Simulator(controller, context)
    simulator.AdvanceTo(0.5)
    q_d = controller.GetOutputPort("q_desired").Eval(context)
    assert np.all(q_d <= model.q_upper - IK_SETTINGS.joint_limit_margin_rad + 1e-12)
    assert np.all(q_d >= model.q_lower + IK_SETTINGS.joint_limit_margin_rad - 1e-12)
    assert q_d[0] == pytest.approx(upper, abs=1e-6)  # pressed against the limit
    v_d = controller.GetOutputPort("v_desired").Eval(context)
    assert np.all(np.abs(v_d) <= model.v_limit + 1e-12)


def test_k_displacement_moves_the_target_along_the_approach_direction():
    config = ArmControllerConfig()
    X_WG = _X_VG_nominal()
    controller, context = _controller_alone(config, Q_NOMINAL, X_WG)
    controller.GetInputPort("k_displacement_m").FixValue(context, [0.004])
    p_VG, _ = controller.target_in_vehicle_frame(context)
    expected = X_WG.translation() + 0.004 * X_WG.rotation().matrix()[:, 2]
    np.testing.assert_allclose(p_VG, expected, atol=1e-12)


def test_double_correction_formula():
    config = ArmControllerConfig(double_correction=True)
    X_WV = _drifted_pose()
    X_WG = RigidTransform(RollPitchYaw(0.3, -0.2, 1.0), [0.9, 0.1, -1.2])
    controller, context = _controller_alone(config, Q_NOMINAL, X_WG)
    controller.GetInputPort("p_WV_measured").FixValue(context, X_WV.translation())
    controller.GetInputPort("R_WV_measured").FixValue(context, X_WV.rotation().matrix().reshape(9))
    p_VG, R_VG = controller.target_in_vehicle_frame(context)
    X_VG = X_WV.inverse() @ X_WG
    np.testing.assert_allclose(p_VG, X_VG.translation(), atol=1e-12)
    np.testing.assert_allclose(R_VG, X_VG.rotation().matrix(), atol=1e-12)


def test_rotation_error_is_the_log_map():
    axis = np.array([0.2, -0.5, 0.8]) / np.linalg.norm([0.2, -0.5, 0.8])
    from pydrake.common.eigen_geometry import AngleAxis

    R_current = RollPitchYaw(0.1, 0.4, -0.7).ToRotationMatrix().matrix()
    for angle in [1e-9, 0.01, 1.0, 3.0]:
        R_target = RotationMatrix(AngleAxis(angle, axis)).matrix() @ R_current
        np.testing.assert_allclose(rotation_error(R_target, R_current), angle * axis, atol=1e-9)


def test_damped_least_squares_without_active_limits_solves_the_system():
    rng = np.random.default_rng(3)
    J = rng.normal(size=(6, 6))
    v_true = rng.normal(size=6)
    big = np.full(6, 1e3)
    v = damped_least_squares_with_limits(J, J @ v_true, 1e-6, -big, big, big, 6)
    np.testing.assert_allclose(v, v_true, atol=1e-6)
    # A speed limit scales the whole vector: the direction is kept.
    limit = np.full(6, 0.5 * np.max(np.abs(v_true)))
    v = damped_least_squares_with_limits(J, J @ v_true, 1e-6, -big, big, limit, 6)
    np.testing.assert_allclose(v, 0.5 * v_true, atol=1e-6)


def test_config_loads_from_yaml():
    from pydrake.common.yaml import yaml_load_typed

    config = yaml_load_typed(
        schema=ArmControllerConfig,
        data="double_correction: false\nservo_natural_frequency_rad_per_s: [50, 50, 50, 80, 80, 80]",
    )
    assert config.double_correction is False
    assert config.servo_natural_frequency_rad_per_s[3] == 80.0


def test_force_feedforward_adds_the_contact_points_jacobian_transpose_times_the_set_force():
    """τ(F*) − τ(0) = J_Pᵀ F*, P the tip sphere's point on its axis, frame V = W here."""
    config = ArmControllerConfig()
    X_WG = _X_VG_nominal()
    controller, context = _controller_alone(config, Q_NOMINAL, X_WG)
    F_W = np.array([3.0, -5.0, 60.0])
    controller.GetInputPort("F_setpoint_W").FixValue(context, F_W)
    context_ff = context.Clone()
    simulator = Simulator(controller, context_ff)
    simulator.Initialize()
    tau_with = controller.GetOutputPort("motor_torque_command").Eval(context_ff)
    controller.GetInputPort("F_setpoint_W").FixValue(context, np.zeros(3))
    simulator_0 = Simulator(controller, context)
    simulator_0.Initialize()
    tau_without = controller.GetOutputPort("motor_torque_command").Eval(context)
    model = controller.arm_model
    plant_context = model.plant.CreateDefaultContext()
    model.plant.SetPositions(plant_context, Q_NOMINAL)
    J_P = model.plant.CalcJacobianTranslationalVelocity(
        plant_context, JacobianWrtVariable.kV, model.tool_frame, np.array([0.0, 0.0, 0.025]),
        model.plant.world_frame(), model.plant.world_frame())
    np.testing.assert_allclose(tau_with - tau_without, J_P.T @ F_W, rtol=1e-9, atol=1e-9)


def test_joint_move_interpolates_from_where_it_found_the_arm():
    """With joint_move active, q_d = q_start + λ (q_end − q_start), v_d = λ̇ (q_end − q_start)."""
    config = ArmControllerConfig()
    controller, context = _controller_alone(config, Q_NOMINAL, _X_VG_nominal())
    q_end = Q_NOMINAL + np.array([0.2, -0.1, 0.1, 0.3, -0.2, 0.5])
    controller.GetInputPort("joint_move").FixValue(
        context, np.concatenate([[1.0, 0.25, 0.5], q_end]))
    simulator = Simulator(controller, context)
    simulator.Initialize()  # the move starts at the initial q_d = Q_NOMINAL
    simulator.AdvanceTo(0.01)
    q_d = controller.GetOutputPort("q_desired").Eval(context)
    v_d = controller.GetOutputPort("v_desired").Eval(context)
    np.testing.assert_allclose(q_d, Q_NOMINAL + 0.25 * (q_end - Q_NOMINAL), atol=1e-12)
    np.testing.assert_allclose(v_d, 0.5 * (q_end - Q_NOMINAL), atol=1e-12)
    # The end of the move: back to the IK, from q_end.
    controller.GetInputPort("joint_move").FixValue(
        context, np.concatenate([[1.0, 1.0, 0.0], q_end]))
    simulator.AdvanceTo(0.02)
    np.testing.assert_allclose(controller.GetOutputPort("q_desired").Eval(context), q_end,
                               atol=1e-12)


def test_adaptive_damping_grows_only_near_a_singularity():
    J = np.diag([1.0, 1.0, 1.0, 0.5, 0.5, 0.2])
    assert adaptive_damping(J, 1e-3, 0.08, 0.05) == 1e-3  # σ_min 0.2: far from singular
    J[5, 5] = 0.04  # σ_min = threshold / 2
    expected = np.sqrt(1e-6 + (1 - 0.25) * 0.05**2)
    assert adaptive_damping(J, 1e-3, 0.08, 0.05) == pytest.approx(expected, rel=1e-12)
    J[5, 5] = 0.0
    assert adaptive_damping(J, 1e-3, 0.08, 0.05) == pytest.approx(np.sqrt(1e-6 + 0.05**2))


def test_axial_pose_source_sets_the_correction_along_the_tool_axis_only():
    # Main pose at the station, the axial source (e.g. the inertial navigation) 5 mm
    # off: the commanded tool moves along a by that offset's component along a, and
    # not across it.
    config = ArmControllerConfig(double_correction=True, vehicle_pose_filter_time_constant_s=0.0)
    X_WG = _X_VG_nominal()
    a = X_WG.rotation().matrix()[:, 2]
    offset = np.array([0.004, -0.003, 0.002])
    controller, context = _controller_alone(config, Q_NOMINAL, X_WG)
    controller.GetInputPort("p_WV_axial").FixValue(context, offset)
    controller.GetInputPort("R_WV_axial").FixValue(context, np.eye(3).reshape(9))
    Simulator(controller, context).AdvanceTo(1.0)
    model = controller.arm_model
    plant_context = model.plant.CreateDefaultContext()
    model.plant.SetPositions(plant_context, controller.GetOutputPort("q_desired").Eval(context))
    p_VG = model.tool_frame.CalcPoseInWorld(plant_context).translation()
    expected = X_WG.translation() - float(offset @ a) * a
    np.testing.assert_allclose(p_VG, expected, atol=2e-5)
    assert abs(float(offset @ a)) > 1e-3  # the test moves the target by a measurable amount


def test_friction_reference_filter_smooths_the_coulomb_term_near_rest():
    """friction_reference_filter_s: the Coulomb compensation follows a low-passed v_d. A
    v_d that flips sign every period near rest (navigation noise through the double
    correction) makes the unfiltered term swing by ±F_c tanh(v/v_s); filtered it stays
    near zero, and a held v_d is reached with the filter's time constant."""
    coulomb = np.array(JointDrivesConfig().coulomb_friction_Nm)
    vs, tau_f = 0.05, 0.02
    q_end = Q_NOMINAL + np.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.0])  # v_d = λ̇ on joint 1 only

    # At 1 kHz, where a 10 ms filter takes a period-to-period jitter down 20-fold (at the
    # default 250 Hz the same filter passes α/(2 − α) = 17 % of it).
    PERIOD_s = 1e-3

    def friction_torque(filter_s, speeds):
        """Joint 1's friction compensation [N·m] after each period with v_d = speeds[i]."""
        torques = {}
        for fraction in (1.0, 0.0):
            config = ArmControllerConfig(friction_compensation_fraction=fraction,
                                         friction_reference_filter_s=filter_s,
                                         period_s=PERIOD_s)
            controller = ArmController(config, viscous_friction_Nms_per_rad=np.zeros(6),
                                       coulomb_velocity_scale_radps=vs,
                                       coulomb_friction_Nm=coulomb)
            context = controller.CreateDefaultContext()
            for name, value in [("X_WG_desired", _X_VG_nominal()), ("V_WG_desired", np.zeros(6)),
                                ("k_displacement_m", [0.0]), ("p_WV_measured", np.zeros(3)),
                                ("R_WV_measured", np.eye(3).reshape(9)),
                                ("arm_state", np.concatenate([Q_NOMINAL, np.zeros(6)]))]:
                controller.GetInputPort(name).FixValue(context, value)
            context.SetDiscreteState(controller._q_d_index, Q_NOMINAL)
            update = controller.AllocateDiscreteVariables()
            out = []
            for v in speeds:
                controller.GetInputPort("joint_move").FixValue(
                    context, np.concatenate([[1.0, 0.0, v], q_end]))
                controller._update(context, update)
                context.SetDiscreteState(update)
                out.append(update.get_vector(controller._tau_index).value()[0])
            torques[fraction] = np.array(out)
        return torques[1.0] - torques[0.0]

    period = PERIOD_s
    n = round(0.2 / period)
    jitter = 0.5 * vs * (-1.0) ** np.arange(n)
    raw = friction_torque(0.0, jitter)
    smooth = friction_torque(tau_f, jitter)
    swing = coulomb[0] * np.tanh(0.5)
    np.testing.assert_allclose(np.abs(raw), swing, rtol=1e-9)  # the unfiltered term flips
    assert np.max(np.abs(smooth[n // 2:])) < 0.05 * swing
    # A held v_d: tanh of the filtered speed v (1 − exp(−t / τ)).
    held = np.full(n, vs)
    t = period * np.arange(1, n + 1)
    expected = coulomb[0] * np.tanh(1.0 - np.exp(-t / tau_f))
    np.testing.assert_allclose(friction_torque(tau_f, held), expected, atol=1e-9 * coulomb[0])
    np.testing.assert_allclose(friction_torque(0.0, held), coulomb[0] * np.tanh(1.0), rtol=1e-9)


def test_vehicle_pose_filter_is_two_first_order_stages():
    """A position step through the two stages: after k steps the second stage holds
    1 − (1 − α)^k − k α (1 − α)^k of it (the discrete second-order step response); a
    rotation step about a fixed axis follows the same law in its angle."""
    alpha, steps = 0.2, 12
    memory = pose_filter_memory(np.zeros(3), np.eye(3))
    p_in = np.array([1.0, -2.0, 0.5])
    R_in = RotationMatrix.MakeZRotation(0.3).matrix()
    for _ in range(steps):
        p, R, memory = filter_vehicle_pose(memory, p_in, R_in, alpha)
    share = 1.0 - (1.0 - alpha) ** steps - steps * alpha * (1.0 - alpha) ** steps
    np.testing.assert_allclose(p, share * p_in, rtol=1e-12)
    np.testing.assert_allclose(rotation_error(R, np.eye(3)), [0.0, 0.0, 0.3 * share],
                               atol=1e-12)
    p_last, R_last = filtered_vehicle_pose(memory)
    np.testing.assert_array_equal(p_last, p)
    np.testing.assert_allclose(R_last, R, atol=1e-15)
    # At rest on its input it stays there.
    rest = pose_filter_memory(p_in, R_in)
    np.testing.assert_allclose(filter_vehicle_pose(rest, p_in, R_in, alpha)[2], rest,
                               atol=1e-15)


def test_private_arm_model_is_the_scenes_arm():
    """The controller's private plant (world = V) and the scene's plant get the arm and
    tool from the same add_arm: the tool pose in V agrees at any configuration."""
    from uuv_drake.plant.scene import add_scene
    from uuv_drake.scenarios import load_scenario

    scenario = load_scenario("hover", ["arm.tool_model=tool_cranked.sdf"])
    scene = add_scene(DiagramBuilder(), scenario)
    context = scene.plant.CreateDefaultContext()
    q = np.array([0.3, -0.6, 0.4, 0.7, 0.9, -0.2])
    scene.plant.SetPositions(context, scene.arm, q)
    X_VG_scene = scene.plant.CalcRelativeTransform(
        context, scene.hull.body_frame(), scene.plant.GetFrameByName("tool_tip", scene.tool))
    from uuv_drake.plant.arm_model import make_arm_model

    model = make_arm_model(tool_model="tool_cranked.sdf")
    model_context = model.plant.CreateDefaultContext()
    model.plant.SetPositions(model_context, q)
    X_VG_model = model.tool_frame.CalcPoseInWorld(model_context)
    np.testing.assert_allclose(X_VG_model.GetAsMatrix4(), X_VG_scene.GetAsMatrix4(),
                               atol=1e-12)


def _roll_after(weight_in: float | None, seconds: float = 0.02) -> float:
    """How far the tool turns about its axis in ``seconds`` toward a target rolled 0.3 rad
    about it, from a configuration near the wrist singularity (q5 = 0.05 rad), where the
    IK's damping is up and the weighted rows give way."""
    config = ArmControllerConfig()
    model = make_arm_model(tool_model="tool_cranked.sdf")
    q = Q_NOMINAL.copy()
    q[4] = 0.02
    plant_context = model.plant.CreateDefaultContext()
    model.plant.SetPositions(plant_context, q)
    X_VG = model.tool_frame.CalcPoseInWorld(plant_context)
    target = RigidTransform(X_VG.rotation() @ RotationMatrix.MakeZRotation(0.3),
                            X_VG.translation())
    controller, context = _controller_alone(config, q, target, model)
    if weight_in is not None:
        controller.GetInputPort("tool_roll_weight").FixValue(context, [weight_in])
    Simulator(controller, context).AdvanceTo(seconds)
    model.plant.SetPositions(plant_context, controller.GetOutputPort("q_desired").Eval(context))
    R = X_VG.rotation().matrix().T @ model.tool_frame.CalcPoseInWorld(
        plant_context).rotation().matrix()
    return float(np.arctan2(R[1, 0], R[0, 0]))


def test_tool_roll_weight_input_overrides_the_configured_weight_per_phase():
    # Near the singularity the configured weight (0.05) leaves the roll nearly free; the
    # trajectory's 1 (a path with a planned roll) turns the tool toward the commanded
    # roll; −1 means the configured weight.
    assert ArmControllerConfig().tool_roll_weight < 0.1
    free = _roll_after(None)
    assert _roll_after(-1.0) == pytest.approx(free, abs=1e-12)
    full = _roll_after(1.0)
    assert full > 5.0 * abs(free)
