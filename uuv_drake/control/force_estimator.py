"""Contact force at the tool from the shaft load torques, and the arm's wrench on the vehicle.

The paper's stage two (eq. 4-5 and the F_M, M_M expression). On each output
shaft the load torque splits as M_dz = M_wz + M_ez:

* M_wz, the torque the links' own motion and the water ask of the drive, comes
  from the **underwater** inverse dynamics: Drake's ``CalcInverseDynamics`` on
  a context of its own holding the measured q, v and the commanded
  acceleration, with gravity (``CalcForceElementsContribution``) and the
  links' buoyancy, drag and added mass (an injected callable, normally the
  hydrodynamics module's) as applied forces. The context's rotor inertias are
  zero: the rotor's share of the drive torque is already outside M_dz
  (see :mod:`uuv_drake.plant.drives`);
* M_ez = M_dz - M_wz is then due to the contact alone: M_ez = J_Pᵀ F_imp, J_P the
  Jacobian of the tool point P (default the tip sphere's contact point on the
  tool axis) with respect to the arm's joint velocities, F_imp the force of the
  tool ON THE OBJECT (= -F_e, the surface's reaction in the paper).

F_imp is recovered through the damped pseudo-inverse of J_Pᵀ (6 equations, 3
unknowns: a pure force at P), with damping that fades in only where the
smallest singular value of J_Pᵀ drops below a threshold.
:mod:`uuv_drake.control.puma_force` gives the paper's closed form from joints 1-4.

The model part M_wz passes through the torque observer's own first-order lag
(``model_filter_bandwidth_radps``, the observer's K_O; none for a shaft sensor)
before it is subtracted: an instantaneous M_wz taken from a lagged M̂_dz would
leave the lag's error of every inertial torque in the force estimate, and,
through the force loop, in the commanded accelerations that make it.

The arm's wrench on the vehicle, F_M and M_M at the centre of buoyancy C, is
the reaction at the arm base: the same inverse dynamics, run with the
vehicle's bodies made massless in the estimator's context, has as its floating
joint's generalized force exactly the wrench the vehicle must apply to the
arm to move it so (arm dynamics, gravity, buoyancy, drag, added mass); minus
that, plus the contact force transported through the vehicle's columns of
J_P, is what the arm does to the vehicle. The vehicle's acceleration is taken
from ``vehicle_acceleration`` (zero, i.e. hover, when unconnected). With the
arm's base welded to the world (test rigs) that output is zero. V's origin is
C (docs/conventions.md), so the wrench about V's origin is the wrench about C.

Per step: one ``SetPositionsAndVelocities``, the hydrodynamic callable (the
expensive part), one force-element pass, one inverse dynamics, one Jacobian and
a 3x3 solve.
"""

# ruff: noqa: RUF009 (param() and section() of uuv_drake.schema return dataclasses.field();
# pyproject's flake8-bugbear.extend-immutable-calls should name them, then this goes)


import dataclasses
import math
from collections.abc import Callable
from typing import NamedTuple

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import BodyIndex, JacobianWrtVariable, MultibodyForces, SpatialInertia
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem

from uuv_drake.control.free_water_learning import STATE_SIZE, FreeWaterLearning
from uuv_drake.plant.arm_model import (
    ARM_MODEL_NAME,
    TOOL_FRAME,
    TOOL_MODEL_NAME,
    tool_contact_point_G,
)
from uuv_drake.plant.drives import ARM_JOINT_NAMES, arm_actuators
from uuv_drake.schema import param

LinkHydrodynamics = Callable[[Context, np.ndarray, MultibodyForces], None]
"""``f(plant_context, vdot, forces)``: add the arm links' hydrodynamic forces
(buoyancy, drag, added mass) at the context's state and the accelerations
``vdot`` (nv,) into ``forces`` (MultibodyForces of the plant)."""


