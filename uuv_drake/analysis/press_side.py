"""The plant side of the force loop: vehicle + arm + tool pressing the barrel, linearised.

:func:`build_press_side` is the real scene of a contact scenario (``add_scene`` with its
objects, ``HydrodynamicForces`` on every hydro body in still water, the real
``JointDrives``), with three vector inputs: the drives' torque command, a wrench on the
hull (the thrusters) and a force on the tool at its contact point P (the contact).
:func:`find_pressing_point` places the tool, normal to the barrel, where the hydroelastic
contact pushes back with the set force, and finds the torques and the hull wrench that
hold it there at rest. :func:`linearize_press_side` then takes

* the plant step x⁺ = A x + B_τ τ + B_w w + B_F F by central differences of the
  discrete update, with the tool's contact with the object filtered out in the context
  (the contact enters as the input F instead, so that its stiffness can be swept);
* the contact's normal stiffness K = dF_n/dδ, measured from the plant's hydroelastic
  contact surfaces (Σ p A n over the faces) at ±δ about the pressing point, and its
  damping c = d F₀ (Hunt–Crossley, d the tool's ``hunt_crossley_dissipation``);
* the Jacobians of P's position and velocity, of the measured vehicle pose and
  velocity, and of the selections the controllers read.

The contact law F_on_tool = −n nᵀ (K δp_P + c δv_P) (normal only: the tangential
friction is left out) closes the step implicitly, at the step's end, as SAP does.
"""

import dataclasses

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import (
    ExternallyAppliedSpatialForce,
    ExternallyAppliedSpatialForceMultiplexer,
)
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from uuv_drake.analysis.linear_parts import (
    _SceneStep,
    _subsystem_state_slice,
    discrete_jacobians,
    flat_discrete_state,
    set_flat_discrete_state,
)
from uuv_drake.analysis.plant_side import PlantSide, add_still_water_and_hull_wrench
from uuv_drake.control.allocation import WRENCH_SIZE
from uuv_drake.control.navigation import pose_error
from uuv_drake.geometry import so3_log

__all__ = ["PressLinearization", "PressSide", "build_press_side", "find_pressing_point",
           "linearize_press_side", "normal_contact_force"]

NUM_JOINTS = 6
SEARCH_STEP_m = 1e-3
"""The step of the search for the pressing point along the approach direction [m]."""
SEARCH_RANGE_m = 0.3
"""How far along the approach direction the search goes [m]."""
NORMAL_TOLERANCE_rad = 0.02
"""How far the tool axis may stay from the surface normal at the pressing point [rad]."""
PENETRATION_STEP_m = 5e-5
"""The ±δ along the normal over which the contact stiffness is measured [m]."""


class ForceOnBody(LeafSystem):
    """A force F_W (3,) at a point P fixed in one body (in that body's frame B).

    Input ports:
      F_W (3,)  force on the body at P, world W [N]
    Output ports:
      spatial_forces  list[ExternallyAppliedSpatialForce] for the plant
    """

    def __init__(self, body, p_BP: np.ndarray, body_poses_port):
        super().__init__()
        self._index = body.index()
        self._p_BP = np.asarray(p_BP, dtype=float)
        self._force = self.DeclareVectorInputPort("F_W", 3)
        self._poses = self.DeclareAbstractInputPort("body_poses", body_poses_port.Allocate())
        self.DeclareAbstractOutputPort(
            "spatial_forces", lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            self._calc)

    def _calc(self, context, output):
        force = ExternallyAppliedSpatialForce()
        force.body_index = self._index
        force.p_BoBq_B = self._p_BP
        force.F_Bq_W = SpatialForce(np.zeros(3), self._force.Eval(context))
        output.set_value([force])


@dataclasses.dataclass
class PressSide:
    """The press plant side: a diagram with the three inputs, and handles into it."""

    system: object
    torque_port: object
    wrench_port: object
    force_port: object
    plant: object
    scene_graph: object
    scene: object
    hydro: object
    hydro_shadow: object
    tool_body: object
    p_BP: np.ndarray
    """P, the contact point of the estimator (the tip sphere on its axis), in the tool
    body's frame [m]."""
    X_WS: RigidTransform
    tool_geometries: list
    object_geometries: list

    def plant_side(self) -> PlantSide:
        """As the hover loop's helpers (``_SceneStep``) want it."""
        return PlantSide(self.system, self.wrench_port, self.plant, self.scene.hull, self.X_WS,
                         np.zeros(WRENCH_SIZE), np.ones(WRENCH_SIZE), "press side",
                         hydro=self.hydro, hydro_shadow=self.hydro_shadow)


