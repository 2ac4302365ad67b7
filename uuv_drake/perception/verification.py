"""Verification of an identified pose by projecting a check path onto two surfaces (the
paper's eq. (2)).

The scan and the aligned model D_q are triangulated; points c_i of a check path lie in the
plane through the camera S perpendicular to o = (H_D − S)/|H_D − S| (H_D the centroid of
D_q); rays from c_i along o meet the scanned surface at C_i and the model at C'_i,

    C_i = c_i + [((c_i − V0) × (V1 − V0)) · (V2 − V0)] / [(o × (V2 − V0)) · (V1 − V0)] · o,  (2)

and Q = sqrt(Σ E_i² / n), E_i = |C_i − C'_i|, is compared with a threshold.

Going past the paper: (a) a ray whose scan point lies well *in front of* the model is an
occlusion (something between camera and object) and is left out, while a scan point *behind*
the model surface means the camera saw through where the model says there is matter — the
strongest evidence against the pose — and counts in full; (b) the threshold is a rule, not
a number picked by experiment (see ``acceptance_threshold``); (c) too few rays hitting both
surfaces is "not verified", never a pass.
"""

# ruff: noqa: RUF009 (param() and section() of uuv_drake.schema return dataclasses.field();
# pyproject's flake8-bugbear.extend-immutable-calls should name them, then this goes)


import dataclasses
import functools

import numpy as np

from uuv_drake.geometry import TriangleSurface
from uuv_drake.perception.clouds import column_bounds
from uuv_drake.schema import param


@dataclasses.dataclass
class VerificationParams:
    """Check path, acceptance rule and scan triangulation (``IdentifierParams.verification``,
    ``IdentificationParams.verification``; not a scenario's: Python parameters)."""

    ring_radius_fractions: list[float] = param([0.1 * k for k in range(1, 15)], "", gt=0,
                                               min_length=1)
    """Check path: concentric circles, radii as fractions of the model's silhouette radius;
    the outer ones probe around the silhouette for scanned matter the model does not explain."""
    foreground_margin_factor: float = param(3.0, "", ge=0)
    """A ray that misses the model but meets the scan within the model's depth range ± this
    many thresholds is unexplained foreground (a box's corner around a barrel's end cap)."""
    points_per_ring: int = param(64, "", ge=1)
    # Threshold rule: k_sigma σ_z(range) + k_pixel · range / f (f, b, σ_d: StereoDepthModel).
    k_sigma: float = param(1.5, "", ge=0)
    """Multiple of the stereo depth noise σ_z in the threshold."""
    k_pixel: float = param(1.0, "", ge=0)
    """Multiple of the pixel footprint z/f (triangulation / sampling error) in the threshold."""
    occlusion_factor: float = param(3.0, "", ge=0)
    """A scan point this many thresholds in front of the model is an occluder, not evidence."""
    occlusion_gap_fraction: float = param(0.1, "", ge=0)
    """… and at least this fraction of the model's diameter in front: a nearer surface is not
    an occluder but a wrong shape (a box face in front of a barrel's curve)."""
    min_hit_fraction: float = param(0.25, "", ge=0, le=1)
    """Of the rays that hit the model, at least this fraction must hit both surfaces."""
    min_hits: int = param(12, "", ge=0)
    min_support_fraction: float = param(0.6, "", ge=0, le=1)
    """Of the rays that hit the model, at least this fraction must agree with the scan within
    the threshold: an occluder may hide up to ~half the object, a wrong shape or pose leaves
    few rays in agreement even where it lies in front of the model."""
    # Grid triangulation.
    max_edge_pixels: float = param(8.0, "", gt=0)
    """A grid triangle is kept when its edges are shorter than this many pixel footprints
    (depth discontinuities — object edges, flying pixels — are longer)."""
    # Re-gridding of unorganised clouds (a model given as a cloud, a scan without its grid).
    regrid_points_per_pixel: float = param(5.0, "", gt=0)
    """Pixel of the re-gridded image: it holds this many of the cloud's points on average …"""
    regrid_fill_passes: int = param(2, "", ge=0)
    """… and the passes that fill the pixels its irregular spacing left empty."""
    zbuffer_depth_pixels: float = param(3.0, "", ge=0)
    """A point counts for its pixel when within this many pixel footprints behind the
    pixel's nearest point; the rest is hidden behind it."""


