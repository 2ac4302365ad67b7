"""Pure registration functions of the identification stage (the paper's eq. (1)); no Drake.

The paper's method: segment the known object from the stereo cloud, pre-align
the model cloud K_q on the segment's centroid, ICP, remove the model points the
camera cannot see, ICP again, giving the shift p_k and rotation M_k of eq. (1),

    D_q = H_k + M_k · n_q + p_k,   n_q = K_q − H_k,   H_k = (1/m) Σ K_q,

so the aligned model cloud D_q lies on the scanned object.

Going past the paper: it pre-aligns position only, which works only when the
object's orientation is roughly known.  ``register`` works from any
orientation with a multi-start over a fixed, well-spread set of rotations
(see ``start_rotations``) pruned by the object's declared symmetry, each
refined by a coarse ICP on voxel-downsampled clouds; the best few are refined
at full resolution.  Why multi-start and not FPFH + RANSAC: the objects here
(a barrel, a starfish) are smooth and symmetric, so FPFH descriptors on a
noisy partial stereo scan are ambiguous and RANSAC needs many iterations to
find a consensus; a handful of symmetry-pruned ICP starts on ~10³ points is
deterministic, cheaper (tens of ms) and its basin of convergence (~30–45°)
covers the rotation space once the starts are that close.  Open3D's own FPFH +
RANSAC + ICP pipeline is kept as ``uuv_drake.perception.baseline.open3d_baseline_register`` for comparison.

ICP direction: the (partial) scene is registered *onto* the (complete) model
with point-to-plane ICP using the model's exact mesh normals — every scene
point has a true correspondence on the model, and no normals have to be
estimated on the noisy scan.  The paper's hidden-point step is kept: after the
first ICP the model is moved into the scene, the points the camera cannot see
are removed (Open3D ``hidden_point_removal``), and the second ICP runs against
the visible part only, which rejects scene points that matched the far side.

Segmentation (:mod:`uuv_drake.perception.segmentation`), the symmetry group and the start
rotations (:mod:`uuv_drake.perception.symmetry`) and the cloud helpers
(:mod:`uuv_drake.perception.clouds`) are modules of their own.
"""


import dataclasses
import functools
import time

import numpy as np

from uuv_drake.perception.clouds import (
    Laps,
    NearestGrid,
    batch_icp,
    finite_points,
    invert_homogeneous,
    model_diameter,
    open3d_cloud,
    pca_normals,
    principal_extents,
    stride_subsample,
    thin_per_voxel,
    unit,
    voxel_down,
)
from uuv_drake.perception.symmetry import (
    NO_SYMMETRY,
    Symmetry,
    rotation_error_deg,
    start_rotations,
)
from uuv_drake.perception.visibility import HPR_RADIUS_FACTOR, remove_hidden_points
from uuv_drake.perception.visibility import visible_mask as _visible
from uuv_drake.schema import param

__all__ = [
    "PreparedModel",
    "RegistrationParams",
    "RegistrationResult",
    "icp",
    "prealign_centroid",
    "prealign_centroids",
    "prepare_model",
    "register",
    "remove_hidden_points",
]