def build_press_side(scenario) -> PressSide:
    """The real scene of ``scenario`` (objects included) in still water, driven by its
    joint drives, with a hull wrench and a tool force as inputs (see the module)."""
    import copy

    from uuv_drake.plant.arm_model import TOOL_FRAME, tool_contact_point_G
    from uuv_drake.plant.drives import JointDrives
    from uuv_drake.plant.hydro_config import CurrentConfig
    from uuv_drake.plant.hydrodynamics import HydrodynamicForces
    from uuv_drake.plant.scene import add_scene

    multibody = copy.deepcopy(scenario.plant.multibody)
    multibody.use_sampled_output_ports = False
    still = dataclasses.replace(
        scenario, current=CurrentConfig(),
        plant=dataclasses.replace(scenario.plant, multibody=multibody))
    builder = DiagramBuilder()
    scene = add_scene(builder, still, arm_drives=scenario.drives)
    plant = scene.plant
    hydro, adapter = add_still_water_and_hull_wrench(builder, scene, scenario.seed)
    tool_frame = plant.GetFrameByName(TOOL_FRAME, scene.tool)
    tool_body = tool_frame.body()
    X_BG = tool_frame.GetFixedPoseInBodyFrame()
    p_BP = X_BG @ tool_contact_point_G(scenario.arm.tool_model)
    pusher = builder.AddSystem(ForceOnBody(tool_body, p_BP, plant.get_body_poses_output_port()))
    pusher.set_name("tool_force")
    builder.Connect(plant.get_body_poses_output_port(), pusher.GetInputPort("body_poses"))
    mux = builder.AddSystem(ExternallyAppliedSpatialForceMultiplexer(3))
    mux.set_name("applied_force_mux")
    for i, system in enumerate((hydro, adapter, pusher)):
        builder.Connect(system.GetOutputPort("spatial_forces"), mux.get_input_port(i))
    builder.Connect(mux.get_output_port(), plant.get_applied_spatial_force_input_port())
    drives = builder.AddSystem(JointDrives(scenario.drives))
    drives.set_name("joint_drives")
    arm_state = plant.get_state_output_port(scene.arm)
    builder.Connect(arm_state, drives.GetInputPort("arm_state"))
    builder.Connect(plant.get_generalized_acceleration_output_port(scene.arm),
                    drives.GetInputPort("arm_acceleration"))
    builder.Connect(drives.GetOutputPort("joint_actuation"),
                    plant.get_actuation_input_port(scene.arm))
    builder.ExportInput(drives.GetInputPort("motor_torque_command"), "motor_torque_command")
    builder.ExportInput(adapter.GetInputPort("wrench_V"), "wrench_V")
    builder.ExportInput(pusher.GetInputPort("F_W"), "F_tool_W")
    diagram = builder.Build()
    X_WS = scenario.vehicle.X_WV_station()
    plant.SetDefaultFloatingBaseBodyPose(scene.hull, X_WS)
    tool_geometries = [g for b in plant.GetBodyIndices(scene.tool)
                       for g in plant.GetCollisionGeometriesForBody(plant.get_body(b))]
    object_geometries = [g for instance in scene.objects.values()
                         for b in plant.GetBodyIndices(instance)
                         for g in plant.GetCollisionGeometriesForBody(plant.get_body(b))]
    shadow = HydrodynamicForces(plant, scene.hydro_model, CurrentConfig(), seed=scenario.seed)
    return PressSide(diagram, diagram.GetInputPort("motor_torque_command"),
                     diagram.GetInputPort("wrench_V"), diagram.GetInputPort("F_tool_W"),
                     plant, scene.scene_graph, scene, hydro, shadow, tool_body, p_BP, X_WS,
                     tool_geometries, object_geometries)