@dataclasses.dataclass
class ForceEstimatorConfig:
    """Force estimation from the arm's load torques (the paper's eq. 4-5 and F_M, M_M)."""

    vehicle_acceleration_source: str = param("none", choices=("none", "imu", "plant"))
    """Where the inverse dynamics gets the hull's acceleration (the arm's base moves with
    it): 'none' (hover: zero), 'imu' (the navigation filter's IMU, linear acceleration
    with its noise; needs ``navigation_filter.imu``), 'plant' (the true one, for
    studies)."""
    model_uncertainty_fraction: float = param(0.2, "", ge=0, lt=1)
    """How far the estimator trusts its model in free water, where the contact's share of
    the load torques must be zero (:mod:`uuv_drake.control.free_water_learning`): the
    prior standard deviation of each drive's friction error (and of the static error)
    as a fraction of the believed friction. It learns those errors in free water and
    tares the static one before touching. 0: no learning, no tare [-]."""
    residual_noise_fraction: float = param(0.1, "", gt=0)
    """The noise the learning assumes on the free-water residual, as a fraction of each
    drive's believed Coulomb friction [-]."""
    setpoint_lag_s: float = param(0.05, "s", ge=0)
    """The force loop's lag behind its setpoint, as a first-order time constant [s]: the
    contact force predicted from ``F_setpoint_W`` (for ``wrench_contact_predicted_C``)
    is the setpoint through this lag, which fits the barrel runs' press and release
    ramps."""


class ForceEstimate(NamedTuple):
    """One estimate (:meth:`ForceEstimator.estimate`), at the state it was made at."""

    F_G: np.ndarray
    """(3,) force of the tool on the object, in G [N]."""
    F_W: np.ndarray
    """(3,) the same in W [N]."""
    wrench_arm_on_vehicle_C: np.ndarray
    """(6,) [M_M; F_M] the arm (contact included) exerts on the vehicle, about C in V [N m, N]
    (zeros with the arm's base welded to the world)."""
    M_ez: np.ndarray
    """(6,) the contact's share of the load torques [N m]."""
    tau_model: np.ndarray
    """(nv,) the model torques M_wz as subtracted (through ``tau_id_filter``) [N m, N]."""
    J_P: np.ndarray
    """(3, nv) translational Jacobian of the contact point P (w.r.t. v, in W)."""
    R_WV: np.ndarray
    """(3, 3) the vehicle's attitude (identity with the base welded)."""


def _smallest_eigenvalue_3x3(S: np.ndarray) -> float:
    """Smallest eigenvalue of a symmetric 3x3 matrix, in closed form (Smith 1961): the
    estimator's every-step singularity test without numpy.linalg's per-call overhead."""
    (a, b, c), (_, d, e), (_, _, f) = S.tolist()
    off = b * b + c * c + e * e
    q = (a + d + f) / 3.0
    if off <= 1e-30 * max(1.0, q * q):
        return min(a, d, f)
    p = math.sqrt(((a - q) ** 2 + (d - q) ** 2 + (f - q) ** 2 + 2.0 * off) / 6.0)
    a, d, f = (a - q) / p, (d - q) / p, (f - q) / p
    b, c, e = b / p, c / p, e / p
    r = 0.5 * (a * (d * f - e * e) - b * (b * f - e * c) + c * (b * e - d * c))
    phi = math.acos(min(max(r, -1.0), 1.0)) / 3.0
    return q + 2.0 * p * math.cos(phi + 2.0 * math.pi / 3.0)


SINGULAR_VALUE_THRESHOLD_m = 0.05
"""The force solve's damping fades in when the smallest singular value of J_Pᵀ falls
below this [m]."""
MAX_DAMPING_m = 0.02
"""The force solve's damping factor λ at a singular value of zero [m]."""


def damped_pseudo_inverse_solve(
    A: np.ndarray, b: np.ndarray, singular_value_threshold: float, max_damping: float
) -> np.ndarray:
    """x minimising |A x - b|² + lambda² |x|², lambda zero unless A is nearly singular.

    lambda² = (1 - (sigma_min / eps)²) lambda_max² for sigma_min < eps, else 0
    (Nakamura & Hanafusa's singularity-robust inverse with Maciejewski's fade-in),
    sigma_min the smallest singular value of A (m x n, m >= n).
    """
    AtA = A.T @ A
    smallest = (_smallest_eigenvalue_3x3(AtA) if AtA.shape == (3, 3)
                else np.linalg.eigvalsh(AtA)[0])
    sigma_min_sq = max(smallest, 0.0)
    eps_sq = singular_value_threshold**2
    if sigma_min_sq < eps_sq:
        AtA = AtA + (1.0 - sigma_min_sq / eps_sq) * max_damping**2 * np.eye(AtA.shape[0])
    return np.linalg.solve(AtA, A.T @ b)


