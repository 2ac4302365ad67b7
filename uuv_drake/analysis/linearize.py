"""Linearised hover loop: closed-loop eigenvalues and per-DOF stability margins.

The full diagram is multi-rate (plant and hydrodynamics at the plant step h,
stabiliser at 100 Hz, navigation at 10 Hz with a ring-buffer delay) and holds
Python systems without AutoDiff, so Drake's ``Linearize`` cannot take it whole.
The loop is therefore assembled from linearised parts (a documented reduced
model), all at the stabiliser period T_s:

1. **Plant side** (MultibodyPlant + hydrodynamics + a vector wrench input on the
   hull, about the CB in V): its discrete step x⁺ = f(x, w) is linearised about
   station keeping (no current, trim wrench) with Drake's ``Linearize`` when
   every system in it supports AutoDiff, otherwise by central finite
   differences of ``EvalUniquePeriodicDiscreteUpdate`` (what ``Linearize``
   computes, by another route). The quaternion's scalar part is dropped (a
   decoupled unit-norm direction). The step is lifted to T_s with the wrench
   held: A_s = A^N, B_s = Σ A^j B, N = T_s/h.
2. **Thrusters**: a first-order lag ``actuator_time_constant_s`` on the wrench;
   allocation and the thrust curve are identity in the linear region (the loop
   is broken at the wrench command, upstream of them).
3. **Navigation**: the pose/velocity measurement of the Navigation system,
   differentiated w.r.t. the plant state, then a pure delay of
   D = round((delay_s + T_nav/2)/T_s) stabiliser periods: the 10 Hz
   sample-and-hold is replaced by its mean age T_nav/2 (an LTI approximation of
   a periodically time-varying element).
4. **Stabiliser**: its own discrete update (integral and latched wrench),
   differentiated w.r.t. its state and inputs, so the analysed arithmetic is the
   simulated arithmetic.

Margins of DOF i: the loop is broken at wrench command i (other DOFs closed);
L_i(z) = −(stabiliser output i)/(injected command i), evaluated on a log grid
up to Nyquist from the parts' frequency responses C (zI − A)⁻¹ B, the delay
z⁻ᴰ and the MIMO loop algebra (scipy.signal's SISO ``dfreqresp`` converts a
~200-state loop to a transfer function, which is ill-conditioned and gave
meaningless margins). The gain margin is the upper one (phase crossings above
the gain crossover); the integral action makes the translational loops
conditionally stable at very low frequency, which a lower margin would show.

The plant side of ``uuv-drake analyze`` is the real scene
(:func:`build_scene_plant_side`): vehicle + PUMA arm + tool from ``add_scene``,
``HydrodynamicForces`` on every hydro body (its velocity memory for the lagged
residual added mass is part of the linearised state), the arm held by the plant's
joint PD, the gains from ``effective_vehicle_inertia_V`` and the trim from
``restoring_wrench_V`` exactly as ``make_diagram`` builds them. A minimal rigid
vehicle (:func:`build_minimal_plant_side`) remains for fast unit tests of the
controller arithmetic; the report says which was used.
"""

import dataclasses
import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import (
    AddMultibodyPlant,
    ExternallyAppliedSpatialForce,
    MultibodyPlantConfig,
)
from pydrake.multibody.tree import RotationalInertia, SpatialInertia
from pydrake.systems.framework import DiagramBuilder, LeafSystem, OutputPortSelection
from pydrake.systems.primitives import Linearize

from uuv_drake.control.allocation import (
    WRENCH_SIZE,
    ThrustAllocator,
    allocation_matrix_from_geometry,
)
from uuv_drake.control.navigation import Navigation, NavigationConfig, pose_error
from uuv_drake.control.stabiliser import StabiliserConfig, VehicleStabiliser

DOF_NAMES = ("roll", "pitch", "yaw", "x", "y", "z")
"""The six DOFs in Drake order (rotations first)."""
MEASUREMENT_SIZE = 2 * WRENCH_SIZE
"""Navigation outputs used by the stabiliser: pose_error_V (6) + V_V_measured (6)."""

__all__ = [
    "DOF_NAMES",
    "HoverLinearization",
    "MinimalVehicleConfig",
    "PlantSide",
    "WrenchOnBody",
    "analyze_main",
    "build_minimal_hover_loop",
    "build_minimal_plant_side",
    "format_report",
    "linearize_hover",
    "linearize_loop",
]


