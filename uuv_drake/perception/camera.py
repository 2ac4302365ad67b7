"""The stereo camera: a depth image of the scene through a stereo (ZED 2) error model.

``add_stereo_camera(builder, scene, config, seed)`` adds, on the vehicle's ``camera``
frame (Drake camera convention: +x image right, +y image down, +z optical axis):

- a depth source: Drake's ``RgbdSensor`` rendering the perception geometry with
  ``RenderEngineVtk`` (headless EGL), or — with ``render: false`` — a
  ``RaycastDepthCamera`` that casts the same pinhole rays against the scene's object
  meshes and seabed with Open3D (no GPU/EGL, exact same geometry, much cheaper);
- a ``StereoNoise`` system that samples that depth image at ``rate_hz`` and turns it into
  an organised point cloud in the camera frame C with the stereo error model below.

Both depth sources evaluate lazily, when their output is pulled; ``StereoNoise`` pulls
it only in its periodic capture event, so the scene is rendered ``rate_hz`` times per
second and never by a simulator step or a publish (``StereoNoise.capture_count``).

Stereo error model (per capture, in this order; the scenario's ``StereoCameraConfig`` sets
the optics, noise level and range, ``StereoCameraParams`` holds the matcher's constants):

1. depth edges: a pixel whose ``edge_window_px`` neighbourhood spans a depth jump larger
   than ``edge_jump_fraction`` of its depth is a mixed (foreground/background) matching
   window: with probability ``flying_pixel_probability`` it becomes a flying pixel at a
   random depth between the two, otherwise it is dropped;
2. grazing angles: the surface normal from the depth gradients is compared with the
   viewing ray; pixels seen more obliquely than ``grazing_angle_max_deg`` are dropped;
3. disparity noise: d = f·b/z gets white Gaussian noise filtered by a
   ``matching_window_px`` box (stereo block matching averages over its window, so the
   noise is spatially correlated) and rescaled to std ``sigma_disparity_px``; for small
   noise σ_z = z²·σ_d/(f·b) (2.4 mm at 1 m for the ZED 2 defaults);
4. calibration: every range is multiplied by (1 + ``scale_error``) (a residual baseline /
   focal length error scales the whole cloud about the optical centre);
5. range gate: depth outside [``min_range_m``, ``max_range_m``] (z-depth, as a stereo
   camera reports it) is NaN.

Noise draws are seeded by (scenario seed, capture index), so a run is reproducible and
independent of how often a context is cloned.
"""

# No "from __future__ import annotations": yaml_load_typed needs real field types.
import dataclasses

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.sensors import CameraInfo, ImageDepth32F

from uuv_drake.schema import param

RENDERER_NAME = "uuv_drake_vtk"


@dataclasses.dataclass
class StereoCameraConfig:
    """The stereo camera of an experiment: frame, image, optics, noise, range and capture
    times (ZED 2 defaults at HD720; scenario key ``camera``). The error model's matcher
    constants and the depth sources' are ``StereoCameraParams``."""

    frame_name: str = param("camera")
    """Frame of the vehicle model the left optical centre is on (Drake camera convention)."""
    width_px: int = param(1280, "px", gt=0, warn_above=8192)
    height_px: int = param(720, "px", gt=0, warn_above=8192)
    focal_length_px: float = param(700.0, "px", gt=0)
    """Focal length of the rectified left image [px] (square pixels, centred principal point)."""
    baseline_m: float = param(0.12, "m", gt=0)
    """Stereo baseline [m]."""
    sigma_disparity_px: float = param(0.2, "px", ge=0, warn_above=10.0)
    """Std of the disparity error after matching [px]."""
    min_range_m: float = param(0.3, "m", gt=0)
    """Nearest valid depth [m] (z along the optical axis; below ``max_range_m``)."""
    max_range_m: float = param(10.0, "m", gt=0)
    """Farthest valid depth [m]."""
    scale_error: float = param(0.003, "", gt=-1, warn_above=0.1)
    """Residual calibration scale error: ranges are multiplied by (1 + scale_error)."""
    rate_hz: float = param(2.0, "Hz", gt=0, warn_above=100.0)
    """Capture rate [Hz]; the scene is rendered only at these instants."""
    offset_s: float = param(0.0, "s", ge=0)
    """Time of the first capture [s]."""
    stop_after_s: float = param(float("inf"), "s", ge=0, finite=False)
    """No captures after this time [s] (a scan for a one-off identification need not go
    on rendering and adding noise at the capture rate for the whole run); inf: never stop."""
    render: bool = param(True)
    """True: Drake RgbdSensor with RenderEngineVtk (headless EGL); False: Open3D ray cast of
    the scene's object meshes and seabed (same pinhole model, no renderer needed)."""

    def camera_info(self) -> CameraInfo:
        """Drake intrinsics of the left image (principal point at the image centre)."""
        return CameraInfo(
            width=self.width_px, height=self.height_px,
            focal_x=self.focal_length_px, focal_y=self.focal_length_px,
            center_x=self.width_px / 2.0 - 0.5, center_y=self.height_px / 2.0 - 0.5,
        )  # fmt: skip

    def sigma_z_m(self, z_m):
        """Stereo depth noise σ_z = z²·σ_d/(f·b) at depth z [m]."""
        return np.asarray(z_m) ** 2 * self.sigma_disparity_px / (
            self.focal_length_px * self.baseline_m
        )