@dataclasses.dataclass
class RegistrationParams:
    """Parameters of segmentation and registration (``IdentifierParams.registration``,
    ``IdentificationParams.registration``; not a scenario's: Python parameters).

    Lengths in metres; fractions are of the model's diameter (bounding-box diagonal) so the
    same defaults serve a 1 m barrel and a 0.3 m starfish.
    """

    fine_voxel_m: float = param(0.008, "m", gt=0)
    """Voxel of the fine scene cloud [m]; one point per 8 mm voxel keeps ~10⁴ points on a barrel at 1 m."""
    model_fine_voxel_m: float = param(0.015, "m", gt=0)
    """Voxel of the fine model cloud [m]; with exact normals point-to-plane needs no more."""
    small_object_fraction: float = param(0.02, "", gt=0)
    """For an object smaller than the reference diameter fine_voxel_m / this (0.4 m) the
    absolute lengths above and below (the model voxel, correspondence and plane distances)
    shrink in proportion to its diameter, the scene's fine voxel with its square: a 0.21 m
    mug gets a 2.2 mm fine voxel, 7.9 mm model voxel; the barrel (1.2 m) and the starfish
    (0.4 m) the values as given."""
    coarse_voxel_fraction: float = param(0.03, "", gt=0)
    """Voxel of the coarse clouds (segmentation, multi-start) as a fraction of the model diameter."""
    n_candidate_rotations: int = param(72, "", ge=1)
    """Size of the super-Fibonacci rotation set before pruning by symmetry."""
    min_start_spacing_deg: float = param(40.0, "deg", ge=0, le=180)
    """Starts closer than this (modulo symmetry) are dropped; ≈ the ICP basin of convergence."""
    n_refine_best: int = param(3, "", ge=1)
    """At most this many of the best coarse starts are refined at the fine resolution …"""
    refine_fitness_margin: float = param(0.05, "", ge=0)
    """… namely those whose coarse fitness is within this of the best one."""
    refine_max_scene_points: int = param(3000, "", ge=1)
    """The fine refinement runs on an even subsample of this many scene points …"""
    final_max_scene_points: int = param(20000, "", ge=1)
    """… the final ICP (after the hidden-point step) on this many: every fine point of a
    barrel at 1 m (about 12 000).  Seen broadside, a barrel's axial position rests on the few
    points at its grazing end caps; with 6000 it was 1.45 mm off in 1 of the 30 test poses
    (mean 0.51 mm), with all of them 0.93 mm (mean 0.45), for ~6 ms more."""
    alternative_fitness_margin: float = param(0.05, "", ge=0)
    """Refined poses whose fine fitness is within this of the best go on to the hidden-point
    step and final ICP as alternatives (``RegistrationResult.alternatives``); worse ones stop."""
    coarse_max_correspondence_fraction: float = param(0.15, "", gt=0)
    """Coarse ICP correspondence distance, fraction of model diameter."""
    coarse_inlier_fraction: float = param(0.03, "", gt=0)
    """Inlier distance used to score starts, fraction of model diameter."""
    coarse_iterations: int = param(8, "", ge=1)
    coarse_max_scene_points: int = param(150, "", ge=1)
    """The coarse scene cloud is strided down to this many points: the multi-start needs
    the object's shape, not its detail."""
    coarse_prune_after_iterations: int = param(2, "", ge=0)
    """After this many coarse iterations only the ``coarse_keep_starts`` fittest starts go on."""
    coarse_keep_starts: int = param(20, "", ge=1)
    coarse_grid_cell_fraction: float = param(0.5, "", gt=0)
    """The coarse ICP finds its correspondences on a nearest-point grid of the coarse model
    (``clouds.NearestGrid``) with cells of this fraction of the coarse voxel; the starts are
    scored on the exact KD-tree.  (1.0, an eighth of the cells to build for a new model,
    lost the right pose of the barrel with a knob to its 180° twin.)"""
    fine_max_correspondence_m: float = param(0.03, "m", gt=0)
    """First fine ICP correspondence distance [m]."""
    final_max_correspondence_m: float = param(0.01, "m", gt=0)
    """Second (post hidden-point removal) ICP correspondence distance [m]; ≈ 4σ of the scan."""
    fine_iterations: int = param(15, "", ge=1)
    final_iterations: int = param(4, "", ge=1)
    """The final ICP (after the hidden-point step) starts at the fine optimum and is done in
    2–3 iterations; after that its pose only flickers by ~0.1 mm as scene points cross its
    correspondence distance, which keeps Open3D's fitness criterion from ever stopping it."""
    icp_relative_tolerance: float = param(1e-5, "", ge=0)
    hpr_radius_factor: float = param(HPR_RADIUS_FACTOR, "", gt=0)
    """Hidden-point-removal spherical-flip radius as a multiple of the camera–object distance."""
    visibility_tolerance_fraction: float = param(0.002, "", ge=0)
    """A mesh model's point is seen when the ray from the camera meets the mesh no nearer
    than this fraction of the model's diameter before it (float32 ray casting; a wall seen
    through is a thickness away)."""
    normal_neighbours: int = param(12, "", ge=3)
    """A cloud model's normals: PCA over this many nearest points of its fine cloud."""
    zbuffer_points_per_pixel: float = param(3.0, "", gt=0)
    """Visibility of a cloud model (unsigned normals): z-buffer pixels holding this many of
    its points on average …"""
    zbuffer_depth_pixels: float = param(3.0, "", ge=0)
    """… a point seen when within this many pixel footprints behind its pixel's nearest."""
    # Segmentation.
    plane_distance_m: float = param(0.015, "m", gt=0)
    """RANSAC inlier distance of the seabed/table plane [m]."""
    plane_ransac_iterations: int = param(300, "", ge=1)
    plane_ransac_max_points: int = param(1500, "", ge=3)
    """RANSAC runs on an even subsample of this many coarse points (inliers on all)."""
    max_planes: int = param(3, "", ge=0)
    """At most this many large planes are removed (a table, the floor and a wall behind)."""
    min_plane_inlier_fraction: float = param(0.1, "", ge=0, le=1)
    """A plane is removed only when it holds this fraction of the scene's (coarse) points."""
    n_candidate_clusters: int = param(3, "", ge=1)
    """Clusters of the model's size tried, best size match first (a real scene holds
    several objects of about the same size)."""
    min_plane_extent_factor: float = param(1.2, "", ge=0)
    """The dominant plane is removed only when its inliers span more than this × model diameter
    (a seabed or table is larger than the object; a barrel's flat end cap is not)."""
    dbscan_eps_voxels: float = param(2.5, "", gt=0)
    """DBSCAN neighbourhood radius in coarse voxels."""
    dbscan_min_points: int = param(8, "", ge=1)
    min_size_ratio: float = param(0.35, "", gt=0)
    """A cluster's two largest extents must be at least this fraction of the model's."""
    max_size_ratio: float = param(1.3, "", gt=0)
    """… and at most this multiple of the model's (noise, flying pixels)."""
    crop_margin_voxels: float = param(1.5, "", ge=0)
    """Fine points within this many coarse voxels of the chosen cluster belong to the object."""
    segmentation_max_points: int = param(150000, "", ge=1)
    """Scene points kept (by stride) for segmentation; the object keeps ≥ 10⁴ of them."""
    max_scene_points: int = param(40000, "", ge=1)
    """Larger scene clouds are first thinned by a stride (a camera cloud is in scan order, so
    a stride is an even subsample of the image); keeps a 1280×720 frame within budget."""
    seed: int = param(0, "", ge=0, le=2**31 - 1)