@dataclasses.dataclass
class MinimalVehicleConfig:
    """A single rigid body standing in for the vehicle (tests; analysis before the scene).

    Defaults: the 300 kg, 2.0 × 1.0 × 0.8 m hull as a uniform box, neutrally buoyant
    with CG at CB, added mass folded into the body (isotropic translational part:
    the mean of surge/sway/heave), linear damping only.
    """

    mass_kg: float = 300.0
    inertia_kgm2: list[float] = dataclasses.field(default_factory=lambda: [41.0, 116.0, 125.0])
    """Principal rigid-body inertia about the CB [kg m²]."""
    added_mass_kg: float = 200.0
    """Isotropic translational added mass [kg]."""
    added_inertia_kgm2: list[float] = dataclasses.field(default_factory=lambda: [15.0, 60.0, 60.0])
    """Rotational added mass [kg m²]."""
    linear_damping: list[float] = dataclasses.field(
        default_factory=lambda: [20.0, 40.0, 40.0, 30.0, 60.0, 60.0]
    )
    """Linear damping, Drake order [N m s/rad ×3, N s/m ×3]."""
    time_step_s: float = 1e-3

    def inertia_V(self) -> np.ndarray:
        """Effective inertia per DOF, Drake order [kg m² ×3, kg ×3]."""
        return np.concatenate([np.asarray(self.inertia_kgm2) + self.added_inertia_kgm2,
                               np.full(3, self.mass_kg + self.added_mass_kg)])


class WrenchOnBody(LeafSystem):
    """A 6-vector wrench in V (about the body origin) minus linear damping, on one body.

    Input ports:
      wrench_V (6,)           [m [N m]; f [N]] about the body origin, in the body frame V
      body_poses              plant's body_poses
      body_spatial_velocities plant's body_spatial_velocities
    Output ports:
      spatial_forces          list[ExternallyAppliedSpatialForce] for the plant
    """

    def __init__(self, plant, body, linear_damping_V: np.ndarray | None = None):
        super().__init__()
        self._index = body.index()
        self._damping = (np.zeros(WRENCH_SIZE) if linear_damping_V is None
                         else np.asarray(linear_damping_V, dtype=float))
        self._wrench = self.DeclareVectorInputPort("wrench_V", WRENCH_SIZE)
        self._poses = self.DeclareAbstractInputPort(
            "body_poses", plant.get_body_poses_output_port().Allocate())
        self._velocities = self.DeclareAbstractInputPort(
            "body_spatial_velocities", plant.get_body_spatial_velocities_output_port().Allocate())
        self.DeclareAbstractOutputPort(
            "spatial_forces", lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            self._calc)

    def _calc(self, context, output):
        R_WV = self._poses.Eval(context)[self._index].rotation().matrix()
        V_WV = self._velocities.Eval(context)[self._index]
        nu_V = np.concatenate([R_WV.T @ V_WV.rotational(), R_WV.T @ V_WV.translational()])
        w = self._wrench.Eval(context) - self._damping * nu_V
        force = ExternallyAppliedSpatialForce()
        force.body_index = self._index
        force.p_BoBq_B = np.zeros(3)
        force.F_Bq_W = SpatialForce(R_WV @ w[:3], R_WV @ w[3:])
        output.set_value([force])


@dataclasses.dataclass
class PlantSide:
    """A plant-side system with a vector thrust-wrench input, ready to linearise."""

    system: object
    """Diagram (or plant) whose only discrete update is the plant step."""
    wrench_port: object
    """Its vector input port: thrust wrench about the CB in V, Drake order."""
    plant: object
    body: object
    """The hull body."""
    X_WS: RigidTransform
    trim_wrench_V: np.ndarray
    """Wrench input that holds the equilibrium."""
    inertia_V: np.ndarray
    """Effective inertia per DOF (rigid + added) [kg m², kg]."""
    description: str
    hydro: object = None
    """The HydrodynamicForces system inside ``system`` (it steps in an unrestricted
    update, which ``EvalUniquePeriodicDiscreteUpdate`` does not run); None if absent."""
    hydro_shadow: object = None
    """A second, free-standing HydrodynamicForces of the same plant and model, stepped
    by its own Simulator to compute the hydro state update from the pre-step state."""


def build_minimal_plant_side(
    vehicle: MinimalVehicleConfig | None = None, X_WS: RigidTransform | None = None
) -> PlantSide:
    """Minimal vehicle-only plant side (no gravity: neutral, CG at CB)."""
    vehicle = vehicle or MinimalVehicleConfig()
    builder = DiagramBuilder()
    plant, _ = _add_minimal_vehicle(builder, vehicle)
    X_WS = X_WS or RigidTransform()
    body = plant.GetBodyByName("hull")
    adapter = builder.AddSystem(WrenchOnBody(plant, body, vehicle.linear_damping))
    adapter.set_name("wrench_on_hull")
    builder.Connect(plant.get_body_poses_output_port(), adapter.GetInputPort("body_poses"))
    builder.Connect(plant.get_body_spatial_velocities_output_port(),
                    adapter.GetInputPort("body_spatial_velocities"))
    builder.Connect(adapter.get_output_port(), plant.get_applied_spatial_force_input_port())
    builder.ExportInput(adapter.GetInputPort("wrench_V"), "wrench_V")
    builder.ExportOutput(plant.get_state_output_port(), "plant_state")
    builder.ExportOutput(plant.get_body_poses_output_port(), "body_poses")
    builder.ExportOutput(plant.get_body_spatial_velocities_output_port(),
                         "body_spatial_velocities")
    diagram = builder.Build()
    plant.SetDefaultFloatingBaseBodyPose(body, X_WS)
    return PlantSide(diagram, diagram.GetInputPort("wrench_V"), plant, body, X_WS,
                     np.zeros(WRENCH_SIZE), vehicle.inertia_V(),
                     "minimal rigid vehicle (MinimalVehicleConfig)")


