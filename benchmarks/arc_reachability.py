"""How much of the transverse semicircle the arm reaches, from which hover station.

    python benchmarks/arc_reachability.py [--span 3.1] [--dz 0 -0.1 -0.2] [--dy 0 0.2]

Kinematics only (the planner's reachability IK, joint limits, the tool's roll free): the
barrel_cleaning transverse path planned on the barrel's true pose with ``arc_span_rad``
= SPAN, its tool poses every 2 cm, each solved alone (with restarts) from the station
moved by (0, dy, dz) in W; then the whole path in order, each pose from the previous
solution, as the arm would follow it. Prints the reached angles over the barrel's top,
the largest joint step between samples and each joint's least margin to its limits.
"""

import argparse
import tempfile
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.framework import DiagramBuilder

from uuv_drake.errors import UnreachablePathError
from uuv_drake.perception.identifier import SYMMETRY_OF_KIND
from uuv_drake.planning.planner import plan_paths
from uuv_drake.planning.reachability import ArmIkModel, check_reachable, path_tool_poses
from uuv_drake.plant.scene import add_scene
from uuv_drake.scenarios import load_scenario


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--span", type=float, default=3.1, help="arc_span_rad [rad]")
    parser.add_argument("--dz", type=float, nargs="+", default=[0.0, -0.1, -0.15, -0.2])
    parser.add_argument("--dy", type=float, nargs="+", default=[0.0])
    args = parser.parse_args()
    scenario = load_scenario("barrel_cleaning", [f"paths.1.arc_span_rad={args.span}"])
    barrel = scenario.objects[0]
    X_WO = RigidTransform(RollPitchYaw(barrel.rpy_W_rad), barrel.position_W_m)
    tip = scenario.arm.tool_tip_radius_m()
    path = plan_paths(scenario.paths[1:], scenario.trajectory, X_WO, scan_W=None,
                      symmetry=SYMMETRY_OF_KIND.get(barrel.kind),
                      planner_config=scenario.planner, tip_radius_m=tip)[0].smooth
    s, poses = path_tool_poses(path, 0.02, tip)
    arm = ArmIkModel.from_models(tool_sdf=scenario.arm.tool_model_path())
    with tempfile.TemporaryDirectory() as mesh_dir:
        scene = add_scene(DiagramBuilder(), scenario, mesh_dir=Path(mesh_dir))
        X_VB = scene.plant.GetFrameByName("arm_mount", scene.vehicle).GetFixedPoseInBodyFrame()
    X_WV0 = scenario.vehicle.X_WV_station()
    centre = X_WO.translation()
    # Angle over the top, about the barrel's axis (W x): 0 at the top.
    angles = [np.degrees(np.arctan2(*(X.translation() - centre)[1:])) for X in poses]
    print(f"transverse arc: span {args.span:.2f} rad, {path.length_m:.3f} m, "
          f"{len(poses)} poses ({min(angles):.0f}..{max(angles):.0f} deg over the top)")
    for dz in args.dz:
        for dy in args.dy:
            X_WV = RigidTransform(X_WV0.rotation(), X_WV0.translation() + [0.0, dy, dz])
            reached = []
            for angle, X in zip(angles, poses):
                try:
                    check_reachable(arm, X_WV, X_VB, [X])
                    reached.append(angle)
                except UnreachablePathError:
                    pass
            line = (f"station + (0, {dy:+.2f}, {dz:+.2f}) m: each pose alone {len(reached)}/"
                    f"{len(poses)}" + (f", {min(reached):.0f}..{max(reached):.0f} deg"
                                       if reached else ""))
            try:
                q = check_reachable(arm, X_WV, X_VB, poses, s, path_name="transverse")
                step = np.degrees(np.abs(np.diff(q, axis=0)).max(axis=0))
                margin = np.degrees(np.minimum(q - arm.q_lower, arm.q_upper - q).min(axis=0))
                line += (f"; in order: the whole arc, largest joint step per 2 cm "
                         f"{np.round(step, 1).tolist()} deg, least margins "
                         f"{np.round(margin, 1).tolist()} deg")
            except UnreachablePathError as e:
                line += f"; in order: {e}"
            print(line)


if __name__ == "__main__":
    main()
