# %% [markdown]
# # 04 — Tool paths: model → transfer (eq. 3) → projection onto the real surface → B-spline
#
# Stage 2 of the seed's method. The two cleaning paths of `diagrams/barrel_cleaning.yaml`
# are defined on the barrel *model*: a longitudinal line along the top generatrix
# (60 / 90 / 60 N) and a transverse arc of 2.1 rad at axial 0 (60 / 90 N). They are
#
# 1. transferred onto the identified barrel with eq. (3), X_j = H_D + M_r2·M_r1·(X′_j − H_K);
# 2. projected onto the scanned (real) surface, which here has a 20 mm dent and a 10 mm
#    fouling patch that the model lacks (the sizes of the test, placed where
#    `barrel_cleaning` puts its own, smaller ones);
# 3. smoothed into an arc-length-timed cubic B-spline at 2 cm/s with 2 s start/stop ramps.
#
# The "scan" is the real barrel mesh itself in W (a perfect scan), so every distance below
# is the path's error against the true surface, measured with Open3D's
# `RaycastingScene.compute_signed_distance` (positive outside the barrel).

# %%
import os

SHORT = os.environ.get("UUV_DRAKE_NOTEBOOK_SHORT") == "1"  # CI runs a short horizon
import matplotlib.pyplot as plt
import numpy as np
import open3d as o3d
from pydrake.geometry import Rgba, StartMeshcat
from pydrake.math import RigidTransform, RollPitchYaw

from uuv_drake.geometry import TriangleSurface
from uuv_drake.perception.identifier import SYMMETRY_OF_KIND
from uuv_drake.planning.paths import SmoothPath, make_model_path, project_path, transfer_path
from uuv_drake.planning.planner import PlannerConfig, canonical_pose
from uuv_drake.plant.objects import BARREL_RADIUS_m, Dent, Fouling, barrel_mesh
from uuv_drake.scenarios import load_scenario

meshcat = StartMeshcat()

# %% [markdown]
# ## The barrel, its real surface, the paths on the model

# %%
cleaning = load_scenario("barrel_cleaning")
barrel = cleaning.objects[0]
X_WO = RigidTransform(RollPitchYaw(barrel.rpy_W_rad), barrel.position_W_m)
dent = Dent(center_axial_m=0.07, center_angle_rad=0.0, depth_m=0.020, radius_m=0.07)
fouling = Fouling(thickness_m=0.010, center_axial_m=0.0, center_angle_rad=0.5,
                  extent_axial_m=0.12, extent_angle_rad=0.6)
V_real, T_real = barrel_mesh(dents=[dent], fouling=[fouling])
scan = TriangleSurface(V_real, T_real, "O").transformed(X_WO, "W")
speed_mps = cleaning.trajectory.speed_mps
ramp_s = cleaning.trajectory.start_stop_ramp_s
path_configs = cleaning.paths
for c in path_configs:
    print(f"{c.name:12s} {c.kind:20s} forces {c.segment_forces_N} N"
          + (f", arc {c.arc_span_rad} rad at axial {c.axial_position_m} m"
             if c.kind == "barrel_transverse" else f", line {c.line_length_m} m"))
print(f"barrel at {barrel.position_W_m} m, rpy {np.round(barrel.rpy_W_rad, 3)} rad; "
      f"tool speed {speed_mps} m/s, start/stop ramp {ramp_s} s")
print(f"real mesh: {len(V_real)} vertices; dent {1e3 * dent.depth_m:.0f} mm at axial "
      f"{dent.center_axial_m} m / angle {dent.center_angle_rad} rad; fouling "
      f"{1e3 * fouling.thickness_m:.0f} mm at axial {fouling.center_axial_m} m / angle "
      f"{fouling.center_angle_rad} rad")


def signed_distance(points_W):
    """Signed distance to the real barrel surface [m] (> 0 outside)."""
    d = scan.raycasting_scene.compute_signed_distance(
        o3d.core.Tensor(np.asarray(points_W, dtype=np.float32)))
    return d.numpy().astype(np.float64)


