"""Reachability of a tool path from the current vehicle pose (inverse kinematics with joint limits).

Before a path is run, every checked pose of it must be reachable by the arm
from where the vehicle holds station: an unreachable path is an
``UnreachablePathError`` naming the first unreachable point and how far the
best reachable pose is from it — not a silent failure mid-run.

The arm model is the arm alone (``models/puma560.sdf`` with ``models/tool.sdf``
welded on ``puma_flange``) with ``puma_base`` welded to the world; path poses
are brought into the arm-base frame B with X_BG = (X_WV · X_VB)⁻¹ · X_WG, so
the vehicle model is not needed, only the vehicle pose X_WV and the vehicle →
arm-base transform X_VB.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.multibody.plant import MultibodyPlant
from pydrake.solvers import Solve

from uuv_drake.errors import UnreachablePathError
from uuv_drake.plant.arm_model import TOOL_FRAME, add_arm, make_parser
from uuv_drake.resources import MODELS_DIR

__all__ = ["ArmIkModel", "ReachabilityConfig", "check_reachable", "path_tool_poses"]


@dataclasses.dataclass
class ReachabilityConfig:
    """Tolerances of the pre-run reachability check."""

    position_tolerance_m: float = 0.001
    """A pose counts as reached if G is within this distance of it [m]."""
    orientation_tolerance_rad: float = 0.02
    """… and the tool frame within this angle of it [rad]."""
    tool_roll_free: bool = True
    """Leave the tool's roll about its axis (z of G) free, as the arm controller's IK
    does for a sphere-tipped tool (``tool_roll_weight``) and the rehearsal chooses it:
    the orientation tolerance is then on the axis alone. With a cranked tool the roll
    moves the wrist, so a path out of reach at its model roll may be reachable at
    another."""
    check_spacing_m: float = 0.01
    """Path poses are checked every this much arc length (ends always) [m]."""
    restarts: int = 6
    """Extra initial guesses tried (deterministic, spread over the joint ranges)
    before a pose is declared unreachable."""
    orientation_cost_m_per_rad: float = 0.1
    """Weight that turns orientation error into an equivalent distance when the
    best reachable pose is searched [m/rad]."""
    seed: int = 0
    """Seeds the spread of restart guesses."""


class ArmIkModel:
    """The arm (and tool) alone, arm base B welded to the world, for inverse kinematics.

    plant: a finalised MultibodyPlant whose world frame is B, holding the joints
    named ``joint_names``; ``tool_frame_name`` is the frame G to place.
    """

    def __init__(
        self,
        plant: MultibodyPlant,
        tool_frame_name: str = "tool_tip",
        joint_names: Sequence[str] = tuple(f"puma_joint_{i}" for i in range(1, 7)),
    ) -> None:
        self.plant = plant
        self.context = plant.CreateDefaultContext()
        self.tool_frame = plant.GetFrameByName(tool_frame_name)
        self.joints = [plant.GetJointByName(n) for n in joint_names]
        self.q_lower = np.array([j.position_lower_limits()[0] for j in self.joints])
        self.q_upper = np.array([j.position_upper_limits()[0] for j in self.joints])
        self._q_index = np.array([j.position_start() for j in self.joints])

    @classmethod
    def from_models(cls, tool_sdf: str | Path | None = None) -> ArmIkModel:
        """The arm of :func:`uuv_drake.plant.arm_model.add_arm` with its base welded to the
        world and a tool (default models/tool.sdf) on the flange.

        Without a tool model (``tool_sdf`` not a file) the target frame is ``puma_flange``.
        """
        tool_sdf = Path(tool_sdf) if tool_sdf else MODELS_DIR / "tool.sdf"
        plant = MultibodyPlant(time_step=0.0)
        added = add_arm(plant, make_parser(plant), plant.world_frame(),
                        tool_model=tool_sdf if tool_sdf.is_file() else None)
        plant.Finalize()
        return cls(plant, TOOL_FRAME if added.tool is not None else "puma_flange")

    def fk(self, q: np.ndarray) -> RigidTransform:
        """X_BG at joint angles q."""
        x = self.plant.GetPositions(self.context).copy()
        x[self._q_index] = q
        self.plant.SetPositions(self.context, x)
        return self.plant.CalcRelativeTransform(
            self.context, self.plant.world_frame(), self.tool_frame)

    def _ik(self, X_BG: RigidTransform, q_lower, q_upper, tol_p, tol_R, roll_free=False):
        ik = InverseKinematics(self.plant, with_joint_limits=False)
        q = ik.q()
        ik.prog().AddBoundingBoxConstraint(q_lower, q_upper, q[self._q_index])
        world = self.plant.world_frame()
        if tol_p is None:  # best-effort: costs instead of constraints
            ik.AddPositionCost(world, X_BG.translation(), self.tool_frame, np.zeros(3),
                               np.eye(3))
        else:
            ik.AddPositionConstraint(self.tool_frame, np.zeros(3), world,
                                     X_BG.translation() - tol_p, X_BG.translation() + tol_p)
            if roll_free:
                ik.AddAngleBetweenVectorsConstraint(
                    world, X_BG.rotation().matrix()[:, 2], self.tool_frame,
                    np.array([0.0, 0.0, 1.0]), 0.0, tol_R)
            else:
                ik.AddOrientationConstraint(world, X_BG.rotation(), self.tool_frame,
                                            RigidTransform().rotation(), tol_R)
        return ik, q

    def solve(
        self, X_BG: RigidTransform, q_guess: np.ndarray, q_lower, q_upper,
        tol_p: float, tol_R: float, roll_free: bool = False,
    ) -> np.ndarray | None:
        """Joint angles placing G at X_BG within the tolerances (with roll_free, G's
        position and z axis only), or None."""
        # Constrain to half the tolerance: the solver stops on the constraint's edge.
        ik, q = self._ik(X_BG, q_lower, q_upper, 0.5 * tol_p / np.sqrt(3.0), 0.5 * tol_R,
                         roll_free)
        x0 = self.plant.GetPositions(self.context).copy()
        x0[self._q_index] = q_guess
        result = Solve(ik.prog(), x0)
        if not result.is_success():
            return None
        q_sol = result.GetSolution(q)[self._q_index]
        # Check the answer ourselves: a solver's "success" is not the pose we asked for.
        e_p, e_R = pose_error(self.fk(q_sol), X_BG, roll_free)
        return q_sol if e_p <= tol_p and e_R <= tol_R else None

    def best_effort(
        self, X_BG: RigidTransform, q_guesses: Sequence[np.ndarray], q_lower, q_upper,
        orientation_weight_m_per_rad: float, roll_free: bool = False,
    ) -> tuple[np.ndarray, float, float]:
        """Joint angles (within limits) closest to X_BG: (q, position error [m], angle [rad];
        with roll_free the angle between the z axes)."""
        best = None
        for q_guess in q_guesses:
            ik, q = self._ik(X_BG, q_lower, q_upper, None, None)
            if roll_free:
                # 2(1 − cos θ) ≈ θ²: the same weight as the full orientation cost's.
                ik.AddAngleBetweenVectorsCost(
                    self.plant.world_frame(), X_BG.rotation().matrix()[:, 2], self.tool_frame,
                    np.array([0.0, 0.0, 1.0]), 2.0 * orientation_weight_m_per_rad**2)
            else:
                ik.AddOrientationCost(self.plant.world_frame(), X_BG.rotation(),
                                      self.tool_frame, RigidTransform().rotation(),
                                      orientation_weight_m_per_rad**2)
            x0 = self.plant.GetPositions(self.context).copy()
            x0[self._q_index] = q_guess
            result = Solve(ik.prog(), x0)
            q_sol = np.clip(result.GetSolution(q)[self._q_index], q_lower, q_upper)
            e_p, e_R = pose_error(self.fk(q_sol), X_BG, roll_free)
            score = e_p + orientation_weight_m_per_rad * e_R
            if best is None or score < best[0]:
                best = (score, q_sol, e_p, e_R)
        return best[1], best[2], best[3]


def pose_error(X_actual: RigidTransform, X_desired: RigidTransform,
               roll_free: bool = False) -> tuple[float, float]:
    """(distance [m], rotation angle [rad]) between two poses; with roll_free the angle
    between their z axes (the roll about z left out)."""
    e_p = float(np.linalg.norm(X_actual.translation() - X_desired.translation()))
    if roll_free:
        cos = X_actual.rotation().matrix()[:, 2] @ X_desired.rotation().matrix()[:, 2]
        return e_p, float(np.arccos(np.clip(cos, -1.0, 1.0)))
    e_R = float((X_actual.rotation().inverse() @ X_desired.rotation()).ToAngleAxis().angle())
    return e_p, e_R


def path_tool_poses(
    path, spacing_m: float, tip_radius_m: float = 0.0
) -> tuple[np.ndarray, list[RigidTransform]]:
    """(s [m], X_WG) every ``spacing_m`` along a ``SmoothPath`` (ends included), with G
    ``tip_radius_m`` off the surface along −a as ``ToolTrajectorySource`` commands it."""
    n = max(2, int(np.ceil(path.length_m / spacing_m)) + 1)
    s = np.linspace(0.0, path.length_m, n)
    poses = []
    for s_k in s:
        X = path.pose(s_k)
        a = X.rotation().matrix()[:, 2]
        poses.append(RigidTransform(X.rotation(), X.translation() - tip_radius_m * a))
    return s, poses


def check_reachable(
    arm: ArmIkModel,
    X_WV: RigidTransform,
    X_VB: RigidTransform,
    poses_W: Sequence[RigidTransform],
    s_m: Sequence[float] | None = None,
    joint_limits: tuple[np.ndarray, np.ndarray] | None = None,
    config: ReachabilityConfig | None = None,
    q_start: np.ndarray | None = None,
    path_name: str = "path",
) -> np.ndarray:
    """Joint angles (N, 6) reaching every pose X_WG in ``poses_W``, in order.

    X_WV: vehicle pose; X_VB: arm base B (``puma_base``) in the vehicle frame.
    joint_limits: (lower, upper) [rad], default the model's. Each pose is
    solved from the previous solution (the arm moves continuously along the
    path), then from ``config.restarts`` spread guesses. Raises
    ``UnreachablePathError`` at the first pose none of them reaches, naming its
    index, arc length s (if given), position in W and the distance and angle by
    which the best reachable pose misses it (also as the error's attributes
    ``index``, ``s_m``, ``p_W``, ``distance_m``, ``angle_rad``).
    """
    config = config or ReachabilityConfig()
    q_lower, q_upper = (arm.q_lower, arm.q_upper) if joint_limits is None else (
        np.asarray(joint_limits[0], float), np.asarray(joint_limits[1], float))
    X_BW = (X_WV @ X_VB).inverse()
    rng = np.random.default_rng(config.seed)
    restarts = [np.clip(np.zeros(6), q_lower, q_upper)] + [
        rng.uniform(q_lower, q_upper) for _ in range(config.restarts)
    ]
    q_prev = np.clip(q_start if q_start is not None else 0.5 * (q_lower + q_upper),
                     q_lower, q_upper)
    solutions = []
    for j, X_WG in enumerate(poses_W):
        X_BG = X_BW @ X_WG
        q_sol = None
        for guess in [q_prev, *restarts]:
            q_sol = arm.solve(X_BG, guess, q_lower, q_upper, config.position_tolerance_m,
                              config.orientation_tolerance_rad, config.tool_roll_free)
            if q_sol is not None:
                break
        if q_sol is None:
            _, e_p, e_R = arm.best_effort(X_BG, [q_prev, *restarts], q_lower, q_upper,
                                          config.orientation_cost_m_per_rad,
                                          config.tool_roll_free)
            where = f" (s = {s_m[j]:.3f} m)" if s_m is not None else ""
            p = X_WG.translation()
            error = UnreachablePathError(
                f"{path_name}: point {j}{where} at W [{p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}] m "
                f"is out of the arm's reach from the current vehicle pose: the best reachable "
                f"tool pose misses it by {e_p * 1e3:.1f} mm and {np.degrees(e_R):.1f} deg; "
                "move the vehicle closer or shorten the path"
            )
            error.index, error.s_m, error.p_W = j, (None if s_m is None else s_m[j]), p
            error.distance_m, error.angle_rad = e_p, e_R
            raise error
        solutions.append(q_sol)
        q_prev = q_sol
    return np.array(solutions)


def arm_at_station(plant, vehicle, tool_sdf, X_WV: RigidTransform
                   ) -> tuple[ArmIkModel, RigidTransform, RigidTransform]:
    """(the arm's IK model, the station X_WV, X_VB of the arm's base ``arm_mount`` in V)
    for a scene's ``plant`` with the vehicle's model instance ``vehicle``."""
    arm = ArmIkModel.from_models(tool_sdf=tool_sdf)
    X_VB = plant.GetFrameByName("arm_mount", vehicle).GetFixedPoseInBodyFrame()
    return arm, X_WV, X_VB


def reachability_check(arm: ArmIkModel, X_WV: RigidTransform, X_VB: RigidTransform,
                       tip_radius_m: float):
    """A callable(list[SmoothPath]) raising UnreachablePathError for the first path the arm
    does not reach in order from X_WV moved by the path's ``station_offset_W_m`` (poses
    every 1 cm)."""

    def check(paths) -> None:
        for path in paths:
            s, poses = path_tool_poses(path, 0.01, tip_radius_m)
            offset = getattr(path, "station_offset_W_m", np.zeros(3))
            X = RigidTransform(X_WV.rotation(), X_WV.translation() + offset)
            check_reachable(arm, X, X_VB, poses, s, path_name=path.name)

    return check
