"""The plan of the tool's motion: the sequence of phases through the paths.

For each path: [TRANSIT] → APPROACH → PRESS → RUN → DWELL → RELEASE → RETRACT, then
DONE (``plan_phases``), each a ``PhaseSegment`` with its timing, poses and force ramp;
the moves between paths are joint-space moves to configurations chosen by rehearsing the
next path (:mod:`~uuv_drake.planning.rehearsal`). Pure; ``ToolTrajectorySource``
(:mod:`~uuv_drake.planning.trajectory`) plays a plan. ``TrajectoryConfig`` is the
scenario's ``trajectory`` section, read by both.
"""

import dataclasses
import enum
import itertools
import math
from collections.abc import Sequence

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix

from uuv_drake.errors import ScenarioError
from uuv_drake.planning.roll_plan import RollProfile
from uuv_drake.planning.smoothing import SmoothPath, SpeedProfile
from uuv_drake.plant.arm_model import tool_tip_radius_m
from uuv_drake.schema import param

__all__ = ["Phase", "PhaseSegment", "TrajectoryConfig", "plan_phases"]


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
    station_speed_mps: float = param(0.02, "m/s", gt=0)
    """Largest speed of the vehicle's station move between paths with different
    ``station_offset_W_m`` (the transit across lasts at least that long) [m/s]."""
    update_period_s: float = param(0.004, "s", gt=0)
    """Period of the discrete update that advances the phase clock and samples the path
    [s] (the control cycle's 250 Hz: the arm controller reads each sample)."""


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
    roll_profile: RollProfile | None = None
    """RUN: the roll as a function of s instead (:mod:`uuv_drake.planning.roll_plan`)."""
    station_offsets_W_m: tuple[np.ndarray, np.ndarray] | None = None
    """Where the vehicle is asked to hover, from the station, W [m], at the phase's start
    and end (a move between them follows the phase's profile); None: at the station."""
    roll_weight: float | None = None
    """The weight of the tool's roll in the arm controller's IK in this phase (None: the
    controller's own ``tool_roll_weight``); 1 through a path with a planned roll."""
    q_end: np.ndarray | None = None
    """Joint-space move (TRANSIT only): the configuration the arm goes to [rad]; the
    Cartesian X_start → X_end is then only indicative."""


def _tool_pose(path: SmoothPath, s: float, tip_radius_m: float,
               roll_rad: "float | RollProfile" = 0.0) -> RigidTransform:
    """Pose of G (tip-sphere centre) touching the surface at T(s), rolled about a (by a
    constant or by a planned :class:`RollProfile` at s)."""
    X = path.pose(s)
    a = X.rotation().matrix()[:, 2]
    if isinstance(roll_rad, RollProfile):
        roll_rad = roll_rad(s)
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


def _at_least(move: PhaseSegment, cruise_s: float, config: TrajectoryConfig) -> PhaseSegment:
    """``move`` slowed, where needed, so that its cruise lasts ``cruise_s`` [s] or more."""
    if cruise_s <= 0.0:
        return move
    speed = 1.0 / cruise_s
    if move.profile is not None and move.profile.speed_mps <= speed:
        return move
    profile = SpeedProfile(1.0, speed, config.move_ramp_s)
    return dataclasses.replace(move, duration_s=profile.duration_s, profile=profile)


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
                     step: float) -> list[RigidTransform]:
    """The tool poses (W) from the end of a joint-space transit to the end of the path,
    ``step`` [m] apart (the transit planner's ``sample_m``)."""
    poses = []
    for X0, X1 in ((X_over, X_standoff), (X_standoff, X_contact)):
        n = max(2, math.ceil(np.linalg.norm(X1.translation() - X0.translation()) / step))
        for lam in np.linspace(0.0, 1.0, n)[1:]:
            poses.append(RigidTransform(X1.rotation(),
                                        X0.translation() + lam * (X1.translation() - X0.translation())))
    n = max(2, math.ceil(path.length_m / step) + 1)
    poses += [_tool_pose(path, s, offset, roll) for s in np.linspace(0.0, path.length_m, n)]
    return poses


def _planned_roll(path: SmoothPath, offset: float, X_prev: RigidTransform, transit_planner,
                  roll_planner, choice, config: TrajectoryConfig, X_WV: RigidTransform):
    """(RollProfile, the transit's choice with its start and end configurations) for a
    path no constant roll tracks, the vehicle at X_WV, or None where the roll planner
    finds no branch (the smoothest plan whose transit end the IK reaches)."""
    for profile in roll_planner.candidates(path, offset, X_WV):
        X_standoff = _path_start(path, offset, profile, config)[1]
        X_over = _transit_waypoints(X_prev, X_standoff, config)[2]
        q_start, ok = transit_planner.solve_ik(transit_planner.to_vehicle(X_over, X_WV),
                                               profile.q_rad[0], roll_weight=1.0)
        if not ok:
            continue
        if choice is None:
            return profile, None
        return profile, dataclasses.replace(choice, q_start=q_start,
                                            q_end=profile.q_rad[-1].copy(),
                                            roll_rad=profile(0.0))
    return None


