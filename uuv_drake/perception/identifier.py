"""The identification stage: the known object's pose from a stereo cloud, verified (eq. 1–2).

``identify_cloud`` composes the pure functions of ``registration`` and ``verification`` on
one organised camera cloud: segment the object (seabed plane removed, clusters of the
model's size), register the model from any orientation (the paper's eq. (1): centroid pre-align,
ICP, hidden-point removal, ICP), triangulate the scan around the object, and verify by
casting concentric check paths onto both surfaces (eq. (2), criterion Q).

``ObjectIdentifier`` is the thin LeafSystem around it: it identifies when a new cloud
arrives (the first one at or after ``identify_at_s``, or every one with ``repeat``) and
holds the result in its state until the next identification.
"""

# No "from __future__ import annotations": yaml_load_typed needs real field types.
import copy
import dataclasses
import time

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem

from uuv_drake.errors import IdentificationError, InputDataError
from uuv_drake.geometry import TriangleSurface
from uuv_drake.perception.io import ModelParams, sample_surface
from uuv_drake.perception.registration import (
    PreparedModel,
    RegistrationParams,
    prepare_model,
    register,
    scaled_lengths,
)
from uuv_drake.perception.segmentation import on_planes, segment_object
from uuv_drake.perception.symmetry import BARREL_SYMMETRY, NO_SYMMETRY, STARFISH_SYMMETRY, Symmetry
from uuv_drake.perception.verification import (
    PosedSurface,
    StereoDepthModel,
    VerificationParams,
    grid_triangulate,
    verify,
)
from uuv_drake.schema import param

STARFISH_FLIP_SYMMETRY = Symmetry(
    n_fold=STARFISH_SYMMETRY.n_fold, n_fold_axis=STARFISH_SYMMETRY.n_fold_axis,
    flip_axis=(1.0, 0.0, 0.0),
)
"""``plant.objects.starfish_mesh`` is mirror-symmetric about its z = 0 plane and its arms
about the x axis, so turning it over about x maps it onto itself as well."""
SYMMETRY_OF_KIND = {"barrel": BARREL_SYMMETRY, "starfish": STARFISH_FLIP_SYMMETRY}
"""Declared symmetry of each object kind (others: none)."""


@dataclasses.dataclass
class IdentificationConfig:
    """Which object to look for and when (scenario key ``identification``).

    How it is looked for (segmentation, registration, verification) are the identifier's
    own parameters, ``IdentifierParams``, not the scenario's."""

    object_name: str = param("barrel")
    """Name of the scene object (``objects[].name``) whose MODEL is looked for."""
    identify_at_s: float = param(0.0, "s", ge=0)
    """Identify on the first cloud captured at or after this time [s]."""
    repeat: bool = param(False)
    """Identify again on every later cloud (False: once, then hold the result)."""
    check_period_s: float = param(0.05, "s", gt=0)
    """How often the identifier looks for a new cloud [s] (its update period)."""


