"""Identification on files or arrays: ``identify`` and the ``uuv-drake identify`` subcommand.

segment → register (the paper's eq. (1)) → verify (the paper's eq. (2)).  The answer is
"not found / not verified" (accepted False with a reason) rather than a wrong pose.
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import dataclasses
import hashlib
import io
import json
import os
import sys
import tempfile
import time

import numpy as np

from uuv_drake.errors import IdentificationError, InputDataError, UuvDrakeError
from uuv_drake.geometry import TriangleSurface
from uuv_drake.perception.io import ModelParams, SceneCloud, check_cloud, load_model, load_scene
from uuv_drake.perception.registration import (
    RegistrationParams,
    prepare_model,
    register,
    scaled_lengths,
)
from uuv_drake.perception.segmentation import on_planes, segment_object
from uuv_drake.perception.symmetry import NO_SYMMETRY, Symmetry
from uuv_drake.perception.verification import (
    PosedSurface,
    StereoDepthModel,
    VerificationParams,
    grid_triangulate,
    triangulate_unorganised,
    verify,
)


@dataclasses.dataclass
class IdentificationParams:
    """All parameters of one identification from files or arrays (``identify``,
    ``uuv-drake identify``); the simulation's identifier takes ``identifier.IdentifierParams``."""

    model: ModelParams = dataclasses.field(default_factory=ModelParams)
    registration: RegistrationParams = dataclasses.field(default_factory=RegistrationParams)
    verification: VerificationParams = dataclasses.field(default_factory=VerificationParams)
    camera: StereoDepthModel = dataclasses.field(default_factory=StereoDepthModel)
    """The depth error of the camera that took the scene (the verification threshold)."""
    scan_crop_margin_fraction: float = 0.5
    """Scan points farther than (1 + this) × model radius from the line S–H_D in the image are
    left out of the triangulated scan (keeps verification cheap on full frames)."""
    max_scan_grid_cells: int = 40000
    """The cropped scan grid is strided down to about this many cells before triangulation:
    check rays need the surface, not every pixel of it."""
    prepared_model_cache_size: int = 4
    """Models prepared for registration (downsampled, normals, start rotations, search
    structures, a mesh's ray-casting scene) are kept for this many distinct models (by their
    loaded content and the registration parameters): a user identifying the same object
    again skips the preparation. 0: none kept."""
    max_threshold_fraction: float = 0.05
    """A pose is verified only when the threshold is at most this fraction of the model's
    diameter: farther away the sensor's depth noise (the threshold grows with range²) lets
    any surface of about the object's size pass, a wall as well as a mug."""
    ambiguity_fitness_margin: float = 0.05
    """Distinct poses (not equal modulo the declared symmetry) whose registration fitness is
    within this of the best one are compared by the verification …"""
    ambiguity_q_margin_fraction: float = 0.1
    """… and when two of them verify, the better one wins only when its Q is lower by more
    than this fraction of the threshold; otherwise the result is ``ambiguous``."""