def _add_minimal_vehicle(builder: DiagramBuilder, vehicle: MinimalVehicleConfig):
    plant, scene_graph = AddMultibodyPlant(
        MultibodyPlantConfig(time_step=vehicle.time_step_s, use_sampled_output_ports=False), builder)
    plant.set_name("plant")
    plant.mutable_gravity_field().set_gravity_vector(np.zeros(3))
    inertia = np.asarray(vehicle.inertia_kgm2) + vehicle.added_inertia_kgm2
    plant.AddRigidBody("hull", SpatialInertia.MakeFromCentralInertia(
        vehicle.mass_kg + vehicle.added_mass_kg, np.zeros(3), RotationalInertia(*inertia)))
    plant.Finalize()
    return plant, scene_graph


def build_scene_plant_side(scenario) -> PlantSide:
    """The real plant side of ``scenario``: vehicle + arm (+ tool) from ``add_scene``, the
    hydrodynamics of every hydro body, the arm held by the plant's joint PD at its
    initial configuration, and a vector wrench input on the hull about the CB in V.

    Linearised in still water (current zero) about the station pose, at rest. The
    objects are left out (nothing touches them while hovering) and the plant does not
    sample its output ports, so a perturbed state is seen at once by the systems that
    read the plant's kinematics (the step itself is the same as with sampling).
    """
    import copy

    from pydrake.multibody.plant import ExternallyAppliedSpatialForceMultiplexer
    from pydrake.systems.primitives import ConstantVectorSource

    from uuv_drake.diagram import effective_vehicle_inertia_V, restoring_wrench_V
    from uuv_drake.plant.hydrodynamics import CurrentConfig, HydrodynamicForces
    from uuv_drake.plant.scene import ARM_JOINTS, add_scene

    multibody = copy.deepcopy(scenario.plant.multibody)
    multibody.use_sampled_output_ports = False
    still = dataclasses.replace(
        scenario, stages=[], objects=[], current=CurrentConfig(),
        plant=dataclasses.replace(scenario.plant, multibody=multibody))
    builder = DiagramBuilder()
    scene = add_scene(builder, still)
    plant = scene.plant
    hydro = builder.AddSystem(HydrodynamicForces(plant, scene.hydro_model, CurrentConfig(),
                                                 seed=scenario.seed))
    hydro.set_name("hydrodynamics")
    adapter = builder.AddSystem(WrenchOnBody(plant, scene.hull))
    adapter.set_name("wrench_on_hull")
    for system in (hydro, adapter):
        builder.Connect(plant.get_body_poses_output_port(), system.GetInputPort("body_poses"))
        builder.Connect(plant.get_body_spatial_velocities_output_port(),
                        system.GetInputPort("body_spatial_velocities"))
    mux = builder.AddSystem(ExternallyAppliedSpatialForceMultiplexer(2))
    mux.set_name("applied_force_mux")
    builder.Connect(hydro.GetOutputPort("spatial_forces"), mux.get_input_port(0))
    builder.Connect(adapter.get_output_port(), mux.get_input_port(1))
    builder.Connect(mux.get_output_port(), plant.get_applied_spatial_force_input_port())
    q_hold = np.asarray(scenario.arm.initial_q_rad, dtype=float)
    hold = builder.AddSystem(ConstantVectorSource(np.concatenate([q_hold, np.zeros(q_hold.size)])))
    hold.set_name("arm_hold")
    builder.Connect(hold.get_output_port(), plant.get_desired_state_input_port(scene.arm))
    zero = builder.AddSystem(ConstantVectorSource(np.zeros(len(ARM_JOINTS))))
    zero.set_name("arm_feedforward_zero")
    builder.Connect(zero.get_output_port(), plant.get_actuation_input_port(scene.arm))
    builder.ExportInput(adapter.GetInputPort("wrench_V"), "wrench_V")
    diagram = builder.Build()
    X_WS = scenario.vehicle.X_WV_station()
    plant.SetDefaultFloatingBaseBodyPose(scene.hull, X_WS)
    shadow = HydrodynamicForces(plant, scene.hydro_model, CurrentConfig(), seed=scenario.seed)
    return PlantSide(
        diagram, diagram.GetInputPort("wrench_V"), plant, scene.hull, X_WS,
        -restoring_wrench_V(scene, hydro, X_WS), effective_vehicle_inertia_V(scene),
        f"real scene (vehicle + PUMA arm{' + tool' if scene.tool is not None else ''}, "
        f"{len(scene.hydro_model.bodies)} hydro bodies, arm held by joint PD)",
        hydro=hydro, hydro_shadow=shadow)


