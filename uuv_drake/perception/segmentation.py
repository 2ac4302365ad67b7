"""Segmentation: the known object cut out of a scene cloud (the paper's first step).

The large planes (seabed, table, a wall behind) are removed, the rest is clustered (DBSCAN
on a coarse voxel grid), and the clusters whose principal extents match the model's are
the candidates, best match first, each with the scene's points around it at the fine
resolution. Parameters are those of ``RegistrationParams`` (its segmentation block). No
Drake.
"""

import dataclasses
import functools

import numpy as np

from uuv_drake.errors import IdentificationError
from uuv_drake.perception.clouds import (
    Laps,
    column_bounds,
    finite_points,
    open3d_cloud,
    principal_extents,
    stride_subsample,
    thin_per_voxel,
    voxel_down,
)
from uuv_drake.perception.registration import RegistrationParams, scaled_lengths

__all__ = ["SegmentationResult", "on_planes", "scene_clusters", "segment_object"]


@dataclasses.dataclass
class SegmentationResult:
    """The object's points cut out of a scene cloud."""

    points: np.ndarray
    """(K, 3) points of the best-matching cluster at the fine voxel resolution [m]."""
    plane: np.ndarray | None
    """The first (largest) removed plane (a, b, c, d), ax + by + cz + d = 0, or None."""
    n_clusters: int
    size_ratio: np.ndarray
    """The chosen cluster's two largest extents over the model's."""
    planes: list = dataclasses.field(default_factory=list)
    """Every removed plane, largest first."""
    clusters: list = dataclasses.field(default_factory=list)
    """Coarse points of each cluster of the model's size, best size match first (at most
    ``n_candidate_clusters``); ``object_points(i)`` gives the i-th at the fine resolution."""
    step_ms: dict = dataclasses.field(default_factory=dict)
    """Wall time of its steps [ms]: voxel grid, planes, clusters, crop (of cluster 0)."""
    _crop: object = None
    _cropped: dict = dataclasses.field(default_factory=dict)

    def object_points(self, i: int) -> np.ndarray:
        """(K_i, 3) points of cluster i at the fine resolution, cropped when first asked
        (the later candidates are cut only when the earlier ones did not verify)."""
        if i not in self._cropped:
            self._cropped[i] = self._crop(self.clusters[i])
        return self._cropped[i]


def on_planes(points: np.ndarray, planes, distance_m: float) -> np.ndarray:
    """Boolean mask of the points within distance_m of any of the planes (NaN: False)."""
    P = np.asarray(points)
    mask = np.zeros(P.shape[:-1], bool)
    with np.errstate(invalid="ignore"):
        for plane in planes:
            mask |= np.abs(P @ plane[:3] + plane[3]) <= distance_m
    return mask


def _remove_planes(coarse, C, diameter, params, distance_m):
    """Indices kept and planes removed: RANSAC planes, largest first, while they span more
    than ``min_plane_extent_factor`` × the model's diameter (a barrel's end cap, a carton's
    face do not) and hold ``min_plane_inlier_fraction`` of all the points (the tops of the
    rocks and a starfish among them, level with each other, are no such plane)."""
    import open3d as o3d

    keep = np.ones(len(C), bool)
    planes = []
    for _ in range(params.max_planes):
        rest = np.flatnonzero(keep)
        if len(rest) < 3:
            break
        # RANSAC on an even subsample finds the same large plane many times faster; its
        # inliers are then counted on every point left.
        sample = stride_subsample(rest, params.plane_ransac_max_points)
        o3d.utility.random.seed(params.seed)
        plane_model, _ = coarse.select_by_index(sample).segment_plane(
            distance_threshold=distance_m, ransac_n=3,
            num_iterations=params.plane_ransac_iterations,
        )  # fmt: skip
        plane = np.asarray(plane_model)
        inliers = rest[np.abs(np.take(C, rest, axis=0) @ plane[:3] + plane[3]) <= distance_m]
        if len(inliers) < max(3, params.min_plane_inlier_fraction * len(C)):
            break
        low, high = column_bounds(np.take(C, inliers, axis=0))
        if np.linalg.norm(high - low) <= params.min_plane_extent_factor * diameter:
            break
        planes.append(plane)
        keep[inliers] = False
    return keep, planes


