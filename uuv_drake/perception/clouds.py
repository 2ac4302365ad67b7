"""Point clouds and rigid transforms as NumPy arrays: the small helpers that
segmentation, symmetry and registration share (no Drake; Open3D only where named).

Clouds are (N, 3) float arrays in metres; a transform X is a 4×4 homogeneous matrix;
rotations are (3, 3) or stacks (N, 3, 3).
"""

import numpy as np

from uuv_drake.errors import InputDataError

__all__ = [
    "axis_angle_matrix",
    "finite_points",
    "first_per_voxel",
    "homogeneous",
    "invert_homogeneous",
    "model_diameter",
    "open3d_cloud",
    "principal_extents",
    "quaternions_to_matrices",
    "stride_subsample",
    "thin_per_voxel",
    "unit",
    "voxel_down",
]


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
    P = P[np.isfinite(P).all(axis=1)]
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
    """Indices of the first point in each occupied voxel (1-D keys: much faster than rows)."""
    keys = np.floor(points / voxel_m).astype(np.int64)
    keys -= keys.min(axis=0)
    span = keys.max(axis=0) + 1
    flat = (keys[:, 0] * span[1] + keys[:, 1]) * span[2] + keys[:, 2]
    _, first = np.unique(flat, return_index=True)
    return first


def thin_per_voxel(points: np.ndarray, voxel_m: float) -> np.ndarray:
    """One measured point per voxel (not the voxel centroid: centroids round off edges and
    rims, which biases the pose where an edge is what fixes it)."""
    return points[first_per_voxel(points, voxel_m)]


def model_diameter(model_points: np.ndarray) -> float:
    """Bounding-box diagonal of the model [m]."""
    P = np.asarray(model_points)
    return float(np.linalg.norm(P.max(axis=0) - P.min(axis=0)))


def principal_extents(points: np.ndarray) -> np.ndarray:
    """Extents of the cloud along its principal axes, largest first [m]."""
    P = np.asarray(points) - np.mean(points, axis=0)
    _, _, Vt = np.linalg.svd(P, full_matrices=False)
    Q = P @ Vt.T
    return np.sort(Q.max(axis=0) - Q.min(axis=0))[::-1]


