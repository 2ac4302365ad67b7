# %% [markdown]
# # 03 — Identification: stereo scan, ICP, verification by check paths (eq. 1–2)
#
# Stage 1 of the seed's method: the stereo camera under the bow scans a 200 L barrel on the
# seabed, the identifier segments it, aligns the barrel model to it (centroid pre-align,
# multi-start ICP, hidden-point removal, ICP: eq. 1) and verifies the pose by casting
# concentric check paths along the view direction onto the scanned surface (points C) and
# onto the aligned model (points C′): Q = RMS |C − C′| against a threshold from the stereo
# noise at that range (eq. 2).
#
# 1. `barrel_identification` in the diagram: scene cloud, aligned model, C and C′, Q.
# 2. Q against the threshold when the pose is pushed off by a few mm / degrees.
# 3. The file API `uuv_drake.identify(model, scene)` on the exported scene and on a real
#    stereo scan of a mug on a table (a barrel model must come back *not accepted*).
# 4. Accuracy vs range (the benchmark's table) as a plot.

# %%
import os

SHORT = os.environ.get("UUV_DRAKE_NOTEBOOK_SHORT") == "1"  # CI runs a short horizon
import csv
import importlib.util
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from pydrake.geometry import Rgba, StartMeshcat
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.perception import BaseField, Fields, PointCloud

import uuv_drake
from uuv_drake.diagram import make_diagram
from uuv_drake.perception.identifier import SYMMETRY_OF_KIND, IdentifierParams
from uuv_drake.perception.scenario_metrics import export_scene
from uuv_drake.perception.symmetry import rotation_error_deg
from uuv_drake.perception.verification import verify
from uuv_drake.plant.objects import model_mesh
from uuv_drake.run import simulate
from uuv_drake.scenarios import load_scenario

REPO = Path(uuv_drake.__file__).resolve().parents[1]
DATA = REPO.parent / "shared" / "data"
meshcat = StartMeshcat()

# %% [markdown]
# ## The identification in the diagram
# `barrel_identification`: the camera captures at t = 0 and the identifier runs on that
# cloud. The camera runs at 2 Hz, so 0.4 s of simulation leaves exactly one capture: the
# cloud read from the camera's port afterwards is the one the identifier used (after
# 0.5 s it would be the next capture, taken from a vehicle that has drifted meanwhile).

# %%
scenario = load_scenario("barrel_identification", ["duration_s=0.4"])
diagram = make_diagram(scenario)
simulator, wall_s = simulate(diagram, scenario, progress=False)
context = simulator.get_context()
identifier = diagram.GetSubsystemByName("identifier")
held = identifier.GetOutputPort("identification_result").Eval(
    identifier.GetMyContextFromRoot(context))
# Copied at once: the held X_WC refers to the camera's cached output, which a later
# evaluation of the camera's ports after a new capture overwrites in place.
X_WC = RigidTransform(held.X_WC)
result = held.result
camera = diagram.GetSubsystemByName("camera")
cloud_C = np.array(camera.GetOutputPort("point_cloud_C").Eval(camera.GetMyContextFromRoot(context)))

object_config = diagram.scene.object_configs[scenario.identification.object_name]
symmetry = SYMMETRY_OF_KIND[object_config.kind]
X_WO_true = RigidTransform(RollPitchYaw(object_config.rpy_W_rad), object_config.position_W_m)
X_CO_true = X_WC.inverse() @ X_WO_true
X_CO = result.X_CO


def pose_errors(X_est, X_true):
    """(position error [mm], rotation error modulo the barrel's symmetry [deg])."""
    X_est = X_est.GetAsMatrix4() if hasattr(X_est, "GetAsMatrix4") else np.asarray(X_est)
    p = 1e3 * np.linalg.norm(X_est[:3, 3] - X_true.translation())
    return p, rotation_error_deg(X_est[:3, :3], X_true.rotation().matrix(), symmetry)


p_err, r_err = pose_errors(X_CO, X_CO_true)
valid = np.isfinite(cloud_C).all(axis=-1)
print(f"simulated {scenario.duration_s} s in {wall_s:.1f} s; cloud {cloud_C.shape[1]}x{cloud_C.shape[0]}, "
      f"{valid.mean():.1%} of pixels with depth")