@dataclasses.dataclass
class StereoCameraParams:
    """Constants of the ZED 2's block matcher in the error model and of the depth sources.

    Not part of a scenario (they describe the camera model, not an experiment): the
    simulation uses these defaults; a Python user passes an instance to
    ``add_stereo_camera``, ``StereoNoise``, ``stereo_cloud`` or the ray-cast source.
    """

    matching_window_px: int = param(7, "px", ge=1)
    """Side of the block-matching window [px]: the disparity noise is correlated over it."""
    grazing_angle_max_deg: float = param(80.0, "deg", gt=0, le=90)
    """Pixels whose surface is seen more obliquely than this (normal vs ray) are dropped [deg]."""
    edge_jump_fraction: float = param(0.03, "", ge=0)
    """A depth jump over more than this fraction of the depth marks a depth edge."""
    edge_window_px: int = param(3, "px", ge=1)
    """Side of the window in which a depth edge corrupts the match [px]."""
    flying_pixel_probability: float = param(0.3, "", ge=0, le=1)
    """Probability that a corrupted edge pixel is kept as a flying pixel (else dropped)."""
    clipping_near_m: float = param(0.05, "m", gt=0)
    """Renderer near clipping plane [m] (below min_range_m so noise can cross the gate)."""
    clipping_far_m: float = param(20.0, "m", gt=0)
    """Renderer far clipping plane [m] (beyond max_range_m); the ray cast's too."""
    seabed_half_size_m: float = param(10.0, "m", gt=0)
    """Half-size of the seabed square in the ray-cast depth source [m] (render: false)."""


# ---------------------------------------------------------------------------------------------
# Pure functions of the error model.


def pixel_rays(info: CameraInfo) -> np.ndarray:
    """(H, W, 3) rays (x/z, y/z, 1) of the pixel centres in the camera frame."""
    u = (np.arange(info.width()) - info.center_x()) / info.focal_x()
    v = (np.arange(info.height()) - info.center_y()) / info.focal_y()
    U, V = np.meshgrid(u, v)
    return np.stack([U, V, np.ones_like(U)], axis=-1).astype(np.float32)


def depth_to_points(depth_m: np.ndarray, rays: np.ndarray) -> np.ndarray:
    """(H, W, 3) points in C from a z-depth image (NaN/inf → NaN points)."""
    z = np.where(np.isfinite(depth_m) & (depth_m > 0), depth_m, np.nan)
    return rays * z[..., None]


def correlated_unit_noise(rng: np.random.Generator, shape, window_px: int) -> np.ndarray:
    """Zero-mean, unit-std Gaussian noise correlated over a ``window_px`` box.

    White noise filtered by a w×w box mean has std 1/w; multiplying by w restores unit std.
    """
    from scipy.ndimage import uniform_filter

    white = rng.standard_normal(shape, dtype=np.float32)
    if window_px <= 1:
        return white
    return uniform_filter(white, size=window_px, mode="reflect") * np.float32(window_px)


