"""StereoCamera: the rendered depth, the stereo error model, and when it renders."""

import dataclasses

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from uuv_drake.perception.camera import (
    RaycastDepthCamera,
    StereoCameraConfig,
    StereoCameraParams,
    add_stereo_camera,
    pixel_rays,
    raycast_depth,
    scene_surfaces_W,
    stereo_cloud,
)
from uuv_drake.plant.scene import add_scene
from uuv_drake.scenarios import scenario_from_yaml

# A small image keeps the pure-function tests fast; the error model is per pixel.
SMALL = StereoCameraConfig(width_px=320, height_px=240, focal_length_px=700.0, scale_error=0.0)

BARREL_SCENE = """
plant: {gravity_mps2: 0.0}
arm: {initial_q_rad: [2.7, 0.0, 0.0, 0.0, 0.0, 0.0]}
objects:
  - {kind: barrel, name: barrel, position_W_m: [0.75, 0.0, -1.45]}
camera: {render: RENDER}
"""


def _flat(z_m: float, config: StereoCameraConfig = SMALL) -> np.ndarray:
    return np.full((config.height_px, config.width_px), z_m, dtype=np.float32)


def _build(render: bool):
    scenario = scenario_from_yaml(BARREL_SCENE.replace("RENDER", str(render).lower()))
    builder = DiagramBuilder()
    scene = add_scene(builder, scenario)
    camera = add_stereo_camera(builder, scene, scenario.camera, seed=scenario.seed)
    diagram = builder.Build()
    return scenario, scene, camera, diagram


def _hold_arm(scene, scenario, context):
    plant = scene.plant
    plant_context = plant.GetMyMutableContextFromRoot(context)
    q = np.asarray(scenario.arm.initial_q_rad)
    plant.get_desired_state_input_port(scene.arm).FixValue(plant_context,
                                                           np.concatenate([q, 0 * q]))
    plant.get_actuation_input_port(scene.arm).FixValue(plant_context, 0 * q)


def test_noise_std_on_flat_target_matches_stereo_model():
    cloud = stereo_cloud(_flat(1.0), SMALL, np.random.default_rng(0),
                         params=StereoCameraParams(grazing_angle_max_deg=89.0))
    z = cloud[..., 2]
    sigma_z = SMALL.sigma_z_m(1.0)
    assert sigma_z == pytest.approx(2.38e-3, rel=0.01)
    assert np.nanstd(z) == pytest.approx(sigma_z, rel=0.2)
    assert abs(np.nanmean(z) - 1.0) < 0.2 * sigma_z
    # Spatially correlated over the matching window: neighbours are strongly alike.
    dz = z - np.nanmean(z)
    neighbour = np.nanmean(dz[:, 1:] * dz[:, :-1]) / np.nanvar(dz)
    assert neighbour > 0.5


def test_noise_is_seeded():
    a = stereo_cloud(_flat(1.0), SMALL, np.random.default_rng(7))
    b = stereo_cloud(_flat(1.0), SMALL, np.random.default_rng(7))
    np.testing.assert_array_equal(a, b)


def test_scale_error_scales_range():
    exact = dataclasses.replace(SMALL, sigma_disparity_px=0.0)
    scaled = dataclasses.replace(exact, scale_error=0.003)
    depth = _flat(2.0)
    p0 = stereo_cloud(depth, exact, np.random.default_rng(0))
    p1 = stereo_cloud(depth, scaled, np.random.default_rng(0))
    np.testing.assert_allclose(p0[..., 2], 2.0, rtol=1e-6)
    np.testing.assert_allclose(p1, 1.003 * p0, rtol=1e-5)


def test_range_limits_give_nan():
    for z_m, valid in ((0.25, False), (0.5, True), (9.0, True), (13.0, False)):
        cloud = stereo_cloud(_flat(z_m), SMALL, np.random.default_rng(0))
        finite = np.isfinite(cloud).all(axis=-1)
        assert finite.mean() > 0.99 if valid else not finite.any(), z_m
    nothing = stereo_cloud(_flat(np.inf), SMALL, np.random.default_rng(0))
    assert not np.isfinite(nothing).any()


