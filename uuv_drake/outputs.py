"""The output folder of a run: checked before anything runs, written atomically, never
anything of the user's deleted.

A run writes into a hidden staging folder beside ``--out`` and renames it into place
at the end. The finished folder holds a marker file, ``.uuv-drake``, with the command
that wrote it and the list of files it wrote. A later run may replace an existing
``--out`` only when that marker is there and the folder holds nothing the marker does
not list (a file the user added is refused, not deleted); an empty folder is used as
it is; any other existing path is refused before anything is simulated.

A staging folder holds ``.uuv-drake-staging`` with its process id, so a run killed by
SIGKILL (SIGTERM and Ctrl-C clean up at once) leaves a folder that the next run in the
same place removes once that process is gone.

The replay, ``recording.html`` (:func:`write_recording`), is Meshcat's StaticHtml of the
run with a default view of the work, the planned paths and the tool's trace drawn in
(docs/replay.md).
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import tempfile
from pathlib import Path

import numpy as np

from uuv_drake.errors import OutputFolderError

MARKER = ".uuv-drake"
"""Marker file of a folder that uuv-drake wrote (JSON: command, files)."""
STAGING_MARKER = ".uuv-drake-staging"
"""Marker file of a staging folder (its process id)."""
STAGING_PREFIX = ".uuv_drake_run_"

__all__ = ["MARKER", "check_out_folder", "staged_out_folder", "write_recording"]


def _foreign_entries(out: Path) -> list[str]:
    """Paths under ``out`` (relative) that its marker does not list; [MARKER] if unmarked."""
    marker = out / MARKER
    if not marker.is_file():
        return [MARKER]
    try:
        listed = set(json.loads(marker.read_text())["files"])
    except (OSError, ValueError, KeyError, TypeError):
        return [MARKER]
    foreign = []
    for path in sorted(out.rglob("*")):
        relative = path.relative_to(out).as_posix()
        if path.is_dir() and not path.is_symlink():
            continue
        if relative != MARKER and relative not in listed:
            foreign.append(relative)
    return foreign


def check_out_folder(out: Path) -> None:
    """Raise OutputFolderError unless a run may write ``out``: a new path in a writable
    folder, an empty folder, or a folder an earlier run wrote and nobody added to."""
    out = Path(out)
    if out.is_symlink() or (out.exists() and not out.is_dir()):
        raise OutputFolderError(f"--out {out} is an existing file; name a folder")
    if out.is_dir():
        if not any(out.iterdir()):
            parent_ok = os.access(out, os.W_OK | os.X_OK)
            if not parent_ok:
                raise OutputFolderError(f"--out {out} is not writable")
            return
        foreign = _foreign_entries(out)
        if foreign == [MARKER]:
            raise OutputFolderError(
                f"--out {out} exists and was not written by uuv-drake (no {MARKER} in it); "
                "name a new or empty folder, or remove it yourself")
        if foreign:
            raise OutputFolderError(
                f"--out {out} holds '{foreign[0]}' that uuv-drake did not write"
                + (f" (and {len(foreign) - 1} more)" if len(foreign) > 1 else "")
                + "; move it away or name another folder")
        if not os.access(out.parent if str(out.parent) else Path("."), os.W_OK | os.X_OK):
            raise OutputFolderError(f"--out {out}: its folder {out.parent} is not writable")
        return
    ancestor = out.parent
    while not ancestor.exists() and ancestor != ancestor.parent:
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise OutputFolderError(f"--out {out} lies below {ancestor}, which is a file")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise OutputFolderError(f"--out {out}: {ancestor} is not writable")


def _process_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _remove_stale_staging(parent: Path) -> None:
    """Staging folders in ``parent`` whose run is gone (killed with SIGKILL)."""
    for folder in parent.glob(STAGING_PREFIX + "*"):
        marker = folder / STAGING_MARKER
        try:
            pid = int(marker.read_text())
        except (OSError, ValueError):
            continue
        if not _process_alive(pid):
            shutil.rmtree(folder, ignore_errors=True)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def _terminate_as_interrupt():
    """SIGTERM raises KeyboardInterrupt inside the block, so ``finally`` clauses run."""
    def handler(signum, frame):
        raise KeyboardInterrupt

    try:
        previous = signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread: leave signals alone
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


@contextlib.contextmanager
def staged_out_folder(out: Path, command: str = ""):
    """Yield a staging folder for a run's outputs; on success it replaces ``out``.

    Checks ``out`` first (OutputFolderError), and on any exception, Ctrl-C or SIGTERM
    removes the staging folder and leaves ``out`` as it was."""
    check_out_folder(Path(out))
    out = Path(out).absolute()
    parent = out.parent
    parent.mkdir(parents=True, exist_ok=True)
    _remove_stale_staging(parent)
    with _terminate_as_interrupt():
        staging = Path(tempfile.mkdtemp(prefix=STAGING_PREFIX, dir=parent))
        try:
            (staging / STAGING_MARKER).write_text(str(os.getpid()))
            yield staging
            (staging / STAGING_MARKER).unlink()
            files = sorted(p.relative_to(staging).as_posix() for p in staging.rglob("*")
                           if not p.is_dir())
            (staging / MARKER).write_text(json.dumps({"command": command, "files": files},
                                                     indent=1) + "\n")
            mode = 0o777 & ~_umask()
            for folder in [staging, *(p for p in staging.rglob("*") if p.is_dir())]:
                folder.chmod(mode)
            _replace(out, staging)
        finally:
            shutil.rmtree(staging, ignore_errors=True)


def record_file(out: Path, relative: str) -> None:
    """List ``relative`` (a file written later into a finished run's folder ``out``, such
    as a regenerated ``paper_comparison.md``) in the folder's marker, so that a later run
    may still replace the folder; nothing when ``out`` has no readable marker."""
    marker = Path(out) / MARKER
    try:
        content = json.loads(marker.read_text())
        files = set(content["files"])
    except (OSError, ValueError, KeyError, TypeError):
        return
    if relative not in files:
        content["files"] = sorted(files | {relative})
        marker.write_text(json.dumps(content, indent=1) + "\n")


def _replace(out: Path, staging: Path) -> None:
    """Rename ``staging`` to ``out``; an existing ``out`` (checked again: marked and
    holding only its own files, or empty) is moved aside first and then removed."""
    if out.exists():
        check_out_folder(out)
        old = Path(tempfile.mkdtemp(prefix=STAGING_PREFIX, dir=out.parent))
        old.rmdir()
        out.rename(old)
        try:
            staging.rename(out)
        except OSError:
            old.rename(out)
            raise
        shutil.rmtree(old, ignore_errors=True)
    else:
        staging.rename(out)


# The replay, recording.html: Meshcat's StaticHtml of the run, opened on a view of the
# whole work, with the planned paths and the tool's trace drawn into it.

REPLAY_PREFIX = "/replay"
"""Meshcat path of what the replay adds to the visualiser's scene (``/drake/...``)."""
REPLAY_VIEW_FROM_W = (0.6, -1.0, 0.15)
"""Direction from the view's target to the default camera, W (not normalised): from the
starboard side, ahead and a little above the arm. The arm hangs under the hull: a
camera at the hull's height or above sees the hull's flank in front of the arm, which
is what the replay used to open on."""
REPLAY_FRAMING_MARGIN_M = 0.4
"""Added to the radius of the framed body origins and path points [m]: the bodies
reach beyond their origins (the barrel's half length is 0.45 m)."""
MESHCAT_FOV_DEG = 75.0
"""Vertical field of view of Meshcat's default perspective camera [deg]."""
FRAMING_STATES = 20
"""Logged plant states whose body origins the default view frames (start to end)."""
PLANNED_PATH_SPACING_M = 0.005
"""Spacing of the drawn planned paths [m] (that of ``paths/*.csv``)."""
PLANNED_PATH_RADIUS_M = 0.002
"""Radius of the tube drawn along a planned path [m] (WebGL draws lines 1 px wide)."""
PLANNED_PATH_LIFT_M = 0.004
"""The planned path is drawn this far out of the surface (against the approach
direction), over the trace that follows it within millimetres [m]."""
TUBE_SIDES = 8
"""Sides of the drawn tube's cross-section."""
TRACE_SPACING_M = 0.002
"""Least spacing of the drawn contact points [m]."""
TRACE_LIFT_M = 0.001
"""The trace is drawn this far out along the surface normal, above the barrel's mesh [m]."""
TRACE_POINT_SIZE_M = 0.012
"""Size of a drawn contact point [m]: the trace is a band about as wide as the 90 N
contact patch, the planned path a thin line along it."""
PLANNED_PATH_RGBA = (0.1, 0.85, 0.2, 1.0)
TRACE_RGBA = (1.0, 0.25, 0.1, 1.0)


