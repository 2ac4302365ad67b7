"""Hydrodynamic forces on the vehicle and on every arm link (Fossen 6-DOF + Morison).

Every body with hydrodynamic parameters (the vehicle hull, the arm links, the
tool) gets, about its centre of buoyancy C, in its own body axes and in
Fossen's order ν = [u, v, w, p, q, r], τ = [X, Y, Z, K, M, N]:

    τ_hydro = −M_A ν̇_r − C_A(ν_r) ν_r − (D_l + D_q |ν_r|) ν_r + buoyancy,

with ν_r = ν − ν_c the velocity relative to the water (current ν_c = [Rᵀ v_c, 0]),
M_A the 6×6 added mass (any symmetric positive semidefinite matrix, anisotropic
and coupled allowed), C_A(ν) the added-mass Coriolis matrix of Fossen (2011,
eq. 6.43), C_A(ν)ν = [ω×p₁; v×p₁ + ω×p₂] with [p₁; p₂] = M_A ν, diagonal linear
and quadratic damping, and buoyancy ρ∇g upward at C. Weight at r_g is Drake's
own gravity on the rigid body, so the restoring term g(η) of Fossen is exact.

Where each part lives: configuration and the resolved per-body parameters in
:mod:`~uuv_drake.plant.hydro_config`; the links' coefficients from their collision
geometry in :mod:`~uuv_drake.plant.hydro_coefficients`; the plant surgery
(``add_hydrodynamics``: parameters resolved, vehicle auto-trimmed, the welded added-mass
bodies) in :mod:`~uuv_drake.plant.hydro_bodies`; the force law as constant tensors in
:mod:`~uuv_drake.plant.hydro_law`; here the LeafSystem that steps it and the Diagram
that applies it, with the estimators' entry points (``CalcHydroWrenches``,
``generalized_hydro_forces``).

Added mass: the fold-in design
------------------------------
Drake's SpatialInertia cannot hold an anisotropic M_A, and feeding −M_A·a_prev
(last step's acceleration) as a force is what makes UUV Simulator and Gazebo
blow up (UUV Simulator #96, #181, #411; gz-sim #1923): the fixed-point
iteration M_RB a_k = τ − M_A a_{k−1} has ratio −M_RB⁻¹M_A, whose eigenvalues
are negative and exceed 1 in magnitude as soon as M_A > M_RB on an axis, so the
acceleration alternates in sign and grows.

Here (``add_hydrodynamics``, before Finalize) every body with added mass gets a
welded body ``<body>_added_mass`` at C carrying a fold-in spatial inertia M_fold with
M_fold − M_A ⪰ 0 (its construction: :mod:`~uuv_drake.plant.hydro_bodies`). Only the
residual R = M_A − M_fold ⪯ 0 is applied as a lagged force −R·a_prev, a_prev =
(ν_n − ν_{n−1})/h from velocities in this system's discrete state. The plant then
solves, at each step,

    (M_RB + M_fold) a_n = τ − R a_{n−1},

so the lag error e_n = a_n − a* obeys e_n = G e_{n−1} with the convergence ratio

    G = (M_RB + M_fold)⁻¹ (M_fold − M_A)

(generalised-coordinate form: M_RB and M_fold become Σ JᵀMJ). G is similar to
the symmetric Q^{−1/2}(M_fold − M_A)Q^{−1/2}, Q = M_RB + M_fold, so its
eigenvalues are real and ≥ 0, and they are < 1 because Q − (M_fold − M_A) =
M_RB + M_A ≻ 0. The error therefore decays monotonically (no sign alternation,
no blow-up) for ANY size of M_A. For a diagonal axis i the ratio is
ρ_i = (m_f − M_A,ii)/(m + m_f): the first-step acceleration under a step force is
(1 − ρ_i) of the exact one and the error shrinks by ρ_i per step (surge of the
default vehicle: ρ = 0.48, error < 1 % after 7 ms). Where it is exact: in steady
or slowly varying acceleration (error ∝ ρ/(1−ρ)·h·ȧ). Where it is approximate:
the first few steps after an acceleration jump (contact impact, thrust step),
where the response lags geometrically; along axes where M_A equals M_fold (the
largest translational added mass) there is no lag at all.

The plain lag has one more, subtler, error: −R a_{n−1} = −R a_n + R h ȧ + O(h²),
and since R ⪯ 0 the term R h ȧ is an anti-damping (for an oscillation at ω it is
|R| h ω² ν): energy creeps up (≈ 0.04 %/s in the 60 s free-rotation test with
M_A up to 2 M_RB). So the default (``added_mass_extrapolation`` β = 1) applies
−R(a₁ + β(a₁ − a₂)), a linear extrapolation of the last two steps, which makes
the error O(h²). The lag error then obeys e_n = G((1+β)e_{n−1} − βe_{n−2}); per
eigenvalue g ∈ [0, 1) of G the characteristic z² − (1+β)g z + βg has both roots
inside the unit circle for every β ∈ [0, 1] (at z = 1 it is 1 − g > 0, the root
product is βg < 1), so stability for any M_A is kept; the transient is no longer
monotone (|z| = √(βg) when the roots are complex, ≈ 0.7 for the default surge)
but still decays geometrically. β = 0 restores the strictly monotone scheme.

The fold-in body's weight, Drake's Newton–Euler terms on it and the current's kinematic
acceleration are accounted for in the force law (:mod:`~uuv_drake.plant.hydro_law`).
``HydrodynamicForces`` is a diagram of the Python force-law system and a C++
``Propeller`` that turns the body-frame wrenches into the plant's applied spatial forces.
"""