@dataclasses.dataclass
class IdentificationResult:
    """Pose of a known object in a scene and whether eq. (2) verified it."""

    pose: np.ndarray
    """4×4 X_SM: maps model coordinates into scene coordinates (identity when not found)."""
    fitness: float
    inlier_rmse_m: float
    Q_m: float
    accepted: bool
    time_ms: float
    threshold_m: float = float("nan")
    hit_fraction: float = 0.0
    range_m: float = float("nan")
    reason: str = ""
    n_object_points: int = 0
    scan_surface: TriangleSurface | None = None
    model_surface_aligned: TriangleSurface | None = None
    ambiguous: bool = False
    """Two or more distinct poses fit and verify almost equally (a symmetric object without
    a declared symmetry): ``pose`` is one of ``candidates``, not the only answer."""
    candidates: list = dataclasses.field(default_factory=list)
    """The poses compared: dicts of pose, fitness, inlier_rmse_m, Q_m, accepted, reason."""
    camera_position: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(3))
    """S, the camera position in scene coordinates that visibility and the check rays used."""
    camera_source: str = "origin"
    """Where S came from: "given", "PCD VIEWPOINT" or "origin" (assumed)."""
    model_prepared_before: bool = False
    """The model was prepared by an earlier call (``prepared_model_cache_size``): time_ms
    then leaves out the preparation."""
    stage_ms: dict = dataclasses.field(default_factory=dict)
    """Wall time of each stage [ms]: preparation, segmentation, registration, verification."""

    def to_json_dict(self) -> dict:
        """JSON-ready dict; the first keys are pose, fitness, inlier_rmse_m, Q_m, accepted, time_ms."""

        def num(x):
            return float(x) if np.isfinite(x) else None

        return {
            "pose": np.asarray(self.pose).tolist(),
            "fitness": float(self.fitness),
            "inlier_rmse_m": num(self.inlier_rmse_m),
            "Q_m": num(self.Q_m),
            "accepted": bool(self.accepted),
            "time_ms": float(self.time_ms),
            "threshold_m": num(self.threshold_m),
            "hit_fraction": float(self.hit_fraction),
            "range_m": num(self.range_m),
            "reason": self.reason,
            "n_object_points": int(self.n_object_points),
            "ambiguous": bool(self.ambiguous),
            "candidates": [
                {k: (num(v) if isinstance(v, float) else v) for k, v in c.items()}
                for c in self.candidates
            ],
            "camera_position": np.asarray(self.camera_position, float).tolist(),
            "camera_source": self.camera_source,
            "model_prepared_before": bool(self.model_prepared_before),
            "stage_ms": {k: float(v) for k, v in self.stage_ms.items()},
        }


def _scene(scene, units) -> SceneCloud:
    if isinstance(scene, SceneCloud):
        return scene
    if isinstance(scene, (str, bytes)) or hasattr(scene, "__fspath__"):
        return load_scene(scene, units=units)
    A = np.asarray(scene, dtype=np.float64)
    grid = A if A.ndim == 3 and A.shape[2] == 3 else None
    return SceneCloud(check_cloud(A, "scene cloud", units), grid, "array")


_BOX_STRIDE_PX = 4
"""Pixel stride of the first look for the object's pixel box (a 4-pixel margin added)."""


def _scan_surface(scene: SceneCloud, camera, center, radius, segment, params):
    """Triangulated scan around the object: grid triangulation when organised.

    The points of the planes that segmentation removed (the table under a mug) are left
    out, as ``identifier`` does: the model ends where it stands on the table, and the table
    around it is no object matter the model should explain.
    """
    plane_distance = scaled_lengths(params.registration, 2.0 * radius).plane_distance_m
    S = np.asarray(camera, float)
    o = (center - S) / np.linalg.norm(center - S)
    limit = (1.0 + params.scan_crop_margin_fraction) * radius
    def near_axis(G):
        rel = G - center
        with np.errstate(invalid="ignore"):
            return np.linalg.norm(rel - (rel @ o)[..., None] * o, axis=-1) <= limit

    if scene.grid is not None:
        # The pixel box first on every BOX_STRIDE_PX-th pixel, then the pixels inside it.
        G, b = scene.grid, _BOX_STRIDE_PX
        rows, cols = np.where(near_axis(G[::b, ::b]))
        if len(rows) == 0:
            return None
        r0, r1 = max(0, (rows.min() - 1) * b), min(len(G), (rows.max() + 2) * b)
        c0, c1 = max(0, (cols.min() - 1) * b), min(G.shape[1], (cols.max() + 2) * b)
        k = max(1, int(np.ceil(np.sqrt((r1 - r0) * (c1 - c0) / params.max_scan_grid_cells))))
        sub = G[r0:r1:k, c0:c1:k].copy()
        sub[~near_axis(sub) | on_planes(sub, segment.planes, plane_distance)] = np.nan
        return grid_triangulate(sub, params.verification)
    near = scene.points[near_axis(scene.points)]
    near = near[~on_planes(near, segment.planes, plane_distance)]
    return triangulate_unorganised(near, S, params.verification)


