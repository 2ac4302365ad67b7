"""Tool paths: on the object model, transferred onto the identified object (eq. 3),
projected onto the scanned surface, and smoothed into an arc-length-timed B-spline.

A path is a sequence of points X'_j on the model surface (model frame O) with
unit tool orientation vectors a'_j (approach, pointing INTO the surface) and
b'_j (along the motion), plus a force setpoint per segment. The pipeline is

1. ``make_model_path(config)`` — the seed's two barrel paths, or a user file
   (``load_path``);
2. ``transfer_path(model_path, X_WO)`` — seed eq. (3),
   X_j = H_D + M_r2·M_r1·(X'_j − H_K), a_j = M_r2·M_r1·a'_j, b_j = M_r2·M_r1·b'_j;
3. ``project_path(path_W, scan, config)`` — the points T_j on the scanned
   (real) surface, found along ±(projection direction), with a_j re-derived from
   the smoothed scan normal;
4. ``SmoothPath(path, config, speed_mps, start_stop_ramp_s)`` — cubic parametric
   B-spline through T_j, slerped orientations, arc-length tables, the timing
   law s(t) and the force profile F(s).

Every function is pure; ``trajectory.ToolTrajectorySource`` is the LeafSystem
that plays a sequence of ``SmoothPath`` objects.

Tool frame G from a path sample: z_G = a (approach, the tool axis, see
docs/conventions.md), x_G = b (along the motion), y_G = a × b.
"""

# ruff: noqa: RUF009 (param() and section() of uuv_drake.schema return dataclasses.field();
# pyproject's flake8-bugbear.extend-immutable-calls should name them, then this goes)


import csv
import dataclasses
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RigidTransform, RotationMatrix

from uuv_drake.errors import InputDataError, ScenarioError
from uuv_drake.schema import param

__all__ = [
    "Eq3Transforms",
    "ModelPath",
    "PathConfig",
    "SmoothPath",
    "SpeedProfile",
    "ToolPath",
    "barrel_longitudinal_path",
    "barrel_transverse_path",
    "eq3_transforms",
    "load_path",
    "make_model_path",
    "project_path",
    "save_path_csv",
    "smoothstep5",
    "transfer_path",
]

PATH_KINDS = ("barrel_longitudinal", "barrel_transverse", "file")
PROJECTION_DIRECTIONS = ("approach", "camera")
HOLE_FILLS = ("interpolate_offset", "model")
TOOL_ENVELOPES = ("none", "scan", "section")


@dataclasses.dataclass
class PathConfig:
    """One tool path of a scenario (``paths:`` list; plain types for ``yaml_load_typed``).

    The barrel paths are generated on the nominal barrel *model* (radius
    ``barrel_radius_m``, length ``barrel_length_m``, axis along x, origin at its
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
    barrel_radius_m: float = param(0.29, "m", gt=0)
    barrel_length_m: float = param(0.88, "m", gt=0)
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
    "camera": along ±o, the unit vector camera → object centre, as in the seed."""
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
    table_resolution_m: float = param(0.0005, "m", gt=0, warn_below=1e-5)
    """Spacing of the dense arc-length tables of the smoothed path [m]."""
    tool_envelope: str = param("none", choices=TOOL_ENVELOPES)
    """Where the tool's tip sphere (radius ``TrajectoryConfig.tool_tip_radius_m``) is
    commanded: "none", at T_j − r a_j (the offset of the projected point); "scan", each
    T_j lifted along −a_j until the sphere rests on the scanned surface instead of
    cutting into it (:func:`drop_tool_sphere`, a ball-end cutter's "drop cutter");
    "section", the same onto the curve through the points T_j themselves. The offset
    cuts in where the surface bends tighter than the sphere, where a_j (a normal
    averaged over ``normal_smoothing_radius_m``) leans off the local slope, and where
    the quadric fit (``surface_fit_radius_m``) rounds a convex edge off: on the default
    barrel's fouling edge the offset sphere sat 2.9 mm inside the scan."""
    orientation_spline: bool = param(True)
    """The approach a(s) as a cubic B-spline of the points' a_j over the position
    spline's parameter (normalised), as smooth as the positions: the tool's angular
    velocity is continuous. False: the slerp of the point frames, whose angular velocity
    is constant between points and jumps at each (every 5 mm, a jolt of the wrist: on
    the default run's transverse arc, 13.5 -> 5.8 deg/s within 30 ms, and the measured
    force 1.4 N off for a moment)."""
    orientation_smoothing_rms_rad: float = param(0.0, "rad", ge=0)
    """RMS angle allowed between the orientation spline's a and the points' a_j [rad]
    (make_splprep's s = N · rms²); 0 interpolates."""
    orientation_smoothing_max_error_rad: float = param(0.0, "rad", ge=0)
    """Largest angle allowed between the orientation spline's a and any a_j [rad]: the
    smoothing is halved until it holds (0 = no such bound)."""