def segment_object(
    scene_points: np.ndarray,
    model_extent: np.ndarray,
    params: RegistrationParams | None = None,
    *,
    coarse_points: np.ndarray | None = None,
) -> SegmentationResult:
    """Cut the object out of a scene: drop the large planes, cluster, rank by size.

    model_extent: the model's principal extents (``principal_extents(model)``), largest first.
    coarse_points: what the coarse voxel grid (planes, clusters) is built from, default the
    scene's points; an organised scan's sparser pixel stride serves (each coarse voxel needs
    to be seen, not every pixel in it), the object still cut from all the points.
    Raises IdentificationError when no cluster is the model's size.
    """
    params = params or RegistrationParams()
    laps = Laps()
    # Strided, then the NaNs dropped (the same points for a finite scene, as a loaded one is;
    # a third of the passes over a 640×480 one).
    P = finite_points(stride_subsample(np.asarray(scene_points).reshape(-1, 3),
                                       params.segmentation_max_points), "scene cloud")
    model_extent = np.sort(np.asarray(model_extent, dtype=float))[::-1]
    diameter = float(np.linalg.norm(model_extent))
    lengths = scaled_lengths(params, diameter)
    coarse_voxel = lengths.coarse_voxel_m
    C, _ = voxel_down(P if coarse_points is None else finite_points(coarse_points, "scene cloud"),
                      None, coarse_voxel)
    laps("voxel grid")
    if len(C) < params.dbscan_min_points:
        raise IdentificationError(
            "scene cloud too sparse to hold the object; scan closer or denser"
        )
    plane_distance = max(lengths.plane_distance_m, coarse_voxel / 2.0)
    keep, planes = _remove_planes(open3d_cloud(C), C, diameter, params, plane_distance)
    C_obj = np.compress(keep, C, axis=0)
    laps("planes")
    if len(C_obj) < params.dbscan_min_points:
        raise IdentificationError("no object above the dominant plane; check the scene and model")
    labels = np.asarray(
        open3d_cloud(C_obj).cluster_dbscan(
            eps=params.dbscan_eps_voxels * coarse_voxel, min_points=params.dbscan_min_points
        )
    )
    n_clusters = int(labels.max()) + 1 if len(labels) else 0
    # Each cluster's points in their order in C_obj (a stable sort by label, split).
    order = np.argsort(labels, kind="stable")
    bounds = np.searchsorted(labels[order], np.arange(n_clusters + 1))
    ranked = []
    for k in range(n_clusters):
        members = np.take(C_obj, order[bounds[k]:bounds[k + 1]], axis=0)
        if len(members) < params.dbscan_min_points:
            continue
        # No principal extent exceeds the box diagonal: a cluster whose diagonal is under
        # the smallest size accepted fails the test below, without its SVD.
        low, high = column_bounds(members)
        if np.linalg.norm(high - low) < params.min_size_ratio * model_extent[0]:
            continue
        ratio = principal_extents(members)[:2] / model_extent[:2]
        if np.any(ratio < params.min_size_ratio) or np.any(ratio > params.max_size_ratio):
            continue
        ranked.append((float(np.sum(np.abs(np.log(ratio)))), k, members, ratio))
    if not ranked:
        raise IdentificationError(
            f"no cluster of the model's size among {n_clusters}; check the model or scan range"
        )
    ranked.sort(key=lambda r: r[0])
    clusters = [members for _, _, members, _ in ranked[: params.n_candidate_clusters]]
    laps("clusters")
    result = SegmentationResult(
        None, planes[0] if planes else None, n_clusters, ranked[0][3], planes, clusters,
        laps.ms, _Cropper(P, params.crop_margin_voxels * coarse_voxel, planes, plane_distance,
                 lengths.fine_voxel_m),
    )  # fmt: skip
    result.points = result.object_points(0)
    laps("crop")
    return result


@dataclasses.dataclass
class _Cropper:
    """The scene's own points near a coarse cluster (and off the planes), one measured point
    per fine voxel: the object at the fine resolution."""

    P: np.ndarray
    margin_m: float
    planes: list
    plane_distance_m: float
    fine_voxel_m: float

    @functools.cached_property
    def _coordinates(self) -> np.ndarray:
        """P's x, y and z rows, (3, N) contiguous (made once: every candidate cluster's crop
        tests them)."""
        return np.ascontiguousarray(self.P.T)

    def __call__(self, members: np.ndarray) -> np.ndarray:
        from scipy.spatial import cKDTree

        lo, hi = column_bounds(members)
        lo, hi = lo - self.margin_m, hi + self.margin_m
        # The box's six tests on contiguous coordinate rows, in place: a strided column or an
        # (N, 3) test reduced over its short axis costs twice as much.
        x, y, z = self._coordinates
        inside = x >= lo[0]
        for coordinate, bound, test in ((x, hi[0], np.less_equal), (y, lo[1], np.greater_equal),
                                        (y, hi[1], np.less_equal), (z, lo[2], np.greater_equal),
                                        (z, hi[2], np.less_equal)):  # fmt: skip
            inside &= test(coordinate, bound)
        box = thin_per_voxel(np.compress(inside, self.P, axis=0), self.fine_voxel_m)
        # A point sharing a cell of side margin/√3 with a member is within the margin of it;
        # only the others (a quarter of the barrel's) need the KD-tree.
        cell = self.margin_m / np.sqrt(3.0) * (1.0 - 1e-9)
        span = np.floor((hi - lo) / cell).astype(np.int64) + 1

        def cells(Q):
            k = np.floor((Q - lo) / cell).astype(np.int64)
            return (k[:, 0] * span[1] + k[:, 1]) * span[2] + k[:, 2]

        near = np.isin(cells(box), cells(members))
        rest = np.flatnonzero(~near)
        dist, _ = cKDTree(members).query(box[rest], distance_upper_bound=self.margin_m)
        near[rest[np.isfinite(dist)]] = True
        return np.compress(near & ~on_planes(box, self.planes, self.plane_distance_m), box, axis=0)


def scene_clusters(scene_points: np.ndarray, *, plane_distance_m: float = 0.01,
                   eps_m: float = 0.02, min_points: int = 10, min_cluster_points: int = 500,
                   seed: int = 0) -> list[np.ndarray]:
    """The objects of a scan, nearest first: what a user does to cut a reference model out
    of a scan (the dominant plane removed by RANSAC, the rest clustered by DBSCAN at eps_m;
    clusters of fewer than min_cluster_points dropped).  Lengths in metres."""
    import open3d as o3d

    P = finite_points(scene_points, "scene cloud")
    o3d.utility.random.seed(seed)
    _, table = open3d_cloud(P).segment_plane(
        distance_threshold=plane_distance_m, ransac_n=3, num_iterations=500
    )
    rest = np.delete(P, np.asarray(table, dtype=int), axis=0)
    labels = np.asarray(open3d_cloud(rest).cluster_dbscan(eps=eps_m, min_points=min_points))
    clusters = [rest[labels == k] for k in range(labels.max() + 1)]
    big = [c for c in clusters if len(c) >= min_cluster_points]
    return sorted(big, key=lambda c: float(np.linalg.norm(c.mean(axis=0))))