@dataclasses.dataclass
class IdentifierParams:
    """The algorithm constants of ``identify_cloud`` and ``ObjectIdentifier``.

    Not part of a scenario: the simulation's identifier uses these defaults; a Python
    user tunes them by passing an instance to ``model_for_object``/
    ``make_identification_model``, ``identify_cloud`` or ``ObjectIdentifier``. (The file
    API's ``uuv_drake.perception.api.IdentificationParams`` holds the same sections.)
    """

    edge_filter_jump_fraction: float = param(0.02, "", ge=0)
    """Pixels whose ``edge_filter_window_px`` neighbourhood spans a depth jump larger than
    this fraction of their depth are dropped before segmentation (flying pixels between
    foreground and background would otherwise bridge the object to the seabed); 0 = off."""
    edge_filter_window_px: int = param(3, "px", ge=1)
    segmentation_spacing_fraction: float = param(0.5, "", gt=0)
    """The grid is subsampled (every k-th pixel) so that the pixel spacing at the median
    depth stays under this fraction of the fine voxel: the voxel grid then still sees every
    voxel, at a fraction of the points (a 1280×720 scan has ~10⁶)."""
    coarse_spacing_fraction: float = param(0.5, "", gt=0)
    """Segmentation's coarse voxel grid (planes, clusters) is built from a sparser pixel stride:
    the spacing at the median depth under this fraction of the coarse voxel (each voxel of a
    surface facing the camera still holds ~4 points; the object is cut at the fine stride)."""
    crop_radius_fraction: float = param(0.75, "", gt=0)
    """The scan is triangulated within this fraction of the model's diameter around the
    identified centre (object plus the background around it, for verification)."""
    triangulation_max_points: int = param(40000, "", ge=3)
    """The triangulated window is subsampled by a pixel stride to about this many points."""
    model: ModelParams = dataclasses.field(default_factory=ModelParams)
    registration: RegistrationParams = dataclasses.field(default_factory=RegistrationParams)
    verification: VerificationParams = dataclasses.field(default_factory=VerificationParams)


@dataclasses.dataclass
class IdentificationModel:
    """A model made ready for repeated identification: mesh, cloud K_q, symmetry."""

    surface: TriangleSurface
    """Model mesh in its object frame O."""
    prepared: PreparedModel
    extents_m: np.ndarray
    """Principal extents of the model, largest first [m]."""
    symmetry: Symmetry


@dataclasses.dataclass
class IdentificationResult:
    """One identification: the pose of the object in the camera frame and its verification."""

    X_CO: RigidTransform
    """Identified pose of the model (object frame O) in the camera frame C (identity when
    the object was not found)."""
    found: bool
    """Segmentation and registration produced a pose."""
    accepted: bool
    """The pose passed verification (eq. 2)."""
    Q_m: float
    """Verification criterion Q [m] (inf when not found)."""
    threshold_m: float
    fitness: float
    inlier_rmse_m: float
    range_m: float
    """Distance from the camera to the identified object centre [m] (NaN when not found)."""
    time_ms: float
    """Wall time of the identification (segment + register + verify) [ms]."""
    reason: str
    scanned_surface_C: TriangleSurface
    """Triangulated scan around the object, camera frame."""
    n_object_points: int = 0
    C: np.ndarray | None = None
    """Check-path points on the scanned surface (eq. 2), camera frame."""
    C_prime: np.ndarray | None = None
    """Check-path points on the aligned model surface, camera frame."""
    stage_ms: dict = dataclasses.field(default_factory=dict)
    """Wall time of each stage [ms]: segmentation, registration, verification."""
    step_ms: dict = dataclasses.field(default_factory=dict)
    """The stages' steps [ms], "stage: step" (``SegmentationResult.step_ms``,
    ``RegistrationResult.step_ms``, the verification's triangulation and ray casting)."""


def empty_surface(frame: str) -> TriangleSurface:
    """A surface without vertices (before the first identification)."""
    return TriangleSurface(np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int32), frame)


def make_identification_model(
    vertices: np.ndarray, triangles: np.ndarray, symmetry: Symmetry | None,
    params: IdentifierParams | None = None,
) -> IdentificationModel:
    """Sample the model mesh into K_q with face normals and prepare it for registration
    (``params.model``, ``params.registration``; default ``IdentifierParams()``)."""
    params = params or IdentifierParams()
    surface = TriangleSurface(vertices, triangles, "O")
    points, normals = sample_surface(surface, params.model)
    symmetry = symmetry or NO_SYMMETRY
    prepared = prepare_model(points, normals, symmetry=symmetry, params=params.registration,
                             surface=surface)
    return IdentificationModel(surface, prepared, prepared.extents_m, symmetry)


