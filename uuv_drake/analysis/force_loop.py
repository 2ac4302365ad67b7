"""Linearised force loop at the pressing point: margins, bandwidth, step response, sweeps.

The tool presses the barrel with the set force F₀ (60 or 90 N), at rest. The loop is
assembled, like the hover loop (:mod:`uuv_drake.analysis.linearize`), from linearised
parts; here at the control cycle T (``arm_controller.period_s``, 4 ms). A documented
reduced model:

1. **Plant** (:mod:`uuv_drake.analysis.press_side`): the real scene's step (vehicle + arm
   + tool, hydrodynamics, the joint drives) by central differences at h = 1 ms, the
   contact as a normal spring-damper K, c measured from the hydroelastic contact at the
   pressing point (tangential friction left out), closed implicitly at each step; the
   torque observer (the diagram's own ``TorqueObserver``, linearised) steps with it at
   1 kHz; both lifted over the cycle with the drives' command held. The measured
   accelerations (encoder differences of the plant's last step) are the estimator's
   ``vdot_measured``; the vehicle's the ``vehicle_acceleration`` (the IMU as exact).
2. **Controllers in their order within the cycle**: the diagram's ``force_estimator``,
   ``force_pid`` and ``arm_controller`` (the systems ``make_diagram`` builds, with the
   controllers' believed model), each linearised by central differences of its own
   discrete update in a context of its own at the operating point; each reads what the
   stage before computed in the same cycle, as in the diagram.
3. **The vehicle under it**: the stabiliser's own update (its gains are continuous:
   natural frequency and damping) at the cycle instead of 100 Hz, on every state its
   command depends on (the disturbance observer's when it is on), with the rotor lead
   on its feed-forward; the thrusters' lag; the feed-forward of the estimated arm wrench
   (its complementary filter with the wrench predicted from the setpoint).
4. **Navigation, as the diagram connects it** (:func:`navigation_sources`): the raw
   navigation is a pure delay of round((delay_s + T_nav/2)/T) cycles on the pose and
   velocity (as in the hover analysis); the INS (``navigation_filter`` with its IMU),
   noise-free and its IMU exact, is the true pose: each delayed sample corrects it by
   its own error at its own time, zero here. barrel_cleaning feeds the INS to the
   stabiliser and to the double correction along a, the raw navigation to the double
   correction across a; the delay sweep varies the raw navigation's delay.

The arm controller's vehicle-pose filters hold rotation matrices: their memory is
linearised on SO(3)'s tangent space (:func:`_pose_memory_on_tangent`), so the 6
off-rotation directions of each filter stage, which the filter carries unchanged
(eigenvalues of exactly 1), are not in the model.

At rest the drives' smoothed Coulomb friction τ_c tanh(v/v_s) is linearised at v = 0, at
its steepest slope τ_c/v_s (494 N m s/rad on joint 1, 85 times its viscous 5.8). The
arm controller compensates it and the torque observer models it with the *believed*
τ_c (``controller_model.joint_coulomb_friction``); where the belief is over the truth
the difference is a negative damping of the joint, and the force estimate books the
observer's share as a tangential contact force that the feed-forward puts on the hull:
a slow loop (docs/analysis.md, "The slow mode").

The loop is broken at the force PID's output k (the extra displacement along a);
L(z) = −k_out/k_in with every other loop closed. Its phase and gain margins come from
``stability_margins``; the bandwidth is the closed-loop −3 dB frequency of L/(1+L). The
step response is that of the closed loop to the set force's step (or ramp), in the true
contact force along a. Stability is the closed loop's spectral radius.
"""

import dataclasses
import math

import numpy as np

from uuv_drake.analysis.linear_parts import (
    STABILISER_GROUPS,
    discrete_jacobians,
    flat_discrete_state,
    group_slices,
    keep_updated_states,
)
from uuv_drake.analysis.press_side import (
    PressLinearization,
    build_press_side,
    find_pressing_point,
    linearize_press_side,
    navigation_maps,
)
from uuv_drake.control.allocation import WRENCH_SIZE