import functools
import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import MultibodyPlant, Propeller, PropellerInfo
from pydrake.multibody.tree import MultibodyForces
from pydrake.systems.framework import (
    BasicVector,
    Diagram,
    DiagramBuilder,
    LeafSystem,
    ValueProducer,
)

from uuv_drake.errors import ScenarioError
from uuv_drake.plant.hydro_config import CurrentConfig, HydrodynamicModel, config_vector
from uuv_drake.plant.hydro_law import (
    BodyStack,
    ForceLawWorkspace,
    force_law_weights,
    load_kinematics,
    transposed,
    wrenches_for_plant_state,
)


_NOISE_BLOCK = 1024


@functools.lru_cache(maxsize=2)
def _current_noise_block(seed: int, block: int) -> np.ndarray:
    """Standard-normal noise (3,) of the current's Gauss–Markov steps block·1024 …
    block·1024 + 1023, keyed by (seed, block) (read-only; cached: one generator per
    1024 steps)."""
    noise = np.random.default_rng([seed, block]).standard_normal((_NOISE_BLOCK, 3))
    noise.flags.writeable = False
    return noise


class HydrodynamicWrenches(LeafSystem):
    """The force law of every hydro body, as body-frame wrench components.

    The Python half of ``HydrodynamicForces`` (which turns ``wrench_components`` into
    applied spatial forces with a C++ ``Propeller``). Runs at the plant's time step:
    discrete state holds each body's last two ν (for a_prev) and the Gauss–Markov
    current. One cache entry evaluates the force law once per step (``ForceLawWorkspace``);
    the outputs and the state update read it.

    Input ports:
      body_poses                 plant's body_poses output (list of X_WB)
      body_spatial_velocities    plant's body_spatial_velocities output (list of V_WB)
    Output ports:
      wrench_components (6n,)    per hydro body, [m_B; f_B] about its C in its axes B
                                 (fold-in form, with buoyancy) [N·m; N]
      current_velocity_W (3,)    water current in world W [m/s]
      vehicle_hydro_wrench_V (6,) physical hydrodynamic wrench on the vehicle (added
                                 mass with the lagged ν̇, C_A, damping, buoyancy), about
                                 its CB, in V, SpatialForce order [N·m; N]
    """

    def __init__(self, plant: MultibodyPlant, model: HydrodynamicModel,
                 current: CurrentConfig | None = None, seed: int = 0,
                 time_step: float | None = None):
        super().__init__()
        self._S = BodyStack(plant, model)
        self._plant = plant
        self._model = model
        current = current or CurrentConfig()
        self._h = float(time_step if time_step is not None else plant.time_step())
        if self._h <= 0.0:
            raise ScenarioError("HydrodynamicForces needs a discrete plant (time_step > 0)")
        self._current_mean = config_vector(current.velocity_W_mps, 3, "current.velocity_W_mps")
        self._current_std = config_vector(current.gauss_markov_std_mps, 3,
                                          "current.gauss_markov_std_mps")
        tau_c = max(float(current.gauss_markov_time_constant_s), self._h)
        self._gm_a = math.exp(-self._h / tau_c)
        self._gm_b = self._current_std * math.sqrt(1.0 - self._gm_a ** 2)
        self._gm_active = bool(np.any(self._current_std > 0.0))
        self._seed = int(seed)
        n = self._S.n
        self._n = n
        self._indices = [int(i) for i in self._S.body_indices]

        # Weights per number of steps seen (0, 1, ≥ 2): a_prev = 0, d₁/h, and
        # ((1 + β)d₁ − βd₂)/h.
        h, beta = self._h, float(model.added_mass_extrapolation)
        lags = [(0.0, 0.0), (1.0 / h, 0.0), ((1.0 + beta) / h, -beta / h)]
        self._weights_T = [transposed(force_law_weights(self._S, True, *lag))
                           for lag in lags]
        self._vehicle_weights = [force_law_weights(self._S, False, *lag, slice(0, 1))[0]
                                 for lag in lags]
        self._estimator_weights_T = {
            fold_in: transposed(force_law_weights(self._S, fold_in, 1.0, 0.0))
            for fold_in in (False, True)}

        # State: [ν_{n−1}, ν_{n−2} (12 per body), current_W (3), steps seen (1)].
        self._i_current = 12 * n
        self._i_seen = 12 * n + 3
        x0 = np.zeros(12 * n + 4)
        x0[self._i_current:self._i_seen] = self._current_mean
        self.DeclareDiscreteState(x0)
        self.DeclarePeriodicUnrestrictedUpdateEvent(period_sec=self._h, offset_sec=0.0,
                                                    update=self._update)

        self._poses = self.DeclareAbstractInputPort(
            "body_poses", plant.get_body_poses_output_port().Allocate())
        self._velocities = self.DeclareAbstractInputPort(
            "body_spatial_velocities",
            plant.get_body_spatial_velocities_output_port().Allocate())
        g_W = self._S.g_W
        self._estimator_workspace = ForceLawWorkspace(n, g_W)
        self._step = self.DeclareCacheEntry(
            description="hydro force law",
            value_producer=ValueProducer(
                allocate=lambda: AbstractValue.Make(ForceLawWorkspace(n, g_W)),
                calc=self._calc_step),
            prerequisites_of_calc={self._poses.ticket(), self._velocities.ticket(),
                                   self.xd_ticket()})

        self.DeclareVectorOutputPort(
            "wrench_components", BasicVector(6 * n), self._calc_wrench_components,
            prerequisites_of_calc={self._step.ticket()})
        self.DeclareVectorOutputPort(
            "current_velocity_W", BasicVector(3), self._calc_current,
            prerequisites_of_calc={self.xd_ticket()})
        self.DeclareVectorOutputPort(
            "vehicle_hydro_wrench_V", BasicVector(6), self._calc_vehicle_wrench,
            prerequisites_of_calc={self._step.ticket()})

    @property
    def model(self) -> HydrodynamicModel:
        """The parameters its force law uses (vehicle first)."""
        return self._model

    # -- per-step computations -----------------------------------------------------------

    def _calc_step(self, context, value):
        work = value.get_mutable_value()
        x = context.get_discrete_state_vector().get_value()
        R_WB = load_kinematics(work, self._indices, self._poses.Eval(context),
                               self._velocities.Eval(context), x[self._i_current:self._i_seen])
        work.history[...] = x[:self._i_current].reshape(self._n, 12)
        work.body_kinematics(self._S, R_WB)
        work.weights_row = int(x[self._i_seen])
        work.body_wrenches(self._weights_T[work.weights_row])

    def _calc_wrench_components(self, context, output):
        output.SetFromVector(self._step.Eval(context).tau_flat)

    def _calc_current(self, context, output):
        x = context.get_discrete_state_vector().get_value()
        output.SetFromVector(x[self._i_current:self._i_seen])

    def _calc_vehicle_wrench(self, context, output):
        work = self._step.Eval(context)
        output.SetFromVector(work.f[0] @ self._vehicle_weights[work.weights_row])

    def _noise(self, step: int) -> np.ndarray:
        # A pure function of (seed, step index), so reruns and re-initialised contexts
        # reproduce the same current.
        block, offset = divmod(step, _NOISE_BLOCK)
        return _current_noise_block(self._seed, block)[offset]

    def _update(self, context, state):
        # An unrestricted update: a discrete plant with sampled output ports steps in
        # an unrestricted update too, and only updates of the same kind see the same
        # pre-step state (a discrete update would run after the plant had stepped).
        # [ν_n, ν_{n−1}] as the force calculation saw them (same context: a cache hit);
        # ``state`` comes in as a copy of the current state, so only changes are written.
        work = self._step.Eval(context)
        x_next = state.get_mutable_discrete_state().get_mutable_vector().get_mutable_value()
        x_next[:self._i_current].reshape(self._n, 12)[...] = work.next_history
        seen = x_next[self._i_seen]
        if seen < 2.0:
            x_next[self._i_seen] = seen + 1.0
        if self._gm_active:
            current = x_next[self._i_current:self._i_seen]
            step = round(context.get_time() / self._h)
            current[...] = (self._current_mean + self._gm_a * (current - self._current_mean)
                            + self._gm_b * self._noise(step))

    # -- for estimators (the same force law on any plant context) ---------------------

    def CalcHydroWrenches(self, plant_context, v_dot: np.ndarray,
                          current_velocity_W: np.ndarray | None = None,
                          fold_in: bool = True, return_rotations: bool = False):
        """(n_bodies, 6) wrenches [m_W; f_W] about each C for the plant state and v̇.

        Same force law as the system, with the true body accelerations (from v̇)
        in place of the lagged a_prev. fold_in=True: the forces the system applies
        next to the welded added-mass bodies (use with CalcInverseDynamics of this
        plant); fold_in=False: the full physical hydrodynamic wrench (−M_A ν̇_r, ...).
        return_rotations: also return the bodies' R_WB (n_bodies, 3, 3).
        """
        current = (self._current_mean if current_velocity_W is None
                   else np.asarray(current_velocity_W, dtype=float))
        F_W, R_WB = wrenches_for_plant_state(
            self._S, self._estimator_workspace, self._estimator_weights_T[bool(fold_in)],
            self._plant, plant_context, v_dot, current)
        if return_rotations:
            return F_W, R_WB
        return F_W