print(f"identified at t = {held.cloud_time_s:.2f} s: accepted = {result.accepted} ({result.reason})")
print(f"  {result.n_object_points} object points, fitness {result.fitness:.3f}, "
      f"inlier RMSE {1e3 * result.inlier_rmse_m:.2f} mm, range {result.range_m:.3f} m, "
      f"{result.time_ms:.0f} ms")
print(f"  Q = {1e3 * result.Q_m:.2f} mm, threshold {1e3 * result.threshold_m:.2f} mm; "
      f"{len(result.C)} check rays counted")
print(f"  error against the plant's true pose: position {p_err:.2f} mm "
      f"({p_err / (10 * np.linalg.norm(X_CO_true.translation())):.2f} % of range), "
      f"rotation {r_err:.3f} deg (modulo the barrel's symmetry)")

# %% [markdown]
# ## Scene cloud, aligned model and the check paths (matplotlib)
# Left, in W (z up): the scene cloud near the barrel (every 8th pixel; the seabed around it
# in grey) and the model mesh moved by the identified pose (red). Right, in the camera
# frame C: the check-path hits on the scanned surface (C) and on the aligned model (C′),
# seen from the camera.

# %%
V_model, T_model = model_mesh(object_config)
X_WO_identified = X_WC @ X_CO


def to_W(P_C):
    return np.asarray(P_C, float) @ X_WC.rotation().matrix().T + X_WC.translation()


V_W = V_model @ X_WO_identified.rotation().matrix().T + X_WO_identified.translation()
sub_W = to_W(cloud_C[::8, ::8][valid[::8, ::8]])
near = np.linalg.norm(sub_W - X_WO_identified.translation(), axis=1) < 0.9
on_object = sub_W[:, 2] > object_config.position_W_m[2] - 0.25
C, C_prime = result.C, result.C_prime
E_mm = 1e3 * np.linalg.norm(C - C_prime, axis=1)

fig = plt.figure(figsize=(12, 5))
ax = fig.add_subplot(1, 2, 1, projection="3d")
ax.scatter(*sub_W[near & ~on_object].T, s=0.5, color="0.7", label="scan: seabed")
ax.scatter(*sub_W[near & on_object].T, s=0.5, color="C0", label="scan: barrel")
ax.plot_trisurf(V_W[:, 0], V_W[:, 1], V_W[:, 2], triangles=T_model, color="C3", alpha=0.25,
                linewidth=0)
ax.scatter(*to_W(C).T, s=3, color="k", label="C on the scan")
ax.set(xlabel="x_W [m]", ylabel="y_W [m]", zlabel="z_W [m]",
       title="scan + model at the identified pose (red)")
ax.set_aspect("equal")
ax.view_init(elev=30, azim=-60)
ax.legend(loc="upper left", fontsize=8, markerscale=6)
ax = fig.add_subplot(1, 2, 2)
ax.scatter(C[:, 0], C[:, 1], s=4, c=E_mm, cmap="magma", label="C (scan), colour = |C − C′|")
ax.scatter(C_prime[:, 0], C_prime[:, 1], s=14, facecolors="none", edgecolors="C0", lw=0.5,
           label="C′ (aligned model)")
ax.set(xlabel="x_C [m]", ylabel="y_C [m]", title="check paths seen from the camera", aspect="equal")
ax.invert_yaxis()
ax.legend(fontsize=8)
plt.colorbar(ax.collections[0], ax=ax, label="|C − C′| [mm]")
fig.tight_layout()

# %% [markdown]
# ## Q against the threshold
# E_i = |C_i − C′_i| per check ray, Q = RMS E_i. Then the same verification (same scan)
# for the aligned model pushed off the identified pose: shifted along the barrel's axis
# (≈ x_C here), across it (y_C), along the view (z_C), or rotated about the camera's y axis
# through the barrel centre. The identifier centres its check circles on H_D, the centroid
# of the aligned model *points*; this re-run centres them on the model origin, so its Q for
# the identified pose differs slightly from the identifier's.

# %%
verification = IdentifierParams().verification  # the identifier's (not a scenario's)
surface_O = identifier.model.surface
center_C = X_CO.translation()


def Q_for(X_CO_trial):
    model_C = surface_O.transformed(X_CO_trial, "C")
    v = verify(result.scanned_surface_C, model_C, np.zeros(3), center=center_C,
               params=verification, camera=scenario.camera)
    return v.Q_m, v.accepted


