"""The run's plots (PNG): vehicle displacement, thruster commands, forces, path deviation,
and the analogues of the paper's Fig. 2 (identification) and Fig. 3 (paths on the scan)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.ticker import MaxNLocator
from pydrake.math import RollPitchYaw

from uuv_drake.metrics import station_positions_W, vehicle_poses


def plot_vehicle(diagram, scenario, logs, path: Path) -> None:
    """Vehicle position and attitude deviation from the station (as the paths moved it)
    against time."""
    t, poses = vehicle_poses(diagram, logs)
    X_WS = scenario.vehicle.X_WV_station()
    dp = (np.array([X.translation() for X in poses]) - station_positions_W(scenario, logs, t)) * 1e3
    rpy = np.degrees([RollPitchYaw(X_WS.rotation().inverse() @ X.rotation()).vector()
                      for X in poses])
    fig, (ax1, ax2) = plt.subplots(2, 1, sharex=True, figsize=(8, 6))
    for i, label in enumerate("xyz"):
        ax1.plot(t, dp[:, i], label=f"Δ{label}")
    ax1.set_ylabel("position deviation [mm]")
    ax1.legend(loc="upper right")
    ax1.grid(True, alpha=0.3)
    for i, label in enumerate(("roll", "pitch", "yaw")):
        ax2.plot(t, rpy[:, i], label=label)
    ax2.set_ylabel("attitude deviation [deg]")
    ax2.set_xlabel("t [s]")
    ax2.legend(loc="upper right")
    ax2.grid(True, alpha=0.3)
    fig.suptitle(f"{scenario.name}: vehicle displacement from station")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_thrusters(scenario, logs, path: Path) -> None:
    """Each thruster's thrust against time."""
    t, thrust = logs["thrust_N"]
    fig, ax = plt.subplots(figsize=(8, 4))
    for i in range(thrust.shape[0]):
        ax.plot(t, thrust[i], label=f"T{i + 1}")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("thrust [N]")
    ax.grid(True, alpha=0.3)
    ax.legend(ncol=6, loc="upper right", fontsize="small")
    ax.set_title(f"{scenario.name}: thruster commands (actual thrust)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_vehicle_comparison(diagram, scenario, logs, comparison_logs, path: Path) -> None:
    """|Δp| and attitude deviation of the main run against each comparison run."""
    from uuv_drake.metrics import vehicle_deviation

    fig, (ax1, ax2) = plt.subplots(2, 1, sharex=True, figsize=(8, 6))
    runs = [("this run", diagram, scenario, logs)] + [
        (name, d, s, lg) for name, (d, s, lg) in comparison_logs.items()]
    for label, d, s, lg in runs:
        t, dp, dtheta = vehicle_deviation(d, s, lg)
        ax1.plot(t, 1e3 * dp, label=label)
        ax2.plot(t, np.degrees(dtheta), label=label)
    ax1.set_ylabel("|Δp| [mm]")
    ax2.set_ylabel("attitude deviation [deg]")
    ax2.set_xlabel("t [s]")
    for ax in (ax1, ax2):
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right")
    fig.suptitle(f"{scenario.name}: vehicle deviation, comparisons")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_forces(series, path_name: str, path_index: int, path: Path) -> None:
    """The paper's Fig. 5: normal force (red), tangential (blue), setpoint (dashed), and the
    normal force as the loop measures it from the joint torques."""
    from uuv_drake.planning.trajectory import Phase

    working = (series.path_index == path_index) & np.isin(
        series.phase, [int(Phase.PRESS), int(Phase.RUN), int(Phase.DWELL), int(Phase.RELEASE)])
    if not np.any(working):
        return
    t = series.t[working]
    fig, ax = plt.subplots(figsize=(9, 4))
    ax.plot(t, series.normal_N[working], color="red", label="normal force (true)")
    ax.plot(t, series.tangential_N[working], color="blue", label="tangential force (true)")
    ax.plot(t, series.setpoint_N[working], "k--", label="setpoint")
    # What the force loop sees (no sensor): the estimate along a_j, or its friction-cone
    # normal force while the tool slides (ForcePid.friction_cone).
    ax.plot(t, series.measured_N[working], color="orange", alpha=0.7, lw=0.8,
            label="normal force measured (no sensor)")
    run = working & (series.phase == int(Phase.RUN))
    if np.any(run):
        ax.axvspan(series.t[run][0], series.t[run][-1], color="0.9", zorder=0,
                   label="moving at set speed")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("force on the object [N]")
    ax.set_title(f"{path_name}: contact force components (cf. the paper's Fig. 5)")
    ax.grid(True, alpha=0.3)
    # Below the axes: inside, it hid the tangential force at the path's end.
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=3, fontsize="small")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_path_deviation(series, planned, tip_radius_m: float, path: Path) -> None:
    """Tangent-plane deviation of the true tool from each desired path, against arc length."""
    from uuv_drake.metrics import path_deviation
    from uuv_drake.planning.trajectory import Phase

    fig, ax = plt.subplots(figsize=(8, 3.5))
    for k, plan in enumerate(planned):
        run = (series.phase == int(Phase.RUN)) & (series.path_index == k)
        if not np.any(run):
            continue
        deviation = path_deviation(plan.smooth, tip_radius_m, series.p_WG[run], series.s_m[run])
        ax.plot(series.s_m[run], 1e3 * deviation, label=plan.name)
    ax.set_xlabel("arc length s [m]")
    ax.set_ylabel("tool deviation [mm]")
    ax.set_title("tool deviation from the desired path (tangent plane, ground truth)")
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_paths_3d(planned, path: Path) -> None:
    """Each path on the model (transferred), projected onto the scan, and smoothed."""
    fig = plt.figure(figsize=(8, 6))
    ax = fig.add_subplot(projection="3d")
    for plan in planned:
        P = plan.transferred.points
        ax.plot(P[:, 0], P[:, 1], P[:, 2], ":", label=f"{plan.name}: model, transferred (eq. 3)")
        P = plan.projected.points
        ax.plot(P[:, 0], P[:, 1], P[:, 2], ".", ms=2, label=f"{plan.name}: projected on the scan")
        s = np.linspace(0, plan.smooth.length_m, 200)
        P = plan.smooth.position(s)
        ax.plot(P[:, 0], P[:, 1], P[:, 2], "-", label=f"{plan.name}: B-spline")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.legend(fontsize="x-small")
    ax.set_title("tool paths in W")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def write_plots(diagram, scenario, logs, folder: Path, comparison_logs=None, series=None,
                planned=None, identification: IdentificationView | None = None) -> list[Path]:
    """Write every plot this run has data for; returns their paths."""
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    if comparison_logs:
        path = folder / "vehicle_comparison.png"
        plot_vehicle_comparison(diagram, scenario, logs, comparison_logs, path)
        written.append(path)
    path = folder / "vehicle_displacement.png"
    plot_vehicle(diagram, scenario, logs, path)
    written.append(path)
    path = folder / "thruster_commands.png"
    plot_thrusters(scenario, logs, path)
    written.append(path)
    if series is not None and planned:
        for k, plan in enumerate(planned):
            path = folder / f"forces_{plan.name}.png"
            plot_forces(series, plan.name, k, path)
            written.append(path)
        path = folder / "path_deviation.png"
        plot_path_deviation(series, planned, scenario.arm.tool_tip_radius_m(), path)
        written.append(path)
    if planned:
        path = folder / "paths.png"
        plot_paths_3d(planned, path)
        written.append(path)
    if identification is not None:
        path = folder / "identification.png"
        plot_identification(identification, path)
        written.append(path)
        if len(identification.object_scan_W):
            path = folder / "paths_on_scan.png"
            plot_paths_on_scan(identification.object_scan_W, planned_points(planned or []), path)
            written.append(path)
    return written


