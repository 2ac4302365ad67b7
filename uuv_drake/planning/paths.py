"""Tool paths: on the object model, transferred onto the identified object (eq. 3),
projected onto the scanned surface, and smoothed into an arc-length-timed B-spline.

A path is a sequence of points X'_j on the model surface (model frame O) with
unit tool orientation vectors a'_j (approach, pointing INTO the surface) and
b'_j (along the motion), plus a force setpoint per segment. The pipeline is

1. ``make_model_path(config)`` — the paper's two barrel paths, or a user file
   (``load_path``): :mod:`~uuv_drake.planning.path_kinds`, :mod:`~uuv_drake.planning.path_io`;
2. ``transfer_path(model_path, X_WO)`` — eq. (3),
   X_j = H_D + M_r2·M_r1·(X'_j − H_K), a_j = M_r2·M_r1·a'_j, b_j = M_r2·M_r1·b'_j:
   :mod:`~uuv_drake.planning.transfer`;
3. ``project_path(path_W, scan, config)`` — the points T_j on the scanned
   (real) surface, found along ±(projection direction), with a_j re-derived from
   the smoothed scan normal; ``drop_tool_sphere`` rests the tool's tip sphere on it:
   :mod:`~uuv_drake.planning.projection`;
4. ``SmoothPath(path, config, speed_mps, start_stop_ramp_s)`` — cubic parametric
   B-spline through T_j, a spline of the approach vectors, arc-length tables, the
   timing law s(t) and the force profile F(s): :mod:`~uuv_drake.planning.smoothing`.

The data type of every step is ``ToolPath`` (:mod:`~uuv_drake.planning.tool_path`).
Every function is pure; ``trajectory.ToolTrajectorySource`` is the LeafSystem
that plays a sequence of ``SmoothPath`` objects. This module gathers the public names.

Tool frame G from a path sample: z_G = a (approach, the tool axis, see
docs/conventions.md), x_G = b (along the motion), y_G = a × b.
"""

from uuv_drake.planning.path_io import load_path, save_path_csv
from uuv_drake.planning.path_kinds import (
    PathConfig,
    barrel_longitudinal_path,
    barrel_transverse_path,
    make_model_path,
)
from uuv_drake.planning.projection import drop_tool_sphere, project_path
from uuv_drake.planning.smoothing import SmoothPath, SpeedProfile, smoothstep5
from uuv_drake.planning.tool_path import ModelPath, ToolPath
from uuv_drake.planning.transfer import Eq3Transforms, eq3_transforms, transfer_path

__all__ = [
    "Eq3Transforms",
    "ModelPath",
    "PathConfig",
    "SmoothPath",
    "SpeedProfile",
    "ToolPath",
    "barrel_longitudinal_path",
    "barrel_transverse_path",
    "drop_tool_sphere",
    "eq3_transforms",
    "load_path",
    "make_model_path",
    "project_path",
    "save_path_csv",
    "smoothstep5",
    "transfer_path",
]
