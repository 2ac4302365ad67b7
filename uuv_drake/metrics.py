"""metrics.json: the contract of docs/architecture.md, computed from simulation ground truth.

Errors are measured against the plant (true vehicle pose, true object pose,
true contact force), never against the system's own estimates.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix


def collect_logs(diagram, context) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Every ``log_*`` VectorLogSink of the diagram -> (times (K,), data (n, K))."""
    logs = {}
    for name, sink in diagram.systems.logs.items():
        log = sink.FindLog(context)
        logs[name] = (log.sample_times().copy(), log.data().copy())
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


def station_positions_W(scenario, logs, t: np.ndarray) -> np.ndarray:
    """(N, 3) where the vehicle was asked to hover at the times t [m]: the station, moved
    by the trajectory's logged ``station_offset_W`` where there is one."""
    p = np.tile(scenario.vehicle.X_WV_station().translation(), (len(t), 1))
    if "station_offset_W" in logs:
        t_log, offset = logs["station_offset_W"]
        p += np.stack([np.interp(t, t_log, offset[i]) for i in range(3)], axis=1)
    return p


def vehicle_deviation(diagram, scenario, logs) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t, |Δp| [m], attitude deviation angle [rad]) of the vehicle from its station (as
    the paths moved it)."""
    t, poses = vehicle_poses(diagram, logs)
    X_WS = scenario.vehicle.X_WV_station()
    p_WS = station_positions_W(scenario, logs, t)
    dp = np.array([np.linalg.norm(X.translation() - p) for X, p in zip(poses, p_WS, strict=True)])
    R_WS: RotationMatrix = X_WS.rotation()
    dtheta = np.array([(R_WS.inverse() @ X.rotation()).ToAngleAxis().angle() for X in poses])
    return t, dp, dtheta


def vehicle_block(diagram, scenario, logs, after_s: float = 0.0) -> dict:
    """The ``vehicle`` block of the contract, over t ≥ after_s (transients excluded when > 0)."""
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


def vehicle_block_where(diagram, scenario, logs, times: np.ndarray, deviation=None) -> dict:
    """The vehicle block over the logged samples at ``times`` (e.g. while the tool presses).

    deviation: ``vehicle_deviation(diagram, scenario, logs)`` if already computed."""
    t, dp, dtheta = deviation if deviation is not None else vehicle_deviation(
        diagram, scenario, logs)
    sel = np.isin(np.round(t, 6), np.round(times, 6))
    if not np.any(sel):
        return {"max_position_deviation_mm": None, "max_attitude_deviation_deg": None,
                "samples": 0}
    return {"max_position_deviation_mm": float(1e3 * dp[sel].max()),
            "max_attitude_deviation_deg": float(np.degrees(dtheta[sel].max())),
            "rms_position_deviation_mm": float(1e3 * np.sqrt(np.mean(dp[sel] ** 2))),
            "samples": int(np.count_nonzero(sel))}


def _rms_percent(error: np.ndarray, setpoint: float) -> float | None:
    """RMS of ``error`` in % of ``setpoint``; None for no samples."""
    if not len(error):
        return None
    return float(100 * np.sqrt(np.mean(error ** 2)) / setpoint)


def _prefixed(block: dict, prefix: str) -> dict:
    """``block``'s deviation figures with ``prefix`` on their keys (no sample count)."""
    return {prefix + key: value for key, value in block.items() if key != "samples"}


def compute_metrics(diagram, scenario, logs, wall_s: float) -> dict:
    """The metrics.json dict for a finished run."""
    sim_s = float(scenario.duration_s)
    metrics = {
        "scenario": scenario.name,
        "sim": {"sim_s": sim_s, "wall_s": float(wall_s),
                "realtime_factor": float(sim_s / wall_s) if wall_s > 0 else 0.0},
    }
    controller_model = getattr(diagram, "controller_model", None)
    if controller_model is not None:
        metrics["controller_model"] = controller_model.to_metrics()
    if "safety_events" in logs:
        from uuv_drake.control.safety import safety_events

        metrics["safety_events"] = safety_events(logs["safety_events"][1][:, -1])
    metrics["vehicle"] = vehicle_block(diagram, scenario, logs,
                                       after_s=scenario.output.transient_s)
    _, thrust = logs["thrust_N"]
    metrics["thrusters"] = {"max_abs_thrust_N": float(np.abs(thrust).max()),
                            "mean_abs_thrust_N": float(np.abs(thrust).mean())}
    return metrics


# ---------------------------------------------------------------- the arm at work