def planned_points(planned, spacing_m: float = 0.005) -> dict[str, np.ndarray]:
    """name -> (N, 3) points in W of each planned path's B-spline, every ``spacing_m``."""
    return {plan.name: plan.smooth.sample(spacing_m)[1].points for plan in planned}


# The paper's Fig. 2 and 3 (identification, paths on the scan), drawn from what the run's
# identification holds. Clouds are subsampled (a fixed stride, so a run's figure is
# reproducible) to what a scatter plot shows legibly.

SCENE_IMAGE_CELLS = 120
"""Cells across the camera's view in which the scene cloud's range is averaged (Fig. 2)."""
OBJECT_POINTS_SHOWN = 5000
"""Scan points around the object drawn in a 3-D view (Fig. 2, Fig. 3)."""
MODEL_POINTS_SHOWN = 2000
"""Aligned-model vertices drawn in the camera's view (Fig. 2)."""
NEAR_OBJECT_MARGIN_FRACTION = 0.15
"""The 3-D view of Fig. 2 shows the scene within the identified model's bounding box,
grown by this fraction of its size on every side."""
FIGURE_DPI = 90
"""Resolution of the Fig. 2 and 3 analogues: legible and about 200 kB."""
SUBSAMPLE_SEED = 0
"""Seed of the subsampling: a run's figures are reproducible."""
VIEW_ELEVATION_DEG = 32.0
"""Elevation of the 3-D views [deg]: high enough to see the object's top, where the
paths run, low enough that its curvature shows."""
VIEW_AZIMUTH_OFFSET_DEG = 25.0
"""The 3-D views look across the object's long axis, turned by this much [deg] so that
its end shows too."""


