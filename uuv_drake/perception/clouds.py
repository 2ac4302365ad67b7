"""Point clouds and rigid transforms as NumPy arrays: the small helpers that
segmentation, symmetry and registration share (no Drake; Open3D only where named).

Clouds are (N, 3) float arrays in metres; a transform X is a 4×4 homogeneous matrix;
rotations are (3, 3) or stacks (N, 3, 3).
"""

import time

import numpy as np

from uuv_drake.errors import InputDataError

__all__ = [
    "CameraPixels",
    "Laps",
    "NearestGrid",
    "axis_angle_matrix",
    "batch_icp",
    "camera_pixels",
    "column_bounds",
    "finite_points",
    "first_per_voxel",
    "homogeneous",
    "invert_homogeneous",
    "model_diameter",
    "open3d_cloud",
    "pca_normals",
    "principal_extents",
    "quaternions_to_matrices",
    "stride_subsample",
    "thin_per_voxel",
    "unit",
    "voxel_down",
    "zbuffer_front",
]


class Laps:
    """Wall time of the named steps of a computation [ms], each lap from the previous one
    (the breakdown of a stage's ``stage_ms``); a name met again adds up."""

    def __init__(self):
        self.ms: dict[str, float] = {}
        self._t = time.perf_counter()

    def __call__(self, name: str) -> None:
        now = time.perf_counter()
        self.ms[name] = self.ms.get(name, 0.0) + 1e3 * (now - self._t)
        self._t = now


def column_bounds(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(min, max) of each column of an (N, d) array: the values of ``min(axis=0)`` and
    ``max(axis=0)``, column by column, which is 20–30× faster (NumPy reduces an (N, 3)
    array over its long axis a short row at a time)."""
    P = np.asarray(points)
    columns = [P[:, k] for k in range(P.shape[1])]
    return np.array([c.min() for c in columns]), np.array([c.max() for c in columns])


def unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def axis_angle_matrix(axis: np.ndarray, angle: float) -> np.ndarray:
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1.0 - np.cos(angle)) * K @ K


def quaternions_to_matrices(q: np.ndarray) -> np.ndarray:
    """(N, 4) unit quaternions [w, x, y, z] → (N, 3, 3)."""
    w, x, y, z = q.T
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def homogeneous(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    X = np.eye(4)
    X[:3, :3] = R
    X[:3, 3] = p
    return X


def invert_homogeneous(X: np.ndarray) -> np.ndarray:
    R = X[:3, :3]
    return homogeneous(R.T, -R.T @ X[:3, 3])


def finite_points(points, name: str) -> np.ndarray:
    P = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    # Column by column: an (N, 3) test reduced over its short axis costs ten times as much.
    finite = np.isfinite(P[:, 0])
    finite &= np.isfinite(P[:, 1])
    finite &= np.isfinite(P[:, 2])
    if not finite.all():  # a loaded scene is already finite: no copy then
        P = np.compress(finite, P, axis=0)  # rows by a mask: several times P[finite]'s speed
    if len(P) == 0:
        raise InputDataError(
            f"{name} has no finite points; pass a non-empty (N, 3) cloud in metres"
        )
    return P


def open3d_cloud(points: np.ndarray, normals: np.ndarray | None = None):
    import open3d as o3d

    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    if normals is not None:
        pcd.normals = o3d.utility.Vector3dVector(normals)
    return pcd


def voxel_down(points: np.ndarray, normals: np.ndarray | None, voxel_m: float):
    """Voxel downsampling: centroids for a scan; for a model with normals, one member point
    per voxel (averaging would cancel opposite normals at thin walls and edges)."""
    if normals is None:
        return np.asarray(open3d_cloud(points).voxel_down_sample(voxel_m).points), None
    first = first_per_voxel(np.asarray(points), voxel_m)
    return np.asarray(points)[first], np.asarray(normals)[first]


def stride_subsample(points: np.ndarray, max_points: int) -> np.ndarray:
    """Every k-th point, so that at most max_points remain."""
    k = max(1, int(np.ceil(len(points) / max_points)))
    return points[::k]


def first_per_voxel(points: np.ndarray, voxel_m: float) -> np.ndarray:
    """Indices of the first point in each occupied voxel, in the order of the voxels' keys
    (1-D keys: much faster than rows)."""
    keys = np.floor(points / voxel_m).astype(np.int64)
    low, high = column_bounds(keys)
    keys -= low
    span = high - low + 1
    flat = (keys[:, 0] * span[1] + keys[:, 1]) * span[2] + keys[:, 2]
    bits = max(1, (len(flat) - 1).bit_length())
    if int(span[0]) * int(span[1]) * int(span[2]) >= 1 << (62 - bits):
        return np.unique(flat, return_index=True)[1]
    # Each key with its point's index in the low bits, sorted: a voxel's first point heads
    # its run. np.sort of int64 is SIMD, ~10x np.unique's stable argsort here.
    packed = np.sort((flat << bits) | np.arange(len(flat)))
    key = packed >> bits
    heads = np.empty(len(packed), bool)
    heads[:1] = True
    np.not_equal(key[1:], key[:-1], out=heads[1:])
    return packed[heads] & ((1 << bits) - 1)


def thin_per_voxel(points: np.ndarray, voxel_m: float) -> np.ndarray:
    """One measured point per voxel (not the voxel centroid: centroids round off edges and
    rims, which biases the pose where an edge is what fixes it)."""
    return points[first_per_voxel(points, voxel_m)]


def pca_normals(points: np.ndarray, queries, k: int) -> list[np.ndarray]:
    """Unit normals at each array of ``queries`` by PCA over its k nearest ``points``, signed
    away from the points' centroid (the sign is a guess for an open scan)."""
    import open3d as o3d
    from scipy.spatial import cKDTree

    tree = None
    center = points.mean(axis=0)
    out = []
    for Q in queries:
        if Q is points:
            # At the points themselves Open3D's estimate_normals does the same (k nearest,
            # the point included; the covariance's smallest axis) about 3× faster.
            pcd = open3d_cloud(points)
            pcd.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(min(k, len(points))))
            N = np.asarray(pcd.normals).copy()
        else:
            if tree is None:
                tree = cKDTree(points)
            _, idx = tree.query(Q, k=min(k, len(points)))
            nbrs = points[idx.reshape(len(Q), -1)]
            d = nbrs - nbrs.mean(axis=1, keepdims=True)
            _, vecs = np.linalg.eigh(d.transpose(0, 2, 1) @ d)
            N = vecs[:, :, 0]
        N[np.einsum("ij,ij->i", N, Q - center) < 0] *= -1
        out.append(N)
    return out


