"""Arm controller: double correction, differential IK in the vehicle frame, joint servo.

The paper's position loop of the arm (Konoplin et al.), at 1 kHz:

1. **Target.** The path's tool pose X*_WG plus the force loop's extra
   displacement k along the approach direction a (= +z of G*),
   P* = p*_WG + k a.
2. **Double correction.** The world target is expressed in the vehicle frame V
   with the vehicle pose the navigation reports (delay included):
   P*_C = Rᵀ (P* − r), X*_C = Rᵀ X*_O. With ``double_correction: false`` the
   station pose is used instead of the measured one, so the tool is held fixed
   *relative to the vehicle* and follows every drift of the hull.
3. **Inverse kinematics** in V (= the arm-base frame up to the fixed mount
   pose): damped least squares on the 6×6 tool Jacobian J_VG at the *commanded*
   configuration q_d, with a task-space P gain on the pose error so the
   integrated q_d does not drift, joint position limits (joints that would
   cross a limit are locked at it and the rest re-solved) and joint speed
   limits (uniform scaling, which keeps the direction of the tool motion).
4. **Joint servo** (computed torque): v̇_cmd = v̇_d + Kp (q_d − q) + Kd (v_d − v)
   + Ki ∫(q_d − q), τ = M(q) v̇_cmd + C(q, v) v + I_r v̇_cmd − τ_g(q) + τ_f,
   with τ_g the generalised weight (minus buoyancy, through an injected
   callable) and τ_f the compensation of the drives' viscous + Coulomb
   friction (the paper's "correcting devices": the drive configuration's
   nominal values, smoothed near zero speed), then clipped to the torque limits
   (with integrator anti-windup).

The pure numerical pieces (IK, damping, the vehicle-pose filter) are in
:mod:`uuv_drake.control.arm_ik`, the private arm plant in
:mod:`uuv_drake.plant.arm_model`; the friction compensation is the drives' own
law, :func:`uuv_drake.plant.drives.drive_friction_torque`.
"""

# ruff: noqa: RUF009 (param() and section() of uuv_drake.schema return dataclasses.field();
# pyproject's flake8-bugbear.extend-immutable-calls should name them, then this goes)

import dataclasses
from collections.abc import Callable

import numpy as np
from pydrake.common.value import Value
from pydrake.math import RigidTransform
from pydrake.multibody.tree import JacobianWrtVariable, MultibodyForces, UniformGravityFieldElement
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem

from uuv_drake.control.arm_ik import (
    IK_SETTINGS,
    IkSettings,
    adaptive_damping,
    damped_least_squares_with_limits,
    filter_vehicle_pose,
    filtered_vehicle_pose,
    pose_filter_memory,
    rotation_error,
    weight_tool_roll,
)
from uuv_drake.geometry import cross3
from uuv_drake.plant.arm_model import ArmModel, make_arm_model, tool_contact_point_G
from uuv_drake.plant.drives import ARM_JOINT_NAMES, JointDrivesConfig, drive_friction_torque
from uuv_drake.schema import param

__all__ = ["ArmController", "ArmControllerConfig", "GravityFunction"]

NUM_ARM_JOINTS = len(ARM_JOINT_NAMES)

# The joint_move input (the trajectory's): [active (0/1), λ, dλ/dt, q_end (6)].
_MOVE_ACTIVE, _MOVE_FRACTION, _MOVE_RATE, _MOVE_Q_END = 0, 1, 2, slice(3, 3 + NUM_ARM_JOINTS)
# The joint-move memory: [a move is under way (0/1), q_start (6)].
_MOVING, _MOVE_Q_START = 0, slice(1, 1 + NUM_ARM_JOINTS)


