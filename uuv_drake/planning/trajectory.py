"""ToolTrajectorySource: plays a sequence of tool paths with approach, press, run,
release and retract phases, and the force setpoint profile.

The paths arrive already transferred (eq. 3), projected and smoothed
(``planning.smoothing.SmoothPath`` in W). The paper's rule that the tool moves along
the path only once the set force is established at its first point is the
PRESS phase: the system holds the pose there until its ``force_reached`` input
is true. The progress through the phases is discrete state advanced by a
periodic update, so every output is a function of the state alone (not of t).
"""


import dataclasses
import enum
import itertools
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
from uuv_drake.planning.smoothing import SmoothPath, SpeedProfile
from uuv_drake.schema import param

__all__ = [
    "JOINT_MOVE_SIZE",
    "Phase",
    "PhaseSegment",
    "ToolTrajectorySource",
    "TrajectoryConfig",
    "TrajectoryState",
    "plan_phases",
]


@dataclasses.dataclass
class TrajectoryConfig:
    """Timing of the tool along its paths (scenario key ``trajectory``)."""

    speed_mps: float = param(0.02, "m/s", gt=0, warn_above=1.0)
    """Tool speed along a path [m/s] (the paper: 2 cm/s)."""
    start_stop_ramp_s: float = param(2.0, "s", ge=0)
    """Duration of the smooth (quintic) speed-up and slow-down at a path's ends [s]."""
    press_ramp_s: float = param(2.0, "s", ge=0)
    """Force ramp from 0 to the first segment's setpoint at a path's first point [s];
    the motion starts after this ramp once ``force_reached`` is true."""
    end_dwell_s: float = param(0.5, "s", ge=0)
    """Hold at the last point with the force applied before releasing [s]."""
    release_ramp_s: float = param(1.0, "s", ge=0)
    """Force ramp from the last setpoint down to 0 at a path's end [s]."""
    approach_standoff_m: float = param(0.05, "m", ge=0)
    """The tool comes in along the surface normal from this far off the first point [m]."""
    approach_speed_mps: float = param(0.01, "m/s", gt=0, warn_above=1.0)
    """Speed of the approach along the normal and of the retract [m/s]."""
    retract_distance_m: float = param(0.05, "m", ge=0)
    """Distance the tool backs off along −a after a path [m]."""
    transit_speed_mps: float = param(0.05, "m/s", gt=0, warn_above=2.0)
    """Speed of the moves between paths [m/s]."""
    transit_angular_speed_radps: float = param(0.3, "rad/s", gt=0)
    """Largest rotation rate of the tool during moves between paths [rad/s]."""
    transit_clearance_m: float = param(0.05, "m", ge=0)
    """Moves between paths go up (+z in W) to this much above the higher end, across,
    and down, so they do not cut through the object [m]."""
    move_ramp_s: float = param(1.0, "s", ge=0)
    """Smooth start/stop duration of approach, retract and transit moves [s]."""
    tool_tip_radius_m: float = param(0.025, "m", ge=0)
    """Radius of the tool's tip sphere [m] (models/tool*.sdf: 0.025): the commanded G
    (the sphere's centre) is this far off the surface along −a, so the sphere just
    touches the path point."""
    contact_clearance_m: float = param(0.003, "m", ge=0)
    """The position target stays this far off the planned surface along −a [m]: the
    approach ends just short of the surface and the force loop's displacement k closes
    the gap (a guarded move), so an error in the identified surface is not hit at
    approach speed under position control."""
    joint_space_transit: bool = param(True)
    """Make the move across between paths in joint space, to the configuration that
    rehearsing the next path kinematically shows to keep the wrist clear of its limits
    and its singularity (:mod:`uuv_drake.planning.rehearsal`); needs a transit planner
    (the diagram gives one). False: a Cartesian move with slerped orientation."""
    transit_joint_speed_radps: float = param(0.3, "rad/s", gt=0)
    """Largest joint speed of a joint-space transit [rad/s]."""
    rehearsal_roll_samples: int = param(12, "", ge=1)
    """Tool rolls about a tried for each path's start configuration [-]."""
    rehearsal_sample_m: float = param(0.005, "m", gt=0)
    """Spacing of the poses the rehearsal follows along a path [m]."""
    rehearsal_newton_steps: int = param(10, "", ge=1)
    """Most damped Newton steps the rehearsal takes to converge each sample [-]."""
    update_period_s: float = param(0.001, "s", gt=0)
    """Period of the discrete update that advances the phase clock [s]."""
    pause_run_on_force_loss: bool = param(False)
    """If true, motion along a path also stops whenever ``force_reached`` drops."""
    friction_feedforward_coefficient: float = param(0.3, "", ge=0)
    """μ of the friction in the expected contact force ``F_expected_W`` while the path
    runs [-]: F* (a + μ w t̂), t̂ the path's direction across a, w = tanh(ṡ / ``friction_
    feedforward_speed_mps``). A sliding tool drags the object along with μN; the
    stabiliser's predicted contact wrench (from ``F_expected_W``) then carries it rather
    than the estimate's lag. 0 = along a only. ``F_setpoint_W``, which the arm
    controller pushes with, stays F* a."""
    friction_feedforward_speed_mps: float = param(0.002, "m/s", gt=0)
    """Path speed over which the expected friction fades in and out [m/s]."""


