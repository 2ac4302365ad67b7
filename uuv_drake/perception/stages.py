"""The perception stages of a scenario: the stereo camera and the object identifier.

``add_identification_stages`` is the one place that wires the camera's systems
(:mod:`uuv_drake.perception.camera`) to the identifier's
(:mod:`uuv_drake.perception.identifier`); neither of those modules imports the other.
"""

from pydrake.systems.framework import DiagramBuilder

from uuv_drake.errors import ScenarioError
from uuv_drake.perception.camera import add_stereo_camera
from uuv_drake.perception.identifier import ObjectIdentifier, model_for_object

__all__ = ["add_identification_stages"]


def add_identification_stages(builder: DiagramBuilder, scene, scenario) -> dict:
    """Add the camera (stage ``camera``) and the identifier (stage ``identifier``).

    Call after ``add_scene`` and before ``builder.Build()``. Returns the added systems by
    name: ``camera`` (StereoNoise), ``camera_depth``, ``camera_pose`` and, with the
    identifier stage, ``identifier`` and ``X_WC`` (an OutputPort, not a system: the camera
    pose of the held identification, for projecting paths along o from the camera). The
    identifier looks for the MODEL of ``scenario.identification.object_name`` (nominal
    mesh, no dents or fouling) and its verification uses the camera's f, b and σ_d; the
    algorithm's constants are ``IdentifierParams()``'s.
    """
    systems: dict = {}
    if "camera" not in scenario.stages and "identifier" not in scenario.stages:
        return systems
    # Add the stereo camera.
    camera = add_stereo_camera(builder, scene, scenario.camera, seed=scenario.seed)
    systems.update({"camera": camera.noise, "camera_depth": camera.depth_source,
                    "camera_pose": camera.camera_pose})
    if "identifier" not in scenario.stages:
        return systems
    # Add the object identifier.
    config = scenario.identification
    name = config.object_name
    if name not in scene.object_configs:
        known = ", ".join(scene.object_configs) or "none"
        raise ScenarioError(
            f"identification.object_name '{name}' is not a scene object; objects: {known}"
        )
    model = model_for_object(scene.object_configs[name])
    identifier = builder.AddSystem(ObjectIdentifier(model, config, camera=scenario.camera))
    identifier.set_name("identifier")
    builder.Connect(camera.noise.GetOutputPort("point_cloud_C"),
                    identifier.GetInputPort("point_cloud_C"))
    builder.Connect(camera.noise.GetOutputPort("X_WC_at_capture"), identifier.GetInputPort("X_WC"))
    builder.Connect(camera.noise.GetOutputPort("capture_time_s"),
                    identifier.GetInputPort("capture_time_s"))
    systems["identifier"] = identifier
    systems["X_WC"] = identifier.GetOutputPort("X_WC_identified")
    return systems
