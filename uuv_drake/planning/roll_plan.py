"""The tool's roll planned along a path, with the wrist kept on one branch (issue 21).

Why. A sphere-tipped tool leaves its roll about its own axis a free, and the arm
controller's IK weights that roll down (``arm_controller.tool_roll_weight``), so the
wrist picks whatever roll costs the least joint motion *now*. Over the barrel's
transverse arc, where a turns through up to 180° about the barrel's axis, that
greedy choice runs joint 6 into its limit or the wrist through q5 = 0 near the top
(measured: the kinematic replay of the controller's IK along ±69° from the default
station loses the pose by 30 mm; the run along ±89° from 0.2 m lower flipped joints
4 / 6 by 20 / 31° at q5 = 0 and over-pressed to 74 N). A constant roll chosen by the
rehearsal (:class:`uuv_drake.planning.rehearsal.TransitPlanner`) does not track
such an arc at all.

What. :class:`RollPlanner` solves the whole path in order with the planner's
full IK (:func:`uuv_drake.planning.reachability.check_reachable`, the roll left
free), but with q5 held at least ``wrist_margin_rad`` away from 0 on one sign (the
wrist branch; both are tried) and every joint ``joint_margin_rad`` inside its
limits. The roll of each solution about a, relative to the path's own frame, is the
plan (:class:`RollProfile`, a cubic spline in s); the path is then run with that
roll commanded and the roll's weight in the IK at 1 (``PhaseSegment.roll_weight``),
so the controller's differential IK follows the planned branch. Kinematic replay
of the controller's IK along the planned ±69° arc from the default station: 0.0 mm
off the path after the first sample, |q5| ≥ 22°, joint speeds ≤ 39°/s at 2 cm/s
(``benchmarks/arc_reachability.py --replay``).
"""

import dataclasses

import numpy as np
from pydrake.math import RigidTransform
from scipy.interpolate import CubicSpline

from uuv_drake.errors import UnreachablePathError
from uuv_drake.planning.reachability import ArmIkModel, check_reachable

__all__ = ["RollPlanner", "RollProfile"]

Q5 = 4
"""Index of q5 (the wrist's middle joint) in the arm's joint vector."""


@dataclasses.dataclass(frozen=True)
class RollProfile:
    """The tool's roll about a along a path: φ(s) [rad], added to the path's frame."""

    s_m: np.ndarray
    """Arc lengths of the planned samples [m]."""
    roll_rad: np.ndarray
    """Roll at each sample (unwrapped) [rad]."""
    q_rad: np.ndarray
    """(N, 6) the planned joint angles at each sample [rad] (seeds for the IK)."""

    def __post_init__(self):
        object.__setattr__(self, "_spline", CubicSpline(self.s_m, self.roll_rad))

    def __call__(self, s: float) -> float:
        """φ(s) [rad] (s clamped to the path)."""
        return float(self._spline(min(max(s, self.s_m[0]), self.s_m[-1])))

    def rate(self, s: float) -> float:
        """dφ/ds [rad/m]."""
        return float(self._spline(min(max(s, self.s_m[0]), self.s_m[-1]), 1))


def roll_of(R_path: np.ndarray, R_tool: np.ndarray) -> float:
    """The rotation about z that takes the path frame's axes to the tool's [rad] (their
    z axes agree to the IK's tolerance)."""
    R = R_path.T @ R_tool
    return float(np.arctan2(R[1, 0], R[0, 0]))


class RollPlanner:
    """Plans a :class:`RollProfile` for a path from the station (module docstring).

    Args:
      arm: the reachability check's arm model (world = the arm's base B).
      X_WV: the vehicle's station pose; X_VB: the arm's base in V.
      wrist_margin_rad: the least |q5| along the path [rad].
      joint_margin_rad: how far inside its limits every joint stays [rad] (more than
        the controller's own ``IK_SETTINGS.joint_limit_margin_rad``).
      spacing_m: spacing of the planned samples along the path [m].
      max_step_rad: the most any joint may turn between two samples [rad]: the arm must
        follow the plan continuously (the IK may otherwise land on the same roll with
        joint 6 a turn away, which the arm cannot make). Each wrist branch is solved from
        several starts (joint 6 shifted by ±2π/3 and ±4π/3 at the first pose); the
        smoothest plan within the step wins.
    """

    def __init__(self, arm: ArmIkModel, X_WV: RigidTransform, X_VB: RigidTransform,
                 wrist_margin_rad: float = 0.4, joint_margin_rad: float = 0.03,
                 spacing_m: float = 0.02, max_step_rad: float = 1.0):
        self._arm = arm
        self._X_WV, self._X_VB = X_WV, X_VB
        self._wrist_margin = float(wrist_margin_rad)
        self._joint_margin = float(joint_margin_rad)
        self._spacing = float(spacing_m)
        self._max_step = float(max_step_rad)

    def plan(self, path, offset_m: float, X_WV: RigidTransform | None = None
             ) -> RollProfile | None:
        """The roll profile along ``path`` (a ``SmoothPath``) with G ``offset_m`` off the
        surface along −a, the vehicle at the station (or at ``X_WV``); None where neither
        wrist branch reaches the whole path."""
        candidates = self.candidates(path, offset_m, X_WV)
        return candidates[0] if candidates else None

    def candidates(self, path, offset_m: float, X_WV: RigidTransform | None = None
                   ) -> list[RollProfile]:
        """Every distinct plan within ``max_step_rad`` (both wrist branches, each start of
        joint 6), the smoothest first (the phases take the first whose transit they can
        reach)."""
        X_WV = self._X_WV if X_WV is None else X_WV
        n = max(2, int(np.ceil(path.length_m / self._spacing)) + 1)
        s = np.linspace(0.0, path.length_m, n)
        frames = [path.pose(s_k) for s_k in s]
        poses = [RigidTransform(X.rotation(), X.translation()
                                - offset_m * X.rotation().matrix()[:, 2]) for X in frames]
        arm = self._arm
        found = []
        for sign in (1.0, -1.0):
            lower = arm.q_lower + self._joint_margin
            upper = arm.q_upper - self._joint_margin
            if sign > 0:
                lower[Q5] = max(lower[Q5], self._wrist_margin)
            else:
                upper[Q5] = min(upper[Q5], -self._wrist_margin)
            for shift in (0.0, 2.0 * np.pi / 3.0, -2.0 * np.pi / 3.0, 4.0 * np.pi / 3.0,
                          -4.0 * np.pi / 3.0):
                start = 0.5 * (lower + upper)
                start[5] = np.clip(start[5] + shift, lower[5], upper[5])
                try:
                    q = check_reachable(arm, X_WV, self._X_VB, poses, s,
                                        joint_limits=(lower, upper), q_start=start,
                                        path_name=path.name)
                except UnreachablePathError:
                    continue
                step = float(np.max(np.abs(np.diff(q, axis=0)))) if n > 1 else 0.0
                if step <= self._max_step and not any(
                        np.max(np.abs(q - other)) < 1e-3 for _, other in found):
                    found.append((step, q))
        found.sort(key=lambda item: item[0])
        R_WB = (X_WV @ self._X_VB).rotation().matrix()
        profiles = []
        for _, q in found:
            roll = [roll_of(X.rotation().matrix(), R_WB @ arm.fk(q_k).rotation().matrix())
                    for X, q_k in zip(frames, q, strict=True)]
            profiles.append(RollProfile(s, np.unwrap(roll), q))
        return profiles
