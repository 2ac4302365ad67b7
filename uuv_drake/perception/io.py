"""Loading scene clouds and object models from files, with the bad-input checks of DESIGN.md.

Scene clouds: PLY, PCD (organised ones keep their H×W grid, NaNs and all), XYZ text.
Models: a mesh (OBJ, STL, OFF, PLY with faces) sampled into a cloud with exact face normals,
or a cloud (PLY without faces, PCD, XYZ).  Every user error is an ``InputDataError`` with a
one-line message naming the problem and the fix.

PLY and PCD headers are checked against the data that follows before Open3D reads the file:
Open3D answers a truncated file with the points it declares filled with garbage (ASCII) or
with no points at all (binary), and a file that is not PLY or PCD with an empty cloud, so
without the check a damaged file would read as a cloud with "no points" or as a wrong one.
Open3D's own warnings about such files are silenced here (the message says what is wrong).
"""

import dataclasses
import struct
import warnings
from pathlib import Path

import numpy as np

from uuv_drake.errors import InputDataError
from uuv_drake.geometry import TriangleSurface

CLOUD_EXTENSIONS = (".ply", ".pcd", ".xyz", ".xyzn", ".pts", ".txt")
MESH_EXTENSIONS = (".obj", ".stl", ".off", ".gltf", ".glb", ".ply")


MILLIMETRES_PER_METRE = 1000.0


@dataclasses.dataclass
class UnitCheckParams:
    """When a cloud's coordinates are not plausible metres.

    A cloud is taken for millimetres when both its bounding-box diagonal and its median
    point spacing exceed the limits below, and both fall within them once scaled by 0.001.
    Coordinates that neither metres nor millimetres explain (a diagonal or a distance from
    the origin above 1000 × ``max_extent_m``, or a spacing too coarse even in millimetres)
    are reported as implausible, with no scale suggested.
    """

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
    viewpoint: np.ndarray | None = None
    """A PCD file's VIEWPOINT (tx ty tz qw qx qy qz): the sensor's pose in the cloud's
    frame, its position the camera position S; None for other formats."""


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
    try:
        with open(path, "rb") as f:
            f.read(1)
    except OSError as exc:
        raise InputDataError(
            f"{what} file {path} is unreadable: {exc.strerror or exc}; check its permissions"
        ) from exc
    if path.stat().st_size == 0:
        raise InputDataError(f"{what} file {path} is empty (0 bytes); pass a non-empty file")


def _unreadable(path: Path, what: str, why: str) -> InputDataError:
    return InputDataError(f"{what} file {path} is unreadable: {why}; re-export it or copy it again")


def check_cloud(points: np.ndarray, name: str, params: UnitCheckParams | None = None) -> np.ndarray:
    """Finite (N, 3) points of a cloud; raises InputDataError on empty, all-NaN, millimetres
    or implausible coordinates (see ``UnitCheckParams``)."""
    params = params or UnitCheckParams()
    P = np.asarray(points, dtype=np.float64)
    if P.size == 0:
        raise InputDataError(f"{name} has no points; pass a non-empty point cloud")
    P = P.reshape(-1, 3)
    P = P[np.isfinite(P).all(axis=1)]
    if len(P) == 0:
        raise InputDataError(f"{name} has only NaN/inf points; check the scan's depth export")
    extent = float(np.linalg.norm(P.max(axis=0) - P.min(axis=0)))
    reach = float(np.sqrt((P**2).sum(axis=1).max()))
    max_extent_mm = MILLIMETRES_PER_METRE * params.max_extent_m

    def implausible(spacing: str = "") -> InputDataError:
        return InputDataError(
            f"{name} has implausible coordinates: it spans {extent:.3g} units{spacing}, "
            f"reaching {reach:.3g} from the origin, which fits neither metres (at most "
            f"{params.max_extent_m:g} m) nor millimetres; check the file's units and frame"
        )

    if extent > max_extent_mm or reach > max_extent_mm:
        raise implausible()
    if extent > params.max_extent_m and len(P) > 1:
        from scipy.spatial import cKDTree

        rng = np.random.default_rng(params.seed)
        sample = P[rng.choice(len(P), min(len(P), params.spacing_sample_size), replace=False)]
        d, _ = cKDTree(P).query(sample, k=2)
        spacing = float(np.median(d[:, 1]))
        if spacing > MILLIMETRES_PER_METRE * params.max_median_spacing_m:
            raise implausible(f" with point spacing {spacing:.3g}")
        if spacing > params.max_median_spacing_m:
            raise InputDataError(
                f"{name} spans {extent:.0f} units with spacing "
                f"{spacing:.2f}: looks like millimetres; scale by 0.001 to metres"
            )
    return P


