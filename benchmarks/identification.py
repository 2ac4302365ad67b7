"""Identification benchmark: time and accuracy of the barrel's identification vs range.

Prints (asserts nothing) the issue's targets and writes ``identification.csv`` and
``identification.png`` (accuracy vs range) to ``--out``:

1. one identification of the barrel at 1 m from a 1280×720 scan: time (target ≤ 100 ms);
2. error at 1 m with noise only (target ≤ 1 mm, ≤ 0.2°) and with the default 0.3 % scale
   error (target ≤ 0.5 % of range);
3. ranges × seeds × random orientations: success rate, median / 95th-percentile errors and
   time, for ours (``identifier.identify_cloud``: segment, multi-start ICP, hidden points,
   ICP, verify) and for Open3D's FPFH + RANSAC + ICP (``open3d_baseline_register``) on the
   same segmented clouds.

Clouds: the barrel mesh and the seabed are ray-cast ONCE per range with Open3D from the
camera pose of ``models/uuv.sdf`` (the same pinhole model as the camera's ``render: false``
source; VTK agrees with it to 0.2 mm median), then each seed draws new stereo noise with
``camera.stereo_cloud`` and rotates the whole cloud about the camera centre by a random
rotation: the registration then starts from a random relative orientation, which is what
"any initial orientation" means, without re-rendering. Range = distance from the camera to
the barrel's nearest surface along the optical axis (the stand-off); the centroid range
is printed as well. A trial succeeds when the pose is accepted by verification and lies
within 1 % of the centroid range and 2° (modulo the barrel's symmetry).

4. the real Kinect-class scene (``table_scene_mug_stereo_textured.pcd``, 640×480, NaNs):
   the mug cut out of it (table removed, clustered) is the model, a cloud, moved by the
   test's rigid transforms; one identification each (target ≤ 300 ms) and Open3D's FPFH +
   RANSAC + ICP on the whole scene, in the same run, and the speed ratio (target ≥ 9×).

Times are wall-clock medians; the CPU time of this process and the load average are
printed beside them (on a shared machine the wall time includes the others' work).

Usage: python benchmarks/identification.py [--quick] [--out DIR] [--seeds N] [--scene PCD]
       python benchmarks/identification.py --compare DIR [--calls N]   (item 1 against another
       checkout DIR, e.g. ``git worktree add /tmp/base <commit>``, one call each in turn)
"""

import argparse
import csv
import dataclasses
import os
import sys
import time
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from scipy.spatial.transform import Rotation

from uuv_drake.perception.baseline import open3d_baseline_register
from uuv_drake.perception.camera import StereoCameraConfig, pixel_rays, raycast_depth, stereo_cloud
from uuv_drake.perception.identifier import (
    SYMMETRY_OF_KIND,
    IdentifierParams,
    identify_cloud,
    model_for_object,
)
from uuv_drake.perception.segmentation import segment_object
from uuv_drake.perception.symmetry import rotation_error_deg
from uuv_drake.plant.objects import BARREL_RADIUS_m, ObjectConfig, barrel_mesh

RANGES_M = (0.5, 1.0, 2.0, 3.0, 5.0)
QUICK_RANGES_M = (1.0, 2.0)
SEEDS = 20
QUICK_SEEDS = 3
TIMING_REPEATS = 5
TARGET_CENTROID_RANGE_M = 1.0
SUCCESS_POSITION_FRACTION = 0.01
"""A trial succeeds within 1 % of range (the paper's figure) …"""
SUCCESS_ROTATION_DEG = 2.0
"""… and 2° modulo symmetry."""
# The camera of models/uuv.sdf with the hull at the origin: 11° aft of straight down.
X_WC = RigidTransform(RollPitchYaw(np.pi, 0.19198621771937624, 0.0), [0.95, 0.0, -0.43])