class Phase(enum.IntEnum):
    """What the tool is doing; the ``phase`` output port carries the value."""

    TRANSIT = 0
    APPROACH = 1
    PRESS = 2
    RUN = 3
    DWELL = 4
    RELEASE = 5
    RETRACT = 6
    DONE = 7
    WAIT = 8
    """No plan yet: the paths come from the identifier (``planned_paths`` input)."""


@dataclasses.dataclass
class PhaseSegment:
    """One phase of the plan. Straight moves go X_start → X_end; RUN follows ``path``.

    duration_s: nominal duration (PRESS: the force ramp; it then waits for
    ``force_reached``). force_start_N/force_end_N: the force setpoint ramp of
    PRESS/RELEASE (other phases hold force_start_N, RUN follows the path).
    """

    phase: Phase
    path_index: int
    duration_s: float
    X_start: RigidTransform
    X_end: RigidTransform
    force_start_N: float = 0.0
    force_end_N: float = 0.0
    profile: SpeedProfile | None = None
    path: SmoothPath | None = None
    axis_angle: tuple[np.ndarray, float] = (np.zeros(3), 0.0)
    roll_rad: float = 0.0
    """RUN: the roll of the tool about a added to the path's orientation [rad]."""
    q_end: np.ndarray | None = None
    """Joint-space move (TRANSIT only): the configuration the arm goes to [rad]; the
    Cartesian X_start → X_end is then only indicative."""


def _tool_pose(path: SmoothPath, s: float, tip_radius_m: float,
               roll_rad: float = 0.0) -> RigidTransform:
    """Pose of G (tip-sphere centre) touching the surface at T(s), rolled about a."""
    X = path.pose(s)
    a = X.rotation().matrix()[:, 2]
    R = X.rotation() if roll_rad == 0.0 else X.rotation() @ RotationMatrix.MakeZRotation(roll_rad)
    return RigidTransform(R, X.translation() - tip_radius_m * a)


def _move(
    phase: Phase, index: int, X0: RigidTransform, X1: RigidTransform,
    speed_mps: float, angular_speed_radps: float, ramp_s: float,
) -> PhaseSegment:
    """A straight-line move with slerped orientation, timed by a smooth profile."""
    distance = float(np.linalg.norm(X1.translation() - X0.translation()))
    aa = (X0.rotation().inverse() @ X1.rotation()).ToAngleAxis()
    angle = float(aa.angle())
    axis_0 = aa.axis()
    axis_W = X0.rotation().matrix() @ axis_0
    cruise_s = max(distance / speed_mps, angle / angular_speed_radps)
    # The profile runs a unit parameter λ ∈ [0, 1]; both position and angle follow λ.
    profile = SpeedProfile(1.0, 1.0 / cruise_s, ramp_s) if cruise_s > 0 else None
    duration = profile.duration_s if profile is not None else 0.0
    return PhaseSegment(phase, index, duration, X0, X1, profile=profile,
                        axis_angle=(axis_W, angle))