def stereo_cloud(
    depth_m: np.ndarray, config: StereoCameraConfig, rng: np.random.Generator,
    rays: np.ndarray | None = None, params: StereoCameraParams | None = None,
) -> np.ndarray:
    """The stereo error model (module docstring) applied to a true z-depth image.

    depth_m (H, W) true z-depth [m], inf/0/NaN where nothing was hit; params: the matcher's
    constants (default ``StereoCameraParams()``).
    Returns the organised cloud (H, W, 3) float32 in the camera frame C, NaN where invalid.
    """
    from scipy.ndimage import maximum_filter, minimum_filter

    params = params or StereoCameraParams()
    if rays is None:
        rays = pixel_rays(config.camera_info())
    z = np.asarray(depth_m, dtype=np.float32).copy()
    valid = np.isfinite(z) & (z > 0)
    # Nothing hit: treat as infinitely far for the edge test.
    z_far_filled = np.where(valid, z, np.inf).astype(np.float32)

    # 1. Depth edges: mixed matching windows → flying pixels or dropouts.
    near = minimum_filter(z_far_filled, size=params.edge_window_px, mode="nearest")
    far = maximum_filter(z_far_filled, size=params.edge_window_px, mode="nearest")
    with np.errstate(invalid="ignore"):
        edge = valid & ((far - near) > params.edge_jump_fraction * near)
    flying = edge & np.isfinite(far) & (
        rng.random(z.shape, dtype=np.float32) < params.flying_pixel_probability
    )
    mix = rng.random(z.shape, dtype=np.float32)
    z = np.where(flying, near + mix * (np.where(np.isfinite(far), far, near) - near), z)
    valid &= ~edge | flying

    # 2. Grazing angles. With P = z·r, r = (x, y, 1), x = (u − c_x)/f, the normal
    # P_u × P_v is parallel to (−z_u, −z_v, x z_u + y z_v + z/f) and its dot product with
    # r is z/f, so the incidence needs only the depth gradients (no 3-vector images).
    z_true = np.where(valid & ~flying, np.asarray(depth_m, dtype=np.float32), np.nan)
    z_u = np.gradient(z_true, axis=1)
    z_v = np.gradient(z_true, axis=0)
    x, y = rays[..., 0], rays[..., 1]
    z_over_f = z_true / np.float32(config.focal_length_px)
    n_z = x * z_u + y * z_v + z_over_f
    with np.errstate(invalid="ignore", divide="ignore"):
        cos_incidence = z_over_f / (
            np.sqrt(z_u * z_u + z_v * z_v + n_z * n_z) * np.sqrt(x * x + y * y + 1.0)
        )
        grazing = cos_incidence < np.cos(np.radians(params.grazing_angle_max_deg))
    # Where the gradient is undefined (a lone pixel) the pixel is kept; flying pixels stay.
    valid &= ~(grazing & ~flying)

    # 3. Correlated disparity noise, d = f·b/z.
    fb = config.focal_length_px * config.baseline_m
    noise = correlated_unit_noise(rng, z.shape, params.matching_window_px)
    with np.errstate(divide="ignore", invalid="ignore"):
        disparity = np.float32(fb) / z + np.float32(config.sigma_disparity_px) * noise
        valid &= disparity > 0
        z_noisy = fb / disparity

    # 4. Calibration scale error, 5. range gate.
    z_noisy = z_noisy * np.float32(1.0 + config.scale_error)
    with np.errstate(invalid="ignore"):
        valid &= (z_noisy >= config.min_range_m) & (z_noisy <= config.max_range_m)
    z_out = np.where(valid, z_noisy, np.float32(np.nan)).astype(np.float32)
    return rays * z_out[..., None]


# ---------------------------------------------------------------------------------------------
# Systems.