def normal_contact_force(side: PressSide, context) -> np.ndarray:
    """The elastic force of the tool on the objects, Σ p A n over the hydroelastic contact
    surfaces between them (W) [N]; zero out of contact."""
    from pydrake.geometry import HydroelasticContactRepresentation

    from uuv_drake.plant.contact_truth import _pressure_weighted_normal

    sg_context = side.scene_graph.GetMyContextFromRoot(context)
    query = side.scene_graph.get_query_output_port().Eval(sg_context)
    tool = set(side.tool_geometries)
    total = np.zeros(3)
    surfaces, _ = query.ComputeContactSurfacesWithFallback(
        HydroelasticContactRepresentation.kPolygon)
    for surface in surfaces:
        if surface.id_M() in tool:
            total -= _pressure_weighted_normal(surface)  # n points out of N into M
        elif surface.id_N() in tool:
            total += _pressure_weighted_normal(surface)
    return total


@dataclasses.dataclass
class PressingPoint:
    """The operating point: the tool pressing, at rest."""

    context: object
    """The press side's context at it (inputs fixed to the holding values)."""
    force_N: float
    approach_W: np.ndarray
    """a: the unit approach direction (into the surface; the tool's +z), W."""
    q_arm: np.ndarray
    torque_Nm: np.ndarray
    """The drives' command that holds it [N m]."""
    wrench_V: np.ndarray
    """The hull wrench that holds it [N m, N]."""
    X_WG: RigidTransform
    """The tool frame G's pose there."""


def _arm_ik(side: PressSide, scenario):
    from uuv_drake.planning.reachability import ArmIkModel

    return ArmIkModel.from_models(tool_sdf=scenario.arm.tool_model_path())


def _set_arm(side: PressSide, context, q: np.ndarray) -> None:
    plant = side.plant
    plant_context = plant.GetMyMutableContextFromRoot(context)
    plant.SetPositions(plant_context, side.scene.arm, q)
    plant.SetVelocities(plant_context, side.scene.arm, np.zeros(NUM_JOINTS))


def press_start_q(side: PressSide, scenario, arm_model=None) -> np.ndarray:
    """The arm's configuration at the first path's start: the paths planned on the
    object's true pose (as the preflight check plans them), the tool pose there (its
    tip sphere on the surface) reached by IK from ``arm.initial_q_rad`` at the station."""
    from pydrake.math import RollPitchYaw

    from uuv_drake.errors import UuvDrakeError
    from uuv_drake.perception.identifier import SYMMETRY_OF_KIND
    from uuv_drake.planning.planner import plan_paths
    from uuv_drake.planning.reachability import path_tool_poses

    name = scenario.identification.object_name
    config = side.scene.object_configs[name]
    X_WO = RigidTransform(RollPitchYaw(config.rpy_W_rad), config.position_W_m)
    tip = scenario.arm.tool_tip_radius_m()
    planned = plan_paths(scenario.paths[:1], scenario.trajectory, X_WO, scan_W=None,
                         symmetry=SYMMETRY_OF_KIND.get(config.kind),
                         planner_config=scenario.planner, tip_radius_m=tip)
    _, poses = path_tool_poses(planned[0].smooth, planned[0].smooth.length_m, tip)
    arm_model = arm_model if arm_model is not None else _arm_ik(side, scenario)
    plant = side.plant
    context = plant.CreateDefaultContext()
    plant.SetFreeBodyPose(context, side.scene.hull, side.X_WS)
    X_WB = plant.GetFrameByName("arm_mount", side.scene.vehicle).CalcPoseInWorld(context)
    q0 = np.asarray(scenario.arm.initial_q_rad, dtype=float)
    q, e_p, angle = arm_model.best_effort(X_WB.inverse() @ poses[0], [q0], arm_model.q_lower,
                                          arm_model.q_upper, 1.0, roll_free=True)
    if e_p > 1e-3 or angle > NORMAL_TOLERANCE_rad:
        raise UuvDrakeError(
            f"analyze: the arm does not reach path '{planned[0].name}''s start from the "
            f"station ({e_p * 1e3:.1f} mm, {np.degrees(angle):.1f} deg off)")
    return q


