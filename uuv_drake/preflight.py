"""``preflight(diagram, scenario)``: the checks of a scenario that need the built diagram.

``load_scenario`` checks every value against its declaration and the fields against
each other; what it cannot know without the plant (the arm's joint limits) or without
running the planning stages (a path that cannot be smoothed, a path file that does
not parse) is checked here, right after ``make_diagram`` and before the simulation
starts: each of these used to surface only once the run was under way or over (the
planner runs when the object is identified, an identification-only run plans its
paths after the simulation).
"""

from pydrake.math import RigidTransform, RollPitchYaw

from uuv_drake.errors import ScenarioError, UuvDrakeError
from uuv_drake.plant.scene import ARM_JOINTS
from uuv_drake.schema import fail


def preflight(diagram, scenario) -> None:
    """Raise a one-line UuvDrakeError (ScenarioError, or the InputDataError of a bad path
    file) if ``scenario`` cannot run on ``diagram`` (``make_diagram(scenario)``)."""
    _check_initial_arm_configuration(diagram.scene, scenario)
    if "identifier" in scenario.stages and scenario.paths:
        _check_paths_plan(diagram.scene, scenario)


def _check_initial_arm_configuration(scene, scenario) -> None:
    """``arm.initial_q_rad`` within the arm model's joint limits."""
    plant = scene.plant
    for i, (name, q) in enumerate(zip(ARM_JOINTS, scenario.arm.initial_q_rad)):
        joint = plant.GetJointByName(name, scene.arm)
        lower, upper = joint.position_lower_limits()[0], joint.position_upper_limits()[0]
        if not lower <= q <= upper:
            fail(f"arm.initial_q_rad.{i}", q,
                 f"must lie within {name}'s limits [{lower:.4g}, {upper:.4g}] [rad]")


def _check_paths_plan(scene, scenario) -> None:
    """Plan every path on the object's true pose, without a scan (what the run does once
    the object is identified, less the projection onto the scan and the reachability
    check, which need the identification)."""
    from uuv_drake.perception.identifier import SYMMETRY_OF_KIND
    from uuv_drake.planning.planner import plan_paths

    config = scene.object_configs[scenario.identification.object_name]
    X_WO = RigidTransform(RollPitchYaw(config.rpy_W_rad), config.position_W_m)
    try:
        plan_paths(scenario.paths, scenario.trajectory, X_WO, scan_W=None,
                   symmetry=SYMMETRY_OF_KIND.get(config.kind), planner_config=scenario.planner,
                   tip_radius_m=scenario.arm.tool_tip_radius_m())
    except UuvDrakeError as e:
        raise type(e)(f"paths (planned on the model before the run): {e}") from e
    except (ValueError, ArithmeticError) as e:
        raise ScenarioError(f"paths (planned on the model before the run): cannot be "
                            f"planned: {e}") from e