def _joint_move(index: int, X0: RigidTransform, X1: RigidTransform, q0: np.ndarray,
                q1: np.ndarray, config: TrajectoryConfig) -> PhaseSegment:
    """A joint-space TRANSIT q0 → q1, timed by the slower of the Cartesian and joint limits."""
    move = _move(Phase.TRANSIT, index, X0, X1, config.transit_speed_mps,
                 config.transit_angular_speed_radps, config.move_ramp_s)
    cruise_s = max(float(np.max(np.abs(q1 - q0))) / config.transit_joint_speed_radps,
                   move.duration_s - (move.profile.ramp_s if move.profile else 0.0), 1e-3)
    profile = SpeedProfile(1.0, 1.0 / cruise_s, config.move_ramp_s)
    return dataclasses.replace(move, duration_s=profile.duration_s, profile=profile,
                               q_end=np.asarray(q1, dtype=float).copy())


def _path_start(path: SmoothPath, offset: float, roll: float, config: TrajectoryConfig
                ) -> tuple[RigidTransform, RigidTransform]:
    """(contact pose, standoff pose) of G at a path's first point."""
    X_contact = _tool_pose(path, 0.0, offset, roll)
    a0 = X_contact.rotation().matrix()[:, 2]
    X_standoff = RigidTransform(X_contact.rotation(),
                                X_contact.translation() - config.approach_standoff_m * a0)
    return X_contact, X_standoff


def _transit_waypoints(X_prev: RigidTransform, X_standoff: RigidTransform,
                       config: TrajectoryConfig) -> list[RigidTransform]:
    """Up to ``transit_clearance_m`` above the higher end, across, and down."""
    z_top = max(X_prev.translation()[2], X_standoff.translation()[2]) + config.transit_clearance_m
    p_up = X_prev.translation().copy()
    p_up[2] = z_top
    p_over = X_standoff.translation().copy()
    p_over[2] = z_top
    return [X_prev, RigidTransform(X_prev.rotation(), p_up),
            RigidTransform(X_standoff.rotation(), p_over), X_standoff]


def _rehearsal_poses(X_over: RigidTransform, X_standoff: RigidTransform,
                     X_contact: RigidTransform, path: SmoothPath, offset: float, roll: float,
                     config: TrajectoryConfig) -> list[RigidTransform]:
    """The tool poses (W) from the end of a joint-space transit to the end of the path."""
    step = config.rehearsal_sample_m
    poses = []
    for X0, X1 in ((X_over, X_standoff), (X_standoff, X_contact)):
        n = max(2, math.ceil(np.linalg.norm(X1.translation() - X0.translation()) / step))
        for lam in np.linspace(0.0, 1.0, n)[1:]:
            poses.append(RigidTransform(X1.rotation(),
                                        X0.translation() + lam * (X1.translation() - X0.translation())))
    n = max(2, math.ceil(path.length_m / step) + 1)
    poses += [_tool_pose(path, s, offset, roll) for s in np.linspace(0.0, path.length_m, n)]
    return poses


