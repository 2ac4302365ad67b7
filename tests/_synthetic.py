"""Synthetic meshes and pinhole-camera scans for the perception tests.

A local barrel generator stands in for ``uuv_drake.plant.objects.barrel_mesh`` (used when that
module exists).  Scans are organised (H, W, 3) grids in the camera frame (+z optical axis,
NaN where a ray hits nothing), with the stereo depth noise σ_z = z²·σ_d/(f·b).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from uuv_drake.geometry import TriangleSurface

BARREL_RADIUS_M = 0.29
BARREL_LENGTH_M = 0.88
FULL_FOCAL_PX = 700.0
FULL_WIDTH_PX = 1280
BASELINE_M = 0.12
SIGMA_DISPARITY_PX = 0.2


def revolve(profile_xr: np.ndarray, n_segments: int = 96) -> TriangleSurface:
    """Surface of revolution about x of a (x, r) profile polyline (closed by r = 0 ends)."""
    theta = np.linspace(0.0, 2.0 * np.pi, n_segments, endpoint=False)
    x, r = profile_xr[:, 0], profile_xr[:, 1]
    V = np.stack(
        [np.repeat(x, n_segments), np.outer(r, np.cos(theta)).ravel(),
         np.outer(r, np.sin(theta)).ravel()], 1,
    )  # fmt: skip
    tris = []
    for i in range(len(profile_xr) - 1):
        for j in range(n_segments):
            a, b = i * n_segments + j, i * n_segments + (j + 1) % n_segments
            c, d = a + n_segments, b + n_segments
            tris += [(a, b, c), (b, d, c)]
    T = np.array(tris)
    area = np.linalg.norm(np.cross(V[T[:, 1]] - V[T[:, 0]], V[T[:, 2]] - V[T[:, 0]]), axis=1)
    return TriangleSurface(V, T[area > 1e-12], "O")


def barrel_mesh(
    radius: float = BARREL_RADIUS_M,
    length: float = BARREL_LENGTH_M,
    hoop_x: tuple[float, ...] = (-0.22, 0.22),
    hoop_height: float = 0.012,
    hoop_width: float = 0.03,
) -> TriangleSurface:
    """Closed cylinder along x, centroid at the origin, with raised hoops (outward normals)."""
    try:  # the package's own barrel, when it exists
        from uuv_drake.plant.objects import barrel_mesh as package_barrel

        V, T = package_barrel(radius, length, hoop_x, hoop_height, hoop_width)
        return TriangleSurface(V, T, "O")
    except ImportError:
        pass
    h = length / 2.0
    prof = [(-h, 0.0), (-h, radius)]
    for xh in hoop_x:
        w = hoop_width / 2.0
        prof += [(xh - w, radius), (xh - w, radius + hoop_height),
                 (xh + w, radius + hoop_height), (xh + w, radius)]  # fmt: skip
    prof += [(h, radius), (h, 0.0)]
    return revolve(np.array(prof))


def box_mesh(size=(0.88, 0.58, 0.58)) -> TriangleSurface:
    """Axis-aligned box centred on the origin, outward-facing triangles."""
    s = np.asarray(size) / 2.0
    V = np.array([[x, y, z] for x in (-s[0], s[0]) for y in (-s[1], s[1]) for z in (-s[2], s[2])])
    T = np.array([
        [0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
        [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3],
    ])  # fmt: skip
    return TriangleSurface(V, T, "O")


def plane_mesh(center, normal, half_size: float = 3.0) -> TriangleSurface:
    """A square of side 2·half_size through center with the given normal."""
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    u = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(n, u)
    c = np.asarray(center, float)
    V = np.array([c + half_size * (a * u + b * v) for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1))])
    return TriangleSurface(V, np.array([[0, 1, 2], [0, 2, 3]]), "C")


def merge(surfaces) -> TriangleSurface:
    V, T, k = [], [], 0
    for s in surfaces:
        V.append(s.vertices)
        T.append(s.triangles + k)
        k += len(s.vertices)
    return TriangleSurface(np.vstack(V), np.vstack(T), "C")


def random_pose(rng: np.random.Generator, range_m: float = 1.0, max_shift_m: float = 0.5):
    """4×4 X_CO: any rotation; position (0, 0, range) + a shift of at most max_shift_m."""
    d = rng.normal(size=3)
    shift = d / np.linalg.norm(d) * max_shift_m * rng.uniform() ** (1.0 / 3.0)
    X = np.eye(4)
    X[:3, :3] = Rotation.random(random_state=rng.integers(2**31)).as_matrix()
    X[:3, 3] = np.array([0.0, 0.0, range_m]) + shift
    return X


def scan(
    surface_C: TriangleSurface,
    rng: np.random.Generator | None,
    width: int = 320,
    height: int = 180,
    focal_px: float | None = None,
    sigma_disparity_px: float = SIGMA_DISPARITY_PX,
) -> np.ndarray:
    """Organised (H, W, 3) scan of a camera-frame surface; NaN where nothing is hit.

    Depth noise follows the full-resolution ZED 2 model whatever the grid size.
    """
    f = focal_px if focal_px is not None else FULL_FOCAL_PX * width / FULL_WIDTH_PX
    u, v = np.meshgrid(np.arange(width) - (width - 1) / 2, np.arange(height) - (height - 1) / 2)
    dirs = np.stack([u / f, v / f, np.ones_like(u, dtype=float)], -1).reshape(-1, 3)
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    t, _ = surface_C.cast(np.zeros_like(dirs), dirs)
    P = dirs * t[:, None]
    if rng is not None and sigma_disparity_px > 0:
        z = P[:, 2]
        sigma_z = z**2 * sigma_disparity_px / (FULL_FOCAL_PX * BASELINE_M)
        with np.errstate(invalid="ignore"):
            P = P * ((z + rng.normal(size=z.shape) * sigma_z) / z)[:, None]
    P[~np.isfinite(t)] = np.nan
    return P.reshape(height, width, 3)


def in_view_scan(surface_O, rng, range_m=1.0, max_shift_m=0.5, **scan_kwargs):
    """(X_CO, grid): a random pose whose scan does not touch the image border (the camera
    has the object in view, as an identification camera would)."""
    while True:
        X = random_pose(rng, range_m, max_shift_m)
        grid = scan(surface_O.transformed(X, "C"), rng, **scan_kwargs)
        valid = np.isfinite(grid[..., 2])
        if not (valid[0].any() or valid[-1].any() or valid[:, 0].any() or valid[:, -1].any()):
            return X, grid


def occlude(grid: np.ndarray, object_grid: np.ndarray, fraction: float, depth_m: float):
    """Grid with a flat occluder at depth_m covering the image columns that hold the first
    ``fraction`` of the object's pixels (object_grid: a scan of the object alone)."""
    H, W, _ = grid.shape
    obj = np.isfinite(object_grid[..., 2])
    cols = np.where(obj.any(axis=0))[0]
    cum = np.cumsum(obj.sum(axis=0)[cols]) / obj.sum()
    cut = cols[min(np.searchsorted(cum, fraction), len(cols) - 1)]
    f = FULL_FOCAL_PX * W / FULL_WIDTH_PX
    u, v = np.meshgrid(np.arange(W) - (W - 1) / 2, np.arange(H) - (H - 1) / 2)
    plate = np.stack([u / f * depth_m, v / f * depth_m, np.full(u.shape, depth_m)], -1)
    out = grid.copy()
    out[:, :cut] = plate[:, :cut]
    return out


def finite(grid: np.ndarray) -> np.ndarray:
    P = grid.reshape(-1, 3)
    return P[np.isfinite(P).all(axis=1)]