def build_minimal_hover_loop(
    navigation: NavigationConfig,
    stabiliser: StabiliserConfig,
    thrust_limit_N: float,
    vehicle: MinimalVehicleConfig | None = None,
    X_WS: RigidTransform | None = None,
    seed: int = 0,
):
    """Minimal closed loop: rigid vehicle + wrench adapter + Navigation + VehicleStabiliser.

    The stabiliser outputs thrusts [N] (no rotor model, so its feed-forward rotor lead
    is off); a MatrixGain B turns them into the wrench on the hull. Returns (diagram, plant_side, navigation, stabiliser); the
    diagram exports ``wrench_arm_on_vehicle_C`` (added to the hull wrench and fed to the
    stabiliser's feedforward port).
    """
    from pydrake.systems.primitives import Adder, MatrixGain

    side = build_minimal_plant_side(vehicle, X_WS)
    builder = DiagramBuilder()
    plant_side = builder.AddSystem(side.system)
    plant_side.set_name("plant_side")
    B = allocation_matrix_from_geometry(stabiliser.geometry)
    allocator = ThrustAllocator(B, -thrust_limit_N, thrust_limit_N, stabiliser.allocation)
    nav = builder.AddSystem(Navigation(side.plant, side.body, side.X_WS, navigation, seed))
    nav.set_name("navigation")
    no_rotors = dataclasses.replace(stabiliser, feedforward_lead_s=0.0)
    ctrl = builder.AddSystem(VehicleStabiliser(no_rotors, allocator, side.inertia_V))
    ctrl.set_name("stabiliser")
    thrust_to_wrench = builder.AddSystem(MatrixGain(B))
    thrust_to_wrench.set_name("thrust_to_wrench")
    adder = builder.AddSystem(Adder(2, WRENCH_SIZE))
    adder.set_name("wrench_sum")

    builder.Connect(plant_side.GetOutputPort("body_poses"), nav.GetInputPort("body_poses"))
    builder.Connect(plant_side.GetOutputPort("body_spatial_velocities"),
                    nav.GetInputPort("body_spatial_velocities"))
    builder.Connect(nav.GetOutputPort("pose_error_V"), ctrl.GetInputPort("pose_error_V"))
    builder.Connect(nav.GetOutputPort("V_V_measured"), ctrl.GetInputPort("V_V_measured"))
    builder.Connect(ctrl.GetOutputPort("thrust_commands"), thrust_to_wrench.get_input_port())
    builder.Connect(thrust_to_wrench.get_output_port(), adder.get_input_port(0))
    builder.Connect(adder.get_output_port(), plant_side.GetInputPort("wrench_V"))
    builder.ExportInput(adder.get_input_port(1), "wrench_arm_on_vehicle_C")
    builder.ConnectToSame(adder.get_input_port(1), ctrl.GetInputPort("wrench_arm_on_vehicle_C"))
    builder.ExportOutput(plant_side.GetOutputPort("plant_state"), "plant_state")
    builder.ExportOutput(ctrl.GetOutputPort("wrench_command_V"), "wrench_command_V")
    diagram = builder.Build()
    return diagram, side, nav, ctrl


# ----------------------------------------------------------------------------------------
# Linearisation.


def _flat(discrete_values) -> np.ndarray:
    return np.concatenate([discrete_values.get_vector(i).CopyToVector()
                           for i in range(discrete_values.num_groups())])


def _set_flat(context, x: np.ndarray) -> None:
    state = context.get_mutable_discrete_state()
    start = 0
    for i in range(state.num_groups()):
        vector = state.get_mutable_vector(i)
        n = vector.size()
        vector.SetFromVector(x[start:start + n])
        start += n


def _discrete_jacobians(system, context, input_ports, step_scale: float = 1e-6,
                        next_state=None, held=()):
    """Central differences of the discrete step w.r.t. state and inputs.

    ``next_state(context)`` gives the flat next state (default: the unique periodic
    discrete update); the state entries in ``held`` are not perturbed (their columns
    of A stay zero).
    """
    x0 = _flat(context.get_discrete_state())
    u0 = [port.Eval(context).copy() for port in input_ports]
    if next_state is None:
        def next_state(c):
            return _flat(system.EvalUniquePeriodicDiscreteUpdate(c))

    def step(x, u):
        _set_flat(context, x)
        for port, value in zip(input_ports, u):
            port.FixValue(context, value)
        return next_state(context)

    A = np.zeros((x0.size, x0.size))
    held = {int(j) for j in held}
    for j in range(x0.size):
        if j in held:
            continue
        d = step_scale * max(1.0, abs(x0[j]))
        xp, xm = x0.copy(), x0.copy()
        xp[j] += d
        xm[j] -= d
        A[:, j] = (step(xp, u0) - step(xm, u0)) / (2 * d)
    Bs = []
    for k, port in enumerate(input_ports):
        B = np.zeros((x0.size, u0[k].size))
        for j in range(u0[k].size):
            d = step_scale * max(1.0, abs(u0[k][j]))
            up = [u.copy() for u in u0]
            um = [u.copy() for u in u0]
            up[k][j] += d
            um[k][j] -= d
            B[:, j] = (step(x0, up) - step(x0, um)) / (2 * d)
        Bs.append(B)
    _set_flat(context, x0)
    for port, value in zip(input_ports, u0):
        port.FixValue(context, value)
    return A, Bs