def link_hydrodynamics_from(
    hydro, plant: MultibodyPlant, model_instances: list[str]
) -> LinkHydrodynamics:
    """The arm links' share of ``plant/hydrodynamics.py``'s force law as a LinkHydrodynamics.

    Uses ``HydrodynamicForces.CalcHydroWrenches`` (buoyancy, drag, added mass with the
    given accelerations; the fold-in form that goes with the welded ``*_added_mass``
    bodies already in the plant, so ``CalcInverseDynamics`` of this plant plus these
    forces is the underwater inverse dynamics), keeping only the bodies of
    ``model_instances`` (the arm and the tool: the vehicle's own hydrodynamics is not
    the arm's business). The current is the configured mean current.

    Args:
      hydro: the scene's ``HydrodynamicForces`` system (only its model and force law are used).
      plant: the plant it was built for.
      model_instances: names of the model instances whose bodies count as the arm.
    """
    from pydrake.multibody.math import SpatialForce

    keep = {plant.GetModelInstanceByName(name) for name in model_instances}
    rows, bodies, p_BC = [], [], []
    for row, params in enumerate(hydro.model.bodies):
        instance = plant.GetModelInstanceByName(params.model_name)
        if instance in keep:
            rows.append(row)
            bodies.append(plant.GetBodyByName(params.body_name, instance))
            p_BC.append(np.asarray(params.p_BC_m, dtype=float))
    world = plant.world_frame()

    rows = np.array(rows, dtype=int)
    p_BC = np.array(p_BC).reshape(-1, 3)

    def add_link_hydrodynamics(context: Context, vdot: np.ndarray, forces: MultibodyForces):
        F_W, R_WB = hydro.CalcHydroWrenches(context, vdot, return_rotations=True)
        p_BC_W = np.einsum("kij,kj->ki", R_WB[rows], p_BC)
        for body, p, F in zip(bodies, p_BC_W, F_W[rows], strict=True):
            body.AddInForce(context, p, SpatialForce(F), world, forces)

    return add_link_hydrodynamics


