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


def write_plots(diagram, scenario, logs, folder: Path, comparison_logs=None) -> list[Path]:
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
    return written
