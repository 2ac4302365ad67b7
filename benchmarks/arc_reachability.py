"""How much of the transverse semicircle the arm reaches, from which hover station.

    python benchmarks/arc_reachability.py [--span 3.1] [--dz 0 -0.1 -0.2] [--dy 0 0.2]
                                          [--replay]

Kinematics only (the planner's reachability IK, joint limits, the tool's roll free): the
barrel_cleaning transverse path planned on the barrel's true pose with ``arc_span_rad``
= SPAN, its tool poses every 2 cm, each solved alone (with restarts) from the station
moved by (0, dy, dz) in W; then the whole path in order, each pose from the previous
solution, as the arm would follow it. Prints the reached angles over the barrel's top,
the largest joint step between samples and each joint's least margin to its limits.

``--replay``: from each station, the tool roll planned along the arc
(:class:`uuv_drake.planning.roll_plan.RollPlanner`: q5 kept off 0 on one sign), then the
arm controller's own differential IK (its gains, damping, roll weight, limits; 250 Hz,
the tool at 2 cm/s, the vehicle still) replayed along the arc with that roll and with
the roll left to the IK (a constant roll): the worst distance from the path after the
first sample, the least |q5|, the wrist's sign changes and the fastest joint.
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
    parser.add_argument("--replay", action="store_true",
                        help="replay the controller's IK along the arc, planned roll vs free")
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
            if args.replay:
                for line in replay(scenario, path, X_WV, X_VB, tip):
                    print("  " + line)


def replay(scenario, path, X_WV, X_VB, tip_radius_m: float) -> list[str]:
    """The controller's differential IK along ``path`` from X_WV, with the planned roll
    and with the roll left free (module docstring); one line each."""
    from pydrake.math import RotationMatrix
    from pydrake.multibody.tree import JacobianWrtVariable

    from uuv_drake.control import arm_ik
    from uuv_drake.planning.phases import TrajectoryConfig
    from uuv_drake.planning.roll_plan import RollPlanner
    from uuv_drake.plant.arm_model import make_arm_model

    ik, config = arm_ik.IK_SETTINGS, scenario.arm_controller
    offset = tip_radius_m + TrajectoryConfig().contact_clearance_m
    arm = ArmIkModel.from_models(tool_sdf=scenario.arm.tool_model_path())
    profile = RollPlanner(arm, X_WV, X_VB).plan(path, offset)
    model = make_arm_model(tool_model=scenario.arm.tool_model_path())
    plant, G = model.plant, model.tool_frame
    context = plant.CreateDefaultContext()
    q_lower = model.q_lower + ik.joint_limit_margin_rad
    q_upper = model.q_upper - ik.joint_limit_margin_rad
    gain = np.r_[np.full(3, config.task_orientation_gain_per_s),
                 np.full(3, config.task_position_gain_per_s)]
    dt, speed = config.period_s, 0.02
    X_VW = X_WV.inverse()
    lines = []
    for name, roll, weight in (("planned roll", profile, 1.0),
                               ("roll left free", None, config.tool_roll_weight)):
        if roll is None and name == "planned roll":
            lines.append("planned roll: no wrist branch reaches the whole arc")
            continue

        def X_VG(s, roll=roll):
            X = path.pose(min(s, path.length_m))
            R = X.rotation() @ RotationMatrix.MakeZRotation(roll(s) if roll else 0.0)
            return X_VW @ RigidTransform(R, X.translation() - offset * R.matrix()[:, 2])

        q0 = (profile.q_rad[0] if roll is not None else
              check_reachable(arm, X_WV, X_VB, [X_WV @ X_VG(0.0)])[0])
        q, worst, q5, fastest, flips = q0.copy(), 0.0, [], np.zeros(6), 0
        for k, s in enumerate(np.arange(0.0, path.length_m, speed * dt)):
            X_s, X_n = X_VG(s), X_VG(s + speed * dt)
            plant.SetPositions(context, q)
            X = G.CalcPoseInWorld(context)
            J = plant.CalcJacobianSpatialVelocity(context, JacobianWrtVariable.kV, G,
                                                  np.zeros(3), plant.world_frame(),
                                                  plant.world_frame())
            V = np.r_[arm_ik.rotation_error(X_s.rotation().matrix(), X.rotation().matrix()),
                      X_s.translation() - X.translation()]
            if k > 0:
                worst = max(worst, float(np.linalg.norm(V[3:])))
            V = gain * V + np.r_[arm_ik.rotation_error(X_n.rotation().matrix(),
                                                       X_s.rotation().matrix()),
                                 X_n.translation() - X_s.translation()] / dt
            damping = arm_ik.adaptive_damping(J, ik.damping, ik.singular_value_threshold,
                                              ik.max_damping)
            J, V = arm_ik.weight_tool_roll(J, V, X_s.rotation().matrix()[:, 2], weight)
            v = arm_ik.damped_least_squares_with_limits(
                J, V, damping, (q_lower - q) / dt, (q_upper - q) / dt, np.asarray(model.v_limit),
                ik.max_locking_passes)
            fastest = np.maximum(fastest, np.abs(v))
            q_next = q + dt * v
            flips += int(np.sign(q_next[4]) != np.sign(q[4]))
            q = q_next
            q5.append(abs(q[4]))
        lines.append(f"{name}: worst {worst * 1e3:.2f} mm off the path, least |q5| "
                     f"{np.degrees(min(q5)):.1f} deg, {flips} wrist sign changes, fastest "
                     f"joint speeds {np.round(np.degrees(fastest), 0).tolist()} deg/s")
    return lines


if __name__ == "__main__":
    main()