def model_diameter(model_points: np.ndarray) -> float:
    """Bounding-box diagonal of the model [m]."""
    P = np.asarray(model_points)
    low, high = column_bounds(P)
    return float(np.linalg.norm(high - low))


def principal_extents(points: np.ndarray) -> np.ndarray:
    """Extents of the cloud along its principal axes, largest first [m]."""
    P = np.asarray(points) - np.mean(points, axis=0)
    _, _, Vt = np.linalg.svd(P, full_matrices=False)
    Q = P @ Vt.T
    low, high = column_bounds(Q)
    return np.sort(high - low)[::-1]




class CameraPixels:
    """A cloud binned into the pixels of a virtual camera at S looking at its centroid.

    ``flat`` (N,) pixel index of each point, ``shape`` (rows, cols), ``range_m`` (N,) the
    distance from S, ``pixel_rad`` the pixels' angular size, ``front`` the mask of the
    input points in front of the camera (the others are not binned).
    """

    def __init__(self, points: np.ndarray, camera_position: np.ndarray, pixel_rad: float | None,
                 points_per_pixel: float):
        from scipy.spatial import cKDTree

        P = np.asarray(points, dtype=np.float64)
        S = np.asarray(camera_position, dtype=float).reshape(3)
        z_axis = unit(P.mean(axis=0) - S)
        x_axis = unit(np.cross([0.0, 1.0, 0.0] if abs(z_axis[1]) < 0.9 else [1.0, 0.0, 0.0],
                               z_axis))  # fmt: skip
        L = (P - S) @ np.stack([x_axis, np.cross(z_axis, x_axis), z_axis], 1)
        self.front = L[:, 2] > 0
        L = L[self.front]
        image = L[:, :2] / L[:, 2:]  # tangent-plane coordinates [rad]
        if pixel_rad is None:
            # The image density from the distance to the k-th neighbour (k ≈ π r_k² ρ): right
            # for a scan's grid-like sampling and a mesh's random one alike.
            # Both on an even subsample (its density is the cloud's × its fraction q).
            stride = max(1, len(image) // _DENSITY_SAMPLE)
            sample = image[::stride]
            k = min(_DENSITY_NEIGHBOURS, len(sample) - 1)
            r_k = cKDTree(sample).query(sample, k=k + 1)[0][:, k]
            area_per_point = np.pi * float(np.median(r_k)) ** 2 / k * len(sample) / len(image)
            pixel_rad = float(np.sqrt(points_per_pixel * area_per_point))
        uv = np.floor(image / pixel_rad).astype(np.int64)
        uv -= column_bounds(uv)[0]
        self.shape = (int(uv[:, 1].max()) + 1, int(uv[:, 0].max()) + 1)
        self.flat = uv[:, 1] * self.shape[1] + uv[:, 0]
        self.range_m = np.linalg.norm(L, axis=1)
        self.pixel_rad = float(pixel_rad)


_DENSITY_SAMPLE = 3000
"""Points whose neighbour distances give a cloud's image density."""
_DENSITY_NEIGHBOURS = 6


def camera_pixels(points, camera_position, pixel_rad=None, points_per_pixel: float = 3.0):
    """``CameraPixels`` of a cloud: pixel_rad default the size at which a pixel holds
    points_per_pixel of the cloud's points on average."""
    return CameraPixels(points, camera_position, pixel_rad, points_per_pixel)


def zbuffer_front(pixels: CameraPixels, depth_pixels: float, splat_pixels: int = 1
                  ) -> np.ndarray:
    """Mask (over the binned points) of those within depth_pixels pixel footprints behind
    the nearest point at their pixel: what the camera sees of a cloud (a z-buffer).

    Each point is splatted over the (2 splat_pixels + 1)² pixels around its own, so that a
    front surface sampled sparser than the pixels still covers them all: a back point whose
    pixel no front point fell into is hidden all the same.
    """
    rows, cols = pixels.shape
    r, c = np.divmod(pixels.flat, cols)
    nearest = np.full(rows * cols, np.inf)
    for dr in range(-splat_pixels, splat_pixels + 1):
        for dc in range(-splat_pixels, splat_pixels + 1):
            rr, cc = r + dr, c + dc
            inside = (rr >= 0) & (rr < rows) & (cc >= 0) & (cc < cols)
            np.minimum.at(nearest, rr[inside] * cols + cc[inside], pixels.range_m[inside])
    slack = depth_pixels * pixels.pixel_rad * pixels.range_m
    return pixels.range_m <= nearest[pixels.flat] + slack


class NearestGrid:
    """Nearest-point look-up on a voxel grid: a discrete distance field of a fixed cloud.

    Every cell of a grid of ``cell_m`` over the cloud's box (widened by ``margin_m``) holds
    the index of a cloud point in the occupied cell nearest to it (SciPy's Euclidean
    distance transform), so a query is one array look-up instead of a KD-tree descent
    (about 2 µs a point here).  The point found is within about one cell diagonal of the
    true nearest one: enough for the coarse ICP's correspondences, whose point-to-plane
    residual uses the found point's tangent plane.  ``query`` mimics ``cKDTree.query``:
    (distance to the point found, its index), inf and ``len(points)`` beyond
    ``distance_upper_bound`` or outside the grid.
    """

    def __init__(self, points: np.ndarray, cell_m: float, margin_m: float):
        from scipy import ndimage

        self.points = np.asarray(points, dtype=np.float64)
        self.cell_m = float(cell_m)
        low, high = column_bounds(self.points)
        self.origin = low - margin_m
        self.shape = np.ceil((high + margin_m - self.origin) / cell_m
                             ).astype(np.int64) + 1  # fmt: skip
        cells = np.floor((self.points - self.origin) / cell_m).astype(np.int64)
        owner = np.full(tuple(self.shape), -1, dtype=np.int64)
        owner[tuple(cells.T)] = np.arange(len(self.points))
        nearest_cell = ndimage.distance_transform_edt(
            owner < 0, return_distances=False, return_indices=True
        )
        self.nearest = owner[tuple(nearest_cell)].ravel()

    def query(self, Y: np.ndarray, distance_upper_bound: float = np.inf):
        Y = np.asarray(Y, dtype=np.float64)
        cells = ((Y - self.origin) * (1.0 / self.cell_m)).astype(np.int64)
        # Negative cells wrap to huge unsigned ones: one comparison tests both bounds
        # (truncation toward zero puts -1 < x < 0 in cell 0, a margin cell: harmless).
        # Column by column: an (N, 3) test reduced over its short axis is several times slower.
        wrapped, shape = cells.view(np.uint64), self.shape.astype(np.uint64)
        inside = wrapped[..., 0] < shape[0]
        inside &= wrapped[..., 1] < shape[1]
        inside &= wrapped[..., 2] < shape[2]
        flat = (cells[..., 0] * self.shape[1] + cells[..., 1]) * self.shape[2] + cells[..., 2]
        idx = self.nearest[np.where(inside, flat, 0)]
        gap = Y - np.take(self.points, idx, axis=0)  # rows: np.take, 4x points[idx]'s speed
        d = np.sqrt(np.einsum("...i,...i->...", gap, gap))
        far = ~inside | (d > distance_upper_bound)
        d[far] = np.inf
        idx[far] = len(self.points)
        return d, idx


def batch_icp(
    source: np.ndarray,
    target: np.ndarray,
    target_normals: np.ndarray,
    X_init: np.ndarray,
    max_correspondence_m: float,
    *,
    iterations: int,
    tree=None,
    keep_after: int | None = None,
    keep: int | None = None,
):
    """Point-to-plane ICP from many initial poses at once (NumPy, one KD-tree).

    source (N, 3), target (M, 3) with unit normals; X_init (S, 4, 4) maps source into
    target coordinates.  Each iteration pairs every moved source point with its nearest
    target point within max_correspondence_m and solves the linearised point-to-plane
    least squares (Open3D's ``TransformationEstimationPointToPlane``) for each start.
    With keep_after and keep only the ``keep`` fittest starts go on after ``keep_after``
    iterations (the others keep their pose: early rejection of hopeless starts).
    ``tree``: the target's nearest-point search (a ``cKDTree``, or a ``NearestGrid``, which
    is faster and approximate), default a KD-tree built here.
    Returns (X (S, 4, 4), fitness (S,), inlier RMSE (S,)), scored at max_correspondence_m;
    NaN fitness and RMSE for the starts dropped.
    """
    from scipy.spatial import cKDTree

    tree = tree if tree is not None else cKDTree(target)
    X = np.array(X_init, dtype=np.float64, copy=True)
    # The rotation is linearised about the target's centroid, not its frame's origin: a
    # model frame far from the object would turn each step's rotation into a large shift.
    c = target.mean(axis=0)
    active = np.arange(len(X))
    for it in range(iterations + 1):
        Y = source @ X[active, :3, :3].transpose(0, 2, 1) + X[active, None, :3, 3]
        d, idx = tree.query(Y.reshape(-1, 3), distance_upper_bound=max_correspondence_m)
        d, idx = d.reshape(len(active), -1), idx.reshape(len(active), -1)
        ok = np.isfinite(d)
        fitness = ok.mean(axis=1)
        if it == iterations:
            break
        if keep_after is not None and keep is not None and it == keep_after and len(active) > keep:
            best = np.argsort(-fitness, kind="stable")[:keep]
            active, Y, idx, ok = active[best], Y[best], idx[best], ok[best]
        idx = np.where(ok, idx, 0)
        # Rows by np.take (4x the speed of target[idx]); an unpaired point weighs nothing.
        n = np.take(target_normals, idx, axis=0) * ok[..., None]
        r = np.einsum("sni,sni->sn", Y - np.take(target, idx, axis=0), n)
        # A = [(Y − c) × n, n], the cross product by components (np.cross costs 3× this).
        p = Y - c
        A = np.empty(Y.shape[:-1] + (6,))
        A[..., 0] = p[..., 1] * n[..., 2] - p[..., 2] * n[..., 1]
        A[..., 1] = p[..., 2] * n[..., 0] - p[..., 0] * n[..., 2]
        A[..., 2] = p[..., 0] * n[..., 1] - p[..., 1] * n[..., 0]
        A[..., 3:] = n
        At = A.transpose(0, 2, 1)
        H = At @ A + 1e-12 * np.eye(6)
        xi = np.linalg.solve(H, -(At @ r[..., None]))[..., 0]
        X[active] = _twist_to_transform(xi, c) @ X[active]
    final = np.full(len(X), np.nan)
    rmse = np.full(len(X), np.nan)
    final[active] = fitness
    with np.errstate(invalid="ignore"):
        rmse[active] = np.sqrt(np.nanmean(np.where(ok, d, np.nan) ** 2, axis=1))
    return X, final, rmse


def _twist_to_transform(xi: np.ndarray, center: np.ndarray) -> np.ndarray:
    """(S, 6) [ω, v] → (S, 4, 4): rotation exp(ω×) about center (Rodrigues), then shift v."""
    w, v = xi[:, :3], xi[:, 3:]
    angle = np.linalg.norm(w, axis=1)
    axis = w / np.where(angle > 0, angle, 1.0)[:, None]
    K = np.zeros((len(xi), 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -axis[:, 2], axis[:, 1], -axis[:, 0]
    K -= K.transpose(0, 2, 1)
    R = (np.eye(3) + np.sin(angle)[:, None, None] * K
         + (1.0 - np.cos(angle))[:, None, None] * (K @ K))  # fmt: skip
    T = np.tile(np.eye(4), (len(xi), 1, 1))
    T[:, :3, :3] = R
    T[:, :3, 3] = center + v - R @ center
    return T