def find_pressing_point(side: PressSide, scenario, force_N: float,
                        iterations: int = 3) -> PressingPoint:
    """The tool normal to the object, its tip sphere pushed in until the hydroelastic
    contact gives ``force_N``, everything at rest; the drives' command and hull wrench
    that hold it (solved on the plant step: v⁺ = 0).

    The arm starts at the first path's start (:func:`press_start_q`); the tool is turned
    normal to the surface by IK (its tip sphere's centre kept), and the penetration is
    set by moving the vehicle (and with it the arm) along the approach direction: exact,
    where an IK tolerance of micrometres would not be. The vehicle's pose there is the
    linearisation's station.
    """
    from uuv_drake.errors import UuvDrakeError
    from uuv_drake.plant.arm_model import TOOL_FRAME

    plant = side.plant
    context = side.system.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    arm_model = _arm_ik(side, scenario)
    tool_frame = plant.GetFrameByName(TOOL_FRAME, side.scene.tool)
    mount = plant.GetFrameByName("arm_mount", side.scene.vehicle)
    q = press_start_q(side, scenario, arm_model)
    X_WS0 = side.X_WS
    _set_arm(side, context, q)

    p_WV = X_WS0.translation()

    def place_vehicle(s: float, a_W: np.ndarray) -> None:
        plant.SetFreeBodyPose(plant_context, side.scene.hull,
                              RigidTransform(X_WS0.rotation(), p_WV + s * a_W))

    def force_along(a_W):
        return float(normal_contact_force(side, context) @ a_W)

    place_vehicle(0.0, np.zeros(3))
    a = tool_frame.CalcPoseInWorld(plant_context).rotation().matrix()[:, 2].copy()
    s = 0.0
    for _ in range(iterations):
        # Along a from clear of the surface: step in until the force passes the set
        # force (a bracket of one step), then bisect.
        lo = -0.05
        place_vehicle(lo, a)
        if force_along(a) > 0.0:
            raise UuvDrakeError("analyze: the tool touches the object at its start pose")
        while True:
            hi = lo + SEARCH_STEP_m
            place_vehicle(hi, a)
            if force_along(a) >= force_N:
                break
            if hi > SEARCH_RANGE_m:
                raise UuvDrakeError(
                    f"analyze: the tool does not reach the object within {SEARCH_RANGE_m} m "
                    "along its axis")
            lo = hi
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            place_vehicle(mid, a)
            if force_along(a) < force_N:
                lo = mid
            else:
                hi = mid
            if hi - lo < 1e-9:
                break
        s = 0.5 * (lo + hi)
        place_vehicle(s, a)
        F = normal_contact_force(side, context)
        if not np.linalg.norm(F) > 0.0:
            raise UuvDrakeError("analyze: the tool does not reach the object along its axis")
        a_new, a_old = F / np.linalg.norm(F), a
        # Turn the tool normal to the surface about its tip sphere's centre.
        X_WB = mount.CalcPoseInWorld(plant_context)
        p_WG = tool_frame.CalcPoseInWorld(plant_context).translation()
        X_BG = X_WB.inverse() @ RigidTransform(RotationMatrix.MakeFromOneVector(a_new, 2), p_WG)
        q_new, _, angle = arm_model.best_effort(X_BG, [q], arm_model.q_lower,
                                                arm_model.q_upper, 1.0, roll_free=True)
        if angle > NORMAL_TOLERANCE_rad:
            raise UuvDrakeError("analyze: the arm cannot hold its tool normal to the object "
                                f"at the pressing point ({np.degrees(angle):.1f} deg off)")
        q = q_new
        _set_arm(side, context, q)
        a = a_new
        p_WV = p_WV + s * a_old
        s = 0.0
    X_WV = plant.EvalBodyPoseInWorld(plant_context, side.scene.hull)
    side.X_WS = X_WV
    X_WG = tool_frame.CalcPoseInWorld(plant_context)
    force = force_along(a)
    hold = _holding_inputs(side, context, force_N * a)
    return PressingPoint(context, force, a, q, hold[0], hold[1], X_WG)


