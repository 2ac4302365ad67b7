"""ToolContactTruth: the contact patch's normal, which metrics.json splits the force along."""

import numpy as np
import pytest
from pydrake.geometry import (
    AddCompliantHydroelasticProperties,
    AddContactMaterial,
    AddRigidHydroelasticProperties,
    Box,
    Mesh,
    ProximityProperties,
    Sphere,
)
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.plant import (
    AddMultibodyPlantSceneGraph,
    CoulombFriction,
    DiscreteContactApproximation,
)
from pydrake.multibody.tree import SpatialInertia
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from uuv_drake.plant.contact_truth import ToolContactTruth
from uuv_drake.plant.objects import write_obj

RADIUS = 0.025
MASS = 6.0  # about 60 N under gravity


def _rigid(resolution: float = 0.02) -> ProximityProperties:
    props = ProximityProperties()
    AddContactMaterial(friction=CoulombFriction(0.3, 0.3), properties=props)
    AddRigidHydroelasticProperties(resolution, props)
    return props


def _settle(add_ground, p_start):
    """A compliant sphere (the tool tip's) dropped onto the ground; the truth output
    after 0.4 s, and the plant's weight."""
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, time_step=1e-3)
    plant.set_discrete_contact_approximation(DiscreteContactApproximation.kLagged)
    add_ground(plant)
    tool = plant.AddModelInstance("tool")
    body = plant.AddRigidBody("tip", tool, SpatialInertia.SolidSphereWithMass(MASS, RADIUS))
    props = ProximityProperties()
    AddContactMaterial(dissipation=50.0, friction=CoulombFriction(0.3, 0.3), properties=props)
    AddCompliantHydroelasticProperties(0.005, 5e6, props)
    plant.RegisterCollisionGeometry(body, RigidTransform(), Sphere(RADIUS), "tip", props)
    plant.Finalize()
    truth = builder.AddSystem(ToolContactTruth(plant, tool))
    builder.Connect(plant.get_contact_results_output_port(), truth.GetInputPort("contact_results"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    plant.SetFreeBodyPose(plant.GetMyMutableContextFromRoot(context), body,
                          RigidTransform(p_start))
    simulator.AdvanceTo(0.4)
    out = truth.GetOutputPort("tool_contact_W").Eval(truth.GetMyContextFromRoot(context))
    return out, MASS * 9.81


def test_patch_normal_on_a_tilted_plane_is_the_plane_normal():
    tilt = RollPitchYaw(0.2, 0.0, 0.0)

    def ground(plant):
        X = RigidTransform(tilt, [0.0, 0.0, 0.0]) @ RigidTransform([0.0, 0.0, -0.05])
        plant.RegisterCollisionGeometry(plant.world_body(), X, Box(0.5, 0.5, 0.1), "ground",
                                        _rigid())

    out, weight = _settle(ground, [0.0, 0.0, RADIUS + 0.0005])
    assert out[6] == 1.0
    n_plane = tilt.ToRotationMatrix().matrix()[:, 2]
    normal = out[7:10]
    assert np.linalg.norm(normal) == pytest.approx(1.0)
    assert np.degrees(np.arccos(min(1.0, normal @ n_plane))) < 0.05
    # At rest the sphere's weight is the whole force on the plane; its normal part is
    # m g cos(tilt), whatever friction holds.
    force = out[:3]
    assert force @ n_plane == pytest.approx(-weight * np.cos(0.2), rel=0.02)


def test_patch_normal_on_a_ridge_is_the_mean_of_the_facets_under_it(tmp_path):
    # Two facets meeting in a ridge along x, each tilted 4 deg: the sphere resting on
    # the ridge presses on both, and the pressure pushes straight up; the nearest
    # facet's normal is 4 deg off whichever side the point falls.
    slope = np.tan(np.radians(4.0))
    w, depth = 0.2, 0.1
    top = [[-w, -w, -w * slope], [w, -w, -w * slope], [w, 0.0, 0.0], [-w, 0.0, 0.0],
           [w, w, -w * slope], [-w, w, -w * slope]]
    bottom = [[x, y, -depth] for x, y, _ in top]
    vertices = np.array(top + bottom)
    faces = [[0, 1, 2], [0, 2, 3], [3, 2, 4], [3, 4, 5],  # the two facets (outward up)
             [6, 8, 7], [6, 9, 8], [9, 10, 8], [9, 11, 10],  # bottom
             [0, 6, 7], [0, 7, 1], [1, 7, 8], [1, 8, 2], [2, 8, 10], [2, 10, 4],
             [4, 10, 11], [4, 11, 5], [5, 11, 9], [5, 9, 3], [3, 9, 6], [3, 6, 0]]
    path = write_obj(tmp_path / "ridge.obj", vertices, np.array(faces))

    def ground(plant):
        plant.RegisterCollisionGeometry(plant.world_body(), RigidTransform(), Mesh(str(path)),
                                        "ridge", _rigid())

    out, weight = _settle(ground, [0.0, 0.0, RADIUS + 0.0005])
    assert out[6] == 1.0
    normal = out[7:10]
    assert np.degrees(np.arccos(min(1.0, normal[2]))) < 0.5
    assert -out[2] == pytest.approx(weight, rel=0.02)