def true_depth(standoff_m: float, camera: StereoCameraConfig):
    """Ray-cast z-depth of the barrel (axis ⟂ optical axis) on a seabed; returns (depth, X_CO)."""
    import open3d as o3d

    axis_W = X_WC.rotation().matrix()[:, 2]
    p_WO = X_WC.translation() + axis_W * (standoff_m + BARREL_RADIUS_m)
    X_WO = RigidTransform(p_WO)
    V, T = barrel_mesh()
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor((V + p_WO).astype(np.float32)),
                        o3d.core.Tensor(T.astype(np.uint32)))
    z_seabed = p_WO[2] - BARREL_RADIUS_m - 0.005
    h = 50.0
    seabed = np.array([[-h, -h, z_seabed], [h, -h, z_seabed], [h, h, z_seabed], [-h, h, z_seabed]])
    scene.add_triangles(o3d.core.Tensor(seabed.astype(np.float32)),
                        o3d.core.Tensor(np.array([[0, 1, 2], [0, 2, 3]], dtype=np.uint32)))
    depth = raycast_depth(scene, X_WC, pixel_rays(camera.camera_info()).reshape(-1, 3), camera)
    return depth, X_WC.inverse() @ X_WO


def errors(X_CO_est: np.ndarray, X_CO_true: RigidTransform, symmetry) -> tuple[float, float]:
    """(position error [m], rotation error modulo symmetry [deg])."""
    p = float(np.linalg.norm(X_CO_est[:3, 3] - X_CO_true.translation()))
    r = float(rotation_error_deg(X_CO_est[:3, :3], X_CO_true.rotation().matrix(), symmetry))
    return p, r


REAL_SCENE = Path(__file__).parents[1].parent / "shared" / "data" / "table_scene_mug_stereo_textured.pcd"
REAL_TRANSFORMS = [  # (rotation vector [rad], shift [m]): those of tests/test_identify_cli.py
    ([0.0, 0.0, 0.0], [0.0, 0.0, 0.0]), ([0.0, 0.0, np.pi], [0.5, 0.0, 0.0]),
    ([np.pi, 0.0, 0.0], [0.0, 0.3, -0.4]), ([0.0, np.pi / 2, 0.0], [-0.2, 0.2, 0.2]),
    ([0.6, -0.8, 0.0], [0.1, -0.4, 0.25]), ([1.2, 1.2, 1.2], [0.3, 0.3, -0.2]),
    ([-2.0, 0.5, 1.0], [-0.4, 0.1, 0.25]), ([0.3, -2.5, 1.5], [0.0, -0.2, -0.45]),
    ([2.2, 1.8, -0.4], [0.25, -0.1, 0.1]),
]  # fmt: skip
REAL_SUCCESS_POSITION_M = 2e-3
REAL_SUCCESS_ROTATION_DEG = 0.5
REAL_BASELINE_VOXEL_M = 0.005
"""Open3D's tutorial pipeline at a voxel of 1/40 of the mug's size (its 5 cm default is
for room-sized scenes)."""
TARGET_REAL_MS = 300.0
TARGET_BARREL_MS = 100.0
TARGET_RATIO = 9.0


def timed(f):
    """(f(), wall ms, CPU ms of this process)."""
    t0, c0 = time.perf_counter(), time.process_time()
    out = f()
    return out, 1e3 * (time.perf_counter() - t0), 1e3 * (time.process_time() - c0)


