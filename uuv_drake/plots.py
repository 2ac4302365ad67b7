"""The run's plots (PNG): vehicle displacement, thruster commands, forces, path deviation."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from pydrake.math import RollPitchYaw

from uuv_drake.metrics import vehicle_poses


def plot_vehicle(diagram, scenario, logs, path: Path) -> None:
    """Vehicle position and attitude deviation from the station against time."""
    t, poses = vehicle_poses(diagram, logs)
    X_WS = scenario.vehicle.X_WV_station()
    dp = np.array([X.translation() - X_WS.translation() for X in poses]) * 1e3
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
                planned=None) -> list[Path]:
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
    return written