def _plant_state_slice(side: PlantSide, context) -> tuple[int, int]:
    """Where the plant's [q; v] sits in the plant-side system's flat discrete state."""
    if side.system is side.plant:
        return 0, side.plant.num_multibody_states()
    return _subsystem_state_slice(side.system, side.plant, context)


def _subsystem_state_slice(diagram, subsystem, context) -> tuple[int, int]:
    """Where ``subsystem``'s (single-group) discrete state sits in the root's flat state."""
    sub_context = subsystem.GetMyMutableContextFromRoot(context)
    x_sub = sub_context.get_discrete_state_vector().CopyToVector()
    marker = np.arange(1, x_sub.size + 1, dtype=float) * np.pi + 1e3
    saved = _flat(context.get_discrete_state())
    sub_context.SetDiscreteState(marker)
    flat = _flat(context.get_discrete_state())
    start = int(np.flatnonzero(np.isclose(flat, marker[0]))[0])
    _set_flat(context, saved)
    return start, start + x_sub.size


class _SceneStep:
    """The plant side's one-step map when it holds HydrodynamicForces.

    In the simulation the (sampled) plant and the hydrodynamics both step in unrestricted
    updates from the same pre-step state. Here the plant (unsampled) steps in its
    discrete update, evaluated with ``EvalUniquePeriodicDiscreteUpdate``; the hydro
    state (its velocity memory for the lagged residual added mass) is stepped by a
    free-standing copy of the system, given the same pre-step state and kinematics, and
    advanced one period by its own Simulator. Entries of the hydro state that are not
    dynamics of the linearised loop (the current, constant in still water, and the
    steps-seen counter) are held.
    """

    def __init__(self, side: PlantSide, context):
        from pydrake.systems.analysis import Simulator

        self._side = side
        self._plant_context = side.plant.GetMyContextFromRoot(context)
        self._slice = slice(*_subsystem_state_slice(side.system, side.hydro, context))
        hydro_context = side.hydro.GetMyMutableContextFromRoot(context)
        x_hydro = hydro_context.get_discrete_state_vector().CopyToVector()
        memory = 12 * len(side.hydro.model.bodies)  # [ν_{n−1}, ν_{n−2}] per body
        if x_hydro.size != memory + 4:
            raise RuntimeError(
                f"linearize: HydrodynamicForces state has {x_hydro.size} entries, expected "
                f"12 per body + current (3) + steps seen (1) = {memory + 4}; update "
                "_SceneStep to the new state layout")
        x_hydro[memory:memory + 3] = 0.0   # still water
        x_hydro[memory + 3] = 2.0          # past the start-up steps: full extrapolation
        hydro_context.SetDiscreteState(x_hydro)
        self.held = np.arange(self._slice.start + memory, self._slice.stop)
        self._shadow = side.hydro_shadow
        self._shadow_context = self._shadow.CreateDefaultContext()
        self._simulator = Simulator(self._shadow, self._shadow_context)
        self._h = side.plant.time_step()

    def __call__(self, context) -> np.ndarray:
        x_next = _flat(self._side.system.EvalUniquePeriodicDiscreteUpdate(context))
        plant = self._side.plant
        shadow, shadow_context = self._shadow, self._shadow_context
        shadow.GetInputPort("body_poses").FixValue(
            shadow_context, plant.get_body_poses_output_port().Eval(self._plant_context))
        shadow.GetInputPort("body_spatial_velocities").FixValue(
            shadow_context,
            plant.get_body_spatial_velocities_output_port().Eval(self._plant_context))
        shadow_context.SetTime(0.0)
        shadow_context.SetDiscreteState(_flat(context.get_discrete_state())[self._slice])
        self._simulator.Initialize()
        self._simulator.AdvanceTo(self._h)  # exactly the update at t = 0
        x_next[self._slice] = shadow_context.get_discrete_state_vector().CopyToVector()
        return x_next