@dataclasses.dataclass
class ToolPath:
    """A tool path as point samples, in the frame ``frame`` ("O" model, "W" world).

    points (N, 3) [m]; approach (N, 3) unit a_j, into the surface; along (N, 3)
    unit b_j ⟂ a_j, along the motion; segment (N,) int segment index;
    force_N (N,) force setpoint of the point's segment [N]; projected (N,) bool,
    False where the point is not on the scanned surface (model points, or scan holes).
    """

    name: str
    points: np.ndarray
    approach: np.ndarray
    along: np.ndarray
    segment: np.ndarray
    force_N: np.ndarray
    frame: str = "O"
    projected: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.points = np.asarray(self.points, dtype=float).reshape(-1, 3)
        n = len(self.points)
        self.approach = _unit(np.broadcast_to(np.asarray(self.approach, float), (n, 3)))
        along = np.broadcast_to(np.asarray(self.along, float), (n, 3))
        self.along = _orthonormalise(self.approach, along)
        self.segment = np.broadcast_to(np.asarray(self.segment, dtype=int), (n,)).copy()
        self.force_N = np.broadcast_to(np.asarray(self.force_N, dtype=float), (n,)).copy()
        if self.projected is None:
            self.projected = np.zeros(n, dtype=bool)
        self.projected = np.broadcast_to(np.asarray(self.projected, dtype=bool), (n,)).copy()
        if n < 2:
            raise InputDataError(f"path '{self.name}' has {n} point(s); a path needs at least 2")

    def __len__(self) -> int:
        return len(self.points)

    def R_frames(self) -> np.ndarray:
        """(N, 3, 3) tool orientations, columns [b, a × b, a] (x_G = b, z_G = a)."""
        return _frames(self.approach, self.along)

    def replace(self, **changes) -> "ToolPath":
        return dataclasses.replace(self, **changes)


ModelPath = ToolPath
"""A ``ToolPath`` in the model frame O (frame == "O"), the X'_j, a'_j, b'_j of eq. (3)."""


def _unit(v: np.ndarray) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    if np.any(norm < 1e-12):
        raise InputDataError("a tool orientation vector has zero length")
    return v / norm


def _orthonormalise(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """b made perpendicular to the unit vectors a (Gram–Schmidt), unit length."""
    b = b - np.sum(b * a, axis=-1, keepdims=True) * a
    return _unit(b)


def _frames(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.stack([b, np.cross(a, b), a], axis=-1)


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
    hoops (``PathConfig.line_length_m``); the seed's segments are 60 / 90 / 60 N.
    """
    length = min(config.line_length_m, config.barrel_length_m)
    n = max(2, round(length / config.point_spacing_m) + 1)
    x = np.linspace(-length / 2, length / 2, n)
    points = np.column_stack([x, np.zeros(n), np.full(n, config.barrel_radius_m)])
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
    b' = dX'/dθ / r. The seed's segments are 60 / 90 N.
    """
    r = config.barrel_radius_m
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


_CSV_COLUMNS = ("x", "y", "z", "ax", "ay", "az", "bx", "by", "bz", "force_N")
_MAX_PLAUSIBLE_COORDINATE_M = 50.0


def _segments_from_forces(force_N: np.ndarray) -> np.ndarray:
    """Consecutive points with equal force form one segment."""
    return np.concatenate([[0], np.cumsum(np.diff(force_N) != 0)])


def load_path(file: str | Path, name: str | None = None) -> ToolPath:
    """A user path from CSV or YAML, in the model frame O [m, N].

    CSV: header with columns x,y,z,ax,ay,az,bx,by,bz,force_N and optionally
    segment (else consecutive equal forces form one segment).
    YAML: a mapping with ``points`` (N×3), ``approach`` and ``along`` (N×3 or
    one 3-vector for all points), ``force_N`` (N or one value) and optionally
    ``segment`` (N) and ``name``.
    """
    path = Path(file)
    if not path.is_file():
        raise InputDataError(f"path file not found: {file}")
    label = name or path.stem
    if path.suffix.lower() in (".yaml", ".yml"):
        import yaml

        data = yaml.safe_load(path.read_text()) or {}
        missing = [k for k in ("points", "approach", "along", "force_N") if k not in data]
        if missing:
            raise InputDataError(f"path file {file} lacks key(s) {', '.join(missing)}")
        points = np.asarray(data["points"], dtype=float)
        force = np.broadcast_to(np.asarray(data["force_N"], float), (len(points),))
        segment = data.get("segment")
        tool_path = ToolPath(
            name=name or data.get("name", label),
            points=points,
            approach=data["approach"],
            along=data["along"],
            segment=_segments_from_forces(force) if segment is None else segment,
            force_N=force,
        )
    elif path.suffix.lower() == ".csv":
        with path.open(newline="") as f:
            rows = list(csv.DictReader(f))
        if not rows:
            raise InputDataError(f"path file {file} has no rows")
        missing = [c for c in _CSV_COLUMNS if c not in rows[0]]
        if missing:
            raise InputDataError(
                f"path file {file} lacks column(s) {', '.join(missing)}; "
                f"the header must name {','.join(_CSV_COLUMNS)}"
            )
        table = np.array([[float(r[c]) for c in _CSV_COLUMNS] for r in rows])
        force = table[:, 9]
        if "segment" in rows[0]:
            segment = np.array([int(float(r["segment"])) for r in rows])
        else:
            segment = _segments_from_forces(force)
        tool_path = ToolPath(label, table[:, :3], table[:, 3:6], table[:, 6:9], segment, force)
    else:
        raise InputDataError(f"path file {file}: unknown format; use .csv or .yaml")
    if np.abs(tool_path.points).max() > _MAX_PLAUSIBLE_COORDINATE_M:
        raise InputDataError(
            f"path file {file}: coordinates up to {np.abs(tool_path.points).max():.0f}; "
            "are they in millimetres? give metres"
        )
    return tool_path


def save_path_csv(file: str | Path, path: ToolPath, s_m: np.ndarray | None = None) -> None:
    """Write ``path`` as CSV, columns s_m,x,y,z,ax,ay,az,bx,by,bz,force_N,projected.

    s_m defaults to the cumulative chord length along the points [m].
    """
    if s_m is None:
        s_m = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path.points, axis=0), axis=1))])
    with Path(file).open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["s_m", *_CSV_COLUMNS, "projected"])
        for j in range(len(path)):
            writer.writerow(
                [f"{s_m[j]:.6f}"]
                + [f"{v:.6f}" for v in (*path.points[j], *path.approach[j], *path.along[j])]
                + [f"{path.force_N[j]:.3f}", int(path.projected[j])]
            )