def identify(
    model,
    scene,
    *,
    camera_position=None,
    symmetry: Symmetry | None = None,
    seed: int = 0,
    params: IdentificationParams | None = None,
) -> IdentificationResult:
    """Find and verify a known object in a scene cloud.

    model: a mesh or cloud file path, a TriangleSurface, or an (M, 3) array; scene: a cloud
    file path (PLY, PCD, XYZ), an (N, 3) array, or an organised (H, W, 3) grid, in metres.
    camera_position: S in scene coordinates; default a PCD scene's VIEWPOINT, else the origin
    (a camera's cloud is in its own frame).  The clusters of the model's size are tried
    best size match first until one verifies; near-equal distinct poses are compared by the
    verification (``ambiguous`` when it cannot tell them apart).  Raises InputDataError on
    bad input; a missing or unverified object is answered with accepted=False and a reason.
    See docs/identification.md.
    """
    params = params or IdentificationParams()
    params.registration.seed = seed
    model_cloud = load_model(model, params=params.model)
    scene_cloud = _scene(scene, params.model.units)
    camera, camera_source = _camera(camera_position, scene_cloud)
    # SciPy's KD-tree module takes ~1 s to import in a fresh process (the CLI's): start-up,
    # not identification; time_ms counts from here.
    import scipy.spatial  # noqa: F401

    t0 = time.perf_counter()
    stage_ms = dict.fromkeys(("preparation", "segmentation", "registration", "verification"),
                             0.0)  # fmt: skip

    @contextlib.contextmanager
    def stage(name):
        t = time.perf_counter()
        yield
        stage_ms[name] += 1e3 * (time.perf_counter() - t)

    with stage("preparation"):
        model_cloud, prepared, prepared_before = _prepared(model_cloud, symmetry or NO_SYMMETRY,
                                                           params)  # fmt: skip

    def not_found(reason: str) -> IdentificationResult:
        return IdentificationResult(
            np.eye(4), 0.0, float("nan"), float("nan"), False,
            1e3 * (time.perf_counter() - t0), reason=reason, camera_position=camera,
            camera_source=camera_source, model_prepared_before=prepared_before,
            stage_ms=stage_ms,
        )  # fmt: skip

    try:
        with stage("segmentation"):
            segment = segment_object(scene_cloud.points, prepared.extents_m, params.registration)
    except IdentificationError as exc:
        return not_found(str(exc))
    first = None
    for i in range(len(segment.clusters)):
        try:
            with stage("segmentation"):
                points = segment.object_points(i)
            with stage("registration"):
                registration = register(prepared, points, camera, params=params.registration)
        except IdentificationError as exc:
            first = first or not_found(str(exc))
            continue
        with stage("verification"):
            result = _best_pose(registration, model_cloud, prepared, scene_cloud, segment,
                                camera, params)  # fmt: skip
        result.n_object_points = len(points)
        first = first or result
        if result.accepted:
            break
    else:
        result = first
        if len(segment.clusters) > 1:
            result.reason += (f" (the best of {len(segment.clusters)} clusters of the model's "
                              "size; none verified)")  # fmt: skip
    result.camera_position, result.camera_source = camera, camera_source
    result.model_prepared_before, result.stage_ms = prepared_before, stage_ms
    result.time_ms = 1e3 * (time.perf_counter() - t0)
    return result


_prepared_models: collections.OrderedDict = collections.OrderedDict()
"""(content digest, registration parameters, symmetry) → (ModelCloud, PreparedModel), the
most recently used last."""


