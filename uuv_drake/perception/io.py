"""Loading scene clouds and object models from files, with the bad-input checks of DESIGN.md.

Scene clouds: PLY, PCD (organised ones keep their H×W grid, NaNs and all), XYZ text.
Models: a mesh (OBJ, STL, OFF, PLY with faces) sampled into a cloud with exact face normals,
or a cloud (PLY without faces, PCD, XYZ).  Every user error is an ``InputDataError`` with a
one-line message naming the problem and the fix.
"""


import dataclasses
from pathlib import Path

import numpy as np

from uuv_drake.errors import InputDataError
from uuv_drake.geometry import TriangleSurface

CLOUD_EXTENSIONS = (".ply", ".pcd", ".xyz", ".xyzn", ".pts", ".txt")
MESH_EXTENSIONS = (".obj", ".stl", ".off", ".gltf", ".glb", ".ply")


@dataclasses.dataclass
class UnitCheckParams:
    """When a cloud "looks like millimetres" (both must hold)."""

    max_extent_m: float = 50.0
    """Bounding-box diagonal above which a metre-scale scene is implausible [file units]."""
    max_median_spacing_m: float = 0.5
    """Median nearest-neighbour spacing above which a stereo scan is implausible [file units]."""
    spacing_sample_size: int = 2000
    seed: int = 0


@dataclasses.dataclass
class ModelParams:
    """How a model mesh becomes the model cloud K_q."""

    spacing_m: float = 0.01
    """Mean spacing of the sampled points [m]; point-to-plane ICP with exact normals needs no
    more than ~1 cm on a 0.3 m radius (chord error ≈ s²/8r ≈ 0.04 mm)."""
    sampling: str = "uniform"
    """"uniform" (area-weighted, deterministic) or "poisson_disk" (Open3D, evener spacing)."""
    seed: int = 0
    units: UnitCheckParams = dataclasses.field(default_factory=UnitCheckParams)


@dataclasses.dataclass
class SceneCloud:
    """A scanned scene: finite points and, when the file was organised, the grid."""

    points: np.ndarray
    """(N, 3) finite points [m]."""
    grid: np.ndarray | None
    """(H, W, 3) organised points with NaN where there is no depth, or None."""
    source: str = ""


@dataclasses.dataclass
class ModelCloud:
    """The model cloud K_q with outward unit normals and, when loaded from a mesh, the mesh."""

    points: np.ndarray
    normals: np.ndarray | None
    surface: TriangleSurface | None
    source: str = ""


def _require_file(path: Path, what: str) -> None:
    if not path.exists():
        raise InputDataError(f"{what} file not found: {path}; check the path")
    if not path.is_file():
        raise InputDataError(f"{what} path is not a file: {path}; pass a {what} file")


def check_cloud(points: np.ndarray, name: str, params: UnitCheckParams | None = None) -> np.ndarray:
    """Finite (N, 3) points of a cloud; raises InputDataError on empty, all-NaN, millimetres."""
    params = params or UnitCheckParams()
    P = np.asarray(points, dtype=np.float64)
    if P.size == 0:
        raise InputDataError(f"{name} has no points; pass a non-empty point cloud")
    P = P.reshape(-1, 3)
    P = P[np.isfinite(P).all(axis=1)]
    if len(P) == 0:
        raise InputDataError(f"{name} has only NaN/inf points; check the scan's depth export")
    extent = float(np.linalg.norm(P.max(axis=0) - P.min(axis=0)))
    if extent > params.max_extent_m and len(P) > 1:
        from scipy.spatial import cKDTree

        rng = np.random.default_rng(params.seed)
        sample = P[rng.choice(len(P), min(len(P), params.spacing_sample_size), replace=False)]
        d, _ = cKDTree(P).query(sample, k=2)
        if float(np.median(d[:, 1])) > params.max_median_spacing_m:
            raise InputDataError(
                f"{name} spans {extent:.0f} units with spacing "
                f"{np.median(d[:, 1]):.2f}: looks like millimetres; scale by 0.001 to metres"
            )
    return P


def _pcd_header(path: Path) -> dict[str, str]:
    header: dict[str, str] = {}
    with open(path, "rb") as f:
        for raw in f:
            line = raw.decode("ascii", errors="replace").strip()
            if not line or line.startswith("#"):
                continue
            key, _, value = line.partition(" ")
            header[key.upper()] = value
            if key.upper() == "DATA":
                break
    return header


