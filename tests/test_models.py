"""Models: SDFs parse, the Puma matches its DH model, thruster layout, generated meshes."""

from __future__ import annotations

import collections
from pathlib import Path

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.systems.framework import DiagramBuilder

from uuv_drake.plant.objects import (
    BARREL_LENGTH_m,
    BARREL_RADIUS_m,
    Dent,
    Fouling,
    ObjectConfig,
    add_object,
    add_seabed,
    barrel_mesh,
    mesh_volume,
    model_mesh,
    read_obj,
    starfish_mesh,
    write_obj,
)
from uuv_drake.plant.puma import PUMA560_QLIM_rad, puma_fk, puma_gravity_torques_dh

MODELS_DIR = Path(__file__).resolve().parent.parent / "models"
SDF_NAMES = ["uuv.sdf", "puma560.sdf", "tool.sdf", "tool_cranked.sdf", "barrel.sdf"]
TOOL_NAMES = ["tool.sdf", "tool_cranked.sdf"]
ARM_JOINTS = [f"puma_joint_{i}" for i in range(1, 7)]


def _parser(plant: MultibodyPlant) -> Parser:
    parser = Parser(plant)
    parser.package_map().AddPackageXml(str(MODELS_DIR / "package.xml"))
    return parser


def _random_arm_configurations(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(PUMA560_QLIM_rad[:, 0], PUMA560_QLIM_rad[:, 1], size=(n, 6))


def _arm_plant(X_WBase: RigidTransform):
    """Puma alone, base welded to the world at X_WBase; returns (plant, context)."""
    plant = MultibodyPlant(0.0)
    _parser(plant).AddModels(url="package://uuv_drake/puma560.sdf")
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("puma_base"), X_WBase)
    plant.Finalize()
    return plant, plant.CreateDefaultContext()


def _set_arm(plant, context, q):
    for name, qi in zip(ARM_JOINTS, q):
        plant.GetJointByName(name).set_angle(context, qi)


def _edge_counts(triangles: np.ndarray) -> collections.Counter:
    directed = collections.Counter()
    for a, b, c in triangles:
        directed.update([(a, b), (b, c), (c, a)])
    return directed


def _assert_closed_and_oriented(triangles: np.ndarray) -> None:
    directed = _edge_counts(triangles)
    undirected = collections.Counter()
    for (a, b), count in directed.items():
        undirected[(min(a, b), max(a, b))] += count
    assert all(c == 2 for c in undirected.values()), "an edge is not shared by exactly 2 faces"
    assert all(c == 1 for c in directed.values()), "inconsistent winding"


@pytest.mark.parametrize("name", SDF_NAMES)
def test_sdf_parses_with_valid_inertias(name):
    plant = MultibodyPlant(0.0)
    (instance,) = _parser(plant).AddModels(url=f"package://uuv_drake/{name}")
    plant.Finalize()
    context = plant.CreateDefaultContext()
    for body_index in plant.GetBodyIndices(instance):
        body = plant.get_body(body_index)
        M = body.CalcSpatialInertiaInBodyFrame(context)
        assert M.IsPhysicallyValid(), body.name()
        assert M.get_mass() > 0, body.name()


@pytest.mark.parametrize("tool_name, crank_rad", [("tool.sdf", 0.0), ("tool_cranked.sdf", 0.4)])
def test_tool_tip_frame_sits_on_the_tip_sphere_at_the_crank_angle(tool_name, crank_rad):
    from pydrake.geometry import Role

    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    _parser(plant).AddModels(url=f"package://uuv_drake/{tool_name}")
    plant.Finalize()
    X_FG = plant.GetFrameByName("tool_tip").GetFixedPoseInBodyFrame()  # F = tool_body = flange
    z_G = X_FG.rotation().matrix()[:, 2]
    assert np.degrees(np.arccos(z_G[2])) == pytest.approx(np.degrees(crank_rad), abs=0.01)
    assert 0.17 < np.linalg.norm(X_FG.translation()) < 0.18  # reach from the wrist centre
    # The only collision geometry is the tip sphere, centred on G.
    body = plant.GetBodyByName("tool_body")
    inspector = scene_graph.model_inspector()
    (geometry,) = inspector.GetGeometries(plant.GetBodyFrameIdOrThrow(body.index()),
                                          Role.kProximity)
    np.testing.assert_allclose(inspector.GetPoseInFrame(geometry).translation(),
                               X_FG.translation(), atol=1e-4)
    # 1.2 kg, its centre of mass between the flange and the tip.
    spatial = body.default_spatial_inertia()
    assert spatial.get_mass() == pytest.approx(1.2)
    along = spatial.get_com() @ X_FG.translation() / np.linalg.norm(X_FG.translation())
    assert 0.0 < along < np.linalg.norm(X_FG.translation())