def identify_cloud(
    grid_C: np.ndarray, model: IdentificationModel, params: IdentifierParams | None = None,
    camera: StereoDepthModel | None = None,
) -> IdentificationResult:
    """Identify and verify the model in one organised cloud (H, W, 3) in the camera frame.

    params: the algorithm's constants (default ``IdentifierParams()``, as the model was
    prepared with).
    camera: the camera's f, b and σ_d (a ``StereoCameraConfig`` serves; default
    ``StereoDepthModel()``, the ZED 2): the pixel footprint of the segmentation stride and
    the verification threshold scale with them. Never raises for "not there": a scene
    without the object gives ``found = False`` and the reason. Raises InputDataError for a
    cloud that is empty or all NaN.
    """
    t0 = time.perf_counter()
    grid = np.asarray(grid_C)
    if grid.ndim != 3 or grid.shape[-1] != 3:
        raise InputDataError(f"camera cloud must be organised (H, W, 3), got {grid.shape}")
    params = params or IdentifierParams()
    camera = camera or StereoDepthModel()
    # The voxel grid's spacing, or the segmentation's point budget, whichever strides more:
    # a 1280×720 frame is ~10⁶ points, and every pass over all of them costs milliseconds.
    budget = int(np.ceil(np.sqrt(grid.shape[0] * grid.shape[1]
                                 / params.registration.segmentation_max_points)))  # fmt: skip
    pixel_m = median_pixel_m(grid, camera.focal_length_px)
    stride = max(segmentation_stride(grid, params, camera.focal_length_px, pixel_m), budget)
    sub = grid[::stride, ::stride]
    # Range rather than z: the cloud may be in any frame with the camera at its origin.
    range_m = np.sqrt(np.einsum("ijk,ijk->ij", sub, sub))
    finite = np.isfinite(range_m)  # NaN in any coordinate: NaN range
    if not finite.any():
        raise InputDataError("camera cloud has no valid depth; is the object in range/view?")
    clean = finite & ~depth_edge_mask(range_m, params)
    coarse_voxel_m = params.registration.coarse_voxel_fraction * model.prepared.diameter_m
    k = (max(1, int(params.coarse_spacing_fraction * coarse_voxel_m / (stride * pixel_m)))
         if pixel_m > 0 else 1)  # fmt: skip
    stage_ms = {}
    step_ms = {"segmentation: stride, edges": 1e3 * (time.perf_counter() - t0)}
    # The pixels kept by np.compress: several times the speed of sub[clean] on (H, W, 3).
    coarse = sub[::k, ::k]
    try:
        segment = segment_object(
            np.compress(clean.ravel(), sub.reshape(-1, 3), axis=0).astype(np.float64),
            model.extents_m, params.registration,
            coarse_points=np.compress(clean[::k, ::k].ravel(), coarse.reshape(-1, 3),
                                      axis=0).astype(np.float64),
        )  # fmt: skip
        step_ms.update({f"segmentation: {k}": v for k, v in segment.step_ms.items()})
        stage_ms["segmentation"] = 1e3 * (time.perf_counter() - t0)
        registration = register(
            model.prepared, segment.points, np.zeros(3), params=params.registration
        )
    except IdentificationError as error:
        return IdentificationResult(
            RigidTransform(), False, False, np.inf, np.nan, 0.0, np.nan, np.nan,
            1e3 * (time.perf_counter() - t0), str(error), empty_surface("C"),
        )  # fmt: skip
    stage_ms["registration"] = registration.time_ms
    step_ms.update({f"registration: {k}": v for k, v in registration.step_ms.items()})
    t_verification = time.perf_counter()
    X_CO = registration.X_SM
    center_C = registration.aligned_model_points.mean(axis=0)
    scan = _triangulate_around(grid, sub, finite, stride, center_C, model, params,
                               segment.planes)
    step_ms["verification: triangulation"] = 1e3 * (time.perf_counter() - t_verification)
    model_C = PosedSurface(model.surface, X_CO, "C")  # the mesh's ray-casting scene reused
    check = verify(scan, model_C, np.zeros(3), center=center_C, params=params.verification,
                   camera=camera)
    stage_ms["verification"] = 1e3 * (time.perf_counter() - t_verification)
    step_ms["verification: ray casting"] = (stage_ms["verification"]
                                            - step_ms["verification: triangulation"])
    return IdentificationResult(
        X_CO=RigidTransform(X_CO),
        found=True,
        accepted=bool(check.accepted),
        Q_m=float(check.Q_m),
        threshold_m=float(check.threshold_m),
        fitness=registration.fitness,
        inlier_rmse_m=registration.inlier_rmse_m,
        range_m=float(np.linalg.norm(center_C)),
        time_ms=1e3 * (time.perf_counter() - t0),
        reason=check.reason,
        scanned_surface_C=scan,
        n_object_points=len(segment.points),
        C=check.C,
        C_prime=check.C_prime,
        stage_ms=stage_ms,
        step_ms=step_ms,
    )