@dataclasses.dataclass(frozen=True)
class ScaledLengths:
    """The lengths of ``RegistrationParams`` for one model diameter (``scaled_lengths``)."""

    coarse_voxel_m: float
    fine_voxel_m: float
    model_fine_voxel_m: float
    fine_max_correspondence_m: float
    final_max_correspondence_m: float
    plane_distance_m: float


def scaled_lengths(params: RegistrationParams, diameter_m: float) -> ScaledLengths:
    """The absolute lengths of ``params`` shrunk for an object smaller than the reference
    diameter ``fine_voxel_m / small_object_fraction`` (unchanged above it)."""
    scale = min(1.0, diameter_m * params.small_object_fraction / params.fine_voxel_m)
    return ScaledLengths(
        coarse_voxel_m=params.coarse_voxel_fraction * diameter_m,
        # The fine voxel with the square: the accuracy asked of a small object is the same
        # millimetres, so it needs more points on it, not as many as a large one.
        fine_voxel_m=scale * scale * params.fine_voxel_m,
        model_fine_voxel_m=scale * params.model_fine_voxel_m,
        fine_max_correspondence_m=scale * params.fine_max_correspondence_m,
        final_max_correspondence_m=scale * params.final_max_correspondence_m,
        plane_distance_m=scale * params.plane_distance_m,
    )