perturbations = [("identified", RigidTransform())]
for axis_name, unit in (("x_C", [1, 0, 0]), ("y_C", [0, 1, 0]), ("z_C", [0, 0, 1])):
    perturbations += [(f"{d:.0f} mm along {axis_name}", RigidTransform(d * 1e-3 * np.array(unit)))
                      for d in (3, 10, 30)]
perturbations += [(f"rotate {a:.0f} deg", RigidTransform(center_C) @ RigidTransform(
    RotationMatrix.MakeYRotation(np.radians(a))) @ RigidTransform(-center_C)) for a in (2, 5, 10)]
rows = []
for label, dX in perturbations:
    Q, ok = Q_for(dX @ X_CO)
    rows.append((label, 1e3 * Q, ok))
    print(f"{label:18s}  Q = {1e3 * Q:6.2f} mm  (threshold {1e3 * result.threshold_m:.2f} mm)  "
          f"accepted = {ok}")

fig, (ax_e, ax_q) = plt.subplots(1, 2, figsize=(12, 4))
ax_e.hist(E_mm, bins=40, color="C0")
ax_e.axvline(1e3 * result.Q_m, color="k", label=f"Q = {1e3 * result.Q_m:.2f} mm")
ax_e.axvline(1e3 * result.threshold_m, color="C3", ls="--",
             label=f"threshold {1e3 * result.threshold_m:.2f} mm")
ax_e.set(xlabel="E_i = |C_i − C′_i| [mm]", ylabel="check rays", title="identified pose")
ax_e.legend()
labels = [r[0] for r in rows]
ax_q.barh(labels, [r[1] for r in rows], color=["C2" if r[2] else "C3" for r in rows])
ax_q.axvline(1e3 * result.threshold_m, color="k", ls="--", label="threshold")
ax_q.set(xlabel="Q [mm]", xscale="log", title="Q for poses off the identified one "
         "(green: accepted)")
ax_q.invert_yaxis()
ax_q.legend()
fig.tight_layout()

# %% [markdown]
# ## The same in Meshcat
# World frame: the scene cloud (every 4th pixel), the model mesh at the identified pose
# (red, translucent), C on the scan (green) and C′ on the model (blue), and the camera.

# %%
meshcat.Delete()


def cloud_to_meshcat(path, points_W, rgba, size=0.004):
    pc = PointCloud(len(points_W), Fields(BaseField.kXYZs))
    pc.mutable_xyzs()[:] = points_W.T.astype(np.float32)
    meshcat.SetObject(path, pc, point_size=size, rgba=rgba)


sub4 = cloud_C[::4, ::4][valid[::4, ::4]].astype(np.float64)
cloud_to_meshcat("identification/scene_cloud", to_W(sub4), Rgba(0.6, 0.6, 0.6, 1.0), 0.003)
meshcat.SetTriangleMesh("identification/aligned_model", V_W.T, T_model.T.astype(np.int32),
                        Rgba(0.9, 0.2, 0.2, 0.35))
cloud_to_meshcat("identification/C_scan", to_W(C), Rgba(0.1, 0.8, 0.1, 1.0), 0.008)
cloud_to_meshcat("identification/C_prime_model", to_W(C_prime), Rgba(0.1, 0.3, 1.0, 1.0), 0.008)
axis = np.array([[0, 0, 0], [0.15, 0, 0], [0, 0, 0], [0, 0.15, 0], [0, 0, 0], [0, 0, 0.15]])
ends_W = to_W(axis)
for k, rgba in enumerate((Rgba(1, 0, 0, 1), Rgba(0, 1, 0, 1), Rgba(0, 0, 1, 1))):
    meshcat.SetLine(f"identification/camera/axis{k}", ends_W[2 * k:2 * k + 2].T.copy(), 3.0, rgba)
print(f"open {meshcat.web_url()}")

# %% [markdown]
# ## The file API: `uuv_drake.identify(model, scene)`
# `uuv-drake run barrel_identification` exports the camera's cloud and the barrel model
# with `export_scene` (`model.obj` in the object frame, `scene.ply` with the finite points,
# `scene.pcd` keeping the organised grid). The file API knows nothing of the diagram: the
# pose it answers is X_CO, the model in the camera frame. The PLY is unorganised (the scan
# surface is triangulated from the points); the organised PCD lets it use the grid.

