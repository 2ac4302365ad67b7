"""metrics.json: the contract of DESIGN.md, computed from simulation ground truth.

Errors are measured against the plant (true vehicle pose, true object pose,
true contact force), never against the system's own estimates.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RigidTransform, RotationMatrix


def collect_logs(diagram, context) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Every ``log_*`` VectorLogSink of the diagram -> (times (K,), data (n, K))."""
    logs = {}
    for system in diagram.GetSystems():
        name = system.get_name()
        if name.startswith("log_") and hasattr(system, "FindLog"):
            log = system.FindLog(context)
            logs[name[len("log_"):]] = (log.sample_times().copy(), log.data().copy())
    return logs


def vehicle_poses(diagram, logs) -> tuple[np.ndarray, list[RigidTransform]]:
    """The true vehicle pose X_WV at each logged time."""
    plant = diagram.scene.plant
    hull = plant.GetBodyByName("hull", diagram.scene.vehicle)
    start = hull.floating_positions_start()
    t, x = logs["plant_state"]
    poses = []
    for k in range(x.shape[1]):
        q = x[start:start + 7, k]
        quat = Quaternion(q[:4] / np.linalg.norm(q[:4]))
        poses.append(RigidTransform(quat, q[4:7]))
    return t, poses


def vehicle_deviation(diagram, scenario, logs) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t, |Δp| [m], attitude deviation angle [rad]) of the vehicle from its station."""
    t, poses = vehicle_poses(diagram, logs)
    X_WS = scenario.vehicle.X_WV_station()
    dp = np.array([np.linalg.norm(X.translation() - X_WS.translation()) for X in poses])
    R_WS: RotationMatrix = X_WS.rotation()
    dtheta = np.array([(R_WS.inverse() @ X.rotation()).ToAngleAxis().angle() for X in poses])
    return t, dp, dtheta


def vehicle_block(diagram, scenario, logs, after_s: float = 0.0) -> dict:
    """DESIGN.md's ``vehicle`` block, over t ≥ after_s (transients excluded when > 0)."""
    t, dp, dtheta = vehicle_deviation(diagram, scenario, logs)
    sel = t >= after_s
    if not np.any(sel):
        sel = np.ones_like(t, dtype=bool)
    return {
        "max_position_deviation_mm": float(1e3 * dp[sel].max()),
        "max_attitude_deviation_deg": float(np.degrees(dtheta[sel].max())),
        "rms_position_deviation_mm": float(1e3 * np.sqrt(np.mean(dp[sel] ** 2))),
        "window_start_s": float(t[sel][0]),
        "whole_run_max_position_deviation_mm": float(1e3 * dp.max()),
        "whole_run_max_attitude_deviation_deg": float(np.degrees(dtheta.max())),
    }


def compute_metrics(diagram, scenario, logs, wall_s: float) -> dict:
    """The metrics.json dict for a finished run."""
    sim_s = float(scenario.duration_s)
    metrics = {
        "scenario": scenario.name,
        "sim": {"sim_s": sim_s, "wall_s": float(wall_s),
                "realtime_factor": float(sim_s / wall_s) if wall_s > 0 else 0.0},
    }
    metrics["vehicle"] = vehicle_block(diagram, scenario, logs,
                                       after_s=scenario.output.transient_s)
    _, thrust = logs["thrust_N"]
    metrics["thrusters"] = {"max_abs_thrust_N": float(np.abs(thrust).max()),
                            "mean_abs_thrust_N": float(np.abs(thrust).mean())}
    return metrics
