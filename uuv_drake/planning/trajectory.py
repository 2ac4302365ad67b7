"""ToolTrajectorySource: plays a sequence of tool paths with approach, press, run,
release and retract phases, and the force setpoint profile.

The paths arrive already transferred (eq. 3), projected and smoothed
(``planning.smoothing.SmoothPath`` in W); the phases through them are planned by
``planning.phases.plan_phases``. The paper's rule that the tool moves along
the path only once the set force is established at its first point is the
PRESS phase: the system holds the pose there until its ``force_reached`` input
is true. The progress through the phases is discrete state advanced by a
periodic update, so every output is a function of the state alone (not of t).
"""


import dataclasses
import math
from collections.abc import Sequence

import numpy as np
from pydrake.common.containers import namedview
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import (
    BasicVector,
    Context,
    DiscreteValues,
    LeafSystem,
    ValueProducer,
)

from uuv_drake.errors import ScenarioError
from uuv_drake.planning.phases import Phase, PhaseSegment, TrajectoryConfig, plan_phases
from uuv_drake.planning.smoothing import SmoothPath
from uuv_drake.plant.arm_model import tool_tip_radius_m

# Phase (the values of the phase output) and TrajectoryConfig (this system's config) are
# defined with the plan, in planning.phases, and belong to this system's interface too.
__all__ = [
    "JOINT_MOVE_SIZE",
    "Phase",
    "ToolTrajectorySource",
    "TrajectoryConfig",
    "TrajectoryState",
]


TrajectoryState = namedview("TrajectoryState", ["phase_number", "tau_s", "aborted",
                                                 "abort_tau_s"])
"""Names of the (4,) discrete state: the number of the current phase in the plan (−1: WAIT,
no plan yet), the time spent in it τ [s], whether the plan was aborted (0/1: then the
phase and τ stay where the abort found them) and the time since the abort [s]."""


def _state(phase_number: int, tau_s: float) -> np.ndarray:
    """The discrete state vector (``TrajectoryState``) of a phase number and τ."""
    state = TrajectoryState(np.zeros(len(TrajectoryState.get_fields())))
    state.phase_number = float(phase_number)
    state.tau_s = tau_s
    return state[:]


# The joint_move output: [active (0/1), λ, dλ/dt, q_end (6)] (the arm controller reads it).
_MOVE_ACTIVE, _MOVE_FRACTION, _MOVE_RATE, _MOVE_Q_END = 0, 1, 2, slice(3, 9)
JOINT_MOVE_SIZE = 9


def _joint_move_vector(fraction: float, rate: float, q_end: np.ndarray) -> np.ndarray:
    """The joint_move output of a joint-space transit at λ = fraction, dλ/dt = rate."""
    move = np.zeros(JOINT_MOVE_SIZE)
    move[_MOVE_ACTIVE] = 1.0
    move[_MOVE_FRACTION] = fraction
    move[_MOVE_RATE] = rate
    move[_MOVE_Q_END] = q_end
    return move


@dataclasses.dataclass(frozen=True)
class _Plan:
    """The run-time paths and the phases planned through them (a cache entry's value).

    Never mutated once made, so a copy of a Context may share it."""

    paths: tuple = ()
    phases: tuple = ()

    def made_from(self, paths) -> bool:
        """Whether this plan was made from these very path objects."""
        return len(paths) == len(self.paths) and all(
            new is old for new, old in zip(paths, self.paths))

    def __deepcopy__(self, memo) -> "_Plan":
        return self


@dataclasses.dataclass
class _Sample:
    X_WG: RigidTransform
    V_WG: np.ndarray
    force_N: float
    a_W: np.ndarray
    s_m: float
    phase: int
    path_index: int
    joint_move: np.ndarray = dataclasses.field(default_factory=lambda: _NO_JOINT_MOVE)
    s_dot_mps: float = 0.0
    F_W: np.ndarray | None = None
    """The set force of the tool on the object, W [N]; None = force_N a_W."""
    roll_weight: float = -1.0
    """The IK's weight of the tool roll in this phase; −1: the controller's own."""
    station_offset_W: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(3))
    """Where the vehicle is asked to hover, from the station, W [m]."""
    station_velocity_W: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(3))
    """Its rate of change, W [m/s]."""