def _linearize_plant_side(side: PlantSide):
    """(A, B, C_meas, h, kept, method): plant step x⁺ = A x + B w, measurement = C_meas x."""
    system = side.system
    context = system.CreateDefaultContext()
    side.wrench_port.FixValue(context, side.trim_wrench_V)
    h = side.plant.time_step()
    held = np.array([], dtype=int)
    if side.system is side.plant:
        # A bare MultibodyPlant supports AutoDiff: Drake's own linearisation.
        linear = Linearize(system, context, input_port_index=side.wrench_port.get_index(),
                           output_port_index=OutputPortSelection.kNoOutput)
        A, B = linear.A(), linear.B()
        method = "drake Linearize"
    elif side.hydro is not None:
        # Python systems (no AutoDiff), SceneGraph's abstract state and the hydro's
        # unrestricted update rule Linearize out.
        step = _SceneStep(side, context)
        held = step.held
        A, (B,) = _discrete_jacobians(system, context, [side.wrench_port],
                                      next_state=step, held=held)
        method = "central differences of the plant + hydrodynamics step"
    else:
        # Python systems (no AutoDiff) and SceneGraph's abstract state rule Linearize out.
        A, (B,) = _discrete_jacobians(system, context, [side.wrench_port])
        method = "central differences of the discrete update"
    start, _ = _plant_state_slice(side, context)
    # Drop the quaternion's scalar part (decoupled unit-norm direction) and the held
    # entries (constants of the linearised loop).
    qw_index = start + side.body.floating_positions_start()
    dropped = set(held.tolist()) | {qw_index}
    kept = np.array([i for i in range(A.shape[0]) if i not in dropped])
    A, B = A[np.ix_(kept, kept)], B[kept]
    C = _measurement_jacobian(side, context, kept)
    return A, B, C, h, method


def _measurement_jacobian(side: PlantSide, context, kept, step: float = 1e-7) -> np.ndarray:
    """d[pose_error_V; V_V]/dx through the Navigation measurement (no noise, no delay)."""
    plant = side.plant
    plant_context = plant.GetMyMutableContextFromRoot(context) if side.system is not plant \
        else context
    x_root = _flat(context.get_discrete_state())

    def measure(x):
        _set_flat(context, x)
        X_WV = plant.EvalBodyPoseInWorld(plant_context, side.body)
        V_WV = plant.EvalBodySpatialVelocityInWorld(plant_context, side.body)
        R = X_WV.rotation().matrix()
        e = pose_error(X_WV.translation(), R, side.X_WS)
        return np.concatenate([e, R.T @ V_WV.rotational(), R.T @ V_WV.translational()])

    C = np.zeros((MEASUREMENT_SIZE, kept.size))
    for col, j in enumerate(kept):
        xp, xm = x_root.copy(), x_root.copy()
        xp[j] += step
        xm[j] -= step
        C[:, col] = (measure(xp) - measure(xm)) / (2 * step)
    _set_flat(context, x_root)
    return C


def _linearize_stabiliser(stabiliser: VehicleStabiliser):
    """Stabiliser update for its (integral, wrench) states: x⁺ = Ac x + Bc m, u = Cc x."""
    context = stabiliser.CreateDefaultContext()
    for name in ("pose_error_V", "V_V_measured", "wrench_arm_on_vehicle_C"):
        stabiliser.GetInputPort(name).FixValue(context, np.zeros(WRENCH_SIZE))
    ports = [stabiliser.GetInputPort("pose_error_V"), stabiliser.GetInputPort("V_V_measured")]
    A, (B_e, B_nu) = _discrete_jacobians(stabiliser, context, ports)
    keep = np.arange(2 * WRENCH_SIZE)  # groups 0 (integral) and 1 (wrench) come first
    Ac = A[np.ix_(keep, keep)]
    Bc = np.hstack([B_e, B_nu])[keep]
    Cc = np.hstack([np.zeros((WRENCH_SIZE, WRENCH_SIZE)), np.eye(WRENCH_SIZE)])
    return Ac, Bc, Cc


@dataclasses.dataclass
class HoverLinearization:
    """Result of :func:`linearize_loop`."""

    period_s: float
    eigenvalues_z: np.ndarray
    """Closed-loop eigenvalues of the discrete loop at period_s."""
    phase_margin_deg: np.ndarray
    """Per DOF (Drake order); inf where |L| never crosses 1."""
    gain_margin_dB: np.ndarray
    """Per DOF; inf where the phase never crosses −180°."""
    crossover_radps: np.ndarray
    """Gain crossover frequency per DOF [rad/s] (nan where none)."""
    delay_samples: int
    plant_description: str
    method: str

    @property
    def spectral_radius(self) -> float:
        return float(np.abs(self.eigenvalues_z).max())

    @property
    def stable(self) -> bool:
        return self.spectral_radius < 1.0

    def continuous_eigenvalues(self) -> np.ndarray:
        """s = ln(z)/T_s of the nonzero eigenvalues (the delay line's z = 0 has none)."""
        z = self.eigenvalues_z[np.abs(self.eigenvalues_z) > 1e-12]
        return np.log(z.astype(complex)) / self.period_s


