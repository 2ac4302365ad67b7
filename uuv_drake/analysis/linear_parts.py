"""Each part of the hover loop linearised on its own, at its own step.

The plant side's step x⁺ = A x + B w (Drake's ``Linearize`` on a bare plant, else
central differences of the discrete update; with HydrodynamicForces its unrestricted
update is stepped by a free-standing copy, ``_SceneStep``), the navigation measurement
m = C x, and the stabiliser's update x_c⁺ = A_c x_c + B_c m, u = C_c x_c. How the loop
is assembled from them: :mod:`uuv_drake.analysis.linearize`.
"""

import numpy as np
from pydrake.systems.framework import OutputPortSelection
from pydrake.systems.primitives import Linearize

from uuv_drake.analysis.plant_side import PlantSide
from uuv_drake.control.allocation import WRENCH_SIZE
from uuv_drake.control.navigation import pose_error
from uuv_drake.control.stabiliser import VehicleStabiliser

MEASUREMENT_SIZE = 2 * WRENCH_SIZE
"""Navigation outputs used by the stabiliser: pose_error_V (6) + V_V_measured (6)."""

__all__ = [
    "MEASUREMENT_SIZE",
    "STABILISER_GROUPS",
    "discrete_jacobians",
    "flat_discrete_state",
    "group_slices",
    "keep_updated_states",
    "linearize_plant_side",
    "linearize_stabiliser",
    "set_flat_discrete_state",
]


def flat_discrete_state(discrete_values) -> np.ndarray:
    return np.concatenate([discrete_values.get_vector(i).CopyToVector()
                           for i in range(discrete_values.num_groups())])


def set_flat_discrete_state(context, x: np.ndarray) -> None:
    state = context.get_mutable_discrete_state()
    start = 0
    for i in range(state.num_groups()):
        vector = state.get_mutable_vector(i)
        n = vector.size()
        vector.SetFromVector(x[start:start + n])
        start += n


def discrete_jacobians(system, context, input_ports, step_scale: float = 1e-6,
                        next_state=None, held=()):
    """Central differences of the discrete step w.r.t. state and inputs.

    ``next_state(context)`` gives the flat next state (default: the unique periodic
    discrete update); the state entries in ``held`` are not perturbed (their columns
    of A stay zero).
    """
    x0 = flat_discrete_state(context.get_discrete_state())
    u0 = [port.Eval(context).copy() for port in input_ports]
    if next_state is None:
        def next_state(c):
            return flat_discrete_state(system.EvalUniquePeriodicDiscreteUpdate(c))

    def step(x, u):
        set_flat_discrete_state(context, x)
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
    set_flat_discrete_state(context, x0)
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
    saved = flat_discrete_state(context.get_discrete_state())
    sub_context.SetDiscreteState(marker)
    flat = flat_discrete_state(context.get_discrete_state())
    start = int(np.flatnonzero(np.isclose(flat, marker[0]))[0])
    set_flat_discrete_state(context, saved)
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
        # HydrodynamicForces' state: [ν_{n−1}, ν_{n−2}] (12 per body), current_W (3),
        # steps seen (1).
        i_current = 12 * len(side.hydro.model.bodies)
        current, i_seen = slice(i_current, i_current + 3), i_current + 3
        if x_hydro.size != i_seen + 1:
            raise RuntimeError(
                f"linearize: HydrodynamicForces state has {x_hydro.size} entries, expected "
                f"12 per body + current (3) + steps seen (1) = {i_seen + 1}; update "
                "_SceneStep to the new state layout")
        x_hydro[current] = 0.0   # still water
        x_hydro[i_seen] = 2.0    # past the start-up steps: full extrapolation
        hydro_context.SetDiscreteState(x_hydro)
        self.held = np.arange(self._slice.start + i_current, self._slice.stop)
        self._shadow = side.hydro_shadow
        self._shadow_context = self._shadow.CreateDefaultContext()
        self._simulator = Simulator(self._shadow, self._shadow_context)
        self._h = side.plant.time_step()

    def __call__(self, context) -> np.ndarray:
        x_next = flat_discrete_state(self._side.system.EvalUniquePeriodicDiscreteUpdate(context))
        plant = self._side.plant
        shadow, shadow_context = self._shadow, self._shadow_context
        shadow.GetInputPort("body_poses").FixValue(
            shadow_context, plant.get_body_poses_output_port().Eval(self._plant_context))
        shadow.GetInputPort("body_spatial_velocities").FixValue(
            shadow_context,
            plant.get_body_spatial_velocities_output_port().Eval(self._plant_context))
        shadow_context.SetTime(0.0)
        shadow_context.SetDiscreteState(
            flat_discrete_state(context.get_discrete_state())[self._slice])
        self._simulator.Initialize()
        self._simulator.AdvanceTo(self._h)  # exactly the update at t = 0
        x_next[self._slice] = shadow_context.get_discrete_state_vector().CopyToVector()
        return x_next