@dataclasses.dataclass(frozen=True)
class StereoDepthModel:
    """The stereo camera's depth error that the acceptance threshold scales with.

    Defaults: the ZED 2 at HD720, as ``StereoCameraConfig``; any object with these three
    attributes serves (a scenario passes its ``camera``, a StereoCameraConfig).
    """

    focal_length_px: float = 700.0
    """Focal length of the rectified image [px]."""
    baseline_m: float = 0.12
    """Stereo baseline [m]."""
    sigma_disparity_px: float = 0.2
    """Std of the disparity error after matching [px]."""


@dataclasses.dataclass
class VerificationResult:
    """Outcome of eq. (2): Q, the acceptance and the two projected paths."""

    Q_m: float
    accepted: bool
    threshold_m: float
    C: np.ndarray
    """(K, 3) path points projected on the scanned surface (rays that count)."""
    C_prime: np.ndarray
    """(K, 3) the same rays on the aligned model surface."""
    hit_fraction: float
    """Counted rays over rays that hit the model."""
    support_fraction: float
    """Rays with |E_i| ≤ threshold over the counted rays plus unexplained foreground."""
    n_occluded: int
    reason: str


class PosedSurface:
    """A surface under a rigid transform X, cast in its own frame.

    What ``TriangleSurface.transformed(X, frame)`` gives, for ``verify``, without a new
    ray-casting scene per pose: the rays are moved into the surface's frame instead, so a
    model mesh's scene is built once (on its first cast) and reused for every pose.
    """

    def __init__(self, surface: TriangleSurface, X: np.ndarray, frame: str):
        self.surface = surface
        self.X = X.GetAsMatrix4() if hasattr(X, "GetAsMatrix4") else np.asarray(X, float)
        self.frame = frame

    @functools.cached_property
    def vertices(self) -> np.ndarray:
        return self.surface.vertices @ self.X[:3, :3].T + self.X[:3, 3]

    @property
    def triangles(self) -> np.ndarray:
        return self.surface.triangles

    def cast(self, origins: np.ndarray, directions: np.ndarray):
        """As ``TriangleSurface.cast``, in this frame (a rigid motion keeps t)."""
        R, p = self.X[:3, :3], self.X[:3, 3]
        t, normals = self.surface.cast((np.asarray(origins) - p) @ R, np.asarray(directions) @ R)
        return t, normals @ R.T

    def as_surface(self) -> TriangleSurface:
        return TriangleSurface(self.vertices, self.triangles, self.frame)


def ray_triangle_intersect(origin, direction, v0, v1, v2, *, eps: float = 1e-12) -> float:
    """Distance t ≥ 0 along ``direction`` to triangle (v0, v1, v2), or inf (Möller–Trumbore).

    This is eq. (2): t = ((c − V0) × (V1 − V0)) · (V2 − V0) / ((o × (V2 − V0)) · (V1 − V0)),
    with the barycentric tests that keep the hit inside the triangle.  A ray parallel to the
    triangle's plane (|det| < eps) misses.  ``direction`` need not be unit; t is in its units.
    """
    c, o = np.asarray(origin, float), np.asarray(direction, float)
    v0, v1, v2 = (np.asarray(v, float) for v in (v0, v1, v2))
    e1, e2 = v1 - v0, v2 - v0
    p = np.cross(o, e2)
    det = float(p @ e1)
    if abs(det) < eps:
        return np.inf
    s = c - v0
    u = float(s @ p) / det
    if u < 0.0 or u > 1.0:
        return np.inf
    q = np.cross(s, e1)
    v = float(o @ q) / det
    if v < 0.0 or u + v > 1.0:
        return np.inf
    t = float(e2 @ q) / det
    return t if t >= 0.0 else np.inf