def real_scene(path: Path, repeats: int) -> float | None:
    """Item 4; returns our median time [ms] (None when the scene file is missing)."""
    from uuv_drake.perception.api import identify
    from uuv_drake.perception.io import load_scene
    from uuv_drake.perception.segmentation import scene_clusters

    if not path.exists():
        print(f"\n(real scene not found at {path}; skipped)")
        return None
    scene = load_scene(path)
    mug = scene_clusters(scene.points)[0]
    print(f"\n== real scene {path.name}: {scene.grid.shape[1]}x{scene.grid.shape[0]}, "
          f"{len(scene.points)} finite points; model: the mug cut out of it ({len(mug)} points, "
          f"a cloud), {len(REAL_TRANSFORMS)} rigid transforms ==")
    cold, warm, base, base_cpu, ok_ours, ok_base = [], [], [], [], 0, 0
    stages, cpu = {"cold": [], "warm": []}, {"cold": [], "warm": []}
    for rotvec, shift in REAL_TRANSFORMS:
        R = Rotation.from_rotvec(rotvec).as_matrix()
        model = mug @ R.T + np.asarray(shift)
        X_true = np.eye(4)
        X_true[:3, :3], X_true[:3, 3] = R.T, -R.T @ np.asarray(shift)
        # The first call prepares this (new) model, the repeats find it prepared.
        times = {"cold": [], "warm": []}
        for _ in range(repeats):
            result, wall, c = timed(lambda: identify(model, scene))  # noqa: B023
            kind = "warm" if result.model_prepared_before else "cold"
            times[kind].append(wall)
            stages[kind].append(result.stage_ms)
            cpu[kind].append(c)
        cold += times["cold"]
        warm += times["warm"]
        p = np.linalg.norm(result.pose[:3, 3] - X_true[:3, 3])
        r = rotation_error_deg(result.pose[:3, :3], X_true[:3, :3])
        good = result.accepted and not result.ambiguous and p <= REAL_SUCCESS_POSITION_M and (
            r <= REAL_SUCCESS_ROTATION_DEG)
        ok_ours += bool(good)
        (X, _, _, ms), _, c = timed(lambda: open3d_baseline_register(
            model, scene.points, voxel_m=REAL_BASELINE_VOXEL_M))  # noqa: B023
        base.append(ms)
        base_cpu.append(c)
        pb = np.linalg.norm(X[:3, 3] - X_true[:3, 3])
        rb = rotation_error_deg(X[:3, :3], X_true[:3, :3])
        ok_base += bool(pb <= REAL_SUCCESS_POSITION_M and rb <= REAL_SUCCESS_ROTATION_DEG)
        print(f"  rotation {np.degrees(np.linalg.norm(rotvec)):5.1f} deg: ours "
              f"{'accepted' if result.accepted else 'REJECTED'} ambiguous={result.ambiguous} "
              f"{1e3 * p:5.2f} mm {r:5.2f} deg Q {1e3 * result.Q_m:.2f} mm (threshold "
              f"{1e3 * result.threshold_m:.2f} mm at {result.range_m:.2f} m)  cold "
              f"{_ms(times['cold'])} warm {_ms(times['warm'])} | "
              f"Open3D {1e3 * pb:8.1f} mm {rb:6.1f} deg {ms:5.0f} ms")
    n = len(REAL_TRANSFORMS)
    for kind, label in (("cold", "cold (a new model each call: preparation included)"),
                        ("warm", "warm (the same model again: prepared before)")):
        if stages[kind]:
            print(f"  stages, {label}: " + ", ".join(
                f"{k} {np.median([s[k] for s in stages[kind]]):.0f}" for k in stages[kind][0]
            ) + " ms (medians)")
    base_ms = float(np.median(base))
    print(f"real scene: ours {ok_ours}/{n} right and accepted, median {_ms(cold)} cold, "
          f"{_ms(warm)} warm wall (CPU {_ms(cpu['cold'])} cold, {_ms(cpu['warm'])} warm; "
          f"target <= {TARGET_REAL_MS:.0f} ms, cold); Open3D FPFH+RANSAC+ICP {ok_base}/{n} within "
          f"{1e3 * REAL_SUCCESS_POSITION_M:.0f} mm / {REAL_SUCCESS_ROTATION_DEG} deg, median "
          f"{base_ms:.0f} ms ({np.median(base_cpu):.0f} ms CPU); speed ratio "
          f"{base_ms / np.median(cold):.1f}x cold"
          + (f", {base_ms / np.median(warm):.1f}x warm" if warm else "")
          + f" (target >= {TARGET_RATIO:.0f}x); in CPU time "
          f"{np.median(base_cpu) / np.median(cpu['cold']):.1f}x cold")
    return float(np.median(cold))