def write_recording(meshcat, path: Path, diagram, logs: dict, planned=None) -> None:
    """Write ``meshcat``'s recording to ``path`` (StaticHtml) after drawing into its scene
    the planned tool paths (``planned``: the run's PlannedPath list) and the tool's true
    contact points (``logs["tool_contact_W"]``, see :func:`draw_replay_overlays`), and
    a default camera that frames the arm, the tool, the objects and the paths over the
    whole run (the vehicle's underside, where the arm hangs, in view)."""
    paths = {}
    for plan in planned or []:
        _, sampled = plan.smooth.sample(PLANNED_PATH_SPACING_M)
        paths[plan.name] = sampled.points - PLANNED_PATH_LIFT_M * sampled.approach
    trace = (tool_trace_points(logs["tool_contact_W"][1]) if "tool_contact_W" in logs
             else np.zeros((0, 3)))
    draw_replay_overlays(meshcat, paths, trace)
    set_replay_view(meshcat, np.vstack([framing_points(diagram, logs), *paths.values()]))
    Path(path).write_text(meshcat.StaticHtml())


def draw_replay_overlays(meshcat, paths: dict[str, np.ndarray], trace_W: np.ndarray) -> None:
    """Draw each of ``paths`` (name -> (N, 3) points in W) as a tube at
    ``/replay/planned/<name>`` and the contact points ``trace_W`` (M, 3) as dots at
    ``/replay/tool_trace`` (nothing there when M = 0)."""
    from pydrake.geometry import Rgba

    for name, points in paths.items():
        vertices, faces = tube_mesh(points, PLANNED_PATH_RADIUS_M)
        meshcat.SetTriangleMesh(f"{REPLAY_PREFIX}/planned/{name}",
                                np.asfortranarray(vertices.T),
                                np.asfortranarray(faces.T, dtype=np.int32),
                                Rgba(*PLANNED_PATH_RGBA))
    if len(trace_W):
        meshcat.SetObject(f"{REPLAY_PREFIX}/tool_trace", _point_cloud(trace_W),
                          TRACE_POINT_SIZE_M, Rgba(*TRACE_RGBA))


