"""ObjectIdentifier: identification inside a diagram, holding its result, and the metrics."""

import numpy as np
import open3d as o3d
import pytest
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from uuv_drake.perception.camera import StereoCameraConfig, pixel_rays, raycast_depth, stereo_cloud
from uuv_drake.perception.identifier import (
    SYMMETRY_OF_KIND,
    IdentificationConfig,
    ObjectIdentifier,
    model_for_object,
)
from uuv_drake.perception.io import load_scene
from uuv_drake.perception.scenario_metrics import export_scene, identification_block
from uuv_drake.perception.stages import add_identification_stages
from uuv_drake.plant.objects import ObjectConfig, barrel_mesh, model_mesh
from uuv_drake.plant.scene import add_scene
from uuv_drake.scenarios import load_scenario

# The camera frame of models/uuv.sdf in the hull frame, with the hull at the origin.
X_WC_SDF = RigidTransform(RollPitchYaw(np.pi, 0.19198621771937624, 0.0), [0.95, 0.0, -0.43])
X_WO_BARREL = RigidTransform([0.75, 0.0, -1.45])
KEYS = ("accepted", "position_error_mm", "rotation_error_deg", "range_m", "Q_mm", "time_ms")


@pytest.fixture(scope="module")
def barrel_cloud():
    """A stereo cloud (ray cast + the error model) of the barrel on the seabed, in C."""
    config = StereoCameraConfig(scale_error=0.0)
    V, T = barrel_mesh()
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor((V + X_WO_BARREL.translation()).astype(np.float32)),
                        o3d.core.Tensor(T.astype(np.uint32)))
    seabed = np.array([[-9, -9, -1.75], [9, -9, -1.75], [9, 9, -1.75], [-9, 9, -1.75]])
    scene.add_triangles(o3d.core.Tensor(seabed.astype(np.float32)),
                        o3d.core.Tensor(np.array([[0, 1, 2], [0, 2, 3]], dtype=np.uint32)))
    rays = pixel_rays(config.camera_info())
    depth = raycast_depth(scene, X_WC_SDF, rays.reshape(-1, 3), config)
    return stereo_cloud(depth, config, np.random.default_rng(0), rays), config


@pytest.fixture(scope="module")
def barrel_model(barrel_cloud):
    return model_for_object(ObjectConfig(kind="barrel")), IdentificationConfig()


def test_identifier_holds_result_between_identifications(barrel_cloud, barrel_model):
    cloud, _ = barrel_cloud
    model, config = barrel_model
    identifier = ObjectIdentifier(model, config, camera=barrel_cloud[1])
    simulator = Simulator(identifier)
    context = simulator.get_mutable_context()
    assert identifier.GetOutputPort("accepted").Eval(context)[0] == 0.0
    assert np.isinf(identifier.GetOutputPort("Q_m").Eval(context)[0])
    identifier.GetInputPort("point_cloud_C").FixValue(context, cloud)
    identifier.GetInputPort("X_WC").FixValue(context, X_WC_SDF)
    identifier.GetInputPort("capture_time_s").FixValue(context, [0.0])
    simulator.AdvanceTo(0.01)  # the check at t = 0 sees the cloud of t = 0
    assert identifier.identification_count == 1
    assert identifier.GetOutputPort("accepted").Eval(context)[0] == 1.0
    X_WO = identifier.GetOutputPort("X_WO_identified").Eval(context)
    assert np.linalg.norm(X_WO.translation() - X_WO_BARREL.translation()) < 3e-3
    surface = identifier.GetOutputPort("scanned_surface_W").Eval(context)
    assert surface.frame == "W" and len(surface.triangles) > 1000
    # The same cloud at later checks: no new identification. A new (empty) cloud: still
    # the old result (identify once by default), and the outputs do not change.
    simulator.AdvanceTo(0.12)
    identifier.GetInputPort("point_cloud_C").FixValue(context, np.full_like(cloud, np.nan))
    identifier.GetInputPort("capture_time_s").FixValue(context, [0.5])
    simulator.AdvanceTo(0.22)
    assert identifier.identification_count == 1
    X_WO_later = identifier.GetOutputPort("X_WO_identified").Eval(context)
    np.testing.assert_array_equal(X_WO_later.GetAsMatrix4(), X_WO.GetAsMatrix4())


def test_identifier_repeats_on_new_clouds_when_asked(barrel_cloud, barrel_model):
    import dataclasses

    cloud, _ = barrel_cloud
    model, config = barrel_model
    identifier = ObjectIdentifier(model, dataclasses.replace(config, repeat=True),
                                  camera=barrel_cloud[1])
    simulator = Simulator(identifier)
    context = simulator.get_mutable_context()
    identifier.GetInputPort("point_cloud_C").FixValue(context, cloud)
    identifier.GetInputPort("X_WC").FixValue(context, X_WC_SDF)
    identifier.GetInputPort("capture_time_s").FixValue(context, [0.0])
    simulator.AdvanceTo(0.01)
    seabed_only = np.where(cloud[..., 2:] < 1.15, np.nan, cloud)
    identifier.GetInputPort("point_cloud_C").FixValue(context, seabed_only)
    identifier.GetInputPort("capture_time_s").FixValue(context, [0.5])
    simulator.AdvanceTo(0.06)
    assert identifier.identification_count == 2
    assert identifier.GetOutputPort("accepted").Eval(context)[0] == 0.0