__all__ = ["ForceLoopModel", "build_force_loop_model", "navigation_sources"]

NAVIGATION_SIZE = 12
"""The delayed navigation signal: [θ; p_WV; ω_V; v_V]."""


@dataclasses.dataclass
class _Part:
    """One controller's update x⁺ = A x + Σ B_port u_port, on its kept states."""

    A: np.ndarray
    B: dict
    x0: np.ndarray
    """The operating point's flat discrete state (all of it)."""
    kept: np.ndarray
    """The flat indices the linearisation perturbed (before a tangent-space reduction,
    which then maps some of them to fewer coordinates)."""
    groups: dict
    """Slice of each named state group in the part's own coordinates (those of A)."""


def _linearize_part(system, context, ports: dict, names, held_groups=(), held=()):
    """Central differences of ``system``'s periodic update at ``context`` (inputs fixed)."""
    groups = group_slices(context, names)
    held_idx = set(held)
    for g in held_groups:
        held_idx |= set(range(groups[g].start, groups[g].stop))
    A, Bs = discrete_jacobians(system, context, list(ports.values()), held=sorted(held_idx))
    x0 = flat_discrete_state(context.get_discrete_state())
    kept = np.array([i for i in range(x0.size) if i not in held_idx])
    renumber = {old: new for new, old in enumerate(kept)}
    kept_groups = {}
    for name, s in groups.items():
        idx = [renumber[i] for i in range(s.start, s.stop) if i in renumber]
        if idx:
            kept_groups[name] = slice(idx[0], idx[-1] + 1)
    return _Part(A[np.ix_(kept, kept)], {k: B[kept] for k, B in zip(ports, Bs)}, x0, kept,
                 kept_groups)


POSE_STAGE_SIZE = 12
"""One stage of the arm controller's vehicle-pose filter memory: [p_WV (3); R_WV (9)]."""


