"""What the thrusters must give to hold the vehicle still while the tool presses the arc.

    python benchmarks/arc_thrust.py [--span 3.1] [--dz 0 -0.2] [--force 60 90]
                                    [--margin 0.9] [--thrusts] [--set key=value ...]
    python benchmarks/arc_thrust.py --mission [--span S] [--set key=value ...]

Statics only, on the true models (no controller, no estimate): for each tool pose of the
barrel_cleaning transverse path planned on the barrel's true pose with ``arc_span_rad``
= SPAN (every 2 cm), from the station moved down by DZ,

1. the arm's configuration there (the planner's reachability IK, each pose alone);
2. the weight and buoyancy of the vehicle, arm and tool in that configuration, and the
   mean current's drag on them (``plant.statics.restoring_wrench_V``, as the start on
   station computes it);
3. the barrel's push on the tool at the set force F: F along the surface's outward
   normal, and the sliding friction mu F against the tool's motion (mu of the barrel),
   carried to the hull by the arm (statics: the wrench about the CB);
4. the thrust of each thruster that cancels the sum, T = B^-1 (-w) (six thrusters, B
   square), and its share of that thruster's limit (forward and reverse differ).

Prints, per station and force, the angle over the barrel's top at each pose, the most
loaded thruster and its share; and the widest symmetric span whose every pose keeps every
thruster within MARGIN of its limit (the rest of the limit is the stabiliser's to
correct with). What it leaves out: the arm's and the vehicle's accelerations, the
controllers' model errors. The runs' saturation (docs/tuning.md, ``paths.arc_span_rad``)
is what this predicts.

``--mission``: every path of the scenario from its own station (``station_offset_W_m``)
at the force it schedules there, hovering at each pose and pressing; the most loaded
thruster over the mission; and the hull's centre of buoyancy (its floats moved, a grid
of +-3 cm in x and y) that leaves the most thrust in reserve: how a vehicle is trimmed
for its task before it dives.
"""

import argparse
import tempfile
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw

from uuv_drake.diagram import make_diagram
from uuv_drake.errors import UnreachablePathError
from uuv_drake.perception.identifier import SYMMETRY_OF_KIND
from uuv_drake.planning.planner import plan_paths
from uuv_drake.planning.reachability import ArmIkModel, check_reachable, path_tool_poses
from uuv_drake.plant.statics import restoring_wrench_V
from uuv_drake.plant.thrusters import thruster_allocation_matrix
from uuv_drake.scenarios import load_scenario