# %% [markdown]
# ## Transfer, projection, smoothing
# The planner first makes the barrel's pose definite within its symmetry class
# (`canonical_pose`: axis direction and "up"); the paths are symmetric on the model, so
# that only sets the direction of travel. The real mesh stays at the true pose.

# %%
X_WO_plan = canonical_pose(X_WO, SYMMETRY_OF_KIND["barrel"], PlannerConfig())
stages = {}
for config in path_configs:
    model_path = make_model_path(config)
    transferred = transfer_path(model_path, X_WO_plan)
    projected = project_path(transferred, scan, config)
    smooth = SmoothPath(projected, config, speed_mps=speed_mps, start_stop_ramp_s=ramp_s)
    s_fine, sampled = smooth.sample(0.001)
    stages[config.name] = {"config": config, "model": model_path, "transferred": transferred,
                           "projected": projected, "smooth": smooth, "s_fine": s_fine,
                           "sampled": sampled}
    d_tr = signed_distance(transferred.points)
    d_pr = signed_distance(projected.points)
    d_sm = signed_distance(sampled.points)
    fit = np.linalg.norm(smooth.position(smooth.s_points) - projected.points, axis=1)
    tilt = np.degrees(np.arccos(np.clip(np.sum(transferred.approach * projected.approach, 1), -1, 1)))
    stages[config.name].update(d_tr=d_tr, d_pr=d_pr, d_sm=d_sm, tilt=tilt)
    print(f"\n{config.name}: {len(model_path)} points, {smooth.length_m:.3f} m, "
          f"{projected.projected.sum()}/{len(projected)} projected")
    print(f"  transferred (no projection): distance to the real surface max "
          f"{1e3 * np.abs(d_tr).max():.2f} mm (signed from {1e3 * d_tr.min():+.2f} to "
          f"{1e3 * d_tr.max():+.2f} mm)")
    print(f"  projected T_j:               max {1e3 * np.abs(d_pr).max():.4f} mm")
    print(f"  B-spline (every 1 mm):       max {1e3 * np.abs(d_sm).max():.3f} mm; "
          f"max |spline − T_j| {1e3 * fit.max():.3f} mm; max curvature "
          f"{smooth.curvature(s_fine).max():.2f} 1/m (barrel 1/r = {1 / BARREL_RADIUS_m:.2f})")
    print(f"  approach a_j tilted by projection: up to {tilt.max():.1f} deg")

# %% [markdown]
# ## Profiles: what the projection changes
# Left: the longitudinal line's height along the barrel — the transferred model points
# run straight over the dent, the projected points and the spline follow it. Right: the
# transverse arc's distance from the barrel axis against the angle around it — the
# fouling patch lifts the real surface by 10 mm.

# %%
fig, (ax_l, ax_t) = plt.subplots(1, 2, figsize=(12, 3.8))
R_WO, p_WO = X_WO.rotation().matrix(), X_WO.translation()


def in_O(points_W):
    return (points_W - p_WO) @ R_WO


lon = stages["longitudinal"]
for label, P, style in (("transferred (model)", lon["transferred"].points, "k--"),
                        ("projected T_j", lon["projected"].points, "C1."),
                        ("B-spline", lon["sampled"].points, "C0-")):
    Q = in_O(P)
    ax_l.plot(1e3 * Q[:, 0], 1e3 * (Q[:, 2] - BARREL_RADIUS_m), style, ms=3, label=label)
ax_l.set(xlabel="axial position x_O [mm]", ylabel="height above nominal r [mm]",
         title="longitudinal path over the 20 mm dent")
ax_l.legend(fontsize=8)
tra = stages["transverse"]
for label, P, style in (("transferred (model)", tra["transferred"].points, "k--"),
                        ("projected T_j", tra["projected"].points, "C1."),
                        ("B-spline", tra["sampled"].points, "C0-")):
    Q = in_O(P)
    angle = np.arctan2(-Q[:, 1], Q[:, 2])  # 0 at +z_O, right-handed about +x_O
    ax_t.plot(angle, 1e3 * (np.hypot(Q[:, 1], Q[:, 2]) - BARREL_RADIUS_m), style, ms=3,
              label=label)