# %%
workdir = tempfile.TemporaryDirectory(prefix="uuv_drake_identification_")  # removed below
export_dir = Path(workdir.name)
model_path, scene_path = export_scene(export_dir, cloud_C, model_mesh(object_config))
print(f"exported {model_path.name}, {scene_path.name}, scene.pcd to {export_dir}")
for scene_file in (scene_path, export_dir / "scene.pcd"):
    answer = uuv_drake.identify(model_path, scene_file, symmetry=symmetry)
    p_f, r_f = pose_errors(answer.pose, X_CO_true)
    print(f"{scene_file.name}: accepted = {answer.accepted} ({answer.reason}); "
          f"Q {1e3 * answer.Q_m:.2f} mm / threshold {1e3 * answer.threshold_m:.2f} mm; "
          f"error {p_f:.2f} mm, {r_f:.3f} deg; {answer.time_ms:.0f} ms")

# %% [markdown]
# ### A real stereo scan without a barrel: "not found" rather than a wrong pose
# `table_scene_mug_stereo_textured.pcd` (PCL's test data: a mug on a table from a stereo
# rig) holds no barrel. Registration still returns *some* best pose of the barrel model;
# verification must refuse it.

# %%
mug_scan = DATA / "table_scene_mug_stereo_textured.pcd"
if mug_scan.is_file():
    answer = uuv_drake.identify(model_path, mug_scan, symmetry=symmetry)
    print(f"{mug_scan.name}: accepted = {answer.accepted}")
    print(f"  reason: {answer.reason}")
    print(f"  fitness {answer.fitness:.3f}, inlier RMSE {1e3 * answer.inlier_rmse_m:.2f} mm, "
          f"Q {1e3 * answer.Q_m:.1f} mm vs threshold {1e3 * answer.threshold_m:.1f} mm, "
          f"hit fraction {answer.hit_fraction:.2f}, {answer.n_object_points} points, "
          f"{answer.time_ms:.0f} ms")
    import open3d as o3d

    mug = np.asarray(o3d.io.read_point_cloud(str(mug_scan)).points)
    mug = mug[np.isfinite(mug).all(axis=1)][::20]
    Vm = V_model @ answer.pose[:3, :3].T + answer.pose[:3, 3]
    fig = plt.figure(figsize=(6, 5))
    ax = fig.add_subplot(projection="3d")
    ax.scatter(*mug.T, s=0.3, color="0.5", label="stereo scan (every 20th point)")
    ax.scatter(*Vm[::3].T, s=0.5, color="C3", label="barrel model at its best (rejected) pose")
    ax.set(xlabel="x [m]", ylabel="y [m]", zlabel="z [m]", title="real scan, no barrel")
    ax.view_init(elev=-70, azim=-90)
    ax.legend(fontsize=8)
else:
    print(f"{mug_scan} is absent; skipping the real-scan case")
workdir.cleanup()

# %% [markdown]
# ## Accuracy vs range
# The benchmark `benchmarks/identification.py` writes `out/benchmarks/identification/
# identification.csv` (ranges 0.5–5 m × 20 seeds × random orientations, ours and Open3D's
# FPFH + RANSAC + ICP). Without that file — and always in the short CI run — a small
# table is computed here with the benchmark's own functions: stand-offs 0.5 / 1 / 2 m ×
# 3 seeds, ours only in the short run (the Open3D baseline takes seconds per trial).
# "Success" is the benchmark's: accepted by verification *and* within 1 % of range and 2°
# (the Open3D baseline has no verification, so it is judged on the error alone and its
# "accepted" is 0 by construction).

# %%
spec = importlib.util.spec_from_file_location("bench_identification",
                                              REPO / "benchmarks" / "identification.py")
bench = importlib.util.module_from_spec(spec)
spec.loader.exec_module(bench)
csv_path = REPO / "out" / "benchmarks" / "identification" / "identification.csv"