class StereoNoise(LeafSystem):
    """Samples a depth image at the capture rate and outputs the noisy stereo point cloud.

    Input ports:
      depth_image (abstract ImageDepth32F)  true z-depth [m] (RgbdSensor ``depth_image_32f``)
      X_WC (abstract RigidTransform)        camera pose in W as the vehicle knows it;
                                            optional, latched at each capture
    Output ports:
      point_cloud_C (abstract ndarray (H, W, 3) float32)  organised cloud in the camera
                                            frame C [m], NaN where there is no depth
      X_WC_at_capture (abstract RigidTransform)  X_WC latched with the cloud (identity when
                                            X_WC is not connected)
      capture_time_s (1,)                   time of the cloud on point_cloud_C [s]; -inf
                                            before the first capture

    The depth input is evaluated only in the periodic capture event (``rate_hz``), so an
    upstream renderer runs once per capture; ``capture_count`` counts them. ``params``: the
    error model's matcher constants (``stereo_cloud``).
    """

    def __init__(self, config: StereoCameraConfig, seed: int = 0,
                 params: StereoCameraParams | None = None):
        super().__init__()
        self._config = config
        self._params = params or StereoCameraParams()
        self._seed = int(seed)
        self._rays = pixel_rays(config.camera_info())
        self.capture_count = 0
        shape = (config.height_px, config.width_px, 3)
        self._depth = self.DeclareAbstractInputPort(
            "depth_image", AbstractValue.Make(ImageDepth32F(config.width_px, config.height_px))
        )
        self._X_WC = self.DeclareAbstractInputPort("X_WC", AbstractValue.Make(RigidTransform()))
        empty = np.full(shape, np.nan, dtype=np.float32)
        self._cloud_state = self.DeclareAbstractState(AbstractValue.Make(empty))
        self._pose_state = self.DeclareAbstractState(AbstractValue.Make(RigidTransform()))
        self._time_state = self.DeclareDiscreteState(np.array([-np.inf]))
        self.DeclareStateOutputPort("point_cloud_C", self._cloud_state)
        self.DeclareStateOutputPort("X_WC_at_capture", self._pose_state)
        self.DeclareStateOutputPort("capture_time_s", self._time_state)
        self.DeclarePeriodicUnrestrictedUpdateEvent(
            period_sec=1.0 / config.rate_hz, offset_sec=config.offset_s, update=self._capture
        )

    @property
    def config(self) -> StereoCameraConfig:
        return self._config

    def _capture(self, context, state) -> None:
        t = context.get_time()
        if t > self._config.stop_after_s:
            return
        index = round((t - self._config.offset_s) * self._config.rate_hz)
        rng = np.random.default_rng([self._seed, index])
        depth = np.asarray(self._depth.Eval(context).data, dtype=np.float32)[..., 0]
        self.capture_count += 1
        cloud = stereo_cloud(depth, self._config, rng, self._rays, self._params)
        state.get_mutable_abstract_state(int(self._cloud_state)).set_value(cloud)
        if self._X_WC.HasValue(context):
            state.get_mutable_abstract_state(int(self._pose_state)).set_value(
                self._X_WC.Eval(context)
            )
        state.get_mutable_discrete_state(int(self._time_state)).set_value([t])


class CameraPose(LeafSystem):
    """Camera pose X_WC = X_WB · X_BC from the plant's body poses.

    Input ports:
      body_poses (abstract list[RigidTransform])  MultibodyPlant body poses in W
    Output ports:
      X_WC (abstract RigidTransform)  pose of the camera frame in W

    This is the true pose; a navigation stage may supply the estimated one instead.
    """

    def __init__(self, plant, frame_name: str, model_instance):
        super().__init__()
        frame = plant.GetFrameByName(frame_name, model_instance)
        self._body_index = int(frame.body().index())
        self._X_BC = frame.GetFixedPoseInBodyFrame()
        self._poses = self.DeclareAbstractInputPort(
            "body_poses", plant.get_body_poses_output_port().Allocate()
        )
        self.DeclareAbstractOutputPort(
            "X_WC", lambda: AbstractValue.Make(RigidTransform()), self._calc
        )

    def _calc(self, context, output) -> None:
        X_WB = self._poses.Eval(context)[self._body_index]
        output.set_value(X_WB @ self._X_BC)


class RaycastDepthCamera(LeafSystem):
    """A z-depth image by casting the pinhole rays against the scene's meshes (Open3D).

    Input ports:
      X_WC (abstract RigidTransform)  pose of the camera in W
    Output ports:
      depth_image_32f (abstract ImageDepth32F)  z-depth [m], inf where nothing is hit

    The geometry is what ``add_scene`` put in the plant: each object's real mesh at its
    welded pose, and the seabed's top face (``scene_surfaces_W``). The output is computed
    when pulled; hits beyond ``params.clipping_far_m`` are inf.
    """

    def __init__(self, config: StereoCameraConfig, surfaces_W,
                 params: StereoCameraParams | None = None):
        super().__init__()
        import open3d as o3d

        self._config = config
        self._params = params or StereoCameraParams()
        self._rays = pixel_rays(config.camera_info()).reshape(-1, 3)
        self._scene = o3d.t.geometry.RaycastingScene()
        for vertices, triangles in surfaces_W:
            self._scene.add_triangles(
                o3d.core.Tensor(np.asarray(vertices, dtype=np.float32)),
                o3d.core.Tensor(np.asarray(triangles, dtype=np.uint32)),
            )
        self._X_WC = self.DeclareAbstractInputPort("X_WC", AbstractValue.Make(RigidTransform()))
        self.DeclareAbstractOutputPort(
            "depth_image_32f",
            lambda: AbstractValue.Make(ImageDepth32F(config.width_px, config.height_px)),
            self._calc,
        )

    def _calc(self, context, output) -> None:
        X_WC = self._X_WC.Eval(context)
        depth = raycast_depth(self._scene, X_WC, self._rays, self._config, self._params)
        image = output.get_mutable_value()
        image.mutable_data[:, :, 0] = depth


