"""Projection onto the scanned surface: the transferred points X_j moved onto the scan
(T_j, with a_j from the scan's smoothed normal), and the tool's tip sphere dropped onto
the surface (a ball-end cutter's "drop cutter")."""

import math

import numpy as np

from uuv_drake.errors import ScenarioError
from uuv_drake.planning.path_kinds import HOLE_FILLS, PROJECTION_DIRECTIONS, PathConfig
from uuv_drake.planning.tool_path import ToolPath, orthonormalise, unit_vectors

__all__ = ["MIN_FIT_VERTICES", "drop_tool_sphere", "project_path"]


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
        d = np.broadcast_to(unit_vectors(np.asarray(o_W, float)), (n, 3))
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
    along = orthonormalise(approach, path_W.along)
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