def test_named_frames_exist():
    plant = MultibodyPlant(0.0)
    parser = _parser(plant)
    for name in ["uuv.sdf", "puma560.sdf", "tool.sdf"]:
        parser.AddModels(url=f"package://uuv_drake/{name}")
    plant.Finalize()
    names = ["hull", "arm_mount", "camera", "puma_base", "puma_flange", "tool_tip", "tool_body"]
    names += [f"thruster_{i}" for i in range(1, 7)] + [f"puma_link_{i}" for i in range(7)]
    for name in names:
        assert plant.HasFrameNamed(name), name
    assert all(plant.HasJointNamed(j) for j in ARM_JOINTS)


def test_puma_fk_matches_dh():
    plant, context = _arm_plant(RigidTransform())
    base = plant.GetFrameByName("puma_base")
    flange = plant.GetFrameByName("puma_flange")
    for q in _random_arm_configurations(10, seed=1):
        _set_arm(plant, context, q)
        X_BF = plant.CalcRelativeTransform(context, base, flange).GetAsMatrix4()
        X_dh = puma_fk(q)
        np.testing.assert_allclose(X_BF[:3, 3], X_dh[:3, 3], atol=1e-4)
        R_err = X_BF[:3, :3].T @ X_dh[:3, :3]
        angle = np.arccos(np.clip((np.trace(R_err) - 1) / 2, -1, 1))
        assert np.degrees(angle) < 0.01


@pytest.mark.parametrize(
    "rpy_WBase, g_base",
    [([0.0, 0.0, 0.0], [0.0, 0.0, -9.81]),          # upright
     ([np.pi, 0.0, 0.0], [0.0, 0.0, 9.81])],        # hung under the vehicle, z0 down
)
def test_puma_gravity_torques_match_dh(rpy_WBase, g_base):
    plant, context = _arm_plant(RigidTransform(RollPitchYaw(rpy_WBase), [0.0, 0.0, 0.0]))
    plant.mutable_gravity_field().set_gravity_vector([0.0, 0.0, -9.81])
    for q in _random_arm_configurations(10, seed=2):
        _set_arm(plant, context, q)
        tau_drake = plant.CalcGravityGeneralizedForces(context)
        tau_dh = puma_gravity_torques_dh(q, np.array(g_base))
        np.testing.assert_allclose(tau_drake, tau_dh, atol=0.01 * np.abs(tau_dh).max())


def test_thruster_allocation_has_rank_six():
    plant = MultibodyPlant(0.0)
    _parser(plant).AddModels(url="package://uuv_drake/uuv.sdf")
    plant.Finalize()
    context = plant.CreateDefaultContext()
    hull = plant.GetBodyByName("hull").body_frame()
    columns = []
    for i in range(1, 7):
        X_VT = plant.GetFrameByName(f"thruster_{i}").CalcPose(context, hull)
        d = X_VT.rotation().matrix()[:, 0]
        p = X_VT.translation()
        columns.append(np.concatenate([np.cross(p, d), d]))
    B = np.array(columns).T
    assert np.linalg.matrix_rank(B) == 6
    assert np.linalg.cond(B) < 20


def test_camera_and_arm_mount_orientation():
    plant = MultibodyPlant(0.0)
    _parser(plant).AddModels(url="package://uuv_drake/uuv.sdf")
    plant.Finalize()
    context = plant.CreateDefaultContext()
    R_VM = plant.GetFrameByName("arm_mount").CalcPoseInWorld(context).rotation().matrix()
    np.testing.assert_allclose(R_VM[:, 2], [0, 0, -1], atol=1e-12)  # joint-1 axis down
    X_VC = plant.GetFrameByName("camera").CalcPoseInWorld(context)
    p_C_barrel = X_VC.inverse() @ np.array([0.75, 0.0, -1.45])
    assert 0.8 < np.linalg.norm(p_C_barrel) < 1.3
    # Barrel surface points all in front of the camera and inside a 1280x720, f = 700 image.
    vertices, _ = barrel_mesh()
    p_C = X_VC.inverse().multiply((vertices + [0.75, 0.0, -1.45]).T)
    assert p_C[2].min() > 0.3
    assert np.abs(700 * p_C[0] / p_C[2]).max() < 640
    assert np.abs(700 * p_C[1] / p_C[2]).max() < 360