def set_replay_view(meshcat, framed_W: np.ndarray) -> None:
    """Point Meshcat's default camera at ``framed_W`` (:func:`default_view`) and hide its
    grid, which lies in the plane z = 0, through the hull: no floor under water."""
    camera, target = default_view(framed_W)
    meshcat.SetCameraPose(camera, target)
    meshcat.SetProperty("/Grid", "visible", False)


def framing_points(diagram, logs: dict) -> np.ndarray:
    """(N, 3) origins in W of the arm's, the tool's and the objects' bodies at
    FRAMING_STATES logged states from the run's start to its end. The hull is left out:
    it is 2 m long, and framed whole it would leave the arm a few pixels; the arm's base
    is under it, so its underside and flank are in view."""
    scene = diagram.scene
    plant = scene.plant
    instances = [scene.arm, *scene.objects.values()]
    if scene.tool is not None:
        instances.append(scene.tool)
    bodies = [plant.get_body(index) for instance in instances
              for index in plant.GetBodyIndices(instance)]
    context = plant.CreateDefaultContext()
    _, x = logs["plant_state"]
    nq = plant.num_positions()
    points = []
    for k in np.unique(np.linspace(0, x.shape[1] - 1, FRAMING_STATES).round().astype(int)):
        plant.SetPositions(context, x[:nq, k])
        points += [plant.EvalBodyPoseInWorld(context, body).translation() for body in bodies]
    return np.array(points)