def cast_parallel(vertices: np.ndarray, triangles: np.ndarray, origins: np.ndarray,
                  direction: np.ndarray) -> np.ndarray:
    """Distance t ≥ 0 from each origin along the one unit ``direction`` to the nearest
    triangle the ray meets, inf on a miss: eq. (2) for rays that are all parallel, as the
    check paths' are.

    The same t as Möller–Trumbore (in float64): seen along the direction the rays are points
    and the triangles 2-D, so a ray is tested only against the triangles whose 2-D bounding
    box holds it, and t is the barycentric mean of the vertices' depths less the origin's.
    The rays are binned on a grid of cells about their spacing; a summed-area table of their
    counts tells each triangle at once whether its box holds any (most hold none).
    No BVH is built: Open3D took ~20 ms to build one for a scan's ~26 000 triangles, to cast
    ~900 rays.
    """
    V = np.asarray(vertices, dtype=np.float64)
    T = np.asarray(triangles, dtype=np.int64)
    O = np.asarray(origins, dtype=np.float64).reshape(-1, 3)
    o = np.asarray(direction, dtype=np.float64).reshape(3)
    o = o / np.linalg.norm(o)
    t = np.full(len(O), np.inf)
    if len(T) == 0 or len(O) == 0:
        return t
    seed_axis = np.array([1.0, 0.0, 0.0]) if abs(o[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = seed_axis - (seed_axis @ o) * o
    u /= np.linalg.norm(u)
    plane = np.stack([u, np.cross(o, u)], 1)  # (3, 2): the plane normal to the rays
    V2, O2 = V @ plane, O @ plane
    ray_lo, ray_hi = column_bounds(O2)
    # The corners' coordinates column by column (gathers and reductions over the short axes
    # of a (M, 3, 2) array are several times slower).
    x = [V2[:, 0][T[:, k]] for k in range(3)]
    y = [V2[:, 1][T[:, k]] for k in range(3)]
    x_lo, x_hi = np.minimum(np.minimum(x[0], x[1]), x[2]), np.maximum(np.maximum(x[0], x[1]), x[2])
    y_lo, y_hi = np.minimum(np.minimum(y[0], y[1]), y[2]), np.maximum(np.maximum(y[0], y[1]), y[2])
    # Cells of about the rays' spacing, or of a typical triangle where those are larger (its
    # size from a sample of them).
    sample = slice(None, None, max(1, len(T) // _CAST_SIZE_SAMPLE))
    size = np.maximum(x_hi[sample] - x_lo[sample], y_hi[sample] - y_lo[sample])
    cell = max(float(np.max(ray_hi - ray_lo)) / _CAST_CELLS_ACROSS, float(np.median(size)), 1e-12)
    shape = np.floor((ray_hi - ray_lo) / cell).astype(np.int64) + 1  # cells (x, y)
    # Each triangle's cell range, clipped to the rays' box (an empty range: none there).
    c0 = np.maximum(np.floor((x_lo - ray_lo[0]) / cell), 0).astype(np.int64)
    c1 = np.minimum(np.floor((x_hi - ray_lo[0]) / cell), shape[0] - 1).astype(np.int64)
    r0 = np.maximum(np.floor((y_lo - ray_lo[1]) / cell), 0).astype(np.int64)
    r1 = np.minimum(np.floor((y_hi - ray_lo[1]) / cell), shape[1] - 1).astype(np.int64)
    ray_cell = np.minimum(np.floor((O2 - ray_lo) / cell).astype(np.int64), shape - 1)
    ray_flat = ray_cell[:, 1] * shape[0] + ray_cell[:, 0]
    count = np.bincount(ray_flat, minlength=int(shape[0] * shape[1]))
    width = shape[0] + 1
    table = np.zeros((shape[1] + 1, width), np.int64)  # rays in rows < i, cols < j
    table[1:, 1:] = count.reshape(shape[1], shape[0]).cumsum(axis=0).cumsum(axis=1)
    table = table.ravel()
    some = np.flatnonzero((c0 <= c1) & (r0 <= r1))
    top, bottom = r0[some] * width, (r1[some] + 1) * width
    left, right = c0[some], c1[some] + 1
    held = table[bottom + right] - table[top + right] - table[bottom + left] + table[top + left]
    some = some[held > 0]
    # Those triangles in every cell of their box, then with every ray of those cells.
    n_x, n_y = c1[some] - c0[some] + 1, r1[some] - r0[some] + 1
    n_cells = n_x * n_y
    pair_tri = np.repeat(some, n_cells)
    local = np.arange(int(n_cells.sum())) - np.repeat(np.cumsum(n_cells) - n_cells, n_cells)
    n_x = np.repeat(n_x, n_cells)
    pair_cell = (r0[pair_tri] + local // n_x) * shape[0] + c0[pair_tri] + local % n_x
    by_cell = np.argsort(ray_flat, kind="stable")
    start = np.cumsum(count) - count
    n_rays = count[pair_cell]
    tri = np.repeat(pair_tri, n_rays)
    ray = by_cell[np.repeat(start[pair_cell], n_rays) + np.arange(int(n_rays.sum()))
                  - np.repeat(np.cumsum(n_rays) - n_rays, n_rays)]  # fmt: skip
    # Barycentric coordinates (s, r) of the ray's point in the projected triangle.
    px, py = O2[ray, 0] - x[0][tri], O2[ray, 1] - y[0][tri]
    e1x, e1y = x[1][tri] - x[0][tri], y[1][tri] - y[0][tri]
    e2x, e2y = x[2][tri] - x[0][tri], y[2][tri] - y[0][tri]
    det = e1x * e2y - e1y * e2x
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (px * e2y - py * e2x) / det
        r = (e1x * py - e1y * px) / det
    depth = V @ o
    d0, d1, d2 = (depth[T[tri, k]] for k in range(3))
    hit_t = d0 + s * (d1 - d0) + r * (d2 - d0) - O[ray] @ o
    hit = (det != 0) & (s >= 0) & (r >= 0) & (s + r <= 1) & (hit_t >= 0)
    np.minimum.at(t, ray[hit], hit_t[hit])
    return t


_CAST_CELLS_ACROSS = 256
"""``cast_parallel``'s cells: this many across the rays' box (about the check rings' spacing),
larger where the triangles are …"""
_CAST_SIZE_SAMPLE = 1000
"""… by the median size of this many of them."""


def _cast_check_rays(surface, origins: np.ndarray, o: np.ndarray) -> np.ndarray:
    """t of the check rays on a surface: its own ray-casting scene where it has one built
    (a model mesh's, reused for every pose), else ``cast_parallel`` (a new scan's)."""
    if len(surface.triangles) == 0:
        return np.full(len(origins), np.inf)
    if isinstance(surface, PosedSurface) or "raycasting_scene" in vars(surface):
        return surface.cast(origins, np.broadcast_to(o, origins.shape))[0]
    return cast_parallel(surface.vertices, surface.triangles, origins, o)


def acceptance_threshold(range_m: float, params: VerificationParams | None = None,
                         camera: StereoDepthModel | None = None) -> float:
    """Largest Q [m] accepted at a camera–object range.

    threshold = k_sigma · σ_z + k_pixel · z / f,  σ_z = z² σ_d / (f b), with f, b and σ_d
    of ``camera`` (default ``StereoDepthModel()``).

    Why it separates: at the correct pose E_i is the scan's depth noise (RMS ≈ σ_z, the
    triangulated surface averaging a little) plus the sampling error of a grid whose pixels
    are z/f wide; a wrong pose adds an error of the size of the pose error times the local
    surface slope, which for the 3 cm / 10° errors to be caught is ≥ 1 cm over a large part
    of the path, several times the threshold (≈ 6 mm at 1 m, 1.8 cm at 3 m).
    """
    params = params or VerificationParams()
    camera = camera or StereoDepthModel()
    z = float(range_m)
    sigma_z = z * z * camera.sigma_disparity_px / (camera.focal_length_px * camera.baseline_m)
    return params.k_sigma * sigma_z + params.k_pixel * z / camera.focal_length_px


def grid_triangulate(
    grid: np.ndarray, params: VerificationParams | None = None, frame: str = "C"
) -> TriangleSurface:
    """Two triangles per grid cell whose corners are valid and without a depth jump.

    grid (H, W, 3) organised points in the camera frame, NaN where there is no depth.  The
    jump rule is scale-free: an edge is too long when longer than ``max_edge_pixels`` pixel
    footprints, the footprint being the median edge length over depth in this grid.
    """
    params = params or VerificationParams()
    G = np.asarray(grid, dtype=np.float64)
    H, W, _ = G.shape
    P = G.reshape(-1, 3)
    idx = np.arange(H * W).reshape(H, W)
    a, b = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel()
    c, d = idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    depth = np.sqrt(np.einsum("ijk,ijk->ij", G, G))
    valid = np.isfinite(depth)  # a NaN in any coordinate: NaN depth

    def edge(G_i, G_j, depth_i, depth_j):
        # On grid slices, not index arrays: each edge of the grid is computed once.
        gap = G_i - G_j
        with np.errstate(invalid="ignore"):
            return np.sqrt(np.einsum("ijk,ijk->ij", gap, gap)) / np.maximum(
                np.fmin(depth_i, depth_j), 1e-9
            )

    across = edge(G[:, :-1], G[:, 1:], depth[:, :-1], depth[:, 1:])  # (H, W − 1)
    down = edge(G[:-1], G[1:], depth[:-1], depth[1:])  # (H − 1, W)
    rel_bc = edge(G[:-1, 1:], G[1:, :-1], depth[:-1, 1:], depth[1:, :-1]).ravel()
    rel_ab, rel_cd = across[:-1].ravel(), across[1:].ravel()
    rel_ac, rel_bd = down[:, :-1].ravel(), down[:, 1:].ravel()
    valid = valid.ravel()
    both = valid[a] & valid[b]
    pitch = np.median(rel_ab[both]) if both.any() else np.inf  # both valid: no NaN
    limit = params.max_edge_pixels * pitch
    # An edge with an invalid end is NaN, and NaN < limit is False: the edge tests alone
    # keep the valid corners.
    with np.errstate(invalid="ignore"):
        short_bc = rel_bc < limit
        t1 = np.flatnonzero((rel_ab < limit) & (rel_ac < limit) & short_bc)
        t2 = np.flatnonzero((rel_bd < limit) & (rel_cd < limit) & short_bc)
    tris = np.empty((len(t1) + len(t2), 3), np.int64)
    tris[: len(t1), 0], tris[: len(t1), 1], tris[: len(t1), 2] = a[t1], c[t1], b[t1]
    tris[len(t1):, 0], tris[len(t1):, 1], tris[len(t1):, 2] = b[t2], c[t2], d[t2]
    in_use = np.zeros(H * W, bool)
    in_use[tris.ravel()] = True
    used = np.flatnonzero(in_use)
    remap = np.full(H * W, -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    return TriangleSurface(np.compress(in_use, P, axis=0), np.take(remap, tris), frame)


def triangulate_unorganised(
    points: np.ndarray,
    camera_position: np.ndarray | None = None,
    params: VerificationParams | None = None,
    *,
    pixel_rad: float | None = None,
    frame: str = "C",
) -> TriangleSurface:
    """Triangulate an unorganised cloud by re-gridding it as the camera sees it.

    Points are projected onto an image plane of the camera at ``camera_position`` looking at
    the cloud's centroid.  A point is seen when within ``zbuffer_depth_pixels`` pixel
    footprints of the nearest point around its pixel (a splatted z-buffer at
    pixels of ``regrid_points_per_pixel`` of the cloud's points: what lies
    behind, a closed model's far side or the far wall of a cup seen through its rim, is
    hidden).  The points seen are binned into pixels of angular size ``pixel_rad`` (default:
    as many of the points seen), averaged per pixel, the holes of
    irregular sampling filled, and the grid triangulated (``grid_triangulate``).
    This is the surface eq. (2) casts onto for a model given as a cloud, and for a scan
    without its grid.
    """
    from uuv_drake.perception.clouds import camera_pixels, zbuffer_front

    params = params or VerificationParams()
    P = np.asarray(points, dtype=np.float64)
    S = np.zeros(3) if camera_position is None else np.asarray(camera_position, float)
    # What the camera sees first (a splatted z-buffer), then the grid at the density of
    # that: a closed model's far side doubles the cloud's density but is not the surface.
    pixels = camera_pixels(P, S, None, params.regrid_points_per_pixel)
    P = P[pixels.front][zbuffer_front(pixels, params.zbuffer_depth_pixels)]
    pixels = camera_pixels(P, S, pixel_rad, params.regrid_points_per_pixel)
    flat = pixels.flat
    n_pixels = pixels.shape[0] * pixels.shape[1]
    sums = np.stack([np.bincount(flat, P[:, k], minlength=n_pixels) for k in range(3)], -1)
    counts = np.bincount(flat, minlength=n_pixels)
    with np.errstate(invalid="ignore", divide="ignore"):
        grid = (sums / counts[:, None]).reshape(*pixels.shape, 3)
    for _ in range(params.regrid_fill_passes):
        grid = _fill_holes(grid)
    return grid_triangulate(grid, params, frame=frame)


def _fill_holes(grid: np.ndarray) -> np.ndarray:
    """Empty pixels with at least 3 of their 4 neighbours filled get the neighbours' mean:
    a cloud's irregular spacing leaves such holes where the surface has none (a real gap,
    a silhouette, leaves more empty neighbours; grid_triangulate cuts what spans a jump)."""
    valid = np.isfinite(grid).all(axis=-1)
    padded = np.pad(np.where(valid[..., None], grid, 0.0), ((1, 1), (1, 1), (0, 0)))
    known = np.pad(valid, 1)
    total = np.zeros_like(grid)
    count = np.zeros(valid.shape)
    for dr, dc in ((0, 1), (2, 1), (1, 0), (1, 2)):
        window = (slice(dr, dr + valid.shape[0]), slice(dc, dc + valid.shape[1]))
        total += padded[window]
        count += known[window]
    fill = ~valid & (count >= 3)
    out = grid.copy()
    out[fill] = total[fill] / count[fill, None]
    return out


def check_path(
    center: np.ndarray,
    camera_position: np.ndarray,
    radius: float | np.ndarray,
    n: int,
    *,
    kind: str = "circle",
    line_direction: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Check-path points c_i (n, 3) and the ray direction o (3,) of eq. (2); for K radii,
    (K·n, 3): the paths of each radius in turn (concentric circles).

    o = (H_D − S)/|H_D − S|; the points lie in the plane through S perpendicular to o, on a
    circle of ``radius`` about the line S + t·o ("circle"), or evenly on a segment of length
    2·radius across it ("line", along ``line_direction`` projected into the plane).
    """
    S = np.asarray(camera_position, dtype=float).reshape(3)
    o = np.asarray(center, dtype=float).reshape(3) - S
    o /= np.linalg.norm(o)
    seed_axis = np.array([1.0, 0.0, 0.0]) if abs(o[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    if line_direction is not None:
        seed_axis = np.asarray(line_direction, dtype=float)
    u = seed_axis - (seed_axis @ o) * o
    u /= np.linalg.norm(u)
    v = np.cross(o, u)
    radii = np.asarray(radius, dtype=float).reshape(-1, 1, 1)
    if kind == "circle":
        theta = 2.0 * np.pi * np.arange(n) / n
        pts = S + radii * (np.cos(theta)[:, None] * u + np.sin(theta)[:, None] * v)
    elif kind == "line":
        pts = S + np.linspace(-radii[:, 0], radii[:, 0], n, axis=1) * u
    else:
        raise ValueError(f"unknown check path kind '{kind}'; use circle or line")
    return pts.reshape(-1, 3), o


def verify(
    scan_surface: TriangleSurface,
    model_surface: TriangleSurface,
    camera_position: np.ndarray | None = None,
    *,
    center: np.ndarray | None = None,
    params: VerificationParams | None = None,
    camera: StereoDepthModel | None = None,
) -> VerificationResult:
    """Eq. (2) check of an identified pose: Q over concentric check circles, and acceptance.

    scan_surface: the triangulated scan (``grid_triangulate``); model_surface: the model mesh
    moved by the identified pose (``TriangleSurface.transformed``); both in the camera frame
    when camera_position is None (then S is the origin).  center: H_D, the centroid of the
    aligned model cloud D_q (default: the area-weighted centroid of model_surface).
    camera: the depth error model of the threshold (``acceptance_threshold``).
    """
    params = params or VerificationParams()
    S = np.zeros(3) if camera_position is None else np.asarray(camera_position, float)
    if center is None:
        center = _area_centroid(model_surface)
    H_D = np.asarray(center, dtype=float)
    range_m = float(np.linalg.norm(H_D - S))
    threshold = acceptance_threshold(range_m, params, camera)
    o = (H_D - S) / range_m
    # Silhouette radius of the model seen along o.
    rel = model_surface.vertices - H_D
    r_max = float(np.max(np.linalg.norm(rel - np.outer(rel @ o, o), axis=1)))
    origins, _ = check_path(H_D, S, np.asarray(params.ring_radius_fractions) * r_max,
                            params.points_per_ring)  # fmt: skip
    t_scan = _cast_check_rays(scan_surface, origins, o)
    t_model = _cast_check_rays(model_surface, origins, o)
    on_model = np.isfinite(t_model)
    both = on_model & np.isfinite(t_scan)
    with np.errstate(invalid="ignore"):
        error = t_scan - t_model  # > 0: the scan lies behind the model surface
        supported = both & (np.abs(error) <= threshold)
        margin = params.foreground_margin_factor * threshold
        t_lo = np.min(t_model[on_model]) - margin if on_model.any() else np.inf
        t_hi = np.max(t_model[on_model]) + margin if on_model.any() else -np.inf
        unexplained = ~on_model & (t_scan >= t_lo) & (t_scan <= t_hi)
    low, high = column_bounds(model_surface.vertices)
    diameter = float(np.linalg.norm(high - low))
    gap = max(params.occlusion_factor * threshold, params.occlusion_gap_fraction * diameter)
    occluded = both & (error < -gap)
    counted = both & ~occluded
    n_model = int(on_model.sum())
    n_counted = int(counted.sum())
    hit_fraction = n_counted / n_model if n_model else 0.0
    n_unexplained = int(unexplained.sum())
    n_visible = n_counted + n_unexplained
    support = int(supported.sum()) / n_visible if n_visible else 0.0
    Q = float(np.sqrt(np.mean(error[counted] ** 2))) if n_counted else np.inf
    C = origins[counted] + t_scan[counted, None] * o
    C_prime = origins[counted] + t_model[counted, None] * o
    with np.errstate(invalid="ignore"):
        n_behind = int((counted & (error > threshold)).sum())
        n_front = int((counted & (error < -threshold)).sum())
    disagreed = (
        f"of {n_visible} rays {n_behind} meet the scan behind the model surface, {n_front} "
        f"in front of it, {n_unexplained} meet scanned surface where the model has none"
    )
    if n_counted < params.min_hits or hit_fraction < params.min_hit_fraction:
        reason = (
            f"only {n_counted} of {n_model} check rays hit both surfaces "
            f"({int(occluded.sum())} occluded, {n_model - int(both.sum())} miss the scan); "
            "object not in view or occluded"
        )
        accepted = False
    elif support < params.min_support_fraction:
        reason = (
            f"only {support:.0%} of the model's check rays agree with the scan within the "
            f"{threshold * 1e3:.1f} mm threshold ({disagreed}); wrong object or pose"
        )
        accepted = False
    elif Q > threshold:
        reason = (
            f"Q = {Q * 1e3:.1f} mm over the {threshold * 1e3:.1f} mm threshold ({disagreed})"
        )
        accepted = False
    else:
        reason = "verified"
        accepted = True
    return VerificationResult(
        Q, accepted, threshold, C, C_prime, hit_fraction, support, int(occluded.sum()), reason
    )


def _area_centroid(surface: TriangleSurface) -> np.ndarray:
    V, T = surface.vertices, surface.triangles
    area = 0.5 * np.linalg.norm(np.cross(V[T[:, 1]] - V[T[:, 0]], V[T[:, 2]] - V[T[:, 0]]), axis=1)
    return (V[T].mean(axis=1) * area[:, None]).sum(axis=0) / area.sum()