@dataclasses.dataclass
class ArmControllerConfig:
    """Parameters of the arm controller (double correction, IK, joint servo)."""

    period_s: float = param(4e-3, "s", gt=0)
    """The control cycle [s] (250 Hz): the period of the arm controller, and in the
    diagram of the force estimator and the force PID, which run in order within each
    cycle (docs/architecture.md, "Rates")."""
    double_correction: bool = param(True)
    """Express the world target in V with the *measured* vehicle pose (the paper's
    double correction); false: with the station pose (tool fixed relative to V)."""
    vehicle_pose_filter_time_constant_s: float = param(0.15, "s", ge=0)
    """Time constant of each of the two cascaded first-order filters on the navigation's
    vehicle pose before the double correction [s]. Navigation arrives in noisy 10 Hz
    steps; fed raw (or through one first-order stage, whose output *rate* still jumps)
    into a 200/s IK gain, each step is a torque-saturating jolt of the arm. Two stages
    make the corrected target's velocity continuous. 0 = no filter."""

    # Inverse kinematics.
    task_position_gain_per_s: float = param(60.0, "1/s", ge=0)
    """P gain on the tool position error inside the differential IK [1/s]."""
    task_orientation_gain_per_s: float = param(60.0, "1/s", ge=0)
    """P gain on the tool orientation error inside the differential IK [1/s]."""
    tool_roll_weight: float = param(0.05, "", ge=0)
    """Weight of the tool's roll about its own axis in the IK (1 = full 6-DOF pose;
    small = the roll is nearly free, as it may be for a sphere-tipped tool) [-]."""

    # Joint servo (computed torque; gains in acceleration units, independent of inertia).
    servo_natural_frequency_rad_per_s: list[float] = param([38.0] * NUM_ARM_JOINTS, "rad/s",
                                                           length=NUM_ARM_JOINTS, ge=0)
    """Closed-loop natural frequency ω of each joint's servo, Kp = ω² [rad/s]. Pressing
    on a stiff surface (a compliant tip of ≈ 6·10⁴ N/m) adds the contact stiffness to
    the servo loop: stiff enough to hold the path against the sliding friction, below
    the ≈ 40 rad/s where the arm chatters in contact and spoils the torque-based force
    estimate."""
    servo_damping_ratio: float = param(1.0, "", ge=0)
    """Damping ratio ζ of each joint's servo, Kd = 2 ζ ω [-]."""
    servo_integral_rate_per_s: float = param(5.0, "1/s", ge=0)
    """Integral action Ki = rate · Kp [1/s]; 0 disables it."""
    servo_integral_limit_rad: float = param(0.01, "rad·s", ge=0)
    """Anti-windup bound on each joint's integrated position error [rad·s]."""
    force_feedforward_fraction: float = param(1.0, "", ge=0)
    """Fraction of the set contact force fed forward as joint torque J_Pᵀ F* [-] (0 = off).
    The paper's loop makes the force by position alone: the PID's k deflects the servo
    until its stiffness pushes with F*, so every change of setpoint, of configuration
    (the servo's Cartesian stiffness changes along the path) or of friction must be
    integrated out by the slow force loop. With the torque the drives push with F*
    from the start and k only trims the rest (parallel force/position control)."""
    acceleration_filter_time_constant_s: float = param(0.01, "s", ge=0)
    """Time constant of the first-order filter on the v̇_d feed-forward (the rate of
    change of the IK's v_d) [s]."""

    # Friction compensation (the paper's "correcting devices").
    friction_compensation_fraction: float = param(1.0, "", ge=0)
    """Fraction of the drives' nominal friction that is compensated [-]."""
    friction_reference_filter_s: float = param(0.01, "s", ge=0)
    """Time constant of a first-order low-pass on the speed v_d the friction compensation
    is computed from [s]; 0 = v_d itself. Near rest v_d carries the double correction's
    navigation noise and tanh(v_d / v_s) turns it into torque (joint 1: 24.7 N·m of
    Coulomb friction over ±0.05 rad/s), which excites the tool's contact mode."""


GravityFunction = Callable[[np.ndarray, np.ndarray], np.ndarray]
"""(q (6,), R_WV (3, 3)) → generalised forces of weight minus buoyancy on the joints [N·m]."""