def linearize_loop(
    side: PlantSide,
    navigation: NavigationConfig,
    stabiliser: StabiliserConfig,
    actuator_time_constant_s: float = 0.0,
    frequency_points: int = 4000,
) -> HoverLinearization:
    """Assemble and analyse the reduced linear hover loop (see the module docstring)."""
    A, B, C_meas, h, method = _linearize_plant_side(side)
    T_s = 1.0 / stabiliser.update_rate_hz
    steps = round(T_s / h)
    A_s = np.linalg.matrix_power(A, steps)
    B_s = sum(np.linalg.matrix_power(A, j) for j in range(steps)) @ B
    n_p = A_s.shape[0]

    allocator = ThrustAllocator(np.eye(WRENCH_SIZE), -np.inf, np.inf, stabiliser.allocation)
    ctrl = VehicleStabiliser(stabiliser, allocator, side.inertia_V)
    Ac, Bc, Cc = _linearize_stabiliser(ctrl)
    n_c = Ac.shape[0]
    delay = round((navigation.delay_s + 0.5 / navigation.update_rate_hz) / T_s)
    n_t = WRENCH_SIZE if actuator_time_constant_s > 0.0 else 0
    lag = math.exp(-T_s / actuator_time_constant_s) if n_t else 0.0
    n_d = MEASUREMENT_SIZE * delay
    n = n_p + n_t + n_d + n_c
    ip, it, idl, ic = 0, n_p, n_p + n_t, n_p + n_t + n_d

    def loop(selection: np.ndarray):
        """A, B_inj, C_out with u_cmd = diag(selection) · u_ctrl + injected."""
        M = np.zeros((n, n))
        M[ip:it, ip:it] = A_s
        S = np.diag(selection)
        # Command into the plant (through the thruster lag when there is one).
        if n_t:
            M[ip:it, it:idl] = B_s
            M[it:idl, it:idl] = lag * np.eye(WRENCH_SIZE)
            M[it:idl, ic:] = (1 - lag) * S @ Cc
            inj_rows = slice(it, idl)
            inj_gain = 1 - lag
        else:
            M[ip:it, ic:] = B_s @ S @ Cc
            inj_rows = slice(ip, it)
            inj_gain = None
        # Measurement through the delay line.
        if delay:
            M[idl:idl + MEASUREMENT_SIZE, ip:it] = C_meas
            for k in range(1, delay):
                rows = slice(idl + k * MEASUREMENT_SIZE, idl + (k + 1) * MEASUREMENT_SIZE)
                cols = slice(idl + (k - 1) * MEASUREMENT_SIZE, idl + k * MEASUREMENT_SIZE)
                M[rows, cols] = np.eye(MEASUREMENT_SIZE)
            M[ic:, idl + (delay - 1) * MEASUREMENT_SIZE:idl + n_d] = Bc
        else:
            M[ic:, ip:it] = Bc @ C_meas
        M[ic:, ic:] = Ac
        B_inj = np.zeros((n, WRENCH_SIZE))
        B_inj[inj_rows] = inj_gain * np.eye(WRENCH_SIZE) if n_t else B_s
        C_out = np.zeros((WRENCH_SIZE, n))
        C_out[:, ic:] = Cc
        return M, B_inj, C_out

    A_cl, _, _ = loop(np.ones(WRENCH_SIZE))
    eigenvalues = np.linalg.eigvals(A_cl)

    # Frequency responses of the parts: plant (+ lag) u -> m, delay z^-D, controller m -> u.
    A_pt, B_pt, C_pt = _plant_with_lag(A_s, B_s, C_meas, lag, n_t)
    nyquist = math.pi / T_s
    omega = np.logspace(-3, math.log10(nyquist * 0.999), frequency_points)
    z = np.exp(1j * omega * T_s)
    P = _frequency_response(A_pt, B_pt, C_pt, z)          # (F, 12, 6)
    K = _frequency_response(Ac, Bc, Cc, z)                # (F, 6, 12)
    G = K @ (z[:, None, None] ** -delay * P)              # u_ctrl = G u_cmd, (F, 6, 6)
    pm = np.full(WRENCH_SIZE, np.inf)
    gm = np.full(WRENCH_SIZE, np.inf)
    wc = np.full(WRENCH_SIZE, np.nan)
    identity = np.eye(WRENCH_SIZE)
    for i in range(WRENCH_SIZE):
        # Loop i broken: u_cmd = S u_ctrl + e_i d  =>  u_ctrl = (I − G S)⁻¹ G e_i d.
        S = identity.copy()
        S[i, i] = 0.0
        closed = np.linalg.solve(identity - G @ S, G[:, :, i:i + 1])
        pm[i], gm[i], wc[i] = _margins(omega, -closed[:, i, 0])
    return HoverLinearization(T_s, eigenvalues, pm, gm, wc, delay, side.description, method)


def _plant_with_lag(A_s, B_s, C_meas, lag: float, n_t: int):
    """The lifted plant with the thrusters' first-order lag in front (if any)."""
    if not n_t:
        return A_s, B_s, C_meas
    n_p = A_s.shape[0]
    A = np.block([[A_s, B_s], [np.zeros((n_t, n_p)), lag * np.eye(n_t)]])
    B = np.vstack([np.zeros((n_p, n_t)), (1 - lag) * np.eye(n_t)])
    C = np.hstack([C_meas, np.zeros((C_meas.shape[0], n_t))])
    return A, B, C