def _count_lines(path: Path, offset: int) -> int:
    """Lines from byte ``offset`` to the end (a last line without a newline counts)."""
    n, last = 0, b"\n"
    with open(path, "rb") as f:
        f.seek(offset)
        while chunk := f.read(1 << 20):
            n += chunk.count(b"\n")
            last = chunk[-1:]
    return n + (last != b"\n")


_PLY_TYPE_BYTES = {
    "char": 1, "uchar": 1, "int8": 1, "uint8": 1, "short": 2, "ushort": 2, "int16": 2,
    "uint16": 2, "int": 4, "uint": 4, "int32": 4, "uint32": 4, "float": 4, "float32": 4,
    "double": 8, "float64": 8,
}  # fmt: skip
_MAX_HEADER_LINES = 1000


def _ply_element_counts(path: Path, what: str) -> dict[str, int]:
    """Element counts of a PLY file's header ({"vertex": N, "face": F, ...}), after checking
    that it is PLY, that its vertices have x y z, and that the data is not cut short."""
    elements: list[dict] = []
    fmt = ""
    with open(path, "rb") as f:
        if f.readline(16).rstrip(b"\r\n") != b"ply":
            raise _unreadable(path, what, "not a PLY file (it does not begin with 'ply')")
        for _ in range(_MAX_HEADER_LINES):
            raw = f.readline(4096)
            if not raw:
                raise _unreadable(path, what, "its PLY header is cut off (no end_header line)")
            words = raw.decode("ascii", errors="replace").split()
            if not words or words[0] in ("comment", "obj_info"):
                continue
            if words[0] == "end_header":
                break
            if words[0] == "format" and len(words) > 1:
                fmt = words[1]
            elif words[0] == "element":
                try:
                    count = int(words[2])
                except (IndexError, ValueError):
                    raise _unreadable(
                        path, what, f"bad PLY header line '{' '.join(words)}'"
                    ) from None
                elements.append({"name": words[1], "count": count, "bytes": 0, "names": set()})
            elif words[0] == "property" and elements:
                # A list property's records are at least its count field long.
                size_of = words[2] if words[1:2] == ["list"] and len(words) > 2 else words[1:2]
                elements[-1]["bytes"] += _PLY_TYPE_BYTES.get("".join(size_of), 0)
                elements[-1]["names"].add(words[-1])
        else:
            raise _unreadable(path, what, "its PLY header is cut off (no end_header line)")
        data_offset = f.tell()
    counts = {e["name"]: e["count"] for e in elements}
    declared = ", ".join(f"{e['count']} {e['name']}" for e in elements) or "nothing"
    vertex = next((e for e in elements if e["name"] == "vertex"), None)
    if vertex and vertex["count"] > 0 and not {"x", "y", "z"} <= vertex["names"]:
        raise _unreadable(path, what, "its PLY vertices have no x y z properties")
    if fmt == "ascii":
        records = sum(e["count"] for e in elements)
        lines = _count_lines(path, data_offset)
        if lines < records:
            raise _unreadable(
                path, what, f"truncated: {lines} data lines where its header declares {declared}"
            )
    elif fmt in ("binary_little_endian", "binary_big_endian"):
        need = sum(e["count"] * e["bytes"] for e in elements)
        have = path.stat().st_size - data_offset
        if have < need:
            raise _unreadable(
                path, what,
                f"truncated: {have} bytes of data where its header declares {declared} "
                f"(at least {need} bytes)",
            )  # fmt: skip
    else:
        raise _unreadable(path, what, f"unknown PLY format '{fmt}'")
    return counts


@dataclasses.dataclass
class _PcdLayout:
    points: int
    width: int
    height: int
    viewpoint: np.ndarray | None = None


