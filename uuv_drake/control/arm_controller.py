"""Arm controller: double correction, differential IK in the vehicle frame, joint servo.

The seed's position loop of the arm (Konoplin et al.), at 1 kHz:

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
   friction (the seed's "adaptive correcting devices": nominal values from the
   drive configuration, smoothed near zero speed, optionally adapted on line),
   then clipped to the torque limits (with integrator anti-windup).

Pure numerical pieces (:func:`rotation_error`, :func:`damped_least_squares_with_limits`)
live apart from the LeafSystem and are tested on their own; the friction compensation
is the drives' own law, :func:`uuv_drake.plant.drives.drive_friction_torque`.
"""

# ruff: noqa: RUF009 (param() and section() of uuv_drake.schema return dataclasses.field();
# pyproject's flake8-bugbear.extend-immutable-calls should name them, then this goes)

import dataclasses
from collections.abc import Callable
from pathlib import Path

import numpy as np
from pydrake.common.value import Value
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable, MultibodyForces, UniformGravityFieldElement
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem
from scipy.linalg.lapack import dposv

from uuv_drake.geometry import cross3, so3_exp, so3_log
from uuv_drake.plant.drives import drive_friction_torque
from uuv_drake.plant.scene import ARM_JOINTS, resolve_tool_model
from uuv_drake.resources import MODELS_DIR
from uuv_drake.schema import param

__all__ = [
    "ArmController",
    "ArmControllerConfig",
    "ArmModel",
    "adaptive_damping",
    "damped_least_squares_with_limits",
    "make_arm_model",
    "rotation_error",
    "soften_along_axis",
    "weight_tool_roll",
]

NUM_ARM_JOINTS = len(ARM_JOINTS)


def _make_parser(plant: MultibodyPlant) -> Parser:
    """A Parser that resolves ``package://uuv_drake/...`` (as ``plant.scene.make_parser``)."""
    parser = Parser(plant)
    parser.package_map().AddPackageXml(str(MODELS_DIR / "package.xml"))
    return parser


