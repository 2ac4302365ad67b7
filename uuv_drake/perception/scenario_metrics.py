"""Identification metrics of a run (DESIGN.md ``identification`` block) and scene export.

Errors are against the simulation's ground truth: the true object pose from the plant,
never the identifier's own estimate of itself.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform

from uuv_drake.perception.symmetry import Symmetry, rotation_error_deg


def identification_block(
    result, X_WO_true: RigidTransform, X_WC: RigidTransform, symmetry: Symmetry | None = None
) -> dict:
    """The ``identification`` block of metrics.json for one identification.

    result: an ``identifier.IdentificationResult`` (or None: not identified yet).
    X_WO_true: the object's true pose in W (plant ground truth).
    X_WC: the camera pose the identifier used to put its X_CO into W.
    symmetry: the object's declared symmetry; the rotation error is taken modulo it.

    Keys: accepted, position_error_mm (|p_WO_identified − p_WO_true|), rotation_error_deg
    (modulo symmetry), range_m (true camera–object distance), Q_mm, time_ms; plus found,
    fitness, reason. Errors are null when nothing was found.
    """
    range_m = float(np.linalg.norm((X_WC.inverse() @ X_WO_true).translation()))
    if result is None or not result.found:
        return {
            "accepted": False, "position_error_mm": None, "rotation_error_deg": None,
            "range_m": range_m, "Q_mm": None,
            "time_ms": None if result is None else float(result.time_ms),
            "found": False, "fitness": None,
            "reason": "not identified yet" if result is None else result.reason,
        }  # fmt: skip
    X_WO = X_WC @ result.X_CO
    position_error_m = float(np.linalg.norm(X_WO.translation() - X_WO_true.translation()))
    rotation_error = float(rotation_error_deg(
        X_WO.rotation().matrix(), X_WO_true.rotation().matrix(), symmetry
    ))  # fmt: skip
    return {
        "accepted": bool(result.accepted),
        "position_error_mm": 1e3 * position_error_m,
        "rotation_error_deg": rotation_error,
        "range_m": range_m,
        "Q_mm": 1e3 * float(result.Q_m) if np.isfinite(result.Q_m) else None,
        "time_ms": float(result.time_ms),
        "found": True,
        "fitness": float(result.fitness),
        "reason": result.reason,
    }


def export_scene(out_dir, cloud_C: np.ndarray, model_mesh) -> tuple[Path, Path]:
    """Write ``model.obj`` (model mesh, object frame) and ``scene.ply`` + ``scene.pcd``.

    cloud_C: the camera's organised cloud (H, W, 3) in C [m] with NaNs. ``scene.ply`` holds
    its finite points; ``scene.pcd`` keeps the organised H×W grid (NaNs included).
    model_mesh: (vertices, triangles) or a TriangleSurface in the object frame [m].
    Then ``uuv-drake identify --model model.obj --scene scene.ply`` identifies it, and the
    pose it prints is X_CO (object in camera frame). Returns (model path, scene PLY path).
    """
    import open3d as o3d

    from uuv_drake.plant.objects import write_obj

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if hasattr(model_mesh, "vertices"):
        vertices, triangles = model_mesh.vertices, model_mesh.triangles
    else:
        vertices, triangles = model_mesh
    model_path = write_obj(out / "model.obj", vertices, triangles)
    grid = np.asarray(cloud_C, dtype=np.float64)
    points = grid.reshape(-1, 3)
    finite = np.isfinite(points).all(axis=1)
    scene_path = out / "scene.ply"
    o3d.io.write_point_cloud(
        str(scene_path), o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points[finite]))
    )
    _write_organised_pcd(out / "scene.pcd", grid)
    return model_path, scene_path


def _write_organised_pcd(path: Path, grid: np.ndarray) -> None:
    """Binary PCD v0.7 keeping the H×W organisation (NaN points kept as NaN)."""
    H, W, _ = grid.shape
    header = (
        "# .PCD v0.7 - uuv_drake stereo cloud, camera frame C, metres\n"
        "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
        f"WIDTH {W}\nHEIGHT {H}\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {H * W}\nDATA binary\n"
    )
    with open(path, "wb") as f:
        f.write(header.encode("ascii"))
        f.write(np.ascontiguousarray(grid.reshape(-1, 3), dtype="<f4").tobytes())
