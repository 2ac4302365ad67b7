"""Segmentation: the known object cut out of a scene cloud (the paper's first step).

The dominant plane (seabed, table) is removed when it is larger than the object, the
rest is clustered (DBSCAN on a coarse voxel grid), and the cluster whose principal
extents match the model's is taken, with the fine points around it. Parameters are
those of ``RegistrationParams`` (its segmentation block). No Drake.
"""

import dataclasses

import numpy as np

from uuv_drake.errors import IdentificationError
from uuv_drake.perception.clouds import (
    finite_points,
    open3d_cloud,
    principal_extents,
    stride_subsample,
    voxel_down,
)
from uuv_drake.perception.registration import RegistrationParams

__all__ = ["SegmentationResult", "segment_object"]


@dataclasses.dataclass
class SegmentationResult:
    """The object's points cut out of a scene cloud."""

    points: np.ndarray
    """(K, 3) object points at the fine voxel resolution [m]."""
    plane: np.ndarray | None
    """Removed plane (a, b, c, d), ax + by + cz + d = 0, or None when no dominant plane."""
    n_clusters: int
    size_ratio: np.ndarray
    """The chosen cluster's two largest extents over the model's."""


def segment_object(
    scene_points: np.ndarray,
    model_extent: np.ndarray,
    params: RegistrationParams | None = None,
) -> SegmentationResult:
    """Cut the object out of a scene: drop the dominant plane, cluster, pick by size.

    model_extent: the model's principal extents (``principal_extents(model)``), largest first.
    Raises IdentificationError when no cluster is the model's size.
    """
    import open3d as o3d

    params = params or RegistrationParams()
    P = stride_subsample(finite_points(scene_points, "scene cloud"), params.segmentation_max_points)
    model_extent = np.sort(np.asarray(model_extent, dtype=float))[::-1]
    diameter = float(np.linalg.norm(model_extent))
    coarse_voxel = params.coarse_voxel_fraction * diameter
    fine, _ = voxel_down(P, None, params.fine_voxel_m)
    coarse = open3d_cloud(fine).voxel_down_sample(coarse_voxel)
    C = np.asarray(coarse.points)
    if len(C) < params.dbscan_min_points:
        raise IdentificationError(
            "scene cloud too sparse to hold the object; scan closer or denser"
        )

    plane = None
    keep = np.ones(len(C), bool)
    if len(C) >= 3:
        o3d.utility.random.seed(params.seed)
        plane_model, inliers = coarse.segment_plane(
            distance_threshold=max(params.plane_distance_m, coarse_voxel / 2.0),
            ransac_n=3,
            num_iterations=params.plane_ransac_iterations,
        )
        inliers = np.asarray(inliers)
        if len(inliers) >= 3 and np.linalg.norm(np.ptp(C[inliers], axis=0)) > (
            params.min_plane_extent_factor * diameter
        ):
            plane = np.asarray(plane_model)
            keep[inliers] = False
    C_obj = C[keep]
    if len(C_obj) < params.dbscan_min_points:
        raise IdentificationError("no object above the dominant plane; check the scene and model")
    labels = np.asarray(
        open3d_cloud(C_obj).cluster_dbscan(
            eps=params.dbscan_eps_voxels * coarse_voxel, min_points=params.dbscan_min_points
        )
    )
    n_clusters = int(labels.max()) + 1 if len(labels) else 0
    best, best_score, best_ratio = None, np.inf, None
    for k in range(n_clusters):
        members = C_obj[labels == k]
        if len(members) < params.dbscan_min_points:
            continue
        ratio = principal_extents(members)[:2] / model_extent[:2]
        if np.any(ratio < params.min_size_ratio) or np.any(ratio > params.max_size_ratio):
            continue
        score = float(np.sum(np.abs(np.log(ratio))))
        if score < best_score:
            best, best_score, best_ratio = members, score, ratio
    if best is None:
        raise IdentificationError(
            f"no cluster of the model's size among {n_clusters}; check the model or scan range"
        )
    # Fine points near the chosen coarse cluster (and off the plane) are the object.
    from scipy.spatial import cKDTree

    dist, _ = cKDTree(best).query(
        fine, distance_upper_bound=params.crop_margin_voxels * coarse_voxel
    )
    mask = np.isfinite(dist)
    if plane is not None:
        mask &= np.abs(fine @ plane[:3] + plane[3]) > max(params.plane_distance_m, coarse_voxel / 2)
    return SegmentationResult(fine[mask], plane, n_clusters, best_ratio)


