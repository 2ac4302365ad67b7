"""Identification on files or arrays: ``identify`` and the ``uuv-drake identify`` subcommand.

segment → register (the paper's eq. (1)) → verify (the paper's eq. (2)).  The answer is
"not found / not verified" (accepted False with a reason) rather than a wrong pose.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import io
import json
import os
import sys
import tempfile
import time

import numpy as np

from uuv_drake.errors import IdentificationError, UuvDrakeError
from uuv_drake.geometry import TriangleSurface
from uuv_drake.perception.clouds import principal_extents
from uuv_drake.perception.io import ModelParams, SceneCloud, check_cloud, load_model, load_scene
from uuv_drake.perception.registration import RegistrationParams, prepare_model, register
from uuv_drake.perception.segmentation import segment_object
from uuv_drake.perception.symmetry import NO_SYMMETRY, Symmetry
from uuv_drake.perception.verification import (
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
        }


def _scene(scene, units) -> SceneCloud:
    if isinstance(scene, SceneCloud):
        return scene
    if isinstance(scene, (str, bytes)) or hasattr(scene, "__fspath__"):
        return load_scene(scene, units=units)
    A = np.asarray(scene, dtype=np.float64)
    grid = A if A.ndim == 3 and A.shape[2] == 3 else None
    return SceneCloud(check_cloud(A, "scene cloud", units), grid, "array")


def _scan_surface(scene: SceneCloud, camera, center, radius, object_points, params):
    """Triangulated scan around the object: grid triangulation when organised."""
    S = np.asarray(camera, float)
    o = (center - S) / np.linalg.norm(center - S)
    limit = (1.0 + params.scan_crop_margin_fraction) * radius
    if scene.grid is not None:
        G = scene.grid
        rel = G - center
        with np.errstate(invalid="ignore"):
            off = np.linalg.norm(rel - (rel @ o)[..., None] * o, axis=-1)
            keep = off <= limit
        rows, cols = np.where(keep)
        if len(rows) == 0:
            return None
        r0, r1, c0, c1 = rows.min(), rows.max() + 1, cols.min(), cols.max() + 1
        k = max(1, int(np.ceil(np.sqrt((r1 - r0) * (c1 - c0) / params.max_scan_grid_cells))))
        sub = G[r0:r1:k, c0:c1:k].copy()
        sub[~keep[r0:r1:k, c0:c1:k]] = np.nan
        return grid_triangulate(sub, params.verification)
    rel = scene.points - center
    off = np.linalg.norm(rel - np.outer(rel @ o, o), axis=1)
    return triangulate_unorganised(scene.points[off <= limit], S, params.verification)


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
    camera_position: S in scene coordinates; default the origin (a camera's cloud is in its
    own frame).  Raises InputDataError on bad input; a missing or unverified object is
    answered with accepted=False and a reason.
    """
    params = params or IdentificationParams()
    params.registration.seed = seed
    model_cloud = load_model(model, params=params.model)
    scene_cloud = _scene(scene, params.model.units)
    camera = np.zeros(3) if camera_position is None else np.asarray(camera_position, float)
    t0 = time.perf_counter()
    prepared = prepare_model(
        model_cloud.points, model_cloud.normals, symmetry=symmetry or NO_SYMMETRY,
        params=params.registration,
    )  # fmt: skip

    def not_found(reason: str) -> IdentificationResult:
        return IdentificationResult(
            np.eye(4), 0.0, float("nan"), float("nan"), False,
            1e3 * (time.perf_counter() - t0), reason=reason,
        )  # fmt: skip

    try:
        segment = segment_object(
            scene_cloud.points, principal_extents(model_cloud.points), params.registration
        )
        reg = register(prepared, segment.points, camera, params=params.registration)
    except IdentificationError as exc:
        return not_found(str(exc))
    X = reg.X_SM
    center = reg.aligned_model_points.mean(axis=0)  # H_D of eq. (2)
    if model_cloud.surface is not None:
        model_surface = model_cloud.surface.transformed(X, "C")
    else:
        model_surface = triangulate_unorganised(
            reg.aligned_model_points[_facing(reg.aligned_model_points, camera)], camera,
            params.verification,
        )  # fmt: skip
    radius = 0.5 * prepared.diameter_m
    scan_surface = _scan_surface(scene_cloud, camera, center, radius, segment.points, params)
    if scan_surface is None or len(scan_surface.triangles) == 0:
        result = not_found("no scan surface around the identified pose; object out of view")
        result.pose = X
        return result
    v = verify(scan_surface, model_surface, camera, center=center, params=params.verification,
               camera=params.camera)
    return IdentificationResult(
        pose=X,
        fitness=reg.fitness,
        inlier_rmse_m=reg.inlier_rmse_m,
        Q_m=v.Q_m,
        accepted=v.accepted,
        time_ms=1e3 * (time.perf_counter() - t0),
        threshold_m=v.threshold_m,
        hit_fraction=v.hit_fraction,
        range_m=float(np.linalg.norm(center - camera)),
        reason=v.reason,
        n_object_points=len(segment.points),
        scan_surface=scan_surface,
        model_surface_aligned=model_surface,
    )


def _facing(points: np.ndarray, camera: np.ndarray) -> np.ndarray:
    from uuv_drake.perception.registration import remove_hidden_points

    return remove_hidden_points(points, camera)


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


def identify_main(argv: list[str] | None = None) -> int:
    """Body of ``uuv-drake identify --model FILE --scene FILE [--json]``.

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
    captured = _Captured()
    try:
        args = parser.parse_args(argv)
        with _output_captured(captured):
            import open3d as o3d

            with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
                result = identify(args.model, args.scene, seed=args.seed)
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
        print(f"  Q {result.Q_m * 1e3:.2f} mm (threshold {result.threshold_m * 1e3:.2f} mm)"
              f"  time {result.time_ms:.0f} ms")  # fmt: skip
    return EXIT_ACCEPTED if result.accepted else EXIT_NOT_ACCEPTED