def _weight(seg: PhaseSegment) -> float:
    return -1.0 if seg.roll_weight is None else float(seg.roll_weight)


def _station(seg: PhaseSegment, lam: float = 0.0) -> np.ndarray:
    if seg.station_offsets_W_m is None:
        return np.zeros(3)
    start, end = seg.station_offsets_W_m
    return start + lam * (end - start)


def _station_rate(seg: PhaseSegment, lam_dot: float) -> np.ndarray:
    if seg.station_offsets_W_m is None:
        return np.zeros(3)
    start, end = seg.station_offsets_W_m
    return lam_dot * (end - start)


_NO_JOINT_MOVE = np.zeros(JOINT_MOVE_SIZE)


class ToolTrajectorySource(LeafSystem):
    """Desired tool pose, velocity and force setpoint along a sequence of paths.

    Plays ``plan_phases(paths, config, X_WG_initial)``. A discrete state
    [phase number, time in phase τ] advances every ``update_period_s``; PRESS
    holds the first point of a path, ramps the force up over ``press_ramp_s``
    and waits there, for any length of time, until ``force_reached`` is true
    (the paper: the motion starts only once the set force is established at the
    path's first point). Outputs depend on the state only (no direct
    feedthrough from the input, no dependence on t).

    Tool frame G: z_G = a (approach, into the surface), x_G = b (along the
    motion), y_G = a × b; G's origin is the tip-sphere centre,
    ``tip_radius_m`` (the tool's tip sphere, :func:`plan_phases`) ``+
    contact_clearance_m`` off the surface point along −a (the force loop's k closes
    the clearance).

    With ``paths=None`` the paths arrive at run time on the abstract input
    ``planned_paths`` (a list of SmoothPath, empty until the object has been
    identified and the paths transferred and projected, see
    ``planning.planner.PathPlanner``); until then the tool holds
    ``X_WG_initial`` (phase WAIT).

    With ``transit_planner`` (:class:`uuv_drake.planning.rehearsal.TransitPlanner`)
    and ``q_initial`` (the arm's configuration at ``X_WG_initial``), the moves across
    are joint-space moves (``joint_move`` port) to configurations chosen by
    rehearsing each path, and each path is run with the tool roll that rehearsal
    chose (see :func:`plan_phases`).

    ``friction_fade_speed_mps``: the path speed over which the expected friction of
    ``F_expected_W`` fades in and out (w = tanh(ṡ / it)) [m/s]; a smoothing of sign(ṡ),
    not a scenario's parameter.

    Input ports:
      force_reached (1,)      1 if the contact force has reached its setpoint, else 0
      planned_paths           (only with paths=None) list[SmoothPath] in W
    Output ports:
      X_WG_desired (abstract RigidTransform)  desired pose of G in W
      p_WG_desired (3,)       desired position of G in W [m]
      R_WG_desired (9,)       desired R_WG, row-major flattened (R.flatten()) [-]
      V_WG_desired (6,)       desired spatial velocity of G in W, Drake order
                              [ω_WG_W (rad/s), v_WG_W (m/s)]
      F_setpoint_W (3,)       force the tool is to exert on the object, W [N]
                              (= force_setpoint_N · a)
      force_setpoint_N (1,)   its magnitude along a [N]
      F_expected_W (3,)       the force with the expected sliding friction
                              (``friction_coefficient``), W [N]
      approach_W (3,)         unit approach direction a (= +z of G desired), W [-]
      path_s_m (1,)           arc length reached along the current path [m]
      path_speed_mps (1,)     its rate ds/dt while a path runs, else 0 [m/s]
      phase (1,)              ``Phase`` value (TRANSIT 0 … DONE 7)
      path_index (1,)         index of the current path in ``paths``
      joint_move (9,)         [active (0/1), λ, dλ/dt, q_end (6)]: during a joint-space
                              transit the arm goes q_start + λ (q_end − q_start), q_start
                              being where the move found it [-, -, 1/s, rad]
      tool_roll_weight (1,)   the weight of the tool's roll in the arm controller's IK in
                              this phase; −1: the controller's own (1 through a path run
                              with a planned roll, ``roll_planner``) [-]
      station_offset_W (3,)   where the vehicle is asked to hover, from its station, W
                              (the paths' ``station_offset_W_m``, moved to across the
                              transit before each path) [m]
      station_velocity_W (3,) its rate of change, W [m/s]
    Input ports:
      force_reached (1,)      the force loop's "set force established" (PRESS waits on it)
      planned_paths           the paths (abstract; only without ``paths`` given)
      abort (1,)              > 0.5: abort the plan (the safety monitor): the tool backs
                              off along −a by ``retract_distance_m`` from where it is,
                              with no force, and holds (optional)
    """

    def __init__(
        self,
        paths: Sequence[SmoothPath] | None,
        config: TrajectoryConfig | None = None,
        X_WG_initial: RigidTransform | None = None,
        transit_planner=None,
        q_initial: np.ndarray | None = None,
        friction_fade_speed_mps: float = 0.002,
        roll_planner=None,
        tip_radius_m: float | None = None,
        friction_coefficient: float = 0.0,
    ) -> None:
        """``friction_coefficient``: μ of the friction in the expected contact force
        ``F_expected_W`` while the path runs [-]: F* (a + μ w t̂), t̂ the path's direction
        across a, w = tanh(ṡ / v_f), v_f = ``friction_fade_speed_mps``. A sliding tool
        drags the object along with μN; the stabiliser's predicted contact wrench (from
        ``F_expected_W``) then carries it rather than the estimate's lag. 0: along a
        only. The diagram passes the force loop's prior μ̂
        (``force_pid.friction_coefficient_prior``). ``F_setpoint_W``, which the arm
        controller pushes with, stays F* a."""
        super().__init__()
        self._friction_coefficient = float(friction_coefficient)
        self._config = config or TrajectoryConfig()
        self._tip_radius_m = tool_tip_radius_m() if tip_radius_m is None else tip_radius_m
        self._friction_fade_speed_mps = friction_fade_speed_mps
        self._X_WG_initial = X_WG_initial
        self._transit = (transit_planner, q_initial)
        self._roll_planner = roll_planner
        self._dynamic = paths is None
        if self._dynamic:
            if X_WG_initial is None:
                raise ScenarioError("ToolTrajectorySource without paths needs X_WG_initial")
            self._paths, self._plan = [], []
        else:
            self._paths = list(paths)
            self._plan = plan_phases(self._paths, self._config, X_WG_initial, *self._transit,
                                     tip_radius_m=self._tip_radius_m,
                                     roll_planner=self._roll_planner)
        self._period = self._config.update_period_s

        self._force_reached = self.DeclareVectorInputPort(name="force_reached", size=1)
        self._abort = self.DeclareVectorInputPort(name="abort", size=1)
        self._planned_paths = None
        if self._dynamic:
            self._planned_paths = self.DeclareAbstractInputPort(
                "planned_paths", AbstractValue.Make([]))
        self._state_index = self.DeclareDiscreteState(_state(-1 if self._dynamic else 0, 0.0))
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=self._period, offset_sec=self._period, update=self._advance
        )
        # The plan through the run-time paths, in the Context: a cache entry of the
        # planned_paths input (made once when the paths arrive, see _calc_plan).
        self._plan_entry = None
        if self._dynamic:
            self._plan_entry = self.DeclareCacheEntry(
                description="plan of the planned paths",
                value_producer=ValueProducer(
                    allocate=lambda: AbstractValue.Make(_Plan()), calc=self._calc_plan),
                prerequisites_of_calc={self._planned_paths.ticket()})
        # One evaluation per step, whichever of the eleven outputs asks first (a cache
        # entry: the others read it without calling back into Python's evaluate).
        self._sample_entry = self.DeclareCacheEntry(
            description="trajectory sample",
            value_producer=ValueProducer(
                allocate=lambda: AbstractValue.Make(_Sample(
                    RigidTransform(), np.zeros(6), 0.0, np.zeros(3), 0.0, int(Phase.WAIT), 0)),
                calc=lambda context, value: value.set_value(self._evaluate_in(context))),
            prerequisites_of_calc=({self.xd_ticket(), self._plan_entry.ticket()}
                                   if self._dynamic else {self.xd_ticket()}))
        deps = {self._sample_entry.ticket()}
        self.DeclareAbstractOutputPort(
            "X_WG_desired", lambda: AbstractValue.Make(RigidTransform()),
            lambda ctx, out: out.set_value(self._sample(ctx).X_WG),
            prerequisites_of_calc=deps,
        )
        self._declare_vector("p_WG_desired", 3, lambda s: s.X_WG.translation(), deps)
        self._declare_vector("R_WG_desired", 9,
                             lambda s: s.X_WG.rotation().matrix().flatten(), deps)
        self._declare_vector("V_WG_desired", 6, lambda s: s.V_WG, deps)
        def along_a(s: _Sample) -> np.ndarray:
            return s.force_N * s.a_W

        def expected(s: _Sample) -> np.ndarray:
            return along_a(s) if s.F_W is None else s.F_W

        self._declare_vector("F_setpoint_W", 3, along_a, deps)
        self._declare_vector("F_expected_W", 3, expected, deps)
        self._declare_vector("approach_W", 3, lambda s: s.a_W, deps)
        self._declare_vector("force_setpoint_N", 1, lambda s: [s.force_N], deps)
        self._declare_vector("path_s_m", 1, lambda s: [s.s_m], deps)
        self._declare_vector("path_speed_mps", 1, lambda s: [s.s_dot_mps], deps)
        self._declare_vector("phase", 1, lambda s: [float(s.phase)], deps)
        self._declare_vector("path_index", 1, lambda s: [float(s.path_index)], deps)
        self._declare_vector("joint_move", JOINT_MOVE_SIZE, lambda s: s.joint_move, deps)
        self._declare_vector("tool_roll_weight", 1, lambda s: [s.roll_weight], deps)
        self._declare_vector("station_offset_W", 3, lambda s: s.station_offset_W, deps)
        self._declare_vector("station_velocity_W", 3, lambda s: s.station_velocity_W, deps)

    def _declare_vector(self, name: str, size: int, getter, deps) -> None:
        def calc(context: Context, output: BasicVector) -> None:
            output.SetFromVector(np.asarray(getter(self._sample(context)), dtype=float))

        self.DeclareVectorOutputPort(name, size, calc, prerequisites_of_calc=deps)

    @property
    def plan(self) -> list[PhaseSegment]:
        """The phase sequence of the paths given at construction (read-only use); with
        run-time paths see :meth:`plan_in`."""
        return self._plan

    def plan_in(self, context: Context) -> list[PhaseSegment]:
        """The phase sequence in force in ``context`` (empty while no paths have arrived)."""
        return list(self._paths_and_plan(context)[1])

    def _calc_plan(self, context: Context, value: AbstractValue) -> None:
        # Planning rehearses each path (inverse kinematics), so a plan is made once per
        # set of paths: the planner's output is marked changed at each of its updates,
        # but while it holds the same path objects the plan already made stands.
        paths = self._planned_paths.Eval(context)
        if value.get_value().made_from(paths):
            return
        phases = plan_phases(paths, self._config, self._X_WG_initial, *self._transit,
                             tip_radius_m=self._tip_radius_m,
                             roll_planner=self._roll_planner) if paths else []
        value.set_value(_Plan(tuple(paths), tuple(phases)))

    def _paths_and_plan(self, context: Context):
        """(paths, plan) in force in ``context``; ((), ()) while no paths have arrived."""
        if not self._dynamic:
            return self._paths, self._plan
        plan = self._plan_entry.Eval(context)
        return plan.paths, plan.phases

    def nominal_duration_s(self) -> float:
        """Time to DONE if ``force_reached`` comes true as soon as each press ramp ends [s]."""
        return float(sum(p.duration_s for p in self._plan if p.phase != Phase.DONE))

    # -- state update --

    def _advance(self, context: Context, discrete_state: DiscreteValues) -> None:
        state = TrajectoryState(context.get_discrete_state(self._state_index).get_value())
        k, tau = int(state.phase_number), float(state.tau_s)
        _, plan = self._paths_and_plan(context)
        if state.aborted > 0.5:
            aborted = TrajectoryState(state[:].copy())
            aborted.abort_tau_s += self._period
            discrete_state.set_value(self._state_index, aborted[:])
            return
        if (k >= 0 and plan[k].phase != Phase.DONE and self._abort.HasValue(context)
                and self._abort.Eval(context)[0] > 0.5):
            aborted = TrajectoryState(state[:].copy())
            aborted.aborted = 1.0
            discrete_state.set_value(self._state_index, aborted[:])
            return
        if k < 0:
            if plan:
                discrete_state.set_value(self._state_index, _state(0, 0.0))
            return
        segment = plan[k]
        dt = self._period
        if segment.phase == Phase.PRESS:
            tau = min(tau + dt, segment.duration_s)
            if tau >= segment.duration_s and self._force_reached.Eval(context)[0] > 0.5:
                k, tau = k + 1, 0.0
        elif segment.phase != Phase.DONE:
            tau += dt
            # Carry the remainder over finished timed phases (never past a PRESS).
            while plan[k].phase not in (Phase.PRESS, Phase.DONE) and (
                tau >= plan[k].duration_s
            ):
                tau -= plan[k].duration_s
                k += 1
            if plan[k].phase == Phase.PRESS:
                tau = min(tau, plan[k].duration_s)
        discrete_state.set_value(self._state_index, _state(k, tau))

    # -- outputs --

    def _sample(self, context: Context) -> _Sample:
        return self._sample_entry.Eval(context)

    def _evaluate_in(self, context: Context) -> _Sample:
        state = TrajectoryState(context.get_discrete_state(self._state_index).get_value())
        paths, plan = self._paths_and_plan(context)
        sample = self.evaluate(int(state.phase_number), float(state.tau_s), paths, plan)
        if state.aborted > 0.5:
            return self._retracting(sample, float(state.abort_tau_s))
        return sample

    def abort_retract_duration_s(self) -> float:
        """How long the retract after an abort takes [s]."""
        config = self._config
        return config.retract_distance_m / config.approach_speed_mps + config.move_ramp_s

    def _retracting(self, at_abort: _Sample, tau: float) -> _Sample:
        """The safe retract after an abort: from the pose the abort found, back along −a by
        ``retract_distance_m`` (a quintic in time), no force; then a hold (DONE)."""
        duration = self.abort_retract_duration_s()
        x = min(tau / duration, 1.0)
        lam = x**3 * (10.0 - 15.0 * x + 6.0 * x * x)
        lam_dot = 30.0 * x * x * (1.0 - x) ** 2 / duration if x < 1.0 else 0.0
        a = at_abort.a_W
        d = self._config.retract_distance_m
        X0 = at_abort.X_WG
        X = RigidTransform(X0.rotation(), X0.translation() - lam * d * a)
        V = np.concatenate([np.zeros(3), -lam_dot * d * a])
        phase = Phase.RETRACT if x < 1.0 else Phase.DONE
        return _Sample(X, V, 0.0, a, at_abort.s_m, int(phase), at_abort.path_index,
                       station_offset_W=at_abort.station_offset_W)

    def evaluate(self, k: int, tau: float, paths=None, plan=None) -> _Sample:
        """Outputs in phase number k after τ seconds in it (pure; used by the ports)."""
        zero6 = np.zeros(6)
        if paths is None:
            paths, plan = self._paths, self._plan
        if k < 0:
            X = self._X_WG_initial
            return _Sample(X, zero6, 0.0, X.rotation().matrix()[:, 2], 0.0, int(Phase.WAIT), 0)
        seg = plan[k]
        if seg.phase == Phase.RUN:
            path = seg.path
            s, sdot = path.timing.at(tau)
            p, R, tangent, omega_s, force = path.lookup(s)
            w = omega_s * sdot
            if seg.roll_profile is not None:
                R = R @ RotationMatrix.MakeZRotation(seg.roll_profile(s)).matrix()
                # The roll turns about a itself: ω = ω_path + a dφ/ds ṡ.
                w = w + R[:, 2] * (seg.roll_profile.rate(s) * sdot)
            elif seg.roll_rad != 0.0:
                R = R @ RotationMatrix.MakeZRotation(seg.roll_rad).matrix()
            a = R[:, 2]
            r_tip = self._tip_radius_m + self._config.contact_clearance_m
            # G sits r off the spline along −a, so v_G = ṡ·t − r·ȧ with ȧ = ω × a.
            w_cross_a = np.array([w[1] * a[2] - w[2] * a[1], w[2] * a[0] - w[0] * a[2],
                                  w[0] * a[1] - w[1] * a[0]])
            V = np.empty(6)
            V[:3] = w
            V[3:] = tangent * sdot - r_tip * w_cross_a
            X = RigidTransform(RotationMatrix(R), p - r_tip * a)
            F_W = None
            mu = self._friction_coefficient
            if mu > 0.0 and sdot > 0.0:
                across = tangent - float(tangent @ a) * a
                norm = float(np.sqrt(across @ across))
                if norm > 1e-9:
                    weight = np.tanh(sdot / self._friction_fade_speed_mps)
                    F_W = force * (a + (mu * weight / norm) * across)
            return _Sample(X, V, force, a, s, int(seg.phase), seg.path_index,
                           s_dot_mps=sdot, F_W=F_W, roll_weight=_weight(seg),
                           station_offset_W=_station(seg))
        if seg.profile is not None:  # straight moves
            lam, lam_dot = seg.profile.at(tau)
            p0, p1 = seg.X_start.translation(), seg.X_end.translation()
            axis_W, angle = seg.axis_angle
            R = seg.X_start.rotation() @ RotationMatrix(
                AngleAxis(lam * angle, seg.X_start.rotation().inverse() @ axis_W))
            X = RigidTransform(R, p0 + lam * (p1 - p0))
            V = np.concatenate([axis_W * angle * lam_dot, (p1 - p0) * lam_dot])
            joint_move = _NO_JOINT_MOVE
            if seg.q_end is not None:
                joint_move = _joint_move_vector(lam, lam_dot, seg.q_end)
            return _Sample(X, V, seg.force_start_N, R.matrix()[:, 2],
                           self._s_outside(seg, paths), int(seg.phase), seg.path_index,
                           joint_move, roll_weight=_weight(seg),
                           station_offset_W=_station(seg, lam),
                           station_velocity_W=_station_rate(seg, lam_dot))
        # Holds: PRESS, DWELL, RELEASE, DONE.
        if seg.duration_s > 0 and math.isfinite(seg.duration_s):
            x = min(max(tau / seg.duration_s, 0.0), 1.0)
            blend = 0.5 - 0.5 * math.cos(math.pi * x)
        else:
            blend = 1.0
        force = seg.force_start_N + (seg.force_end_N - seg.force_start_N) * blend
        X = seg.X_start
        return _Sample(X, zero6, force, X.rotation().matrix()[:, 2],
                       self._s_outside(seg, paths), int(seg.phase), seg.path_index,
                       roll_weight=_weight(seg), station_offset_W=_station(seg))

    def _s_outside(self, seg: PhaseSegment, paths) -> float:
        """Arc length reported outside RUN: 0 before the path, its length after."""
        before = seg.phase in (Phase.TRANSIT, Phase.APPROACH, Phase.PRESS)
        return 0.0 if before else paths[seg.path_index].length_m
