"""Open3D's tutorial global registration (FPFH + RANSAC, then point-to-plane ICP): the
usual pipeline, kept for the identification benchmark's comparison only."""

import time

import numpy as np

from uuv_drake.perception.clouds import finite_points, open3d_cloud

__all__ = ["open3d_baseline_register"]


def open3d_baseline_register(
    model_points: np.ndarray,
    scene_points: np.ndarray,
    *,
    voxel_m: float = 0.02,
    fine_max_correspondence_m: float = 0.01,
    ransac_iterations: int = 100000,
    ransac_confidence: float = 0.999,
    seed: int = 0,
):
    """Open3D's tutorial global registration: FPFH + RANSAC, then point-to-plane ICP.

    For the benchmark comparison only.  Returns (X_SM 4×4, fitness, inlier_rmse_m, time_ms).
    The radii follow Open3D's tutorial: normals at 2 voxels, FPFH at 5, RANSAC distance 1.5.
    """
    import open3d as o3d

    reg = o3d.pipelines.registration
    t0 = time.perf_counter()
    o3d.utility.random.seed(seed)

    def prepare(points):
        pcd = open3d_cloud(finite_points(points, "cloud")).voxel_down_sample(voxel_m)
        pcd.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=2 * voxel_m, max_nn=30))
        fpfh = reg.compute_fpfh_feature(
            pcd, o3d.geometry.KDTreeSearchParamHybrid(radius=5 * voxel_m, max_nn=100)
        )
        return pcd, fpfh

    source, source_fpfh = prepare(model_points)
    target, target_fpfh = prepare(scene_points)
    distance = 1.5 * voxel_m
    ransac = reg.registration_ransac_based_on_feature_matching(
        source, target, source_fpfh, target_fpfh, True, distance,
        reg.TransformationEstimationPointToPoint(False), 3,
        [reg.CorrespondenceCheckerBasedOnEdgeLength(0.9),
         reg.CorrespondenceCheckerBasedOnDistance(distance)],
        reg.RANSACConvergenceCriteria(ransac_iterations, ransac_confidence),
    )  # fmt: skip
    fine_target = open3d_cloud(finite_points(scene_points, "scene cloud"))
    fine_target.estimate_normals(
        o3d.geometry.KDTreeSearchParamHybrid(radius=2 * voxel_m, max_nn=30)
    )
    result = reg.registration_icp(
        open3d_cloud(finite_points(model_points, "model cloud")), fine_target, fine_max_correspondence_m,
        ransac.transformation, reg.TransformationEstimationPointToPlane(),
    )  # fmt: skip
    return (
        np.asarray(result.transformation),
        float(result.fitness),
        float(result.inlier_rmse),
        1e3 * (time.perf_counter() - t0),
    )