def raycast_depth(scene, X_WC: RigidTransform, rays_C: np.ndarray,
                  config: StereoCameraConfig,
                  params: StereoCameraParams | None = None) -> np.ndarray:
    """(H, W) z-depth [m] of an Open3D RaycastingScene (world frame) seen from X_WC, inf
    beyond ``params.clipping_far_m`` (default ``StereoCameraParams()``)."""
    import open3d as o3d

    params = params or StereoCameraParams()
    R = X_WC.rotation().matrix()
    directions = rays_C @ R.T
    origins = np.broadcast_to(X_WC.translation(), directions.shape)
    query = np.hstack([origins, directions]).astype(np.float32)
    t = scene.cast_rays(o3d.core.Tensor(query))["t_hit"].numpy()
    # Rays are (x/z, y/z, 1) in C, so the hit parameter t is the z-depth itself.
    t = np.where(t <= params.clipping_far_m, t, np.inf)
    return t.reshape(config.height_px, config.width_px).astype(np.float32)


def scene_surfaces_W(scene, params: StereoCameraParams | None = None
                     ) -> list[tuple[np.ndarray, np.ndarray]]:
    """(vertices in W, triangles) of every object's real mesh and of the seabed's top face
    (a square of half-size ``params.seabed_half_size_m``)."""
    from pydrake.math import RollPitchYaw

    from uuv_drake.plant.objects import real_mesh

    surfaces = []
    for object_config in scene.object_configs.values():
        V, T = real_mesh(object_config)
        X_WO = RigidTransform(RollPitchYaw(object_config.rpy_W_rad), object_config.position_W_m)
        surfaces.append((V @ X_WO.rotation().matrix().T + X_WO.translation(), T))
    if scene.plant.HasModelInstanceNamed("seabed"):
        seabed = scene.plant.GetBodyByName("seabed")
        z = seabed_top_z(scene.plant, seabed)
        h = (params or StereoCameraParams()).seabed_half_size_m
        V = np.array([[-h, -h, z], [h, -h, z], [h, h, z], [-h, h, z]])
        surfaces.append((V, np.array([[0, 1, 2], [0, 2, 3]])))
    return surfaces


def seabed_top_z(plant, seabed_body) -> float:
    """Height of the seabed body's frame, which ``add_seabed`` puts at its top face [m]."""
    context = plant.CreateDefaultContext()
    return float(seabed_body.EvalPoseInWorld(context).translation()[2])


@dataclasses.dataclass
class StereoCamera:
    """Handles to what ``add_stereo_camera`` added."""

    depth_source: LeafSystem
    """RgbdSensor (render: true) or RaycastDepthCamera (render: false)."""
    noise: StereoNoise
    camera_pose: CameraPose
    config: StereoCameraConfig

    @property
    def point_cloud_port(self):
        return self.noise.GetOutputPort("point_cloud_C")


def add_stereo_camera(builder: DiagramBuilder, scene, config: StereoCameraConfig,
                      seed: int = 0, name: str = "camera",
                      params: StereoCameraParams | None = None) -> StereoCamera:
    """Add the depth source, the pose of the camera and the stereo noise to ``builder``.

    params: the camera model's constants (default ``StereoCameraParams()``).
    May be called after ``add_scene`` (after ``plant.Finalize()``): SceneGraph hands every
    geometry with the perception role to a renderer whenever it is added, and
    ``RegisterVisualGeometry`` gives visuals that role. Systems are named ``<name>_depth``,
    ``<name>_pose`` and ``<name>`` (the noise, whose ``point_cloud_C`` is the camera's output).
    """
    plant = scene.plant
    camera_pose = builder.AddSystem(CameraPose(plant, config.frame_name, scene.vehicle))
    camera_pose.set_name(f"{name}_pose")
    builder.Connect(plant.get_body_poses_output_port(), camera_pose.GetInputPort("body_poses"))
    params = params or StereoCameraParams()
    if config.render:
        depth_source = _add_rgbd_sensor(builder, scene, config, params)
    else:
        depth_source = builder.AddSystem(
            RaycastDepthCamera(config, scene_surfaces_W(scene, params), params))
        builder.Connect(camera_pose.GetOutputPort("X_WC"), depth_source.GetInputPort("X_WC"))
    depth_source.set_name(f"{name}_depth")
    noise = builder.AddSystem(StereoNoise(config, seed, params))
    noise.set_name(name)
    builder.Connect(depth_source.GetOutputPort("depth_image_32f"), noise.GetInputPort("depth_image"))
    builder.Connect(camera_pose.GetOutputPort("X_WC"), noise.GetInputPort("X_WC"))
    return StereoCamera(depth_source, noise, camera_pose, config)