def plan_phases(
    paths: Sequence[SmoothPath],
    config: TrajectoryConfig,
    X_WG_initial: RigidTransform | None = None,
    transit_planner=None,
    q_initial: np.ndarray | None = None,
    tip_radius_m: float | None = None,
    roll_planner=None,
) -> list[PhaseSegment]:
    """The sequence of phases through ``paths``.

    G, the tip sphere's centre, is commanded ``tip_radius_m`` (the tool's tip sphere;
    None: :func:`uuv_drake.plant.arm_model.tool_tip_radius_m` of ``tool.sdf``) plus
    ``contact_clearance_m`` off the surface along −a.

    For each path: [TRANSIT] → APPROACH (standoff → contact along a) → PRESS →
    RUN → DWELL → RELEASE → RETRACT, then DONE. The first TRANSIT is there only
    if ``X_WG_initial`` is given (else the tool starts at the first standoff).
    Transits between paths go up to ``transit_clearance_m`` above the higher
    end, across, and down. With a ``transit_planner``
    (:class:`uuv_drake.planning.rehearsal.TransitPlanner`), ``q_initial`` (the arm's
    configuration at ``X_WG_initial``) and ``config.joint_space_transit``, the move
    across is a joint-space move to the configuration the rehearsal of the path
    chooses (a Cartesian move where the IK finds no candidate at all). Where no constant
    roll tracks a path and a ``roll_planner``
    (:class:`uuv_drake.planning.roll_plan.RollPlanner`) is given, the path runs with the
    roll it plans along s, the roll's IK weight at 1 from the approach to the retract.
    """
    if not paths:
        raise ScenarioError("the trajectory has no paths; add at least one to `paths:`")
    c = config
    if tip_radius_m is None:
        tip_radius_m = tool_tip_radius_m()
    plan: list[PhaseSegment] = []
    X_prev = X_WG_initial
    q_prev = None
    if transit_planner is not None and q_initial is not None and c.joint_space_transit:
        q_prev = np.asarray(q_initial, dtype=float)
    station_prev = np.zeros(3)
    for k, path in enumerate(paths):
        offset = tip_radius_m + c.contact_clearance_m
        station = np.asarray(getattr(path, "station_offset_W_m", np.zeros(3)), dtype=float)
        if np.any(station != station_prev) and X_prev is None:
            raise ScenarioError(f"path '{path.name}': station_offset_W_m needs a transit "
                                "before the path (the vehicle moves during it)")
        X_WV_path = X_WV_before = None
        if transit_planner is not None:
            X_WV_path = transit_planner.station(station)
            X_WV_before = transit_planner.station(station_prev)

        roll = 0.0
        choice = None
        if X_prev is not None and q_prev is not None:
            X_up = _transit_waypoints(X_prev, _path_start(path, offset, 0.0, c)[1], c)[1]
            q_up, _ = transit_planner.solve_ik(transit_planner.to_vehicle(X_up, X_WV_before),
                                               q_prev, roll_weight=transit_planner.roll_weight)

            def poses_for_roll(r: float, path=path, offset=offset, X_prev=X_prev):
                X_c, X_s = _path_start(path, offset, r, c)
                over = _transit_waypoints(X_prev, X_s, c)[2]
                return over, _rehearsal_poses(over, X_s, X_c, path, offset, r,
                                              transit_planner.sample_m)

            choice = transit_planner.choose(q_up, poses_for_roll, X_WV_path)
            roll = choice.roll_rad if choice is not None else 0.0
            if roll_planner is not None and (choice is None or not choice.tracked):
                planned = _planned_roll(path, offset, X_prev, transit_planner, roll_planner,
                                        choice, c, X_WV_path)
                if planned is not None:
                    roll, choice = planned
        weight = 1.0 if isinstance(roll, RollProfile) else None
        X_contact, X_standoff = _path_start(path, offset, roll, c)
        if X_prev is not None:
            waypoints = _transit_waypoints(X_prev, X_standoff, c)
            for i, (X0, X1) in enumerate(itertools.pairwise(waypoints)):
                move = _move(Phase.TRANSIT, k, X0, X1, c.transit_speed_mps,
                             c.transit_angular_speed_radps, c.move_ramp_s)
                if i == 1 and choice is not None:
                    move = _joint_move(k, X0, X1, q_up, choice.q_start, c)
                # The vehicle moves to the path's station across (up: still at the last).
                ends = ((station_prev, station) if i == 1 else
                        (station_prev, station_prev) if i == 0 else (station, station))
                move = dataclasses.replace(move, station_offsets_W_m=ends)
                if i == 1:
                    move = _at_least(move, float(np.linalg.norm(station - station_prev))
                                     / c.station_speed_mps, c)
                if move.duration_s > 0:
                    plan.append(move)
        q_prev = choice.q_end if choice is not None else None
        first = len(plan)
        approach = _move(Phase.APPROACH, k, X_standoff, X_contact, c.approach_speed_mps,
                         c.transit_angular_speed_radps, c.move_ramp_s)
        if approach.duration_s > 0:
            plan.append(approach)
        F0 = float(path.force_setpoint(0.0))
        F1 = float(path.force_setpoint(path.length_m))
        plan.append(PhaseSegment(Phase.PRESS, k, c.press_ramp_s, X_contact, X_contact, 0.0, F0))
        if isinstance(roll, RollProfile):
            plan.append(PhaseSegment(Phase.RUN, k, path.duration_s, X_contact,
                                     _tool_pose(path, path.length_m, offset, roll),
                                     F0, F1, path=path, roll_profile=roll))
        else:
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
        plan[first:] = [dataclasses.replace(seg, roll_weight=weight,
                                            station_offsets_W_m=(station, station))
                        for seg in plan[first:]]
        station_prev = station
        X_prev = X_retract
    plan.append(PhaseSegment(Phase.DONE, len(paths) - 1, math.inf, X_prev, X_prev,
                             station_offsets_W_m=(station_prev, station_prev)))
    return plan
