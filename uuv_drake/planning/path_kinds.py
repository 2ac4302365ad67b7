"""Path kinds: the scenario's description of one tool path (``PathConfig``) and the model
paths X'_j, a'_j, b'_j it makes — the paper's two barrel paths, or a user file.

The barrel paths are generated on the nominal barrel *model* (axis along x, origin at its
centroid, angle 0 = top generatrix +z); the later steps carry them onto what the camera
saw (:mod:`~uuv_drake.planning.transfer`, :mod:`~uuv_drake.planning.projection`,
:mod:`~uuv_drake.planning.smoothing`).
"""

# ruff: noqa: RUF009 (param() and section() of uuv_drake.schema return dataclasses.field();
# pyproject's flake8-bugbear.extend-immutable-calls should name them, then this goes)

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from uuv_drake.errors import ScenarioError
from uuv_drake.planning.path_io import load_path
from uuv_drake.planning.tool_path import ToolPath
from uuv_drake.plant.objects import BARREL_LENGTH_m, BARREL_RADIUS_m
from uuv_drake.schema import param

__all__ = [
    "HOLE_FILLS",
    "PATH_KINDS",
    "PROJECTION_DIRECTIONS",
    "TOOL_ENVELOPES",
    "PathConfig",
    "barrel_longitudinal_path",
    "barrel_transverse_path",
    "make_model_path",
]

PATH_KINDS = ("barrel_longitudinal", "barrel_transverse", "file")
PROJECTION_DIRECTIONS = ("approach", "camera")
HOLE_FILLS = ("interpolate_offset", "model")
TOOL_ENVELOPES = ("none", "scan", "section")