# --- Transfer, eq. (3) --------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Eq3Transforms:
    """The four rigid transforms of eq. (3), X_WO = X_HD · X_Mr2 · X_Mr1 · X_HK.

    X_HK: translation by −H_K (model points relative to the model cloud's centroid);
    X_Mr1, X_Mr2: the rotations M_r1 and M_r2; X_HD: translation by H_D, the
    centroid of the aligned model cloud in W.
    """

    X_HK: RigidTransform
    X_Mr1: RigidTransform
    X_Mr2: RigidTransform
    X_HD: RigidTransform

    def composed(self) -> RigidTransform:
        return self.X_HD @ self.X_Mr2 @ self.X_Mr1 @ self.X_HK


def eq3_transforms(
    X_WO: RigidTransform,
    H_K_O: np.ndarray | None = None,
    M_r1: RotationMatrix | np.ndarray | None = None,
) -> Eq3Transforms:
    """Split the identified pose X_WO into the transforms of eq. (3).

    H_K_O: centroid of the model cloud K_q in O [m] (default the origin; it cancels
    out of X_j, so any choice gives the same path). M_r1: the first rotation
    (e.g. of the first ICP pass; default identity), then M_r2 = R_WO · M_r1ᵀ so
    that M_r2·M_r1 = R_WO, and H_D = X_WO · H_K.
    """
    H_K = np.zeros(3) if H_K_O is None else np.asarray(H_K_O, dtype=float)
    R1 = RotationMatrix() if M_r1 is None else RotationMatrix(np.asarray(
        M_r1.matrix() if isinstance(M_r1, RotationMatrix) else M_r1, dtype=float))
    R2 = X_WO.rotation() @ R1.inverse()
    return Eq3Transforms(
        X_HK=RigidTransform(-H_K),
        X_Mr1=RigidTransform(R1),
        X_Mr2=RigidTransform(R2),
        X_HD=RigidTransform(X_WO @ H_K),
    )


def transfer_path(
    model_path: ToolPath,
    X_WO: RigidTransform,
    H_K_O: np.ndarray | None = None,
    M_r1: RotationMatrix | np.ndarray | None = None,
) -> ToolPath:
    """Eq. (3): the model path moved onto the identified object, in W.

    X_j = H_D + M_r2·M_r1·(X'_j − H_K), a_j = M_r2·M_r1·a'_j, b_j = M_r2·M_r1·b'_j,
    computed as the composition X_HD · X_Mr2 · X_Mr1 · X_HK (``eq3_transforms``),
    which equals X_WO for every split. ``projected`` is all False.
    """
    X = eq3_transforms(X_WO, H_K_O, M_r1).composed()
    R = X.rotation().matrix()
    return model_path.replace(
        points=model_path.points @ R.T + X.translation(),
        approach=model_path.approach @ R.T,
        along=model_path.along @ R.T,
        frame="W",
        projected=np.zeros(len(model_path), dtype=bool),
    )