def linearize_plant_side(side: PlantSide):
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
        A, (B,) = discrete_jacobians(system, context, [side.wrench_port],
                                      next_state=step, held=held)
        method = "central differences of the plant + hydrodynamics step"
    else:
        # Python systems (no AutoDiff) and SceneGraph's abstract state rule Linearize out.
        A, (B,) = discrete_jacobians(system, context, [side.wrench_port])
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
    x_root = flat_discrete_state(context.get_discrete_state())

    def measure(x):
        set_flat_discrete_state(context, x)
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
    set_flat_discrete_state(context, x_root)
    return C


STABILISER_GROUPS = ["integral", "wrench", "thrust", "rotor", "arm_previous", "dob_z", "dob_r",
                     "thrust_lagged"]
"""The stabiliser's discrete state groups, in declaration order (control/stabiliser.py)."""


def keep_updated_states(A: np.ndarray, output: slice) -> np.ndarray:
    """``output``'s states (read by the rest of the loop) and every state they depend
    on through the update, directly or through other states (a path in the graph of
    A); the others are memory the update only writes (an output nothing reads) or
    leaves alone (a part switched off, such as an observer of gain zero)."""
    keep = set(range(output.start, output.stop))
    frontier = list(keep)
    while frontier:
        i = frontier.pop()
        for j in np.flatnonzero(A[i] != 0.0):
            if int(j) not in keep:
                keep.add(int(j))
                frontier.append(int(j))
    return np.array(sorted(keep))


def linearize_stabiliser(stabiliser: VehicleStabiliser):
    """Stabiliser update for its (integral, wrench) states: x⁺ = Ac x + Bc m, u = Cc x."""
    context = stabiliser.CreateDefaultContext()
    for name in ("pose_error_V", "V_V_measured", "wrench_arm_on_vehicle_C"):
        stabiliser.GetInputPort(name).FixValue(context, np.zeros(WRENCH_SIZE))
    ports = [stabiliser.GetInputPort("pose_error_V"), stabiliser.GetInputPort("V_V_measured")]
    A, (B_e, B_nu) = discrete_jacobians(stabiliser, context, ports)
    # The command and every state it depends on (the disturbance observer's when it is
    # on), whatever the stabiliser's state layout.
    wrench = group_slices(context, STABILISER_GROUPS)["wrench"]
    keep = keep_updated_states(A, wrench)
    Ac = A[np.ix_(keep, keep)]
    Bc = np.hstack([B_e, B_nu])[keep]
    Cc = np.zeros((WRENCH_SIZE, keep.size))
    Cc[:, np.searchsorted(keep, np.arange(wrench.start, wrench.stop))] = np.eye(WRENCH_SIZE)
    return Ac, Bc, Cc


def group_slices(context, names) -> dict:
    """Flat slice of each discrete state group of ``context``, by ``names`` in order."""
    state = context.get_discrete_state()
    out, start = {}, 0
    for i in range(state.num_groups()):
        n = state.get_vector(i).size()
        out[names[i] if i < len(names) else f"g{i}"] = slice(start, start + n)
        start += n
    return out