def default_view(points_W: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(camera, target) in W: the camera looks from REPLAY_VIEW_FROM_W at the centre of
    the points' bounding box, far enough that a sphere around them (REPLAY_FRAMING_MARGIN_M
    added to its radius) fills Meshcat's field of view."""
    points_W = np.asarray(points_W, dtype=float).reshape(-1, 3)
    target = 0.5 * (points_W.min(axis=0) + points_W.max(axis=0))
    radius = np.max(np.linalg.norm(points_W - target, axis=1)) + REPLAY_FRAMING_MARGIN_M
    direction = np.asarray(REPLAY_VIEW_FROM_W, dtype=float)
    direction /= np.linalg.norm(direction)
    distance = radius / np.sin(np.radians(MESHCAT_FOV_DEG) / 2)
    return target + distance * direction, target


def tool_trace_points(tool_contact_W: np.ndarray) -> np.ndarray:
    """(N, 3) the logged contact points of the tool (``tool_contact_W`` (10, K), see
    ToolContactTruth) where it touched, lifted TRACE_LIFT_M out along the surface normal,
    each at least TRACE_SPACING_M from the one kept before it."""
    data = np.asarray(tool_contact_W, dtype=float)
    touching = (data[6] > 0.5) & np.all(np.isfinite(data[3:10]), axis=0)
    points = (data[3:6] + TRACE_LIFT_M * data[7:10])[:, touching].T
    kept = []
    for p in points:
        if not kept or np.linalg.norm(p - kept[-1]) >= TRACE_SPACING_M:
            kept.append(p)
    return np.array(kept).reshape(-1, 3)


def tube_mesh(points: np.ndarray, radius: float, sides: int = TUBE_SIDES
              ) -> tuple[np.ndarray, np.ndarray]:
    """A closed-sided tube of ``radius`` along the polyline ``points`` (N, 3): vertices
    (N * sides, 3) and triangles (2 * (N - 1) * sides, 3), rings perpendicular to the
    polyline (parallel-transported, so the tube does not twist)."""
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    tangents = np.gradient(points, axis=0) if len(points) > 1 else np.array([[1.0, 0, 0]])
    tangents /= np.linalg.norm(tangents, axis=1, keepdims=True)
    seed = np.eye(3)[np.argmin(np.abs(tangents[0]))]
    normal = np.cross(tangents[0], seed)
    normal /= np.linalg.norm(normal)
    angles = np.linspace(0.0, 2 * np.pi, sides, endpoint=False)
    rings = []
    for p, t in zip(points, tangents):
        normal -= np.dot(normal, t) * t
        normal /= np.linalg.norm(normal)
        binormal = np.cross(t, normal)
        rings.append(p + radius * (np.outer(np.cos(angles), normal)
                                   + np.outer(np.sin(angles), binormal)))
    vertices = np.vstack(rings)
    ring = np.arange(sides)
    faces = []
    for k in range(len(points) - 1):
        a, b = k * sides + ring, k * sides + (ring + 1) % sides
        c, d = a + sides, b + sides
        faces += [np.stack([a, b, d], axis=1), np.stack([a, d, c], axis=1)]
    return vertices, np.vstack(faces).reshape(-1, 3)


def _point_cloud(points_W: np.ndarray):
    from pydrake.perception import PointCloud

    cloud = PointCloud(len(points_W))
    cloud.mutable_xyzs()[:] = points_W.T
    return cloud