def _ms(times) -> str:
    return f"{np.median(times):4.0f} ms" if len(times) else "  -- ms"


def targets(model, config, camera) -> None:
    """Items 1 and 2: time and error of one identification at 1 m."""
    symmetry = SYMMETRY_OF_KIND["barrel"]
    # "At 1 m" as in the scenario: the camera–centroid distance (stand-off 1 m − r).
    depth, X_CO = true_depth(TARGET_CENTROID_RANGE_M - BARREL_RADIUS_m, camera)
    range_m = float(np.linalg.norm(X_CO.translation()))
    print(f"\n== barrel, centroid range {range_m:.2f} m "
          f"(stand-off {range_m - BARREL_RADIUS_m:.2f} m), 1280x720 ==")
    for label, scale in (("noise only", 0.0), ("scale error 0.3 %", camera.scale_error)):
        cam = dataclasses.replace(camera, scale_error=scale)
        cloud = stereo_cloud(depth, cam, np.random.default_rng(0))
        times, cpu, stages, steps, result = [], [], [], [], None
        for _ in range(TIMING_REPEATS):
            result, wall, c = timed(lambda: identify_cloud(cloud, model, config, cam))  # noqa: B023
            times.append(wall)
            cpu.append(c)
            stages.append(result.stage_ms)
            steps.append(result.step_ms)
        p, r = errors(result.X_CO.GetAsMatrix4(), X_CO, symmetry)
        print(f"{label:18s}: accepted={result.accepted}  position {1e3 * p:6.2f} mm "
              f"({100 * p / range_m:.3f} % of range)  rotation {r:.3f} deg  "
              f"Q {1e3 * result.Q_m:.2f} mm (threshold {1e3 * result.threshold_m:.2f})  "
              f"time median {np.median(times):.0f} ms, min {np.min(times):.0f} ms "
              f"({np.median(cpu):.0f} ms CPU)")
        print(f"{'':18s}  stages (the model prepared once, before): " + ", ".join(
            f"{k} {np.median([s[k] for s in stages]):.0f}" for k in stages[0]) + " ms (medians)")
        print(f"{'':18s}  steps: " + ", ".join(
            f"{k} {np.median([s.get(k, 0.0) for s in steps]):.1f}" for k in steps[0]) + " ms")
        if scale == 0.0:
            points = cloud.reshape(-1, 3).astype(np.float64)
            segment = segment_object(points[np.isfinite(points).all(axis=1)], model.extents_m,
                                     config.registration)  # fmt: skip
            _, _, _, base_ms = open3d_baseline_register(model.prepared.points, segment.points)
            print(f"{'':18s}  Open3D FPFH+RANSAC+ICP on the segmented barrel: {base_ms:.0f} ms, "
                  f"speed ratio {base_ms / np.median(times):.1f}x")
    print(f"targets: <= {TARGET_BARREL_MS:.0f} ms; noise only <= 1 mm and <= 0.2 deg; with scale "
          "error <= 0.5 % of range")


def sweep(model, config, camera, ranges, n_seeds) -> list[dict]:
    """Item 3: the table over ranges × seeds × random orientations, ours vs Open3D."""
    symmetry = SYMMETRY_OF_KIND["barrel"]
    rows = []
    for standoff in ranges:
        depth, X_CO = true_depth(standoff, camera)
        range_m = float(np.linalg.norm(X_CO.translation()))
        for seed in range(n_seeds):
            rng = np.random.default_rng(1000 + seed)
            R = Rotation.random(random_state=rng.integers(2**31)).as_matrix()
            cloud = stereo_cloud(depth, camera, rng) @ R.T.astype(np.float32)
            X_true = RigidTransform(RotationMatrix(R), np.zeros(3)) @ X_CO
            ours = identify_cloud(cloud, model, config, camera)
            p, r = errors(ours.X_CO.GetAsMatrix4(), X_true, symmetry) if ours.found else (
                np.inf, np.inf)
            row = {"standoff_m": standoff, "range_m": range_m, "seed": seed, "method": "ours",
                       "accepted": ours.accepted, "position_error_mm": 1e3 * p, "rotation_error_deg": r,
                       "time_ms": ours.time_ms}
            row["success"] = bool(ours.accepted and p <= SUCCESS_POSITION_FRACTION * range_m
                                  and r <= SUCCESS_ROTATION_DEG)
            rows.append(row)
            rows.append(baseline_row(cloud, model, config, X_true, standoff, range_m, seed))
        summarize([r for r in rows if r["standoff_m"] == standoff])
    return rows