@dataclasses.dataclass
class ArmControllerConfig:
    """Parameters of the arm controller (double correction, IK, joint servo)."""

    enabled: bool = param(True)
    period_s: float = param(1e-3, "s", gt=0)
    """Update period of the controller [s] (1 kHz)."""
    double_correction: bool = param(True)
    """Express the world target in V with the *measured* vehicle pose (the seed's
    double correction); false: with the station pose (tool fixed relative to V)."""
    vehicle_pose_filter_time_constant_s: float = param(0.15, "s", ge=0)
    """Time constant of each of the two cascaded first-order filters on the navigation's
    vehicle pose before the double correction [s]. Navigation arrives in noisy 10 Hz
    steps; fed raw (or through one first-order stage, whose output *rate* still jumps)
    into a 200/s IK gain, each step is a torque-saturating jolt of the arm. Two stages
    make the corrected target's velocity continuous. 0 = no filter."""
    double_correction_axial_filter_s: float = param(0.0, "s", ge=0)
    """Along the tool axis a, the double correction takes the vehicle pose through two
    further first-order stages of this time constant [s]. Along a the force loop holds
    the tool on the surface; what the correction adds there above its bandwidth is the
    navigation's noise and a 100 ms-old copy of the vehicle's motion, both of which the
    force loop then has to reject (measured: with the correction off the force error is
    lower, the path deviation twice as large). 0 = along a as across it."""

    # Inverse kinematics.
    task_position_gain_per_s: float = param(60.0, "1/s", ge=0)
    """P gain on the tool position error inside the differential IK [1/s]."""
    task_orientation_gain_per_s: float = param(60.0, "1/s", ge=0)
    """P gain on the tool orientation error inside the differential IK [1/s]."""
    tool_roll_weight: float = param(0.05, "", ge=0)
    """Weight of the tool's roll about its own axis in the IK (1 = full 6-DOF pose;
    small = the roll is nearly free, as it may be for a sphere-tipped tool) [-]."""
    ik_damping: float = param(1e-3, "", ge=0)
    """Damping λ of the damped least squares, in the Jacobian's units (m, rad)."""
    ik_singular_value_threshold: float = param(0.08, "", ge=0)
    """Below this smallest singular value of the tool Jacobian the damping grows [-].
    Along the barrel's top line the hanging Puma's forearm sweeps through the tool
    axis (q5 = 0, σ_min ≈ 0.01 against ≈ 0.2 elsewhere); with λ = 1e-3 the IK whipped
    q4 by 1.5 rad and q6 into its limit in 0.5 s there, and the jolt lost the contact
    (a 0 → 125 N spike at 90 N)."""
    ik_max_damping: float = param(0.05, "", ge=0)
    """Damping added at σ_min = 0: λ² = λ₀² + (1 − (σ_min/threshold)²) λ_max² below the
    threshold [-]. The tool axis then lags by a fraction of a degree in the one
    direction the wrist cannot turn instantaneously, instead of the wrist whipping."""
    joint_limit_margin_rad: float = param(0.02, "rad", ge=0)
    """Commanded joint positions stay this far inside the model's joint limits [rad]."""
    joint_speed_limit_rad_per_s: list[float] = param([], "rad/s", length=(0, NUM_ARM_JOINTS),
                                                     gt=0)
    """Commanded joint speed limits (6,) [rad/s]; empty = the model's velocity limits."""
    ik_max_locking_passes: int = param(NUM_ARM_JOINTS, "", ge=0)
    """How many times the IK may lock joints at a position limit and re-solve."""

    # Joint servo (computed torque; gains in acceleration units, independent of inertia).
    servo_natural_frequency_rad_per_s: list[float] = param([30.0] * NUM_ARM_JOINTS, "rad/s",
                                                           length=NUM_ARM_JOINTS, ge=0)
    """Closed-loop natural frequency ω of each joint's servo, Kp = ω² [rad/s]. Pressing
    on a stiff surface (a compliant tip of ≈ 6·10⁴ N/m) adds the contact stiffness to
    the servo loop: at 60 rad/s the arm chattered in contact (±10 rad/s² at the
    joints), which ruined the torque-based force estimate; 30 rad/s does not."""
    servo_damping_ratio: float = param(1.0, "", ge=0)
    """Damping ratio ζ of each joint's servo, Kd = 2 ζ ω [-]."""
    servo_axial_fraction: float = param(1.0, "", ge=0, le=1)
    """Fraction of the joint servo's stiffness that acts along the tool axis a (hybrid
    position/force control): the servo's proportional + integral acceleration is split
    in task space, its component along a (the tool's translation along a, at the tip)
    scaled by this, the other five directions untouched, while a force is set (free
    motion keeps the full servo). The damping term is not scaled: it damps the tool's
    mass on the contact's stiffness (≈ 25 Hz; softened with the rest, that mode rang
    at ±2 N). Below 1 the arm is softer along a only, so the vehicle's motion along a
    presses the surface with less force while the force loop (its gains scaled to
    match) and the set-force feed-forward hold it there [-]."""
    servo_integral_rate_per_s: float = param(5.0, "1/s", ge=0)
    """Integral action Ki = rate · Kp [1/s]; 0 disables it."""
    servo_integral_limit_rad: float = param(0.01, "rad·s", ge=0)
    """Anti-windup bound on each joint's integrated position error [rad·s]."""
    force_feedforward_fraction: float = param(1.0, "", ge=0)
    """Fraction of the set contact force fed forward as joint torque J_Pᵀ F* [-] (0 = off).
    The seed's loop makes the force by position alone: the PID's k deflects the servo
    until its stiffness pushes with F*, so every change of setpoint, of configuration
    (the servo's Cartesian stiffness changes along the path) or of friction must be
    integrated out by the slow force loop. With the torque the drives push with F*
    from the start and k only trims the rest (parallel force/position control)."""
    acceleration_feedforward: bool = param(True)
    """Feed forward v̇_d, the filtered rate of change of the IK's v_d."""
    acceleration_filter_time_constant_s: float = param(0.01, "s", ge=0)
    """Time constant of the first-order filter on the v̇_d feed-forward [s]."""
    acceleration_feedforward_axial: bool = param(True)
    """False: while a force is set, the v̇_d feed-forward's tool translation along a is
    removed (the other five task directions keep it). Along a, v_d carries the force
    loop's own corrections k̇ a, and their derivative fed forward closes a second,
    derivative force loop through the servo, one ingredient of the 22-26 Hz ring of the
    tool on the contact (observer 50 rad/s, ki 3e-3 on barrel_cleaning: the whole
    feed-forward off, 24 % -> 0.8 % RMS on the longitudinal 90 N segment). The path's
    own acceleration along a (v² κ on a dent) is a few mm/s². Measured, not adopted:
    with ki 4e-3 the ring comes back on that segment (16 %) with this off."""
    torque_limit_Nm: list[float] = param([], "N·m", length=(0, NUM_ARM_JOINTS), gt=0)
    """Output-shaft torque limits (6,) [N·m]; empty = the model's effort limits."""

    # Friction compensation (the seed's "adaptive correcting devices").
    friction_compensation_fraction: float = param(1.0, "", ge=0)
    """Fraction of the drives' nominal friction that is compensated [-]."""
    friction_smoothing_speed_rad_per_s: float = param(0.05, "rad/s", gt=0)
    """Coulomb term uses tanh(v / this): smooth through zero speed [rad/s] (set it to
    the drives' ``coulomb_velocity_scale_radps``)."""
    friction_reference_filter_s: float = param(0.0, "s", ge=0)
    """Time constant of a first-order low-pass on the speed v_d the friction compensation
    is computed from [s]; 0 = v_d itself. Near rest v_d carries the double correction's
    navigation noise and tanh(v_d / v_s) turns it into torque (joint 1: 24.7 N·m of
    Coulomb friction over ±0.05 rad/s)."""
    friction_adaptation_gain: float = param(0.0, "N·m/(rad·s) per rad/s", ge=0)
    """Adaptation rate of the friction estimates [N·m/(rad·s) per (rad/s)]; 0 = fixed."""
    friction_adaptation_error_weight_per_s: float = param(20.0, "1/s", ge=0)
    """λ of the adaptation's sliding variable s = (v_d − v) + λ (q_d − q) [1/s]."""
    friction_adaptation_max_factor: float = param(2.0, "", ge=0)
    """Adapted friction stays within [0, factor × nominal] (or factor × 1 N·m if nominal is 0)."""