def _holding_inputs(side: PressSide, context, F_on_object_W: np.ndarray):
    """(drives' command, hull wrench) with v⁺ = 0 from rest, the tool pushed back by
    −F_on_object_W at P (and the contact filtered out)."""
    _filter_contact(side, context)
    side.force_port.FixValue(context, -F_on_object_W)
    u = np.zeros(NUM_JOINTS + WRENCH_SIZE)
    plant = side.plant
    nq = plant.num_positions()

    def v_next(u):
        side.torque_port.FixValue(context, u[:NUM_JOINTS])
        side.wrench_port.FixValue(context, u[NUM_JOINTS:])
        x = flat_discrete_state(side.system.EvalUniquePeriodicDiscreteUpdate(context))
        return x[nq:plant.num_multibody_states()]

    for _ in range(3):
        r = v_next(u)
        J = np.zeros((r.size, u.size))
        for j in range(u.size):
            d = 1e-3 * max(1.0, abs(u[j]))
            up, um = u.copy(), u.copy()
            up[j] += d
            um[j] -= d
            J[:, j] = (v_next(up) - v_next(um)) / (2 * d)
        u = u - np.linalg.lstsq(J, r, rcond=None)[0]
    v_next(u)
    return u[:NUM_JOINTS], u[NUM_JOINTS:]


def _filter_contact(side: PressSide, context) -> None:
    """No tool-object contact in this context (the contact enters as the force input)."""
    from pydrake.geometry import CollisionFilterDeclaration, GeometrySet

    sg_context = side.scene_graph.GetMyMutableContextFromRoot(context)
    side.scene_graph.collision_filter_manager(sg_context).Apply(
        CollisionFilterDeclaration().ExcludeBetween(GeometrySet(side.tool_geometries),
                                                    GeometrySet(side.object_geometries)))


def contact_stiffness(side: PressSide, point: PressingPoint) -> float:
    """K = dF_n/dδ [N/m]: the hydroelastic force along a with the tool moved ±δ along a
    (the vehicle and arm moved rigidly)."""
    context = side.system.CreateDefaultContext()
    plant_context = side.plant.GetMyMutableContextFromRoot(context)
    _set_arm(side, context, point.q_arm)
    forces = []
    for s in (-PENETRATION_STEP_m, PENETRATION_STEP_m):
        side.plant.SetFreeBodyPose(plant_context, side.scene.hull, RigidTransform(
            side.X_WS.rotation(), side.X_WS.translation() + s * point.approach_W))
        forces.append(float(normal_contact_force(side, context) @ point.approach_W))
    return (forces[1] - forces[0]) / (2 * PENETRATION_STEP_m)


def hunt_crossley_dissipation(side: PressSide) -> float:
    """The tool's Hunt–Crossley dissipation d [s/m] (its compliant geometry's)."""
    inspector = side.scene_graph.model_inspector()
    for g in side.tool_geometries:
        props = inspector.GetProximityProperties(g)
        if props is not None and props.HasProperty("material", "hunt_crossley_dissipation"):
            return float(props.GetProperty("material", "hunt_crossley_dissipation"))
    return 0.0


@dataclasses.dataclass
class PressLinearization:
    """The press side linearised at a pressing point (see the module docstring)."""

    A: np.ndarray
    B_torque: np.ndarray
    B_wrench: np.ndarray
    B_force: np.ndarray
    C_contact: np.ndarray
    """(6, n): [δp_P; δv_P] in W."""
    C_arm_state: np.ndarray
    """(12, n): the arm's [q; v]."""
    C_plant_state: np.ndarray
    """(nx, n): the plant's [q; v] (the quaternion's scalar part from the others)."""
    C_velocity: np.ndarray
    """(nv, n): the plant's v (arm and vehicle rows)."""
    C_navigation: np.ndarray
    """(12, n): [θ (rotation vector of R_WV R_WSᵀ, W); p_WV; ω_V; v_V]."""
    arm_v: np.ndarray
    vehicle_v: np.ndarray
    stiffness_N_per_m: float
    damping_Ns_per_m: float
    approach_W: np.ndarray
    period_s: float
    x0_flat: np.ndarray
    kept: np.ndarray


