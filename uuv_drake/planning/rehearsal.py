"""Joint-space transits chosen by rehearsing the next path kinematically.

Why. A hanging Puma that has cleaned the top of a barrel along its axis and is
then sent, by a Cartesian move with slerped orientation, to the side of the
barrel for the transverse arc swings its tool through the wrist singularity
(q5 = 0): the differential IK whips q4 and q6 round by about π/2 in a second,
runs them into their limits, and can then neither reach the orientation nor
keep the tool off the object (measured: 130-200 N on the barrel top under
position control for ≈ 8 s, the vehicle knocked 84 mm / 7.9° off station).
Whether the wrist meets its limits or its singularity *during* a path depends
on the configuration it starts the path in, and a sphere-tipped tool leaves the
roll about its axis free, so there are many to choose from.

What. For each path, :class:`TransitPlanner` solves the full-pose IK at the
point above the path's standoff (where the joint-space move ends) for a ring
of tool rolls and for both wrist branches (q4 ± π, −q5, q6 ∓ π), then
*rehearses* each candidate: it runs the controller's own damped-least-squares
IK (same roll weight, damping, limits), converged at every 5 mm sample as the
1 kHz controller is, from there down to the standoff, in to the contact and along
the whole path, with the vehicle at its station pose. The candidate whose
rehearsal tracked every pose (≤ 1 mm, ≤ 1°) and kept the largest margin, the
smallest over the samples of min(wrist-joint distance to a limit, |sin q5|), wins;
ties go to the smaller largest joint step between samples (a smooth pass near
q5 = 0 over a wrist that whips round), then the smaller tracking error, then the
smaller joint motion. (With a straight tool, ``models/tool.sdf``, the tool axis is the joint-6
axis, so the roll only moves q6; the branches that matter are the wrist flip and,
through the margin, q6's limits. With a cranked one, ``models/tool_cranked.sdf``,
joint 6's axis lies on a cone about the tool axis and the roll moves the whole
wrist: the ring of rolls is then the choice of how far q5 stays from 0. Where
no candidate tracks a path, e.g. an arc whose top the wrist must cross at q5 = 0,
the one that tracked it best is still the move's target: a joint-space move there
beats a Cartesian one through the singularity.) The chosen configuration is the
target of the joint-space move; the rehearsal's last configuration seeds the next
path.

Pure kinematics on the arm controller's private plant (world = V): no
dynamics, no contact, no vehicle motion; the controller closes the residual
(the real vehicle's few-mm offset) once it is back in Cartesian mode.
"""

import dataclasses
import math
from collections.abc import Callable, Sequence

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.tree import JacobianWrtVariable

from uuv_drake.control.arm_controller import ArmControllerConfig
from uuv_drake.control.arm_ik import (
    IK_SETTINGS,
    adaptive_damping,
    damped_least_squares_with_limits,
    rotation_error,
    weight_tool_roll,
)
from uuv_drake.plant.arm_model import ArmModel

__all__ = ["Rehearsal", "TransitPlanner", "wrist_flipped"]

WRIST = (3, 4, 5)
"""Indices of the wrist joints q4, q5, q6."""


def wrist_flipped(q: np.ndarray, q_lower: np.ndarray, q_upper: np.ndarray) -> np.ndarray | None:
    """The other wrist branch with the same flange pose: (q4 ± π, −q5, q6 ∓ π), or None
    if neither sign fits the joint limits."""
    for sign in (1.0, -1.0):
        flipped = q.copy()
        flipped[3] += sign * math.pi
        flipped[4] = -q[4]
        flipped[5] -= sign * math.pi
        if np.all(flipped >= q_lower) and np.all(flipped <= q_upper):
            return flipped
    return None


@dataclasses.dataclass
class Rehearsal:
    """One candidate start configuration and how the path went from it."""

    q_start: np.ndarray
    q_end: np.ndarray
    margin: float
    """Smallest over the samples of min(wrist joint distance to a limit [rad], |sin q5|)."""
    tracked: bool
    """Every sample within the pose tolerance."""
    max_position_error_m: float
    max_rotation_error_rad: float
    roll_rad: float = 0.0
    """Roll of the tool about its axis a, applied to the whole path [rad]."""
    max_joint_step_rad: float = 0.0
    """Largest change of any joint between consecutive samples [rad]: a wrist that
    whips round (through or near q5 = 0) shows here even where it stays on the path."""