def _pcd_layout(path: Path, what: str) -> _PcdLayout:
    """A PCD file's declared points and grid, after checking its header and that the data
    is not cut short."""
    header: dict[str, str] = {}
    with open(path, "rb") as f:
        for _ in range(_MAX_HEADER_LINES):
            raw = f.readline(4096)
            if not raw:
                break
            line = raw.decode("ascii", errors="replace").strip()
            if not line or line.startswith("#"):
                continue
            key, _, value = line.partition(" ")
            header[key.upper()] = value.strip()
            if key.upper() == "DATA":
                break
        data_offset = f.tell()
        compressed_sizes = f.read(8)
    if "DATA" not in header:
        raise _unreadable(path, what, "not a PCD file, or its header is cut off (no DATA line)")
    try:
        width = int(header.get("WIDTH", "0") or 0)
        height = int(header.get("HEIGHT", "1") or 1)
        points = int(header.get("POINTS", str(width * height)))
        sizes = [int(x) for x in header.get("SIZE", "").split()]
        counts = [int(x) for x in header.get("COUNT", "").split()] or [1] * len(sizes)
    except ValueError:
        raise _unreadable(path, what, "its PCD header has a non-integer WIDTH, HEIGHT, POINTS, "
                          "SIZE or COUNT") from None  # fmt: skip
    if points > 0 and not {"x", "y", "z"} <= set(header.get("FIELDS", "").split()):
        raise _unreadable(path, what, f"its PCD FIELDS '{header.get('FIELDS', '')}' have no x y z")
    stride = sum(s * c for s, c in zip(sizes, counts, strict=False))
    data = header["DATA"].lower()
    have = path.stat().st_size - data_offset
    if data == "ascii":
        lines = _count_lines(path, data_offset)
        if lines < points:
            raise _unreadable(
                path,
                what,
                f"truncated: {lines} data lines where its header declares {points} points",
            )
    elif data == "binary":
        if have < points * stride:
            raise _unreadable(
                path, what,
                f"truncated: {have} bytes of binary data where its header declares {points} "
                f"points of {stride} bytes ({points * stride} bytes)",
            )  # fmt: skip
    elif data == "binary_compressed":
        if points > 0:
            if len(compressed_sizes) < 8:
                raise _unreadable(path, what, "truncated: its compressed data block is missing")
            compressed, _ = struct.unpack("<II", compressed_sizes)
            if have - 8 < compressed:
                raise _unreadable(
                    path, what,
                    f"truncated: {have - 8} bytes of compressed data where its block "
                    f"declares {compressed}",
                )  # fmt: skip
    else:
        raise _unreadable(path, what, f"unknown PCD DATA type '{header['DATA']}'")
    viewpoint = None
    if "VIEWPOINT" in header:
        try:
            viewpoint = np.array([float(x) for x in header["VIEWPOINT"].split()])
        except ValueError:
            viewpoint = np.zeros(0)
        if viewpoint.shape != (7,) or not np.isfinite(viewpoint).all():
            raise _unreadable(path, what, f"its PCD VIEWPOINT '{header['VIEWPOINT']}' is not "
                              "7 numbers (tx ty tz qw qx qy qz)")  # fmt: skip
    return _PcdLayout(points, width, height, viewpoint)


def _read_open3d_points(path: Path) -> np.ndarray:
    import open3d as o3d

    # Open3D's warnings (on stdout) would only repeat less clearly what the checks here say.
    with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
        pcd = o3d.io.read_point_cloud(
            str(path), remove_nan_points=False, remove_infinite_points=False
        )
    return np.asarray(pcd.points)


def _read_cloud_file(path: Path, what: str):
    """(points as read, NaNs and all; the organised grid or None; a PCD's VIEWPOINT or None)
    of a cloud file."""
    ext = path.suffix.lower()
    if ext in (".xyz", ".pts", ".txt"):
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)  # "input contained no data"
                P = np.loadtxt(path, comments="#", usecols=(0, 1, 2), ndmin=2)
        except (ValueError, IndexError) as exc:
            why = " ".join(str(exc).split())
            raise _unreadable(path, what, f"not x y z text ({why})") from exc
        return P, None, None
    if ext == ".ply":
        counts = _ply_element_counts(path, what)
        P = _read_open3d_points(path)
        if len(P) != counts.get("vertex", 0):
            raise _unreadable(
                path, what,
                f"Open3D read {len(P)} of the {counts.get('vertex', 0)} vertices its header declares",
            )  # fmt: skip
        return P, None, None
    if ext == ".pcd":
        layout = _pcd_layout(path, what)
        P = _read_open3d_points(path)
        if len(P) != layout.points:
            raise _unreadable(
                path,
                what,
                f"Open3D read {len(P)} of the {layout.points} points its header declares",
            )
        grid = None
        if layout.height > 1 and layout.width * layout.height == len(P):
            grid = P.reshape(layout.height, layout.width, 3).copy()
        return P, grid, layout.viewpoint
    if ext == ".xyzn":
        P = _read_open3d_points(path)
        if len(P) == 0 and path.read_bytes().strip():
            raise _unreadable(path, what, "no 'x y z nx ny nz' lines Open3D could read")
        return P, None, None
    raise InputDataError(f"unknown {what} extension '{path.suffix}' of {path}; use PLY, PCD or XYZ")