def plan_phases(
    paths: Sequence[SmoothPath],
    config: TrajectoryConfig,
    X_WG_initial: RigidTransform | None = None,
    transit_planner=None,
    q_initial: np.ndarray | None = None,
) -> list[PhaseSegment]:
    """The sequence of phases through ``paths``.

    For each path: [TRANSIT] → APPROACH (standoff → contact along a) → PRESS →
    RUN → DWELL → RELEASE → RETRACT, then DONE. The first TRANSIT is there only
    if ``X_WG_initial`` is given (else the tool starts at the first standoff).
    Transits between paths go up to ``transit_clearance_m`` above the higher
    end, across, and down. With a ``transit_planner``
    (:class:`uuv_drake.planning.rehearsal.TransitPlanner`), ``q_initial`` (the arm's
    configuration at ``X_WG_initial``) and ``config.joint_space_transit``, the move
    across is a joint-space move to the configuration the rehearsal of the path
    chooses (a Cartesian move where the IK finds no candidate at all).
    """
    if not paths:
        raise ScenarioError("the trajectory has no paths; add at least one to `paths:`")
    c = config
    plan: list[PhaseSegment] = []
    X_prev = X_WG_initial
    q_prev = None
    if transit_planner is not None and q_initial is not None and c.joint_space_transit:
        q_prev = np.asarray(q_initial, dtype=float)
    for k, path in enumerate(paths):
        offset = c.tool_tip_radius_m + c.contact_clearance_m

        roll = 0.0
        choice = None
        if X_prev is not None and q_prev is not None:
            X_up = _transit_waypoints(X_prev, _path_start(path, offset, 0.0, c)[1], c)[1]
            q_up, _ = transit_planner.solve_ik(transit_planner.to_vehicle(X_up), q_prev,
                                               roll_weight=transit_planner.roll_weight)

            def poses_for_roll(r: float, path=path, offset=offset, X_prev=X_prev):
                X_c, X_s = _path_start(path, offset, r, c)
                over = _transit_waypoints(X_prev, X_s, c)[2]
                return over, _rehearsal_poses(over, X_s, X_c, path, offset, r, c)

            choice = transit_planner.choose(q_up, poses_for_roll)
            roll = choice.roll_rad if choice is not None else 0.0
        X_contact, X_standoff = _path_start(path, offset, roll, c)
        if X_prev is not None:
            waypoints = _transit_waypoints(X_prev, X_standoff, c)
            for i, (X0, X1) in enumerate(itertools.pairwise(waypoints)):
                move = _move(Phase.TRANSIT, k, X0, X1, c.transit_speed_mps,
                             c.transit_angular_speed_radps, c.move_ramp_s)
                if i == 1 and choice is not None:
                    move = _joint_move(k, X0, X1, q_up, choice.q_start, c)
                if move.duration_s > 0:
                    plan.append(move)
        q_prev = choice.q_end if choice is not None else None
        approach = _move(Phase.APPROACH, k, X_standoff, X_contact, c.approach_speed_mps,
                         c.transit_angular_speed_radps, c.move_ramp_s)
        if approach.duration_s > 0:
            plan.append(approach)
        F0 = float(path.force_setpoint(0.0))
        F1 = float(path.force_setpoint(path.length_m))
        plan.append(PhaseSegment(Phase.PRESS, k, c.press_ramp_s, X_contact, X_contact, 0.0, F0))
        plan.append(PhaseSegment(Phase.RUN, k, path.duration_s, X_contact,
                                 _tool_pose(path, path.length_m, offset, roll),
                                 F0, F1, path=path, roll_rad=roll))
        X_end = plan[-1].X_end
        plan.append(PhaseSegment(Phase.DWELL, k, c.end_dwell_s, X_end, X_end, F1, F1))
        plan.append(PhaseSegment(Phase.RELEASE, k, c.release_ramp_s, X_end, X_end, F1, 0.0))
        a1 = X_end.rotation().matrix()[:, 2]
        X_retract = RigidTransform(X_end.rotation(), X_end.translation() - c.retract_distance_m * a1)
        retract = _move(Phase.RETRACT, k, X_end, X_retract, c.approach_speed_mps,
                        c.transit_angular_speed_radps, c.move_ramp_s)
        if retract.duration_s > 0:
            plan.append(retract)
        X_prev = X_retract
    plan.append(PhaseSegment(Phase.DONE, len(paths) - 1, math.inf, X_prev, X_prev))
    return plan