def add_obj_normals(path) -> None:
    """Rewrite an OBJ without normals with one normal per face (RenderEngineVtk needs them).

    ``plant.objects.write_obj`` writes vertices and faces only; depth does not depend on the
    normals, so exact face normals (flat shading) are the right choice.
    """
    from pathlib import Path

    from uuv_drake.plant.objects import read_obj

    path = Path(path)
    text = path.read_text()
    if "\nvn " in text:
        return
    V, T = read_obj(path)
    normal = np.cross(V[T[:, 1]] - V[T[:, 0]], V[T[:, 2]] - V[T[:, 0]])
    length = np.linalg.norm(normal, axis=1, keepdims=True)
    normal = np.where(length > 0, normal / np.where(length > 0, length, 1.0), [0.0, 0.0, 1.0])
    lines = ["# uuv_drake mesh with face normals, units: m"]
    lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in V]
    lines += [f"vn {x:.6f} {y:.6f} {z:.6f}" for x, y, z in normal]
    lines += [f"f {a + 1}//{k + 1} {b + 1}//{k + 1} {c + 1}//{k + 1}"
              for k, (a, b, c) in enumerate(T)]
    path.write_text("\n".join(lines) + "\n")


def _add_rgbd_sensor(builder: DiagramBuilder, scene, config: StereoCameraConfig,
                     params: StereoCameraParams):
    """Drake RgbdSensor (depth camera) on the vehicle's camera frame, VTK renderer."""
    from pydrake.geometry import (
        ClippingRange,
        DepthRange,
        DepthRenderCamera,
        MakeRenderEngineVtk,
        RenderCameraCore,
        RenderEngineVtkParams,
    )
    from pydrake.systems.sensors import RgbdSensor

    plant, scene_graph = scene.plant, scene.scene_graph
    for object_name in scene.object_configs:
        add_obj_normals(scene.mesh_dir / f"{object_name}.obj")
    if not scene_graph.HasRenderer(RENDERER_NAME):
        scene_graph.AddRenderer(RENDERER_NAME, MakeRenderEngineVtk(RenderEngineVtkParams()))
    frame = plant.GetFrameByName(config.frame_name, scene.vehicle)
    core = RenderCameraCore(
        RENDERER_NAME, config.camera_info(),
        ClippingRange(params.clipping_near_m, params.clipping_far_m), RigidTransform(),
    )  # fmt: skip
    depth_camera = DepthRenderCamera(core, DepthRange(params.clipping_near_m,
                                                      params.clipping_far_m))
    sensor = builder.AddSystem(RgbdSensor(
        parent_id=plant.GetBodyFrameIdOrThrow(frame.body().index()),
        X_PB=frame.GetFixedPoseInBodyFrame(), depth_camera=depth_camera,
    ))  # fmt: skip
    builder.Connect(scene_graph.get_query_output_port(), sensor.query_object_input_port())
    return sensor


def release_renderer(scene, root_context) -> bool:
    """Remove the camera's VTK renderer from ``root_context`` once no capture is left.

    A RenderEngine's geometry poses are updated with every pose update of SceneGraph,
    i.e. every plant step, whether or not anyone renders: with the barrel scene that is
    ≈ 60 µs per 1 ms step (measured by timing ``QueryObject.GetPoseInWorld`` after a
    state change: 72 µs with the renderer, 13 µs without). Call this once the camera's
    ``stop_after_s`` has passed; ``simulate`` does. Returns True when it removed it.
    """
    scene_graph = scene.scene_graph
    context = scene_graph.GetMyMutableContextFromRoot(root_context)
    if not scene_graph.HasRenderer(context, RENDERER_NAME):
        return False
    scene_graph.RemoveRenderer(context, RENDERER_NAME)
    return True


__all__ = [
    "CameraPose",
    "RaycastDepthCamera",
    "StereoCamera",
    "StereoCameraConfig",
    "StereoCameraParams",
    "StereoNoise",
    "add_stereo_camera",
    "correlated_unit_noise",
    "depth_to_points",
    "pixel_rays",
    "release_renderer",
    "stereo_cloud",
]