def load_scene(path, *, units: UnitCheckParams | None = None) -> SceneCloud:
    """Read a scene cloud file (PLY, PCD, XYZ) in metres; keeps an organised PCD's grid."""
    path = Path(path)
    _require_file(path, "scene cloud")
    P, grid, viewpoint = _read_cloud_file(path, "scene cloud")
    points = check_cloud(P, f"scene cloud {path.name}", units)
    return SceneCloud(points, grid, str(path), viewpoint)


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


def _check_mesh(surface: TriangleSurface, name: str, units: UnitCheckParams) -> None:
    """Raises InputDataError when a model mesh has no faces, non-finite vertices, or
    implausible coordinates."""
    if len(surface.triangles) == 0:
        raise InputDataError(f"{name} has no faces; export it with triangles or pass a cloud")
    bad = int((~np.isfinite(surface.vertices).all(axis=1)).sum())
    if bad:
        raise InputDataError(
            f"{name} has {bad} non-finite vertices (of {len(surface.vertices)}); "
            "fix the mesh export"
        )
    check_cloud(surface.vertices, name, units)
    V, T = surface.vertices, surface.triangles
    if not np.cross(V[T[:, 1]] - V[T[:, 0]], V[T[:, 2]] - V[T[:, 0]]).any():
        raise InputDataError(f"{name} has only degenerate (zero-area) faces; export the surface")


def _check_model_cloud(points: np.ndarray, name: str, units: UnitCheckParams) -> np.ndarray:
    P = check_cloud(points, name, units)
    if not np.ptp(P, axis=0).any():
        raise InputDataError(
            f"{name} has all its {len(P)} points at one place; a model needs its surface"
        )
    return P


def _obj_line_counts(path: Path) -> tuple[int, int]:
    """Numbers of vertex ('v') and face ('f') lines of an OBJ file."""
    n_v = n_f = 0
    with open(path, "rb") as f:
        for line in f:
            words = line.split(maxsplit=1)
            n_v += words[:1] == [b"v"]
            n_f += words[:1] == [b"f"]
    return n_v, n_f


def load_model(model, *, params: ModelParams | None = None) -> ModelCloud:
    """The model cloud K_q from a mesh/cloud file, a TriangleSurface, or an (M, 3) array."""
    import open3d as o3d

    params = params or ModelParams()
    if isinstance(model, TriangleSurface):
        _check_mesh(model, "model mesh", params.units)
        P, N = sample_surface(model, params)
        return ModelCloud(P, N, model, "TriangleSurface")
    if not isinstance(model, (str, Path)):
        P = _check_model_cloud(model, "model cloud", params.units)
        return ModelCloud(P, None, None, "array")
    path = Path(model)
    _require_file(path, "model")
    ext = path.suffix.lower()
    if ext not in MESH_EXTENSIONS + CLOUD_EXTENSIONS:
        raise InputDataError(
            f"unknown model extension '{path.suffix}' of {path}; use OBJ, STL, PLY, PCD or XYZ"
        )
    counts = _ply_element_counts(path, "model") if ext == ".ply" else {}
    if ext in MESH_EXTENSIONS and (ext != ".ply" or counts.get("face", 0) > 0):
        with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
            mesh = o3d.io.read_triangle_mesh(str(path))
        V, T = np.asarray(mesh.vertices), np.asarray(mesh.triangles)
        if ext == ".ply" and (len(V) != counts.get("vertex", 0) or len(T) == 0):
            raise _unreadable(
                path, "model",
                f"Open3D read {len(V)} vertices and {len(T)} triangles where its header "
                f"declares {counts.get('vertex', 0)} vertex, {counts['face']} face",
            )  # fmt: skip
        if len(T) == 0:
            if ext == ".obj":
                n_v, n_f = _obj_line_counts(path)
                if n_v == 0:
                    raise _unreadable(path, "model", "not an OBJ mesh (no 'v' vertex lines)")
                if n_f > 0:
                    raise _unreadable(
                        path, "model", f"Open3D read no mesh from its {n_v} 'v' and {n_f} 'f' lines"
                    )
            elif len(V) == 0:
                raise _unreadable(
                    path,
                    "model",
                    f"Open3D read no mesh from it (not a valid {ext[1:].upper()} file)",
                )
        surface = TriangleSurface(V, T.reshape(-1, 3), "O")
        _check_mesh(surface, f"model mesh {path.name}", params.units)
        P, N = sample_surface(surface, params)
        return ModelCloud(P, N, surface, str(path))
    P, _, _ = _read_cloud_file(path, "model")  # a PLY without faces is a cloud
    points = _check_model_cloud(P, f"model cloud {path.name}", params.units)
    return ModelCloud(points, None, None, str(path))