@dataclasses.dataclass
class RegistrationResult:
    """Outcome of ``register``: the pose of eq. (1) and its quality.

    X_SM (4×4) maps model coordinates into scene coordinates; with the paper's notation
    D_q = X_SM · K_q = H_k + M_k n_q + p_k, so M_k = X_SM[:3, :3] and
    p_k = X_SM[:3, 3] + M_k H_k − H_k.
    """

    X_SM: np.ndarray
    fitness: float
    """Fraction of scene object points with a visible-model point within the final distance."""
    inlier_rmse_m: float
    aligned_model_points: np.ndarray
    """D_q: the whole model cloud moved into the scene by X_SM."""
    visible_mask: np.ndarray
    """Which points of the fine model cloud (``PreparedModel.fine_points``) the camera sees."""
    n_starts: int
    time_ms: float
    step_ms: dict = dataclasses.field(default_factory=dict)
    """Wall time of its steps [ms] (downsampling, multi-start, fine ICP, visibility, final ICP)."""
    alternatives: list = dataclasses.field(default_factory=list)
    """Other distinct poses (not equal modulo the symmetry) that came within
    ``refine_fitness_margin`` of the best coarse fitness, refined the same way; best first."""

    @property
    def M_k(self) -> np.ndarray:
        return self.X_SM[:3, :3]

    def p_k(self, H_k: np.ndarray) -> np.ndarray:
        """The paper's shift p_k of eq. (1) for the model centroid H_k."""
        return self.X_SM[:3, 3] + self.M_k @ H_k - H_k



def prealign_centroid(
    model_points: np.ndarray,
    scene_points: np.ndarray,
    R: np.ndarray | None = None,
    *,
    model_normals: np.ndarray | None = None,
    camera_position: np.ndarray | None = None,
    unsigned_normals: bool = False,
) -> np.ndarray:
    """X_SM (4×4) rotating the model by R and putting its centroid on the scene's (the
    paper's step 1).

    With normals and a camera position the model's centroid is that of its camera-facing
    points weighted by projected area: a partial scan's centroid lies on the visible side,
    about a radius in front of the object's centre, and matching like with like removes that
    offset.
    """
    R = np.eye(3) if R is None else np.asarray(R)
    return prealign_centroids(model_points, scene_points, R[None], model_normals=model_normals,
                              camera_position=camera_position,
                              unsigned_normals=unsigned_normals)[0]  # fmt: skip


def prealign_centroids(model_points, scene_points, rotations, *, model_normals=None,
                       camera_position=None, unsigned_normals: bool = False) -> np.ndarray:
    """``prealign_centroid`` for a stack of rotations (S, 3, 3) at once: (S, 4, 4) X_SM."""
    K = np.asarray(model_points)
    R = np.asarray(rotations)
    scene_centroid = np.mean(scene_points, axis=0)
    centroid_M = np.tile(K.mean(axis=0), (len(R), 1))  # the model's centroid, model frame
    if model_normals is not None and camera_position is not None:
        # A camera samples a surface in proportion to its projected area: weight each model
        # point by cos(normal, view), zero for back faces (exact visibility for convex shapes).
        toward = np.asarray(camera_position) - scene_centroid
        toward /= np.linalg.norm(toward)
        w = np.asarray(model_normals) @ np.einsum("sji,j->si", R, toward).T  # (M, S)
        w = np.abs(w) if unsigned_normals else np.clip(w, 0.0, None)
        total = w.sum(axis=0)
        weighted = total > 0
        centroid_M[weighted] = (w[:, weighted].T @ K) / total[weighted, None]
    X = np.tile(np.eye(4), (len(R), 1, 1))
    X[:, :3, :3] = R
    X[:, :3, 3] = scene_centroid - np.einsum("sij,sj->si", R, centroid_M)
    return X