ax_t.set(xlabel="angle about the barrel axis [rad]", ylabel="r − r_nominal [mm]",
         title="transverse arc over the 10 mm fouling")
ax_t.legend(fontsize=8)
fig.tight_layout()

# %% [markdown]
# ## Distance to the real surface, before and after projection

# %%
fig, axes = plt.subplots(1, 2, figsize=(12, 3.8))
for ax, (name, st) in zip(axes, stages.items()):
    s_pts = st["smooth"].s_points
    s_tr = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(st["transferred"].points, axis=0), axis=1))])
    ax.plot(s_tr, 1e3 * st["d_tr"], "k--", label="transferred, not projected")
    ax.plot(s_pts, 1e3 * st["d_pr"], "C1.", ms=3, label="projected T_j")
    ax.plot(st["s_fine"], 1e3 * st["d_sm"], "C0-", lw=1, label="B-spline")
    ax.set(xlabel="s [m]", ylabel="signed distance to real surface [mm]", title=name)
    ax.legend(fontsize=8)
fig.tight_layout()

fig, axes = plt.subplots(1, 2, figsize=(12, 3.0))
for ax, (name, st) in zip(axes, stages.items()):
    ax.plot(st["smooth"].s_points, 1e3 * st["d_pr"], "C1.", ms=3, label="projected T_j")
    ax.plot(st["s_fine"], 1e3 * st["d_sm"], "C0-", lw=1, label="B-spline")
    ax.set(xlabel="s [m]", ylabel="[mm]", title=f"{name}: zoom on the projected path")
    ax.legend(fontsize=8)
fig.tight_layout()

# %% [markdown]
# ## Curvature of the smoothed paths
# The spline may stay only 0.15 mm from the T_j (`smoothing_max_error_m`), so it keeps the
# real surface's bends: the dent's cosine flanks and the fouling's feathered edge (10 mm
# over a quarter of its 0.3 rad half-width, ≈ 22 mm of arc) are far sharper than the
# barrel itself, and the facets of the mesh (96 around, ≈ 2 cm along) add kinks of their
# own (compare the same paths on a 4× finer mesh, dotted).

# %%
fig, ax = plt.subplots(figsize=(12, 3))
for (name, st), color in zip(stages.items(), ("C0", "C2")):
    smooth, s = st["smooth"], st["s_fine"]
    kappa = smooth.curvature(s)
    ax.plot(s, kappa, color=color, lw=1, label=name)
    q = in_O(smooth.position(s[np.argmax(kappa)])[None])[0]
    print(f"{name}: curvature median {np.median(kappa):.2f}, 95th percentile "
          f"{np.percentile(kappa, 95):.1f}, max {kappa.max():.1f} 1/m at s = "
          f"{s[np.argmax(kappa)]:.3f} m (axial {q[0]:+.3f} m, angle "
          f"{np.arctan2(-q[1], q[2]):+.2f} rad on the barrel)")
# The same paths on a 4× finer mesh of the same real barrel: what is left is the geometry.
V_fine, T_fine = barrel_mesh(dents=[dent], fouling=[fouling], n_around=384, n_along=176)
scan_fine = TriangleSurface(V_fine, T_fine, "O").transformed(X_WO, "W")
for (name, st), color in zip(stages.items(), ("C0", "C2")):
    config = st["config"]
    fine = SmoothPath(project_path(st["transferred"], scan_fine, config), config,
                      speed_mps=speed_mps, start_stop_ramp_s=ramp_s)
    s = np.linspace(0.0, fine.length_m, 2000)
    ax.plot(s, fine.curvature(s), color=color, lw=0.8, ls=":", label=f"{name}, 4x finer mesh")
    print(f"{name} on the 4x finer mesh ({len(V_fine)} vertices): curvature max "
          f"{fine.curvature(s).max():.1f} 1/m")
ax.axhline(1 / BARREL_RADIUS_m, color="k", ls="--", lw=0.8, label="1 / barrel radius")
ax.set(xlabel="s [m]", ylabel="curvature [1/m]", yscale="log", title="B-spline curvature")
ax.legend(fontsize=8)
fig.tight_layout()