def thrust_limits(config) -> tuple[float, float]:
    """(forward, reverse) thrust limits [N] of one thruster: the rotor limit's thrust, at
    most max_thrust_N."""
    n = config.max_rotor_speed_rps
    return (
        min(config.k_forward_N_per_rps2 * n * n, config.max_thrust_N),
        min(config.k_reverse_N_per_rps2 * n * n, config.max_thrust_N),
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--span", type=float, default=None, help="arc_span_rad [rad] (default: the scenario's)"
    )
    parser.add_argument("--dz", type=float, nargs="+", default=[0.0, -0.2])
    parser.add_argument("--force", type=float, nargs="+", default=[60.0, 90.0])
    parser.add_argument(
        "--margin", type=float, default=0.9, help="share of a thruster's limit the statics may use"
    )
    parser.add_argument("--thrusts", action="store_true", help="print every thrust")
    parser.add_argument("--set", nargs="*", default=[], help="scenario overrides")
    parser.add_argument(
        "--mission",
        action="store_true",
        help="every path at its own scheduled force, and the hull's trim "
        "(its centre of buoyancy) that leaves the most thrust in reserve",
    )
    args = parser.parse_args()
    span = [] if args.span is None else [f"paths.1.arc_span_rad={args.span}"]
    scenario = load_scenario("barrel_cleaning", [*span, "output.recording=false", *args.set])
    barrel = scenario.objects[0]
    X_WO = RigidTransform(RollPitchYaw(barrel.rpy_W_rad), barrel.position_W_m)
    tip = scenario.arm.tool_tip_radius_m()
    path = plan_paths(
        scenario.paths[1:],
        scenario.trajectory,
        X_WO,
        scan_W=None,
        symmetry=SYMMETRY_OF_KIND.get(barrel.kind),
        planner_config=scenario.planner,
        tip_radius_m=tip,
    )[0].smooth
    s_all, poses = path_tool_poses(path, 0.02, tip)
    arm = ArmIkModel.from_models(tool_sdf=scenario.arm.tool_model_path())
    forward, reverse = thrust_limits(scenario.thrusters)
    with tempfile.TemporaryDirectory() as mesh_dir:
        diagram = make_diagram(scenario, meshcat=None, mesh_dir=Path(mesh_dir))
        scene = diagram.scene
        plant = scene.plant
        X_VB = plant.GetFrameByName("arm_mount", scene.vehicle).GetFixedPoseInBodyFrame()
        B_inv = np.linalg.inv(
            thruster_allocation_matrix(plant, scene.vehicle, scenario.thrusters.frame_names)
        )
        context = plant.CreateDefaultContext()
        X_WV0 = scenario.vehicle.X_WV_station()
        if args.mission:
            mission(scenario, diagram, arm, X_VB, B_inv, (forward, reverse), args)
            return
        print(
            f"transverse arc: span {scenario.paths[1].arc_span_rad:.2f} rad, {path.length_m:.3f} m; thrust limits "
            f"{forward:.0f} N forward, {reverse:.0f} N reverse; friction "
            f"{barrel.friction_coefficient}; current {scenario.current.velocity_W_mps} m/s"
        )
        for dz in args.dz:
            X_WV = RigidTransform(X_WV0.rotation(), X_WV0.translation() + [0.0, 0.0, dz])
            rows = []
            for s, X_WG in zip(s_all, poses):
                X = path.pose(s)
                p_WC = X.translation()  # the contact point on the surface
                angle = np.degrees(np.arctan2(*(X_WO.inverse() @ p_WC)[1:]))
                thrusts = pose_thrusts(
                    scenario, diagram, arm, X_VB, B_inv, context, X_WV, path, s, X_WG, args.force
                )
                if thrusts is None:
                    rows.append((angle, None))
                    continue
                shares = []
                for T in thrusts:
                    share = np.where(T >= 0.0, T / forward, -T / reverse)
                    shares.append((int(np.argmax(share)), float(share.max()), T))
                rows.append((angle, shares))
            _report(rows, args, dz)


def pose_thrusts(scenario, diagram, arm, X_VB, B_inv, context, X_WV, path, s, X_WG, forces):
    """The thrust vector [N] that holds the vehicle at X_WV while the tool at arc length s
    of ``path`` (tool pose X_WG) presses with each of ``forces`` [N]; None when the arm
    does not reach the pose (module docstring, steps 1-4)."""
    scene, hydro = diagram.scene, diagram.systems.hydrodynamics
    try:
        q = check_reachable(arm, X_WV, X_VB, [X_WG])[0]
    except UnreachablePathError:
        return None
    scene.plant.SetPositions(context, scene.arm, q)
    w_env = restoring_wrench_V(
        scene,
        hydro,
        X_WV,
        with_arm=True,
        context=context,
        current_velocity_W=scenario.current.velocity_W_mps,
    )
    X = path.pose(s)
    p_WC = X.translation()  # the contact point on the surface
    n_W = -X.rotation().matrix()[:, 2]  # outward normal (the tool axis points in)
    t_W = path.pose(min(s + 1e-3, path.length_m)).translation() - p_WC
    t_W /= max(np.linalg.norm(t_W), 1e-12)
    R_VW = X_WV.rotation().inverse().matrix()
    mu = scenario.objects[0].friction_coefficient
    thrusts = []
    for F in forces:
        f_W = F * n_W - mu * F * t_W
        m_W = np.cross(p_WC - X_WV.translation(), f_W)
        thrusts.append(B_inv @ -(w_env + np.r_[R_VW @ m_W, R_VW @ f_W]))
    return thrusts


def mission(scenario, diagram, arm, X_VB, B_inv, limits, args) -> None:
    """Every path from its own station at the force it schedules; then the centre of
    buoyancy (a float moved on the hull) that minimises the most loaded thruster's share
    over the whole mission, hover included."""
    scene, hydro = diagram.scene, diagram.systems.hydrodynamics
    plant = scene.plant
    context = plant.CreateDefaultContext()
    barrel = scenario.objects[0]
    X_WO = RigidTransform(RollPitchYaw(barrel.rpy_W_rad), barrel.position_W_m)
    tip = scenario.arm.tool_tip_radius_m()
    planned = plan_paths(
        scenario.paths,
        scenario.trajectory,
        X_WO,
        scan_W=None,
        symmetry=SYMMETRY_OF_KIND.get(barrel.kind),
        planner_config=scenario.planner,
        tip_radius_m=tip,
    )
    hull = next(b for b in hydro.model.bodies if b.body_name == scene.hull.name())
    buoyancy_N = hull.volume_m3 * scenario.hydrodynamics.water_density_kgpm3 * 9.81
    cb0 = np.asarray(scenario.hydrodynamics.vehicle_center_of_buoyancy_V_m, float)
    X_WV0 = scenario.vehicle.X_WV_station()
    T_all, labels = [], []
    for config, plan in zip(scenario.paths, planned):
        path = plan.smooth
        offset = np.asarray(getattr(config, "station_offset_W_m", None) or np.zeros(3))
        X_WV = RigidTransform(X_WV0.rotation(), X_WV0.translation() + offset)
        s_all, poses = path_tool_poses(path, 0.02, tip)
        for s, X_WG in zip(s_all, poses):
            F = float(path.force_setpoint(np.array([s]))[0])
            # Hovering there before the press, and pressing.
            thrusts = pose_thrusts(
                scenario, diagram, arm, X_VB, B_inv, context, X_WV, path, s, X_WG, (0.0, F)
            )
            if thrusts is None:
                print(f"  {config.name} s = {s:.2f} m: out of the arm's reach")
                continue
            for force, T in zip((0.0, F), thrusts):
                T_all.append(T)
                labels.append(f"{config.name} s = {s:.2f} m, {force:.0f} N")
    T_all = np.array(T_all)
    forward, reverse = limits

    def worst(T):
        share = np.where(T >= 0.0, T / forward, -T / reverse)
        k = int(np.argmax(share.max(axis=1)))
        return float(share.max()), k, int(np.argmax(share[k]))

    def shifted(dx, dy):
        # The hull's buoyancy moved by (dx, dy) adds (dy B, -dx B, 0) about the CB.
        return T_all + (B_inv @ -np.r_[dy * buoyancy_N, -dx * buoyancy_N, 0, 0, 0, 0])

    share, k, i = worst(T_all)
    print(
        f"mission as configured (centre of buoyancy {cb0.tolist()} m in V): the most loaded "
        f"thruster T{i + 1} at {100 * share:.1f} % of its limit ({labels[k]})"
    )
    grid = np.arange(-0.03, 0.0301, 0.002)
    best = min((worst(shifted(dx, dy))[0], dx, dy) for dx in grid for dy in grid)
    share, k, i = worst(shifted(best[1], best[2]))
    print(
        f"the hull's centre of buoyancy moved by ({best[1]:+.3f}, {best[2]:+.3f}) m (to "
        f"{np.round(cb0 + [best[1], best[2], 0.0], 3).tolist()} m): the most loaded thruster "
        f"T{i + 1} at {100 * share:.1f} % ({labels[k]})"
    )


def _report(rows, args, dz) -> None:
    print(
        f"\nstation {dz:+.2f} m in z: angle over the top, most loaded thruster and its share "
        "of its limit at " + " / ".join(f"{F:.0f} N" for F in args.force)
    )
    for angle, shares in rows[:: max(1, len(rows) // 16)]:
        if shares is None:
            print(f"  {angle:6.1f} deg: out of the arm's reach")
            continue
        print(
            f"  {angle:6.1f} deg: "
            + " / ".join(f"T{i + 1} {100 * share:5.1f} %" for i, share, _ in shares)
            + (
                "  thrusts [N] " + " / ".join(np.array2string(T, precision=0) for _, _, T in shares)
                if args.thrusts
                else ""
            )
        )
    for k, F in enumerate(args.force):
        ok = [abs(a) for a, s in rows if s is not None and s[k][1] <= args.margin]
        bad = [abs(a) for a, s in rows if s is None or s[k][1] > args.margin]
        widest = min(bad) if bad else max(abs(a) for a, _ in rows)
        print(
            f"  at {F:.0f} N every thruster within {100 * args.margin:.0f} % of its limit up "
            f"to +-{widest:.0f} deg over the top" + ("" if ok else " (nowhere)")
        )


if __name__ == "__main__":
    main()