def baseline_row(cloud, model, config, X_true, standoff, range_m, seed) -> dict:
    """Open3D FPFH + RANSAC + ICP on the same segmented object points."""
    symmetry = SYMMETRY_OF_KIND["barrel"]
    points = cloud.reshape(-1, 3).astype(np.float64)
    points = points[np.isfinite(points).all(axis=1)]
    row = {"standoff_m": standoff, "range_m": range_m, "seed": seed, "method": "open3d_fpfh_ransac",
               "accepted": False, "position_error_mm": np.inf, "rotation_error_deg": np.inf,
               "time_ms": np.nan, "success": False}
    try:
        segment = segment_object(points, model.extents_m, config.registration)
    except Exception:  # noqa: BLE001 — the baseline gets no segment when ours found none
        return row
    X, _, _, time_ms = open3d_baseline_register(model.prepared.points, segment.points, seed=seed)
    p, r = errors(X, X_true, symmetry)
    row.update(position_error_mm=1e3 * p, rotation_error_deg=r, time_ms=time_ms,
               success=bool(p <= SUCCESS_POSITION_FRACTION * range_m
                            and r <= SUCCESS_ROTATION_DEG))
    return row


def summarize(rows: list[dict]) -> None:
    standoff, range_m = rows[0]["standoff_m"], rows[0]["range_m"]
    for method in ("ours", "open3d_fpfh_ransac"):
        m = [r for r in rows if r["method"] == method]
        ok = [r for r in m if np.isfinite(r["position_error_mm"])]
        pos = np.array([r["position_error_mm"] for r in ok]) if ok else np.array([np.nan])
        rot = np.array([r["rotation_error_deg"] for r in ok]) if ok else np.array([np.nan])
        t = np.array([r["time_ms"] for r in m if np.isfinite(r["time_ms"])] or [np.nan])
        acc = np.mean([r["accepted"] for r in m])
        print(f"{standoff:4.1f} m ({range_m:4.2f}) {method:19s} success {np.mean([r['success'] for r in m]):4.0%}"
              f" accepted {acc:4.0%}  pos median {np.median(pos):7.2f} p95 {np.percentile(pos, 95):8.2f} mm"
              f"  rot median {np.median(rot):6.3f} p95 {np.percentile(rot, 95):7.3f} deg"
              f"  time median {np.median(t):6.0f} ms")