class ForceEstimator(LeafSystem):
    """F at the tool from the load torques by underwater inverse dynamics; arm wrench on V.

    Input ports:
      tau_load_observed (6,)    M_dz, load torque on the arm's output shafts [N m]
      state (nx,)               the plant's (measured) state [q; v]
      vdot_commanded (6,)       commanded arm joint accelerations [rad/s²] (zero if unconnected)
      vdot_measured (6,)        measured arm joint accelerations [rad/s²] (differentiated
                                encoder velocities); used instead of vdot_commanded when
                                connected
      vehicle_acceleration (6,) vehicle's spatial acceleration [alpha_WV_W; a_WV_W]
                                [rad/s², m/s²] (zero, hover, if unconnected)
      F_setpoint_W (3,)         the force the tool is to exert on the object, W [N]
                                (optional; zero if unconnected)
    Output ports (discrete, updated every ``period_s``):
      F_G_estimated (3,)            force of the tool ON THE OBJECT, tool frame G [N]
                                    (a tool pressing along its +z gives F_z > 0)
      F_W_estimated (3,)            the same force in world W [N]
      wrench_arm_on_vehicle_C (6,)  wrench the arm (contact included) exerts on the
                                    vehicle, [M_M; F_M] about C, in V [N m, N]
      wrench_contact_predicted_C (6,)  the contact's part of it predicted from the
                                    setpoint: the setpoint through ``setpoint_lag_s``,
                                    carried to C like the estimate's contact part. It
                                    knows the force ramps ahead of the torques, without
                                    their noise: the stabiliser's feed-forward takes its
                                    fast part from it (``diagram.py``, complementary
                                    filter)
    """

    def __init__(
        self,
        plant: MultibodyPlant,
        config: ForceEstimatorConfig,
        link_hydrodynamics: LinkHydrodynamics | None = None,
        *,
        model_filter_bandwidth_radps: float = 0.0,
        p_GP_contact_m: np.ndarray | None = None,
        period_s: float = 1e-3,
        offset_s: float = 0.0,
        set_parameters: Callable[[Context], None] | None = None,
        learning: FreeWaterLearning | None = None,
        free_phases: tuple[int, ...] = (),
    ):
        """``plant`` is only read (a context of its own is made); it holds the arm and tool
        of :func:`uuv_drake.plant.arm_model.add_arm`. ``link_hydrodynamics`` adds the arm
        links' water forces (None: the estimator works in air).
        ``model_filter_bandwidth_radps``: the torque observer's K_O, the first-order lag the
        model torques pass through before the subtraction (see the module docstring;
        :attr:`uuv_drake.control.torque_observer.TorqueObserver.lag_bandwidth_radps`)
        [rad/s]; 0 = none (a shaft sensor, or the estimator on its own).
        ``p_GP_contact_m``: point P of the tool where the contact force is taken to act,
        in G [m]; default: the tip sphere's surface on its axis
        (:func:`uuv_drake.plant.arm_model.tool_contact_point_G` of ``tool.sdf``), where a
        tool held normal to the surface touches it. ``period_s``: the update period (the
        diagram's control cycle, ``arm_controller.period_s``; the links' hydrodynamic
        forces are recomputed every period) [s]; ``offset_s`` its offset [s].
        ``set_parameters(context)``: writes the inertial parameters the estimator believes
        (:class:`uuv_drake.control.controller_model.ControllerModel`) into its context
        (default: the plant's own). ``learning``: what the estimate learns in free water
        (its friction errors and the tare), while the ``phase`` input is one of
        ``free_phases``; None: nothing learned."""
        super().__init__()
        self._plant = plant
        self._config = config
        self._period_s = period_s
        self._hydro = link_hydrodynamics
        # Scratch: every call sets the context's state and these forces before use.
        self._context = plant.CreateDefaultContext()
        if set_parameters is not None:
            set_parameters(self._context)
        self._forces = MultibodyForces(plant)
        self._hydro_forces = MultibodyForces(plant)
        nv = plant.num_velocities()
        arm = plant.GetModelInstanceByName(ARM_MODEL_NAME)
        tool = plant.GetModelInstanceByName(TOOL_MODEL_NAME)
        self._arm_v = np.array(
            [plant.GetJointByName(name, arm).velocity_start() for name in ARM_JOINT_NAMES]
        )
        for actuator in arm_actuators(plant, arm):
            actuator.SetRotorInertia(self._context, 0.0)
        self._frame_G = plant.GetFrameByName(TOOL_FRAME, tool)
        self._p_GP = np.asarray(tool_contact_point_G() if p_GP_contact_m is None
                                else p_GP_contact_m, dtype=float).reshape(3, 1)
        self._world = plant.world_frame()
        self._wrt = JacobianWrtVariable.kV
        self._vehicle = self._find_vehicle_body(plant, arm, tool)
        if self._vehicle is not None:
            start = self._vehicle.floating_velocities_start_in_v()
            self._vehicle_v = np.arange(start, start + 6)

        self._tau_load = self.DeclareVectorInputPort(name="tau_load_observed", size=6)
        self._state = self.DeclareVectorInputPort(
            name="state", size=plant.num_positions() + plant.num_velocities()
        )
        self._vdot_commanded = self.DeclareVectorInputPort(name="vdot_commanded", size=6)
        self._vdot_measured = self.DeclareVectorInputPort(name="vdot_measured", size=6)
        self._vehicle_acceleration = self.DeclareVectorInputPort(
            name="vehicle_acceleration", size=6
        )
        self._F_setpoint = self.DeclareVectorInputPort(name="F_setpoint_W", size=3)
        self._phase = self.DeclareVectorInputPort(name="phase", size=1)
        self._learning = learning
        self._free_phases = frozenset(float(p) for p in free_phases)
        self._learned = self.DeclareDiscreteState(
            learning.initial_state() if learning is not None else np.zeros(STATE_SIZE))
        self._arm_q = np.array(
            [plant.GetJointByName(name, arm).position_start() for name in ARM_JOINT_NAMES])
        self._F_G = self.DeclareDiscreteState(3)
        self._F_W = self.DeclareDiscreteState(3)
        self._wrench = self.DeclareDiscreteState(6)
        self._F_predicted = self.DeclareDiscreteState(3)
        self._wrench_predicted = self.DeclareDiscreteState(6)
        self._setpoint_alpha = (
            1.0 if config.setpoint_lag_s <= 0 else
            1.0 - np.exp(-period_s / config.setpoint_lag_s))
        self._tau_id_filtered = self.DeclareDiscreteState(nv)
        self._filter_alpha = (
            1.0 if model_filter_bandwidth_radps <= 0 else
            1.0 - np.exp(-model_filter_bandwidth_radps * period_s))
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=period_s, offset_sec=offset_s, update=self._update
        )
        self.DeclareStateOutputPort("F_G_estimated", self._F_G)
        self.DeclareStateOutputPort("F_W_estimated", self._F_W)
        self.DeclareStateOutputPort("wrench_arm_on_vehicle_C", self._wrench)
        self.DeclareStateOutputPort("wrench_contact_predicted_C", self._wrench_predicted)

    def _find_vehicle_body(self, plant, arm, tool):
        """The floating body the arm base is welded to, with the vehicle made massless.

        Every body rigidly attached to it, or in its model instance, that is not
        part of the arm or tool gets zero spatial inertia in this context, so the
        floating joint's inverse-dynamics force is the reaction at the arm base.
        Returns None when the base is welded to the world.
        """
        base_body = plant.GetFrameByName("puma_base", arm).body()
        group = plant.GetBodiesWeldedTo(base_body)
        floating = [b for b in group if b.is_floating_base_body()]
        if not floating:
            return None
        vehicle = floating[0]
        zero = SpatialInertia.Zero()
        vehicle_instance = vehicle.model_instance()
        for index in range(plant.num_bodies()):
            body = plant.get_body(BodyIndex(index))
            instance = body.model_instance()
            if instance in (arm, tool):
                continue
            if instance == vehicle_instance or body in group:
                body.SetSpatialInertiaInBodyFrame(self._context, zero)
        return vehicle

    def estimate(
        self,
        state: np.ndarray,
        tau_load: np.ndarray,
        vdot_arm: np.ndarray,
        vehicle_acceleration: np.ndarray | None = None,
        tau_id_filter: Callable[[np.ndarray], np.ndarray] | None = None,
        correction: np.ndarray | None = None,
    ) -> ForceEstimate:
        """One estimate at the plant state ``state`` (see :class:`ForceEstimate`).

        ``tau_id_filter``: applied to the model torques (nv,) before the subtraction (the
        system's matched lag; None for an instantaneous estimate). See the class docstring.
        ``correction``: (6,) the model error learned in free water, subtracted from the
        contact's share of the load torques [N m].
        """
        plant, context, forces = self._plant, self._context, self._forces
        plant.SetPositionsAndVelocities(context, state)
        vdot = np.zeros(plant.num_velocities())
        vdot[self._arm_v] = vdot_arm
        if self._vehicle is not None:
            vdot[self._vehicle_v] = 0.0 if vehicle_acceleration is None else vehicle_acceleration
        if self._hydro is None:
            tau_hydro = np.zeros(plant.num_velocities())
        else:
            self._hydro_forces.SetZero()
            self._hydro(context, vdot, self._hydro_forces)
            tau_hydro = plant.CalcGeneralizedForces(context, self._hydro_forces)
        plant.CalcForceElementsContribution(context, forces)
        forces.mutable_generalized_forces()[:] += tau_hydro
        tau_id = plant.CalcInverseDynamics(context, vdot, forces)
        if tau_id_filter is not None:
            tau_id = tau_id_filter(tau_id)
        M_ez = np.asarray(tau_load) - tau_id[self._arm_v]
        if correction is not None:
            M_ez = M_ez - correction

        J_P = plant.CalcJacobianTranslationalVelocity(
            context, self._wrt, self._frame_G, self._p_GP, self._world, self._world
        )
        F_W = damped_pseudo_inverse_solve(
            J_P[:, self._arm_v].T, M_ez, SINGULAR_VALUE_THRESHOLD_m, MAX_DAMPING_m
        )
        R_WG = self._frame_G.CalcPoseInWorld(context).rotation().matrix()
        F_G = R_WG.T @ F_W

        wrench_C = np.zeros(6)
        R_WV = np.eye(3)
        if self._vehicle is not None:
            # Vehicle on arm = tau_id's floating-joint rows (massless vehicle, contact
            # not applied); arm on vehicle is minus that, plus the tool's push on the
            # object carried back to the vehicle (minus J_Vᵀ F_imp). [m; f] about Vo, in W.
            R_WV = plant.EvalBodyPoseInWorld(context, self._vehicle).rotation().matrix()
            wrench_C = _in_V(-tau_id[self._vehicle_v] - J_P[:, self._vehicle_v].T @ F_W, R_WV)
        return ForceEstimate(F_G, F_W, wrench_C, M_ez, tau_id, J_P, R_WV)

    def contact_wrench_on_vehicle_C(self, estimate: ForceEstimate, F_W: np.ndarray
                                    ) -> np.ndarray:
        """The wrench on the vehicle, [m; f] about C in V, of the tool pushing F_W at P,
        in the configuration of ``estimate`` (zeros with the base welded)."""
        if self._vehicle is None:
            return np.zeros(6)
        J_V = estimate.J_P[:, self._vehicle_v]
        return _in_V(-J_V.T @ np.asarray(F_W, dtype=float), estimate.R_WV)

    def _update(self, context: Context, state: DiscreteValues) -> None:
        # The measured acceleration wins when connected: in contact a position servo
        # commands v̇ = Kp·e into the surface that the arm never makes, and M·v̇_cmd would
        # then be booked as inertia instead of contact (a large under-estimate).
        if self._vdot_measured.HasValue(context):
            vdot_arm = self._vdot_measured.Eval(context)
        elif self._vdot_commanded.HasValue(context):
            vdot_arm = self._vdot_commanded.Eval(context)
        else:
            vdot_arm = np.zeros(6)
        vehicle_acc = (
            self._vehicle_acceleration.Eval(context)
            if self._vehicle_acceleration.HasValue(context)
            else None
        )
        previous = context.get_discrete_state(self._tau_id_filtered).get_value()
        started = context.get_time() >= self._period_s
        alpha = self._filter_alpha

        def matched_lag(tau_id: np.ndarray) -> np.ndarray:
            # The observer starts at the drives' static balance; so does this filter.
            return previous + alpha * (tau_id - previous) if started else tau_id.copy()

        x = self._state.Eval(context)
        learning = self._learning
        correction = learned = None
        if learning is not None:
            learned = context.get_discrete_state(self._learned).get_value()
            v_arm = x[self._plant.num_positions() + self._arm_v]
            correction = learning.correction(learned, v_arm)
        estimate = self.estimate(x, self._tau_load.Eval(context), vdot_arm, vehicle_acc,
                                 tau_id_filter=matched_lag, correction=correction)
        if (learning is not None and self._phase.HasValue(context)
                and self._phase.Eval(context)[0] in self._free_phases):
            state.set_value(self._learned, learning.learn(
                learned, estimate.M_ez + correction, x[self._arm_q], v_arm, started))
        if self._F_setpoint.HasValue(context):
            F_predicted = context.get_discrete_state(self._F_predicted).get_value()
            F_predicted = F_predicted + self._setpoint_alpha * (
                self._F_setpoint.Eval(context) - F_predicted)
            state.set_value(self._F_predicted, F_predicted)
            state.set_value(self._wrench_predicted,
                            self.contact_wrench_on_vehicle_C(estimate, F_predicted))
        state.set_value(self._tau_id_filtered, estimate.tau_model)
        state.set_value(self._F_G, estimate.F_G)
        state.set_value(self._F_W, estimate.F_W)
        state.set_value(self._wrench, estimate.wrench_arm_on_vehicle_C)


def _in_V(w_W: np.ndarray, R_WV: np.ndarray) -> np.ndarray:
    """[m; f] about V's origin (= C) in W → in V."""
    wrench_V = np.empty(6)
    wrench_V[:3] = R_WV.T @ w_W[:3]
    wrench_V[3:] = R_WV.T @ w_W[3:]
    return wrench_V