class ArmController(LeafSystem):
    """Double correction + differential IK in the vehicle frame + computed-torque joint servo.

    Discrete, period ``config.period_s``; outputs are discrete state (a one-period
    zero-order hold, like a real digital servo), so none of them feeds through.

    Input ports:
      X_WG_desired (abstract RigidTransform)  desired tool pose G in W, from the path
      V_WG_desired (6,)     feed-forward tool spatial velocity in W, [ω; v] [rad/s, m/s]
      k_displacement_m (1,) extra displacement along a = +z of G_desired, positive
                            = further into the surface [m]
      p_WV_measured (3,)    vehicle position in W as navigation reports it [m]
      R_WV_measured (9,)    vehicle attitude, rotation matrix row-major [-]
      p_WV_axial (3,)       optional: the vehicle position the double correction uses
                            along the tool axis a only (e.g. the inertial navigation's),
                            its motion fed forward along a [m]
      R_WV_axial (9,)       optional: its attitude, row-major [-]
      arm_state (12,)       measured [q; v] of puma_joint_1 … 6 [rad, rad/s]
      joint_move (9,)       optional: [active, λ, dλ/dt, q_end (6)] from the trajectory;
                            while active, q_d = q_start + λ (q_end − q_start) with
                            q_start the q_d the move began at (no IK)
      tool_roll_weight (1,) optional: the tool roll's weight in the IK for this phase;
                            < 0 (or unconnected): ``tool_roll_weight`` of the config [-]
      F_setpoint_W (3,)     optional: set force of the tool on the object, W [N]; fed
                            forward as J_Pᵀ F (``force_feedforward_fraction``)
    Output ports:
      motor_torque_command (6,) output-shaft torque command [N·m]
      vdot_commanded (6,)   commanded joint acceleration v̇_cmd [rad/s²]
      q_desired (6,)        the IK's commanded joint positions [rad]
      v_desired (6,)        the IK's commanded joint velocities [rad/s]

    Args:
      config: the stage's parameters.
      X_WV_station: the vehicle's station pose (used when double correction is off).
      viscous_friction_Nms_per_rad, coulomb_friction_Nm: (6,) the drives' friction
        at the output shafts (nominal values to compensate); zeros if None.
      reflected_inertia_kgm2: (6,) rotor inertia reflected to the output shafts
        (G² J_m), added to the private plant's mass-matrix diagonal; zeros if None.
      generalized_gravity: τ_g(q, R_WV), weight minus buoyancy on the joints (Drake's
        sign: what gravity exerts); None = the in-air weight of the private plant in
        ``gravity_W_mps2``.
      gravity_W_mps2: (3,) gravity in W for the default τ_g [m/s²].
      arm_model: the private plant (:func:`uuv_drake.plant.arm_model.make_arm_model`
        if None). Its joint position, velocity and effort limits are the IK's and the
        servo's.
      p_GP_contact_m: (3,) point P of the tool, in G, where the fed-forward set force
        acts [m]; the diagram passes the force estimator's (default: the tip sphere's
        surface on its axis, :func:`uuv_drake.plant.arm_model.tool_contact_point_G`).
    """

    def __init__(
        self,
        config: ArmControllerConfig,
        X_WV_station: RigidTransform | None = None,
        viscous_friction_Nms_per_rad: np.ndarray | None = None,
        coulomb_friction_Nm: np.ndarray | None = None,
        reflected_inertia_kgm2: np.ndarray | None = None,
        coulomb_velocity_scale_radps: float | None = None,
        generalized_gravity: GravityFunction | None = None,
        gravity_W_mps2: np.ndarray | None = None,
        arm_model: ArmModel | None = None,
        p_GP_contact_m: np.ndarray | None = None,
        ik: IkSettings = IK_SETTINGS,
        offset_s: float = 0.0,
    ):
        super().__init__()
        n = NUM_ARM_JOINTS
        self._n = n
        self._config = config
        self._dt = config.period_s
        # The drives' Coulomb smoothing speed (their friction law's v_s), as the diagram
        # passes it; the drives' default otherwise.
        self._coulomb_velocity_scale = float(
            JointDrivesConfig().coulomb_velocity_scale_radps
            if coulomb_velocity_scale_radps is None else coulomb_velocity_scale_radps)
        self._model = arm_model if arm_model is not None else make_arm_model()
        model = self._model
        self._plant = model.plant
        # Scratch contexts of the private plant: each callback sets their state first.
        self._ik_context = self._plant.CreateDefaultContext()
        self._dynamics_context = self._plant.CreateDefaultContext()
        self._no_forces = MultibodyForces(self._plant)
        self._zeros3 = np.zeros(3)
        self._tool_frame = model.tool_frame
        self._world = self._plant.world_frame()

        station = X_WV_station if X_WV_station is not None else RigidTransform()
        self._p_WV_station = station.translation().copy()
        self._R_WV_station = station.rotation().matrix().copy()
        self._double_correction = config.double_correction

        def as_vector(value, default):
            return np.asarray(value if value is not None else default, dtype=float).reshape(n)

        self._b_nominal = as_vector(viscous_friction_Nms_per_rad, np.zeros(n))
        self._fc_nominal = as_vector(coulomb_friction_Nm, np.zeros(n))
        self._reflected_inertia = as_vector(reflected_inertia_kgm2, np.zeros(n))
        self._g_W = (
            np.asarray(gravity_W_mps2, dtype=float)
            if gravity_W_mps2 is not None
            else np.array([0.0, 0.0, -UniformGravityFieldElement.kDefaultStrength])
        )
        self._gravity_fn = generalized_gravity
        self._p_GP = np.asarray(p_GP_contact_m if p_GP_contact_m is not None
                                else tool_contact_point_G(), dtype=float).reshape(3)

        self._ik = ik
        margin = ik.joint_limit_margin_rad
        self._q_lower = model.q_lower + margin
        self._q_upper = model.q_upper - margin
        self._speed_limit = as_vector(model.v_limit, None)
        self._torque_limit = as_vector(model.effort_limit, None)
        omega = as_vector(config.servo_natural_frequency_rad_per_s, None)
        self._kp = omega**2
        self._kd = 2.0 * config.servo_damping_ratio * omega
        self._ki = config.servo_integral_rate_per_s * self._kp
        self._task_gain = np.concatenate([np.full(3, config.task_orientation_gain_per_s),
                                          np.full(3, config.task_position_gain_per_s)])
        tau_filter = config.acceleration_filter_time_constant_s
        self._vdot_filter_alpha = self._dt / (tau_filter + self._dt)
        self._friction_filter_alpha = (
            1.0 if config.friction_reference_filter_s <= 0 else
            1.0 - np.exp(-self._dt / config.friction_reference_filter_s))
        self._pose_filter_alpha = (
            1.0 if config.vehicle_pose_filter_time_constant_s <= 0 else
            1.0 - np.exp(-self._dt / config.vehicle_pose_filter_time_constant_s))

        # Inputs.
        self._X_WG_desired = self.DeclareAbstractInputPort(
            "X_WG_desired", Value(RigidTransform()))
        self._V_WG_desired = self.DeclareVectorInputPort("V_WG_desired", 6)
        self._k_displacement = self.DeclareVectorInputPort("k_displacement_m", 1)
        self._p_WV_measured = self.DeclareVectorInputPort("p_WV_measured", 3)
        self._R_WV_measured = self.DeclareVectorInputPort("R_WV_measured", 9)
        self._p_WV_axial = self.DeclareVectorInputPort("p_WV_axial", 3)
        self._R_WV_axial = self.DeclareVectorInputPort("R_WV_axial", 9)
        self._arm_state = self.DeclareVectorInputPort("arm_state", 2 * n)
        self._F_setpoint = self.DeclareVectorInputPort("F_setpoint_W", 3)
        self._joint_move = self.DeclareVectorInputPort("joint_move", 9)
        self._roll_weight_in = self.DeclareVectorInputPort("tool_roll_weight", 1)

        # Discrete state: the four outputs, then the controller's memory.
        self._tau_index = self.DeclareDiscreteState(n)
        self._vdot_index = self.DeclareDiscreteState(n)
        self._q_d_index = self.DeclareDiscreteState(n)
        self._v_d_index = self.DeclareDiscreteState(n)
        # The vehicle-pose filter of the double correction (arm_ik.filter_vehicle_pose),
        # and a second one for the pose source along a (p/R_WV_axial).
        station_memory = BasicVector(pose_filter_memory(self._p_WV_station, self._R_WV_station))
        self._vehicle_index = self.DeclareDiscreteState(station_memory)
        self._vehicle_axial_index = (self.DeclareDiscreteState(station_memory)
                                     if config.double_correction else None)
        self._vdot_ff_index = self.DeclareDiscreteState(n)  # the filtered v̇_d
        self._integral_index = self.DeclareDiscreteState(n)  # ∫(q_d − q)
        self._v_friction_index = self.DeclareDiscreteState(n)  # the friction's filtered v_d
        self._move_index = self.DeclareDiscreteState(1 + n)  # _MOVING, _MOVE_Q_START

        self.DeclareStateOutputPort("motor_torque_command", self._tau_index)
        self.DeclareStateOutputPort("vdot_commanded", self._vdot_index)
        self.DeclareStateOutputPort("q_desired", self._q_d_index)
        self.DeclareStateOutputPort("v_desired", self._v_d_index)

        self.DeclareInitializationDiscreteUpdateEvent(update=self._initialize)
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=self._dt, offset_sec=offset_s, update=self._update
        )

    @property
    def arm_model(self) -> ArmModel:
        """The private arm plant (world = V)."""
        return self._model

    def target_in_vehicle_frame(self, context: Context) -> tuple[np.ndarray, np.ndarray]:
        """(p*_VG (3,), R*_VG (3, 3)): the path's pose + k·a, double-corrected (see module)."""
        p_VG_star, R_VG_star, _ = self._target(context)
        return p_VG_star, R_VG_star

    def _axial_connected(self, context: Context) -> bool:
        """The correction along a has a pose source of its own (p/R_WV_axial)."""
        return self._double_correction and self._p_WV_axial.HasValue(context)

    def _step_pose_filter(self, context: Context, previous, index, p_port, R_port):
        """One step of the vehicle-pose filter in state group ``index`` on the pose of the
        (p, R) input ports: (p_WV, R_WV) of its last stage and its new memory."""
        return filter_vehicle_pose(previous.get_vector(index).get_value(),
                                   p_port.Eval(context), R_port.Eval(context).reshape(3, 3),
                                   self._pose_filter_alpha)

    def _target(self, context: Context, vehicle_pose=None) -> tuple[np.ndarray, np.ndarray,
                                                                    np.ndarray]:
        """P*_C = Rᵀ(P* − r), X*_C = Rᵀ X*_O with P* = p*_WG + k a; also returns R_VW.

        vehicle_pose: (p_WV, R_WV) to use (the filtered measurement); None = the raw
        measurement on the input ports."""
        X_WG = self._X_WG_desired.Eval(context)
        R_WG = X_WG.rotation().matrix()
        p_WG = X_WG.translation() + self._k_displacement.Eval(context)[0] * R_WG[:, 2]
        if self._double_correction and vehicle_pose is not None:
            p_WV, R_VW = vehicle_pose[0], vehicle_pose[1].T
        elif self._double_correction:
            p_WV = self._p_WV_measured.Eval(context)
            R_VW = self._R_WV_measured.Eval(context).reshape(3, 3).T
        else:
            p_WV, R_VW = self._p_WV_station, self._R_WV_station.T
        return R_VW @ (p_WG - p_WV), R_VW @ R_WG, R_VW

    def _initialize(self, context: Context, discrete_state: DiscreteValues) -> None:
        """Start the IK from the measured configuration, at rest, then run one update."""
        n = self._n
        q = self._arm_state.Eval(context)[:n]
        q_d = np.minimum(np.maximum(q, self._q_lower), self._q_upper)
        discrete_state.set_value(self._vehicle_index, pose_filter_memory(
            self._p_WV_measured.Eval(context), self._R_WV_measured.Eval(context)))
        if self._vehicle_axial_index is not None:
            axial = self._axial_connected(context)
            p_port = self._p_WV_axial if axial else self._p_WV_measured
            R_port = self._R_WV_axial if axial else self._R_WV_measured
            discrete_state.set_value(self._vehicle_axial_index, pose_filter_memory(
                p_port.Eval(context), R_port.Eval(context)))
        discrete_state.set_value(self._q_d_index, q_d)
        discrete_state.set_value(self._v_d_index, np.zeros(n))
        for index in (self._vdot_ff_index, self._integral_index, self._v_friction_index):
            discrete_state.set_value(index, np.zeros(n))
        self._compute(context, discrete_state, discrete_state)

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        self._compute(context, context.get_discrete_state(), discrete_state)

    def _compute(self, context: Context, previous, discrete_state: DiscreteValues) -> None:
        """One controller period: target, IK step, servo; writes every state group.

        ``previous`` is the state the period starts from: the context's, or (at
        initialisation) ``discrete_state`` itself, each group read before it is written."""
        n = self._n

        # Target in V (double correction, filtered vehicle pose) and the measured state.
        p_WV, R_WV, filter_memory = self._step_pose_filter(
            context, previous, self._vehicle_index, self._p_WV_measured, self._R_WV_measured)
        old = previous.get_vector(self._vehicle_index).get_value()
        discrete_state.set_value(self._vehicle_index, filter_memory)
        p_VG_star, R_VG_star, R_VW = self._target(context, (p_WV, R_WV))
        axial_motion = None
        if self._axial_connected(context):
            # Along a, the target from the axial pose source (a separate estimate such as
            # the inertial navigation's), its motion fed forward along a.
            old_axial = previous.get_vector(self._vehicle_axial_index).get_value()
            p_s, R_s, axial_memory = self._step_pose_filter(
                context, previous, self._vehicle_axial_index, self._p_WV_axial,
                self._R_WV_axial)
            discrete_state.set_value(self._vehicle_axial_index, axial_memory)
            axial_motion = (p_s, R_s, old_axial)
            p_WG = R_VW.T @ p_VG_star + p_WV  # the world target (k included) once more
            p_slow = R_s.T @ (p_WG - p_s)
            a_V = R_VG_star[:, 2]
            p_VG_star = p_VG_star + float((p_slow - p_VG_star) @ a_V) * a_V
        x = self._arm_state.Eval(context)
        q_d = previous.get_vector(self._q_d_index).get_value().copy()
        v_d_previous = previous.get_vector(self._v_d_index).get_value()

        move = self._joint_move.Eval(context) if self._joint_move.HasValue(context) else None
        if move is not None and move[_MOVE_ACTIVE] > 0.5:
            # Joint-space transit: no IK; from where the move found q_d to q_end.
            move_state = previous.get_vector(self._move_index).get_value()
            q_start = move_state[_MOVE_Q_START] if move_state[_MOVING] > 0.5 else q_d
            discrete_state.set_value(self._move_index, np.concatenate([[1.0], q_start]))
            q_end = move[_MOVE_Q_END]
            v_d = move[_MOVE_RATE] * (q_end - q_start)
            q_d = q_start + move[_MOVE_FRACTION] * (q_end - q_start)
        else:
            if move is not None and previous.get_vector(self._move_index).GetAtIndex(
                    _MOVING) > 0.5:
                discrete_state.set_value(self._move_index, np.zeros(n + 1))  # move ended
            v_d, q_d = self._ik_step(context, q_d, p_WV, R_WV, old, p_VG_star, R_VG_star, R_VW,
                                     axial_motion)
        self._servo(context, previous, discrete_state, x, q_d, v_d, v_d_previous, R_VW)

    def _ik_step(self, context, q_d, p_WV, R_WV, old, p_VG_star, R_VG_star, R_VW,
                 axial_motion=None):
        """Differential IK at the commanded configuration q_d; returns (v_d, q_d + dt v_d).

        old: the vehicle-pose filter's memory before this step (the vehicle's motion is
        fed forward); axial_motion: (p_WV, R_WV, previous filter memory) of the axial
        pose source, whose motion is fed forward along a instead (None: none)."""
        dt, config, plant = self._dt, self._config, self._plant
        V_WG = self._V_WG_desired.Eval(context)
        plant.SetPositions(self._ik_context, q_d)
        X_VG = self._tool_frame.CalcPoseInWorld(self._ik_context)
        J = plant.CalcJacobianSpatialVelocity(
            self._ik_context, JacobianWrtVariable.kV, self._tool_frame, self._zeros3,
            self._world, self._world,
        )
        V_VG = np.empty(6)
        V_VG[:3] = rotation_error(R_VG_star, X_VG.rotation().matrix())
        V_VG[3:] = p_VG_star - X_VG.translation()
        V_VG *= self._task_gain
        V_VG += (R_VW @ V_WG.reshape(2, 3).T).T.reshape(6)
        if self._double_correction:
            # Feed forward the vehicle's own motion (from the filtered pose): a still
            # world target moves in V by −ω×p − v.
            p_old, R_old = filtered_vehicle_pose(old)
            v_WV = (p_WV - p_old) / dt
            w_V = R_VW @ rotation_error(R_WV, R_old) / dt
            V_VG[:3] -= w_V
            v_correction = R_VW @ v_WV + cross3(w_V, p_VG_star)
            if axial_motion is not None:
                a_V = R_VG_star[:, 2]
                v_correction -= float(v_correction @ a_V) * a_V
                p_a, R_a, old_a = axial_motion
                p_a_old, R_a_old = filtered_vehicle_pose(old_a)
                v_a = (p_a - p_a_old) / dt
                w_a = R_VW @ rotation_error(R_a, R_a_old) / dt
                v_correction += float((R_VW @ v_a + cross3(w_a, p_VG_star)) @ a_V) * a_V
            V_VG[3:] -= v_correction
        # The singularity measure is the full pose Jacobian's (before the roll weighting).
        ik = self._ik
        damping = adaptive_damping(J, ik.damping, ik.singular_value_threshold, ik.max_damping)
        roll_weight = config.tool_roll_weight
        if self._roll_weight_in.HasValue(context):
            commanded = float(self._roll_weight_in.Eval(context)[0])
            if commanded >= 0.0:
                roll_weight = commanded
        if roll_weight < 1.0:
            J, V_VG = weight_tool_roll(J, V_VG, R_VG_star[:, 2], roll_weight)
        v_d = damped_least_squares_with_limits(
            J, V_VG, damping,
            (self._q_lower - q_d) / dt, (self._q_upper - q_d) / dt,
            self._speed_limit, ik.max_locking_passes,
        )
        return v_d, q_d + dt * v_d

    def _servo(self, context, previous, discrete_state, x, q_d, v_d, v_d_previous, R_VW):
        """Computed-torque servo toward (q_d, v_d); writes the outputs and the servo's memory."""
        n, dt, config, plant = self._n, self._dt, self._config, self._plant
        q, v = x[:n], x[n:]
        vdot_ff = previous.get_vector(self._vdot_ff_index).get_value().copy()
        integral = previous.get_vector(self._integral_index).get_value().copy()
        v_friction = previous.get_vector(self._v_friction_index).get_value().copy()
        # Joint servo: commanded acceleration, then computed torque.
        vdot_ff += self._vdot_filter_alpha * ((v_d - v_d_previous) / dt - vdot_ff)
        e = q_d - q
        edot = v_d - v
        vdot_cmd = vdot_ff + (self._kp * e + self._ki * integral) + self._kd * edot

        plant.SetPositionsAndVelocities(self._dynamics_context, x)
        tau = plant.CalcInverseDynamics(self._dynamics_context, vdot_cmd, self._no_forces)
        tau += self._reflected_inertia * vdot_cmd
        if self._gravity_fn is not None:
            tau -= self._gravity_fn(q, R_VW.T)
        else:
            tau -= self._model.gravity_generalized_forces(self._dynamics_context, R_VW @ self._g_W)
        # The set force (zero: none set, free motion).
        F_W = (self._F_setpoint.Eval(context) if self._F_setpoint.HasValue(context)
               else self._zeros3)
        if config.force_feedforward_fraction != 0.0 and F_W.any():
            J_P = plant.CalcJacobianTranslationalVelocity(
                self._dynamics_context, JacobianWrtVariable.kV, self._tool_frame,
                self._p_GP, self._world, self._world)
            tau += config.force_feedforward_fraction * (J_P.T @ (R_VW @ F_W))
        if self._friction_filter_alpha < 1.0:
            v_friction += self._friction_filter_alpha * (v_d - v_friction)
        else:
            v_friction[:] = v_d
        tau += config.friction_compensation_fraction * drive_friction_torque(
            v_friction, self._b_nominal, self._fc_nominal,
            self._coulomb_velocity_scale)
        tau_clipped = np.minimum(np.maximum(tau, -self._torque_limit), self._torque_limit)

        # Integrate the position error only where the torque is not saturated (anti-windup).
        limit = config.servo_integral_limit_rad
        integral[:] = np.where(
            tau_clipped == tau, np.minimum(np.maximum(integral + dt * e, -limit), limit), integral
        )

        discrete_state.set_value(self._tau_index, tau_clipped)
        discrete_state.set_value(self._vdot_index, vdot_cmd)
        discrete_state.set_value(self._q_d_index, q_d)
        discrete_state.set_value(self._v_d_index, v_d)
        discrete_state.set_value(self._vdot_ff_index, vdot_ff)
        discrete_state.set_value(self._integral_index, integral)
        discrete_state.set_value(self._v_friction_index, v_friction)