@dataclasses.dataclass
class IdentificationView:
    """What the paper's Fig. 2 and 3 show, from one identification; all in W [m].

    scene_W (N, 3): the camera's cloud (finite points). model_vertices_W (V, 3) and
    model_triangles (T, 3): the model at the identified pose. check_on_scan_W and
    check_on_model_W (K, 3): the check path's points C_i on the scanned surface and C'_i
    on the model (eq. 2). object_scan_W (M, 3): the triangulated scan around the object
    (the object's point cloud). p_WC (3,): the camera. Q_mm, threshold_mm, accepted: the
    verification's outcome.
    """

    scene_W: np.ndarray
    model_vertices_W: np.ndarray
    model_triangles: np.ndarray
    check_on_scan_W: np.ndarray
    check_on_model_W: np.ndarray
    object_scan_W: np.ndarray
    p_WC: np.ndarray
    R_WC: np.ndarray
    Q_mm: float
    threshold_mm: float
    accepted: bool


def identification_view(held, cloud_C: np.ndarray, model_vertices_O: np.ndarray,
                        model_triangles: np.ndarray) -> IdentificationView | None:
    """The :class:`IdentificationView` of an identifier's held result (``held``: its
    ``identification_result`` value: X_WC, X_WO, result, scanned_surface_W), the camera's
    cloud (H, W, 3) in C and the model mesh in its own frame O; None when nothing was
    identified."""
    result = held.result
    if result is None or not result.found:
        return None
    X_WC = held.X_WC
    points_C = np.asarray(cloud_C, dtype=np.float64).reshape(-1, 3)
    points_C = points_C[np.all(np.isfinite(points_C), axis=1)]

    def in_W(points, X):
        if points is None or len(points) == 0:
            return np.zeros((0, 3))
        return (X.rotation().matrix() @ np.asarray(points).T).T + X.translation()

    return IdentificationView(
        scene_W=in_W(points_C, X_WC),
        model_vertices_W=in_W(model_vertices_O, held.X_WO),
        model_triangles=np.asarray(model_triangles),
        check_on_scan_W=in_W(result.C, X_WC),
        check_on_model_W=in_W(result.C_prime, X_WC),
        object_scan_W=np.asarray(held.scanned_surface_W.vertices),
        p_WC=np.asarray(X_WC.translation()),
        R_WC=np.asarray(X_WC.rotation().matrix()),
        Q_mm=1e3 * float(result.Q_m),
        threshold_mm=1e3 * float(result.threshold_m),
        accepted=bool(result.accepted),
    )


def _subsample(points: np.ndarray, n: int) -> np.ndarray:
    """At most ``n`` of ``points``, drawn without replacement by a fixed-seed generator (a
    stride through an organised cloud draws its rows as stripes)."""
    if len(points) <= n:
        return points
    chosen = np.random.default_rng(SUBSAMPLE_SEED).choice(len(points), n, replace=False)
    return points[np.sort(chosen)]


def _object_view(ax, points_W: np.ndarray) -> None:
    """Equal scale on the three axes and a view across the long axis of ``points_W``."""
    center = points_W.mean(axis=0)
    spread = points_W - center
    ax.set_box_aspect(np.maximum(np.ptp(points_W, axis=0), 1e-3))
    _, _, vt = np.linalg.svd(spread[:, :2], full_matrices=False)
    long_axis = vt[0]
    azimuth = np.degrees(np.arctan2(long_axis[1], long_axis[0])) - 90.0
    ax.view_init(elev=VIEW_ELEVATION_DEG, azim=azimuth + VIEW_AZIMUTH_OFFSET_DEG)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.tick_params(labelsize="x-small")
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_major_locator(MaxNLocator(4))


def _in_image(view: IdentificationView, points_W: np.ndarray) -> np.ndarray:
    """(N, 2) normalised image coordinates (x/z, y/z in C) of ``points_W``, image y up."""
    points_C = (view.R_WC.T @ (points_W - view.p_WC).T).T
    z = np.where(points_C[:, 2] > 1e-6, points_C[:, 2], np.nan)
    return np.column_stack([points_C[:, 0] / z, -points_C[:, 1] / z])