@dataclasses.dataclass
class ContactSeries:
    """Time series of one run's tool contact, from the logs (all at the log period)."""

    t: np.ndarray
    f_W: np.ndarray          # (K, 3) true force of the tool on the object [N]
    in_contact: np.ndarray   # (K,) bool
    normal_N: np.ndarray     # (K,) true normal force (into the real surface) [N]
    tangential_N: np.ndarray  # (K,) true tangential force magnitude [N]
    F_est_W: np.ndarray      # (K, 3) estimated force [N]
    setpoint_N: np.ndarray   # (K,) commanded force setpoint [N]
    phase: np.ndarray        # (K,) int
    path_index: np.ndarray   # (K,) int
    s_m: np.ndarray          # (K,) arc length along the current path [m]
    p_WG: np.ndarray         # (K, 3) true tool-tip centre [m]
    measured_N: np.ndarray   # (K,) the force the loop regulates (ForcePid's measure) [N]


def _real_surface_normals(diagram, points_W: np.ndarray) -> np.ndarray:
    """Outward unit normals of the REAL objects' meshes at the points nearest to points_W."""
    import open3d as o3d

    from uuv_drake.plant.objects import real_mesh

    scene_o3d = o3d.t.geometry.RaycastingScene()
    for config in diagram.scene.object_configs.values():
        vertices, triangles = real_mesh(config)
        X_WO = RigidTransform(RollPitchYaw(config.rpy_W_rad), config.position_W_m)
        v_W = vertices @ X_WO.rotation().matrix().T + X_WO.translation()
        scene_o3d.add_triangles(o3d.core.Tensor(v_W.astype(np.float32)),
                                o3d.core.Tensor(triangles.astype(np.uint32)))
    query = o3d.core.Tensor(np.nan_to_num(points_W).astype(np.float32))
    closest = scene_o3d.compute_closest_points(query)
    return closest["primitive_normals"].numpy().astype(float)


def contact_series(diagram, logs) -> ContactSeries:
    """The tool's true contact (force split along the real surface normal) and estimate."""
    plant = diagram.scene.plant
    t, contact = logs["tool_contact_W"]
    f_W = contact[:3].T
    p_contact = contact[3:6].T
    in_contact = contact[6] > 0.5
    # The contact patch's own normal (ToolContactTruth: the faces under the tip, each
    # weighted by the force it carries); the nearest facet's normal where no patch
    # normal was logged (point contact without a normal).
    normals = contact[7:10].T.copy()
    missing = in_contact & (np.einsum("ij,ij->i", normals, normals) < 0.5)
    if np.any(missing):
        normals[missing] = _real_surface_normals(diagram, p_contact[missing])
    normal = -np.einsum("ij,ij->i", f_W, normals)  # force into the surface
    tangential = np.linalg.norm(f_W + normal[:, None] * normals, axis=1)
    normal[~in_contact] = 0.0
    tangential[~in_contact] = 0.0
    # True tool-tip centre from the logged plant state.
    _, x = logs["plant_state"]
    context = plant.CreateDefaultContext()
    frame = plant.GetFrameByName("tool_tip", diagram.scene.tool)
    p_WG = np.empty((x.shape[1], 3))
    nq = plant.num_positions()
    for k in range(x.shape[1]):
        plant.SetPositions(context, x[:nq, k])
        p_WG[k] = plant.CalcPointsPositions(context, frame, np.zeros(3), plant.world_frame())[:, 0]
    return ContactSeries(
        t=t, f_W=f_W, in_contact=in_contact, normal_N=normal, tangential_N=tangential,
        F_est_W=logs["F_W_estimated"][1].T, setpoint_N=logs["force_setpoint_N"][1][0],
        phase=np.rint(logs["phase"][1][0]).astype(int),
        path_index=np.rint(logs["path_index"][1][0]).astype(int),
        s_m=logs["path_s_m"][1][0], p_WG=p_WG, measured_N=logs["force_measured_N"][1][0])


def _settle_time(t: np.ndarray, error: np.ndarray, band: float, max_s: float) -> float:
    """Time from t[0] after which |error| stays ≤ band to the end (capped at max_s)."""
    outside = np.flatnonzero(np.abs(error) > band)
    if len(outside) == 0:
        return 0.0
    last = outside[-1]
    if last + 1 >= len(t):
        return float(max_s)
    return float(min(t[last + 1] - t[0], max_s))


def path_deviation(smooth, tip_radius_m: float, p_WG: np.ndarray, s_guess: np.ndarray):
    """Distance of the true tool centre from the desired G-curve, in the surface's tangent
    plane (the normal component is the force loop's business) [m], per sample."""
    s_grid = np.linspace(0.0, smooth.length_m, max(2, int(smooth.length_m / 2e-4) + 1))
    A = smooth.approach(s_grid)
    G = smooth.position(s_grid) - tip_radius_m * A
    deviation = np.empty(len(p_WG))
    for k, (p, s0) in enumerate(zip(p_WG, s_guess)):
        window = np.abs(s_grid - s0) < 0.02
        if not np.any(window):
            window = np.ones_like(s_grid, dtype=bool)
        d = p - G[window]
        j = np.argmin(np.einsum("ij,ij->i", d, d))
        a = A[window][j]
        lateral = d[j] - np.dot(d[j], a) * a
        deviation[k] = np.linalg.norm(lateral)
    return deviation