def icp(
    source_points: np.ndarray,
    target_points: np.ndarray,
    target_normals: np.ndarray,
    X_init: np.ndarray,
    max_correspondence_m: float,
    *,
    iterations: int = 30,
    relative_tolerance: float = 1e-7,
    target_pcd=None,
):
    """Point-to-plane ICP (Open3D); returns (X_TS 4×4, fitness, inlier_rmse_m).

    X_init and the result map source into target coordinates.  ``target_pcd`` lets a caller
    reuse an Open3D cloud across many calls.
    """
    import open3d as o3d

    reg = o3d.pipelines.registration
    target = target_pcd if target_pcd is not None else open3d_cloud(target_points, target_normals)
    result = reg.registration_icp(
        open3d_cloud(source_points),
        target,
        max_correspondence_m,
        np.asarray(X_init, dtype=np.float64),
        reg.TransformationEstimationPointToPlane(),
        reg.ICPConvergenceCriteria(
            relative_fitness=relative_tolerance,
            relative_rmse=relative_tolerance,
            max_iteration=iterations,
        ),
    )
    return np.asarray(result.transformation), float(result.fitness), float(result.inlier_rmse)


@dataclasses.dataclass
class PreparedModel:
    """A model cloud made ready for repeated ``register`` calls (downsampled clouds, starts)."""

    points: np.ndarray
    """K_q (M, 3) as given [m, model frame]."""
    fine_points: np.ndarray
    fine_normals: np.ndarray
    coarse_points: np.ndarray
    coarse_normals: np.ndarray
    diameter_m: float
    starts: np.ndarray
    """(S, 3, 3) start rotations, pruned by the model's symmetry."""
    symmetry: Symmetry
    coarse_pcd: object = None
    fine_pcd: object = None
    normals_oriented: bool = True
    extents_m: np.ndarray | None = None
    surface: object = None
    """The model's mesh (a ``TriangleSurface``, model frame) when it has one: visibility is
    then cast on it exactly (its ray-casting scene built once) instead of HPR."""
    """Principal extents of K_q, largest first [m] (what segmentation matches clusters to)."""
    _coarse_tree: object = None
    _coarse_grid: object = None

    @functools.cached_property
    def centroid(self) -> np.ndarray:
        """The centroid of K_q [m, model frame]."""
        return self.points.mean(axis=0)

    def coarse_tree(self):
        """A KD-tree of the coarse model points, built once."""
        if self._coarse_tree is None:
            from scipy.spatial import cKDTree

            self._coarse_tree = cKDTree(self.coarse_points)
        return self._coarse_tree

    def coarse_grid(self, params: "RegistrationParams"):
        """The coarse model's ``NearestGrid`` (cells and margin from params), built once."""
        if self._coarse_grid is None:
            coarse_voxel = params.coarse_voxel_fraction * self.diameter_m
            self._coarse_grid = NearestGrid(
                self.coarse_points, params.coarse_grid_cell_fraction * coarse_voxel,
                params.coarse_max_correspondence_fraction * self.diameter_m,
            )  # fmt: skip
        return self._coarse_grid

    """False for a model given as a cloud: its normals are estimated, their sign unknown
    (a scan's inner wall seen through a cup's opening faces the camera, not away from the
    centroid), so visibility is a z-buffer, not back-face culling and HPR."""


def prepare_model(
    model_points: np.ndarray,
    model_normals: np.ndarray | None = None,
    *,
    symmetry: Symmetry | None = None,
    params: RegistrationParams | None = None,
    surface=None,
) -> PreparedModel:
    """Downsample the model once (coarse and fine levels) and build its start rotations.

    surface: the model's mesh (model frame), when the points were sampled from one: the
    hidden-point step then casts rays on it."""
    params = params or RegistrationParams()
    symmetry = symmetry or NO_SYMMETRY
    K = finite_points(model_points, "model cloud")
    diameter = model_diameter(K)
    lengths = scaled_lengths(params, diameter)
    oriented = model_normals is not None
    if oriented:
        N = unit(np.asarray(model_normals, dtype=float).reshape(-1, 3))
        K_f, N_f = voxel_down(K, N, lengths.model_fine_voxel_m)
        K_c, N_c = voxel_down(K, N, params.coarse_voxel_fraction * diameter)
    else:
        # A cloud: measured points (voxel centroids would round off its rims and edges) at
        # the scene's fine voxel (a scanned model is as noisy as the scene: its noise
        # averages out only over as many points), with normals by PCA over their nearest
        # fine neighbours, signed away from the centroid.
        K_f = thin_per_voxel(K, lengths.fine_voxel_m)  # as dense as the scene: noise on both
        K_c = thin_per_voxel(K, params.coarse_voxel_fraction * diameter)
        N_f, N_c = pca_normals(K_f, (K_f, K_c), params.normal_neighbours)
    starts = start_rotations(params.n_candidate_rotations, params.min_start_spacing_deg, symmetry)
    return PreparedModel(
        K, K_f, N_f, K_c, N_c, diameter, starts, symmetry, open3d_cloud(K_c, N_c),
        open3d_cloud(K_f, N_f), oriented, principal_extents(K), surface if oriented else None,
    )  # fmt: skip