def _prepared(model_cloud, symmetry: Symmetry, params: IdentificationParams):
    """(model cloud, its PreparedModel, whether an earlier call prepared it): prepared once
    per distinct model content, registration parameters and symmetry (an LRU of
    ``prepared_model_cache_size``).  The cached model cloud is returned too: a mesh's
    ray-casting scene, built on its first check ray, is kept with it."""
    digest = hashlib.blake2b(digest_size=16)
    for A in (model_cloud.points, model_cloud.normals,
              *((model_cloud.surface.vertices, model_cloud.surface.triangles)
                if model_cloud.surface is not None else ())):  # fmt: skip
        if A is not None:
            digest.update(np.ascontiguousarray(A).tobytes())
    key = (digest.hexdigest(), repr(params.registration), repr(symmetry))
    if key in _prepared_models:
        _prepared_models.move_to_end(key)
        return (*_prepared_models[key], True)
    prepared = prepare_model(model_cloud.points, model_cloud.normals, symmetry=symmetry,
                             params=params.registration, surface=model_cloud.surface)
    if params.prepared_model_cache_size > 0:
        _prepared_models[key] = (model_cloud, prepared)
        while len(_prepared_models) > params.prepared_model_cache_size:
            _prepared_models.popitem(last=False)
    return model_cloud, prepared, False


def _camera(camera_position, scene: SceneCloud) -> tuple[np.ndarray, str]:
    """S and where it came from: given, the PCD's VIEWPOINT, or assumed at the origin."""
    if camera_position is not None:
        S = np.asarray(camera_position, dtype=float).reshape(-1)
        if S.shape != (3,) or not np.isfinite(S).all():
            raise InputDataError(f"camera position {camera_position!r} is not 3 finite numbers "
                                 "(x, y, z in the scene's frame, metres)")  # fmt: skip
        return S, "given"
    if scene.viewpoint is not None:
        return np.asarray(scene.viewpoint[:3], dtype=float), "PCD VIEWPOINT"
    return np.zeros(3), "origin"


def _best_pose(registration, model_cloud, prepared, scene_cloud, segment, camera, params):
    """Verify the registered pose and its near-equal alternatives; the best, or ambiguous.

    Poses within ``ambiguity_fitness_margin`` of the best fitness are each verified (eq. 2);
    one that verifies beats those that do not, and of two that verify the one with the lower
    Q wins when lower by more than ``ambiguity_q_margin_fraction`` of the threshold, else
    the answer is ambiguous (both are listed).  Truly symmetric twins never get here when
    the symmetry is declared: registration treats them as one pose.
    """
    poses = [registration] + [
        r for r in registration.alternatives
        if r.fitness >= registration.fitness - params.ambiguity_fitness_margin
    ]  # fmt: skip
    results = [_verified(r, model_cloud, prepared, scene_cloud, segment, camera, params)
               for r in poses]  # fmt: skip
    order = sorted(range(len(results)), key=lambda k: (
        not results[k].accepted, results[k].Q_m if np.isfinite(results[k].Q_m) else np.inf,
    ))  # fmt: skip
    best = results[order[0]]
    if len(results) > 1:
        best.candidates = [_summary(results[k]) for k in order]
        runner_up = results[order[1]]
        if best.accepted and runner_up.accepted:
            gap = runner_up.Q_m - best.Q_m
            best.ambiguous = bool(gap <= params.ambiguity_q_margin_fraction * best.threshold_m)
    if best.ambiguous:
        best.reason += (f"; ambiguous: {sum(r.accepted for r in results)} distinct poses "
                        "verify almost equally (declare the object's symmetry if it has one)")
    return best


def _summary(result: IdentificationResult) -> dict:
    return {"pose": np.asarray(result.pose).tolist(), "fitness": float(result.fitness),
            "inlier_rmse_m": float(result.inlier_rmse_m), "Q_m": float(result.Q_m),
            "accepted": bool(result.accepted), "reason": result.reason}  # fmt: skip