def test_grazing_surface_drops_out():
    rays = pixel_rays(SMALL.camera_info())
    # Plane through (0, 0, 1) whose normal is tilted by `tilt` from the optical axis.
    for tilt_deg, expect_valid in ((60.0, True), (83.0, False)):
        n = np.array([np.sin(np.radians(tilt_deg)), 0.0, np.cos(np.radians(tilt_deg))])
        depth = (n @ [0.0, 0.0, 1.0]) / (rays @ n)
        depth = np.where(depth > 0, depth, np.inf).astype(np.float32)
        cloud = stereo_cloud(depth, SMALL, np.random.default_rng(0), rays)
        centre = np.isfinite(cloud[100:140, 140:180]).all(axis=-1).mean()
        assert (centre > 0.95) if expect_valid else (centre < 0.05), tilt_deg


def test_depth_edge_gives_flying_pixels_or_dropouts():
    config = dataclasses.replace(SMALL, sigma_disparity_px=0.0)
    depth = _flat(1.0, config)
    depth[:, config.width_px // 2:] = 2.0
    z = stereo_cloud(depth, config, np.random.default_rng(0),
                     params=StereoCameraParams(flying_pixel_probability=0.5))[..., 2]
    edge = z[:, config.width_px // 2 - 1: config.width_px // 2 + 1]
    inside = edge[np.isfinite(edge)]
    assert np.isnan(edge).mean() > 0.3
    assert np.any((inside > 1.01) & (inside < 1.99))  # flying pixels between the two
    np.testing.assert_allclose(z[:, :config.width_px // 2 - 2], 1.0, rtol=1e-6)


def test_rendered_barrel_at_expected_range():
    """VTK depth of the barrel's pixels agrees with an independent ray cast within 1 %."""
    try:
        scenario, scene, camera, diagram = _build(render=True)
    except RuntimeError as error:  # no EGL / VTK on this machine
        pytest.skip(f"RenderEngineVtk unavailable: {error}")
    context = diagram.CreateDefaultContext()
    sensor_context = camera.depth_source.GetMyContextFromRoot(context)
    vtk = np.array(camera.depth_source.GetOutputPort("depth_image_32f").Eval(sensor_context)
                   .data)[..., 0]
    X_WC = camera.camera_pose.GetOutputPort("X_WC").Eval(
        camera.camera_pose.GetMyContextFromRoot(context))
    # The barrel alone (the first surface), ray-cast with Open3D from the same pose.
    barrel_only = RaycastDepthCamera(scenario.camera, scene_surfaces_W(scene)[:1])
    reference = raycast_depth(barrel_only._scene, X_WC, barrel_only._rays, scenario.camera)
    mask = np.isfinite(reference)
    assert mask.mean() > 0.2  # the barrel fills a good part of the image
    true_range = np.linalg.norm(X_WC.inverse().multiply([0.75, 0.0, -1.45]))
    assert true_range == pytest.approx(1.04, abs=0.01)
    median_vtk = float(np.median(vtk[mask]))
    assert median_vtk == pytest.approx(float(np.median(reference[mask])), rel=0.01)
    assert true_range - 0.29 - 0.05 < median_vtk < true_range


def test_renders_only_at_capture_rate():
    scenario, scene, camera, diagram = _build(render=False)
    simulator = Simulator(diagram)
    _hold_arm(scene, scenario, simulator.get_mutable_context())
    simulator.AdvanceTo(1.2)  # 1200 plant steps; captures at 0, 0.5, 1.0 s
    assert camera.noise.capture_count == 3
    noise_context = camera.noise.GetMyContextFromRoot(simulator.get_context())
    assert camera.noise.GetOutputPort("capture_time_s").Eval(noise_context)[0] == 1.0
    cloud = camera.noise.GetOutputPort("point_cloud_C").Eval(noise_context)
    assert cloud.shape == (720, 1280, 3)
    assert 0.5 < np.isfinite(cloud).all(axis=-1).mean() <= 1.0
    assert camera.noise.capture_count == 3  # reading the output does not render