def register(
    model,
    scene_points: np.ndarray,
    camera_position: np.ndarray | None = None,
    *,
    model_normals: np.ndarray | None = None,
    symmetry: Symmetry | None = None,
    params: RegistrationParams | None = None,
) -> RegistrationResult:
    """Pose of the model in the scene from any initial orientation (the paper's eq. (1)).

    model: K_q as (M, 3) points in model coordinates with outward normals (M, 3) (exact ones
    from the mesh; estimated if absent), or a ``PreparedModel`` (faster when repeated).
    scene_points (N, 3): the segmented object in scene coordinates (camera frame for a
    camera cloud; camera_position defaults to its origin).

    Steps: for each symmetry-pruned start rotation, pre-align the centroid (the paper's step 1) and
    run a coarse point-to-plane ICP of the scene onto the model; score by fitness; refine the
    best ``n_refine_best`` at the fine voxel (step 2); remove the model points the camera
    cannot see (step 3); ICP again against the visible model (step 4).
    """
    t0 = time.perf_counter()
    params = params or RegistrationParams()
    if not isinstance(model, PreparedModel):
        model = prepare_model(model, model_normals, symmetry=symmetry, params=params)
    laps = Laps()
    camera = np.zeros(3) if camera_position is None else np.asarray(camera_position, float)
    S = stride_subsample(finite_points(scene_points, "scene object cloud"), params.max_scene_points)
    diameter = model.diameter_m
    coarse_voxel = params.coarse_voxel_fraction * diameter
    S_c = stride_subsample(voxel_down(S, None, coarse_voxel)[0], params.coarse_max_scene_points)
    lengths = scaled_lengths(params, diameter)
    S_f = thin_per_voxel(S, lengths.fine_voxel_m)
    K_c, N_c = model.coarse_points, model.coarse_normals
    laps("downsampling")

    # Step 1 and a coarse ICP from every start at once, the weakest starts dropped early.
    X_SM0 = prealign_centroids(K_c, S_c, model.starts, model_normals=N_c,
                               camera_position=camera,
                               unsigned_normals=not model.normals_oriented)  # fmt: skip
    X0 = np.tile(np.eye(4), (len(X_SM0), 1, 1))  # their inverses, X_MS
    X0[:, :3, :3] = X_SM0[:, :3, :3].transpose(0, 2, 1)
    X0[:, :3, 3] = -np.einsum("sji,sj->si", X_SM0[:, :3, :3], X_SM0[:, :3, 3])
    X_MS_all, fitness_all, rmse_all = batch_icp(
        S_c, K_c, N_c, X0, params.coarse_max_correspondence_fraction * diameter,
        iterations=params.coarse_iterations, tree=model.coarse_grid(params),
        keep_after=params.coarse_prune_after_iterations, keep=params.coarse_keep_starts,
    )  # fmt: skip
    kept = np.flatnonzero(np.isfinite(fitness_all))
    X_MS_all = X_MS_all[kept]
    _, fitness_all, rmse_all = batch_icp(
        S_c, K_c, N_c, X_MS_all, params.coarse_inlier_fraction * diameter, iterations=0,
        tree=model.coarse_tree(),
    )  # fmt: skip
    order = np.lexsort((rmse_all, -fitness_all))
    chosen: list[np.ndarray] = []
    for k in order:
        if fitness_all[k] < fitness_all[order[0]] - params.refine_fitness_margin:
            break
        if len(chosen) == params.n_refine_best:
            break
        if any(_same_pose(X_MS_all[k], X, model, coarse_voxel) for X in chosen):
            continue
        chosen.append(X_MS_all[k])
    laps("multi-start")

    # Step 2 at the fine voxel, step 3 (the model points the camera cannot see dropped) and
    # step 4 (ICP again against the visible model), for each distinct coarse pose.
    K_f, N_f = model.fine_points, model.fine_normals
    S_r = stride_subsample(S_f, params.refine_max_scene_points)
    S_final = stride_subsample(S_f, params.final_max_scene_points)
    laps("downsampling")
    refined = []
    for X_MS in chosen:
        X_MS, fitness, rmse = icp(
            S_r, K_f, N_f, X_MS, lengths.fine_max_correspondence_m,
            iterations=params.fine_iterations,
            relative_tolerance=params.icp_relative_tolerance, target_pcd=model.fine_pcd,
        )  # fmt: skip
        refined.append((fitness, -rmse, X_MS))
    laps("fine ICP")
    refined.sort(key=lambda r: (r[0], r[1]), reverse=True)
    results = []
    for fitness, _, X_MS in refined:
        if fitness < refined[0][0] - params.alternative_fitness_margin:
            break  # early rejection: a pose this much worse is no alternative
        if any(_same_pose(X_MS, invert_homogeneous(r.X_SM), model, coarse_voxel)
               for r in results):  # fmt: skip
            continue  # two coarse poses that the fine ICP brought together
        X_SM = invert_homogeneous(X_MS)
        D_f = K_f @ X_SM[:3, :3].T + X_SM[:3, 3]
        visible = _visible(D_f, N_f @ X_SM[:3, :3].T, camera, model.normals_oriented, params,
                           surface=model.surface, X_SM=X_SM)  # fmt: skip
        laps("visibility")
        X_MS, fitness, rmse = icp(
            S_final, np.compress(visible, K_f, axis=0), np.compress(visible, N_f, axis=0), X_MS,
            lengths.final_max_correspondence_m,
            iterations=params.final_iterations, relative_tolerance=params.icp_relative_tolerance,
        )  # fmt: skip
        X_SM = invert_homogeneous(X_MS)
        laps("final ICP")
        results.append(RegistrationResult(
            X_SM=X_SM,
            fitness=fitness,
            inlier_rmse_m=rmse,
            aligned_model_points=model.points @ X_SM[:3, :3].T + X_SM[:3, 3],
            visible_mask=visible,
            n_starts=len(model.starts),
            time_ms=0.0,
        ))  # fmt: skip
    results.sort(key=lambda r: (r.fitness, -r.inlier_rmse_m), reverse=True)
    best = results[0]
    best.alternatives = results[1:]
    best.step_ms = laps.ms
    best.time_ms = 1e3 * (time.perf_counter() - t0)
    return best


def _same_pose(X_a: np.ndarray, X_b: np.ndarray, model: "PreparedModel", distance_m: float
               ) -> bool:
    """Whether two scene-to-model poses X_MS are one (modulo the model's symmetry): they put
    the model's centroid within distance_m and its rotations within SAME_POSE_DEG."""
    X_a, X_b = invert_homogeneous(X_a), invert_homogeneous(X_b)
    c = model.centroid
    if np.linalg.norm((X_a[:3, :3] - X_b[:3, :3]) @ c + X_a[:3, 3] - X_b[:3, 3]) > distance_m:
        return False
    return float(rotation_error_deg(X_a[:3, :3], X_b[:3, :3], model.symmetry)) < SAME_POSE_DEG


SAME_POSE_DEG = 5.0
"""Two registrations closer than this (modulo symmetry) are the same pose."""