def load_scene(path, *, units: UnitCheckParams | None = None) -> SceneCloud:
    """Read a scene cloud file (PLY, PCD, XYZ) in metres; keeps an organised PCD's grid."""
    import open3d as o3d

    path = Path(path)
    _require_file(path, "scene cloud")
    ext = path.suffix.lower()
    grid = None
    if ext in (".xyz", ".pts", ".txt"):
        try:
            P = np.loadtxt(path, comments="#", usecols=(0, 1, 2), ndmin=2)
        except (ValueError, IndexError) as exc:
            raise InputDataError(f"cannot read {path} as x y z text ({exc}); fix the file") from exc
    elif ext in (".ply", ".pcd", ".xyzn"):
        pcd = o3d.io.read_point_cloud(
            str(path), remove_nan_points=False, remove_infinite_points=False
        )
        P = np.asarray(pcd.points)
        if ext == ".pcd":
            h = _pcd_header(path)
            W, H = int(h.get("WIDTH", "0") or 0), int(h.get("HEIGHT", "1") or 1)
            if H > 1 and W * H == len(P):
                grid = P.reshape(H, W, 3).copy()
    else:
        raise InputDataError(
            f"unknown scene cloud extension '{path.suffix}' of {path}; use PLY, PCD or XYZ"
        )
    points = check_cloud(P, f"scene cloud {path.name}", units)
    return SceneCloud(points, grid, str(path))


def sample_surface(
    surface: TriangleSurface, params: ModelParams | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Points (M, 3) and face normals (M, 3) sampled from a mesh at ``params.spacing_m``."""
    params = params or ModelParams()
    V, T = surface.vertices, surface.triangles
    cross = np.cross(V[T[:, 1]] - V[T[:, 0]], V[T[:, 2]] - V[T[:, 0]])
    area = 0.5 * np.linalg.norm(cross, axis=1)
    good = area > 0
    T, cross, area = T[good], cross[good], area[good]
    n = max(int(np.ceil(area.sum() / params.spacing_m**2)), 1)
    if params.sampling == "poisson_disk":
        import open3d as o3d

        o3d.utility.random.seed(params.seed)
        mesh = TriangleSurface(V, T, surface.frame).to_open3d()
        mesh.compute_triangle_normals()
        pcd = mesh.sample_points_poisson_disk(n, use_triangle_normal=True)
        return np.asarray(pcd.points), np.asarray(pcd.normals)
    if params.sampling != "uniform":
        raise InputDataError(f"unknown sampling '{params.sampling}'; use uniform or poisson_disk")
    rng = np.random.default_rng(params.seed)
    k = rng.choice(len(T), size=n, p=area / area.sum())
    r1, r2 = rng.uniform(size=(2, n))
    s = np.sqrt(r1)
    a, b, c = 1 - s, s * (1 - r2), s * r2
    P = a[:, None] * V[T[k, 0]] + b[:, None] * V[T[k, 1]] + c[:, None] * V[T[k, 2]]
    N = cross[k] / np.linalg.norm(cross[k], axis=1, keepdims=True)
    return P, N


def load_model(model, *, params: ModelParams | None = None) -> ModelCloud:
    """The model cloud K_q from a mesh/cloud file, a TriangleSurface, or an (M, 3) array."""
    import open3d as o3d

    params = params or ModelParams()
    if isinstance(model, TriangleSurface):
        if len(model.triangles) == 0:
            raise InputDataError("model mesh has no faces; pass a mesh with triangles or a cloud")
        P, N = sample_surface(model, params)
        return ModelCloud(P, N, model, "TriangleSurface")
    if not isinstance(model, (str, Path)):
        P = check_cloud(model, "model cloud", params.units)
        return ModelCloud(P, None, None, "array")
    path = Path(model)
    _require_file(path, "model")
    ext = path.suffix.lower()
    if ext not in MESH_EXTENSIONS + CLOUD_EXTENSIONS:
        raise InputDataError(
            f"unknown model extension '{path.suffix}' of {path}; use OBJ, STL, PLY, PCD or XYZ"
        )
    if ext in MESH_EXTENSIONS:
        mesh = o3d.io.read_triangle_mesh(str(path))
        V, T = np.asarray(mesh.vertices), np.asarray(mesh.triangles)
        if len(T) > 0:
            check_cloud(V, f"model mesh {path.name}", params.units)
            surface = TriangleSurface(V, T, "O")
            P, N = sample_surface(surface, params)
            return ModelCloud(P, N, surface, str(path))
        if ext != ".ply":
            raise InputDataError(
                f"model mesh {path.name} has no faces; export it with triangles or pass a cloud"
            )
    scene = load_scene(path, units=params.units)  # a PLY without faces is a cloud
    return ModelCloud(scene.points, None, None, str(path))
