"""PathPlanner: turns the identified object into the tool paths, once, in the loop.

When the identifier first reports an accepted pose, this system carries the
model paths onto the object (the paper's eq. 3), projects them onto the scanned
surface (dents, fouling), smooths them (cubic B-spline, arc-length timing),
checks every point against the arm's workspace from the vehicle's pose, and
holds the result in its state. ``ToolTrajectorySource(paths=None)`` reads it.
"""

# ruff: noqa: RUF009 (param() and section() of uuv_drake.schema return dataclasses.field();
# pyproject's flake8-bugbear.extend-immutable-calls should name them, then this goes)

import dataclasses

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem

from uuv_drake.geometry import TriangleSurface
from uuv_drake.plant.arm_model import tool_tip_radius_m
from uuv_drake.planning.path_kinds import PathConfig, make_model_path
from uuv_drake.planning.phases import TrajectoryConfig
from uuv_drake.planning.projection import drop_tool_sphere, project_path
from uuv_drake.planning.smoothing import SmoothPath
from uuv_drake.planning.transfer import transfer_path
from uuv_drake.schema import param


@dataclasses.dataclass
class PlannerConfig:
    """How the identified pose of a symmetric object is made definite before planning.

    A barrel's pose is unobservable about its axis (and up to a 180° flip): the
    identifier returns one member of the symmetry class. The model paths are defined
    with "top" = model +z, so the pose is turned about the symmetry axis until model +z
    is closest to ``up_W``, and flipped so that the model's symmetry axis points along
    ``axis_direction_W`` (which end the longitudinal path starts from)."""

    up_W: list[float] = param([0.0, 0.0, 1.0], "", length=3)
    """World direction that the model's +z ("top") should face [-] (not zero)."""
    axis_direction_W: list[float] = param([-1.0, 0.0, 0.0], "", length=3)
    """World direction the model's symmetry axis should point along after the flip [-]
    (not zero)."""
    check_reachability: bool = param(True)
    """Check every path point against the arm's workspace before running."""


def canonical_pose(X_WO: RigidTransform, symmetry, config: PlannerConfig) -> RigidTransform:
    """The member of X_WO's symmetry class whose model +z is closest to ``up_W`` and
    whose continuous axis points along ``axis_direction_W`` (see PlannerConfig)."""
    from pydrake.math import RotationMatrix

    if symmetry is None or symmetry.continuous_axis is None:
        return X_WO
    R = X_WO.rotation().matrix()
    axis = np.asarray(symmetry.continuous_axis, dtype=float)
    axis /= np.linalg.norm(axis)
    pointing_back = np.dot(R @ axis, np.asarray(config.axis_direction_W, dtype=float)) < 0
    if symmetry.flip_axis is not None and pointing_back:
        f = np.asarray(symmetry.flip_axis, dtype=float)
        f /= np.linalg.norm(f)
        R = R @ (2.0 * np.outer(f, f) - np.eye(3))  # 180° about the flip axis
    # Rotate about the axis: maximise (R Rot(axis, θ) e_z) · up.
    up_O = R.T @ np.asarray(config.up_W, dtype=float)
    e_z = np.array([0.0, 0.0, 1.0])
    u = up_O - np.dot(up_O, axis) * axis
    v = e_z - np.dot(e_z, axis) * axis
    if np.linalg.norm(u) < 1e-9 or np.linalg.norm(v) < 1e-9:
        return RigidTransform(RotationMatrix(R), X_WO.translation())
    u, v = u / np.linalg.norm(u), v / np.linalg.norm(v)
    theta = np.arctan2(np.dot(axis, np.cross(v, u)), np.dot(v, u))
    from pydrake.common.eigen_geometry import AngleAxis

    R_turn = RotationMatrix(AngleAxis(theta, axis)).matrix()
    return RigidTransform(RotationMatrix(R @ R_turn), X_WO.translation())


@dataclasses.dataclass
class PlannedPath:
    """One path through every stage of planning (all in W except ``model``)."""

    name: str
    model: object  # ToolPath in the object frame
    transferred: object  # ToolPath in W, eq. (3)
    projected: object  # ToolPath in W, on the scanned surface
    smooth: SmoothPath