def write_outputs(rows: list[dict], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    with open(out / "identification.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    fig, (ax_p, ax_t) = plt.subplots(1, 2, figsize=(11, 4))
    for method, color in (("ours", "C0"), ("open3d_fpfh_ransac", "C1")):
        standoffs = sorted({r["standoff_m"] for r in rows})
        med, p95, t = [], [], []
        for s in standoffs:
            m = [r for r in rows if r["method"] == method and r["standoff_m"] == s]
            pos = np.array([r["position_error_mm"] for r in m])
            pos = pos[np.isfinite(pos)] if np.isfinite(pos).any() else np.array([np.nan])
            med.append(np.median(pos))
            p95.append(np.percentile(pos, 95))
            t.append(np.nanmedian([r["time_ms"] for r in m]))
        ax_p.plot(standoffs, med, "o-", color=color, label=f"{method} median")
        ax_p.plot(standoffs, p95, "s--", color=color, alpha=0.6, label=f"{method} p95")
        ax_t.plot(standoffs, t, "o-", color=color, label=method)
    s = np.linspace(min(r["standoff_m"] for r in rows), max(r["standoff_m"] for r in rows), 20)
    ax_p.plot(s, 10.0 * (s + BARREL_RADIUS_m), "k:", label="1 % of range (seed)")
    ax_p.set(xlabel="stand-off [m]", ylabel="position error [mm]", yscale="log",
             title="barrel identification accuracy vs range")
    ax_t.set(xlabel="stand-off [m]", ylabel="time [ms]", title="time per identification")
    ax_p.legend(fontsize=7)
    ax_t.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "identification.png", dpi=120)
    print(f"\nwrote {out / 'identification.csv'} and {out / 'identification.png'}")


def _barrel_clouds(camera):
    """The barrel at 1 m, 1280×720: {case: (cloud, camera)} for noise only and scale error."""
    depth, X_CO = true_depth(TARGET_CENTROID_RANGE_M - BARREL_RADIUS_m, camera)
    clouds = {}
    for label, scale in (("noise only", 0.0), ("scale error", camera.scale_error)):
        cam = dataclasses.replace(camera, scale_error=scale)
        clouds[label] = (stereo_cloud(depth, cam, np.random.default_rng(0)), cam)
    return clouds, X_CO


def _identify_once(model, config, cloud, cam, X_CO) -> dict:
    result, wall, cpu = timed(lambda: identify_cloud(cloud, model, config, cam))
    p, r = errors(result.X_CO.GetAsMatrix4(), X_CO, SYMMETRY_OF_KIND["barrel"])
    return {"wall": wall, "cpu": cpu, "steps": result.step_ms, "mm": 1e3 * p, "deg": r,
            "Q_mm": 1e3 * result.Q_m, "accepted": bool(result.accepted)}


def worker() -> None:
    """``--worker``: identify the barrel case named on each stdin line, one JSON line each
    (what ``--compare`` runs in the other checkout)."""
    import json

    camera, config = StereoCameraConfig(), IdentifierParams()
    model = model_for_object(ObjectConfig(kind="barrel"), config)
    clouds, X_CO = _barrel_clouds(camera)
    for cloud, cam in clouds.values():
        identify_cloud(cloud, model, config, cam)  # warm
    print("ready", flush=True)
    for line in sys.stdin:
        cloud, cam = clouds[line.strip()]
        print(json.dumps(_identify_once(model, config, cloud, cam, X_CO)), flush=True)


def compare(other: Path, calls: int) -> None:
    """``--compare DIR``: item 1 here and in another checkout DIR (e.g. a ``git worktree`` of
    an older commit), one identification at a time, alternated, so that both see the same
    load; medians of wall and CPU time, their ratio, and each step's median."""
    import json
    import subprocess

    # This file as the worker, its uuv_drake imported from DIR (PYTHONPATH comes first).
    env = dict(os.environ, PYTHONPATH=str(other.resolve()))
    proc = subprocess.Popen([sys.executable, str(Path(__file__).resolve()), "--worker"],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env,
                            cwd=other)  # fmt: skip
    while proc.stdout.readline().strip() != "ready":
        pass
    camera, config = StereoCameraConfig(), IdentifierParams()
    model = model_for_object(ObjectConfig(kind="barrel"), config)
    clouds, X_CO = _barrel_clouds(camera)
    for cloud, cam in clouds.values():
        identify_cloud(cloud, model, config, cam)  # warm
    runs = {(who, case): [] for who in ("other", "this") for case in clouds}
    loads = []
    for k in range(calls):
        for case, (cloud, cam) in clouds.items():
            for who in (("other", "this") if k % 2 == 0 else ("this", "other")):
                if who == "this":
                    runs[who, case].append(_identify_once(model, config, cloud, cam, X_CO))
                else:
                    proc.stdin.write(case + "\n")
                    proc.stdin.flush()
                    runs[who, case].append(json.loads(proc.stdout.readline()))
        loads.append(os.getloadavg()[0])
    proc.stdin.close()
    proc.wait()
    print(f"\n== barrel 1280x720: {other} (other) vs this checkout, {calls} calls each, "
          f"alternated; load average {min(loads):.1f}-{max(loads):.1f} ==")
    for case in clouds:
        med = {who: {k: np.median([r[k] for r in runs[who, case]]) for k in ("wall", "cpu")}
               for who in ("other", "this")}  # fmt: skip
        last = {who: runs[who, case][-1] for who in ("other", "this")}
        print(f"{case}: wall {med['other']['wall']:.0f} -> {med['this']['wall']:.0f} ms "
              f"({med['this']['wall'] / med['other']['wall']:.2f}x), CPU "
              f"{med['other']['cpu']:.0f} -> {med['this']['cpu']:.0f} ms "
              f"({med['this']['cpu'] / med['other']['cpu']:.2f}x); this <= "
              f"{TARGET_BARREL_MS:.0f} ms in {sum(r['wall'] <= TARGET_BARREL_MS for r in runs['this', case])}"
              f"/{calls}; error {last['other']['mm']:.3f} -> {last['this']['mm']:.3f} mm, "
              f"{last['other']['deg']:.4f} -> {last['this']['deg']:.4f} deg, Q "
              f"{last['other']['Q_mm']:.3f} -> {last['this']['Q_mm']:.3f} mm")
        for who in ("other", "this"):
            steps = runs[who, case][0]["steps"]
            print(f"  {who:5s} steps: " + ", ".join(
                f"{k.split(': ')[-1]} "
                f"{np.median([r['steps'].get(k, 0.0) for r in runs[who, case]]):.1f}"
                for k in steps) + " ms")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="2 ranges x 3 seeds")
    parser.add_argument("--seeds", type=int, default=None)
    parser.add_argument("--out", type=Path, default=Path("out/benchmarks/identification"))
    parser.add_argument("--scene", type=Path, default=REAL_SCENE, help="the real table scene")
    parser.add_argument("--real-only", action="store_true",
                        help="items 1 and 4 only (the two timing targets), no sweep")
    parser.add_argument("--compare", type=Path, default=None, metavar="DIR",
                        help="item 1 only, alternated with the checkout DIR (see compare())")
    parser.add_argument("--calls", type=int, default=20, help="calls each for --compare")
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        return worker()
    if args.compare is not None:
        return compare(args.compare, args.calls)
    print(f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())} on {os.cpu_count()} "
          "CPUs (wall times include other processes' work); OMP_NUM_THREADS="
          f"{os.environ.get('OMP_NUM_THREADS', 'unset')} (Open3D's OpenMP threads)")
    real_scene(args.scene, TIMING_REPEATS if not args.quick else 1)
    camera = StereoCameraConfig()
    config = IdentifierParams()
    t0 = time.perf_counter()
    model = model_for_object(ObjectConfig(kind="barrel"), config)
    print(f"model preparation {1e3 * (time.perf_counter() - t0):.0f} ms "
          f"({len(model.prepared.points)} points, {len(model.prepared.starts)} starts)")
    targets(model, config, camera)
    if args.real_only:
        return
    ranges = QUICK_RANGES_M if args.quick else RANGES_M
    n_seeds = args.seeds or (QUICK_SEEDS if args.quick else SEEDS)
    print(f"\n== {len(ranges)} ranges x {n_seeds} seeds x random orientations "
          f"(scale error {100 * camera.scale_error:.1f} %) ==")
    rows = sweep(model, config, camera, ranges, n_seeds)
    ours = [r for r in rows if r["method"] == "ours"]
    base = [r for r in rows if r["method"] != "ours"]
    ratio = np.nanmedian([r["time_ms"] for r in base]) / np.nanmedian([r["time_ms"] for r in ours])
    print(f"\ntime ratio Open3D FPFH+RANSAC+ICP / ours (medians, ours incl. segmentation and "
          f"verification): {ratio:.1f}x")
    write_outputs(rows, args.out)


if __name__ == "__main__":
    main()