def depth_edge_mask(z: np.ndarray, params: IdentifierParams) -> np.ndarray:
    """Pixels next to a depth discontinuity (relative jump over the edge filter's window).

    z: (H, W) depth or range image, NaN where invalid. A pixel is marked when any pixel
    within ``edge_filter_window_px // 2`` rows or columns of it differs in depth by more than
    ``edge_filter_jump_fraction`` of its own (a cross-shaped window: shifted differences
    are several times cheaper than 2-D min/max filters).
    """
    if params.edge_filter_jump_fraction <= 0:
        return np.zeros(z.shape, bool)
    z = np.asarray(z, dtype=np.float32)
    limit = np.float32(params.edge_filter_jump_fraction) * z
    edge = np.zeros(z.shape, bool)
    with np.errstate(invalid="ignore"):
        for k in range(1, params.edge_filter_window_px // 2 + 1):
            for axis in (0, 1):
                a = [slice(None)] * 2
                b = [slice(None)] * 2
                a[axis], b[axis] = slice(k, None), slice(None, -k)
                jump = np.abs(z[tuple(a)] - z[tuple(b)])
                # NaN neighbours (no depth) are not edges here: dropouts border real surfaces.
                edge[tuple(a)] |= jump > limit[tuple(a)]
                edge[tuple(b)] |= jump > limit[tuple(b)]
    return edge & np.isfinite(z)


def median_pixel_m(grid: np.ndarray, focal_length_px: float) -> float:
    """A pixel's footprint at the median range of the (H, W, 3) cloud (camera at the origin),
    over a sparse sample of its pixels [m]; NaN when none has depth."""
    sample = np.linalg.norm(grid[:: _DEPTH_SAMPLE_STRIDE_PX, :: _DEPTH_SAMPLE_STRIDE_PX], axis=-1)
    sample = sample[np.isfinite(sample)]
    return float(np.median(sample)) / focal_length_px if len(sample) else np.nan


def segmentation_stride(grid: np.ndarray, params: IdentifierParams, focal_length_px: float,
                        pixel_m: float | None = None) -> int:
    """Pixel stride keeping the pixel spacing at the median range under the voxel fraction.

    grid: the (H, W, 3) organised cloud, camera at the origin; the median range is taken
    over a sparse sample of its pixels. focal_length_px: the camera's [px]; pixel_m: its
    ``median_pixel_m`` when known.
    """
    pixel_m = median_pixel_m(grid, focal_length_px) if pixel_m is None else pixel_m
    if not np.isfinite(pixel_m):
        return 1
    target_m = params.segmentation_spacing_fraction * params.registration.fine_voxel_m
    return max(1, int(target_m / pixel_m))


_DEPTH_SAMPLE_STRIDE_PX = 8
"""Sparse sample of the depth image for its median: ~10⁴ pixels of a 1280×720 image."""


def _triangulate_around(grid, sub, finite_sub, stride, center_C, model, params, planes=()):
    """Grid-triangulate the pixel box of the scan points near the identified centre.

    The box is found on the subsampled grid ``sub`` (every ``stride``-th pixel), then cut
    from the full grid at a stride that leaves about ``triangulation_max_points`` points.
    Points of the seabed/table plane that segmentation removed are left out: a flat object
    lying on it (a starfish) would otherwise have the plane between its arms counted as
    unexplained scanned matter by the verification.
    """
    radius = params.crop_radius_fraction * model.prepared.diameter_m
    d = sub - center_C.astype(sub.dtype)
    with np.errstate(invalid="ignore"):
        near = finite_sub & (np.einsum("ijk,ijk->ij", d, d) < radius * radius)
    rows, cols = np.flatnonzero(near.any(axis=1)), np.flatnonzero(near.any(axis=0))
    if len(rows) == 0:
        return empty_surface("C")
    r0, r1 = rows[0] * stride, rows[-1] * stride + 1
    c0, c1 = cols[0] * stride, cols[-1] * stride + 1
    step = max(1, int(np.ceil(np.sqrt((r1 - r0) * (c1 - c0) / params.triangulation_max_points))))
    window = np.array(grid[r0:r1:step, c0:c1:step], dtype=np.float64)
    plane_distance = scaled_lengths(params.registration, model.prepared.diameter_m).plane_distance_m
    window[on_planes(window, planes, plane_distance)] = np.nan
    return grid_triangulate(window, params.verification, frame="C")


class ObjectIdentifier(LeafSystem):
    """Identifies the known object in each new stereo cloud and holds the result.

    Input ports:
      point_cloud_C (abstract ndarray (H, W, 3))  organised cloud, camera frame C [m], NaN
                                                  where there is no depth
      X_WC (abstract RigidTransform)   camera pose in W at the cloud's capture, as the
                                       vehicle knows it
      capture_time_s (1,)              capture time of the cloud on point_cloud_C [s]
    Output ports:
      X_CO_identified (abstract RigidTransform)  object frame O in C (identity until found)
      X_WO_identified (abstract RigidTransform)  object frame O in W (= X_WC · X_CO)
      X_WC_identified (abstract RigidTransform)  camera pose S of the held identification
      accepted (1,)                    1 when the held pose passed verification (eq. 2)
      Q_m (1,)                         verification criterion Q [m] (inf until found)
      scanned_surface_W (abstract TriangleSurface)  triangulated scan around the object, W
      identification_result (abstract IdentificationResult or None)  everything, for metrics

    A periodic check (``check_period_s``) compares capture_time_s with the last cloud it
    used; the identification runs in that unrestricted update, so outputs change only then.
    ``camera``: the f, b and σ_d of the camera that took the clouds; ``params``: the
    algorithm's constants (both as ``identify_cloud``; ``params`` as the model was made with).
    """

    def __init__(self, model: IdentificationModel, config: IdentificationConfig,
                 camera: StereoDepthModel | None = None,
                 params: IdentifierParams | None = None):
        super().__init__()
        self._model = model
        self._config = config
        self._camera = camera or StereoDepthModel()
        self._params = params or IdentifierParams()
        self.identification_count = 0
        self._cloud = self.DeclareAbstractInputPort(
            "point_cloud_C", AbstractValue.Make(np.zeros((0, 0, 3), dtype=np.float32))
        )
        self._X_WC = self.DeclareAbstractInputPort("X_WC", AbstractValue.Make(RigidTransform()))
        self._capture_time = self.DeclareVectorInputPort("capture_time_s", 1)
        self._held = self.DeclareAbstractState(AbstractValue.Make(_Held()))
        ticket = {self.abstract_state_ticket(self._held)}
        self.DeclareAbstractOutputPort(
            "X_CO_identified", lambda: AbstractValue.Make(RigidTransform()),
            lambda c, o: o.set_value(self._held_value(c).X_CO), prerequisites_of_calc=ticket,
        )  # fmt: skip
        self.DeclareAbstractOutputPort(
            "X_WO_identified", lambda: AbstractValue.Make(RigidTransform()),
            lambda c, o: o.set_value(self._held_value(c).X_WO), prerequisites_of_calc=ticket,
        )  # fmt: skip
        self.DeclareAbstractOutputPort(
            "X_WC_identified", lambda: AbstractValue.Make(RigidTransform()),
            lambda c, o: o.set_value(self._held_value(c).X_WC), prerequisites_of_calc=ticket,
        )  # fmt: skip
        self.DeclareVectorOutputPort(
            "accepted", 1,
            lambda c, o: o.SetFromVector([float(self._held_value(c).accepted)]),
            prerequisites_of_calc=ticket,
        )  # fmt: skip
        self.DeclareVectorOutputPort(
            "Q_m", 1, lambda c, o: o.SetFromVector([self._held_value(c).Q_m]),
            prerequisites_of_calc=ticket,
        )  # fmt: skip
        self.DeclareAbstractOutputPort(
            "scanned_surface_W", lambda: AbstractValue.Make(empty_surface("W")),
            lambda c, o: o.set_value(self._held_value(c).scanned_surface_W),
            prerequisites_of_calc=ticket,
        )  # fmt: skip
        self.DeclareAbstractOutputPort(
            "identification_result", lambda: AbstractValue.Make(_Held()),
            lambda c, o: o.set_value(self._held_value(c)), prerequisites_of_calc=ticket,
        )  # fmt: skip
        self.DeclarePeriodicUnrestrictedUpdateEvent(
            period_sec=config.check_period_s, offset_sec=0.0, update=self._update
        )

    @property
    def model(self) -> IdentificationModel:
        return self._model

    def _held_value(self, context) -> "_Held":
        return context.get_abstract_state(int(self._held)).get_value()

    def _update(self, context, state) -> None:
        held = self._held_value(context)
        capture_time = float(self._capture_time.Eval(context)[0])
        due = capture_time >= self._config.identify_at_s and capture_time > held.cloud_time_s
        if not due or (held.count > 0 and not self._config.repeat):
            return
        X_WC = RigidTransform(self._X_WC.Eval(context))  # a copy: the port's value is reused
        result = identify_cloud(self._cloud.Eval(context), self._model, self._params,
                                self._camera)
        self.identification_count += 1
        new = _Held(
            result=result, X_WC=X_WC, cloud_time_s=capture_time, count=held.count + 1,
            X_CO=result.X_CO, X_WO=X_WC @ result.X_CO, accepted=result.accepted,
            Q_m=result.Q_m, scanned_surface_W=result.scanned_surface_C.transformed(X_WC, "W"),
        )  # fmt: skip
        state.get_mutable_abstract_state(int(self._held)).set_value(new)


@dataclasses.dataclass
class _Held:
    """The identifier's state: the last result and what the outputs show."""

    result: IdentificationResult | None = None
    X_WC: RigidTransform = dataclasses.field(default_factory=RigidTransform)
    cloud_time_s: float = -np.inf
    count: int = 0
    X_CO: RigidTransform = dataclasses.field(default_factory=RigidTransform)
    X_WO: RigidTransform = dataclasses.field(default_factory=RigidTransform)
    accepted: bool = False
    Q_m: float = np.inf
    scanned_surface_W: TriangleSurface = dataclasses.field(
        default_factory=lambda: empty_surface("W")
    )

    def __deepcopy__(self, memo) -> "_Held":
        # Drake clones abstract state by deepcopy; a held value is never mutated, only
        # replaced, so sharing is safe — and the surfaces' Open3D ray-casting scenes
        # cannot be copied.
        return copy.copy(self)


def model_for_object(object_config, params: IdentifierParams | None = None
                     ) -> IdentificationModel:
    """The identification model of a scene object: its nominal mesh and declared symmetry."""
    from uuv_drake.plant.objects import model_mesh

    vertices, triangles = model_mesh(object_config)
    return make_identification_model(
        vertices, triangles, SYMMETRY_OF_KIND.get(object_config.kind), params
    )