def linearize_press_side(side: PressSide, scenario, point: PressingPoint) -> PressLinearization:
    """The plant step and the Jacobians at ``point`` (see the module docstring)."""
    context = point.context
    plant = side.plant
    ps = side.plant_side()
    step = _SceneStep(ps, context)
    A, (B_t, B_w, B_F) = discrete_jacobians(
        side.system, context, [side.torque_port, side.wrench_port, side.force_port],
        next_state=step, held=step.held)
    start, _ = _subsystem_state_slice(side.system, plant, context)
    qw = start + side.scene.hull.floating_positions_start()
    dropped = set(step.held.tolist()) | {qw}
    kept = np.array([i for i in range(A.shape[0]) if i not in dropped])
    A, B_t, B_w, B_F = A[np.ix_(kept, kept)], B_t[kept], B_w[kept], B_F[kept]
    x0 = flat_discrete_state(context.get_discrete_state())
    plant_context = plant.GetMyMutableContextFromRoot(context)
    nx = plant.num_multibody_states()
    nq = plant.num_positions()
    hull = side.scene.hull
    tool_frame_body = side.tool_body.body_frame()
    R_WS = side.X_WS.rotation().matrix()

    def outputs(x):
        set_flat_discrete_state(context, x)
        X_BP = RigidTransform(side.p_BP)
        X_WP = tool_frame_body.CalcPoseInWorld(plant_context) @ X_BP
        V_WB = side.tool_body.EvalSpatialVelocityInWorld(plant_context)
        p_BP_W = X_WP.translation() - tool_frame_body.CalcPoseInWorld(plant_context).translation()
        v_P = V_WB.translational() + np.cross(V_WB.rotational(), p_BP_W)
        X_WV = plant.EvalBodyPoseInWorld(plant_context, hull)
        V_WV = plant.EvalBodySpatialVelocityInWorld(plant_context, hull)
        R = X_WV.rotation().matrix()
        nav = np.concatenate([so3_log(R @ R_WS.T), X_WV.translation(),
                              R.T @ V_WV.rotational(), R.T @ V_WV.translational()])
        state = x[start:start + nx]
        return np.concatenate([X_WP.translation(), v_P, state, nav])

    y0 = outputs(x0)
    C = np.zeros((y0.size, kept.size))
    for col, j in enumerate(kept):
        d = 1e-7 * max(1.0, abs(x0[j]))
        xp, xm = x0.copy(), x0.copy()
        xp[j] += d
        xm[j] -= d
        C[:, col] = (outputs(xp) - outputs(xm)) / (2 * d)
    set_flat_discrete_state(context, x0)
    arm = side.scene.arm
    arm_q = np.array([plant.GetJointByName(f"puma_joint_{i}", arm).position_start()
                      for i in range(1, 7)])
    arm_v = np.array([plant.GetJointByName(f"puma_joint_{i}", arm).velocity_start()
                      for i in range(1, 7)])
    vehicle_v = hull.floating_velocities_start_in_v() + np.arange(6)
    C_state = C[6:6 + nx]
    C_arm = np.vstack([C_state[arm_q], C_state[nq + arm_v]])
    K = contact_stiffness(side, point)
    c = hunt_crossley_dissipation(side) * point.force_N
    return PressLinearization(
        A, B_t, B_w, B_F, C[:6], C_arm, C_state, C_state[nq:], C[6 + nx:], arm_v, vehicle_v,
        K, c, point.approach_W, plant.time_step(), x0, kept)


def navigation_maps(X_WS: RigidTransform, R_WV0: np.ndarray):
    """(E_stabiliser (12, 12), E_arm (12, 12)): from y = [θ; p; ω_V; v_V] (see
    ``C_navigation``) to the stabiliser's [pose_error_V; V_V] and to the arm controller's
    [p_WV; R_WV row-major], at the station."""
    from uuv_drake.geometry import so3_exp

    p0 = X_WS.translation()

    def stab(y):
        R = so3_exp(y[:3]) @ R_WV0
        return np.concatenate([pose_error(p0 + y[3:6], R, X_WS), y[6:]])

    def arm(y):
        R = so3_exp(y[:3]) @ R_WV0
        return np.concatenate([p0 + y[3:6], R.reshape(9)])

    maps = []
    for f in (stab, arm):
        E = np.zeros((12, 12))
        for j in range(12):
            d = np.zeros(12)
            d[j] = 1e-7
            E[:, j] = (f(d) - f(-d)) / 2e-7
        maps.append(E)
    return maps