# ----------------------------------------------------------------------------
# Pure numerical functions.
# ----------------------------------------------------------------------------


def rotation_error(R_target: np.ndarray, R_current: np.ndarray) -> np.ndarray:
    """Rotation vector θ·u of R_target R_currentᵀ (the rotation still to go), (3,) [rad].

    Both matrices are expressed in the same frame; so is the result. Exact for
    angles below π (the log map, :func:`uuv_drake.geometry.so3_log`).
    """
    return so3_log(R_target @ R_current.T)


def damped_least_squares_with_limits(
    J: np.ndarray,
    V: np.ndarray,
    damping: float,
    v_lower: np.ndarray,
    v_upper: np.ndarray,
    speed_limit: np.ndarray,
    max_locking_passes: int,
) -> np.ndarray:
    """Joint velocities v with J v ≈ V, damped least squares, within the given bounds.

    Args:
      J: (6, n) task Jacobian.
      V: (6,) desired task velocity.
      damping: λ of v = Jᵀ (J Jᵀ + λ² I)⁻¹ V.
      v_lower, v_upper: (n,) bounds from the joint position limits (the speed
        that reaches a limit in one step); a joint whose solution leaves them is
        locked at the bound and the others are re-solved for the remaining
        task velocity (up to ``max_locking_passes`` times).
      speed_limit: (n,) |v| limits; the whole vector is scaled down uniformly
        if one is exceeded, so the tool keeps its direction of motion.
    """
    damping_sq = damping * damping
    lower = np.maximum(v_lower, -speed_limit)
    upper = np.minimum(v_upper, speed_limit)

    def solve(J_free: np.ndarray, rhs: np.ndarray) -> np.ndarray:
        A = J_free @ J_free.T
        A.flat[:: A.shape[0] + 1] += damping_sq
        # J Jᵀ + λ² I is symmetric positive definite: Cholesky (LAPACK posv).
        _, x, info = dposv(A, rhs)
        if info != 0:
            x = np.linalg.lstsq(A, rhs, rcond=None)[0]
        return J_free.T @ x

    v = solve(J, V)
    below, above = v < v_lower, v > v_upper
    if below.any() or above.any():
        # Lock the joints that would cross a position limit at it; re-solve the rest.
        free = np.ones(J.shape[1], dtype=bool)
        v_locked = np.zeros(J.shape[1])
        for _ in range(max_locking_passes):
            v_locked = np.where(below, v_lower, np.where(above, v_upper, v_locked))
            free &= ~(below | above)
            v = solve(J * free, V - J @ v_locked) + v_locked
            below, above = free & (v < v_lower), free & (v > v_upper)
            if not (below.any() or above.any()):
                break
    ratio = np.max(np.abs(v) / speed_limit)
    if ratio > 1.0:
        v = v / ratio
    return np.minimum(np.maximum(v, lower), upper)


def soften_along_axis(J: np.ndarray, qdd: np.ndarray, a: np.ndarray, fraction: float,
                      damping: float = 1e-2) -> np.ndarray:
    """Joint accelerations qdd (n,) whose tool translation along the unit axis a is
    ``fraction`` of what qdd gives, the other five task directions unchanged.

    J (6, n) is the tool's spatial Jacobian [ω; v] (the tool point's translational
    rows last); the correction is −(1 − fraction)(aᵀ J_v qdd) J⁺ [0; a], with J⁺ the
    damped pseudo-inverse Jᵀ (J Jᵀ + λ² I)⁻¹ (bounded near a singularity)."""
    u = np.zeros(6)
    u[3:] = a
    direction = J.T @ np.linalg.solve(J @ J.T + damping**2 * np.eye(6), u)
    return qdd - (1.0 - fraction) * float(a @ (J[3:] @ qdd)) * direction


def adaptive_damping(J: np.ndarray, damping: float, threshold: float, maximum: float) -> float:
    """Damping λ for J: ``damping``, raised near a singularity (σ_min < threshold) as
    λ² = damping² + (1 − (σ_min/threshold)²) maximum²."""
    if maximum <= 0.0 or threshold <= 0.0:
        return damping
    sigma_min = float(np.linalg.svd(J, compute_uv=False)[-1])
    if sigma_min >= threshold:
        return damping
    return float(np.sqrt(damping**2 + (1.0 - (sigma_min / threshold) ** 2) * maximum**2))


