"""Small geometric types and rotation helpers shared by perception, planning and control."""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np


@dataclasses.dataclass(frozen=True, eq=False)
class TriangleSurface:
    """A triangulated surface: the scanned object (from the organised cloud) or a model.

    vertices (N, 3) float64 [m], triangles (M, 3) int32 indices into vertices,
    expressed in the frame named by ``frame`` (e.g. "W" or "C").
    """

    vertices: np.ndarray
    triangles: np.ndarray
    frame: str = "W"

    def __post_init__(self) -> None:
        object.__setattr__(self, "vertices", np.ascontiguousarray(self.vertices, dtype=np.float64))
        object.__setattr__(self, "triangles", np.ascontiguousarray(self.triangles, dtype=np.int32))

    @functools.cached_property
    def raycasting_scene(self):
        """Open3D ``RaycastingScene`` holding this surface (built once, lazily)."""
        import open3d as o3d

        scene = o3d.t.geometry.RaycastingScene()
        scene.add_triangles(
            o3d.core.Tensor(self.vertices.astype(np.float32)),
            o3d.core.Tensor(self.triangles.astype(np.uint32)),
        )
        return scene

    def cast(self, origins: np.ndarray, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Cast rays; returns (t_hit (K,) [m along unit direction, inf on miss], normals (K, 3))."""
        import open3d as o3d

        directions = np.asarray(directions, dtype=np.float64)
        directions = directions / np.linalg.norm(directions, axis=-1, keepdims=True)
        rays = np.hstack([np.asarray(origins, dtype=np.float64), directions]).astype(np.float32)
        hits = self.raycasting_scene.cast_rays(o3d.core.Tensor(rays))
        return hits["t_hit"].numpy().astype(np.float64), hits["primitive_normals"].numpy().astype(
            np.float64
        )

    def transformed(self, X, frame: str) -> TriangleSurface:
        """This surface under the rigid transform X (a Drake RigidTransform or 4×4)."""
        T = X.GetAsMatrix4() if hasattr(X, "GetAsMatrix4") else np.asarray(X)
        v = self.vertices @ T[:3, :3].T + T[:3, 3]
        return TriangleSurface(v, self.triangles, frame)

    def to_open3d(self):
        """Legacy ``open3d.geometry.TriangleMesh`` copy of this surface."""
        import open3d as o3d

        mesh = o3d.geometry.TriangleMesh(
            o3d.utility.Vector3dVector(self.vertices), o3d.utility.Vector3iVector(self.triangles)
        )
        mesh.compute_vertex_normals()
        return mesh


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b of two 3-vectors, in scalar arithmetic (np.cross's axis handling costs
    several times the product itself at this size)."""
    a0, a1, a2 = float(a[0]), float(a[1]), float(a[2])
    b0, b1, b2 = float(b[0]), float(b[1]), float(b[2])
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def so3_exp(w: np.ndarray) -> np.ndarray:
    """Rotation matrix exp([w]×) of a rotation vector w (3,) (Rodrigues).

    In scalar arithmetic: the controllers call it several times per 1 ms step, and
    numpy's per-call overhead on 3-vectors was most of its cost."""
    x, y, z = float(w[0]), float(w[1]), float(w[2])
    angle_sq = x * x + y * y + z * z
    if angle_sq == 0.0:
        return np.eye(3)
    angle = math.sqrt(angle_sq)
    a = math.sin(angle) / angle
    half = math.sin(0.5 * angle) / angle
    b = 2.0 * half * half  # (1 − cos θ)/θ², without the cancellation at small θ
    bxy, bxz, byz = b * x * y, b * x * z, b * y * z
    return np.array([
        [1.0 - b * (y * y + z * z), bxy - a * z, bxz + a * y],
        [bxy + a * z, 1.0 - b * (x * x + z * z), byz - a * x],
        [bxz - a * y, byz + a * x, 1.0 - b * (x * x + y * y)],
    ])


def so3_log(R: np.ndarray) -> np.ndarray:
    """Rotation vector of R (3, 3), angle below π."""
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = R.tolist()
    sx, sy, sz = 0.5 * (r21 - r12), 0.5 * (r02 - r20), 0.5 * (r10 - r01)
    sin_theta = math.sqrt(sx * sx + sy * sy + sz * sz)
    if sin_theta < 1e-12:
        return np.array([sx, sy, sz])
    scale = math.atan2(sin_theta, 0.5 * (r00 + r11 + r22 - 1.0)) / sin_theta
    return np.array([sx * scale, sy * scale, sz * scale])