# --- Projection onto the scanned surface -------------------------------------------------


def project_path(
    path_W: ToolPath,
    scan,
    config: PathConfig,
    o_W: np.ndarray | None = None,
) -> ToolPath:
    """The points T_j on the scanned surface nearest to X_j along ±d, d = a_j or o.

    Like eq. (2), rays are cast from X_j in both directions, +d and −d, since a
    point may lie inside or outside the real surface (dents, fouling, silt); the
    nearer hit within ``projection_bound_m`` wins. a_j becomes the scan's surface
    normal at T_j (area-weighted over ``normal_smoothing_radius_m``, pointing into
    the surface, signed to agree with the transferred a_j) and b_j is
    re-orthogonalised to it. Where neither ray hits within the bound (a hole in the
    scan) the point falls back per ``hole_fill`` and is flagged ``projected`` False.

    scan: a ``TriangleSurface`` in W. o_W: unit vector camera → object centre in W,
    required when ``projection_direction`` is "camera".
    """
    if config.projection_direction not in PROJECTION_DIRECTIONS:
        raise ScenarioError(
            f"path '{config.name}': projection_direction '{config.projection_direction}' "
            f"is not one of {', '.join(PROJECTION_DIRECTIONS)}"
        )
    if config.hole_fill not in HOLE_FILLS:
        raise ScenarioError(
            f"path '{config.name}': hole_fill '{config.hole_fill}' is not one of "
            f"{', '.join(HOLE_FILLS)}"
        )
    X = path_W.points
    n = len(X)
    if config.projection_direction == "camera":
        if o_W is None:
            raise ScenarioError("projection_direction 'camera' needs o_W, the camera→object unit vector")
        d = np.broadcast_to(_unit(np.asarray(o_W, float)), (n, 3))
    else:
        d = path_W.approach
    t_plus, _ = scan.cast(X, d)
    t_minus, _ = scan.cast(X, -d)
    offset = np.where(t_plus <= t_minus, t_plus, -t_minus)
    hit = np.isfinite(offset) & (np.abs(offset) <= config.projection_bound_m)

    if np.any(hit) and config.hole_fill == "interpolate_offset":
        idx = np.flatnonzero(hit)
        fill = np.interp(np.arange(n), idx, offset[idx])
    else:
        fill = np.zeros(n)
    offset = np.where(hit, offset, fill)
    T = X + offset[:, None] * d

    approach = path_W.approach.copy()
    if np.any(hit):
        normals = _smoothed_inward_normals(scan, T[hit], path_W.approach[hit],
                                           config.normal_smoothing_radius_m)
        approach[hit] = normals
        if config.surface_fit_radius_m > 0.0:
            T[hit] = _onto_fitted_surface(scan, T[hit], normals, d[hit],
                                          config.surface_fit_radius_m)
    along = _orthonormalise(approach, path_W.along)
    return path_W.replace(points=T, approach=approach, along=along, projected=hit)


def drop_tool_sphere(path: ToolPath, radius_m: float, resolution_m: float = 2.5e-4,
                     surface=None) -> ToolPath:
    """``path`` with each point lifted along −a_j so that a sphere of ``radius_m`` centred
    on T_j − radius_m a_j rests on the surface instead of cutting into it.

    The sphere is dropped along its axis a_j from outside, as a ball-end cutter is onto
    a surface ("drop cutter"), and stops at the first touch: its centre goes to
    T_j − t* a_j with t* = max over surface points q within reach of
    −a_j·w + sqrt(r² − |w⊥|²), w = q − T_j (t* = r where only T_j itself is touched;
    points are only ever lifted). ``surface``: a ``TriangleSurface`` in the path's frame
    (its vertices and triangle centroids are the points q; a scan's vertex spacing of
    ~4 mm leaves the sphere at most ~0.1 mm low between them); None: the curve through
    the path's own points (a cubic interpolating spline sampled every ``resolution_m``),
    which ignores the surface beside the path."""
    from scipy.spatial import cKDTree

    P, A = path.points, path.approach
    if len(P) < 4 or radius_m <= 0.0:
        return path
    if surface is None:
        from scipy.interpolate import make_interp_spline

        chord = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))])
        keep = np.concatenate([[True], np.diff(chord) > 1e-9])
        spline = make_interp_spline(chord[keep], P[keep], k=3)
        section = spline(np.linspace(0.0, chord[-1],
                                     max(8, math.ceil(chord[-1] / resolution_m) + 1)))
    else:
        V, F = surface.vertices, surface.triangles
        section = np.vstack([V, V[F].mean(axis=1)])
    tree = cKDTree(section)
    lift = np.zeros(len(P))
    for j, (p, a) in enumerate(zip(P, A)):
        w = section[tree.query_ball_point(p - radius_m * a, 1.05 * radius_m)] - p
        along = w @ a
        lateral_sq = np.einsum("ij,ij->i", w, w) - along * along
        inside = lateral_sq < radius_m * radius_m
        # Sphere centre p − t a touches q at t = −a·w + sqrt(r² − |w⊥|²): the outermost.
        t = np.max(-along[inside] + np.sqrt(radius_m * radius_m - lateral_sq[inside]),
                   initial=radius_m)
        lift[j] = t - radius_m
    return path.replace(points=P - lift[:, None] * A)