def paths_block(diagram, scenario, logs, context, series: ContactSeries | None = None) -> list:
    """The ``paths`` list of the contract: per path, per force segment, from ground truth."""
    from uuv_drake.planning.trajectory import Phase

    planner = diagram.systems.path_planner
    planned = planner.planned(planner.GetMyContextFromRoot(context))
    series = series or contact_series(diagram, logs)
    band_fraction = scenario.output.settle_band_fraction
    vehicle = vehicle_deviation(diagram, scenario, logs)
    blocks = []
    for k, plan in enumerate(planned):
        smooth = plan.smooth
        run = (series.phase == int(Phase.RUN)) & (series.path_index == k)
        block = {"name": plan.name, "segments": []}
        if not np.any(run):
            block.update(max_path_deviation_mm=float("nan"), rms_path_deviation_mm=float("nan"),
                         contact_fraction=0.0, force_estimate_rms_error_N=float("nan"),
                         completed=False)
            blocks.append(block)
            continue
        edges = np.concatenate([[0.0], smooth.segment_edges_m, [smooth.length_m]])
        forces = [float(smooth.force_setpoint(0.5 * (edges[i] + edges[i + 1])))
                  for i in range(len(edges) - 1)]
        # A segment runs from the start of the blend out of the previous level (the
        # setpoint change, from which settle_s counts) to the start of the blend into
        # the next one: the blend's second half belongs to the next setpoint, and
        # counting it here made every segment's end look unsettled.
        half = 0.5 * smooth.force_ramp_m
        starts = [0.0] + [e - half for e in edges[1:-1]]
        ends = [e - half for e in edges[1:-1]] + [smooth.length_m + 1e-9]
        for i, setpoint in enumerate(forces):
            sel = run & (series.s_m >= starts[i]) & (series.s_m < ends[i])
            if i == len(forces) - 1:
                sel |= (series.phase == int(Phase.DWELL)) & (series.path_index == k)
            if np.count_nonzero(sel) < 3:
                continue
            t_seg = series.t[sel]
            error = series.normal_N[sel] - setpoint
            settle = _settle_time(t_seg, error, band_fraction * setpoint,
                                  max(0.0, t_seg[-1] - t_seg[0] - 1.0))
            steady = t_seg >= t_seg[0] + settle
            block["segments"].append({
                "setpoint_N": setpoint,
                "mean_normal_N": float(np.mean(series.normal_N[sel][steady])),
                "rms_error_N": float(np.sqrt(np.mean(error[steady] ** 2))),
                "max_abs_error_N": float(np.max(np.abs(error[steady]))),
                "settle_s": settle,
                "rms_error_percent": float(100 * np.sqrt(np.mean(error[steady] ** 2)) / setpoint),
                "mean_tangential_N": float(np.mean(series.tangential_N[sel][steady])),
                "duration_s": float(t_seg[-1] - t_seg[0]),
                # The reading of the target: settled within 2 s, then ≤ 1 % RMS.
                "rms_error_percent_from_2s": _rms_percent(error[t_seg >= t_seg[0] + 2.0],
                                                          setpoint),
                # Over the whole segment, settling included: the "while pressing".
                **_prefixed(vehicle_block_where(diagram, scenario, logs, t_seg, vehicle),
                            "vehicle_"),
            })
        deviation = path_deviation(smooth, scenario.arm.tool_tip_radius_m(),
                                   series.p_WG[run], series.s_m[run])
        contact = run & series.in_contact
        est_error = np.linalg.norm(series.F_est_W[contact] - series.f_W[contact], axis=1)
        pressing = (series.path_index == k) & np.isin(
            series.phase, [int(Phase.PRESS), int(Phase.RUN), int(Phase.DWELL),
                           int(Phase.RELEASE)])
        peak = float(np.max(series.normal_N[pressing])) if np.any(pressing) else 0.0
        block.update(
            peak_normal_N=peak,
            peak_normal_ratio=peak / max(forces),
            max_path_deviation_mm=float(1e3 * deviation.max()),
            rms_path_deviation_mm=float(1e3 * np.sqrt(np.mean(deviation ** 2))),
            contact_fraction=float(np.mean(series.in_contact[run])),
            force_estimate_rms_error_N=float(np.sqrt(np.mean(est_error ** 2))) if len(est_error)
            else float("nan"),
            force_estimate_rms_error_percent=float(
                100 * np.sqrt(np.mean(est_error ** 2)) / np.mean(np.abs(series.normal_N[contact])))
            if len(est_error) else float("nan"),
            length_m=float(smooth.length_m),
            # The run reached the path's end (an abort's retract is not a completion).
            completed=bool(np.any((series.path_index == k) & np.isin(
                series.phase, [int(Phase.DWELL), int(Phase.RELEASE)]))
                or float(np.max(series.s_m[run])) >= smooth.length_m - 1e-3),
        )
        blocks.append(block)
    return blocks