def _verified(reg, model_cloud, prepared, scene_cloud, segment, camera, params
              ) -> IdentificationResult:
    """One registered pose checked by eq. (2) against the triangulated scan around it."""
    X = reg.X_SM
    center = reg.aligned_model_points.mean(axis=0)  # H_D of eq. (2)
    if model_cloud.surface is not None:
        model_surface = PosedSurface(model_cloud.surface, X, "C")
    else:
        # A cloud model: its points as the camera would see them, z-buffered and triangulated.
        model_surface = triangulate_unorganised(reg.aligned_model_points, camera,
                                                params.verification)
    radius = 0.5 * prepared.diameter_m
    scan_surface = _scan_surface(scene_cloud, camera, center, radius, segment, params)
    range_m = float(np.linalg.norm(center - camera))
    result = IdentificationResult(
        pose=X, fitness=reg.fitness, inlier_rmse_m=reg.inlier_rmse_m, Q_m=float("nan"),
        accepted=False, time_ms=0.0, range_m=range_m, scan_surface=scan_surface,
        model_surface_aligned=(model_surface.as_surface()
                               if isinstance(model_surface, PosedSurface) else model_surface),
    )  # fmt: skip
    if scan_surface is None:
        # No scan near the pose (a registration that ended off the cluster): every check
        # ray misses the scan, and verify says so in its own words.
        scan_surface = result.scan_surface = TriangleSurface(np.zeros((0, 3)),
                                                             np.zeros((0, 3), int), "C")
    v = verify(scan_surface, model_surface, camera, center=center, params=params.verification,
               camera=params.camera)
    result.Q_m, result.accepted, result.reason = v.Q_m, v.accepted, v.reason
    result.threshold_m, result.hit_fraction = v.threshold_m, v.hit_fraction
    limit = params.max_threshold_fraction * prepared.diameter_m
    if v.threshold_m > limit:
        result.accepted = False
        result.reason = (
            f"not verifiable at {range_m:.2f} m: the depth noise there sets a "
            f"{v.threshold_m * 1e3:.1f} mm threshold, over {limit * 1e3:.1f} mm "
            f"({params.max_threshold_fraction:.0%} of the model's {prepared.diameter_m:.2f} m); "
            "scan closer"
        )
    return result


EXIT_ACCEPTED = 0
EXIT_NOT_ACCEPTED = 1
# Exit status 2 (bad input) belongs to uuv_drake.cli: identify_main raises the UuvDrakeError
# and the CLI prints it as its one error line, as for every subcommand.

_IDENTIFY_EPILOG = """\
exit status:
  0  the object was found and verified (accepted)
  1  it was not: not found in the scene, or the check paths did not verify it
  2  bad input: a missing, unreadable or empty file, all-NaN points, coordinates in
     millimetres or otherwise implausible, a bad option

output:
  Without --json, a short report on stdout.  With --json, stdout holds exactly one JSON
  document and nothing else, for each of these exit statuses: for 0 and 1 the result (its
  first keys pose, fitness, inlier_rmse_m, Q_m, accepted, time_ms); for 2 {"error": MESSAGE}.
  Bad input is also the one line "uuv-drake: error: MESSAGE" on stderr, and nothing else
  there.  What Open3D and Drake print themselves never reaches stdout: after a result it
  goes to stderr, and with bad input it is dropped."""


class _ArgumentParser(argparse.ArgumentParser):
    """argparse whose errors are one-line UuvDrakeErrors (exit 2, no usage block)."""

    def error(self, message: str):
        raise UuvDrakeError(f"{self.prog}: {message} (see {self.prog} --help)")


def _wants_json(argv: list[str]) -> bool:
    """Whether argv asks for --json (as argparse reads it, abbreviations included), so that
    an error in the other arguments is answered in JSON too."""
    parser = _ArgumentParser(add_help=False)
    parser.add_argument("--json", action="store_true")
    try:
        return parser.parse_known_args(argv)[0].json
    except UuvDrakeError:
        return False


@dataclasses.dataclass
class _Captured:
    text: str = ""