def _smoothed_inward_normals(
    scan, points: np.ndarray, a_reference: np.ndarray, radius_m: float
) -> np.ndarray:
    """Area-weighted mean of scan triangle normals within radius_m, signed along a_reference."""
    from scipy.spatial import cKDTree

    V = scan.vertices
    F = scan.triangles
    e1 = V[F[:, 1]] - V[F[:, 0]]
    e2 = V[F[:, 2]] - V[F[:, 0]]
    area_normals = 0.5 * np.cross(e1, e2)  # |·| = triangle area
    centroids = V[F].mean(axis=1)
    tree = cKDTree(centroids)
    out = np.empty_like(points)
    for k, (p, a_ref) in enumerate(zip(points, a_reference)):
        near = tree.query_ball_point(p, radius_m)
        if not near:
            near = [tree.query(p)[1]]
        n_k = area_normals[near]
        # Scan triangle winding is arbitrary: sign every normal into the surface first.
        n_k = n_k * np.where(n_k @ a_ref < 0.0, -1.0, 1.0)[:, None]
        mean = n_k.sum(axis=0)
        norm = np.linalg.norm(mean)
        out[k] = mean / norm if norm > 1e-12 else a_ref
    return out


MIN_FIT_VERTICES = 12
"""Fewer scan vertices than this within ``surface_fit_radius_m``: the raw hit is kept."""


def _onto_fitted_surface(scan, points: np.ndarray, normals: np.ndarray,
                         directions: np.ndarray, radius_m: float) -> np.ndarray:
    """Each point moved along ±its direction onto h(u, v) = c·[1, u, v, u², uv, v²], the
    quadric least-squares fitted to the scan vertices within radius_m, with (u, v, h)
    the point's tangent-plane coordinates and height along its normal."""
    from scipy.spatial import cKDTree

    tree = cKDTree(scan.vertices)
    out = points.copy()
    for k, (p, n, d) in enumerate(zip(points, normals, directions)):
        near = tree.query_ball_point(p, radius_m)
        d_n = float(d @ n)
        if len(near) < MIN_FIT_VERTICES or abs(d_n) < 0.5:
            continue
        e1 = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(n, e1)
        r = scan.vertices[near] - p
        u, v = r @ e1, r @ e2
        basis = np.stack([np.ones_like(u), u, v, u * u, u * v, v * v], axis=1)
        c, *_ = np.linalg.lstsq(basis, r @ n, rcond=None)
        # p + t d on the quadric: (t d)·n = h(t d·e1, t d·e2), by fixed point (d ≈ ±n).
        t = c[0] / d_n
        for _ in range(3):
            uu, vv = t * float(d @ e1), t * float(d @ e2)
            t = float(c @ [1.0, uu, vv, uu * uu, uu * vv, vv * vv]) / d_n
        out[k] = p + t * d
    return out


# --- Smoothing and timing ------------------------------------------------------------------


def smoothstep5(x: np.ndarray | float) -> np.ndarray:
    """Quintic smoothstep 10x³ − 15x⁴ + 6x⁵ on [0, 1] (clamped); zero 1st and 2nd
    derivatives at both ends."""
    x = np.clip(x, 0.0, 1.0)
    return x**3 * (10.0 + x * (-15.0 + 6.0 * x))


def _smoothstep5_integral(x: np.ndarray) -> np.ndarray:
    """∫₀ˣ smoothstep5 for x ∈ [0, 1] (= 1/2 at x = 1)."""
    return x**4 * (2.5 + x * (-3.0 + x))