TrajectoryState = namedview("TrajectoryState", ["phase_number", "tau_s"])
"""Names of the (2,) discrete state: the number of the current phase in the plan (−1: WAIT,
no plan yet) and the time spent in it τ [s]."""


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
    ``tool_tip_radius_m + contact_clearance_m`` off the surface point along −a (the
    force loop's k closes the clearance).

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
                              (``friction_feedforward_coefficient``), W [N]
      approach_W (3,)         unit approach direction a (= +z of G desired), W [-]
      path_s_m (1,)           arc length reached along the current path [m]
      path_speed_mps (1,)     its rate ds/dt while a path runs, else 0 [m/s]
      phase (1,)              ``Phase`` value (TRANSIT 0 … DONE 7)
      path_index (1,)         index of the current path in ``paths``
      joint_move (9,)         [active (0/1), λ, dλ/dt, q_end (6)]: during a joint-space
                              transit the arm goes q_start + λ (q_end − q_start), q_start
                              being where the move found it [-, -, 1/s, rad]
    """

    def __init__(
        self,
        paths: Sequence[SmoothPath] | None,
        config: TrajectoryConfig | None = None,
        X_WG_initial: RigidTransform | None = None,
        transit_planner=None,
        q_initial: np.ndarray | None = None,
    ) -> None:
        super().__init__()
        self._config = config or TrajectoryConfig()
        self._X_WG_initial = X_WG_initial
        self._transit = (transit_planner, q_initial)
        self._dynamic = paths is None
        if self._dynamic:
            if X_WG_initial is None:
                raise ScenarioError("ToolTrajectorySource without paths needs X_WG_initial")
            self._paths, self._plan = [], []
        else:
            self._paths = list(paths)
            self._plan = plan_phases(self._paths, self._config, X_WG_initial, *self._transit)
        self._period = self._config.update_period_s

        self._force_reached = self.DeclareVectorInputPort(name="force_reached", size=1)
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
        phases = plan_phases(paths, self._config, self._X_WG_initial, *self._transit) \
            if paths else []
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
        elif segment.phase == Phase.RUN and self._config.pause_run_on_force_loss and (
            self._force_reached.Eval(context)[0] <= 0.5
        ):
            pass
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
        return self.evaluate(int(state.phase_number), float(state.tau_s), paths, plan)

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
            if seg.roll_rad != 0.0:
                R = R @ RotationMatrix.MakeZRotation(seg.roll_rad).matrix()
            a = R[:, 2]
            r_tip = self._config.tool_tip_radius_m + self._config.contact_clearance_m
            w = omega_s * sdot
            # G sits r off the spline along −a, so v_G = ṡ·t − r·ȧ with ȧ = ω × a.
            w_cross_a = np.array([w[1] * a[2] - w[2] * a[1], w[2] * a[0] - w[0] * a[2],
                                  w[0] * a[1] - w[1] * a[0]])
            V = np.empty(6)
            V[:3] = w
            V[3:] = tangent * sdot - r_tip * w_cross_a
            X = RigidTransform(RotationMatrix(R), p - r_tip * a)
            F_W = None
            mu = self._config.friction_feedforward_coefficient
            if mu > 0.0 and sdot > 0.0:
                across = tangent - float(tangent @ a) * a
                norm = float(np.sqrt(across @ across))
                if norm > 1e-9:
                    weight = np.tanh(sdot / self._config.friction_feedforward_speed_mps)
                    F_W = force * (a + (mu * weight / norm) * across)
            return _Sample(X, V, force, a, s, int(seg.phase), seg.path_index,
                           s_dot_mps=sdot, F_W=F_W)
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
                           joint_move)
        # Holds: PRESS, DWELL, RELEASE, DONE.
        if seg.duration_s > 0 and math.isfinite(seg.duration_s):
            x = min(max(tau / seg.duration_s, 0.0), 1.0)
            blend = 0.5 - 0.5 * math.cos(math.pi * x)
        else:
            blend = 1.0
        force = seg.force_start_N + (seg.force_end_N - seg.force_start_N) * blend
        X = seg.X_start
        return _Sample(X, zero6, force, X.rotation().matrix()[:, 2],
                       self._s_outside(seg, paths), int(seg.phase), seg.path_index)

    def _s_outside(self, seg: PhaseSegment, paths) -> float:
        """Arc length reported outside RUN: 0 before the path, its length after."""
        before = seg.phase in (Phase.TRANSIT, Phase.APPROACH, Phase.PRESS)
        return 0.0 if before else paths[seg.path_index].length_m