@contextlib.contextmanager
def _output_captured(captured: _Captured):
    """Everything written inside to file descriptors 1 and 2 (Open3D's C++ log, RPly, Drake's
    spdlog) and to sys.stdout / sys.stderr goes into ``captured.text`` instead."""
    sys.stdout.flush()
    sys.stderr.flush()
    try:
        saved = (os.dup(1), os.dup(2))
    except OSError:  # no descriptors to redirect (closed): nothing native can leak there
        saved = None
    python_text = io.StringIO()
    with (
        tempfile.TemporaryFile() as sink,
        contextlib.redirect_stdout(python_text),
        contextlib.redirect_stderr(python_text),
    ):
        if saved:
            os.dup2(sink.fileno(), 1)
            os.dup2(sink.fileno(), 2)
        try:
            yield captured
        finally:
            if saved:
                os.dup2(saved[0], 1)
                os.dup2(saved[1], 2)
                os.close(saved[0])
                os.close(saved[1])
            sink.seek(0)
            native = sink.read().decode("utf-8", errors="replace")
            captured.text = native + python_text.getvalue()


def _xyz(text: str) -> np.ndarray:
    """argparse type of --camera: three comma-separated finite numbers."""
    try:
        S = np.array([float(x) for x in text.split(",")])
    except ValueError:
        S = np.zeros(0)
    if S.shape != (3,) or not np.isfinite(S).all():
        raise argparse.ArgumentTypeError(f"'{text}' is not X,Y,Z (three numbers in metres)")
    return S


def identify_main(argv: list[str] | None = None) -> int:
    """Body of ``uuv-drake identify --model FILE --scene FILE [--camera X,Y,Z] [--json]``.

    Returns the exit status, 0 accepted or 1 not accepted; bad input raises the
    UuvDrakeError that ``uuv_drake.cli.main`` prints as its one error line (exit 2), after
    the JSON error document on stdout when --json is given.  See ``_IDENTIFY_EPILOG``.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = _ArgumentParser(
        prog="uuv-drake identify",
        description="Find a known object (mesh or cloud) in a scanned point cloud and verify it.",
        epilog=_IDENTIFY_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--model", required=True, help="model mesh (OBJ/STL/PLY) or cloud")
    parser.add_argument("--scene", required=True, help="scene cloud (PLY/PCD/XYZ) in metres")
    parser.add_argument(
        "--json", action="store_true",
        help="print exactly one JSON document on stdout (the result, or {\"error\": ...})",
    )  # fmt: skip
    parser.add_argument("--seed", type=int, default=0, help="random seed of the registration")
    parser.add_argument(
        "--camera", type=_xyz, default=None, metavar="X,Y,Z",
        help="camera position in the scene's frame [m] (default: the PCD's VIEWPOINT, else the "
             "origin); hidden-point removal and the check rays' direction depend on it",
    )  # fmt: skip
    captured = _Captured()
    try:
        args = parser.parse_args(argv)
        with _output_captured(captured):
            import open3d as o3d

            with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
                result = identify(args.model, args.scene, seed=args.seed,
                                  camera_position=args.camera)
    except UuvDrakeError as exc:
        # The error line is the whole of stderr: what the libraries said before it is dropped.
        if _wants_json(argv):
            print(json.dumps({"error": " ".join(str(exc).split())}))
        raise
    except BaseException:
        sys.stderr.write(captured.text)  # an unexpected failure: keep what led to it
        raise
    sys.stderr.write(captured.text)
    if args.json:
        print(json.dumps(result.to_json_dict()))
    else:
        p = result.pose[:3, 3]
        status = "accepted" if result.accepted else "NOT accepted"
        print(f"{status}: {result.reason}")
        print(f"  position [m]   {p[0]:+.4f} {p[1]:+.4f} {p[2]:+.4f}")
        print(f"  fitness {result.fitness:.3f}  inlier RMSE {result.inlier_rmse_m * 1e3:.2f} mm")
        print(f"  Q {result.Q_m * 1e3:.2f} mm (threshold {result.threshold_m * 1e3:.2f} mm at "
              f"range {result.range_m:.2f} m)  time {result.time_ms:.0f} ms")  # fmt: skip
        S = result.camera_position
        print(f"  camera [m]     {S[0]:+.4f} {S[1]:+.4f} {S[2]:+.4f} ({result.camera_source})")
        if result.ambiguous:
            print(f"  ambiguous: {len(result.candidates)} poses compared, more than one verifies")
    return EXIT_ACCEPTED if result.accepted else EXIT_NOT_ACCEPTED