@dataclasses.dataclass(frozen=True)
class SpeedProfile:
    """Timing law s(t) over a length at a set speed with smooth start and stop.

    The speed rises from 0 to ``speed_mps`` as the quintic smoothstep over
    ``ramp_s``, holds, and falls likewise, so acceleration is continuous and zero
    at both ends. A length too short for two full ramps shortens both ramps.
    Total time = length / speed + ramp.
    """

    length_m: float
    speed_mps: float
    ramp_s: float

    def __post_init__(self) -> None:
        if self.speed_mps <= 0:
            raise ScenarioError(f"speed must be positive, got {self.speed_mps} m/s")
        ramp = min(max(self.ramp_s, 0.0), self.length_m / self.speed_mps)
        object.__setattr__(self, "ramp_s", ramp)

    @property
    def duration_s(self) -> float:
        return self.length_m / self.speed_mps + self.ramp_s

    def s_of_t(self, t: np.ndarray | float) -> np.ndarray:
        """Path length covered at time t after the start [m] (clamped to [0, length])."""
        t = np.clip(np.asarray(t, dtype=float), 0.0, self.duration_s)
        v, T, D = self.speed_mps, self.ramp_s, self.duration_s
        if T <= 0:
            return v * t
        ramp_len = 0.5 * v * T
        up = v * T * _smoothstep5_integral(np.clip(t / T, 0.0, 1.0))
        cruise = ramp_len + v * (t - T)
        down = self.length_m - v * T * _smoothstep5_integral(np.clip((D - t) / T, 0.0, 1.0))
        return np.where(t < T, up, np.where(t > D - T, down, cruise))

    def at(self, t: float) -> tuple[float, float]:
        """(s, ṡ) at one time t, scalar arithmetic only (the per-step path of a LeafSystem)."""
        v, T, D = self.speed_mps, self.ramp_s, self.duration_s
        t = min(max(t, 0.0), D)
        if T <= 0:
            return v * t, (v if t < D else 0.0)
        if t < T:
            x = t / T
            return v * T * x**4 * (2.5 + x * (-3.0 + x)), v * x**3 * (10.0 + x * (-15.0 + 6.0 * x))
        if t > D - T:
            x = (D - t) / T
            return (self.length_m - v * T * x**4 * (2.5 + x * (-3.0 + x)),
                    v * x**3 * (10.0 + x * (-15.0 + 6.0 * x)))
        return 0.5 * v * T + v * (t - T), v

    def sdot_of_t(self, t: np.ndarray | float) -> np.ndarray:
        """Speed along the path at time t [m/s]."""
        t = np.asarray(t, dtype=float)
        v, T, D = self.speed_mps, self.ramp_s, self.duration_s
        inside = (t >= 0) & (t <= D)
        if T <= 0:
            return np.where(inside, v, 0.0)
        return np.where(inside, v * np.minimum(smoothstep5(t / T), smoothstep5((D - t) / T)), 0.0)


_MAX_SMOOTHING_HALVINGS = 12


def _approach_spline(a_points: np.ndarray, u_points: np.ndarray, config: PathConfig):
    """u ↦ unit a(u): a cubic B-spline of the unit vectors a_points (N, 3) over the
    parameters u_points, smoothed within ``config``'s orientation RMS / max angle."""
    from scipy.interpolate import make_splprep

    def angles(spline) -> np.ndarray:
        fitted = _unit(spline(u_points).T)
        return np.arccos(np.clip(np.einsum("ij,ij->i", fitted, a_points), -1.0, 1.0))

    smoothing = len(a_points) * config.orientation_smoothing_rms_rad**2
    spline = None
    for _ in range(_MAX_SMOOTHING_HALVINGS if smoothing > 0 else 0):
        spline, _ = make_splprep(a_points.T, u=u_points, k=3, s=smoothing)
        bound = config.orientation_smoothing_max_error_rad
        if bound <= 0 or angles(spline).max() <= bound:
            break
        smoothing *= 0.5
        spline = None
    if spline is None:
        spline, _ = make_splprep(a_points.T, u=u_points, k=3, s=0.0)
    return lambda u: _unit(spline(u).T)