def small_table(standoffs, n_seeds, with_baseline):
    """The benchmark's trials (random orientation, new stereo noise per seed)."""
    from uuv_drake.perception.camera import StereoCameraConfig
    from uuv_drake.perception.identifier import identify_cloud, model_for_object
    from uuv_drake.plant.objects import ObjectConfig

    cam = StereoCameraConfig()
    config = IdentifierParams()
    model = model_for_object(ObjectConfig(kind="barrel"), config)
    if with_baseline:
        return bench.sweep(model, config, cam, standoffs, n_seeds)
    from scipy.spatial.transform import Rotation

    from uuv_drake.perception.camera import stereo_cloud

    table = []
    for standoff in standoffs:
        depth, X_CO_b = bench.true_depth(standoff, cam)
        range_m = float(np.linalg.norm(X_CO_b.translation()))
        for seed in range(n_seeds):  # as bench.sweep, without the baseline
            rng = np.random.default_rng(1000 + seed)
            R = Rotation.random(random_state=rng.integers(2**31)).as_matrix()
            cloud = stereo_cloud(depth, cam, rng) @ R.T.astype(np.float32)
            X_true = RigidTransform(RotationMatrix(R), np.zeros(3)) @ X_CO_b
            ours = identify_cloud(cloud, model, config, cam)
            p, r = (bench.errors(ours.X_CO.GetAsMatrix4(), X_true, bench.SYMMETRY_OF_KIND["barrel"])
                    if ours.found else (np.inf, np.inf))
            table.append({
                "standoff_m": standoff, "range_m": range_m, "seed": seed, "method": "ours",
                "accepted": ours.accepted, "position_error_mm": 1e3 * p,
                "rotation_error_deg": r, "time_ms": ours.time_ms,
                "success": bool(ours.accepted and p <= bench.SUCCESS_POSITION_FRACTION * range_m
                                and r <= bench.SUCCESS_ROTATION_DEG)})
    return table


if csv_path.is_file() and not SHORT:
    with open(csv_path) as f:
        table = [{k: (v == "True" if v in ("True", "False") else (v if k == "method" else float(v)))
                  for k, v in row.items()} for row in csv.DictReader(f)]
    source = f"{csv_path.relative_to(REPO)}"
else:
    table = small_table((0.5, 1.0, 2.0), 3, with_baseline=not SHORT)
    source = "computed here (3 seeds per stand-off)"
print(f"table: {source}, {len(table)} trials")

methods = [m for m in ("ours", "open3d_fpfh_ransac") if any(r["method"] == m for r in table)]
standoffs = sorted({r["standoff_m"] for r in table})
summary = {}
for m in methods:
    for s in standoffs:
        trials = [r for r in table if r["method"] == m and r["standoff_m"] == s]
        pos = np.array([r["position_error_mm"] for r in trials], float)
        rot = np.array([r["rotation_error_deg"] for r in trials], float)
        fin = np.isfinite(pos)
        summary[m, s] = {
            "range_m": trials[0]["range_m"], "n": len(trials),
            "success": np.mean([r["success"] for r in trials]),
            "accepted": np.mean([r["accepted"] for r in trials]),
            "med": np.median(pos[fin]) if fin.any() else np.nan,
            "p95": np.percentile(pos[fin], 95) if fin.any() else np.nan,
            "rot_med": np.median(rot[fin]) if fin.any() else np.nan,
            "t": np.nanmedian([r["time_ms"] for r in trials])}
        q = summary[m, s]
        print(f"{m:19s} stand-off {s:3.1f} m (centroid {q['range_m']:.2f} m), {q['n']:2d} trials: "
              f"success {q['success']:4.0%}, accepted {q['accepted']:4.0%}, position median "
              f"{q['med']:6.2f} / p95 {q['p95']:7.2f} mm, rotation median {q['rot_med']:.3f} deg, "
              f"{q['t']:.0f} ms")

fig, (ax_p, ax_s) = plt.subplots(1, 2, figsize=(12, 4))
for m, color in zip(methods, ("C0", "C1")):
    ax_p.plot(standoffs, [summary[m, s]["med"] for s in standoffs], "o-", color=color,
              label=f"{m} median")
    ax_p.plot(standoffs, [summary[m, s]["p95"] for s in standoffs], "s--", color=color,
              alpha=0.6, label=f"{m} 95th percentile")
    ax_s.plot(standoffs, [100 * summary[m, s]["success"] for s in standoffs], "o-", color=color,
              label=m)
ranges = np.array([summary[methods[0], s]["range_m"] for s in standoffs])
ax_p.plot(standoffs, 10.0 * ranges, "k:", label="1 % of centroid range (seed)")
ax_p.plot(standoffs, 5.0 * ranges, "k-.", alpha=0.5, label="0.5 % of range (target)")
ax_p.set(xlabel="stand-off [m]", ylabel="position error [mm]", yscale="log",
         title="barrel identification accuracy vs range")
ax_p.legend(fontsize=7)
ax_s.set(xlabel="stand-off [m]", ylabel="success [%]", ylim=(-5, 105),
         title="success: accepted, within 1 % of range and 2°")
ax_s.legend(fontsize=8)
fig.tight_layout()