def test_barrel_mesh_closed_with_plausible_volume():
    vertices, triangles = barrel_mesh()
    _assert_closed_and_oriented(triangles)
    nominal = np.pi * BARREL_RADIUS_m**2 * BARREL_LENGTH_m
    volume = mesh_volume(vertices, triangles)
    assert nominal <= volume < 1.03 * nominal  # hoops add a little


def test_barrel_dent_depth():
    dent = Dent(center_axial_m=0.1, center_angle_rad=0.4, depth_m=0.02, radius_m=0.08)
    fouled = Fouling(thickness_m=0.01, center_axial_m=-0.1, center_angle_rad=2.0)
    import open3d as o3d

    def radius_at(vertices, triangles, x, angle):
        scene = o3d.t.geometry.RaycastingScene()
        scene.add_triangles(o3d.core.Tensor(vertices.astype(np.float32)),
                            o3d.core.Tensor(triangles.astype(np.uint32)))
        direction = [0.0, -np.sin(angle), np.cos(angle)]
        ray = o3d.core.Tensor([[x, 0.0, 0.0, *direction]], dtype=o3d.core.float32)
        return float(scene.cast_rays(ray)["t_hit"].numpy()[0])

    v0, t0 = barrel_mesh()
    v1, t1 = barrel_mesh(dents=[dent], fouling=fouled)
    _assert_closed_and_oriented(t1)
    lowered = radius_at(v0, t0, 0.1, 0.4) - radius_at(v1, t1, 0.1, 0.4)
    assert abs(lowered - 0.02) < 5e-4
    raised = radius_at(v1, t1, -0.1, 2.0) - radius_at(v0, t0, -0.1, 2.0)
    assert abs(raised - 0.01) < 5e-4
    # The dent is local: the opposite side is untouched.
    assert radius_at(v1, t1, 0.1, 0.4 + np.pi) == pytest.approx(radius_at(v0, t0, 0.1, 0.4 + np.pi))


def test_barrel_mesh_resolves_the_fouling_taper():
    # The fouling's edge is a cosine taper over a quarter of its half extent (here
    # 0.075 rad, 21 mm of arc); the mesh must follow it, not cut it with one facet.
    import open3d as o3d

    from uuv_drake.plant.objects import BARREL_RADIUS_m as R

    layer = Fouling(thickness_m=0.006, center_axial_m=0.0, center_angle_rad=0.5,
                    extent_axial_m=0.12, extent_angle_rad=0.6)
    v1, t1 = barrel_mesh(fouling=[layer])
    _assert_closed_and_oriented(t1)

    def radii(vertices, triangles, angles):
        scene = o3d.t.geometry.RaycastingScene()
        scene.add_triangles(o3d.core.Tensor(vertices.astype(np.float32)),
                            o3d.core.Tensor(triangles.astype(np.uint32)))
        rays = [[0.0, 0.0, 0.0, 0.0, -np.sin(a), np.cos(a)] for a in angles]
        return scene.cast_rays(o3d.core.Tensor(rays, dtype=o3d.core.float32))["t_hit"].numpy()

    half, taper = 0.3, 0.075
    angles = 0.5 - half + np.linspace(0.0, taper, 15)
    raised = radii(v1, t1, angles) - R  # the dense lines there leave µm of chord sag
    expected = 0.006 * 0.5 * (1.0 + np.cos(np.pi * (half - (angles - 0.5 + half) - (half - taper))
                                           / taper))
    expected = np.where(np.abs(angles - 0.5) <= half - taper, 0.006, expected)
    assert np.abs(raised - expected).max() < 1e-4, np.abs(raised - expected).max()


def test_starfish_closed_with_fivefold_symmetry():
    vertices, triangles = starfish_mesh()
    _assert_closed_and_oriented(triangles)
    assert mesh_volume(vertices, triangles) > 0
    c, s = np.cos(2 * np.pi / 5), np.sin(2 * np.pi / 5)
    rotated = vertices @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]).T
    def as_set(points):
        return set(map(tuple, np.round(points, 7)))

    assert as_set(rotated) == as_set(vertices)
    assert np.linalg.norm(vertices[:, :2], axis=1).max() == pytest.approx(0.15)