# Propeller frame P per body axis k: z_P = e_k, (x_P, y_P) = (e_{k+1}, e_{k+2}).
_R_BP = [RotationMatrix(np.eye(3)[:, [(k + 1) % 3, (k + 2) % 3, k]]) for k in range(3)]


class HydrodynamicForces(Diagram):
    """Fossen/Morison hydrodynamics of every hydro body as applied spatial forces.

    Built from the ``HydrodynamicModel`` that ``add_hydrodynamics`` returned (which also
    added the welded ``<body>_added_mass`` bodies; see the module docstring). A diagram
    of the force law (``HydrodynamicWrenches``, Python, at the plant's time step) and a
    C++ ``Propeller`` that applies its body-frame components as six spatial forces per
    body at C (three along and three about the body axes; Propeller pushes along and
    turns about +z of a frame P, so P is a cyclic permutation of B), so no Python
    builds the force list each step.

    Input ports:
      body_poses                 plant's body_poses output (list of X_WB)
      body_spatial_velocities    plant's body_spatial_velocities output (list of V_WB)
    Output ports:
      spatial_forces             list of ExternallyAppliedSpatialForce, six per hydro
                                 body, at its centre of buoyancy (for the plant's
                                 applied_spatial_force input); they sum to the body's
                                 hydrodynamic wrench
      current_velocity_W (3,)    water current in world W [m/s]
      vehicle_hydro_wrench_V (6,) physical hydrodynamic wrench on the vehicle (added
                                 mass with the lagged ν̇, C_A, damping, buoyancy), about
                                 its CB, in V, SpatialForce order [N·m; N]
    """

    def __init__(self, plant: MultibodyPlant, model: HydrodynamicModel,
                 current: CurrentConfig | None = None, seed: int = 0,
                 time_step: float | None = None):
        super().__init__()
        builder = DiagramBuilder()
        law = builder.AddNamedSystem(
            "force_law", HydrodynamicWrenches(plant, model, current, seed, time_step))
        self._law = law
        self._plant = plant
        self._model = model
        self._S = law._S
        info = []
        for body_index, p_BC in zip(self._S.body_indices, self._S.p_BC):
            for moment_ratio, thrust_ratio in ((1.0, 0.0), (0.0, 1.0)):
                for axis in range(3):
                    info.append(PropellerInfo(body_index, RigidTransform(_R_BP[axis], p_BC),
                                              thrust_ratio=thrust_ratio,
                                              moment_ratio=moment_ratio))
        propeller = builder.AddNamedSystem("apply_wrenches", Propeller(info))
        builder.Connect(law.GetOutputPort("wrench_components"),
                        propeller.get_command_input_port())
        builder.ExportInput(law.GetInputPort("body_poses"), "body_poses")
        builder.ConnectInput("body_poses", propeller.get_body_poses_input_port())
        builder.ExportInput(law.GetInputPort("body_spatial_velocities"),
                            "body_spatial_velocities")
        builder.ExportOutput(propeller.get_spatial_forces_output_port(), "spatial_forces")
        builder.ExportOutput(law.GetOutputPort("current_velocity_W"), "current_velocity_W")
        builder.ExportOutput(law.GetOutputPort("vehicle_hydro_wrench_V"),
                             "vehicle_hydro_wrench_V")
        builder.BuildInto(self)

    @property
    def model(self) -> HydrodynamicModel:
        """The resolved parameters (vehicle first)."""
        return self._model

    @property
    def force_law(self) -> HydrodynamicWrenches:
        """The Python force-law system inside (its context holds the lag history)."""
        return self._law

    def CalcHydroWrenches(self, plant_context, v_dot: np.ndarray,
                          current_velocity_W: np.ndarray | None = None,
                          fold_in: bool = True, return_rotations: bool = False):
        """See ``HydrodynamicWrenches.CalcHydroWrenches``."""
        return self._law.CalcHydroWrenches(plant_context, v_dot, current_velocity_W, fold_in,
                                           return_rotations)

    def CalcHydroMultibodyForces(self, plant_context, v_dot: np.ndarray,
                                 current_velocity_W: np.ndarray | None = None,
                                 fold_in: bool = True) -> MultibodyForces:
        """The wrenches of ``CalcHydroWrenches`` as MultibodyForces (for CalcInverseDynamics)."""
        plant = self._plant
        forces = MultibodyForces(plant)
        F_W = self.CalcHydroWrenches(plant_context, v_dot, current_velocity_W, fold_in)
        for body_index, p_BC, F in zip(self._S.body_indices, self._S.p_BC, F_W):
            body = plant.get_body(body_index)
            p_BC_W = plant.EvalBodyPoseInWorld(plant_context, body).rotation() @ p_BC
            body.AddInForce(plant_context, p_BC_W, SpatialForce(F), plant.world_frame(), forces)
        return forces


def generalized_hydro_forces(hydro: HydrodynamicForces, plant_context, v_dot: np.ndarray,
                             current_velocity_W: np.ndarray | None = None,
                             fold_in: bool = True) -> np.ndarray:
    """Hydrodynamic generalized forces (nv,) for a plant state and acceleration v̇.

    Buoyancy + drag + added mass of every hydro body, by the same force law as
    ``HydrodynamicForces`` (true accelerations instead of the lag). With fold_in=True
    these are the applied forces that, together with the welded added-mass bodies
    already in the plant's mass matrix, make up the hydrodynamics: underwater inverse
    dynamics is ``plant.CalcInverseDynamics(ctx, v̇, hydro.CalcHydroMultibodyForces(ctx,
    v̇)) − plant.CalcGravityGeneralizedForces(ctx)`` (Drake's inverse dynamics leaves
    gravity out; the fold-in bodies' weight there is cancelled by these forces).
    """
    plant = hydro._plant
    forces = hydro.CalcHydroMultibodyForces(plant_context, v_dot, current_velocity_W, fold_in)
    return plant.CalcGeneralizedForces(plant_context, forces)