def _hat(w: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def _pose_memory_on_tangent(part: _Part, R_WV0: np.ndarray,
                            groups=("vehicle", "vehicle_axial")) -> _Part:
    """The pose-filter memories of ``part`` on SO(3)'s tangent space.

    The memory holds each filter stage's attitude as the 9 entries of a rotation matrix;
    central differences of those entries one at a time leave the rotations, and the 6
    symmetric (off-rotation) directions of each stage come out as eigenvalues of exactly
    1: the filter steps R ← exp(α θ) R, which carries a non-orthogonal part along
    unchanged. Those are not dynamics of the controller (its memory is a rotation). Here
    each stage's δR is written δR = [θ]× R₀ (θ in W, the perturbation R = exp(θ) R₀) and
    the step is mapped back by the least-squares inverse of that map: exact for the
    rotation directions (the update is smooth in the entries), the off-rotation ones
    removed. 12 states per stage become 6."""
    L = np.column_stack([(_hat(e) @ R_WV0).reshape(9) for e in np.eye(3)])   # (9, 3)
    P = np.linalg.pinv(L)                                                      # (3, 9)
    n = part.A.shape[0]
    rotation_rows = set()
    for name in groups:
        if name in part.groups:
            g = part.groups[name]
            for stage in range(g.start, g.stop, POSE_STAGE_SIZE):
                rotation_rows.add(stage + 3)
    new_index, i, r = {}, 0, 0
    blocks = []
    while i < n:
        if i in rotation_rows:
            blocks.append((i, 9, r, 3))
            for k in range(9):
                new_index[i + k] = r
            i, r = i + 9, r + 3
        else:
            blocks.append((i, 1, r, 1))
            new_index[i] = r
            i, r = i + 1, r + 1
    expand = np.zeros((n, r))
    project = np.zeros((r, n))
    for i, size, j, size_new in blocks:
        if size == 9:
            expand[i:i + 9, j:j + 3] = L
            project[j:j + 3, i:i + 9] = P
        else:
            expand[i, j] = project[j, i] = 1.0
    new_stop = {i + size - 1: j + size_new for i, size, j, size_new in blocks}
    groups_new = {name: slice(new_index[g.start], new_stop[g.stop - 1])
                  for name, g in part.groups.items()}
    return _Part(project @ part.A @ expand, {k: project @ B for k, B in part.B.items()},
                 part.x0, part.kept, groups_new)


@dataclasses.dataclass
class NavigationSources:
    """Where the controllers' vehicle pose comes from in the scenario's diagram."""

    stabiliser_ins: bool
    """The stabiliser reads the INS (the navigation filter on the hull's IMU)."""
    arm_axial: bool
    """The arm controller's double correction along a reads a pose source of its own."""
    arm_axial_ins: bool
    """... and that source is the INS (else the constant-velocity navigation filter)."""


def navigation_sources(scenario) -> NavigationSources:
    """As ``make_diagram`` connects them (diagram.py: the stabiliser's source, the arm
    controller's ``p/R_WV_axial``)."""
    f = scenario.navigation_filter
    return NavigationSources(
        stabiliser_ins=bool(f.enabled and f.feed_stabiliser and f.imu),
        arm_axial=bool(f.enabled and f.feed_arm_controller_axial
                       and scenario.arm_controller.double_correction),
        arm_axial_ins=bool(f.enabled and f.imu))


@dataclasses.dataclass
class ForceLoopModel:
    """The linearised parts at one pressing point; :meth:`assemble` closes them."""

    scenario: object
    force_N: float
    period_s: float
    press: PressLinearization
    observer: _Part
    estimator: _Part
    pid: _Part
    arm: _Part
    stabiliser: _Part
    E_stabiliser: np.ndarray
    E_arm: np.ndarray
    thruster_lag: float
    feedforward_lag: float
    """exp(−T/τ_f) of the feed-forward's filter (0: none)."""
    feedforward_from_setpoint: bool
    feedforward: bool
    sources: NavigationSources
    """The controllers' pose sources; the INS is modelled as the true pose, the raw
    navigation as the delay line."""

    def delay_cycles(self, delay_s: float | None = None) -> int:
        nav = self.scenario.navigation
        delay = nav.delay_s if delay_s is None else delay_s
        return round((delay + 0.5 / nav.update_rate_hz) / self.period_s)

    def assemble(self, stiffness_scale: float = 1.0, delay_s: float | None = None,
                 closed: bool = True):
        """(M, N, B_k, C): x⁺ = M x + N r (+ B_k u when ``closed`` is False, the loop
        broken at k), with the outputs C['force'] (true force along a), C['estimate'],
        C['k'] as rows on x; r the set force's change [N]."""
        return _assemble(self, stiffness_scale, self.delay_cycles(delay_s), closed)


def build_force_loop_model(scenario, force_N: float, diagram=None, press_side=None
                           ) -> ForceLoopModel:
    """Linearise every part at the pressing point of ``force_N`` (see the module)."""
    from pydrake.math import RigidTransform

    from uuv_drake.control.allocation import ThrustAllocator
    from uuv_drake.control.arm_ik import pose_filter_memory
    from uuv_drake.control.stabiliser import VehicleStabiliser
    from uuv_drake.diagram import make_diagram
    from uuv_drake.planning.phases import Phase
    from uuv_drake.plant.statics import effective_vehicle_inertia_V

    diagram = diagram if diagram is not None else make_diagram(scenario)
    systems = diagram.systems
    side = press_side if press_side is not None else build_press_side(scenario)
    point = find_pressing_point(side, scenario, force_N)
    press = linearize_press_side(side, scenario, point)
    T = scenario.arm_controller.period_s
    a = point.approach_W
    q0, tau0 = point.q_arm, point.torque_Nm
    arm_state0 = np.concatenate([q0, np.zeros(6)])
    plant_context = side.plant.GetMyContextFromRoot(point.context)
    x_plant0 = side.plant.GetPositionsAndVelocities(plant_context)
    X_WV = side.X_WS
    p0, R0 = X_WV.translation(), X_WV.rotation().matrix()

    # The torque observer (1 kHz): in static balance, its estimate is the drive torque.
    observer = systems.torque_observer
    ctx = observer.CreateDefaultContext()
    ports = {"motor_torque_command": observer.GetInputPort("motor_torque_command"),
             "arm_state": observer.GetInputPort("arm_state")}
    ports["motor_torque_command"].FixValue(ctx, tau0)
    ports["arm_state"].FixValue(ctx, arm_state0)
    for i, value in enumerate((tau0, np.zeros(6), tau0)):
        ctx.SetDiscreteState(i, value)
    observer_part = _linearize_part(observer, ctx, ports, ["estimate", "momentum", "drive"])

    # The force estimator.
    estimator = systems.force_estimator
    ctx = estimator.CreateDefaultContext()
    ctx.SetTime(1.0)  # past its start-up step
    ports = {name: estimator.GetInputPort(name) for name in (
        "tau_load_observed", "state", "vdot_measured", "vehicle_acceleration", "F_setpoint_W")}
    ports["tau_load_observed"].FixValue(ctx, tau0)
    ports["state"].FixValue(ctx, x_plant0)
    ports["vdot_measured"].FixValue(ctx, np.zeros(6))
    ports["vehicle_acceleration"].FixValue(ctx, np.zeros(6))
    ports["F_setpoint_W"].FixValue(ctx, force_N * a)
    estimator.GetInputPort("vdot_commanded").FixValue(ctx, np.zeros(6))
    estimator.GetInputPort("phase").FixValue(ctx, [float(Phase.PRESS)])
    names = ["learned", "F_G", "F_W", "wrench", "F_predicted", "wrench_predicted", "tau_id"]
    groups = group_slices(ctx, names)
    x = flat_discrete_state(ctx.get_discrete_state())
    x[groups["F_W"]] = force_N * a
    x[groups["F_predicted"]] = force_N * a
    ctx.SetDiscreteState(2, x[groups["F_W"]])
    ctx.SetDiscreteState(4, x[groups["F_predicted"]])
    estimator_part = _linearize_part(estimator, ctx, ports, names, held_groups=("learned",))

    # The force PID.
    pid = systems.force_pid
    ctx = pid.CreateDefaultContext()
    ports = {"force_setpoint_N": pid.GetInputPort("force_setpoint_N"),
             "F_W_estimated": pid.GetInputPort("F_W_estimated")}
    ports["force_setpoint_N"].FixValue(ctx, [force_N])
    ports["F_W_estimated"].FixValue(ctx, force_N * a)
    pid.GetInputPort("approach_W").FixValue(ctx, a)
    pid.GetInputPort("path_speed_mps").FixValue(ctx, [0.0])
    # k, integral, last force, derivative, time in band, reached, setpoint, integral2.
    ctx.SetDiscreteState(0, [0.0, 0.0, force_N, 0.0, 1.0, 1.0, force_N, 0.0])
    ctx.SetDiscreteState(1, [force_N, scenario.force_pid.friction_coefficient_prior, 0.0])
    # Held: the band timer, the latch, the segment's setpoint, μ̂ and the sliding latch.
    pid_part = _linearize_part(pid, ctx, ports, ["pid", "measure"], held=(4, 5, 6, 9, 10))

    # The arm controller, its pose sources as the diagram connects them (see the module).
    arm = systems.arm_controller
    ctx = arm.CreateDefaultContext()
    sources = navigation_sources(scenario)
    pose_inputs = ("p_WV_measured", "R_WV_measured") + (
        ("p_WV_axial", "R_WV_axial") if sources.arm_axial else ())
    ports = {name: arm.GetInputPort(name) for name in (
        "k_displacement_m", *pose_inputs, "arm_state", "F_setpoint_W")}
    ports["k_displacement_m"].FixValue(ctx, [0.0])
    for name in pose_inputs:
        ports[name].FixValue(ctx, p0 if name.startswith("p_") else R0.reshape(9))
    ports["arm_state"].FixValue(ctx, arm_state0)
    ports["F_setpoint_W"].FixValue(ctx, force_N * a)
    arm.GetInputPort("X_WG_desired").FixValue(ctx, RigidTransform(point.X_WG))
    arm.GetInputPort("V_WG_desired").FixValue(ctx, np.zeros(6))
    arm.GetInputPort("joint_move").FixValue(ctx, np.zeros(9))
    names = ["tau", "vdot", "q_d", "v_d", "vehicle", "vehicle_axial", "vdot_ff", "integral",
             "v_friction", "move"]
    memory = pose_filter_memory(p0, R0)
    for i, value in enumerate([tau0, np.zeros(6), q0, np.zeros(6), memory, memory]):
        ctx.SetDiscreteState(i, value)
    # The axial filter's memory is dynamics only when its source is connected.
    held = ["move"] + (["vehicle_axial"] if "vehicle_axial" in group_slices(ctx, names)
                       and not sources.arm_axial else [])
    arm_part = _pose_memory_on_tangent(_linearize_part(arm, ctx, ports, names,
                                                       held_groups=held), R0)

    # The stabiliser at the cycle (its gains are continuous-time), with the rotors' lag
    # the diagram gives it (its feed-forward lead, its observer's believed thrust).
    tau_thr = float(scenario.thrusters.time_constant_s)
    config = dataclasses.replace(scenario.stabiliser, update_rate_hz=1.0 / T)
    allocator = ThrustAllocator(np.eye(WRENCH_SIZE), -np.inf, np.inf, config.allocation)
    stabiliser = VehicleStabiliser(config, allocator, effective_vehicle_inertia_V(side.scene),
                                   rotor_time_constant_s=tau_thr)
    stabiliser_part = linearize_stabiliser_part(stabiliser)

    E_stab, E_arm = navigation_maps(X_WV, R0)
    tau_ff = float(scenario.stabiliser.feedforward_filter_s)
    return ForceLoopModel(
        scenario, force_N, T, press, observer_part, estimator_part, pid_part, arm_part,
        stabiliser_part, E_stab, E_arm,
        math.exp(-T / tau_thr) if tau_thr > 0 else 0.0,
        math.exp(-T / tau_ff) if tau_ff > 0 else 0.0,
        bool(scenario.stabiliser.feedforward_from_setpoint),
        bool(scenario.stabiliser.feedforward), sources)




def linearize_stabiliser_part(stabiliser) -> _Part:
    """The stabiliser's update at zero pose error, velocity and arm wrench, on every
    state its update reads (the integral, the latched feed-forward for the rotor lead,
    the disturbance observer's when it is on) and its command ``rotor`` (the thrust
    commands: with the identity allocation and thrust curve of the analysis, the thrusts
    plus the feed-forward's rotor lead); the rest is memory only written."""
    ctx = stabiliser.CreateDefaultContext()
    ports = {name: stabiliser.GetInputPort(name) for name in (
        "pose_error_V", "V_V_measured", "wrench_arm_on_vehicle_C")}
    for port in ports.values():
        port.FixValue(ctx, np.zeros(WRENCH_SIZE))
    groups = group_slices(ctx, STABILISER_GROUPS)
    A, Bs = discrete_jacobians(stabiliser, ctx, list(ports.values()))
    keep = keep_updated_states(A, groups["rotor"])
    position = {int(j): i for i, j in enumerate(keep)}
    kept_groups = {}
    for name, g in groups.items():
        rows = [position[j] for j in range(g.start, g.stop) if j in position]
        if rows:
            kept_groups[name] = slice(rows[0], rows[-1] + 1)
    return _Part(A[np.ix_(keep, keep)], {k: B[keep] for k, B in zip(ports, Bs)},
                 flat_discrete_state(ctx.get_discrete_state()), keep, kept_groups)


def _lifted_plant(model: ForceLoopModel, stiffness_scale: float):
    """The plant + observer over one cycle, the contact closed: ([xp; xo]⁺ = Φ [xp; xo] +
    Γ [τ; w]), the 3-substep map for the previous velocity, and the contact-force row."""
    p = model.press
    n_p = p.A.shape[0]
    a = p.approach_W
    nnT = np.outer(a, a)
    # Force on the tool: −n nᵀ (K δp_P + c δv_P); n = −a, so n nᵀ = a aᵀ.
    G = -nnT @ (stiffness_scale * p.stiffness_N_per_m * p.C_contact[:3]
                + p.damping_Ns_per_m * p.C_contact[3:])
    implicit = np.linalg.inv(np.eye(n_p) - p.B_force @ G)
    A1, Bt1, Bw1 = implicit @ p.A, implicit @ p.B_torque, implicit @ p.B_wrench
    o = model.observer
    n_o = o.A.shape[0]
    Phi = np.block([[A1, np.zeros((n_p, n_o))],
                    [o.B["arm_state"] @ p.C_arm_state, o.A]])
    Gam = np.block([[Bt1, Bw1], [o.B["motor_torque_command"], np.zeros((n_o, 6))]])
    steps = round(model.period_s / p.period_s)
    Phi_k, Gam_k = np.eye(n_p + n_o), np.zeros_like(Gam)
    lifted = []
    for _ in range(steps):
        Gam_k = Phi @ Gam_k + Gam
        Phi_k = Phi @ Phi_k
        lifted.append((Phi_k.copy(), Gam_k.copy()))
    force_row = -(a @ G)   # the force on the object along a, on xp
    return lifted[-1], lifted[-2] if steps > 1 else (np.eye(n_p + n_o), np.zeros_like(Gam)), \
        force_row, n_p, n_o


def _assemble(model: ForceLoopModel, stiffness_scale: float, delay: int, closed: bool):
    p = model.press
    (Phi, Gam), (Phi3, Gam3), force_row, n_p, n_o = _lifted_plant(model, stiffness_scale)
    nv = p.C_velocity.shape[0]
    e, c, a_part, s = model.estimator, model.pid, model.arm, model.stabiliser
    sizes = [("plant", n_p + n_o), ("v_prev", nv), ("est", e.A.shape[0]),
             ("pid", c.A.shape[0]), ("arm", a_part.A.shape[0]), ("stab", s.A.shape[0]),
             ("thr", 6), ("ff", 6), ("delay", NAVIGATION_SIZE * delay)]
    idx, start = {}, 0
    for name, n in sizes:
        idx[name] = slice(start, start + n)
        start += n
    n = start
    M = np.zeros((n, n))
    N = np.zeros((n, 1))
    Bk = np.zeros((n, 1))

    def sel(block, sub=None):
        """Selection (rows) of a block's state (or of a slice within it)."""
        S = np.zeros((idx[block].stop - idx[block].start, n))
        S[:, idx[block]] = np.eye(S.shape[0])
        return S if sub is None else S[sub]

    xp_sel = sel("plant", slice(0, n_p))
    tau_sel = sel("arm", a_part.groups["tau"])
    thr_sel = sel("thr")
    # The plant and observer over the cycle, with the command τ_k and the wrench w_k = thr.
    u_rows = np.vstack([tau_sel, thr_sel])
    M[idx["plant"]] = Phi @ sel("plant") + Gam @ u_rows
    M[idx["v_prev"]] = p.C_velocity @ (Phi3 @ sel("plant") + Gam3 @ u_rows)[:n_p]
    xp_new, xo_new = M[idx["plant"]][:n_p], M[idx["plant"]][n_p:]
    v_new = p.C_velocity @ xp_new
    vdot_new = (v_new - M[idx["v_prev"]]) / p.period_s
    h_vdot_arm, h_vdot_vehicle = vdot_new[p.arm_v], vdot_new[p.vehicle_v]
    a_W = p.approach_W.reshape(3, 1)
    # The estimator, on the observer's and the plant's new values.
    tau_load = xo_new[model.observer.groups["estimate"]]
    M[idx["est"]] = (e.A @ sel("est") + e.B["tau_load_observed"] @ tau_load
                     + e.B["state"] @ (p.C_plant_state @ xp_new)
                     + e.B["vdot_measured"] @ h_vdot_arm
                     + e.B["vehicle_acceleration"] @ h_vdot_vehicle)
    N[idx["est"]] = e.B["F_setpoint_W"] @ a_W
    F_est = M[idx["est"]][e.groups["F_W"]]
    F_est_N = N[idx["est"]][e.groups["F_W"]]
    # The PID, on the new estimate.
    M[idx["pid"]] = c.A @ sel("pid") + c.B["F_W_estimated"] @ F_est
    N[idx["pid"]] = c.B["F_W_estimated"] @ F_est_N + c.B["force_setpoint_N"]
    k_row, k_N = M[idx["pid"]][c.groups["pid"]][:1], N[idx["pid"]][c.groups["pid"]][:1]
    # The arm controller, on the new k, the arm's new state and the delayed navigation.
    tap = (sel("delay", slice(NAVIGATION_SIZE * (delay - 1), NAVIGATION_SIZE * delay))
           if delay else p.C_navigation @ xp_sel)
    # The INS: the true pose (noise-free, its IMU propagation exact), at the cycle's end.
    ins = p.C_navigation @ xp_new
    nav_arm = model.E_arm @ tap
    arm_state_new = p.C_arm_state @ xp_new
    M[idx["arm"]] = (a_part.A @ sel("arm") + a_part.B["p_WV_measured"] @ nav_arm[:3]
                     + a_part.B["R_WV_measured"] @ nav_arm[3:]
                     + a_part.B["arm_state"] @ arm_state_new)
    if model.sources.arm_axial:
        axial = model.E_arm @ (ins if model.sources.arm_axial_ins else tap)
        M[idx["arm"]] += (a_part.B["p_WV_axial"] @ axial[:3]
                          + a_part.B["R_WV_axial"] @ axial[3:])
    N[idx["arm"]] = a_part.B["F_setpoint_W"] @ a_W
    if closed:
        M[idx["arm"]] += a_part.B["k_displacement_m"] @ k_row
        N[idx["arm"]] += a_part.B["k_displacement_m"] @ k_N
    else:
        Bk[idx["arm"]] = a_part.B["k_displacement_m"]
    # The vehicle: the feed-forward filter, the stabiliser, the thrusters, the delay line.
    wrench = sel("est", e.groups["wrench"])
    predicted = sel("est", e.groups["wrench_predicted"])
    ff_in = wrench - predicted if model.feedforward_from_setpoint else wrench
    lag = model.feedforward_lag
    M[idx["ff"]] = lag * sel("ff") + (1 - lag) * ff_in
    ff_out = sel("ff") + (predicted if model.feedforward_from_setpoint else 0.0)
    nav_stab = model.E_stabiliser @ (p.C_navigation @ xp_sel if model.sources.stabiliser_ins
                                     else tap)
    M[idx["stab"]] = (s.A @ sel("stab") + s.B["pose_error_V"] @ nav_stab[:6]
                      + s.B["V_V_measured"] @ nav_stab[6:])
    if model.feedforward:
        M[idx["stab"]] += s.B["wrench_arm_on_vehicle_C"] @ ff_out
    t = model.thruster_lag
    M[idx["thr"]] = t * thr_sel + (1 - t) * sel("stab", s.groups["rotor"])
    if delay:
        d = idx["delay"]
        M[d.start:d.start + NAVIGATION_SIZE] = p.C_navigation @ xp_sel
        for j in range(1, delay):
            rows = slice(d.start + j * NAVIGATION_SIZE, d.start + (j + 1) * NAVIGATION_SIZE)
            M[rows] = sel("delay", slice((j - 1) * NAVIGATION_SIZE, j * NAVIGATION_SIZE))
    outputs = {"force": force_row @ xp_sel,
               "estimate": (a_W.T @ sel("est", e.groups["F_W"]))[0],
               "k": sel("pid", c.groups["pid"])[0]}
    return M, N, Bk, outputs