# %% [markdown]
# ## Force setpoint along the path and the timing law
# The setpoint blends between segments over `force_ramp_s` × speed (a cosine blend centred
# on each boundary); the speed rises and falls with a quintic smoothstep over 2 s. The
# measured speed is |dp/dt| of the spline position along s(t), by finite differences.

# %%
fig, (ax_f, ax_v) = plt.subplots(1, 2, figsize=(12, 3.8))
for (name, st), color in zip(stages.items(), ("C0", "C2")):
    smooth = st["smooth"]
    s = np.linspace(0, smooth.length_m, 2000)
    ax_f.plot(s, smooth.force_setpoint(s), color=color, label=name)
    for edge in smooth.segment_edges_m:
        ax_f.axvline(edge, color=color, ls=":", lw=0.8)
    t = np.linspace(0, smooth.duration_s, 4000)
    p = smooth.position(smooth.s_of_t(t))
    v = np.linalg.norm(np.gradient(p, t, axis=0), axis=1)
    ax_v.plot(t, 1e3 * smooth.timing.sdot_of_t(t), color=color, label=f"{name}: ṡ(t)")
    ax_v.plot(t, 1e3 * v, "--", color=color, lw=0.8, alpha=0.7, label=f"{name}: |dp/dt|")
    cruise = (t > ramp_s + 0.1) & (t < smooth.duration_s - ramp_s - 0.1)
    print(f"{name}: {smooth.length_m:.3f} m in {smooth.duration_s:.1f} s; segment edges at "
          f"{np.round(smooth.segment_edges_m, 3)} m, force ramp {smooth.force_ramp_m * 1e3:.0f} mm; "
          f"cruise speed {1e3 * v[cruise].min():.2f}–{1e3 * v[cruise].max():.2f} mm/s "
          f"(set {1e3 * speed_mps:.0f}, max deviation "
          f"{100 * np.abs(v[cruise] / speed_mps - 1).max():.2f} %)")
ax_f.set(xlabel="s [m]", ylabel="force setpoint [N]", title="force profile (dotted: segment edges)")
ax_f.legend(fontsize=8)
ax_v.set(xlabel="t [s]", ylabel="speed [mm/s]", title="speed profile")
ax_v.legend(fontsize=7)
fig.tight_layout()

# %% [markdown]
# ## Tool frames in Meshcat
# The real barrel (dent and fouling included), the transferred model paths (grey) and the
# smoothed paths; every 2 cm the tool frame G: x_G = b along the motion (red), y_G = a × b
# (green), z_G = a, the approach into the surface (blue). On the dent's slopes the blue
# axes tilt with the real surface normal.

# %%
meshcat.Delete()
meshcat.SetTriangleMesh("paths/real_barrel", scan.vertices.T.copy(),
                        scan.triangles.T.astype(np.int32).copy(), Rgba(0.15, 0.3, 0.6, 0.6))
triad_m = 0.03
for (name, st), color in zip(stages.items(), (Rgba(1.0, 0.6, 0.0, 1.0), Rgba(0.9, 0.1, 0.6, 1.0))):
    meshcat.SetLine(f"paths/{name}/transferred", st["transferred"].points.T.copy(), 2.0,
                    Rgba(0.3, 0.3, 0.3, 1.0))
    meshcat.SetLine(f"paths/{name}/smoothed", st["sampled"].points.T.copy(), 4.0, color)
    _, frames = st["smooth"].sample(0.02)
    R = frames.R_frames()
    for k, rgba in enumerate((Rgba(1, 0, 0, 1), Rgba(0, 0.8, 0, 1), Rgba(0, 0, 1, 1))):
        start = frames.points
        end = start + triad_m * R[:, :, k]
        meshcat.SetLineSegments(f"paths/{name}/tool_frames/axis{k}", start.T.copy(),
                                end.T.copy(), 2.0, rgba)
    print(f"{name}: {len(frames)} tool frames drawn")
print(f"open {meshcat.web_url()}")