def test_identifier_answers_not_found_without_the_object(barrel_cloud, barrel_model):
    cloud, _ = barrel_cloud
    model, config = barrel_model
    seabed_only = np.where(cloud[..., 2:] < 1.15, np.nan, cloud)  # cut all above the seabed
    identifier = ObjectIdentifier(model, config, camera=barrel_cloud[1])
    simulator = Simulator(identifier)
    context = simulator.get_mutable_context()
    identifier.GetInputPort("point_cloud_C").FixValue(context, seabed_only)
    identifier.GetInputPort("X_WC").FixValue(context, X_WC_SDF)
    identifier.GetInputPort("capture_time_s").FixValue(context, [0.0])
    simulator.AdvanceTo(0.01)
    held = identifier.GetOutputPort("identification_result").Eval(context)
    assert identifier.GetOutputPort("accepted").Eval(context)[0] == 0.0
    block = identification_block(held.result, X_WO_BARREL, X_WC_SDF, SYMMETRY_OF_KIND["barrel"])
    assert block["accepted"] is False and block["position_error_mm"] is None


def _build(name, overrides):
    """Scene + identification stages of ``name`` in zero gravity, arm held; a Simulator."""
    scenario = load_scenario(name, ["plant.gravity_mps2=0.0", *overrides])
    builder = DiagramBuilder()
    scene = add_scene(builder, scenario)
    systems = add_identification_stages(builder, scene, scenario)
    simulator = Simulator(builder.Build())
    context = simulator.get_mutable_context()
    plant_context = scene.plant.GetMyMutableContextFromRoot(context)
    q = np.asarray(scenario.arm.initial_q_rad)
    scene.plant.get_desired_state_input_port(scene.arm).FixValue(plant_context,
                                                                 np.concatenate([q, 0 * q]))
    scene.plant.get_actuation_input_port(scene.arm).FixValue(plant_context, 0 * q)
    return scenario, scene, systems, simulator


def _simulate(name, overrides, t_end):
    scenario, _, systems, simulator = _build(name, overrides)
    simulator.AdvanceTo(t_end)
    return scenario, systems, simulator


def _block(scenario, systems, simulator):
    identifier = systems["identifier"]
    held = identifier.GetOutputPort("identification_result").Eval(
        identifier.GetMyContextFromRoot(simulator.get_context()))
    target = next(o for o in scenario.objects if o.name == scenario.identification.object_name)
    X_WO_true = RigidTransform(RollPitchYaw(target.rpy_W_rad), target.position_W_m)
    return identification_block(held.result, X_WO_true, held.X_WC,
                                SYMMETRY_OF_KIND.get(target.kind)), held


def test_barrel_identified_inside_diagram(tmp_path):
    """barrel_identification with the VTK renderer, noise only: pose within a few mm."""
    try:
        scenario, systems, simulator = _simulate("barrel_identification",
                                                 ["camera.scale_error=0.0",
                                                  "camera.stop_after_s=inf"], 0.6)
    except RuntimeError as error:
        if "Vtk" not in str(error) and "EGL" not in str(error):
            raise
        pytest.skip(f"RenderEngineVtk unavailable: {error}")
    block, held = _block(scenario, systems, simulator)
    assert set(KEYS) <= set(block)
    assert block["accepted"], block["reason"]
    assert block["position_error_mm"] < 3.0
    assert block["rotation_error_deg"] < 0.5
    assert block["range_m"] == pytest.approx(1.04, abs=0.01)
    # Captures at 0 and 0.5 s, one identification (the first cloud), held since.
    assert systems["camera"].capture_count == 2
    assert systems["identifier"].identification_count == 1
    assert held.cloud_time_s == 0.0
    # The exported pair reads back as model and organised scene.
    noise = systems["camera"]
    cloud = noise.GetOutputPort("point_cloud_C").Eval(
        noise.GetMyContextFromRoot(simulator.get_context()))
    model_path, scene_path = export_scene(tmp_path, cloud, model_mesh(scenario.objects[0]))
    assert model_path.exists() and scene_path.exists()
    organised = load_scene(tmp_path / "scene.pcd")
    assert organised.grid is not None and organised.grid.shape == cloud.shape


def test_starfish_among_rocks_identified():
    """starfish_identification (ray-cast depth): the starfish, not a rock, within a few mm."""
    scenario, systems, simulator = _simulate("starfish_identification",
                                             ["camera.render=false"], 0.1)
    block, _ = _block(scenario, systems, simulator)
    assert block["accepted"], block["reason"]
    assert block["position_error_mm"] < 6.0
    assert block["rotation_error_deg"] < 2.0


def test_renderer_released_after_the_last_capture():
    """After camera.stop_after_s the VTK renderer is dropped from the context; the run goes on."""
    from uuv_drake.perception.camera import RENDERER_NAME, release_renderer

    _, scene, systems, simulator = _build("barrel_identification", ["camera.stop_after_s=0.0"])
    context = simulator.get_mutable_context()
    try:
        simulator.AdvanceTo(0.3)
    except RuntimeError as error:
        if "Vtk" not in str(error) and "EGL" not in str(error):
            raise
        pytest.skip(f"RenderEngineVtk unavailable: {error}")
    sg_context = scene.scene_graph.GetMyContextFromRoot(context)
    assert scene.scene_graph.HasRenderer(sg_context, RENDERER_NAME)
    assert release_renderer(scene, context) is True
    assert not scene.scene_graph.HasRenderer(sg_context, RENDERER_NAME)
    assert release_renderer(scene, context) is False
    simulator.AdvanceTo(1.2)  # the 0.5 and 1.0 s capture events come and do nothing
    assert systems["camera"].capture_count == 1
    assert systems["identifier"].identification_count == 1