class SmoothPath:
    """A path T_j smoothed by a cubic parametric B-spline and parameterised by arc length.

    Positions come from SciPy ``make_splprep`` (k = 3, s = N · smoothing_rms²,
    reduced until no T_j is farther than ``smoothing_max_error_m``) through T_j; the approach a(s) is the slerp of the per-point tool frames at
    the points' spline parameters, and b(s) is the spline's unit tangent made
    perpendicular to a(s), so the tool's x axis follows the motion it actually
    makes. Arc length is tabulated densely (``table_resolution_m``) and inverted
    by interpolation. ``SpeedProfile`` gives s(t) at ``speed_mps``; the force
    setpoint F(s) blends between segments over ``force_ramp_s`` of motion.
    Everything a LeafSystem needs per step is a table lookup (``np.interp``).
    """

    def __init__(
        self,
        path: ToolPath,
        config: PathConfig,
        speed_mps: float,
        start_stop_ramp_s: float,
    ) -> None:
        from scipy.interpolate import make_splprep
        from scipy.spatial.transform import Rotation, Slerp

        self.name = path.name
        self.frame = path.frame
        self.source = path
        P = path.points
        keep = np.concatenate([[True], np.linalg.norm(np.diff(P, axis=0), axis=1) > 1e-9])
        P = P[keep]
        R_points = path.R_frames()[keep]
        if len(P) < 4:
            raise InputDataError(f"path '{path.name}' has {len(P)} distinct points; need 4")
        smoothing = len(P) * config.smoothing_rms_m**2
        for _ in range(_MAX_SMOOTHING_HALVINGS):
            self._spline, u_points = make_splprep(P.T, k=3, s=smoothing)
            residual = np.linalg.norm(self._spline(u_points).T - P, axis=1).max()
            if config.smoothing_max_error_m <= 0 or residual <= config.smoothing_max_error_m:
                break
            smoothing *= 0.5
        else:
            self._spline, u_points = make_splprep(P.T, k=3, s=0.0)

        # Arc length s(u) by trapezoidal integration of |dp/du| on a dense grid.
        chord = float(np.sum(np.linalg.norm(np.diff(P, axis=0), axis=1)))
        n_dense = max(64, math.ceil(4.0 * chord / config.table_resolution_m))
        u_dense = np.linspace(u_points[0], u_points[-1], n_dense)
        speed_u = np.linalg.norm(self._spline.derivative(1)(u_dense).T, axis=1)
        s_dense = np.concatenate(
            [[0.0], np.cumsum(0.5 * (speed_u[1:] + speed_u[:-1]) * np.diff(u_dense))]
        )
        self.length_m = float(s_dense[-1])
        n_tab = max(8, math.ceil(self.length_m / config.table_resolution_m) + 1)
        self._s_tab = np.linspace(0.0, self.length_m, n_tab)
        self._u_tab = np.interp(self._s_tab, s_dense, u_dense)
        self._u_range = (float(u_points[0]), float(u_points[-1]))
        self._s_dense, self._u_dense = s_dense, u_dense
        self.s_points = np.interp(u_points, u_dense, s_dense)

        # Orientation: a spline (or the slerp) of the point frames' a, then x_G re-aligned
        # with the tangent.
        if config.orientation_spline:
            a_tab = _approach_spline(R_points[:, :, 2], u_points, config)(self._u_tab)
        else:
            slerp = Slerp(u_points, Rotation.from_matrix(R_points))
            a_tab = slerp(self._u_tab).as_matrix()[:, :, 2]
        tangent_tab = self.tangent(self._s_tab)
        b_tab = _orthonormalise(a_tab, tangent_tab)
        R_tab = _frames(a_tab, b_tab)
        quat = Rotation.from_matrix(R_tab).as_quat()  # x, y, z, w
        flips = np.concatenate([[1.0], np.sign(np.sum(quat[1:] * quat[:-1], axis=1))])
        self._quat_tab = quat * np.cumprod(np.where(flips == 0, 1.0, flips))[:, None]
        # Angular velocity per unit arc length, ω_s = dθ/ds in W [rad/m].
        dR = Rotation.from_matrix(R_tab[1:]) * Rotation.from_matrix(R_tab[:-1]).inv()
        w = dR.as_rotvec() / np.diff(self._s_tab)[:, None]
        self._omega_s_tab = np.vstack([w, w[-1:]])

        # Force profile.
        self._projected_points = path.projected[keep].astype(float)
        seg = path.segment[keep]
        forces = path.force_N[keep]
        change = np.flatnonzero(seg[1:] != seg[:-1])
        self._force_levels = np.concatenate([[forces[0]], forces[change + 1]])
        self._force_edges_m = 0.5 * (self.s_points[change] + self.s_points[change + 1])
        self.force_ramp_m = config.force_ramp_s * speed_mps
        self.timing = SpeedProfile(self.length_m, speed_mps, start_stop_ramp_s)

        # One uniform table for the per-step lookups of ``lookup``:
        # [p (3), tangent (3), quaternion xyzw (4), ω_s (3), force (1)].
        self._ds_tab = self._s_tab[1] - self._s_tab[0]
        self._table = np.hstack([
            self.position(self._s_tab), tangent_tab, self._quat_tab, self._omega_s_tab,
            self.force_setpoint(self._s_tab)[:, None],
        ])

    # -- geometry, all vectorised over s [m] --

    def _u(self, s) -> np.ndarray:
        return np.interp(np.clip(s, 0.0, self.length_m), self._s_dense, self._u_dense)

    def position(self, s) -> np.ndarray:
        """Point of the B-spline at arc length s [m]; shape (..., 3)."""
        return self._spline(self._u(s)).T if np.ndim(s) else self._spline(self._u(s))

    def tangent(self, s) -> np.ndarray:
        """Unit tangent dp/ds at s."""
        d = self._spline.derivative(1)(self._u(s))
        d = d.T if np.ndim(s) else d
        return _unit(d)

    def curvature(self, s) -> np.ndarray:
        """Curvature κ = |p' × p''| / |p'|³ of the spline at s [1/m]."""
        u = self._u(s)
        d1 = np.atleast_2d(self._spline.derivative(1)(u).T.reshape(-1, 3))
        d2 = np.atleast_2d(self._spline.derivative(2)(u).T.reshape(-1, 3))
        k = np.linalg.norm(np.cross(d1, d2), axis=1) / np.linalg.norm(d1, axis=1) ** 3
        return k if np.ndim(s) else float(k[0])

    def quaternion_xyzw(self, s) -> np.ndarray:
        """Tool orientation at s as a unit quaternion (x, y, z, w), from the dense table."""
        s = np.clip(s, 0.0, self.length_m)
        q = np.stack([np.interp(s, self._s_tab, self._quat_tab[:, i]) for i in range(4)], -1)
        return q / np.linalg.norm(q, axis=-1, keepdims=True)

    def rotation(self, s: float) -> RotationMatrix:
        """R_WG at s (columns b, a × b, a)."""
        x, y, z, w = self.quaternion_xyzw(float(s))
        return RotationMatrix(Quaternion(w, x, y, z))

    def approach(self, s) -> np.ndarray:
        """Unit approach vector a(s), into the surface (z axis of the tool frame)."""
        x, y, z, w = np.moveaxis(self.quaternion_xyzw(s), -1, 0)
        return np.stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)], -1)

    def omega_per_m(self, s) -> np.ndarray:
        """Angular velocity of the tool frame per unit path speed, dθ/ds in W [rad/m]."""
        s = np.clip(s, 0.0, self.length_m)
        return np.stack([np.interp(s, self._s_tab, self._omega_s_tab[:, i]) for i in range(3)], -1)

    def pose(self, s: float) -> RigidTransform:
        """X_WG (or X_OG for a model-frame path) of the tool at the contact point T(s)."""
        return RigidTransform(self.rotation(s), self.position(float(s)))

    def force_setpoint(self, s) -> np.ndarray:
        """Force setpoint at s [N]: segment levels blended over ``force_ramp_m``
        centred on each boundary (cosine blend)."""
        s = np.asarray(s, dtype=float)
        F = np.full(s.shape, self._force_levels[0])
        half = 0.5 * self.force_ramp_m
        for edge, before, after in zip(
            self._force_edges_m, self._force_levels[:-1], self._force_levels[1:]
        ):
            if half > 0:
                x = np.clip((s - (edge - half)) / (2 * half), 0.0, 1.0)
                blend = 0.5 - 0.5 * np.cos(np.pi * x)
            else:
                blend = (s >= edge).astype(float)
            F = F + (after - before) * blend
        return F if F.ndim else float(F)

    def lookup(self, s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
        """Fast per-step sample at s from the dense tables (linear interpolation):
        (p (3,), R (3, 3) columns [b, a × b, a], unit tangent (3,), ω per unit s (3,),
        force setpoint [N])."""
        x = min(max(s, 0.0), self.length_m) / self._ds_tab
        i = min(int(x), len(self._table) - 2)
        f = x - i
        row = (1.0 - f) * self._table[i] + f * self._table[i + 1]
        qx, qy, qz, qw = row[6:10] / math.sqrt(row[6:10] @ row[6:10])
        R = np.array([
            [1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qz * qw), 2 * (qx * qz + qy * qw)],
            [2 * (qx * qy + qz * qw), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qx * qw)],
            [2 * (qx * qz - qy * qw), 2 * (qy * qz + qx * qw), 1 - 2 * (qx * qx + qy * qy)],
        ])
        t = row[3:6] / math.sqrt(row[3:6] @ row[3:6])
        return row[0:3], R, t, row[10:13], float(row[13])

    @property
    def segment_edges_m(self) -> np.ndarray:
        """Arc lengths of the segment boundaries [m]."""
        return self._force_edges_m.copy()

    @property
    def duration_s(self) -> float:
        return self.timing.duration_s

    def s_of_t(self, t) -> np.ndarray:
        """Arc length reached t seconds after the motion starts [m] (``SpeedProfile``)."""
        return self.timing.s_of_t(t)

    def sample(self, n_or_spacing: float = 0.01) -> tuple[np.ndarray, ToolPath]:
        """Samples every ``n_or_spacing`` metres as (s, ToolPath) in this path's frame."""
        n = max(2, math.ceil(self.length_m / n_or_spacing) + 1)
        s = np.linspace(0.0, self.length_m, n)
        q = self.quaternion_xyzw(s)
        from scipy.spatial.transform import Rotation

        R = Rotation.from_quat(q).as_matrix()
        seg = np.searchsorted(self._force_edges_m, s, side="right")
        # A sample counts as projected only if both neighbouring points T_j were.
        projected = np.interp(s, self.s_points, self._projected_points) > 1.0 - 1e-9
        return s, ToolPath(self.name, self.position(s), R[:, :, 2], R[:, :, 0], seg,
                           self.force_setpoint(s), self.frame, projected)