def plan_paths(
    path_configs: list[PathConfig],
    trajectory: TrajectoryConfig,
    X_WO: RigidTransform,
    scan_W,
    p_WCamera: np.ndarray | None = None,
    reachability=None,
    symmetry=None,
    planner_config: PlannerConfig | None = None,
    tip_radius_m: float | None = None,
) -> list[PlannedPath]:
    """Model paths → eq. (3) transfer → projection onto ``scan_W`` → B-spline.

    The identified pose is first made definite for a symmetric object
    (``canonical_pose``). reachability: optional callable(list[SmoothPath]) that
    raises UnreachablePathError. ``tip_radius_m``: the tool's tip sphere (None:
    :func:`uuv_drake.plant.arm_model.tool_tip_radius_m` of ``tool.sdf``).
    """
    X_WO = canonical_pose(X_WO, symmetry, planner_config or PlannerConfig())
    planned = []
    o_W = None
    if p_WCamera is not None:
        o = X_WO.translation() - np.asarray(p_WCamera, dtype=float)
        o_W = o / np.linalg.norm(o)
    for config in path_configs:
        model = make_model_path(config)
        transferred = transfer_path(model, X_WO)
        projected = project_path(transferred, scan_W, config, o_W=o_W) if scan_W is not None \
            else transferred
        # "scan" needs a scan: without one the path is the model's own, whose offset
        # T_j − r a_j already rests on the (convex) model surface.
        if config.tool_envelope == "section" or (config.tool_envelope == "scan"
                                                 and scan_W is not None):
            projected = drop_tool_sphere(
                projected, tool_tip_radius_m() if tip_radius_m is None else tip_radius_m,
                surface=scan_W if config.tool_envelope == "scan" else None)
        smooth = SmoothPath(projected, config, trajectory.speed_mps, trajectory.start_stop_ramp_s)
        planned.append(PlannedPath(config.name, model, transferred, projected, smooth))
    if reachability is not None:
        reachability([p.smooth for p in planned])
    return planned


class _Frozen:
    """An immutable value in abstract state: Drake copies abstract state (by deepcopy) at
    every unrestricted update; the plan never changes once made, so sharing is safe."""

    def __init__(self, value):
        self.value = value
        self.smooth = [p.smooth for p in value]  # one list object, so readers can cache on it

    def __deepcopy__(self, memo):
        return self


class PathPlanner(LeafSystem):
    """Plans the tool paths when the identification is first accepted; holds them.

    Input ports:
      X_WO_identified    abstract RigidTransform, object pose in W (identifier)
      accepted (1,)      1 once the identification is verified
      scanned_surface_W  abstract TriangleSurface, the scan in W (identifier)
      X_WC               abstract RigidTransform, camera pose in W at the scan (optional;
                         for projection along o)
    Output ports:
      planned_paths      list[SmoothPath] in W; empty until planned
    """

    def __init__(self, path_configs: list[PathConfig], trajectory: TrajectoryConfig,
                 period_s: float, reachability=None, symmetry=None,
                 config: PlannerConfig | None = None, tip_radius_m: float | None = None):
        super().__init__()
        self._tip_radius_m = tip_radius_m
        self._symmetry = symmetry
        self._planner_config = config or PlannerConfig()
        self._configs = list(path_configs)
        self._trajectory = trajectory
        self._reachability = reachability
        self._X_WO = self.DeclareAbstractInputPort("X_WO_identified",
                                                   AbstractValue.Make(RigidTransform()))
        self._accepted = self.DeclareVectorInputPort("accepted", 1)
        # The model value only types the port; Drake 1.58 (nanobind bindings) refuses Make(None).
        self._scan = self.DeclareAbstractInputPort(
            "scanned_surface_W",
            AbstractValue.Make(TriangleSurface(np.zeros((0, 3)), np.zeros((0, 3)), "W")))
        self._X_WC = self.DeclareAbstractInputPort("X_WC", AbstractValue.Make(RigidTransform()))
        self._planned = self.DeclareAbstractState(AbstractValue.Make(_Frozen([])))
        self.DeclarePeriodicUnrestrictedUpdateEvent(period_sec=period_s, offset_sec=0.0,
                                                    update=self._update)
        self.DeclareAbstractOutputPort(
            "planned_paths", lambda: AbstractValue.Make([]),
            lambda context, output: output.set_value(
                context.get_abstract_state(self._planned).get_value().smooth),
            prerequisites_of_calc={self.abstract_state_ticket(self._planned)})

    def _update(self, context, state) -> None:
        if context.get_abstract_state(self._planned).get_value().value:
            return
        if self._accepted.Eval(context)[0] < 0.5:
            return
        X_WC = self._X_WC.Eval(context) if self._X_WC.HasValue(context) else None
        planned = plan_paths(self._configs, self._trajectory, self._X_WO.Eval(context),
                             self._scan.Eval(context),
                             None if X_WC is None else X_WC.translation(),
                             self._reachability, self._symmetry, self._planner_config,
                             self._tip_radius_m)
        state.get_mutable_abstract_state(self._planned).set_value(_Frozen(planned))

    def planned(self, context) -> list[PlannedPath]:
        """The planned paths held in this system's state in ``context`` (after a run)."""
        return context.get_abstract_state(self._planned).get_value().value