class TransitPlanner:
    """Chooses the joint configuration each joint-space transit goes to (module docstring).

    Args:
      arm_model: the arm controller's private plant (world = V).
      X_WV_station: the vehicle's station pose (the rehearsal's vehicle pose).
      controller: the arm controller's configuration (roll weight, damping, limit margin).
      roll_samples: number of tool rolls about a tried at each path's start.
      newton_steps: the most damped Newton steps per sample; the rehearsal converges
        each sample (to 10 µm, 0.1 mrad) within them, as the 1 kHz controller does
        between samples. (Four fixed steps let the rehearsal lag 12–19 mm behind the
        path near the wrist singularity, where it then avoided a wrist flip that the
        controller made.)
      sample_m: spacing of the poses the rehearsal follows along a path [m] (kept as
        the attribute ``sample_m``, which ``plan_phases`` reads).

    These are the rehearsal's own constants, not a scenario's: the diagram uses the
    defaults.
    """

    def __init__(self, arm_model: ArmModel, X_WV_station: RigidTransform,
                 controller: ArmControllerConfig, roll_samples: int = 12,
                 newton_steps: int = 10, sample_m: float = 0.005):
        self._model = arm_model
        self._plant = arm_model.plant
        self._context = self._plant.CreateDefaultContext()
        self._X_WV = X_WV_station
        self._X_VW = X_WV_station.inverse()
        self._config = controller
        self._ik = IK_SETTINGS
        margin = self._ik.joint_limit_margin_rad
        self.q_lower = arm_model.q_lower + margin
        self.q_upper = arm_model.q_upper - margin
        self._roll_samples = max(1, int(roll_samples))
        self._newton_steps = max(1, int(newton_steps))
        self.sample_m = float(sample_m)
        self._big = np.full(self._plant.num_velocities(), 1e3)

    # -- kinematics --

    def _pose_and_jacobian(self, q: np.ndarray):
        plant, frame = self._plant, self._model.tool_frame
        plant.SetPositions(self._context, q)
        X = frame.CalcPoseInWorld(self._context)
        J = plant.CalcJacobianSpatialVelocity(
            self._context, JacobianWrtVariable.kV, frame, np.zeros(3),
            plant.world_frame(), plant.world_frame())
        return X, J

    def _step(self, q: np.ndarray, X_target: RigidTransform, roll_weight: float):
        """One damped Newton step toward X_target (V); returns (q, position err, angle err)."""
        X, J = self._pose_and_jacobian(q)
        R_target = X_target.rotation().matrix()
        V = np.empty(6)
        V[:3] = rotation_error(R_target, X.rotation().matrix())
        V[3:] = X_target.translation() - X.translation()
        # The singularity measure is the full pose Jacobian's (before the roll weighting).
        ik = self._ik
        damping = adaptive_damping(J, ik.damping, ik.singular_value_threshold, ik.max_damping)
        if roll_weight < 1.0:
            J, V = weight_tool_roll(J, V, R_target[:, 2], roll_weight)
        dq = damped_least_squares_with_limits(
            J, V, damping, self.q_lower - q, self.q_upper - q, self._big,
            ik.max_locking_passes)
        return q + dq, float(np.linalg.norm(V[3:])), float(np.linalg.norm(V[:3]))

    def solve_ik(self, X_VG: RigidTransform, q_seed: np.ndarray, roll_weight: float = 1.0,
                 iterations: int = 60) -> tuple[np.ndarray, bool]:
        """Damped Newton IK from q_seed, within the limits; (q, converged to 0.1 mm / 0.1°)."""
        q = np.asarray(q_seed, dtype=float).copy()
        for _ in range(iterations):
            q, e_p, e_r = self._step(q, X_VG, roll_weight)
            if e_p < 1e-4 and e_r < math.radians(0.1):
                return q, True
        return q, False

    def _margin(self, q: np.ndarray) -> float:
        idx = list(WRIST)
        limit = np.min(np.minimum(q[idx] - self.q_lower[idx], self.q_upper[idx] - q[idx]))
        return float(min(limit, abs(math.sin(q[4]))))

    def rehearse(self, q_start: np.ndarray, poses_V: Sequence[RigidTransform],
                 roll_rad: float = 0.0) -> Rehearsal:
        """Follow poses_V from q_start with the controller's IK (roll weighted as it is);
        roll_rad, the roll the poses carry, is recorded in the result."""
        roll_weight = self._config.tool_roll_weight
        q = q_start.copy()
        margin = self._margin(q)
        worst_p = worst_r = step = 0.0
        for X in poses_V:
            q_before = q
            for _ in range(self._newton_steps):
                q, e_p, e_r = self._step(q, X, roll_weight)
                if e_p < 1e-5 and e_r < 1e-4:
                    break
            _, e_p, e_r = self._step(q, X, roll_weight)
            worst_p, worst_r = max(worst_p, e_p), max(worst_r, e_r)
            margin = min(margin, self._margin(q))
            step = max(step, float(np.max(np.abs(q - q_before))))
        tracked = worst_p <= 1e-3 and worst_r <= math.radians(1.0)
        return Rehearsal(q_start.copy(), q, margin, tracked, worst_p, worst_r, roll_rad, step)

    # -- the choice --

    def to_vehicle(self, X_WG: RigidTransform, X_WV: RigidTransform | None = None
                   ) -> RigidTransform:
        """A world tool pose in V at the station pose (or at ``X_WV``)."""
        return (self._X_VW if X_WV is None else X_WV.inverse()) @ X_WG

    def station(self, offset_W_m) -> RigidTransform:
        """The station pose moved by ``offset_W_m`` (3,) in W [m]."""
        return RigidTransform(self._X_WV.rotation(),
                              self._X_WV.translation() + np.asarray(offset_W_m, dtype=float))

    @property
    def roll_weight(self) -> float:
        """The controller's weight of the tool roll in its IK."""
        return self._config.tool_roll_weight

    def choose(self, q_previous: np.ndarray,
               poses_for_roll: Callable[[float], tuple[RigidTransform, list[RigidTransform]]],
               X_WV: RigidTransform | None = None) -> Rehearsal | None:
        """The best start configuration, and tool roll, for a path.

        poses_for_roll(roll) gives, for a roll of the tool about its axis a applied to
        the whole path, the pose the joint-space move ends at and the poses that follow
        it (all W). The key, in order: the rehearsal tracked every pose; the larger margin
        (to 0.01); the smaller largest joint step between samples (to 0.1 rad); the smaller
        worst tracking error (m + 0.2 m/rad · rad, to 1 mm); the smaller joint motion. The
        vehicle is at its station, or at ``X_WV`` (the path's own station). Returns None if
        no candidate's IK converges within the limits."""
        seeds = [np.asarray(q_previous, dtype=float)]
        flipped = wrist_flipped(seeds[0], self.q_lower, self.q_upper)
        if flipped is not None:
            seeds.append(flipped)
        best: Rehearsal | None = None
        best_key = None
        for i in range(self._roll_samples):
            roll = 2.0 * math.pi * i / self._roll_samples
            if roll > math.pi:
                roll -= 2.0 * math.pi
            X_goal_W, poses_W = poses_for_roll(roll)
            X_goal = self.to_vehicle(X_goal_W, X_WV)
            poses = [self.to_vehicle(X, X_WV) for X in poses_W]
            for start in seeds:
                q, ok = self.solve_ik(X_goal, start)
                if not ok:
                    continue
                result = self.rehearse(q, poses, roll)
                motion = float(np.max(np.abs(q - q_previous)))
                error = result.max_position_error_m + 0.2 * result.max_rotation_error_rad
                key = (result.tracked, round(result.margin, 2),
                       -round(result.max_joint_step_rad, 1), -round(error, 3), -motion)
                if best_key is None or key > best_key:
                    best, best_key = result, key
        return best