def test_shipped_meshes_match_generators():
    for name, (v, t) in [("barrel", barrel_mesh()), ("starfish", starfish_mesh())]:
        path = MODELS_DIR / "meshes" / f"{name}.obj"
        assert path.stat().st_size < 1_000_000
        v_file, t_file = read_obj(path)
        np.testing.assert_allclose(v_file, v, atol=1e-6)
        np.testing.assert_array_equal(t_file, t)


def test_obj_roundtrip(tmp_path):
    v, t = starfish_mesh()
    v2, t2 = read_obj(write_obj(tmp_path / "s.obj", v, t))
    np.testing.assert_allclose(v2, v, atol=1e-6)
    np.testing.assert_array_equal(t2, t)


def test_object_config_loads_from_yaml():
    from pydrake.common.yaml import yaml_load_typed

    config = yaml_load_typed(schema=ObjectConfig, data="""
kind: barrel
name: drum
position_W_m: [0.75, 0.0, -1.45]
dents: [{center_axial_m: 0.1, center_angle_rad: 0.3, depth_m: 0.02, radius_m: 0.08}]
fouling: [{thickness_m: 0.01}]
""")
    assert config.dents[0].depth_m == 0.02 and config.fouling[0].thickness_m == 0.01
    assert config.friction_coefficient == 0.3
    assert len(model_mesh(config)[0]) == len(barrel_mesh()[0])


def test_add_object_and_seabed(tmp_path):
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.001)
    config = ObjectConfig(kind="barrel", name="drum", position_W_m=[0.75, 0.0, -1.45],
                          dents=[Dent()])
    instance = add_object(plant, config, tmp_path)
    add_seabed(plant, z_m=-1.75)
    for kind in ["starfish", "box", "rock"]:
        add_object(plant, ObjectConfig(kind=kind, name=kind), tmp_path)
    plant.Finalize()
    assert (tmp_path / "drum.obj").is_file()
    assert plant.GetModelInstanceName(instance) == "drum"
    inspector = scene_graph.model_inspector()
    body = plant.GetBodyByName("drum")
    (geometry_id,) = plant.GetCollisionGeometriesForBody(body)
    props = inspector.GetProximityProperties(geometry_id)
    assert props.HasProperty("hydroelastic", "compliance_type")
    context = plant.CreateDefaultContext()
    X_WO = body.EvalPoseInWorld(context)
    np.testing.assert_allclose(X_WO.translation(), [0.75, 0.0, -1.45])


@pytest.mark.parametrize("tool_name", TOOL_NAMES)
def test_tool_tip_makes_hydroelastic_contact_in_a_dent(tmp_path, tool_name):
    from pydrake.geometry import HydroelasticContactRepresentation
    from pydrake.math import RotationMatrix

    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.001)
    _parser(plant).AddModels(url=f"package://uuv_drake/{tool_name}")
    dent = Dent(center_axial_m=0.0, center_angle_rad=0.0, depth_m=0.02, radius_m=0.08)
    add_object(plant, ObjectConfig(name="drum", position_W_m=[0.75, 0.0, -1.45], dents=[dent]),
               tmp_path)
    plant.Finalize()
    diagram = builder.Build()
    root = diagram.CreateDefaultContext()
    context = plant.GetMyMutableContextFromRoot(root)
    # Tool pointing down, its tip sphere 2 mm into the bottom of the dent.
    R_WG = RotationMatrix.MakeXRotation(np.pi)
    p_WG = np.array([0.75, 0.0, -1.45 + BARREL_RADIUS_m - 0.02 + 0.025 - 0.002])
    X_WG = RigidTransform(R_WG, p_WG)
    X_BG = plant.GetFrameByName("tool_tip").GetFixedPoseInBodyFrame()
    plant.SetFreeBodyPose(context, plant.GetBodyByName("tool_body"), X_WG @ X_BG.inverse())
    query = scene_graph.get_query_output_port().Eval(scene_graph.GetMyContextFromRoot(root))
    (surface,) = query.ComputeContactSurfaces(HydroelasticContactRepresentation.kPolygon)
    assert surface.centroid()[2] == pytest.approx(-1.45 + BARREL_RADIUS_m - 0.02, abs=2e-3)