def plot_identification(view: IdentificationView, path: Path) -> None:
    """The paper's Fig. 2 (b): the scene's cloud with the identified model and the
    circular check path projected on the scan (C_i) and on the model (C'_i), eq. (2). Left,
    the camera's view (normalised image coordinates); right, 3-D around the object."""
    fig = plt.figure(figsize=(12, 5.2))
    ax1 = fig.add_subplot(1, 2, 1)
    # The cloud as an image of its mean range per cell: a scatter of it is noise.
    uv = _in_image(view, view.scene_W)
    seen = np.all(np.isfinite(uv), axis=1)
    depth = np.linalg.norm(view.scene_W - view.p_WC, axis=1)
    shown = ax1.hexbin(uv[seen, 0], uv[seen, 1], C=depth[seen], gridsize=SCENE_IMAGE_CELLS,
                       reduce_C_function=np.mean, cmap="Greys_r", linewidths=0)
    fig.colorbar(shown, ax=ax1, shrink=0.7, label="scene cloud: range [m]")
    model = _subsample(view.model_vertices_W, MODEL_POINTS_SHOWN)
    uv = _in_image(view, model)
    ax1.scatter(uv[:, 0], uv[:, 1], s=1.0, color="tab:orange", alpha=0.25,
                label="model, identified pose", rasterized=True)
    for points, style, label in (
            (view.check_on_scan_W, {"color": "tab:blue", "marker": "o", "s": 9},
             "check path on the scan, C_i"),
            (view.check_on_model_W, {"color": "red", "marker": ".", "s": 2},
             "check path on the model, C'_i")):
        if len(points):
            uv = _in_image(view, points)
            ax1.scatter(uv[:, 0], uv[:, 1], label=label, **style)
    ax1.set_aspect("equal")
    ax1.set_xlabel("x / z (camera)")
    ax1.set_ylabel("−y / z (camera)")
    ax1.set_title("the camera's view")
    ax1.legend(loc="lower left", fontsize="x-small", markerscale=2, framealpha=0.9)

    ax2 = fig.add_subplot(1, 2, 2, projection="3d")
    low, high = view.model_vertices_W.min(axis=0), view.model_vertices_W.max(axis=0)
    margin = NEAR_OBJECT_MARGIN_FRACTION * (high - low)
    near = view.scene_W[np.all((view.scene_W > low - margin) & (view.scene_W < high + margin),
                               axis=1)]
    near = _subsample(near, OBJECT_POINTS_SHOWN)
    ax2.scatter(*near.T, s=0.5, color="0.55", alpha=0.5, label="scan", rasterized=True)
    model = _subsample(view.model_vertices_W, MODEL_POINTS_SHOWN)
    ax2.plot_trisurf(*view.model_vertices_W.T, triangles=view.model_triangles,
                     color="tab:orange", alpha=0.12, linewidth=0, label="model, identified pose")
    if len(view.check_on_scan_W):
        ax2.scatter(*view.check_on_scan_W.T, s=9, color="tab:blue", label="C_i (scan)")
    if len(view.check_on_model_W):
        ax2.scatter(*view.check_on_model_W.T, s=2, color="red", marker=".",
                    label="C'_i (model)")
    _object_view(ax2, np.vstack([near, model]) if len(near) else model)
    ax2.set_title("around the object (W)")
    ax2.legend(loc="upper left", fontsize="x-small", markerscale=2)
    verdict = "accepted" if view.accepted else "rejected"
    fig.suptitle(f"identification (cf. the paper's Fig. 2b): Q = {view.Q_mm:.2f} mm, "
                 f"threshold {view.threshold_mm:.2f} mm, {verdict}")
    fig.tight_layout()
    fig.savefig(path, dpi=FIGURE_DPI)
    plt.close(fig)


def plot_paths_on_scan(object_scan_W: np.ndarray, paths_W: dict[str, np.ndarray],
                       path: Path) -> None:
    """The paper's Fig. 3: the object's point cloud (a) and the tool paths superimposed
    on it (b). ``paths_W``: name -> (N, 3) points of each planned path in W."""
    fig = plt.figure(figsize=(12, 5))
    cloud = _subsample(object_scan_W, OBJECT_POINTS_SHOWN)
    ax1 = fig.add_subplot(1, 2, 1, projection="3d")
    shown = ax1.scatter(*cloud.T, c=cloud[:, 2], s=1.0, cmap="viridis", rasterized=True)
    fig.colorbar(shown, ax=ax1, shrink=0.5, pad=0.02, orientation="horizontal",
                 label="height z [m]")
    _object_view(ax1, cloud)
    ax1.set_title("(a) the object's point cloud (scan, W)")
    ax2 = fig.add_subplot(1, 2, 2, projection="3d")
    ax2.scatter(*cloud.T, s=0.6, color="0.7", alpha=0.4, rasterized=True)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for k, (name, points) in enumerate(paths_W.items()):
        points = np.asarray(points)
        color = colors[(k + 3) % len(colors)]
        ax2.plot(*points.T, "-", lw=2.5, color=color, label=name)
        ax2.scatter(*points[0], s=30, color=color, marker="o")
    _object_view(ax2, cloud)
    ax2.set_title("(b) the tool paths superimposed on it")
    if paths_W:
        ax2.legend(loc="upper left", fontsize="small")
    fig.suptitle("the object and its tool paths (cf. the paper's Fig. 3)")
    fig.tight_layout()
    fig.savefig(path, dpi=FIGURE_DPI)
    plt.close(fig)