def _frequency_response(A, B, C, z: np.ndarray) -> np.ndarray:
    """C (zI − A)⁻¹ B at each z, (len(z), outputs, inputs).

    Through the complex Schur form A = Q T Qᴴ (one O(n³) step): each frequency is then
    a triangular solve, O(n²) per input, and robust where A's eigenvectors are nearly
    parallel (the lifted plant's fast hydro-memory modes all sit near z = 0).
    """
    from scipy.linalg import schur, solve_triangular

    T, Q = schur(np.asarray(A, dtype=complex), output="complex")
    CQ = np.asarray(C) @ Q
    QB = Q.conj().T @ np.asarray(B)
    eye = np.eye(T.shape[0])
    out = np.empty((z.size, CQ.shape[0], QB.shape[1]), dtype=complex)
    for k, zk in enumerate(z):
        out[k] = CQ @ solve_triangular(zk * eye - T, QB, check_finite=False)
    return out


def _margins(omega: np.ndarray, L: np.ndarray) -> tuple[float, float, float]:
    """(phase margin [deg], gain margin [dB], crossover [rad/s]) of an open-loop response."""
    magnitude = np.abs(L)
    phase = np.unwrap(np.angle(L))
    pm, wc = np.inf, np.nan
    crossings = np.flatnonzero((magnitude[:-1] >= 1.0) & (magnitude[1:] < 1.0))
    for k in crossings:
        t = (0.0 - np.log(magnitude[k])) / (np.log(magnitude[k + 1]) - np.log(magnitude[k]))
        ph = phase[k] + t * (phase[k + 1] - phase[k])
        margin = (math.degrees(ph) + 180.0) % 360.0
        margin = margin if margin <= 180.0 else margin - 360.0
        if margin < pm:
            pm, wc = margin, float(omega[k] + t * (omega[k + 1] - omega[k]))
    # Upper gain margin: phase crossings of −180° (mod 360°) above the gain crossover.
    gm = np.inf
    wrapped = (phase + math.pi) % (2 * math.pi)
    above = omega[:-1] > (wc if np.isfinite(wc) else 0.0)
    for k in np.flatnonzero((np.abs(np.diff(wrapped)) > math.pi) & above):
        magnitude_at = math.sqrt(magnitude[k] * magnitude[k + 1])
        gm = min(gm, -20.0 * math.log10(max(magnitude_at, np.finfo(float).tiny)))
    return pm, gm, wc


# ----------------------------------------------------------------------------------------
# Scenario entry points.


def linearize_hover(scenario, plant_side: PlantSide | None = None) -> HoverLinearization:
    """Linearise the closed hover loop of ``scenario`` (no current) about station keeping,
    on the real scene (:func:`build_scene_plant_side`) unless ``plant_side`` is given."""
    side = plant_side if plant_side is not None else build_scene_plant_side(scenario)
    time_constant = float(scenario.thrusters.time_constant_s) if scenario.thrusters.enabled \
        else 0.0
    return linearize_loop(side, scenario.navigation, scenario.stabiliser, time_constant)


def format_report(report: HoverLinearization) -> str:
    """The eigenvalue summary and the per-DOF margin table, as text."""
    s = report.continuous_eigenvalues()
    slow = s[np.argsort(-s.real)][:6]
    lines = [
        f"hover loop: {report.plant_description}; plant linearised by {report.method}",
        (f"stabiliser period {report.period_s * 1e3:.1f} ms, navigation delay modelled as "
         f"{report.delay_samples} periods"),
        (f"closed loop: {report.eigenvalues_z.size} eigenvalues, max |z| = "
         f"{report.spectral_radius:.5f} -> {'STABLE' if report.stable else 'UNSTABLE'}"),
        "slowest continuous equivalents s = ln(z)/T [1/s]: "
        + ", ".join(f"{v.real:.3f}{v.imag:+.3f}j" for v in slow),
        "",
        f"{'DOF':<6} {'phase margin [deg]':>19} {'gain margin [dB]':>17} {'crossover [rad/s]':>18}",
    ]
    for i, name in enumerate(DOF_NAMES):
        lines.append(f"{name:<6} {report.phase_margin_deg[i]:>19.1f} "
                     f"{report.gain_margin_dB[i]:>17.1f} {report.crossover_radps[i]:>18.3f}")
    return "\n".join(lines)


def analyze_main(scenario_name: str, overrides) -> int:
    """Body of ``uuv-drake analyze SCENARIO``: print the report; 0 if stable, 1 if not."""
    from uuv_drake.scenarios import load_scenario

    scenario = load_scenario(scenario_name, list(overrides))
    report = linearize_hover(scenario)
    print(format_report(report))
    nav_filter = scenario.navigation_filter
    if nav_filter.enabled and nav_filter.feed_stabiliser:
        print("note: the loop above is linearised with the raw (delayed) navigation; the "
              "scenario's navigation_filter, which feeds its stabiliser, is not modelled")
    return 0 if report.stable else 1