def weight_tool_roll(J: np.ndarray, V: np.ndarray, a: np.ndarray, weight: float
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Scale the rotation about the tool axis a in the IK's rows by ``weight``.

    J (6, n) and V (6,) are in [ω; v] order in one frame with a; returns new arrays.
    A sphere-tipped tool does not care about its roll about its own axis: weighting
    that task row down frees a DOF near the wrist singularity (a hanging Puma
    pressing straight down sits next to q5 = 0)."""
    J = J.copy()
    V = V.copy()
    J[:3] -= (1.0 - weight) * np.outer(a, a @ J[:3])
    V[:3] -= (1.0 - weight) * a * (a @ V[:3])
    return J, V


# ----------------------------------------------------------------------------
# The private arm model (arm + tool on a plant whose world frame is V).
# ----------------------------------------------------------------------------


@dataclasses.dataclass
class ArmModel:
    """A private, arm-only MultibodyPlant whose world frame is the vehicle frame V.

    Gravity is off in this plant: the weight enters the controller through
    :meth:`gravity_generalized_forces`, with the direction of gravity in V
    taken from the measured vehicle attitude.
    """

    plant: MultibodyPlant
    tool_frame: object
    """Frame G (``tool::tool_tip``) of the private plant."""
    q_lower: np.ndarray
    q_upper: np.ndarray
    v_limit: np.ndarray
    effort_limit: np.ndarray
    moving_mass_kg: float
    """Mass of the arm's and tool's bodies (the fixed base included: its Jacobian is 0)."""
    model_instances: list

    def gravity_generalized_forces(
        self, context: Context, g_V: np.ndarray
    ) -> np.ndarray:
        """Generalised forces that gravity g_V (expressed in V) exerts on the joints [N·m].

        Drake's sign (as ``CalcGravityGeneralizedForces``): a drive needs −τ_g to
        hold still. Uses τ_g = m J_Vcmᵀ g_V (one centre-of-mass Jacobian call).
        """
        world = self.plant.world_frame()
        J_cm = self.plant.CalcJacobianCenterOfMassTranslationalVelocity(
            context, self.model_instances, JacobianWrtVariable.kV, world, world
        )
        return self.moving_mass_kg * (J_cm.T @ g_V)


def make_arm_model(tool: bool = True, tool_model: str | Path = "tool.sdf") -> ArmModel:
    """Build the private plant: puma560 (+ tool) welded to its world at X_V,arm_mount.

    tool_model: the tool's SDF, a file in ``models/`` or a path (``ArmConfig.tool_model``)."""
    mount_plant = MultibodyPlant(0.0)
    (vehicle,) = _make_parser(mount_plant).AddModels(str(MODELS_DIR / "uuv.sdf"))
    mount_plant.Finalize()
    X_V_mount = mount_plant.GetFrameByName("arm_mount", vehicle).GetFixedPoseInBodyFrame()

    plant = MultibodyPlant(0.0)
    parser = _make_parser(plant)
    (arm,) = parser.AddModels(str(MODELS_DIR / "puma560.sdf"))
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("puma_base", arm), X_V_mount)
    instances = [arm]
    if tool:
        (tool_instance,) = parser.AddModels(str(resolve_tool_model(tool_model)))
        plant.WeldFrames(
            plant.GetFrameByName("puma_flange", arm),
            plant.GetFrameByName("tool_body", tool_instance),
        )
        tool_frame = plant.GetFrameByName("tool_tip", tool_instance)
        instances.append(tool_instance)
    else:
        tool_frame = plant.GetFrameByName("puma_flange", arm)
    plant.mutable_gravity_field().set_gravity_vector(np.zeros(3))
    plant.Finalize()
    for i, name in enumerate(ARM_JOINTS):
        joint = plant.GetJointByName(name, arm)
        if joint.position_start() != i or joint.velocity_start() != i:
            raise RuntimeError(f"{name} is not at index {i} of the private arm plant")
    effort = np.zeros(NUM_ARM_JOINTS)
    for index in plant.GetJointActuatorIndices(arm):
        actuator = plant.get_joint_actuator(index)
        effort[actuator.joint().velocity_start()] = actuator.effort_limit()
    context = plant.CreateDefaultContext()
    mass = plant.CalcTotalMass(context, instances)
    return ArmModel(
        plant=plant,
        tool_frame=tool_frame,
        q_lower=plant.GetPositionLowerLimits(),
        q_upper=plant.GetPositionUpperLimits(),
        v_limit=plant.GetVelocityUpperLimits(),
        effort_limit=effort,
        moving_mass_kg=mass,
        model_instances=instances,
    )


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
      arm_state (12,)       measured [q; v] of puma_joint_1 … 6 [rad, rad/s]
      joint_move (9,)       optional: [active, λ, dλ/dt, q_end (6)] from the trajectory;
                            while active, q_d = q_start + λ (q_end − q_start) with
                            q_start the q_d the move began at (no IK)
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
      arm_model: the private plant (built from the model files if None).
      p_GP_contact_m: (3,) point P of the tool, in G, where the fed-forward set force
        acts [m]; the diagram passes the force estimator's ``p_GP_contact_m`` (default:
        the tip sphere's surface on its axis, models/tool*.sdf).
    """

    def __init__(
        self,
        config: ArmControllerConfig,
        X_WV_station: RigidTransform | None = None,
        viscous_friction_Nms_per_rad: np.ndarray | None = None,
        coulomb_friction_Nm: np.ndarray | None = None,
        reflected_inertia_kgm2: np.ndarray | None = None,
        generalized_gravity: GravityFunction | None = None,
        gravity_W_mps2: np.ndarray | None = None,
        arm_model: ArmModel | None = None,
        p_GP_contact_m: np.ndarray | None = None,
    ):
        super().__init__()
        n = NUM_ARM_JOINTS
        self._config = config
        self._dt = config.period_s
        self._model = arm_model if arm_model is not None else make_arm_model()
        model = self._model
        self._plant = model.plant
        self._ik_context = self._plant.CreateDefaultContext()
        self._dynamics_context = self._plant.CreateDefaultContext()
        self._no_forces = MultibodyForces(self._plant)
        self._zeros3 = np.zeros(3)
        self._V_buffer = np.zeros(6)
        self._tool_frame = model.tool_frame
        world = self._plant.world_frame()
        self._world = world

        station = X_WV_station if X_WV_station is not None else RigidTransform()
        self._p_WV_station = station.translation().copy()
        self._R_WV_station = station.rotation().matrix().copy()
        self._double_correction = config.double_correction

        def as_vector(value, default):
            return np.asarray(value if value is not None else default, dtype=float).reshape(n)

        self._b_nominal = as_vector(viscous_friction_Nms_per_rad, np.zeros(n))
        self._fc_nominal = as_vector(coulomb_friction_Nm, np.zeros(n))
        self._reflected_inertia = as_vector(reflected_inertia_kgm2, np.zeros(n))
        g_W = (
            np.asarray(gravity_W_mps2, dtype=float)
            if gravity_W_mps2 is not None
            else np.array([0.0, 0.0, -UniformGravityFieldElement.kDefaultStrength])
        )
        self._g_W = g_W
        self._gravity_fn = generalized_gravity

        margin = config.joint_limit_margin_rad
        self._q_lower = model.q_lower + margin
        self._q_upper = model.q_upper - margin
        self._speed_limit = as_vector(config.joint_speed_limit_rad_per_s or None, model.v_limit)
        self._torque_limit = as_vector(config.torque_limit_Nm or None, model.effort_limit)
        omega = as_vector(config.servo_natural_frequency_rad_per_s, None)
        self._kp = omega**2
        self._kd = 2.0 * config.servo_damping_ratio * omega
        self._ki = config.servo_integral_rate_per_s * self._kp
        self._task_gain = np.concatenate(
            [
                np.full(3, config.task_orientation_gain_per_s),
                np.full(3, config.task_position_gain_per_s),
            ]
        )
        tau_filter = config.acceleration_filter_time_constant_s
        self._vdot_filter_alpha = self._dt / (tau_filter + self._dt)
        self._friction_filter_alpha = (
            1.0 if config.friction_reference_filter_s <= 0 else
            1.0 - np.exp(-self._dt / config.friction_reference_filter_s))
        fc_cap = config.friction_adaptation_max_factor * np.where(
            self._fc_nominal > 0.0, self._fc_nominal, 1.0
        )
        b_cap = config.friction_adaptation_max_factor * np.where(
            self._b_nominal > 0.0, self._b_nominal, 1.0
        )
        self._friction_cap = np.concatenate([fc_cap, b_cap])

        # Inputs.
        self._X_WG_desired = self.DeclareAbstractInputPort(
            "X_WG_desired", Value(RigidTransform())
        )
        self._V_WG_desired = self.DeclareVectorInputPort("V_WG_desired", 6)
        self._k_displacement = self.DeclareVectorInputPort("k_displacement_m", 1)
        self._p_WV_measured = self.DeclareVectorInputPort("p_WV_measured", 3)
        self._R_WV_measured = self.DeclareVectorInputPort("R_WV_measured", 9)
        self._p_WV_axial = self.DeclareVectorInputPort("p_WV_axial", 3)
        self._R_WV_axial = self.DeclareVectorInputPort("R_WV_axial", 9)
        self._arm_state = self.DeclareVectorInputPort("arm_state", 2 * n)
        self._F_setpoint = self.DeclareVectorInputPort("F_setpoint_W", 3)
        self._joint_move = self.DeclareVectorInputPort("joint_move", 9)
        self._p_GP = np.asarray(p_GP_contact_m if p_GP_contact_m is not None
                                else [0.0, 0.0, 0.025], dtype=float).reshape(3)

        # Discrete state: four output groups and the controller's memory.
        self._pose_filter_alpha = (
            1.0 if config.vehicle_pose_filter_time_constant_s <= 0 else
            1.0 - np.exp(-self._dt / config.vehicle_pose_filter_time_constant_s))
        # Two filter stages, each [p_WV (3), R_WV row-major (9)], for the double correction.
        station = np.concatenate([self._p_WV_station, self._R_WV_station.reshape(9)])
        self._vehicle_index = self.DeclareDiscreteState(BasicVector(np.tile(station, 2)))
        self._tau_index = self.DeclareDiscreteState(n)
        self._vdot_index = self.DeclareDiscreteState(n)
        self._q_d_index = self.DeclareDiscreteState(n)
        self._v_d_index = self.DeclareDiscreteState(n)
        # memory = [filtered v̇_d (6), ∫(q_d − q) (6), F_c estimate (6), b estimate (6),
        #           v_d filtered for the friction compensation (6)]
        self._memory_index = self.DeclareDiscreteState(
            BasicVector(np.concatenate([np.zeros(2 * n), self._fc_nominal, self._b_nominal,
                                        np.zeros(n)]))
        )
        # [joint move active (0/1), q_start (6)]
        self._move_index = self.DeclareDiscreteState(n + 1)
        # The slower pose filter for the correction along a (two more stages, as above).
        tau_axial = config.double_correction_axial_filter_s
        self._axial_filter_alpha = (
            None if tau_axial <= 0 or not config.double_correction else
            1.0 - np.exp(-self._dt / tau_axial))
        # The axial memory also serves a separate pose source along a (p/R_WV_axial).
        self._vehicle_axial_index = (
            self.DeclareDiscreteState(BasicVector(np.tile(station, 2)))
            if config.double_correction else None)
        self._n = n

        self.DeclareStateOutputPort("motor_torque_command", self._tau_index)
        self.DeclareStateOutputPort("vdot_commanded", self._vdot_index)
        self.DeclareStateOutputPort("q_desired", self._q_d_index)
        self.DeclareStateOutputPort("v_desired", self._v_d_index)

        self.DeclareInitializationDiscreteUpdateEvent(update=self._initialize)
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=self._dt, offset_sec=0.0, update=self._update
        )

    @property
    def arm_model(self) -> ArmModel:
        """The private arm plant (world = V)."""
        return self._model

    def target_in_vehicle_frame(self, context: Context) -> tuple[np.ndarray, np.ndarray]:
        """(p*_VG (3,), R*_VG (3, 3)): the path's pose + k·a, double-corrected (see module)."""
        p_VG_star, R_VG_star, _ = self._target(context)
        return p_VG_star, R_VG_star

    def _axial_source(self, context: Context):
        """(p, R ports, filter alpha) of the pose the correction along a uses, or None
        when it uses the main one: the p/R_WV_axial inputs when connected (at the main
        filter's alpha), else the main inputs through ``double_correction_axial_filter_s``
        when set."""
        if not self._config.double_correction:
            return None
        if self._p_WV_axial.HasValue(context):
            alpha = (self._axial_filter_alpha if self._axial_filter_alpha is not None
                     else self._pose_filter_alpha)
            return self._p_WV_axial, self._R_WV_axial, alpha
        if self._axial_filter_alpha is not None:
            return self._p_WV_measured, self._R_WV_measured, self._axial_filter_alpha
        return None

    def _filtered_vehicle_pose(self, context: Context, previous, index=None, alpha=None,
                               ports=None):
        """One step of the two-stage filter on the measured vehicle pose (the state group
        ``index``, default the double correction's, with its ``alpha``; ``ports``: the
        (p, R) input ports to read, default the measured pose).

        Returns (p_WV, R_WV) of the second stage and the new filter memory (24,)."""
        index = self._vehicle_index if index is None else index
        memory = previous.get_vector(index).get_value()
        p_port, R_port = ports if ports is not None else (self._p_WV_measured,
                                                          self._R_WV_measured)
        p_in = p_port.Eval(context)
        R_in = R_port.Eval(context).reshape(3, 3)
        a = self._pose_filter_alpha if alpha is None else alpha
        out = np.empty(24)
        for stage in range(2):
            p_f = memory[12 * stage:12 * stage + 3]
            R_f = memory[12 * stage + 3:12 * stage + 12].reshape(3, 3)
            p = p_f + a * (p_in - p_f)
            # A fraction a of the rotation from R_f toward R_in (in W).
            R = so3_exp(a * rotation_error(R_in, R_f)) @ R_f
            out[12 * stage:12 * stage + 3] = p
            out[12 * stage + 3:12 * stage + 12] = R.reshape(9)
            p_in, R_in = p, R
        return p_in, R_in, out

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
        discrete_state.set_value(self._vehicle_index, np.tile(np.concatenate([
            self._p_WV_measured.Eval(context), self._R_WV_measured.Eval(context)]), 2))
        if self._vehicle_axial_index is not None:
            source = self._axial_source(context)
            p_port, R_port = source[:2] if source is not None else (self._p_WV_measured,
                                                                    self._R_WV_measured)
            discrete_state.set_value(self._vehicle_axial_index, np.tile(np.concatenate([
                p_port.Eval(context), R_port.Eval(context)]), 2))
        discrete_state.set_value(self._q_d_index, q_d)
        discrete_state.set_value(self._v_d_index, np.zeros(n))
        memory = np.concatenate([np.zeros(2 * n), self._fc_nominal, self._b_nominal,
                                 np.zeros(n)])
        discrete_state.set_value(self._memory_index, memory)
        self._compute(context, discrete_state, discrete_state)

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        self._compute(context, context.get_discrete_state(), discrete_state)

    def _compute(self, context: Context, previous, discrete_state: DiscreteValues) -> None:
        """One controller period: target, IK step, servo; writes every state group."""
        n = self._n

        # Target in V (double correction, filtered vehicle pose) and the measured state.
        p_WV, R_WV, filter_memory = self._filtered_vehicle_pose(context, previous)
        old = previous.get_vector(self._vehicle_index).get_value()
        discrete_state.set_value(self._vehicle_index, filter_memory)
        p_VG_star, R_VG_star, R_VW = self._target(context, (p_WV, R_WV))
        axial = self._axial_source(context)
        axial_motion = None
        if axial is not None:
            # Along a, the target from the axial pose source (a slower filter, or a
            # separate estimate such as the inertial navigation's).
            old_axial = previous.get_vector(self._vehicle_axial_index).get_value()
            p_s, R_s, axial_memory = self._filtered_vehicle_pose(
                context, previous, self._vehicle_axial_index, axial[2], axial[:2])
            discrete_state.set_value(self._vehicle_axial_index, axial_memory)
            if self._p_WV_axial.HasValue(context):
                axial_motion = (p_s, R_s, old_axial)
            p_WG = R_VW.T @ p_VG_star + p_WV  # the world target (k included) once more
            p_slow = R_s.T @ (p_WG - p_s)
            a_V = R_VG_star[:, 2]
            p_VG_star = p_VG_star + float((p_slow - p_VG_star) @ a_V) * a_V
        x = self._arm_state.Eval(context)
        q, v = x[:n], x[n:]
        q_d = previous.get_vector(self._q_d_index).get_value().copy()
        v_d_previous = previous.get_vector(self._v_d_index).get_value()
        # memory = [filtered v̇_d, ∫(q_d − q), F_c estimate, b estimate]; views, updated in place.
        memory = previous.get_vector(self._memory_index).get_value().copy()

        move = self._joint_move.Eval(context) if self._joint_move.HasValue(context) else None
        if move is not None and move[0] > 0.5:
            # Joint-space transit: no IK; from where the move found q_d to q_end.
            move_state = previous.get_vector(self._move_index).get_value()
            q_start = move_state[1:] if move_state[0] > 0.5 else q_d
            discrete_state.set_value(self._move_index, np.concatenate([[1.0], q_start]))
            q_end = move[3:]
            v_d = move[2] * (q_end - q_start)
            q_d = q_start + move[1] * (q_end - q_start)
        else:
            if move is not None and previous.get_vector(self._move_index).GetAtIndex(0) > 0.5:
                discrete_state.set_value(self._move_index, np.zeros(n + 1))  # move ended
            v_d, q_d = self._ik_step(context, q_d, p_WV, R_WV, old, p_VG_star, R_VG_star, R_VW,
                                     axial is not None, axial_motion)
        return self._servo(context, discrete_state, x, q, v, q_d, v_d, v_d_previous, memory,
                           R_VW, R_VG_star)

    def _ik_step(self, context, q_d, p_WV, R_WV, old, p_VG_star, R_VG_star, R_VW,
                 axial=False, axial_motion=None):
        """Differential IK at the commanded configuration q_d; returns (v_d, q_d + dt v_d).

        axial: the correction along a has a source of its own; axial_motion: (p_WV, R_WV,
        previous filter memory) of that source when its motion is to be fed forward along
        a (a separate estimate; a slow filter's motion is negligible)."""
        dt, config, plant = self._dt, self._config, self._plant
        V_WG = self._V_WG_desired.Eval(context)
        plant.SetPositions(self._ik_context, q_d)
        X_VG = self._tool_frame.CalcPoseInWorld(self._ik_context)
        J = plant.CalcJacobianSpatialVelocity(
            self._ik_context, JacobianWrtVariable.kV, self._tool_frame, self._zeros3,
            self._world, self._world,
        )
        V_VG = self._V_buffer
        V_VG[:3] = rotation_error(R_VG_star, X_VG.rotation().matrix())
        V_VG[3:] = p_VG_star - X_VG.translation()
        V_VG *= self._task_gain
        V_VG += (R_VW @ V_WG.reshape(2, 3).T).T.reshape(6)
        if self._double_correction:
            # Feed forward the vehicle's own motion (from the filtered pose): a still
            # world target moves in V by −ω×p − v.
            v_WV = (p_WV - old[12:15]) / dt
            w_V = R_VW @ rotation_error(R_WV, old[15:24].reshape(3, 3)) / dt
            V_VG[:3] -= w_V
            v_correction = R_VW @ v_WV + cross3(w_V, p_VG_star)
            if axial:
                a_V = R_VG_star[:, 2]
                v_correction -= float(v_correction @ a_V) * a_V
                if axial_motion is not None:
                    p_a, R_a, old_a = axial_motion
                    v_a = (p_a - old_a[12:15]) / dt
                    w_a = R_VW @ rotation_error(R_a, old_a[15:24].reshape(3, 3)) / dt
                    v_correction += float((R_VW @ v_a + cross3(w_a, p_VG_star)) @ a_V) * a_V
            V_VG[3:] -= v_correction
        # The singularity measure is the full pose Jacobian's (before the roll weighting).
        damping = adaptive_damping(J, config.ik_damping, config.ik_singular_value_threshold,
                                   config.ik_max_damping)
        if config.tool_roll_weight < 1.0:
            J, V_VG = weight_tool_roll(J, V_VG, R_VG_star[:, 2], config.tool_roll_weight)
        v_d = damped_least_squares_with_limits(
            J, V_VG, damping,
            (self._q_lower - q_d) / dt, (self._q_upper - q_d) / dt,
            self._speed_limit, config.ik_max_locking_passes,
        )
        return v_d, q_d + dt * v_d

    def _soften_along_tool_axis(self, feedback: np.ndarray, a_V: np.ndarray) -> np.ndarray:
        """The servo's stiffness acceleration (6,) with its tool-tip translation along a_V
        scaled by ``servo_axial_fraction`` (at the measured configuration, in the dynamics
        context)."""
        J = self._plant.CalcJacobianSpatialVelocity(
            self._dynamics_context, JacobianWrtVariable.kV, self._tool_frame, self._zeros3,
            self._world, self._world)
        return soften_along_axis(J, feedback, a_V, self._config.servo_axial_fraction)

    def _servo(self, context, discrete_state, x, q, v, q_d, v_d, v_d_previous, memory, R_VW,
               R_VG_star):
        """Computed-torque servo toward (q_d, v_d); writes the output and memory states."""
        n, dt, config, plant = self._n, self._dt, self._config, self._plant
        vdot_ff, integral = memory[:n], memory[n:2 * n]
        fc_hat, b_hat = memory[2 * n:3 * n], memory[3 * n:4 * n]
        v_friction = memory[4 * n:]
        # Joint servo: commanded acceleration, then computed torque.
        if config.acceleration_feedforward:
            vdot_ff += self._vdot_filter_alpha * ((v_d - v_d_previous) / dt - vdot_ff)
        e = q_d - q
        edot = v_d - v
        stiffness = self._kp * e + self._ki * integral
        plant.SetPositionsAndVelocities(self._dynamics_context, x)
        # The set force (zero: none set, free motion), read once for both of its uses.
        F_W = (self._F_setpoint.Eval(context) if self._F_setpoint.HasValue(context)
               else self._zeros3)
        pressing = F_W.any()
        if config.servo_axial_fraction != 1.0 and pressing:
            stiffness = self._soften_along_tool_axis(stiffness, R_VG_star[:, 2])
        feedforward = vdot_ff
        if not config.acceleration_feedforward_axial and pressing:
            J = plant.CalcJacobianSpatialVelocity(
                self._dynamics_context, JacobianWrtVariable.kV, self._tool_frame, self._zeros3,
                self._world, self._world)
            feedforward = soften_along_axis(J, vdot_ff, R_VG_star[:, 2], 0.0)
        vdot_cmd = feedforward + stiffness + self._kd * edot

        tau = plant.CalcInverseDynamics(self._dynamics_context, vdot_cmd, self._no_forces)
        tau += self._reflected_inertia * vdot_cmd
        if self._gravity_fn is not None:
            tau -= self._gravity_fn(q, R_VW.T)
        else:
            tau -= self._model.gravity_generalized_forces(self._dynamics_context, R_VW @ self._g_W)
        if config.force_feedforward_fraction != 0.0 and pressing:
            J_P = plant.CalcJacobianTranslationalVelocity(
                self._dynamics_context, JacobianWrtVariable.kV, self._tool_frame,
                self._p_GP, self._world, self._world)
            tau += config.force_feedforward_fraction * (J_P.T @ (R_VW @ F_W))
        if self._friction_filter_alpha < 1.0:
            v_friction += self._friction_filter_alpha * (v_d - v_friction)
        else:
            v_friction[:] = v_d
        tau += config.friction_compensation_fraction * drive_friction_torque(
            v_friction, b_hat, fc_hat, config.friction_smoothing_speed_rad_per_s
        )
        tau_clipped = np.minimum(np.maximum(tau, -self._torque_limit), self._torque_limit)

        # Integrate the position error only where the torque is not saturated (anti-windup).
        limit = config.servo_integral_limit_rad
        integral[:] = np.where(
            tau_clipped == tau, np.minimum(np.maximum(integral + dt * e, -limit), limit), integral
        )
        if config.friction_adaptation_gain > 0.0:
            # Gradient adaptation on the sliding variable s (Slotine–Li), kept in [0, cap].
            s = edot + config.friction_adaptation_error_weight_per_s * e
            gain = config.friction_adaptation_gain * dt
            fc_hat += gain * np.tanh(v_d / config.friction_smoothing_speed_rad_per_s) * s
            b_hat += gain * v_d * s
            memory[2 * n:4 * n] = np.minimum(np.maximum(memory[2 * n:4 * n], 0.0),
                                             self._friction_cap)

        discrete_state.set_value(self._tau_index, tau_clipped)
        discrete_state.set_value(self._vdot_index, vdot_cmd)
        discrete_state.set_value(self._q_d_index, q_d)
        discrete_state.set_value(self._v_d_index, v_d)
        discrete_state.set_value(self._memory_index, memory)