@dataclasses.dataclass
class PathConfig:
    """One tool path of a scenario (``paths:`` list; plain types for ``yaml_load_typed``).

    The barrel paths are generated on the nominal barrel *model*, the identifier's
    (``plant.objects.BARREL_RADIUS_m``, ``BARREL_LENGTH_m``, axis along x, origin at its
    centroid, angle 0 = top generatrix +z); the real barrel may differ and the
    projection step puts the path onto what the camera saw.
    """

    name: str = param("longitudinal")
    kind: str = param("barrel_longitudinal", choices=PATH_KINDS)
    """"barrel_longitudinal" (line along the top generatrix), "barrel_transverse"
    (semicircle over the top in the plane x = ``axial_position_m``) or "file"."""
    file: str = param("")
    """CSV (columns x,y,z,ax,ay,az,bx,by,bz,force_N[,segment]) or YAML path, model
    frame O [m]; used when kind == "file"."""
    segment_forces_N: list[float] = param([60.0, 90.0, 60.0], "N", ge=0, min_length=1,
                                          warn_above=500.0)
    """Force setpoint of each segment [N], pressed along a (into the surface)."""
    segment_fractions: list[float] = param([], "", gt=0, min_length=0)
    """Share of the path length of each segment (one per segment); empty = equal shares."""
    line_length_m: float = param(0.38, "m", gt=0)
    """Length of the longitudinal line, centred on the barrel [m]. The default stays
    between the two rolling hoops (at ±0.22 m, 30 mm wide, 12 mm high in
    ``plant/objects.py``), 15 mm clear of their flanks: a 25 mm tip sphere cannot
    follow a hoop's flank, and pressing across a 12 mm step is no cleaning stroke.
    A longer line passes over the hoops (the projection puts it onto them)."""
    axial_position_m: float = param(0.0, "m")
    """x of the transverse semicircle's plane, model frame [m] (0 = midway between
    the two rolling hoops of a 200 L drum)."""
    reverse: bool = param(False)
    """Run the transverse arc from θ = +span/2 to −span/2 instead (which side the tool
    starts on: the wrist's tilt then grows away from its singularity, not through it)."""
    arc_span_rad: float = param(math.pi, "rad", gt=0, le=2 * math.pi)
    """Angular span of the transverse arc, centred on the top [rad] (π = semicircle)."""
    point_spacing_m: float = param(0.005, "m", gt=0, warn_below=1e-4)
    """Spacing of the model points X'_j [m]."""
    force_ramp_s: float = param(1.0, "s", ge=0)
    """Time over which the force setpoint blends between adjacent segments [s],
    centred on the boundary (a length of force_ramp_s × speed along the path)."""
    projection_direction: str = param("approach", choices=PROJECTION_DIRECTIONS)
    """"approach": project each point along ±a_j (the model surface normal);
    "camera": along ±o, the unit vector camera → object centre, as in the paper."""
    projection_bound_m: float = param(0.05, "m", gt=0)
    """Largest |offset| accepted between a transferred point and its projection [m]."""
    hole_fill: str = param("interpolate_offset", choices=HOLE_FILLS)
    """Where the scan has a hole: "interpolate_offset" keeps the model point shifted
    by the projection offset interpolated from the neighbouring projected points;
    "model" keeps the transferred model point. Either way ``projected`` is False."""
    normal_smoothing_radius_m: float = param(0.01, "m", ge=0)
    """Scan triangles within this radius of T_j are averaged (area-weighted) into
    the surface normal that gives a_j [m]."""
    surface_fit_radius_m: float = param(0.0, "m", ge=0)
    """Where > 0, each hit T_j is moved onto a quadric fitted (least squares) to the
    scan's vertices within this radius of it, in the frame of its smoothed normal:
    the scan's noise is averaged over the patch instead of followed point by point,
    while features wider than the radius (dents, fouling) stay [m]. 0: the raw hit on
    the triangulated scan."""
    smoothing_rms_m: float = param(5e-5, "m", ge=0)
    """RMS distance allowed between the B-spline and the points T_j [m]
    (make_splprep's s = N · smoothing_rms_m²); 0 interpolates."""
    smoothing_max_error_m: float = param(1.5e-4, "m", ge=0)
    """Largest distance allowed between the B-spline and any T_j [m]: the
    smoothing s is halved until it holds (0 = no such bound)."""
    station_offset_W_m: list[float] = param([0.0, 0.0, 0.0], "m", length=3,
                                             warn_above=0.5)
    """Where the vehicle hovers while this path runs, relative to the scenario's
    station, in W [m]: it moves there (a planned setpoint move the stabiliser holds)
    during the transit before the path, as an operator lowers the vehicle to reach
    the barrel's flanks. The path is planned and checked from there."""
    tool_envelope: str = param("none", choices=TOOL_ENVELOPES)
    """Where the tool's tip sphere (radius: the tool model's, ``ArmConfig.tool_tip_radius_m()``) is
    commanded: "none", at T_j − r a_j (the offset of the projected point); "scan", each
    T_j lifted along −a_j until the sphere rests on the scanned surface instead of
    cutting into it (:func:`drop_tool_sphere`, a ball-end cutter's "drop cutter");
    "section", the same onto the curve through the points T_j themselves. The offset
    cuts in where the surface bends tighter than the sphere, where a_j (a normal
    averaged over ``normal_smoothing_radius_m``) leans off the local slope, and where
    the quadric fit (``surface_fit_radius_m``) rounds a convex edge off: on the default
    barrel's fouling edge the offset sphere sat 2.9 mm inside the scan."""
    orientation_smoothing_rms_rad: float = param(0.0, "rad", ge=0)
    """RMS angle allowed between the orientation spline's a and the points' a_j [rad]
    (make_splprep's s = N · rms²); 0 interpolates."""
    orientation_smoothing_max_error_rad: float = param(0.0, "rad", ge=0)
    """Largest angle allowed between the orientation spline's a and any a_j [rad]: the
    smoothing is halved until it holds (0 = no such bound)."""


def _segments_from_fractions(
    s: np.ndarray, forces: Sequence[float], fractions: Sequence[float]
) -> np.ndarray:
    """Segment index of each point at path length s, for segments of the given shares."""
    n_seg = len(forces)
    if n_seg == 0:
        raise ScenarioError("segment_forces_N is empty; give at least one force [N]")
    shares = np.asarray(fractions if fractions else [1.0] * n_seg, dtype=float)
    if len(shares) != n_seg or np.any(shares <= 0):
        raise ScenarioError(
            f"segment_fractions has {len(shares)} entries for {n_seg} segments; "
            "give one positive share per segment (or none for equal shares)"
        )
    edges = np.cumsum(shares / shares.sum())[:-1] * s[-1]
    return np.searchsorted(edges, s, side="right")


def _check_forces(config: PathConfig) -> np.ndarray:
    forces = np.asarray(config.segment_forces_N, dtype=float)
    if forces.size == 0 or np.any(forces < 0):
        raise ScenarioError(
            f"path '{config.name}': segment_forces_N must be non-negative forces [N]"
        )
    return forces


def barrel_longitudinal_path(config: PathConfig) -> ToolPath:
    """Line along the top generatrix (y = 0, z = r) of the barrel model, centred.

    a' = −z (into the top), b' = +x. By default the line stays between the rolling
    hoops (``PathConfig.line_length_m``); the paper's segments are 60 / 90 / 60 N.
    """
    length = min(config.line_length_m, BARREL_LENGTH_m)
    n = max(2, round(length / config.point_spacing_m) + 1)
    x = np.linspace(-length / 2, length / 2, n)
    points = np.column_stack([x, np.zeros(n), np.full(n, BARREL_RADIUS_m)])
    forces = _check_forces(config)
    segment = _segments_from_fractions(x - x[0], forces, config.segment_fractions)
    return ToolPath(
        name=config.name,
        points=points,
        approach=[0.0, 0.0, -1.0],
        along=[1.0, 0.0, 0.0],
        segment=segment,
        force_N=forces[segment],
        frame="O",
    )


def barrel_transverse_path(config: PathConfig) -> ToolPath:
    """Arc over the top of the barrel model in the plane x = ``axial_position_m``.

    Angle θ about +x (right hand) from the top generatrix, θ ∈ [−span/2, span/2]:
    X' = (x0, −r sin θ, r cos θ), a' = −X'_radial / r (into the barrel),
    b' = dX'/dθ / r. The paper's segments are 60 / 90 N.
    """
    r = BARREL_RADIUS_m
    arc_length = r * config.arc_span_rad
    n = max(2, round(arc_length / config.point_spacing_m) + 1)
    direction = -1.0 if config.reverse else 1.0
    theta = direction * np.linspace(-config.arc_span_rad / 2, config.arc_span_rad / 2, n)
    radial = np.column_stack([np.zeros(n), -np.sin(theta), np.cos(theta)])
    tangent = direction * np.column_stack([np.zeros(n), -np.cos(theta), -np.sin(theta)])
    points = r * radial + np.array([config.axial_position_m, 0.0, 0.0])
    forces = _check_forces(config)
    segment = _segments_from_fractions(r * np.abs(theta - theta[0]), forces,
                                       config.segment_fractions)
    return ToolPath(
        name=config.name,
        points=points,
        approach=-radial,
        along=tangent,
        segment=segment,
        force_N=forces[segment],
        frame="O",
    )


def make_model_path(config: PathConfig) -> ToolPath:
    """The model path X'_j, a'_j, b'_j that ``config`` describes (model frame O)."""
    if config.tool_envelope not in TOOL_ENVELOPES:
        raise ScenarioError(
            f"path '{config.name}': tool_envelope '{config.tool_envelope}' is not one of "
            f"{', '.join(TOOL_ENVELOPES)}")
    if config.kind == "barrel_longitudinal":
        return barrel_longitudinal_path(config)
    if config.kind == "barrel_transverse":
        return barrel_transverse_path(config)
    if config.kind == "file":
        return load_path(config.file, name=config.name)
    raise ScenarioError(
        f"path '{config.name}': unknown kind '{config.kind}'; use one of {', '.join(PATH_KINDS)}"
    )
